/*
 * fit.c - Eq. 1-4 of the paper: identity, focal and per-shot motion from the
 * setup images' landmarks, by alternation (see fit.h and docs/fitting.md).
 *
 * Everything inside is double; the results are converted to float at the end.
 * Per shot we keep the generic model's bases evaluated at the shot's current
 * landmark surface points (silhouette landmarks slide, so these differ from
 * shot to shot): gneu (L*3), gid (n_id blocks of L*3), gex (n_expr blocks of
 * L*3). With the identity weights w, the user's landmark points are
 *   P(a) = ub0 + sum_j a_j gex_j,   ub0 = gneu + sum_k w_k gid_k.
 */
#include "fit.h"

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fit_internal.h"
#include "lapack.h"
#include "runtime/geometry.h"

void fmt_fit_params_default(fmt_fit_params *p)
{
    memset(p, 0, sizeof *p);
    p->max_iter = 20;
    p->focal_scan = 5;
    p->scan_iter = 6;
    p->joint_iter = 60;
    p->rel_tol = 1e-4;
    p->id_prior = 4.0;
    p->expr_prior = 50.0;
    p->expr_ridge = 80.0;
    p->expr_ridge_to_mean = 1;
    p->lm_offset_prior = 200.0;
    p->fit_focal = 1;
    p->silhouette = 1;
    p->sil_radius = 2.5f;
    p->threads = 0;
}

void fmt_fit_result_init(fmt_fit_result *r) { memset(r, 0, sizeof *r); }

void fmt_fit_result_free(fmt_fit_result *r)
{
    if (!r)
        return;
    free(r->w_id);
    free(r->x);
    free(r->point_res);
    free(r->shot_res);
    free(r->point_mean);
    free(r->shot_lm);
    free(r->B0);
    free(r->deltas);
    free(r->lm_b0);
    free(r->lm_deltas);
    free(r->lm_offset);
    fmt_fit_result_init(r);
}

static void set_err(char *err, size_t n, const char *fmt, ...)
{
    if (!err || n == 0)
        return;
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(err, n, fmt, ap);
    va_end(ap);
}

/* ---- small dense linear algebra ------------------------------------------ */

/* Cholesky factor of the SPD matrix A (n x n row-major; its lower triangle
 * is read) in place, by LAPACK (lapack.h: row-major lower = column-major
 * "U"). Returns 0 (also for n = 0: nothing to factor; LAPACK would reject
 * its lda), or -1 when A is not positive definite. */
int fmt__chol_factor(int n, double *A)
{
    int info = 0;
    if (n == 0)
        return 0;
    dpotrf_("U", &n, A, &n, &info);
    return info == 0 ? 0 : -1;
}

/* Solve A x = b in place with the factor of fmt__chol_factor. */
void fmt__chol_solve_factored(int n, const double *A, double *b)
{
    int one = 1, info = 0;
    if (n > 0)
        dpotrs_("U", &n, &one, A, &n, b, &n, &info); /* info != 0 only for bad arguments */
}

/* Solve the SPD system A x = b (A overwritten by its factor). 0 or -1. */
int fmt__chol_solve(int n, double *A, double *b)
{
    int one = 1, info = 0;
    if (n == 0)
        return 0;
    dposv_("U", &n, &one, A, &n, b, &n, &info);
    return info == 0 ? 0 : -1;
}

/*
 * Box-constrained convex QP: minimize 0.5 x'Hx + g'x subject to lo <= x <= hi
 * (entries may be -/+HUGE_VAL), by a primal active-set method. x is the
 * feasible start on entry (it is projected) and the solution on return.
 * H: n x n row-major SPD, n <= FMT_FIT_MAXVAR. work: at least n*n + 2n doubles.
 */
int fmt__boxqp(int n, const double *H, const double *g, const double *lo, const double *hi,
               double *x, double *work)
{
    double *A = work, *y = work + n * n, *grad = y + n;
    int state[FMT_FIT_MAXVAR];
    if (n > FMT_FIT_MAXVAR)
        return -1;
    for (int i = 0; i < n; i++) {
        if (x[i] <= lo[i]) {
            x[i] = lo[i];
            state[i] = -1;
        } else if (x[i] >= hi[i]) {
            x[i] = hi[i];
            state[i] = 1;
        } else {
            state[i] = 0;
        }
    }
    for (int it = 0; it < 4 * n + 20; it++) {
        /* Free-variable subproblem. */
        int nf = 0;
        int idx[FMT_FIT_MAXVAR];
        for (int i = 0; i < n; i++)
            if (state[i] == 0)
                idx[nf++] = i;
        if (nf > 0) {
            for (int a = 0; a < nf; a++) {
                int i = idx[a];
                double s = -g[i];
                for (int j = 0; j < n; j++)
                    if (state[j] != 0)
                        s -= H[i * n + j] * x[j];
                y[a] = s;
                for (int b = 0; b < nf; b++)
                    A[a * nf + b] = H[i * n + idx[b]];
            }
            if (fmt__chol_solve(nf, A, y) != 0)
                return -1;
            /* Step toward y, stopping at the first bound. */
            double t = 1.0;
            int block = -1;
            for (int a = 0; a < nf; a++) {
                int i = idx[a];
                double d = y[a] - x[i];
                if (y[a] < lo[i] && d < 0) {
                    double ti = (lo[i] - x[i]) / d;
                    if (ti < t) {
                        t = ti;
                        block = i;
                    }
                } else if (y[a] > hi[i] && d > 0) {
                    double ti = (hi[i] - x[i]) / d;
                    if (ti < t) {
                        t = ti;
                        block = i;
                    }
                }
            }
            if (t < 0)
                t = 0;
            for (int a = 0; a < nf; a++) {
                int i = idx[a];
                x[i] += t * (y[a] - x[i]);
            }
            if (block >= 0) {
                state[block] = (x[block] - lo[block] < hi[block] - x[block]) ? -1 : 1;
                x[block] = state[block] < 0 ? lo[block] : hi[block];
                continue;
            }
        }
        /* Optimal on the free set: release the worst-violating bound. */
        int worst = -1;
        double wv = 1e-12;
        for (int i = 0; i < n; i++) {
            if (state[i] == 0)
                continue;
            double s = g[i];
            for (int j = 0; j < n; j++)
                s += H[i * n + j] * x[j];
            grad[i] = s;
            double v = state[i] < 0 ? -s : s; /* > 0: moving inward lowers the cost */
            if (v > wv) {
                wv = v;
                worst = i;
            }
        }
        if (worst < 0)
            return 0;
        state[worst] = 0;
    }
    return 0;
}

/* ---- rotations in double -------------------------------------------------- */

void fmt__quat_to_mat_d(const double q[4], double m[9])
{
    double w = q[0], x = q[1], y = q[2], z = q[3];
    m[0] = 1 - 2 * (y * y + z * z);
    m[1] = 2 * (x * y - w * z);
    m[2] = 2 * (x * z + w * y);
    m[3] = 2 * (x * y + w * z);
    m[4] = 1 - 2 * (x * x + z * z);
    m[5] = 2 * (y * z - w * x);
    m[6] = 2 * (x * z - w * y);
    m[7] = 2 * (y * z + w * x);
    m[8] = 1 - 2 * (x * x + y * y);
}

static void quat_normalize_d(double q[4])
{
    double n = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    if (!(n > 0)) {
        q[0] = 1;
        q[1] = q[2] = q[3] = 0;
        return;
    }
    if (q[0] < 0)
        n = -n;
    for (int i = 0; i < 4; i++)
        q[i] /= n;
}

/* q <- exp(omega) * q (omega: axis * angle, applied in the camera frame). */
void fmt__quat_rotate_by(double q[4], const double om[3])
{
    double th = sqrt(om[0] * om[0] + om[1] * om[1] + om[2] * om[2]);
    double dq[4] = {1, 0, 0, 0};
    if (th > 1e-15) {
        double s = sin(th / 2) / th;
        dq[0] = cos(th / 2);
        dq[1] = om[0] * s;
        dq[2] = om[1] * s;
        dq[3] = om[2] * s;
    }
    double r[4] = {dq[0] * q[0] - dq[1] * q[1] - dq[2] * q[2] - dq[3] * q[3],
                   dq[0] * q[1] + dq[1] * q[0] + dq[2] * q[3] - dq[3] * q[2],
                   dq[0] * q[2] - dq[1] * q[3] + dq[2] * q[0] + dq[3] * q[1],
                   dq[0] * q[3] + dq[1] * q[2] - dq[2] * q[1] + dq[3] * q[0]};
    memcpy(q, r, sizeof r);
    quat_normalize_d(q);
}

/* Shepperd: unit quaternion (w >= 0) of a rotation matrix. */
static void mat_to_quat_d(const double m[9], double q[4])
{
    double tr = m[0] + m[4] + m[8];
    if (tr > 0) {
        double s = sqrt(tr + 1) * 2;
        q[0] = s / 4;
        q[1] = (m[7] - m[5]) / s;
        q[2] = (m[2] - m[6]) / s;
        q[3] = (m[3] - m[1]) / s;
    } else if (m[0] > m[4] && m[0] > m[8]) {
        double s = sqrt(1 + m[0] - m[4] - m[8]) * 2;
        q[0] = (m[7] - m[5]) / s;
        q[1] = s / 4;
        q[2] = (m[1] + m[3]) / s;
        q[3] = (m[2] + m[6]) / s;
    } else if (m[4] > m[8]) {
        double s = sqrt(1 + m[4] - m[0] - m[8]) * 2;
        q[0] = (m[2] - m[6]) / s;
        q[1] = (m[1] + m[3]) / s;
        q[2] = s / 4;
        q[3] = (m[5] + m[7]) / s;
    } else {
        double s = sqrt(1 + m[8] - m[0] - m[4]) * 2;
        q[0] = (m[3] - m[1]) / s;
        q[1] = (m[2] + m[6]) / s;
        q[2] = (m[5] + m[7]) / s;
        q[3] = s / 4;
    }
    quat_normalize_d(q);
}

/* ---- projection ----------------------------------------------------------- */

/* uv of camera point c; J (optional) = d(u, v)/dc, 2 x 3 row-major.
 * Points at or behind the camera are clamped to 1 mm in front of it. */
void fmt__project_d(const fmt__cam *cam, const double c[3], double uv[2], double J[6])
{
    double zp = -c[2];
    if (zp < 0.1)
        zp = 0.1;
    double iz = 1.0 / zp;
    uv[0] = cam->cx + cam->f * c[0] * iz;
    uv[1] = cam->cy - cam->f * c[1] * iz;
    if (J) {
        J[0] = cam->f * iz;
        J[1] = 0;
        J[2] = cam->f * c[0] * iz * iz;
        J[3] = 0;
        J[4] = -cam->f * iz;
        J[5] = -cam->f * c[1] * iz * iz;
    }
}

/* ---- per-shot solve (Eq. 4 and the alternation's steps a and c) ---------- */

/* Model points of a shot for expression a: P = ub0 + sum a_j gex_j. */
void fmt__shot_points(const fmt__shot *s, int L, int ne, const double *a, double *P)
{
    memcpy(P, s->ub0, (size_t)L * 3 * sizeof *P);
    for (int j = 0; j < ne; j++) {
        if (a[j] == 0)
            continue;
        const double *d = s->gex + (size_t)j * L * 3;
        for (int i = 0; i < L * 3; i++)
            P[i] += a[j] * d[i];
    }
}

/* Squared landmark error of a shot at pose (q, T), points P. res (optional):
 * per-point distance. */
double fmt__shot_data_energy(const fmt__cam *cam, int L, const double *P, const double q[4],
                               const double T[3], const float *lm, double *res)
{
    double R[9], e = 0;
    fmt__quat_to_mat_d(q, R);
    for (int l = 0; l < L; l++) {
        const double *p = P + 3 * l;
        double c[3], uv[2];
        for (int r = 0; r < 3; r++)
            c[r] = R[3 * r] * p[0] + R[3 * r + 1] * p[1] + R[3 * r + 2] * p[2] + T[r];
        fmt__project_d(cam, c, uv, NULL);
        double du = uv[0] - lm[2 * l], dv = uv[1] - lm[2 * l + 1];
        e += du * du + dv * dv;
        if (res)
            res[l] = sqrt(du * du + dv * dv);
    }
    return e;
}

void fmt__update_ridge_centre(fmt__ctx *c)
{
    int n = 0;
    for (int j = 0; j < c->ne; j++)
        c->abar[j] = 0;
    if (!c->ridge_to_mean)
        return;
    for (int i = 0; i < c->n_shots; i++) {
        const fmt__shot *s = &c->shots[i];
        if (s->prior_known)
            continue;
        for (int j = 0; j < c->ne; j++)
            c->abar[j] += s->a[j];
        n++;
    }
    for (int j = 0; j < c->ne; j++)
        c->abar[j] = n ? c->abar[j] / n : 0.0;
}

double fmt__shot_prior_energy(const fmt__ctx *c, const fmt__shot *s, const double *a)
{
    double e = 0;
    for (int j = 0; j < c->ne; j++) {
        if (s->prior_known) {
            double d = a[j] - s->astar[j];
            e += c->lam_e * d * d;
        } else {
            double d = a[j] - c->abar[j];
            e += c->lam_r * d * d;
        }
    }
    return e;
}

double fmt__shot_energy(const fmt__ctx *c, fmt__shot *s, const fmt__cam *cam)
{
    fmt__shot_points(s, c->L, c->ne, s->a, c->P);
    return fmt__shot_data_energy(cam, c->L, c->P, s->q, s->T, s->lm2d, NULL) +
           fmt__shot_prior_energy(c, s, s->a);
}

/*
 * Levenberg-Marquardt on a shot: the pose (6, when do_pose) and/or the
 * expression (n_expr in [0, 1], when do_expr), for at most iters iterations.
 * Returns the final energy.
 */
double fmt__shot_solve(const fmt__ctx *c, fmt__shot *s, const fmt__cam *cam, int do_pose,
                       int do_expr, int iters)
{
    const int L = c->L, ne = c->ne;
    const int np = do_pose ? 6 : 0, nx = do_expr ? ne : 0, n = np + nx;
    double *J = c->J, *H = c->H, *g = c->g, *P = c->P;
    double lo[FMT_FIT_MAXVAR], hi[FMT_FIT_MAXVAR], dx[FMT_FIT_MAXVAR];
    double qn[4], Tn[3], an[FMT_MAX_EXPR_FIT];
    double mu = 1e-4;
    fmt__shot_points(s, L, ne, s->a, P);
    double e = fmt__shot_data_energy(cam, L, P, s->q, s->T, s->lm2d, NULL) + fmt__shot_prior_energy(c, s, s->a);
    if (n == 0)
        return e;
    for (int it = 0; it < iters; it++) {
        double R[9];
        fmt__quat_to_mat_d(s->q, R);
        /* Jacobian rows (2 per landmark) and residuals. */
        double *r = c->r;
        for (int l = 0; l < L; l++) {
            double rp[3], cc[3], Jp[6];
            fmt__posed_residual(cam, R, s->T, P + 3 * l, s->lm2d + 2 * l, rp, cc, Jp, r + 2 * l);
            double *j0 = J + (size_t)(2 * l) * n, *j1 = j0 + n;
            if (do_pose)
                fmt__jac_pose(rp, Jp, j0, j1);
            if (do_expr) {
                for (int j = 0; j < ne; j++) {
                    const double *d = s->gex + (size_t)j * L * 3 + 3 * l;
                    fmt__jac_dir(R, Jp, d, &j0[np + j], &j1[np + j]);
                }
            }
        }
        /* Normal equations. */
        for (int i = 0; i < n; i++) {
            g[i] = 0;
            for (int j = i; j < n; j++)
                H[i * n + j] = 0;
        }
        for (int row = 0; row < 2 * L; row++) {
            const double *jr = J + (size_t)row * n;
            double rv = r[row];
            for (int i = 0; i < n; i++) {
                double ji = jr[i];
                if (ji == 0)
                    continue;
                g[i] += ji * rv;
                for (int j = i; j < n; j++)
                    H[i * n + j] += ji * jr[j];
            }
        }
        if (do_expr) {
            for (int j = 0; j < ne; j++) {
                double lam = s->prior_known ? c->lam_e : c->lam_r;
                double target = s->prior_known ? s->astar[j] : c->abar[j];
                H[(np + j) * n + np + j] += lam;
                g[np + j] += lam * (s->a[j] - target);
            }
        }
        for (int i = 0; i < n; i++)
            for (int j = 0; j < i; j++)
                H[i * n + j] = H[j * n + i];
        double gnorm = 0;
        for (int i = 0; i < n; i++)
            gnorm += g[i] * g[i];
        if (gnorm < 1e-24)
            break;
        for (int i = 0; i < np; i++) {
            lo[i] = -HUGE_VAL;
            hi[i] = HUGE_VAL;
        }
        for (int j = 0; j < nx; j++) {
            lo[np + j] = -s->a[j];
            hi[np + j] = 1.0 - s->a[j];
        }
        int accepted = 0;
        for (int tries = 0; tries < 8 && !accepted; tries++) {
            memcpy(c->H2, H, (size_t)n * n * sizeof *H);
            for (int i = 0; i < n; i++)
                c->H2[i * n + i] += mu * (H[i * n + i] + 1e-9);
            for (int i = 0; i < n; i++)
                dx[i] = 0;
            if (fmt__boxqp(n, c->H2, g, lo, hi, dx, c->qpwork) != 0) {
                mu *= 10;
                continue;
            }
            memcpy(qn, s->q, sizeof qn);
            memcpy(Tn, s->T, sizeof Tn);
            memcpy(an, s->a, (size_t)ne * sizeof *an);
            if (do_pose) {
                fmt__quat_rotate_by(qn, dx);
                for (int k = 0; k < 3; k++)
                    Tn[k] += dx[3 + k];
            }
            for (int j = 0; j < nx; j++) {
                double v = an[j] + dx[np + j];
                an[j] = v < 0 ? 0 : v > 1 ? 1 : v;
            }
            fmt__shot_points(s, L, ne, an, c->P2);
            double en = fmt__shot_data_energy(cam, L, c->P2, qn, Tn, s->lm2d, NULL) +
                        fmt__shot_prior_energy(c, s, an);
            if (en <= e) {
                double de = e - en;
                memcpy(s->q, qn, sizeof qn);
                memcpy(s->T, Tn, sizeof Tn);
                memcpy(s->a, an, (size_t)ne * sizeof *an);
                memcpy(P, c->P2, (size_t)L * 3 * sizeof *P);
                e = en;
                mu = mu * 0.3 < 1e-9 ? 1e-9 : mu * 0.3;
                accepted = 1;
                if (de <= 1e-10 * (e + 1e-12))
                    return e;
            } else {
                mu *= 10;
            }
        }
        if (!accepted)
            break;
    }
    return e;
}

/* ---- initialization --------------------------------------------------------- */

/* Weak-perspective pose of points P (L x 3) from the landmarks: an affine
 * camera fitted by least squares, its rows orthonormalized. */
void fmt__init_pose(const fmt__cam *cam, int L, const double *P, const float *lm, double q[4],
                    double T[3])
{
    /* Solve [X Y Z 1] m = u' for each image axis: 4 x 4 normal equations. */
    double A[16] = {0}, bu[4] = {0}, bv[4] = {0};
    for (int l = 0; l < L; l++) {
        double row[4] = {P[3 * l], P[3 * l + 1], P[3 * l + 2], 1};
        double u = lm[2 * l] - cam->cx, v = -(lm[2 * l + 1] - cam->cy);
        for (int i = 0; i < 4; i++) {
            bu[i] += row[i] * u;
            bv[i] += row[i] * v;
            for (int j = 0; j < 4; j++)
                A[i * 4 + j] += row[i] * row[j];
        }
    }
    double A2[16];
    memcpy(A2, A, sizeof A);
    q[0] = 1;
    q[1] = q[2] = q[3] = 0;
    int ok = fmt__chol_solve(4, A, bu) == 0 && fmt__chol_solve(4, A2, bv) == 0;
    double n1 = ok ? sqrt(bu[0] * bu[0] + bu[1] * bu[1] + bu[2] * bu[2]) : 0;
    double n2 = ok ? sqrt(bv[0] * bv[0] + bv[1] * bv[1] + bv[2] * bv[2]) : 0;
    if (!(n1 > 1e-9 && n2 > 1e-9)) {
        /* Degenerate: frontal, depth from the spread. */
        double cu = 0, cv = 0, su = 0, sm = 0, mx = 0, my = 0;
        for (int l = 0; l < L; l++) {
            cu += lm[2 * l];
            cv += lm[2 * l + 1];
            mx += P[3 * l];
            my += P[3 * l + 1];
        }
        cu /= L;
        cv /= L;
        mx /= L;
        my /= L;
        for (int l = 0; l < L; l++) {
            su += (lm[2 * l] - cu) * (lm[2 * l] - cu) + (lm[2 * l + 1] - cv) * (lm[2 * l + 1] - cv);
            sm += (P[3 * l] - mx) * (P[3 * l] - mx) + (P[3 * l + 1] - my) * (P[3 * l + 1] - my);
        }
        double zp = (su > 0 && sm > 0) ? cam->f * sqrt(sm / su) : 60;
        T[2] = -zp;
        T[0] = (cu - cam->cx) * zp / cam->f - mx;
        T[1] = -(cv - cam->cy) * zp / cam->f - my;
        return;
    }
    double sc = 0.5 * (n1 + n2);
    double r1[3] = {bu[0] / n1, bu[1] / n1, bu[2] / n1};
    double r2[3] = {bv[0] / n2, bv[1] / n2, bv[2] / n2};
    /* Symmetric orthonormalization of r1, r2. */
    double d = r1[0] * r2[0] + r1[1] * r2[1] + r1[2] * r2[2];
    double a1[3], a2[3];
    for (int k = 0; k < 3; k++) {
        a1[k] = r1[k] - 0.5 * d * r2[k];
        a2[k] = r2[k] - 0.5 * d * r1[k];
    }
    double m1 = sqrt(a1[0] * a1[0] + a1[1] * a1[1] + a1[2] * a1[2]);
    double m2 = sqrt(a2[0] * a2[0] + a2[1] * a2[1] + a2[2] * a2[2]);
    for (int k = 0; k < 3; k++) {
        a1[k] /= m1;
        a2[k] /= m2;
    }
    double a3[3] = {a1[1] * a2[2] - a1[2] * a2[1], a1[2] * a2[0] - a1[0] * a2[2],
                    a1[0] * a2[1] - a1[1] * a2[0]};
    double R[9] = {a1[0], a1[1], a1[2], a2[0], a2[1], a2[2], a3[0], a3[1], a3[2]};
    mat_to_quat_d(R, q);
    fmt__quat_to_mat_d(q, R);
    double zp = cam->f / sc;
    T[2] = -zp;
    /* u' = sc * (R1 . p + Tx) => Tx = m[3] / sc (the affine fit's offset). */
    T[0] = bu[3] / sc;
    T[1] = bv[3] / sc;
    /* Depth of the points' centroid shifts the effective distance. */
    double cz = 0;
    for (int l = 0; l < L; l++)
        cz += R[6] * P[3 * l] + R[7] * P[3 * l + 1] + R[8] * P[3 * l + 2];
    T[2] -= cz / L;
}

/* ---- context ------------------------------------------------------------------ */

/* Fill the shot's generic bases at landmark k from surface point lm. */
static void shot_set_point(const fmt__ctx *c, fmt__shot *s, int k, const fmf_landmark *lm)
{
    const fmf_face *f = c->face;
    const int L = c->L;
    const size_t stride = (size_t)f->n_verts * 3;
    s->lm[k] = *lm;
    if (c->tensor)
        return; /* the bases come from fmt__tensor_refresh */
    double *gn = s->gneu + 3 * k;
    gn[0] = gn[1] = gn[2] = 0;
    for (int i = 0; i < c->nid; i++)
        s->gid[(size_t)i * L * 3 + 3 * k] = s->gid[(size_t)i * L * 3 + 3 * k + 1] =
            s->gid[(size_t)i * L * 3 + 3 * k + 2] = 0;
    for (int j = 0; j < c->ne; j++)
        s->gex[(size_t)j * L * 3 + 3 * k] = s->gex[(size_t)j * L * 3 + 3 * k + 1] =
            s->gex[(size_t)j * L * 3 + 3 * k + 2] = 0;
    for (int t = 0; t < 3; t++) {
        double w = lm->w[t];
        if (w == 0)
            continue;
        size_t o = (size_t)lm->v[t] * 3;
        for (int d = 0; d < 3; d++)
            gn[d] += w * f->neutral[o + d];
        for (int i = 0; i < c->nid; i++)
            for (int d = 0; d < 3; d++)
                s->gid[(size_t)i * L * 3 + 3 * k + d] += w * f->id_basis[i * stride + o + d];
        for (int j = 0; j < c->ne; j++)
            for (int d = 0; d < 3; d++)
                s->gex[(size_t)j * L * 3 + 3 * k + d] += w * f->expr_basis[j * stride + o + d];
    }
}

/* ub0 = gneu + sum w_k gid_k (tensor mode: every basis, fit_tensor.c). */
void fmt__shot_update_ub0(const fmt__ctx *c, fmt__shot *s)
{
    const int L3 = c->L * 3;
    if (c->tensor) {
        fmt__tensor_refresh(c, s);
    } else {
        memcpy(s->ub0, s->gneu, (size_t)L3 * sizeof *s->ub0);
        for (int i = 0; i < c->nid; i++) {
            double w = c->wid[i];
            if (w == 0)
                continue;
            const double *b = s->gid + (size_t)i * L3;
            for (int t = 0; t < L3; t++)
                s->ub0[t] += w * b[t];
        }
    }
    for (int k = 0; k < c->L; k++)
        if (!c->face->landmarks[k].silhouette)
            for (int d = 0; d < 3; d++)
                s->ub0[3 * k + d] += c->lm_off[3 * k + d];
}

/* One Gauss-Newton step of the per-landmark offsets o_k of the user's neutral
 * (non-silhouette landmarks), poses and expressions held: each landmark is
 * independent, a 3 x 3 system of sum_i |Pi(R_i (p_ik + o_k) + T_i) - s_ik|^2 +
 * lam |o_k|^2. Then every shot's ub0 is refreshed. */
static void landmark_offset_step(fmt__ctx *c, const fmt__cam *cam, double lam)
{
    const int L = c->L;
    double *H = calloc((size_t)L * 9, sizeof *H), *g = calloc((size_t)L * 3, sizeof *g);
    double *P = malloc((size_t)L * 3 * sizeof *P);
    if (!H || !g || !P) {
        free(H);
        free(g);
        free(P);
        return;
    }
    for (int i = 0; i < c->n_shots; i++) {
        const fmt__shot *s = &c->shots[i];
        double R[9];
        fmt__quat_to_mat_d(s->q, R);
        fmt__shot_points(s, L, c->ne, s->a, P);
        for (int k = 0; k < L; k++) {
            const float *o = s->lm2d + 2 * k;
            if (c->face->landmarks[k].silhouette || !isfinite(o[0]) || !isfinite(o[1]))
                continue;
            const double *p = P + 3 * k;
            double cc[3], uv[2], Jp[6], J[6];
            for (int r = 0; r < 3; r++)
                cc[r] = R[3 * r] * p[0] + R[3 * r + 1] * p[1] + R[3 * r + 2] * p[2] + s->T[r];
            fmt__project_d(cam, cc, uv, Jp);
            for (int m = 0; m < 3; m++) {
                J[m] = Jp[0] * R[m] + Jp[1] * R[3 + m] + Jp[2] * R[6 + m];
                J[3 + m] = Jp[3] * R[m] + Jp[4] * R[3 + m] + Jp[5] * R[6 + m];
            }
            const double ru = uv[0] - o[0], rv = uv[1] - o[1];
            for (int a = 0; a < 3; a++) {
                g[3 * k + a] += J[a] * ru + J[3 + a] * rv;
                for (int b = 0; b < 3; b++)
                    H[9 * k + 3 * a + b] += J[a] * J[b] + J[3 + a] * J[3 + b];
            }
        }
    }
    for (int k = 0; k < L; k++) {
        if (c->face->landmarks[k].silhouette)
            continue;
        double *Hk = H + 9 * k, *gk = g + 3 * k;
        for (int a = 0; a < 3; a++) {
            Hk[4 * a] += lam;
            gk[a] = -(gk[a] + lam * c->lm_off[3 * k + a]);
        }
        if (fmt__chol_solve(3, Hk, gk) == 0)
            for (int a = 0; a < 3; a++)
                c->lm_off[3 * k + a] += gk[a];
    }
    free(H);
    free(g);
    free(P);
    for (int i = 0; i < c->n_shots; i++)
        fmt__shot_update_ub0(c, &c->shots[i]);
}

void fmt__refresh_shot(fmt__ctx *w, int i, void *arg)
{
    (void)arg;
    fmt__shot_update_ub0(w, &w->shots[i]);
}

static void *xcalloc(size_t n, size_t sz, int *fail)
{
    void *p = calloc(n ? n : 1, sz);
    if (!p)
        *fail = 1;
    return p;
}

void fmt__ctx_free(fmt__ctx *c)
{
    if (!c)
        return;
    if (c->shots)
        for (int i = 0; i < c->n_shots; i++) {
            fmt__shot *s = &c->shots[i];
            free(s->lm);
            free(s->gneu);
            free(s->gid);
            free(s->gex);
            free(s->ub0);
            free(s->a);
            free(s->astar);
        }
    free(c->shots);
    free(c->wid);
    free(c->wbar);
    free(c->eshot);
    fmt__workers_free(c);
    free(c->u0);
    free(c->du);
    free(c->Mlm);
    free(c->tscr);
    free(c->J);
    free(c->H);
    free(c->H2);
    free(c->g);
    free(c->r);
    free(c->P);
    free(c->P2);
    free(c->qpwork);
    fmt__sil_free(&c->sil);
    memset(c, 0, sizeof *c);
}

/* Allocate the context's work arrays and shots. */
int fmt__ctx_alloc(fmt__ctx *c, const fmf_face *face, int n_shots)
{
    int fail = 0;
    memset(c, 0, sizeof *c);
    c->face = face;
    c->L = face->n_landmarks;
    c->tensor = face->core_n_id > 0 && face->core && face->core_u_exp &&
                (face->n_id <= 0 || !face->id_basis);
    c->nid = c->tensor ? face->core_n_id : face->id_basis ? face->n_id : 0;
    c->cex = c->tensor ? face->core_n_expr : 0;
    c->ne = (face->expr_basis || c->tensor) ? face->n_expr : 0;
    c->n_shots = n_shots;
    const int L = c->L, n = 6 + c->ne;
    c->shots = xcalloc((size_t)n_shots, sizeof *c->shots, &fail);
    c->wid = xcalloc((size_t)c->nid, sizeof *c->wid, &fail);
    c->wbar = xcalloc((size_t)c->nid, sizeof *c->wbar, &fail);
    c->eshot = xcalloc((size_t)n_shots, sizeof *c->eshot, &fail);
    int nmax = n > c->nid ? n : c->nid;
    c->J = xcalloc((size_t)2 * L * nmax, sizeof *c->J, &fail);
    c->H = xcalloc((size_t)nmax * nmax, sizeof *c->H, &fail);
    c->H2 = xcalloc((size_t)nmax * nmax, sizeof *c->H2, &fail);
    c->g = xcalloc((size_t)nmax, sizeof *c->g, &fail);
    c->r = xcalloc((size_t)2 * L, sizeof *c->r, &fail);
    c->P = xcalloc((size_t)3 * L, sizeof *c->P, &fail);
    c->P2 = xcalloc((size_t)3 * L, sizeof *c->P2, &fail);
    c->qpwork = xcalloc((size_t)nmax * nmax + 4 * (size_t)nmax, sizeof *c->qpwork, &fail);
    if (fail)
        return -1;
    for (int i = 0; i < n_shots; i++) {
        fmt__shot *s = &c->shots[i];
        s->lm = xcalloc((size_t)L, sizeof *s->lm, &fail);
        s->gneu = xcalloc((size_t)L * 3, sizeof *s->gneu, &fail);
        s->gid = xcalloc((size_t)c->nid * L * 3, sizeof *s->gid, &fail);
        s->gex = xcalloc((size_t)c->ne * L * 3, sizeof *s->gex, &fail);
        s->ub0 = xcalloc((size_t)L * 3, sizeof *s->ub0, &fail);
        s->a = xcalloc((size_t)c->ne, sizeof *s->a, &fail);
        s->astar = xcalloc((size_t)c->ne, sizeof *s->astar, &fail);
        if (fail)
            return -1;
        for (int k = 0; k < L; k++)
            shot_set_point(c, s, k, &face->landmarks[k]);
        s->q[0] = 1;
    }
    if (c->tensor && fmt__tensor_init(c) != 0)
        return -1;
    return 0;
}

void fmt__shot_set_point(const fmt__ctx *c, fmt__shot *s, int k, const fmf_landmark *lm)
{
    shot_set_point(c, s, k, lm);
}

/* ---- the alternation steps ------------------------------------------------------ */

double fmt__total_energy(fmt__ctx *c, const fmt__cam *cam)
{
    double e = 0;
    for (int i = 0; i < c->n_shots; i++)
        e += fmt__shot_energy(c, &c->shots[i], cam);
    for (int k = 0; k < c->nid; k++) {
        double sg = (c->face->id_sigma && !c->tensor) ? c->face->id_sigma[k] : 1.0;
        if (!(sg > 0))
            sg = 1;
        double dw = c->wid[k] - c->wbar[k];
        e += c->lam_id * (dw / sg) * (dw / sg);
    }
    return e;
}

/* (b) identity: Gauss-Newton on the shared w_id over all shots, with the
 * Tikhonov prior (LAPACK dposv_). Keeps the step only if the energy drops. */
static int identity_step(fmt__ctx *c, const fmt__cam *cam, double e_before)
{
    const int nid = c->nid, L = c->L;
    if (nid == 0)
        return 0;
    double *H = calloc((size_t)nid * nid, sizeof *H), *g = calloc((size_t)nid, sizeof *g);
    double *Jr = calloc((size_t)2 * nid, sizeof *Jr);
    double *wold = malloc((size_t)nid * sizeof *wold);
    if (!H || !g || !Jr || !wold) {
        free(H);
        free(g);
        free(Jr);
        free(wold);
        return -1;
    }
    if (c->tensor) /* gid depends on the expressions, just solved */
        fmt__par_for(c, fmt__refresh_shot, NULL);
    for (int si = 0; si < c->n_shots; si++) {
        fmt__shot *s = &c->shots[si];
        double R[9];
        fmt__quat_to_mat_d(s->q, R);
        fmt__shot_points(s, L, c->ne, s->a, c->P);
        for (int l = 0; l < L; l++) {
            const double *p = c->P + 3 * l;
            double cc[3], uv[2], Jp[6];
            for (int k = 0; k < 3; k++)
                cc[k] = R[3 * k] * p[0] + R[3 * k + 1] * p[1] + R[3 * k + 2] * p[2] + s->T[k];
            fmt__project_d(cam, cc, uv, Jp);
            double r0 = uv[0] - s->lm2d[2 * l], r1 = uv[1] - s->lm2d[2 * l + 1];
            for (int i = 0; i < nid; i++) {
                const double *d = s->gid + (size_t)i * L * 3 + 3 * l;
                fmt__jac_dir(R, Jp, d, &Jr[i], &Jr[nid + i]);
            }
            for (int i = 0; i < nid; i++) {
                g[i] += Jr[i] * r0 + Jr[nid + i] * r1;
                for (int j = 0; j < nid; j++)
                    H[i * nid + j] += Jr[i] * Jr[j] + Jr[nid + i] * Jr[nid + j];
            }
        }
    }
    for (int k = 0; k < nid; k++) {
        double sg = (c->face->id_sigma && !c->tensor) ? c->face->id_sigma[k] : 1.0;
        if (!(sg > 0))
            sg = 1;
        H[k * nid + k] += c->lam_id / (sg * sg);
        g[k] += c->lam_id * (c->wid[k] - c->wbar[k]) / (sg * sg);
        g[k] = -g[k];
    }
    int info = 0, one = 1, nn = nid;
    dposv_("U", &nn, &one, H, &nn, g, &nn, &info);
    int rc = 0;
    if (info != 0) {
        rc = -1;
    } else {
        memcpy(wold, c->wid, (size_t)nid * sizeof *wold);
        double step = 1.0;
        for (int tries = 0; tries < 6; tries++) {
            for (int k = 0; k < nid; k++)
                c->wid[k] = wold[k] + step * g[k];
            c->id_version++;
            fmt__par_for(c, fmt__refresh_shot, NULL);
            if (fmt__total_energy(c, cam) <= e_before)
                break;
            step *= 0.5;
            if (tries == 5) {
                memcpy(c->wid, wold, (size_t)nid * sizeof *wold);
                c->id_version++;
                fmt__par_for(c, fmt__refresh_shot, NULL);
            }
        }
    }
    free(H);
    free(g);
    free(Jr);
    free(wold);
    return rc;
}

typedef struct profile_arg {
    fmt__cam cam;
    double ratio;       /* f / f_cur */
    double (*poses)[7]; /* NULL or the re-solved poses */
    double *e;          /* per-shot energies */
} profile_arg;

static void profile_shot(fmt__ctx *w, int i, void *arg)
{
    profile_arg *a = arg;
    fmt__shot *s = &w->shots[i];
    double q0[4], T0[3];
    memcpy(q0, s->q, sizeof q0);
    memcpy(T0, s->T, sizeof T0);
    for (int k = 0; k < 3; k++)
        s->T[k] *= a->ratio;
    a->e[i] = fmt__shot_solve(w, s, &a->cam, 1, 0, 6);
    if (a->poses) {
        memcpy(a->poses[i], s->q, 4 * sizeof(double));
        memcpy(a->poses[i] + 4, s->T, 3 * sizeof(double));
    }
    memcpy(s->q, q0, sizeof q0);
    memcpy(s->T, T0, sizeof T0);
}

/* Profile energy at focal f: every shot's pose re-solved (warm start from the
 * poses at the current focal, translation scaled by f / f_cur). */
static double focal_profile(fmt__ctx *c, double f, double f_cur, int width, int height,
                            double (*poses)[7])
{
    profile_arg a = {{f, 0.5 * (width - 1), 0.5 * (height - 1)}, f / f_cur, poses, c->eshot};
    fmt__par_for(c, profile_shot, &a);
    double e = 0;
    for (int i = 0; i < c->n_shots; i++)
        e += a.e[i];
    return e;
}

/* (d) focal: golden-section search of log f on [f/span, f*span] within
 * [fmin, fmax]. Returns the new focal; the poses are re-solved for it. */
static double focal_step(fmt__ctx *c, double f, double span, double fmin, double fmax, int width,
                         int height)
{
    double lo = log(f / span), hi = log(f * span);
    if (lo < log(fmin))
        lo = log(fmin);
    if (hi > log(fmax))
        hi = log(fmax);
    if (!(hi > lo))
        return f;
    const double gr = 0.5 * (sqrt(5.0) - 1);
    double x1 = hi - gr * (hi - lo), x2 = lo + gr * (hi - lo);
    double f1 = focal_profile(c, exp(x1), f, width, height, NULL);
    double f2 = focal_profile(c, exp(x2), f, width, height, NULL);
    for (int it = 0; it < 40 && hi - lo > 2e-5; it++) {
        if (f1 < f2) {
            hi = x2;
            x2 = x1;
            f2 = f1;
            x1 = hi - gr * (hi - lo);
            f1 = focal_profile(c, exp(x1), f, width, height, NULL);
        } else {
            lo = x1;
            x1 = x2;
            f1 = f2;
            x2 = lo + gr * (hi - lo);
            f2 = focal_profile(c, exp(x2), f, width, height, NULL);
        }
    }
    double fb = exp(f1 < f2 ? x1 : x2), eb = f1 < f2 ? f1 : f2;
    /* The profile at the current focal (poses re-solved too) for comparison. */
    double ecur = focal_profile(c, f, f, width, height, NULL);
    if (!(eb < ecur))
        return f;
    double (*poses)[7] = malloc((size_t)c->n_shots * sizeof *poses);
    if (!poses)
        return f;
    focal_profile(c, fb, f, width, height, poses);
    for (int i = 0; i < c->n_shots; i++) {
        memcpy(c->shots[i].q, poses[i], 4 * sizeof(double));
        memcpy(c->shots[i].T, poses[i] + 4, 3 * sizeof(double));
    }
    free(poses);
    return fb;
}

/* ---- the fit ---------------------------------------------------------------------- */

/* Start values: identity 0, expressions at their priors, the model's landmark
 * points, and per shot a weak-perspective pose refined by Gauss-Newton. */
static void init_shot(fmt__ctx *w, int i, void *arg)
{
    const fmt__cam *cam = arg;
    fmt__shot *s = &w->shots[i];
    for (int k = 0; k < w->L; k++)
        fmt__shot_set_point(w, s, k, &w->face->landmarks[k]);
    for (int j = 0; j < w->ne; j++)
        s->a[j] = s->astar[j];
    fmt__shot_update_ub0(w, s);
    fmt__shot_points(s, w->L, w->ne, s->a, w->P);
    fmt__init_pose(cam, w->L, w->P, s->lm2d, s->q, s->T);
    fmt__shot_solve(w, s, cam, 1, 0, 20);
}

static void init_state(fmt__ctx *c, const fmt__cam *cam)
{
    for (int k = 0; k < c->nid; k++)
        c->wid[k] = c->wbar[k];
    c->id_version++;
    fmt__par_for(c, init_shot, (void *)cam);
}

typedef struct step_arg {
    const fmt__cam *cam;
    int use_sil, do_pose, do_expr, iters;
} step_arg;

/* One shot's step: silhouette re-selection (use_sil), then LM on the pose
 * and / or the expressions. */
static void step_shot(fmt__ctx *w, int i, void *arg)
{
    const step_arg *a = arg;
    fmt__shot *s = &w->shots[i];
    if (a->use_sil)
        fmt__sil_update(w, s, a->cam);
    fmt__shot_solve(w, s, a->cam, a->do_pose, a->do_expr, a->iters);
}

/* Set shot s's landmark points to lm (L entries), refreshing the bases of
 * the ones that change. */
static void shot_set_points(fmt__ctx *w, fmt__shot *s, const fmf_landmark *lm)
{
    int changed = 0;
    for (int k = 0; k < w->L; k++)
        if (memcmp(s->lm[k].v, lm[k].v, sizeof lm[k].v) ||
            memcmp(s->lm[k].w, lm[k].w, sizeof lm[k].w)) {
            fmt__shot_set_point(w, s, k, &lm[k]);
            changed = 1;
        }
    if (changed)
        fmt__shot_update_ub0(w, s);
}

/* Eq. 4 for one shot, from two starts: where the fit left it, and its
 * expression reset to the prior (a*, or 0 for '-') with the same pose and
 * the model's own landmark points. A shot can end in a local minimum where
 * slid contour points and small stray coefficients stand in for a little head
 * rotation; the second start, solved first with fixed points and then with
 * sliding, usually is in the right basin. The lower energy wins. */
static void eq4_shot(fmt__ctx *w, int i, void *arg)
{
    const step_arg *a = arg;
    fmt__shot *s = &w->shots[i];
    const int ne = w->ne, L = w->L;
    fmf_landmark *lm1 = malloc((size_t)L * sizeof *lm1);
    if (a->use_sil)
        fmt__sil_update(w, s, a->cam);
    double q0[4], T0[3], q1[4], T1[3], a1[FMT_MAX_EXPR_FIT];
    memcpy(q0, s->q, sizeof q0);
    memcpy(T0, s->T, sizeof T0);
    double e1 = fmt__shot_solve(w, s, a->cam, 1, 1, a->iters);
    if (!lm1)
        return;
    memcpy(q1, s->q, sizeof q1);
    memcpy(T1, s->T, sizeof T1);
    memcpy(a1, s->a, (size_t)ne * sizeof *a1);
    memcpy(lm1, s->lm, (size_t)L * sizeof *lm1);
    memcpy(s->q, q0, sizeof q0);
    memcpy(s->T, T0, sizeof T0);
    memcpy(s->a, s->astar, (size_t)ne * sizeof *s->a);
    shot_set_points(w, s, w->face->landmarks);
    fmt__shot_solve(w, s, a->cam, 1, 0, a->iters);
    double e2 = fmt__shot_solve(w, s, a->cam, 1, 1, a->iters);
    if (a->use_sil) {
        fmt__sil_update(w, s, a->cam);
        e2 = fmt__shot_solve(w, s, a->cam, 1, 1, a->iters);
    }
    if (!(e2 < e1)) {
        memcpy(s->q, q1, sizeof q1);
        memcpy(s->T, T1, sizeof T1);
        memcpy(s->a, a1, (size_t)ne * sizeof *a1);
        shot_set_points(w, s, lm1);
    }
    free(lm1);
}

/* The alternation of Eq. 1: (a) poses with silhouette re-selection, (c)
 * expressions, (b) identity, (d) focal when fit_focal, until the relative
 * decrease of the energy is below p->rel_tol or max_iter. Returns the
 * iterations done; the final energy in *e_out. */
static int alternate(fmt__ctx *c, fmt__cam *cam, const fmt_fit_params *p, int max_iter,
                     int fit_focal, int use_sil, double fmin, double fmax, double *e_out)
{
    const int ns = c->n_shots;
    const int width = (int)lround(2 * cam->cx + 1), height = (int)lround(2 * cam->cy + 1);
    double e = fmt__total_energy(c, cam), e_prev = e;
    double span = 1.3;
    int it;
    for (it = 0; it < max_iter; it++) {
        step_arg pose = {cam, use_sil, 1, 0, 8}, expr = {cam, 0, 0, 1, 4};
        fmt__par_for(c, step_shot, &pose);
        fmt__par_for(c, step_shot, &expr);
        fmt__update_ridge_centre(c);
        e = fmt__total_energy(c, cam);
        identity_step(c, cam, e);
        fmt__tensor_gauge(c);
        if (fit_focal) {
            double fn = focal_step(c, cam->f, span, fmin, fmax, width, height);
            double ch = fabs(log(fn / cam->f));
            cam->f = fn;
            span = 1.0 + 3.0 * ch;
            if (span < 1.02)
                span = 1.02;
            if (span > 1.3)
                span = 1.3;
        }
        e = fmt__total_energy(c, cam);
        if (p->verbose)
            fprintf(stderr, "fit: iteration %d: energy %.6g (rms %.3f px), focal %.1f\n", it + 1, e,
                    sqrt(e / (ns * c->L)), cam->f);
        double floor_e = 1e-10 * ns * c->L;
        if (it > 0 && e_prev - e <= p->rel_tol * e_prev + floor_e) {
            it++;
            break;
        }
        e_prev = e;
    }
    *e_out = e;
    return it;
}


/* 1: usable; 0: bad model (FM_E_ARG). */
static int check_face(const fmf_face *face, char *err, size_t err_size)
{
    if (!face || !face->neutral || face->n_verts <= 0) {
        set_err(err, err_size, "fit: the face model has no vertices");
        return 0;
    }
    if (face->n_landmarks < 6 || !face->landmarks) {
        set_err(err, err_size, "fit: the face model has %d landmarks (need at least 6)",
                (int)face->n_landmarks);
        return 0;
    }
    if (face->n_expr > FMT_MAX_EXPR_FIT || face->n_expr < 0) {
        set_err(err, err_size, "fit: %d expressions (at most %d)", (int)face->n_expr,
                FMT_MAX_EXPR_FIT);
        return 0;
    }
    int tensor = face->core_n_id > 0 && (face->n_id <= 0 || !face->id_basis);
    if (tensor && (!face->core || !face->core_u_exp || face->core_n_expr < 1)) {
        set_err(err, err_size, "fit: the face model's core tensor is incomplete");
        return 0;
    }
    if (face->n_expr > 0 && !face->expr_basis && !tensor) {
        set_err(err, err_size, "fit: the face model has no expression basis");
        return 0;
    }
    /* With a linear identity basis too, the linear basis is used. */
    if (face->n_id > 0 && !face->id_basis) {
        set_err(err, err_size, "fit: the face model has n_id = %d but no identity basis",
                (int)face->n_id);
        return 0;
    }
    for (int k = 0; k < face->n_landmarks; k++)
        for (int t = 0; t < 3; t++)
            if (face->landmarks[k].v[t] < 0 || face->landmarks[k].v[t] >= face->n_verts) {
                set_err(err, err_size, "fit: landmark %d refers to vertex %d of %d", k,
                        (int)face->landmarks[k].v[t], (int)face->n_verts);
                return 0;
            }
    return 1;
}

static int fill_result(const fmt__ctx *c, const fmt__cam *cam, fmt_fit_result *out)
{
    const fmf_face *face = c->face;
    const int L = c->L, ne = c->ne, nid = c->nid, ns = c->n_shots, dim = ne + 7;
    const size_t nv3 = (size_t)face->n_verts * 3;
    int fail = 0;
    out->n_shots = ns;
    out->n_landmarks = L;
    out->n_expr = ne;
    out->n_id = nid;
    out->n_verts = face->n_verts;
    out->focal = (float)cam->f;
    out->w_id = xcalloc((size_t)nid, sizeof(float), &fail);
    out->x = xcalloc((size_t)ns * dim, sizeof(float), &fail);
    out->point_res = xcalloc((size_t)ns * L, sizeof(float), &fail);
    out->shot_res = xcalloc((size_t)ns, sizeof(float), &fail);
    out->point_mean = xcalloc((size_t)L, sizeof(float), &fail);
    out->shot_lm = xcalloc((size_t)ns * L, sizeof(fmf_landmark), &fail);
    out->B0 = xcalloc(nv3, sizeof(float), &fail);
    out->deltas = xcalloc((size_t)ne * nv3, sizeof(float), &fail);
    out->lm_b0 = xcalloc((size_t)L * 3, sizeof(float), &fail);
    out->lm_deltas = xcalloc((size_t)ne * L * 3, sizeof(float), &fail);
    out->lm_offset = xcalloc((size_t)L * 3, sizeof(float), &fail);
    double *res = xcalloc((size_t)L, sizeof(double), &fail);
    double *P = xcalloc((size_t)L * 3, sizeof(double), &fail);
    if (fail) {
        free(res);
        free(P);
        return -1;
    }
    for (int k = 0; k < nid; k++)
        out->w_id[k] = (float)c->wid[k];
    double tot = 0;
    for (int i = 0; i < ns; i++) {
        const fmt__shot *s = &c->shots[i];
        float *x = out->x + (size_t)i * dim;
        for (int j = 0; j < ne; j++)
            x[j] = (float)s->a[j];
        double q[4];
        memcpy(q, s->q, sizeof q);
        quat_normalize_d(q);
        for (int k = 0; k < 4; k++)
            x[ne + k] = (float)q[k];
        for (int k = 0; k < 3; k++)
            x[ne + 4 + k] = (float)s->T[k];
        fmt__shot_points(s, L, ne, s->a, P);
        fmt__shot_data_energy(cam, L, P, s->q, s->T, s->lm2d, res);
        double sr = 0;
        for (int l = 0; l < L; l++) {
            out->point_res[(size_t)i * L + l] = (float)res[l];
            out->point_mean[l] += (float)(res[l] / ns);
            sr += res[l];
        }
        out->shot_res[i] = (float)(sr / L);
        tot += sr;
        memcpy(out->shot_lm + (size_t)i * L, s->lm, (size_t)L * sizeof *s->lm);
    }
    out->mean_res = (float)(tot / ((double)ns * L));
    if (c->tensor) {
        /* Eq. 3 as written: B_j = C x2 w x3 u_j, deltas B_j - B_0. */
        double *ex = malloc(((size_t)ne * 3 + 1) * sizeof *ex);
        if (!ex) {
            free(res);
            free(P);
            return -1;
        }
        for (int v = 0; v < face->n_verts; v++) {
            double b0[3];
            fmt__tensor_vertex(c, v, b0, ex);
            for (int d = 0; d < 3; d++) {
                out->B0[(size_t)v * 3 + d] = (float)b0[d];
                for (int j = 0; j < ne; j++)
                    out->deltas[(size_t)j * nv3 + (size_t)v * 3 + d] = (float)ex[3 * j + d];
            }
        }
        free(ex);
    }
    /* Eq. 3 for a linear identity basis: B0 = neutral + sum w id, deltas = expr. */
    for (size_t t = 0; t < nv3 && !c->tensor; t++) {
        double v = face->neutral[t];
        for (int k = 0; k < nid; k++)
            v += c->wid[k] * face->id_basis[(size_t)k * nv3 + t];
        out->B0[t] = (float)v;
    }
    if (ne > 0 && !c->tensor)
        memcpy(out->deltas, face->expr_basis, (size_t)ne * nv3 * sizeof(float));
    for (int k = 0; k < L; k++) {
        const fmf_landmark *lm = &face->landmarks[k];
        if (!lm->silhouette)
            for (int d = 0; d < 3; d++)
                out->lm_b0[3 * k + d] = out->lm_offset[3 * k + d] = (float)c->lm_off[3 * k + d];
        for (int t = 0; t < 3; t++) {
            if (lm->w[t] == 0)
                continue;
            size_t o = (size_t)lm->v[t] * 3;
            for (int d = 0; d < 3; d++) {
                out->lm_b0[3 * k + d] += lm->w[t] * out->B0[o + d];
                for (int j = 0; j < ne; j++)
                    out->lm_deltas[((size_t)j * L + k) * 3 + d] +=
                        lm->w[t] * out->deltas[(size_t)j * nv3 + o + d];
            }
        }
    }
    free(res);
    free(P);
    return 0;
}

fm_status fmt_fit(const fmf_face *face, int n_shots, const fmt_fit_shot *shots, int width,
                  int height, float focal, const fmt_fit_params *p, fmt_fit_result *out, char *err,
                  size_t err_size)
{
    fmt_fit_params defp;
    if (!p) {
        fmt_fit_params_default(&defp);
        p = &defp;
    }
    if (!out) {
        set_err(err, err_size, "fit: no result");
        return FM_E_ARG;
    }
    fmt_fit_result_free(out);
    if (!check_face(face, err, err_size))
        return FM_E_ARG;
    if (n_shots < 1 || !shots || width < 2 || height < 2) {
        set_err(err, err_size, "fit: need at least one shot and an image of at least 2x2 (got %d "
                               "shots, %dx%d)",
                n_shots, width, height);
        return FM_E_ARG;
    }
    for (int i = 0; i < n_shots; i++) {
        if (!shots[i].landmarks) {
            set_err(err, err_size, "fit: shot %d has no landmarks", i);
            return FM_E_ARG;
        }
        for (int k = 0; k < 2 * face->n_landmarks; k++)
            if (!isfinite(shots[i].landmarks[k])) {
                set_err(err, err_size, "fit: shot %d landmark %d is not a finite number", i,
                        k / 2);
                return FM_E_ARG;
            }
        if (shots[i].prior_known && shots[i].expr_prior)
            for (int j = 0; j < face->n_expr; j++)
                if (!(shots[i].expr_prior[j] >= 0 && shots[i].expr_prior[j] <= 1)) {
                    set_err(err, err_size, "fit: shot %d expression prior %d is %g, not in [0, 1]",
                            i, j, (double)shots[i].expr_prior[j]);
                    return FM_E_ARG;
                }
    }
    fmt__ctx c;
    if (fmt__ctx_alloc(&c, face, n_shots) != 0) {
        fmt__ctx_free(&c);
        set_err(err, err_size, "fit: out of memory");
        return FM_E_NOMEM;
    }
    c.lam_id = p->id_prior;
    c.lam_e = p->expr_prior;
    c.lam_r = p->expr_ridge;
    c.ridge_to_mean = p->expr_ridge_to_mean;
    const double big = width > height ? width : height;
    double f = focal > 0 ? focal : big;
    double fmin = p->focal_min > 0 ? p->focal_min : 0.4 * big;
    double fmax = p->focal_max > 0 ? p->focal_max : 4.0 * big;
    if (f < fmin)
        f = fmin;
    if (f > fmax)
        f = fmax;
    fmt__cam cam = {f, 0.5 * (width - 1), 0.5 * (height - 1)};
    for (int i = 0; i < n_shots; i++) {
        fmt__shot *s = &c.shots[i];
        s->lm2d = shots[i].landmarks;
        s->prior_known = shots[i].prior_known;
        for (int j = 0; j < c.ne; j++)
            s->astar[j] = (s->prior_known && shots[i].expr_prior) ? shots[i].expr_prior[j] : 0.0;
    }
    int use_sil = p->silhouette && fmt__sil_init(&c, p->sil_radius) > 0;
    /* Threads for the per-shot loops; without them (no memory) it runs serially. */
    if (fmt__workers_init(&c, p->threads > 0 ? p->threads : fmt__default_threads()) != 0)
        c.n_workers = 0;
    if (p->verbose)
        fprintf(stderr, "fit: %d shots, %d landmarks, %d expressions, %d identity modes%s\n",
                n_shots, c.L, c.ne, c.nid, use_sil ? ", sliding silhouettes" : "");
    double e;
    if (p->fit_focal && p->focal_scan > 1) {
        /* The energy has several basins along the focal (face depth, distance
         * and identity trade off): a short fixed-focal fit at focals spread
         * log-uniformly over the range picks the start. */
        double best_e = HUGE_VAL, best_f = f;
        double lo = 0.6 * big > fmin ? 0.6 * big : fmin, hi = 3.0 * big < fmax ? 3.0 * big : fmax;
        for (int k = 0; k <= p->focal_scan; k++) {
            double fc = k < p->focal_scan
                            ? exp(log(lo) + (log(hi) - log(lo)) * k / (p->focal_scan - 1))
                            : (focal > 0 ? f : -1);
            if (fc <= 0)
                continue;
            cam.f = fc;
            init_state(&c, &cam);
            alternate(&c, &cam, p, p->scan_iter, 0, use_sil, fmin, fmax, &e);
            if (p->verbose)
                fprintf(stderr, "fit: focal scan %.1f: energy %.6g\n", fc, e);
            if (e < best_e) {
                best_e = e;
                best_f = fc;
            }
        }
        cam.f = best_f;
    }
    init_state(&c, &cam);
    int it = alternate(&c, &cam, p, p->max_iter, p->fit_focal, use_sil, fmin, fmax, &e);
    /* Polish: all of Eq. 1's unknowns at once (fit_joint.c). */
    e = fmt__joint_refine(&c, &cam, p->fit_focal, use_sil, p->joint_iter, 1e-9, p->verbose);
    /* Eq. 4 per shot with the final blendshapes: joint pose + expression. */
    step_arg eq4 = {&cam, use_sil, 1, 1, 20};
    /* Per-landmark offsets of the user's neutral (docs/fitting.md), alternated
     * with Eq. 4. */
    for (int round = 0; p->lm_offset_prior > 0 && round < 4; round++) {
        landmark_offset_step(&c, &cam, p->lm_offset_prior);
        fmt__par_for(&c, eq4_shot, &eq4);
    }
    for (int round = 0; round < 3; round++)
        fmt__par_for(&c, eq4_shot, &eq4);
    e = fmt__total_energy(&c, &cam);
    if (fill_result(&c, &cam, out) != 0) {
        fmt__ctx_free(&c);
        fmt_fit_result_free(out);
        set_err(err, err_size, "fit: out of memory");
        return FM_E_NOMEM;
    }
    out->iterations = it;
    out->energy = e;
    if (p->verbose)
        fprintf(stderr, "fit: done after %d iterations: focal %.1f px, mean residual %.3f px\n", it,
                cam.f, (double)out->mean_res);
    fmt__ctx_free(&c);
    return FM_OK;
}

float fmt_fit_motion(const float *b0, const float *deltas, int n_expr, int n_points,
                     const float *landmarks, int width, int height, float focal,
                     const float *prior, double expr_prior, float *x)
{
    if (!b0 || (n_expr > 0 && !deltas) || n_expr < 0 || n_expr > FMT_MAX_EXPR_FIT ||
        n_points < 4 || !landmarks || width < 2 || height < 2 || !(focal > 0) || !x)
        return -1;
    /* A one-shot context over a face whose "vertices" are the landmark points. */
    fmf_face face;
    fmf_face_init(&face);
    fmf_landmark *lms = calloc((size_t)n_points, sizeof *lms);
    float *nb = malloc((size_t)n_points * 3 * sizeof *nb);
    if (!lms || !nb) {
        free(lms);
        free(nb);
        return -1;
    }
    memcpy(nb, b0, (size_t)n_points * 3 * sizeof *nb);
    for (int k = 0; k < n_points; k++) {
        lms[k].v[0] = lms[k].v[1] = lms[k].v[2] = k;
        lms[k].w[0] = 1;
    }
    face.n_verts = n_points;
    face.neutral = nb;
    face.n_expr = n_expr;
    face.expr_basis = (float *)deltas; /* read only */
    face.n_landmarks = n_points;
    face.landmarks = lms;
    fmt__ctx c;
    float result = -1;
    if (fmt__ctx_alloc(&c, &face, 1) == 0) {
        fmt__cam cam = {focal, 0.5 * (width - 1), 0.5 * (height - 1)};
        fmt__shot *s = &c.shots[0];
        c.lam_e = expr_prior;
        c.lam_r = 0;
        s->lm2d = landmarks;
        s->prior_known = prior != NULL;
        for (int j = 0; j < n_expr; j++) {
            s->astar[j] = prior ? prior[j] : 0;
            double v = x[j];
            s->a[j] = v < 0 ? 0 : v > 1 ? 1 : v;
        }
        fmt__shot_update_ub0(&c, s);
        const float *xq = x + n_expr;
        if (xq[0] != 0 || xq[1] != 0 || xq[2] != 0 || xq[3] != 0) {
            for (int k = 0; k < 4; k++)
                s->q[k] = xq[k];
            quat_normalize_d(s->q);
            for (int k = 0; k < 3; k++)
                s->T[k] = x[n_expr + 4 + k];
        } else {
            fmt__shot_points(s, c.L, c.ne, s->a, c.P);
            fmt__init_pose(&cam, c.L, c.P, landmarks, s->q, s->T);
        }
        fmt__shot_solve(&c, s, &cam, 1, 0, 20);
        fmt__shot_solve(&c, s, &cam, 1, 1, 50);
        for (int j = 0; j < n_expr; j++)
            x[j] = (float)s->a[j];
        for (int k = 0; k < 4; k++)
            x[n_expr + k] = (float)s->q[k];
        for (int k = 0; k < 3; k++)
            x[n_expr + 4 + k] = (float)s->T[k];
        double *res = malloc((size_t)n_points * sizeof *res);
        if (res) {
            fmt__shot_points(s, c.L, c.ne, s->a, c.P);
            fmt__shot_data_energy(&cam, c.L, c.P, s->q, s->T, landmarks, res);
            double sum = 0;
            for (int k = 0; k < n_points; k++)
                sum += res[k];
            result = (float)(sum / n_points);
            free(res);
        }
    }
    face.expr_basis = NULL;
    fmt__ctx_free(&c);
    fmf_face_free(&face);
    return result;
}

/* ---- reporting ---------------------------------------------------------------- */

static int cmp_float(const void *a, const void *b)
{
    float x = *(const float *)a, y = *(const float *)b;
    return x < y ? -1 : x > y;
}

int fmt_fit_outliers(const fmt_fit_result *r, float factor, float min_px, int *out)
{
    if (!r || r->n_shots <= 0 || !r->shot_res)
        return 0;
    float *tmp = malloc((size_t)r->n_shots * sizeof *tmp);
    if (!tmp)
        return 0;
    memcpy(tmp, r->shot_res, (size_t)r->n_shots * sizeof *tmp);
    qsort(tmp, (size_t)r->n_shots, sizeof *tmp, cmp_float);
    int n = r->n_shots;
    float med = n % 2 ? tmp[n / 2] : 0.5f * (tmp[n / 2 - 1] + tmp[n / 2]);
    free(tmp);
    int cnt = 0;
    for (int i = 0; i < n; i++)
        if (r->shot_res[i] > factor * med && r->shot_res[i] > min_px)
            out[cnt++] = i;
    return cnt;
}

fm_status fmt_fit_write_stream(const fmt_fit_result *r, const fmf_face *face,
                               const char *const *names, FILE *fp)
{
    if (!r || !fp || !r->x)
        return FM_E_ARG;
    const int ne = r->n_expr, dim = ne + 7;
    fprintf(fp, "# libfm setup fit (docs/fitting.md)\nfmfit 1\n");
    fprintf(fp, "focal %.4f\n", (double)r->focal);
    fprintf(fp, "shots %d\nlandmarks %d\nexpressions %d\nidentity_modes %d\n", r->n_shots,
            r->n_landmarks, ne, r->n_id);
    fprintf(fp, "iterations %d\nenergy %.6g\nmean_residual %.4f\n", r->iterations, r->energy,
            (double)r->mean_res);
    fprintf(fp, "expr_names");
    for (int j = 0; j < ne; j++)
        fprintf(fp, " %s", face && face->expr_names && face->expr_names[j][0] ? face->expr_names[j]
                                                                             : "-");
    fprintf(fp, "\nidentity");
    for (int k = 0; k < r->n_id; k++)
        fprintf(fp, " %.6g", (double)r->w_id[k]);
    fprintf(fp, "\npoint_residual");
    for (int l = 0; l < r->n_landmarks; l++)
        fprintf(fp, " %.4f", (double)r->point_mean[l]);
    if (r->lm_offset) {
        fprintf(fp, "\nlandmark_offset");
        for (int t = 0; t < 3 * r->n_landmarks; t++)
            fprintf(fp, " %.4f", (double)r->lm_offset[t]);
    }
    fprintf(fp, "\n# shot NAME RESIDUAL_PX x[0..%d] (expr..., qw qx qy qz, tx ty tz)\n", dim - 1);
    for (int i = 0; i < r->n_shots; i++) {
        char nb[32];
        const char *nm = names && names[i] ? names[i] : (snprintf(nb, sizeof nb, "shot%d", i), nb);
        fprintf(fp, "shot %s %.4f", nm, (double)r->shot_res[i]);
        const float *x = r->x + (size_t)i * dim;
        for (int t = 0; t < dim; t++)
            fprintf(fp, " %.6g", (double)x[t]);
        fprintf(fp, "\n");
    }
    fprintf(fp, "# point_residual_of NAME: the shot's residual of every landmark, px\n");
    for (int i = 0; i < r->n_shots; i++) {
        char nb[32];
        const char *nm = names && names[i] ? names[i] : (snprintf(nb, sizeof nb, "shot%d", i), nb);
        fprintf(fp, "point_residual_of %s", nm);
        for (int l = 0; l < r->n_landmarks; l++)
            fprintf(fp, " %.3f", (double)r->point_res[(size_t)i * r->n_landmarks + l]);
        fprintf(fp, "\n");
    }
    return ferror(fp) ? FM_E_IO : FM_OK;
}

fm_status fmt_fit_write_text(const fmt_fit_result *r, const fmf_face *face,
                             const char *const *names, const char *path, char *err,
                             size_t err_size)
{
    if (!r || !path || !r->x) {
        set_err(err, err_size, "fit: nothing to write");
        return FM_E_ARG;
    }
    FILE *fp = fopen(path, "w");
    if (!fp) {
        set_err(err, err_size, "%s: cannot create: %s", path, strerror(errno));
        return FM_E_IO;
    }
    if ((fmt_fit_write_stream(r, face, names, fp) != FM_OK) | fclose(fp)) {
        set_err(err, err_size, "%s: write error", path);
        return FM_E_IO;
    }
    return FM_OK;
}
