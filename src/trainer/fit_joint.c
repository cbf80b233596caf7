/*
 * fit_joint.c - the polish after the alternation: one Levenberg-Marquardt on
 * every unknown of Eq. 1 at once. The alternation (fit.c) moves slowly along
 * the valley where focal, face depth (identity) and distance trade off; a
 * joint step follows it directly.
 *
 * Unknowns: global g = (w_id, f), local per shot l = (omega, T, a) with a in
 * [0, 1]. The normal equations are block-arrow shaped; each shot's block is
 * eliminated (Schur complement), the global system is solved with LAPACK
 * dposv_, then each shot's step is back-substituted. Expression coefficients
 * at a bound whose gradient points outward are held for that iteration, the
 * others are projected onto [0, 1] after the step.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fit_internal.h"
#include "lapack.h"

typedef struct joint_work {
    int nl, ng, L, fit_focal;
    double mu;
    const fmt__cam *cam;
    /* per thread (index: the worker's), so shots can be done in parallel */
    double *J;       /* 2L x (nl + ng) */
    double *Hll;     /* nl x nl */
    double *Hlg;     /* nl x ng */
    double *bl;      /* nl */
    double *chol;    /* nl x nl */
    double *col;     /* nl */
    /* per shot */
    double *Y;       /* n_shots * nl * ng: Hll^-1 Hlg (free rows only) */
    double *z;       /* n_shots * nl */
    unsigned char *fixed; /* n_shots * nl */
    double *Sd, *rd; /* n_shots * ng * ng, n_shots * ng: each shot's Schur terms */
    int *bad;        /* n_shots: local block singular */
    double *S, *rhs; /* ng x ng, ng: the reduced system, summed in shot order */
    /* backups */
    double *bq, *ba, *bw;
} joint_work;

static void sigma_of(const fmt__ctx *c, int k, double *sg)
{
    double s = (c->face->id_sigma && !c->tensor) ? c->face->id_sigma[k] : 1.0;
    *sg = s > 0 ? s : 1.0;
}

/* Build one shot's Jacobian blocks and its Schur contribution (into the
 * shot's Sd / rd). Returns -1 when its local block is singular. */
static int shot_schur(fmt__ctx *c, const fmt__cam *cam, int si, int fit_focal, double mu,
                      const joint_work *w0)
{
    fmt__shot *s = &c->shots[si];
    const int L = c->L, ne = c->ne, nid = c->nid, nl = w0->nl, ng = w0->ng, nc = nl + ng;
    /* This thread's scratch, this shot's outputs. */
    const int t = c->worker;
    struct {
        double *J, *Hll, *Hlg, *bl, *chol, *col, *Y, *z, *S, *rhs;
        unsigned char *fixed;
    } ws = {w0->J + (size_t)t * 2 * L * nc, w0->Hll + (size_t)t * nl * nl,
            w0->Hlg + (size_t)t * nl * ng, w0->bl + (size_t)t * nl, w0->chol + (size_t)t * nl * nl,
            w0->col + (size_t)t * nl, w0->Y, w0->z, w0->Sd + (size_t)si * ng * ng,
            w0->rd + (size_t)si * ng, w0->fixed},
      *w = &ws;
    memset(w->S, 0, (size_t)ng * ng * sizeof *w->S);
    memset(w->rhs, 0, (size_t)ng * sizeof *w->rhs);
    double R[9];
    fmt__quat_to_mat_d(s->q, R);
    fmt__shot_points(s, L, ne, s->a, c->P);
    double *J = w->J;
    for (int l = 0; l < L; l++) {
        double rp[3], cc[3], Jp[6];
        fmt__posed_residual(cam, R, s->T, c->P + 3 * l, s->lm2d + 2 * l, rp, cc, Jp, c->r + 2 * l);
        double *j0 = J + (size_t)(2 * l) * nc, *j1 = j0 + nc;
        fmt__jac_pose(rp, Jp, j0, j1);
        for (int j = 0; j < ne; j++) {
            const double *d = s->gex + (size_t)j * L * 3 + 3 * l;
            fmt__jac_dir(R, Jp, d, &j0[6 + j], &j1[6 + j]);
        }
        for (int i = 0; i < nid; i++) {
            const double *d = s->gid + (size_t)i * L * 3 + 3 * l;
            fmt__jac_dir(R, Jp, d, &j0[nl + i], &j1[nl + i]);
        }
        if (fit_focal) {
            double zp = -cc[2] > 0.1 ? -cc[2] : 0.1;
            j0[nl + nid] = cc[0] / zp;
            j1[nl + nid] = -cc[1] / zp;
        }
    }
    /* Blocks: Hll, Hlg, bl (= -gradient); Hgg and bg go straight into S, rhs. */
    memset(w->Hll, 0, (size_t)nl * nl * sizeof *w->Hll);
    memset(w->Hlg, 0, (size_t)nl * ng * sizeof *w->Hlg);
    memset(w->bl, 0, (size_t)nl * sizeof *w->bl);
    for (int row = 0; row < 2 * L; row++) {
        const double *jr = J + (size_t)row * nc;
        double rv = c->r[row];
        for (int i = 0; i < nl; i++) {
            double ji = jr[i];
            if (ji == 0)
                continue;
            w->bl[i] -= ji * rv;
            for (int j = i; j < nl; j++)
                w->Hll[i * nl + j] += ji * jr[j];
            for (int j = 0; j < ng; j++)
                w->Hlg[i * ng + j] += ji * jr[nl + j];
        }
        for (int i = 0; i < ng; i++) {
            double ji = jr[nl + i];
            if (ji == 0)
                continue;
            w->rhs[i] -= ji * rv;
            for (int j = i; j < ng; j++)
                w->S[i * ng + j] += ji * jr[nl + j];
        }
    }
    for (int j = 0; j < ne; j++) {
        double lam = s->prior_known ? c->lam_e : c->lam_r;
        double target = s->prior_known ? s->astar[j] : c->abar[j];
        w->Hll[(6 + j) * nl + 6 + j] += lam;
        w->bl[6 + j] -= lam * (s->a[j] - target);
    }
    for (int i = 0; i < nl; i++)
        for (int j = 0; j < i; j++)
            w->Hll[i * nl + j] = w->Hll[j * nl + i];
    /* Hold coefficients at a bound whose gradient points outward. */
    unsigned char *fx = w->fixed + (size_t)si * nl;
    int idx[FMT_FIT_MAXVAR], nf = 0;
    for (int i = 0; i < nl; i++) {
        fx[i] = 0;
        if (i >= 6) {
            double a = s->a[i - 6];
            if ((a <= 1e-12 && w->bl[i] < 0) || (a >= 1 - 1e-12 && w->bl[i] > 0))
                fx[i] = 1;
        }
        if (!fx[i])
            idx[nf++] = i;
    }
    double *A = w->chol;
    for (int a = 0; a < nf; a++)
        for (int b = 0; b < nf; b++) {
            A[a * nf + b] = w->Hll[idx[a] * nl + idx[b]];
            if (a == b)
                A[a * nf + b] += mu * (A[a * nf + b] + 1e-9);
        }
    if (fmt__chol_factor(nf, A) != 0)
        return -1;
    double *Y = w->Y + (size_t)si * nl * ng, *z = w->z + (size_t)si * nl;
    memset(Y, 0, (size_t)nl * ng * sizeof *Y);
    memset(z, 0, (size_t)nl * sizeof *z);
    for (int a = 0; a < nf; a++)
        w->col[a] = w->bl[idx[a]];
    fmt__chol_solve_factored(nf, A, w->col);
    for (int a = 0; a < nf; a++)
        z[idx[a]] = w->col[a];
    for (int j = 0; j < ng; j++) {
        for (int a = 0; a < nf; a++)
            w->col[a] = w->Hlg[idx[a] * ng + j];
        fmt__chol_solve_factored(nf, A, w->col);
        for (int a = 0; a < nf; a++)
            Y[idx[a] * ng + j] = w->col[a];
    }
    /* S -= Hgl Y, rhs -= Hgl z (free rows only; the others are zero in Y, z). */
    for (int i = 0; i < ng; i++) {
        for (int a = 0; a < nf; a++) {
            int r = idx[a];
            double h = w->Hlg[r * ng + i];
            if (h == 0)
                continue;
            w->rhs[i] -= h * z[r];
            for (int j = i; j < ng; j++)
                w->S[i * ng + j] -= h * Y[r * ng + j];
        }
    }
    return 0;
}

static void schur_shot(fmt__ctx *c, int i, void *arg)
{
    joint_work *w = arg;
    w->bad[i] = shot_schur(c, w->cam, i, w->fit_focal, w->mu, w) != 0;
}

typedef struct apply_arg {
    const joint_work *w;
} apply_arg;

/* Back-substitute shot i's step for the global step w->rhs and apply it. */
static void apply_shot(fmt__ctx *c, int i, void *arg)
{
    const joint_work *w = ((const apply_arg *)arg)->w;
    const int nl = w->nl, ng = w->ng, ne = c->ne;
    fmt__shot *s = &c->shots[i];
    const double *Y = w->Y + (size_t)i * nl * ng, *z = w->z + (size_t)i * nl;
    const unsigned char *fx = w->fixed + (size_t)i * nl;
    double d[FMT_FIT_MAXVAR];
    for (int r = 0; r < nl; r++) {
        double v = z[r];
        for (int j = 0; j < ng; j++)
            v -= Y[r * ng + j] * w->rhs[j];
        d[r] = fx[r] ? 0 : v;
    }
    fmt__quat_rotate_by(s->q, d);
    for (int k = 0; k < 3; k++)
        s->T[k] += d[3 + k];
    for (int j = 0; j < ne; j++) {
        double v = s->a[j] + d[6 + j];
        s->a[j] = v < 0 ? 0 : v > 1 ? 1 : v;
    }
    fmt__shot_update_ub0(c, s);
}

static void sil_shot(fmt__ctx *c, int i, void *arg)
{
    fmt__sil_update(c, &c->shots[i], arg);
}

double fmt__joint_refine(fmt__ctx *c, fmt__cam *cam, int fit_focal, int use_sil, int iters,
                         double rel_tol, int verbose)
{
    joint_work w;
    memset(&w, 0, sizeof w);
    const int ns = c->n_shots, ne = c->ne, nid = c->nid;
    w.nl = 6 + ne;
    w.ng = nid + (fit_focal ? 1 : 0);
    w.L = c->L;
    const int nl = w.nl, ng = w.ng;
    double e = fmt__total_energy(c, cam);
    if (ng == 0)
        return e;
    const size_t nt = c->n_workers > 1 ? (size_t)c->n_workers : 1;
    w.fit_focal = fit_focal;
    w.cam = cam;
    w.J = malloc(nt * 2 * c->L * (nl + ng) * sizeof *w.J);
    w.Hll = malloc(nt * nl * nl * sizeof *w.Hll);
    w.Hlg = malloc(nt * nl * ng * sizeof *w.Hlg);
    w.bl = malloc(nt * nl * sizeof *w.bl);
    w.chol = malloc(nt * nl * nl * sizeof *w.chol);
    w.col = malloc(nt * nl * sizeof *w.col);
    w.Y = malloc((size_t)ns * nl * ng * sizeof *w.Y);
    w.z = malloc((size_t)ns * nl * sizeof *w.z);
    w.fixed = malloc((size_t)ns * nl);
    w.Sd = malloc((size_t)ns * ng * ng * sizeof *w.Sd);
    w.rd = malloc((size_t)ns * ng * sizeof *w.rd);
    w.bad = malloc((size_t)ns * sizeof *w.bad);
    w.S = malloc((size_t)ng * ng * sizeof *w.S);
    w.rhs = malloc((size_t)ng * sizeof *w.rhs);
    w.bq = malloc((size_t)ns * 7 * sizeof *w.bq);
    w.ba = malloc((size_t)(ns * ne + 1) * sizeof *w.ba);
    w.bw = malloc((size_t)(nid + 1) * sizeof *w.bw);
    double mu = 1e-3, e_last = e;
    if (!w.J || !w.Hll || !w.Hlg || !w.bl || !w.Y || !w.z || !w.fixed || !w.Sd || !w.rd ||
        !w.bad || !w.S || !w.rhs || !w.chol || !w.col || !w.bq || !w.ba || !w.bw)
        goto done;
    if (c->tensor) /* the identity Jacobian depends on every shot's expression */
        fmt__par_for(c, fmt__refresh_shot, NULL);
    for (int it = 0; it < iters; it++) {
        if (use_sil) {
            fmt__par_for(c, sil_shot, cam);
            e = fmt__total_energy(c, cam);
        }
        int accepted = 0;
        double e_start = e;
        for (int tries = 0; tries < 10 && !accepted; tries++) {
            w.mu = mu;
            fmt__par_for(c, schur_shot, &w);
            int bad = 0;
            memset(w.S, 0, (size_t)ng * ng * sizeof *w.S);
            memset(w.rhs, 0, (size_t)ng * sizeof *w.rhs);
            for (int i = 0; i < ns; i++) {
                bad |= w.bad[i];
                for (int q = 0; q < ng * ng; q++)
                    w.S[q] += w.Sd[(size_t)i * ng * ng + q];
                for (int q = 0; q < ng; q++)
                    w.rhs[q] += w.rd[(size_t)i * ng + q];
            }
            if (bad) {
                mu *= 10;
                continue;
            }
            for (int k = 0; k < nid; k++) {
                double sg;
                sigma_of(c, k, &sg);
                w.S[k * ng + k] += c->lam_id / (sg * sg);
                w.rhs[k] -= c->lam_id * (c->wid[k] - c->wbar[k]) / (sg * sg);
            }
            for (int i = 0; i < ng; i++) {
                for (int j = 0; j < i; j++)
                    w.S[i * ng + j] = w.S[j * ng + i];
                w.S[i * ng + i] += mu * (w.S[i * ng + i] + 1e-9);
            }
            int info = 0, one = 1, n = ng;
            dposv_("U", &n, &one, w.S, &n, w.rhs, &n, &info);
            if (info != 0) {
                mu *= 10;
                continue;
            }
            /* Back up, apply, evaluate. */
            for (int i = 0; i < ns; i++) {
                memcpy(w.bq + 7 * i, c->shots[i].q, 4 * sizeof(double));
                memcpy(w.bq + 7 * i + 4, c->shots[i].T, 3 * sizeof(double));
                memcpy(w.ba + (size_t)i * ne, c->shots[i].a, (size_t)ne * sizeof(double));
            }
            memcpy(w.bw, c->wid, (size_t)nid * sizeof(double));
            double f_old = cam->f;
            for (int k = 0; k < nid; k++)
                c->wid[k] += w.rhs[k];
            if (fit_focal) {
                double fn = cam->f + w.rhs[nid];
                cam->f = fn > 0.5 * cam->f ? fn : 0.5 * cam->f;
            }
            c->id_version++;
            apply_arg aa = {&w};
            fmt__par_for(c, apply_shot, &aa);
            double en = fmt__total_energy(c, cam);
            if (en < e) {
                if (c->tensor) {
                    fmt__tensor_gauge(c);
                    en = fmt__total_energy(c, cam);
                }
                e = en;
                accepted = 1;
                mu = mu * 0.2 > 1e-10 ? mu * 0.2 : 1e-10;
            } else {
                for (int i = 0; i < ns; i++) {
                    memcpy(c->shots[i].q, w.bq + 7 * i, 4 * sizeof(double));
                    memcpy(c->shots[i].T, w.bq + 7 * i + 4, 3 * sizeof(double));
                    memcpy(c->shots[i].a, w.ba + (size_t)i * ne, (size_t)ne * sizeof(double));
                }
                memcpy(c->wid, w.bw, (size_t)nid * sizeof(double));
                cam->f = f_old;
                c->id_version++;
                fmt__par_for(c, fmt__refresh_shot, NULL);
                mu *= 10;
            }
        }
        if (verbose)
            fprintf(stderr, "fit: joint iteration %d: energy %.6g, focal %.2f\n", it + 1, e,
                    cam->f);
        if (!accepted)
            break;
        /* Converged: no gain over the last iteration (silhouette re-selection
         * included), or a small relative one. */
        if (e_start - e <= rel_tol * e_start + 1e-12 * ns * c->L || e >= e_last * (1 - 1e-9))
            break;
        e_last = e;
    }
done:
    free(w.J);
    free(w.Hll);
    free(w.Hlg);
    free(w.bl);
    free(w.Y);
    free(w.z);
    free(w.fixed);
    free(w.Sd);
    free(w.rd);
    free(w.bad);
    free(w.S);
    free(w.rhs);
    free(w.chol);
    free(w.col);
    free(w.bq);
    free(w.ba);
    free(w.bw);
    return e;
}
