/*
 * calibrate.c - the detector-to-face-model calibration (calibrate.h) and
 * the command that learns it, fmsetup calibrate (at the end).
 */
#include "calibrate.h"

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmsetup.h"
#include "io/image.h"
#include "io/motion_csv.h"
#include "io/number.h"
#include "io/outfile.h"
#include "io/protocol.h"
#include "render/render.h"
#include "trainer/lapack.h"

/* fmsynth's --contour-truth radius: the silhouette truth is made the same way. */
#define FMC_CONTOUR_RADIUS 2.0f
/* The ridge on the component coefficients, relative to each component's
 * sum of squares over the samples: keeps a component that hardly varies
 * from amplifying noise. */
#define FMC_RIDGE 0.01
#define FMC_PARSIMONY 0.01

static fm_status fmc_err(fm_status st, char *err, size_t err_size, const char *fmt, ...)
{
    if (err && err_size) {
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(err, err_size, fmt, ap);
        va_end(ap);
    }
    return st;
}

void fmc_init(fmc_calibration *c) { memset(c, 0, sizeof *c); }

void fmc_free(fmc_calibration *c)
{
    if (!c)
        return;
    free(c->mean);
    free(c->comp);
    free(c->coef);
    fmc_init(c);
}

/* The features of p components with the products of the first nq. */
static int n_features(int p, int nq) { return 1 + p + nq * (nq + 1) / 2; }

static int fmc_alloc(fmc_calibration *c, int n, int p, int nq)
{
    fmc_init(c);
    c->n = n;
    c->n_comp = p;
    c->n_quad = nq;
    c->mean = calloc((size_t)2 * (size_t)n, sizeof *c->mean);
    c->comp = calloc((size_t)2 * (size_t)n * (size_t)(p ? p : 1), sizeof *c->comp);
    c->coef = calloc((size_t)2 * (size_t)n * (size_t)n_features(p, nq), sizeof *c->coef);
    if (c->mean && c->comp && c->coef)
        return 0;
    fmc_free(c);
    return -1;
}

/* The similarity that maps a shape onto the reference: d = A (D - c) with
 * A = [a -b; b a]. */
typedef struct simil {
    double cx, cy, a, b;
} simil;

/* Fit *s for shape D (2n floats) to M (2n, centred), or, with M NULL, the
 * scale alone (unit RMS radius, no rotation). -1 for a degenerate shape. */
static int align_shape(const float *D, const double *M, int n, simil *s)
{
    double cx = 0, cy = 0;
    for (int k = 0; k < n; k++) {
        cx += D[2 * k];
        cy += D[2 * k + 1];
    }
    cx /= n;
    cy /= n;
    double ss = 0, pa = 0, pb = 0;
    for (int k = 0; k < n; k++) {
        double x = D[2 * k] - cx, y = D[2 * k + 1] - cy;
        ss += x * x + y * y;
        if (M) {
            pa += x * M[2 * k] + y * M[2 * k + 1];
            pb += x * M[2 * k + 1] - y * M[2 * k];
        }
    }
    if (!(ss > 1e-12) || !isfinite(ss))
        return -1;
    s->cx = cx;
    s->cy = cy;
    if (M) {
        s->a = pa / ss;
        s->b = pb / ss;
    } else {
        s->a = sqrt(n / ss);
        s->b = 0;
    }
    return s->a * s->a + s->b * s->b > 0 ? 0 : -1;
}

/* A applied to the vector (x, y). */
static void simil_lin(const simil *s, double x, double y, double *ox, double *oy)
{
    *ox = s->a * x - s->b * y;
    *oy = s->b * x + s->a * y;
}

/* Centre M and scale it to unit RMS radius. */
static void normalize_ref(double *M, int n)
{
    double cx = 0, cy = 0, ss = 0;
    for (int k = 0; k < n; k++) {
        cx += M[2 * k];
        cy += M[2 * k + 1];
    }
    cx /= n;
    cy /= n;
    for (int k = 0; k < n; k++) {
        M[2 * k] -= cx;
        M[2 * k + 1] -= cy;
        ss += M[2 * k] * M[2 * k] + M[2 * k + 1] * M[2 * k + 1];
    }
    double f = ss > 0 ? sqrt(n / ss) : 1;
    for (int k = 0; k < 2 * n; k++)
        M[k] *= f;
}

/* The learning samples in the normalized frame. */
typedef struct samples {
    int m, n, d;  /* samples, landmarks, d = 2n */
    double *x;    /* m x d: d_r - M */
    double *e;    /* m x d: A_r (T_r - D_r) */
    double *s;    /* m: |A_r| (pixels -> normalized units) */
} samples;

/* Generalized Procrustes: the reference M (c->mean) and every sample's
 * normalized shape and offset. -1 on a degenerate shape. */
static int normalize_samples(const float *det, const float *truth, samples *sp, double *M)
{
    const int n = sp->n, d = sp->d;
    simil s;
    if (align_shape(det, NULL, n, &s))
        return -1;
    for (int k = 0; k < n; k++)
        simil_lin(&s, det[2 * k] - s.cx, det[2 * k + 1] - s.cy, &M[2 * k], &M[2 * k + 1]);
    normalize_ref(M, n);
    for (int round = 0; round < 6; round++) {
        double *acc = calloc((size_t)d, sizeof *acc);
        if (!acc)
            return -2;
        for (int r = 0; r < sp->m; r++) {
            const float *D = det + (size_t)r * (size_t)d, *T = truth + (size_t)r * (size_t)d;
            double *x = sp->x + (size_t)r * (size_t)d, *e = sp->e + (size_t)r * (size_t)d;
            if (align_shape(D, M, n, &s)) {
                free(acc);
                return -1;
            }
            sp->s[r] = sqrt(s.a * s.a + s.b * s.b);
            for (int k = 0; k < n; k++) {
                simil_lin(&s, D[2 * k] - s.cx, D[2 * k + 1] - s.cy, &x[2 * k], &x[2 * k + 1]);
                simil_lin(&s, T[2 * k] - D[2 * k], T[2 * k + 1] - D[2 * k + 1], &e[2 * k],
                          &e[2 * k + 1]);
                acc[2 * k] += x[2 * k];
                acc[2 * k + 1] += x[2 * k + 1];
            }
        }
        for (int j = 0; j < d; j++)
            M[j] = acc[j] / sp->m;
        free(acc);
        normalize_ref(M, n);
    }
    for (size_t j = 0; j < (size_t)sp->m * (size_t)d; j++)
        sp->x[j] -= M[j % (size_t)d];
    return 0;
}

/* The first p principal directions of the samples' shapes into comp (p x d,
 * largest variance first). 0, or -1 (LAPACK failed, no memory). */
static int principal_dirs(const samples *sp, int p, double *comp)
{
    const int d = sp->d;
    int lwork = 8 * d, info = 0;
    double *cov = calloc((size_t)d * (size_t)d, sizeof *cov);
    double *w = malloc(sizeof *w * (size_t)d), *work = malloc(sizeof *work * (size_t)lwork);
    int rc = -1;
    if (cov && w && work) {
        for (int r = 0; r < sp->m; r++) {
            const double *x = sp->x + (size_t)r * (size_t)d;
            for (int i = 0; i < d; i++)
                for (int j = 0; j <= i; j++)
                    cov[(size_t)i * (size_t)d + (size_t)j] += x[i] * x[j];
        }
        for (int i = 0; i < d; i++)
            for (int j = 0; j < i; j++)
                cov[(size_t)j * (size_t)d + (size_t)i] = cov[(size_t)i * (size_t)d + (size_t)j];
        dsyev_("V", "U", &d, cov, &d, w, work, &lwork, &info);
        if (info == 0) {
            for (int c = 0; c < p; c++) /* ascending eigenvalues: the last columns */
                memcpy(comp + (size_t)c * (size_t)d, cov + (size_t)(d - 1 - c) * (size_t)d,
                       sizeof *comp * (size_t)d);
            rc = 0;
        }
    }
    free(cov);
    free(w);
    free(work);
    return rc;
}

static double dot(const double *a, const double *b, int d)
{
    double s = 0;
    for (int j = 0; j < d; j++)
        s += a[j] * b[j];
    return s;
}

/* The features [1, z_1..z_p, z_i z_j (i <= j < nq)] of the components z. */
static void features_of(const double *z, int p, int nq, double *f)
{
    f[0] = 1;
    for (int c = 0; c < p; c++)
        f[c + 1] = z[c];
    int m = p + 1;
    for (int i = 0; i < nq; i++)
        for (int j = i; j < nq; j++)
            f[m++] = z[i] * z[j];
}

/* The features of normalized shape x (d - M). */
static void features(const double *comp, int p, int nq, const double *x, int d, double *f)
{
    double z[FMC_MAX_COMPONENTS];
    for (int c = 0; c < p; c++)
        z[c] = dot(comp + (size_t)c * (size_t)d, x, d);
    features_of(z, p, nq, f);
}

/* The ridge regression of the offsets on the features of the samples with
 * use(r) (r % 4 != 0 when held is set, else all) into coef ((p+1) x d). */
static int fit_coef(const samples *sp, const double *comp, int p, int nq, int held,
                    double *coef)
{
    const int d = sp->d, q = n_features(p, nq);
    double *A = calloc((size_t)q * (size_t)q, sizeof *A);
    double *B = calloc((size_t)q * (size_t)d, sizeof *B); /* column-major q x d */
    double f[FMC_MAX_FEATURES];
    int rc = -1;
    if (A && B) {
        for (int r = 0; r < sp->m; r++) {
            if (held && r % 4 == 0)
                continue;
            const double *x = sp->x + (size_t)r * (size_t)d, *e = sp->e + (size_t)r * (size_t)d;
            features(comp, p, nq, x, d, f);
            for (int i = 0; i < q; i++) {
                for (int j = 0; j < q; j++)
                    A[i * q + j] += f[i] * f[j];
                for (int j = 0; j < d; j++)
                    B[(size_t)j * (size_t)q + (size_t)i] += f[i] * e[j];
            }
        }
        for (int i = 1; i < q; i++)
            A[i * q + i] *= 1.0 + FMC_RIDGE;
        int info = 0;
        dposv_("U", &q, &d, A, &q, B, &q, &info);
        if (info == 0) {
            for (int i = 0; i < q; i++)
                for (int j = 0; j < d; j++)
                    coef[(size_t)i * (size_t)d + (size_t)j] = B[(size_t)j * (size_t)q + (size_t)i];
            rc = 0;
        }
    }
    free(A);
    free(B);
    return rc;
}

/* Mean pixel error of the corrected points on the held-out samples (every
 * fourth). */
static double held_error(const samples *sp, const double *comp, int p, int nq,
                         const double *coef)
{
    const int d = sp->d, n = sp->n, q = n_features(p, nq);
    double f[FMC_MAX_FEATURES], sum = 0;
    long cnt = 0;
    for (int r = 0; r < sp->m; r += 4) {
        const double *x = sp->x + (size_t)r * (size_t)d, *e = sp->e + (size_t)r * (size_t)d;
        features(comp, p, nq, x, d, f);
        for (int k = 0; k < n; k++) {
            double ex = e[2 * k], ey = e[2 * k + 1];
            for (int i = 0; i < q; i++) {
                ex -= f[i] * coef[(size_t)i * (size_t)d + 2 * (size_t)k];
                ey -= f[i] * coef[(size_t)i * (size_t)d + 2 * (size_t)k + 1];
            }
            sum += hypot(ex, ey) / sp->s[r];
            cnt++;
        }
    }
    return sum / (double)cnt;
}

fm_status fmc_learn(const float *det, const float *truth, int m, int n, int max_comp,
                    fmc_calibration *out, double *held_px, double *raw_px, char *err,
                    size_t err_size)
{
    if (!det || !truth || !out || n < 3 || m < 8 || max_comp < 0 ||
        max_comp > FMC_MAX_COMPONENTS || max_comp > 2 * n)
        return fmc_err(FM_E_ARG, err, err_size,
                       "calibration: bad arguments (%d samples of %d points, up to %d "
                       "components; at least 8 samples and 3 points)",
                       m, n, max_comp);
    fmc_init(out);
    const int d = 2 * n;
    samples sp = {m, n, d, NULL, NULL, NULL};
    sp.x = malloc(sizeof *sp.x * (size_t)m * (size_t)d);
    sp.e = malloc(sizeof *sp.e * (size_t)m * (size_t)d);
    sp.s = malloc(sizeof *sp.s * (size_t)m);
    double *M = malloc(sizeof *M * (size_t)d);
    double *comp = calloc((size_t)d * (size_t)(max_comp ? max_comp : 1), sizeof *comp);
    double *coef = calloc((size_t)d * (size_t)FMC_MAX_FEATURES, sizeof *coef);
    fm_status st = FM_OK;
    if (!sp.x || !sp.e || !sp.s || !M || !comp || !coef) {
        st = fmc_err(FM_E_NOMEM, err, err_size, "calibration: out of memory");
        goto done;
    }
    int rc = normalize_samples(det, truth, &sp, M);
    if (rc) {
        st = rc == -2 ? fmc_err(FM_E_NOMEM, err, err_size, "calibration: out of memory")
                      : fmc_err(FM_E_ARG, err, err_size,
                                "calibration: a degenerate (or non-finite) predicted shape");
        goto done;
    }
    if (raw_px) {
        double sum = 0;
        for (int r = 0; r < m; r++)
            for (int k = 0; k < n; k++) {
                const float *D = det + (size_t)r * (size_t)d, *T = truth + (size_t)r * (size_t)d;
                sum += hypot(T[2 * k] - D[2 * k], T[2 * k + 1] - D[2 * k + 1]);
            }
        *raw_px = sum / ((double)m * n);
    }
    if (max_comp && principal_dirs(&sp, max_comp, comp)) {
        st = fmc_err(FM_E_NOMEM, err, err_size, "calibration: the shape components failed");
        goto done;
    }
    /* P on the held-out samples; the directions are the shapes' own (no
     * truth in them), so they are computed once on all samples. */
    double held[FMC_MAX_COMPONENTS + 1], best_err = HUGE_VAL;
    for (int p = 0; p <= max_comp; p++) {
        held[p] = HUGE_VAL;
        if (fit_coef(&sp, comp, p, 0, 1, coef) == 0)
            held[p] = held_error(&sp, comp, p, 0, coef);
        if (held_px)
            held_px[p] = held[p];
        best_err = fmin(best_err, held[p]);
    }
    /* The fewest components within FMC_PARSIMONY of the best: past some P
     * the held-out error is flat (0.5 % between 17 and 32 on the
     * procedural head) and the extra coefficients fit the held-out noise. */
    int best = 0;
    while (best < max_comp && !(held[best] <= best_err * (1 + FMC_PARSIMONY)))
        best++;
    /* Then the products of the first components (the offsets of the jaw
     * line turn with the head: not linear in the yaw component), chosen
     * the same way. */
    int max_q = best < FMC_MAX_QUAD ? best : FMC_MAX_QUAD;
    double qheld[FMC_MAX_QUAD + 1], qbest = held[best];
    qheld[0] = held[best];
    for (int nq = 1; nq <= max_q; nq++) {
        qheld[nq] = HUGE_VAL;
        if (fit_coef(&sp, comp, best, nq, 1, coef) == 0)
            qheld[nq] = held_error(&sp, comp, best, nq, coef);
        qbest = fmin(qbest, qheld[nq]);
    }
    int best_q = 0;
    while (best_q < max_q && !(qheld[best_q] <= qbest * (1 + FMC_PARSIMONY)))
        best_q++;
    if (fmc_alloc(out, n, best, best_q)) {
        st = fmc_err(FM_E_NOMEM, err, err_size, "calibration: out of memory");
        goto done;
    }
    memcpy(out->mean, M, sizeof *M * (size_t)d);
    memcpy(out->comp, comp, sizeof *comp * (size_t)d * (size_t)best);
    out->held_px = qheld[best_q];
    if (fit_coef(&sp, comp, best, best_q, 0, out->coef)) {
        fmc_free(out);
        st = fmc_err(FM_E_ARG, err, err_size, "calibration: the offset regression failed");
    }
done:
    free(sp.x);
    free(sp.e);
    free(sp.s);
    free(M);
    free(comp);
    free(coef);
    return st;
}

fm_status fmc_apply(const fmc_calibration *c, const float *det, float *out)
{
    if (!c || !det || !out || !c->mean)
        return FM_E_ARG;
    const int n = c->n, d = 2 * n;
    simil s;
    if (align_shape(det, c->mean, n, &s)) {
        if (out != det)
            memcpy(out, det, sizeof *out * (size_t)d);
        return FM_E_ARG;
    }
    /* z_j = comp_j . (A (D - c) - M), accumulated point by point. */
    double z[FMC_MAX_COMPONENTS] = {0};
    for (int k = 0; k < n; k++) {
        double x, y;
        simil_lin(&s, det[2 * k] - s.cx, det[2 * k + 1] - s.cy, &x, &y);
        x -= c->mean[2 * k];
        y -= c->mean[2 * k + 1];
        for (int j = 0; j < c->n_comp; j++)
            z[j] += c->comp[(size_t)j * (size_t)d + 2 * (size_t)k] * x +
                    c->comp[(size_t)j * (size_t)d + 2 * (size_t)k + 1] * y;
    }
    double f[FMC_MAX_FEATURES];
    features_of(z, c->n_comp, c->n_quad, f);
    const int nf = n_features(c->n_comp, c->n_quad);
    /* A^-1 = [a b; -b a] / (a^2 + b^2). */
    simil inv = {0, 0, s.a / (s.a * s.a + s.b * s.b), -s.b / (s.a * s.a + s.b * s.b)};
    for (int k = 0; k < n; k++) {
        double ex = 0, ey = 0;
        for (int j = 0; j < nf; j++) {
            ex += f[j] * c->coef[(size_t)j * (size_t)d + 2 * (size_t)k];
            ey += f[j] * c->coef[(size_t)j * (size_t)d + 2 * (size_t)k + 1];
        }
        double ox, oy;
        simil_lin(&inv, ex, ey, &ox, &oy);
        out[2 * k] = (float)(det[2 * k] + ox);
        out[2 * k + 1] = (float)(det[2 * k + 1] + oy);
    }
    return FM_OK;
}

/* ---- the file ------------------------------------------------------------- */

fm_status fmc_write(const char *path, const fmc_calibration *c, const char *comment, char *err,
                    size_t err_size)
{
    /* through a temporary renamed into place (tools/io/outfile.h): a device
     * or a directory is refused, an old file kept when anything fails */
    fmio_out *o;
    fm_status st = fmio_out_open(path, 0, &o, err, err_size);
    if (st != FM_OK)
        return st;
    FILE *f = fmio_out_file(o);
    const int d = 2 * c->n, p = c->n_comp, nf = n_features(p, c->n_quad);
    fprintf(f, "fmsetup-calibration 1\n");
    if (comment)
        fprintf(f, "# %s\n", comment);
    fprintf(f, "# the predictor's points -> the face model's landmarks (fmsetup calibrate;\n"
               "# tools/fmsetup/calibrate.h): per landmark the reference point, %d shape\n"
               "# components and %d offset coefficients, each x y, face-normalized frame\n",
            p, nf);
    fprintf(f, "landmarks %d\ncomponents %d\nquadratic %d\nrefine %d %d\n", c->n, p, c->n_quad,
            c->mirror, c->boxes);
    for (int k = 0; k < c->n; k++) {
        fprintf(f, "%d %.9g %.9g", k, c->mean[2 * k], c->mean[2 * k + 1]);
        for (int j = 0; j < p; j++)
            fprintf(f, " %.9g %.9g", c->comp[(size_t)j * (size_t)d + 2 * (size_t)k],
                    c->comp[(size_t)j * (size_t)d + 2 * (size_t)k + 1]);
        for (int j = 0; j < nf; j++)
            fprintf(f, " %.9g %.9g", c->coef[(size_t)j * (size_t)d + 2 * (size_t)k],
                    c->coef[(size_t)j * (size_t)d + 2 * (size_t)k + 1]);
        fprintf(f, "\n");
    }
    return fmio_out_commit(o, err, err_size);
}

/* The next line that is not blank nor a comment into line; 0 at the end. */
static int next_line(FILE *f, char *line, size_t size, int *ln)
{
    while (fgets(line, (int)size, f)) {
        (*ln)++;
        const char *p = line;
        while (*p == ' ' || *p == '\t')
            p++;
        if (*p != '#' && *p != '\n' && *p != '\r' && *p != '\0')
            return 1;
    }
    return 0;
}

/* "KEY VALUE" with VALUE an integer in [lo, hi]. */
static int header_int(const char *line, const char *key, int lo, int hi, int *v)
{
    size_t kl = strlen(key);
    if (strncmp(line, key, kl) != 0 || (line[kl] != ' ' && line[kl] != '\t'))
        return 0;
    char *end;
    errno = 0;
    long x = strtol(line + kl, &end, 10);
    while (*end == ' ' || *end == '\t' || *end == '\r' || *end == '\n')
        end++;
    if (errno || *end || x < lo || x > hi)
        return 0;
    *v = (int)x;
    return 1;
}

fm_status fmc_read(const char *path, int expect_n, fmc_calibration *c, char *err,
                   size_t err_size)
{
    fmc_init(c);
    FILE *f = fopen(path, "r");
    if (!f)
        return fmc_err(FM_E_IO, err, err_size, "%s: %s", path, strerror(errno));
    char line[16384];
    int ln = 0, n = 0, p = 0;
    fm_status st = FM_E_PARSE;
    if (!next_line(f, line, sizeof line, &ln) || strncmp(line, "fmsetup-calibration 1", 21) != 0) {
        fmc_err(st, err, err_size,
                "%s:%d: not a calibration file (expected 'fmsetup-calibration 1': made by "
                "fmsetup calibrate)",
                path, ln);
        goto done;
    }
    if (!next_line(f, line, sizeof line, &ln) ||
        !header_int(line, "landmarks", 1, FM_MAX_LANDMARKS, &n)) {
        fmc_err(st, err, err_size, "%s:%d: expected 'landmarks N' (1-%d)", path, ln,
                FM_MAX_LANDMARKS);
        goto done;
    }
    if (n != expect_n) {
        fmc_err(st, err, err_size,
                "%s:%d: a calibration of %d landmarks, but the face model has %d", path, ln, n,
                expect_n);
        goto done;
    }
    if (!next_line(f, line, sizeof line, &ln) ||
        !header_int(line, "components", 0, FMC_MAX_COMPONENTS, &p)) {
        fmc_err(st, err, err_size, "%s:%d: expected 'components P' (0-%d)", path, ln,
                FMC_MAX_COMPONENTS);
        goto done;
    }
    int nq = 0;
    if (!next_line(f, line, sizeof line, &ln) ||
        !header_int(line, "quadratic", 0, p < FMC_MAX_QUAD ? p : FMC_MAX_QUAD, &nq)) {
        fmc_err(st, err, err_size, "%s:%d: expected 'quadratic Q' (0-%d, at most the components)",
                path, ln, FMC_MAX_QUAD);
        goto done;
    }
    int mirror = 0, boxes = 1;
    char *end;
    if (!next_line(f, line, sizeof line, &ln) || strncmp(line, "refine ", 7) != 0 ||
        (mirror = (int)strtol(line + 7, &end, 10), mirror != 0 && mirror != 1) ||
        !header_int(end, "", 1, FMD_MAX_BOXES, &boxes)) {
        fmc_err(st, err, err_size, "%s:%d: expected 'refine MIRROR BOXES' (0 or 1, 1-%d)", path,
                ln, FMD_MAX_BOXES);
        goto done;
    }
    if (fmc_alloc(c, n, p, nq)) {
        st = fmc_err(FM_E_NOMEM, err, err_size, "%s: out of memory", path);
        goto done;
    }
    c->mirror = mirror;
    c->boxes = boxes;
    const int d = 2 * n, nf = n_features(p, nq), want = 2 + 2 * p + 2 * nf;
    for (int k = 0; k < n; k++) {
        if (!next_line(f, line, sizeof line, &ln)) {
            fmc_err(st, err, err_size, "%s:%d: landmark %d is missing (%d lines of landmarks "
                                       "expected)",
                    path, ln, k, n);
            goto done;
        }
        char *q = line;
        errno = 0;
        long kk = strtol(q, &end, 10);
        if (end == q || errno || kk != k) {
            fmc_err(st, err, err_size, "%s:%d: expected landmark %d first", path, ln, k);
            goto done;
        }
        q = end;
        double v[2 + 2 * FMC_MAX_COMPONENTS + 2 * FMC_MAX_FEATURES];
        int got = 0;
        for (;;) {
            while (*q == ' ' || *q == '\t')
                q++;
            if (*q == '\n' || *q == '\r' || *q == '\0')
                break;
            double x = strtod(q, &end);
            if (end == q || !isfinite(x) || got == want) {
                got = -1;
                break;
            }
            v[got++] = x;
            q = end;
        }
        if (got != want) {
            fmc_err(st, err, err_size,
                    "%s:%d: landmark %d: expected %d finite numbers after the index (%d "
                    "components)",
                    path, ln, k, want, p);
            goto done;
        }
        c->mean[2 * k] = v[0];
        c->mean[2 * k + 1] = v[1];
        for (int j = 0; j < p; j++) {
            c->comp[(size_t)j * (size_t)d + 2 * (size_t)k] = v[2 + 2 * j];
            c->comp[(size_t)j * (size_t)d + 2 * (size_t)k + 1] = v[3 + 2 * j];
        }
        for (int j = 0; j < nf; j++) {
            c->coef[(size_t)j * (size_t)d + 2 * (size_t)k] = v[2 + 2 * p + 2 * j];
            c->coef[(size_t)j * (size_t)d + 2 * (size_t)k + 1] = v[3 + 2 * p + 2 * j];
        }
    }
    if (next_line(f, line, sizeof line, &ln)) {
        fmc_err(st, err, err_size, "%s:%d: more lines than the %d landmarks", path, ln, n);
        goto done;
    }
    double ss = 0;
    for (int j = 0; j < d; j++)
        ss += c->mean[j] * c->mean[j];
    if (!(ss > 0)) {
        fmc_err(st, err, err_size, "%s: the reference shape is all zero", path);
        goto done;
    }
    st = ferror(f) ? fmc_err(FM_E_IO, err, err_size, "%s: read error", path) : FM_OK;
done:
    fclose(f);
    if (st != FM_OK)
        fmc_free(c);
    return st;
}

/* ---- the renders ------------------------------------------------------------ */

void fmc_map_apply(const fmc_map *m, const float *ibug, float *out)
{
    for (int k = 0; k < m->n; k++) {
        int a = m->a[k], b = m->b[k];
        out[2 * k] = b < 0 ? ibug[2 * a] : 0.5f * (ibug[2 * a] + ibug[2 * b]);
        out[2 * k + 1] = b < 0 ? ibug[2 * a + 1] : 0.5f * (ibug[2 * a + 1] + ibug[2 * b + 1]);
    }
}

static float uniform(fmr_rng *g, float lo, float hi)
{
    return lo + (hi - lo) * (float)fmr_rng_uniform(g);
}

/* A protocol view's expression and head angles (o->protocol_share): one of
 * the setup protocol's shots (protocol.h) as a person imitates it, at 0.6-1
 * of the requested intensity and within +-6 degrees of the requested
 * yaw and pitch (+-4 of the roll). */
static void protocol_view(const fmf_face *face, fmr_rng *g, float *w_ex, float ypr[3])
{
    int shot = (int)(fmr_rng_u64(g) % (uint64_t)FMIO_PROTOCOL_SHOTS);
    const fmio_protocol_shot *d = &fmio_protocol()[shot];
    if (face->n_expr > 0) {
        fmio_protocol_weights(face, d, fmio_protocol_fallback(shot), w_ex);
        float scale = uniform(g, 0.6f, 1.0f);
        for (int j = 0; j < face->n_expr; j++)
            w_ex[j] *= scale;
    }
    ypr[0] = d->yaw + uniform(g, -6, 6);
    ypr[1] = d->pitch + uniform(g, -6, 6);
    ypr[2] = d->roll + uniform(g, -4, 4);
}

/* Render i's identity, expression and pose. */
static void random_view(const fmf_face *face, const fmc_render_opts *o, fmr_rng *g, float *w_id,
                        float *w_ex, fmr_view *v)
{
    for (int i = 0; i < face->n_id; i++) {
        float z = (float)fmr_rng_normal(g);
        z = z > 2.5f ? 2.5f : z < -2.5f ? -2.5f : z;
        w_id[i] = z * (face->id_sigma ? face->id_sigma[i] : 1.0f);
    }
    memset(w_ex, 0, sizeof *w_ex * (size_t)(face->n_expr ? face->n_expr : 1));
    float ypr[3];
    /* No draw at share 0: the views of a calibration without protocol views
     * stay the ones they were. */
    if (o->protocol_share > 0 && fmr_rng_uniform(g) < o->protocol_share) {
        protocol_view(face, g, w_ex, ypr);
    } else {
        int terms = face->n_expr ? (int)(fmr_rng_u64(g) % 4u) : 0;
        for (int t = 0; t < terms; t++)
            w_ex[fmr_rng_u64(g) % (uint64_t)face->n_expr] = uniform(g, 0.3f, 1.0f);
        ypr[0] = uniform(g, -35, 35);
        ypr[1] = uniform(g, -20, 20);
        ypr[2] = uniform(g, -15, 15);
    }
    fmio_ypr_deg_to_quat(ypr, v->rot);
    v->focal = o->focal > 0 ? o->focal : 0.95f * (float)o->width;
    v->w_id = w_id;
    v->w_ex = w_ex;
    v->trans[0] = uniform(g, -2, 2);
    v->trans[1] = 1.5f + uniform(g, -2, 2);
    v->trans[2] = -o->distance * uniform(g, 0.9f, 1.1f);
}

fm_status fmc_render_samples(const fmf_face *face, const fmc_map *map, fmd_detector *det,
                             const fmc_render_opts *o, int quiet, float *det_out,
                             float *truth_out, int *n_kept, char *err, size_t err_size)
{
    const int nl = (int)face->n_landmarks, n = map->n; /* n == nl: one map row per landmark */
    *n_kept = 0;
    fmr_renderer *r = NULL;
    fmio_image rgb = {0}, gray = {0};
    float *w_id = calloc((size_t)(face->n_id ? face->n_id : 1), sizeof *w_id);
    float *w_ex = calloc((size_t)(face->n_expr ? face->n_expr : 1), sizeof *w_ex);
    float *uv = malloc(sizeof *uv * 2 * (size_t)nl);
    fm_status st = FM_OK;
    if (!w_id || !w_ex || !uv) {
        st = fmc_err(FM_E_NOMEM, err, err_size, "out of memory");
        goto done;
    }
    if ((st = fmio_image_alloc(&rgb, o->width, o->height, 3, err, err_size)) != FM_OK ||
        (st = fmio_image_alloc(&gray, o->width, o->height, 1, err, err_size)) != FM_OK ||
        (st = fmr_create(&r, face, o->width, o->height, err, err_size)) != FM_OK)
        goto done;
    for (int i = 0; i < o->n_renders; i++) {
        fmr_rng g;
        fmr_rng_seed(&g, o->seed * 1000003ull + (unsigned long long)i);
        fmr_view v;
        random_view(face, o, &g, w_id, w_ex, &v);
        const fmr_lighting *light = &o->lightings[fmr_rng_u64(&g) % (uint64_t)o->n_lightings];
        fmr_set_background(r, (fmr_background_kind)(fmr_rng_u64(&g) % 3u),
                           (uint32_t)fmr_rng_u64(&g));
        if ((st = fmr_render(r, &v, light, (uint32_t)fmr_rng_u64(&g), rgb.data)) != FM_OK) {
            fmc_err(st, err, err_size, "calibration: rendering view %d failed", i);
            goto done;
        }
        fmr_rgb_to_gray(rgb.data, (size_t)o->width * (size_t)o->height, gray.data);
        fmr_project_landmarks(face, &v, o->width, o->height, uv);
        if (fmr_project_contour(face, &v, o->width, o->height, FMC_CONTOUR_RADIUS, uv) < 0) {
            st = fmc_err(FM_E_NOMEM, err, err_size, "out of memory");
            goto done;
        }
        fm_image fi;
        fmd_face found_face;
        int found = 0;
        if ((st = fmio_image_as_fm(&gray, &fi)) != FM_OK ||
            (st = fmd_find(det, &fi, FMD_UPSAMPLE_BELOW, &found_face, &found, err, err_size)) !=
                FM_OK)
            goto done;
        float *D = det_out + (size_t)*n_kept * 2 * (size_t)n;
        float *T = truth_out + (size_t)*n_kept * 2 * (size_t)n;
        int ok = found;
        if (found) {
            fmc_map_apply(map, found_face.pts, D);
            double e = 0, minx = HUGE_VAL, maxx = -HUGE_VAL;
            for (int k = 0; k < n; k++) {
                T[2 * k] = uv[2 * k];
                T[2 * k + 1] = uv[2 * k + 1];
                ok = ok && isfinite(T[2 * k]) && isfinite(T[2 * k + 1]);
                e += hypot(D[2 * k] - T[2 * k], D[2 * k + 1] - T[2 * k + 1]) / n;
                minx = fmin(minx, T[2 * k]);
                maxx = fmax(maxx, T[2 * k]);
            }
            /* A face found elsewhere (or a wild shape) is not a sample. */
            ok = ok && e < (maxx - minx) / 3;
        }
        *n_kept += ok;
        if (!quiet && ((i + 1) % 50 == 0 || i + 1 == o->n_renders))
            fprintf(stderr, "fmsetup calibrate: %d/%d views, %d faces kept\n", i + 1,
                    o->n_renders, *n_kept);
    }
done:
    fmr_destroy(r);
    fmio_image_free(&rgb);
    fmio_image_free(&gray);
    free(w_id);
    free(w_ex);
    free(uv);
    return st;
}

/* --- fmsetup calibrate: the command ---------------------------------------- */

void fmsetup_calibrate_usage(FILE *fp)
{
    fprintf(fp,
            "usage: fmsetup calibrate [options] FACE.fmf -o CAL.txt\n"
            "\n"
            "calibrate: learn where the predictor's points lie from the face model's own\n"
            "  landmark definitions: render FACE.fmf (random identities, poses, expressions,\n"
            "  backgrounds), detect, and fit the offset per landmark in a face-normalized\n"
            "  frame, as a function of the predicted shape (tools/fmsetup/calibrate.h); write\n"
            "  it to CAL.txt for label --calibration. Never rendered from the user's images.\n"
            "\n"
            "options:\n"
            "  -o CAL.txt        the calibration file (required)\n");
    fmsetup_detector_usage(fp);
    fprintf(fp,
            "  --size WxH        render size: the setup images' (default 320x240)\n"
            "  --focal F         focal length in pixels (default 0.95 * width, as fmsynth)\n"
            "  --distance CM     head distance (default 55, as fmsynth setup)\n"
            "  --lighting L,L..  fmsynth lighting presets, one per view at random (default\n"
            "                    office,outdoor,dim; give the setup's if it is known)\n"
            "  --renders N       views rendered (default 600)\n"
            "  --protocol S      this share of the views (0-1) imitate the setup protocol's\n"
            "                    shots (head angles +-6 degrees, 0.6-1 of each expression)\n"
            "                    instead of random ones (default 0.5)\n"
            "  --components P    at most P shape components (default 32, up to 32)\n"
            "  --seed S          the views' random seed (default 1)\n"
            "  -q, --quiet       no progress, only the last line\n"
            "  -h, --help        this help\n"
            "\n"
            "Exit status: 0 written, 1 error (message on stderr; also fewer than 8 views\n"
            "with a face), 2 bad usage.\n");
}

typedef struct calib_opts {
    const char *face_path, *out, *map_path, *predictor;
    fmc_render_opts r;
    int max_comp, quiet, mirror, boxes;
} calib_opts;

/* fmsetup calibrate: renders, detection, the fit of the calibration, the
 * file. 0 or 1 (message on stderr). */
static int calibrate(const calib_opts *o)
{
    char err[1024];
    fmf_face face;
    fmf_face_init(&face);
    static fmc_map map;
    fmd_detector *det = NULL;
    fmc_calibration cal;
    fmc_init(&cal);
    float *dets = NULL, *truth = NULL;
    int rc = 1;
    /* the output before the renders, which take a minute */
    if (fmio_out_check(o->out, 0, err, sizeof err) != FM_OK ||
        fmf_face_read(&face, o->face_path, err, sizeof err) != FM_OK) {
        fprintf(stderr, "fmsetup: %s\n", err);
        goto out;
    }
    if (fmsetup_face_map(stderr, o->face_path, &face, o->map_path, &map))
        goto out;
    if (face.n_tris <= 0) {
        fprintf(stderr, "fmsetup: %s: the face model has no mesh to render\n", o->face_path);
        goto out;
    }
    if (fmsetup_open_detector(stderr, o->predictor, o->mirror, o->boxes, &det))
        goto out;
    size_t per = (size_t)o->r.n_renders * 2 * (size_t)map.n;
    dets = malloc(sizeof *dets * per);
    truth = malloc(sizeof *truth * per);
    if (!dets || !truth) {
        fprintf(stderr, "fmsetup: out of memory\n");
        goto out;
    }
    int kept = 0;
    if (fmc_render_samples(&face, &map, det, &o->r, o->quiet, dets, truth, &kept, err,
                           sizeof err) != FM_OK) {
        fprintf(stderr, "fmsetup: %s\n", err);
        goto out;
    }
    double held[FMC_MAX_COMPONENTS + 1], raw = 0;
    if (kept < 8) {
        fprintf(stderr, "fmsetup: the face was found in %d of %d views (8 needed)\n", kept,
                o->r.n_renders);
        goto out;
    }
    int max_comp = o->max_comp < kept / 8 ? o->max_comp : kept / 8;
    if (fmc_learn(dets, truth, kept, map.n, max_comp, &cal, held, &raw, err, sizeof err) !=
        FM_OK) {
        fprintf(stderr, "fmsetup: %s\n", err);
        goto out;
    }
    cal.mirror = o->mirror;
    cal.boxes = o->boxes;
    char note[512];
    snprintf(note, sizeof note,
             "%s, %d of %d views (%dx%d, seed %llu): %.2f px raw, %.2f px held out "
             "calibrated",
             o->face_path, kept, o->r.n_renders, o->r.width, o->r.height, o->r.seed, raw,
             cal.held_px);
    if (fmc_write(o->out, &cal, note, err, sizeof err) != FM_OK) {
        fprintf(stderr, "fmsetup: %s\n", err);
        goto out;
    }
    if (!o->quiet) {
        printf("held-out mean point error by shape components:");
        for (int p = 0; p <= max_comp; p++)
            printf(" %d: %.3f", p, held[p]);
        printf(" px\n");
    }
    printf("calibration: %d of %d views, predictor %.2f px from the model's landmarks, "
           "calibrated %.2f px (held out, %d components, products of %d); wrote %s\n",
           kept, o->r.n_renders, raw, cal.held_px, cal.n_comp, cal.n_quad, o->out);
    rc = 0;
out:
    free(dets);
    free(truth);
    fmc_free(&cal);
    fmd_close(det);
    fmf_face_free(&face);
    return rc;
}

/* --lighting NAME,NAME,...: fmsynth's presets into r. 0, or -1 with a
 * message. */
static int parse_lightings(const char *list, fmc_render_opts *r)
{
    r->n_lightings = 0;
    const char *p = list;
    for (;;) {
        size_t len = strcspn(p, ",");
        char name[FMR_NAME_MAX];
        if (len == 0 || len >= sizeof name || r->n_lightings == FMC_MAX_LIGHTINGS) {
            fprintf(stderr, "fmsetup: --lighting %s: expected up to %d preset names, comma "
                            "separated\n",
                    list, FMC_MAX_LIGHTINGS);
            return -1;
        }
        memcpy(name, p, len);
        name[len] = '\0';
        if (fmr_lighting_preset(name, &r->lightings[r->n_lightings]) != FM_OK) {
            fprintf(stderr, "fmsetup: --lighting: unknown lighting '%s' (fmsynth's presets:",
                    name);
            for (int i = 0; fmr_lighting_names[i]; i++)
                fprintf(stderr, " %s", fmr_lighting_names[i]);
            fprintf(stderr, ")\n");
            return -1;
        }
        r->n_lightings++;
        if (!p[len])
            return 0;
        p += len + 1;
    }
}

int fmsetup_calibrate_main(int argc, char **argv)
{
    calib_opts o;
    memset(&o, 0, sizeof o);
    o.r.width = 320;
    o.r.height = 240;
    o.r.distance = 55;
    o.r.n_renders = 600;
    o.r.seed = 1;
    /* Half the views near the protocol's shots, which is what label is
     * given: on fmsynth setups the labels' constant offsets halve against
     * random views alone, and all of them (1) leave the mouth's larger
     * (docs/results.md); the other half keeps the poses and expressions a
     * user gets wrong covered. */
    o.r.protocol_share = 0.5f;
    o.max_comp = FMC_MAX_COMPONENTS;
    o.boxes = 1;
    const char *lightings = "office,outdoor,dim";
    for (int i = 2; i < argc; i++) {
        const char *a = argv[i];
        double v;
        if (!strcmp(a, "-h") || !strcmp(a, "--help")) {
            fmsetup_calibrate_usage(stdout);
            return 0;
        } else if (!strcmp(a, "-q") || !strcmp(a, "--quiet")) {
            o.quiet = 1;
        } else if (!strcmp(a, "--mirror")) {
            o.mirror = 1;
        } else if (!strcmp(a, "-o") || !strcmp(a, "--map") || !strcmp(a, "--predictor") ||
                   !strcmp(a, "--renders") || !strcmp(a, "--size") || !strcmp(a, "--focal") ||
                   !strcmp(a, "--distance") || !strcmp(a, "--seed") ||
                   !strcmp(a, "--components") || !strcmp(a, "--lighting") ||
                   !strcmp(a, "--boxes") || !strcmp(a, "--protocol")) {
            if (i + 1 >= argc) {
                fprintf(stderr, "fmsetup: %s needs a value (see --help)\n", a);
                return 2;
            }
            const char *s = argv[++i];
            if (!strcmp(a, "-o")) {
                o.out = s;
            } else if (!strcmp(a, "--map")) {
                o.map_path = s;
            } else if (!strcmp(a, "--predictor")) {
                o.predictor = s;
            } else if (!strcmp(a, "--lighting")) {
                lightings = s;
            } else if (!strcmp(a, "--protocol")) {
                if (!fmio_parse_option("fmsetup", a, s, 0, 1, &v))
                    return 2;
                o.r.protocol_share = (float)v;
            } else if (!strcmp(a, "--boxes")) {
                if (!fmio_parse_option("fmsetup", a, s, 1, FMD_MAX_BOXES, &v))
                    return 2;
                o.boxes = (int)v;
            } else if (!strcmp(a, "--size")) {
                /* the renderer's buffer: at most 4096 a side */
                if (!fmsetup_parse_size(s, 4096, &o.r.width, &o.r.height))
                    return 2;
            } else if (!strcmp(a, "--renders")) {
                if (!fmio_parse_option("fmsetup", a, s, 8, 100000, &v))
                    return 2;
                o.r.n_renders = (int)v;
            } else if (!strcmp(a, "--focal")) {
                if (!fmio_parse_option("fmsetup", a, s, 1, 1e6, &v))
                    return 2;
                o.r.focal = (float)v;
            } else if (!strcmp(a, "--distance")) {
                if (!fmio_parse_option("fmsetup", a, s, 5, 1000, &v))
                    return 2;
                o.r.distance = (float)v;
            } else if (!strcmp(a, "--seed")) {
                if (!fmio_parse_option("fmsetup", a, s, 0, 4294967295.0, &v))
                    return 2;
                o.r.seed = (unsigned long long)v;
            } else {
                if (!fmio_parse_option("fmsetup", a, s, 0, FMC_MAX_COMPONENTS, &v))
                    return 2;
                o.max_comp = (int)v;
            }
        } else if (fmsetup_operand(a, &o.face_path)) {
            return 2;
        }
    }
    if (!o.face_path || !o.out) {
        fprintf(stderr, "fmsetup: calibrate needs FACE.fmf and -o CAL.txt (see --help)\n");
        return 2;
    }
    if (parse_lightings(lightings, &o.r))
        return 2;
    return calibrate(&o);
}
