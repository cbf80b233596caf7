/*
 * fit_tensor.c - the bilinear face model of FaceWarehouse in the fit (paper
 * Eq. 1 and 3): a core tensor C (coordinate x identity x expression) without a
 * linear identity basis. A face is
 *
 *   F(w, a) = C x2 w x3 e(a),   e(a) = u0 + sum_j a_j (u_j - u0),
 *
 * u_j the tensor expression weights of named expression j (column j of
 * core_u_exp, Eq. 3's U_exp d_j) and u0 those of the neutral B_0, which is
 * tensor expression 0 (FaceWarehouse order: blendshape 0 is the neutral). So
 * B_0 = C x2 w x3 u0 and B_j = C x2 w x3 u_j (Eq. 3), deltas B_j - B_0.
 *
 * F is linear in w for fixed a and in a for fixed w, so the fit's per-shot
 * bases become state-dependent: at each landmark point, with M the point's
 * tensor slice (3 x n_id x n_tex),
 *   ub0 = (M x w) u0,  gex_j = (M x w) (u_j - u0),  gid_i = M_i e(a),
 * refreshed whenever w or the shot's a change (fmt__shot_update_ub0). The
 * identity prior is centred on w_bar, the weights that best reproduce the
 * model's neutral mesh (a least-squares fit), since w = 0 is no face at all.
 *
 * F is linear in w, so (k w, k T) projects exactly like (w, T): the face's
 * absolute size is not in the images. fmt__tensor_gauge removes that freedom
 * after every identity update: it scales w and every shot's T so that the
 * fitted neutral's landmarks have the size (rms distance from their centroid)
 * of the model's own neutral, which leaves every projection unchanged.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fit_internal.h"
#include "lapack.h"

/* M (3 x nid x cex) of a surface point: the barycentric mix of its vertices'
 * tensor rows. */
static void point_slice(const fmt__ctx *c, const fmf_landmark *lm, double *M)
{
    const fmf_face *f = c->face;
    const int nid = c->nid, cex = c->cex;
    const size_t blk = (size_t)nid * cex;
    memset(M, 0, 3 * blk * sizeof *M);
    for (int t = 0; t < 3; t++) {
        double w = lm->w[t];
        if (w == 0)
            continue;
        const float *row = f->core + (size_t)lm->v[t] * 3 * blk;
        for (size_t q = 0; q < 3 * blk; q++)
            M[q] += w * row[q];
    }
}

/* W = M x w (3 x cex), then b0 = W u0 (3) and ex_j = W du_j (ne x 3). */
static void contract_w(const fmt__ctx *c, const double *M, const float *Mf, double *W, double *b0,
                       double *ex)
{
    const int nid = c->nid, cex = c->cex, ne = c->ne;
    for (int d = 0; d < 3; d++)
        for (int e = 0; e < cex; e++) {
            double s = 0;
            for (int i = 0; i < nid; i++)
                s += c->wid[i] * (M ? M[((size_t)d * nid + i) * cex + e]
                                    : Mf[((size_t)d * nid + i) * cex + e]);
            W[d * cex + e] = s;
        }
    for (int d = 0; d < 3; d++) {
        const double *Wd = W + d * cex;
        double s = 0;
        for (int e = 0; e < cex; e++)
            s += Wd[e] * c->u0[e];
        b0[d] = s;
        for (int j = 0; j < ne; j++) {
            const double *du = c->du + (size_t)j * cex;
            double t = 0;
            for (int e = 0; e < cex; e++)
                t += Wd[e] * du[e];
            ex[3 * j + d] = t;
        }
    }
}

/* e(a) = u0 + sum_j a_j du_j. */
static void expr_weights(const fmt__ctx *c, const double *a, double *ea)
{
    memcpy(ea, c->u0, (size_t)c->cex * sizeof *ea);
    for (int j = 0; j < c->ne; j++) {
        if (a[j] == 0)
            continue;
        const double *du = c->du + (size_t)j * c->cex;
        for (int e = 0; e < c->cex; e++)
            ea[e] += a[j] * du[e];
    }
}

/* The slice of landmark k of shot s: shared for the model's own points. */
static const double *shot_slice(const fmt__ctx *c, const fmt__shot *s, int k, double *scratch)
{
    const fmf_landmark *m = &c->face->landmarks[k], *l = &s->lm[k];
    if (!memcmp(m->v, l->v, sizeof m->v) && !memcmp(m->w, l->w, sizeof m->w))
        return c->Mlm + (size_t)k * 3 * c->nid * c->cex;
    point_slice(c, l, scratch);
    return scratch;
}

void fmt__tensor_refresh(const fmt__ctx *c, fmt__shot *s)
{
    const int L = c->L, nid = c->nid, cex = c->cex, ne = c->ne;
    double *ea = c->tscr, *W = ea + cex, *ex = W + 3 * cex, *M = ex + 3 * ne;
    expr_weights(c, s->a, ea);
    for (int k = 0; k < L; k++) {
        const double *Mk = shot_slice(c, s, k, M);
        double b0[3];
        contract_w(c, Mk, NULL, W, b0, ex);
        for (int d = 0; d < 3; d++) {
            s->ub0[3 * k + d] = b0[d];
            s->gneu[3 * k + d] = 0;
            for (int j = 0; j < ne; j++)
                s->gex[((size_t)j * L + k) * 3 + d] = ex[3 * j + d];
            for (int i = 0; i < nid; i++) {
                const double *Mi = Mk + ((size_t)d * nid + i) * cex;
                double t = 0;
                for (int e = 0; e < cex; e++)
                    t += Mi[e] * ea[e];
                s->gid[((size_t)i * L + k) * 3 + d] = t;
            }
        }
    }
}

void fmt__tensor_vertex(const fmt__ctx *c, int v, double b0[3], double *ex)
{
    const float *row = c->face->core + (size_t)v * 3 * c->nid * c->cex;
    contract_w(c, NULL, row, c->tscr + c->cex, b0, ex);
}

void fmt__tensor_point(const fmt__ctx *c, const fmf_landmark *lm, const double *a, double out[3])
{
    double *ea = c->tscr, *M = c->tscr + c->cex + 3 * c->cex + 3 * c->ne;
    expr_weights(c, a, ea);
    point_slice(c, lm, M);
    for (int d = 0; d < 3; d++) {
        double s = 0;
        for (int i = 0; i < c->nid; i++) {
            const double *Mi = M + ((size_t)d * c->nid + i) * c->cex;
            double t = 0;
            for (int e = 0; e < c->cex; e++)
                t += Mi[e] * ea[e];
            s += c->wid[i] * t;
        }
        out[d] = s;
    }
}

/* rms distance of the landmarks from their centroid, P: L x 3. */
static double spread(int L, const double *P)
{
    double m[3] = {0, 0, 0}, s = 0;
    for (int k = 0; k < L; k++)
        for (int d = 0; d < 3; d++)
            m[d] += P[3 * k + d] / L;
    for (int k = 0; k < L; k++)
        for (int d = 0; d < 3; d++)
            s += (P[3 * k + d] - m[d]) * (P[3 * k + d] - m[d]);
    return sqrt(s / L);
}

/* The fitted neutral at the model's landmarks, into P (L x 3). */
static void neutral_landmarks(const fmt__ctx *c, double *P)
{
    const int nid = c->nid, cex = c->cex;
    for (int k = 0; k < c->L; k++) {
        const double *M = c->Mlm + (size_t)k * 3 * nid * cex;
        for (int d = 0; d < 3; d++) {
            double s = 0;
            for (int i = 0; i < nid; i++) {
                const double *Mi = M + ((size_t)d * nid + i) * cex;
                double t = 0;
                for (int e = 0; e < cex; e++)
                    t += Mi[e] * c->u0[e];
                s += c->wid[i] * t;
            }
            P[3 * k + d] = s;
        }
    }
}

void fmt__tensor_gauge(fmt__ctx *c)
{
    if (!c->tensor || !(c->size_ref > 0))
        return;
    neutral_landmarks(c, c->P);
    double sz = spread(c->L, c->P);
    if (!(sz > 1e-12))
        return;
    double k = c->size_ref / sz;
    if (fabs(k - 1) < 1e-12)
        return;
    for (int i = 0; i < c->nid; i++)
        c->wid[i] *= k;
    c->id_version++;
    for (int i = 0; i < c->n_shots; i++)
        for (int d = 0; d < 3; d++)
            c->shots[i].T[d] *= k;
    fmt__par_for(c, fmt__refresh_shot, NULL);
}

int fmt__tensor_init(fmt__ctx *c)
{
    const fmf_face *f = c->face;
    const int nid = c->nid, cex = c->cex, ne = c->ne, L = c->L;
    const size_t blk = (size_t)3 * nid * cex;
    c->u0 = calloc((size_t)cex, sizeof *c->u0);
    c->du = calloc((size_t)ne * cex + 1, sizeof *c->du);
    c->Mlm = malloc((size_t)L * blk * sizeof *c->Mlm);
    c->tscr = malloc(((size_t)cex * 4 + 3 * (size_t)ne + blk) * sizeof *c->tscr);
    double *A = calloc((size_t)nid * nid, sizeof *A), *b = calloc((size_t)nid, sizeof *b);
    double *col = malloc((size_t)3 * nid * sizeof *col);
    if (!c->u0 || !c->du || !c->Mlm || !c->tscr || !A || !b || !col) {
        free(A);
        free(b);
        free(col);
        return -1;
    }
    c->u0[0] = 1;
    for (int j = 0; j < ne; j++)
        for (int e = 0; e < cex; e++)
            c->du[(size_t)j * cex + e] = f->core_u_exp[(size_t)e * ne + j] - c->u0[e];
    for (int k = 0; k < L; k++)
        point_slice(c, &f->landmarks[k], c->Mlm + (size_t)k * blk);
    /* w_bar: least squares of sum_i w_i (C_v,i u0) = neutral_v over all
     * vertices, with a tiny ridge. */
    for (int v = 0; v < f->n_verts; v++) {
        const float *row = f->core + (size_t)v * blk;
        for (int d = 0; d < 3; d++)
            for (int i = 0; i < nid; i++) {
                const float *r = row + ((size_t)d * nid + i) * cex;
                double t = 0;
                for (int e = 0; e < cex; e++)
                    t += r[e] * c->u0[e];
                col[d * nid + i] = t;
            }
        for (int d = 0; d < 3; d++)
            for (int i = 0; i < nid; i++) {
                b[i] += col[d * nid + i] * f->neutral[(size_t)v * 3 + d];
                for (int j = 0; j < nid; j++)
                    A[i * nid + j] += col[d * nid + i] * col[d * nid + j];
            }
    }
    double tr = 0;
    for (int i = 0; i < nid; i++)
        tr += A[i * nid + i];
    for (int i = 0; i < nid; i++)
        A[i * nid + i] += 1e-9 * tr / nid + 1e-300;
    int info = 0, one = 1, n = nid;
    dposv_("U", &n, &one, A, &n, b, &n, &info);
    if (info == 0)
        memcpy(c->wbar, b, (size_t)nid * sizeof *b);
    /* The reference size: the model's own neutral at its landmarks. */
    for (int k = 0; k < L; k++) {
        const fmf_landmark *lm = &f->landmarks[k];
        for (int d = 0; d < 3; d++) {
            double s = 0;
            for (int t = 0; t < 3; t++)
                s += lm->w[t] * f->neutral[(size_t)lm->v[t] * 3 + d];
            c->P[3 * k + d] = s;
        }
    }
    c->size_ref = spread(L, c->P);
    free(A);
    free(b);
    free(col);
    return info == 0 ? 0 : -1;
}
