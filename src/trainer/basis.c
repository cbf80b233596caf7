/*
 * basis.c - the fern bin outputs of each stage in a low-dimensional basis
 * (issue 18; docs/training.md "Bin basis", docs/model-format.md flag bit 4).
 *
 * A stage's 2^F K bin outputs (dim values each) lie close to a subspace: the
 * runtime then sums r coefficients per fern instead of dim values and
 * expands the sum once per stage, and the file stores r bytes per bin.
 * The subspace is the one that keeps most of the bins' effect on the
 * landmarks: in the metric W = mean over the setup shots of J^T J (J the
 * Jacobian of the projected landmarks, px, with respect to the motion),
 * made definite by a ridge (below), the bins v become y = S v with S =
 * W^(1/2); the top r eigenvectors u_j of sum y y^T (the right singular
 * vectors of the bin matrix; dim x dim, so LAPACK's symmetric eigensolver on
 * the Gram matrix in double) give the coordinates c_j = u_j . S v and the
 * basis b_j = S^-1 u_j, so v ~ sum_j c_j b_j with the least landmark-space
 * error for that rank. Without the ridge a motion component the landmarks
 * do not see (a quaternion's w at the rest pose, an expression no landmark
 * follows) would get an arbitrary, possibly huge, share of S^-1 u_j.
 * A stage whose rank would be dim stays as it is: a basis of full rank
 * saves nothing and gives up the clamp at every fern.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "lapack.h"
#include "runtime/format/model_format.h"
#include "model.h"
#include "train.h"

/* The metric's floor: each eigenvalue of W at least this fraction of its
 * mean eigenvalue (trace / dim). */
#define BASIS_RIDGE 1e-3

/* Eigen-decomposition of the symmetric n x n matrix a (row-major = its own
 * column-major transpose): eigenvalues descending into w, eigenvector j as
 * row j of v. Returns 0 on failure. */
static int eig_desc(const double *a, int n, double *w, double *v)
{
    double *q = malloc((size_t)n * n * sizeof *q), *wa = malloc((size_t)n * sizeof *wa);
    int lwork = 8 * n, info = 1;
    double *work = malloc((size_t)lwork * sizeof *work);
    if (q && wa && work) {
        memcpy(q, a, (size_t)n * n * sizeof *q);
        dsyev_("V", "U", &n, q, &n, wa, work, &lwork, &info);
    }
    if (info == 0)
        for (int j = 0; j < n; j++) { /* LAPACK: ascending, eigenvector j is column j = row j */
            w[j] = wa[n - 1 - j];
            memcpy(v + (size_t)j * n, q + (size_t)(n - 1 - j) * n, (size_t)n * sizeof *v);
        }
    free(q);
    free(wa);
    free(work);
    return info == 0;
}

/* S = W^(1/2) and its inverse (dim x dim, symmetric) for the landmark
 * metric of m's setup shots, eigenvalues floored at BASIS_RIDGE of their
 * mean. Returns 0 when out of memory or the eigensolver fails. */
static int metric_root(const fmt_model *m, double *S, double *Si)
{
    const int dim = fmt_dim(m->n_expr), rows = 2 * m->n_landmarks;
    double *W = calloc((size_t)dim * dim, sizeof *W), *J = malloc((size_t)rows * dim * sizeof *J);
    double *mu = malloc((size_t)dim * sizeof *mu), *Q = malloc((size_t)dim * dim * sizeof *Q);
    int ok = W && J && mu && Q;
    for (int i = 0; ok && i < m->n_setup; i++) {
        ok = fmt__landmark_jacobian_at(m, m->setup_x + (size_t)i * dim, J);
        for (int a = 0; ok && a < dim; a++)
            for (int b = 0; b < dim; b++) {
                double s = 0;
                for (int k = 0; k < rows; k++)
                    s += J[(size_t)k * dim + a] * J[(size_t)k * dim + b];
                W[(size_t)a * dim + b] += s / m->n_setup;
            }
    }
    ok = ok && eig_desc(W, dim, mu, Q);
    if (ok) {
        double tr = 0;
        for (int j = 0; j < dim; j++)
            tr += mu[j] > 0 ? mu[j] : 0;
        const double floor = BASIS_RIDGE * (tr > 0 ? tr / dim : 1.0);
        for (int j = 0; j < dim; j++)
            mu[j] = mu[j] > floor ? mu[j] : floor;
        for (int a = 0; a < dim; a++)
            for (int b = 0; b < dim; b++) {
                double s = 0, si = 0;
                for (int j = 0; j < dim; j++) {
                    double qq = Q[(size_t)j * dim + a] * Q[(size_t)j * dim + b];
                    s += qq * sqrt(mu[j]);
                    si += qq / sqrt(mu[j]);
                }
                S[(size_t)a * dim + b] = s;
                Si[(size_t)a * dim + b] = si;
            }
    }
    free(W);
    free(J);
    free(mu);
    free(Q);
    return ok;
}

/* One stage: the Gram matrix of its bins in the metric, the rank, the basis
 * and every fern's coefficients and expanded bins. */
static fm_status factor_stage(fmt_stage *st, int dim, int depth, const double *S, const double *Si,
                              int rank, double energy, double *kept)
{
    const int nb = 1 << depth;
    double *G = calloc((size_t)dim * dim, sizeof *G), *lam = malloc((size_t)dim * sizeof *lam);
    double *U = malloc((size_t)dim * dim * sizeof *U), *y = malloc((size_t)dim * sizeof *y);
    double *P = malloc((size_t)dim * dim * sizeof *P); /* row j: u_j^T S, the coefficient map */
    fm_status st_ = FM_E_NOMEM;
    if (!G || !lam || !U || !y || !P)
        goto out;
    for (int k = 0; k < st->n_ferns; k++)
        for (int i = 0; i < nb; i++) {
            const float *v = st->ferns[k].bins + (size_t)i * dim;
            for (int a = 0; a < dim; a++) {
                double s = 0;
                for (int b = 0; b < dim; b++)
                    s += S[(size_t)a * dim + b] * v[b];
                y[a] = s;
            }
            for (int a = 0; a < dim; a++)
                for (int b = 0; b < dim; b++)
                    G[(size_t)a * dim + b] += y[a] * y[b];
        }
    st_ = FM_E_ARG;
    if (!eig_desc(G, dim, lam, U))
        goto out;
    double total = 0, run = 0;
    for (int j = 0; j < dim; j++)
        total += lam[j] > 0 ? lam[j] : 0;
    int r = rank > 0 ? (rank < dim ? rank : dim) : dim;
    if (rank <= 0)
        for (int j = 0; j < dim; j++) {
            run += lam[j] > 0 ? lam[j] : 0;
            if (!(total > 0) || run >= energy * total) {
                r = j + 1;
                break;
            }
        }
    run = 0;
    for (int j = 0; j < r; j++)
        run += lam[j] > 0 ? lam[j] : 0;
    *kept = total > 0 ? run / total : 1.0;
    st_ = FM_OK;
    if (r >= dim) /* no smaller: the stage stays as it is (and clamps at every fern) */
        goto out;
    st_ = FM_E_NOMEM;
    float *basis = malloc((size_t)r * dim * sizeof *basis);
    if (!basis)
        goto out;
    for (int j = 0; j < r; j++)
        for (int a = 0; a < dim; a++) {
            double b = 0, p = 0;
            for (int c = 0; c < dim; c++) {
                b += Si[(size_t)a * dim + c] * U[(size_t)j * dim + c];
                p += U[(size_t)j * dim + c] * S[(size_t)c * dim + a];
            }
            basis[(size_t)j * dim + a] = (float)b;
            P[(size_t)j * dim + a] = p;
        }
    for (int k = 0; k < st->n_ferns; k++) {
        fmt_fern *f = &st->ferns[k];
        float *coef = malloc((size_t)nb * r * sizeof *coef);
        if (!coef) {
            free(basis);
            goto out;
        }
        for (int i = 0; i < nb; i++) {
            float *v = f->bins + (size_t)i * dim, *c = coef + (size_t)i * r;
            for (int j = 0; j < r; j++) {
                double s = 0;
                for (int a = 0; a < dim; a++)
                    s += P[(size_t)j * dim + a] * v[a];
                c[j] = (float)s;
            }
            for (int a = 0; a < dim; a++) {
                double s = 0;
                for (int j = 0; j < r; j++)
                    s += (double)c[j] * basis[(size_t)j * dim + a];
                v[a] = (float)s;
            }
        }
        free(f->coef);
        f->coef = coef;
    }
    free(st->basis);
    st->basis = basis;
    st->rank = r;
    st_ = FM_OK;
out:
    free(G);
    free(lam);
    free(U);
    free(y);
    free(P);
    return st_;
}

fm_status fmt_model_factor_bins(fmt_model *m, int rank, double energy, double *kept)
{
    if (!m || m->n_stages < 0 || (m->n_stages > 0 && !m->stages) || !m->setup_x || m->n_setup < 1 ||
        (rank <= 0 && !(energy > 0 && energy <= 1)))
        return FM_E_ARG;
    const int dim = fmt_dim(m->n_expr);
    for (int t = 0; t < m->n_stages; t++)
        if (m->stages[t].rank != 0 || (m->stages[t].n_ferns > 0 && !m->stages[t].ferns))
            return FM_E_ARG; /* factored already: factor the original bins, not an expansion */
    double *S = malloc((size_t)dim * dim * sizeof *S), *Si = malloc((size_t)dim * dim * sizeof *Si);
    fm_status st = S && Si ? FM_OK : FM_E_NOMEM;
    if (st == FM_OK && !metric_root(m, S, Si))
        st = FM_E_NOMEM;
    for (int t = 0; st == FM_OK && t < m->n_stages; t++) {
        double k = 1.0;
        if (m->stages[t].n_ferns > 0)
            st = factor_stage(&m->stages[t], dim, m->fern_depth, S, Si, rank, energy, &k);
        if (kept)
            kept[t] = k;
    }
    free(S);
    free(Si);
    return st;
}

fm_status fmt_model_factor_refine2d(fmt_model *m, int rank, double energy, double *kept)
{
    if (!m || m->n_refine2d < 0 || (m->n_refine2d > 0 && !m->refine2d) ||
        (rank <= 0 && !(energy > 0 && energy <= 1)))
        return FM_E_ARG;
    const int dim = 2 * m->n_landmarks;
    if (rank > FM_MODEL_MAX_REFINE2D_RANK)
        rank = FM_MODEL_MAX_REFINE2D_RANK;
    for (int t = 0; t < m->n_refine2d; t++)
        if (m->refine2d[t].rank != 0 || (m->refine2d[t].n_ferns > 0 && !m->refine2d[t].ferns))
            return FM_E_ARG;
    /* The moves are landmark pixels in the frame of the motion already: the
     * plain Euclidean metric is the landmark error. */
    double *S = calloc((size_t)dim * dim, sizeof *S);
    if (!S)
        return FM_E_NOMEM;
    for (int a = 0; a < dim; a++)
        S[(size_t)a * dim + a] = 1.0;
    fm_status st = FM_OK;
    const size_t nb = (size_t)1 << m->refine2d_depth;
    for (int t = 0; st == FM_OK && t < m->n_refine2d; t++) {
        double k = 1.0;
        const size_t nf = (size_t)m->refine2d[t].n_ferns;
        /* A basis must save bytes: r coefficients per bin plus r rows of dim
         * floats against dim values per bin (a small refinement of a few
         * ferns stays plain). An energy rule's rank is not known before:
         * its stage is left plain only when even one component would not
         * save bytes. */
        const int r_max = rank > 0 ? rank : 1;
        const int worth = nf > 0 && nf * nb * (size_t)r_max + (size_t)r_max * dim * 4 < nf * nb * (size_t)dim;
        if (worth)
            st = factor_stage(&m->refine2d[t], dim, m->refine2d_depth, S, S, rank, energy, &k);
        /* an energy rule may want more than the runtime's limit */
        if (st == FM_OK && m->refine2d[t].rank > FM_MODEL_MAX_REFINE2D_RANK)
            st = FM_E_ARG;
        if (kept)
            kept[t] = k;
    }
    free(S);
    return st;
}
