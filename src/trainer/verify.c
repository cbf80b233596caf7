/*
 * verify.c - train the face verifier (verify.h, docs/training.md "Face
 * verifier"): real AdaBoost over ferns of pixel-pair comparisons on the
 * histogram-normalized samples at a motion, positives the setup shots at
 * their fitted motion and small perturbations of it, negatives the motions a
 * lost tracker sits at (the face shifted or mis-scaled, elsewhere in the
 * frame, on noise and gradients). The threshold comes from held-out shots:
 * each fold of shots is scored by a verifier trained without it, and the
 * threshold is the reject_rate quantile of those positives' scores.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "relight.h" /* fmt__parallel */
#include "runtime/geometry.h"
#include "verify.h"

#define VERIFY_STREAM 0x7665726966ULL /* "verif": rng purpose of this file */
#define SCORE_STEPS 256.0f            /* score steps per unit of half log-odds */
#define MAX_BIN_SCORE 3.0f            /* |bin score| cap, half log-odds */
#define N_SYNTH 3                     /* synthetic negative images */

void fmt_verify_params_default(fmt_verify_params *p)
{
    memset(p, 0, sizeof *p);
    p->n_points = 200;
    p->n_ferns = 128;
    p->depth = 3;
    p->candidates = 128;
    p->n_pos = 15;
    p->n_neg = 48;
    p->n_regressed = 24;
    p->reject_rate = 0.01f;
    p->folds = 4;
    p->crop_share = FMT_CROP_SHARE_DEFAULT;
    p->seed = 1;
    p->threads = 2;
}

/* One training sample: an image, a motion, its class and fold. */
typedef struct {
    int img;   /* < n_shots: a setup shot; n_shots + k: synthetic image k */
    int pos;   /* 1: a face */
    int kind;  /* negatives: 0 shifted, 1 scaled, 2 elsewhere, 3 synthetic, 4 regressed;
                  positives: 0 fitted, 1 perturbed, 4 regressed */
    int fold;  /* -1: unused (a regressed start that ended between the classes) */
} vsample;

typedef struct {
    const fmt_train_input *in;
    const fmt_verify_params *p;
    fmt_model *m;
    int n, dim, np;
    vsample *s;
    float *x;     /* n * dim motions */
    uint8_t *v;   /* n * np appearance vectors */
    uint8_t *vc;  /* the same by point (np * n): a candidate pair reads two rows */
    uint8_t *synth; /* N_SYNTH images */
    double *w;    /* (folds + 1) * n weights, a block per boost */
    int *bin;     /* (folds + 1) * n bin indices of the fern in progress, likewise */
    float *score; /* n held-out scores */
    int per_shot; /* samples per shot, the shots' first */
    fmt_verifier *fold_vf; /* folds verifiers, fold f trained without it */
} vtrainer;

static float urand(fmt__rng *r, float a, float b)
{
    return a + (b - a) * (float)fmt__rng_uniform(r);
}

/* A small random rotation (up to deg degrees) applied to q in place. */
static void jitter_rot(fmt__rng *r, float *q, float deg)
{
    float ax[3] = {(float)fmt__rng_normal(r), (float)fmt__rng_normal(r), (float)fmt__rng_normal(r)};
    float n = sqrtf(ax[0] * ax[0] + ax[1] * ax[1] + ax[2] * ax[2]);
    if (!(n > 1e-6f))
        return;
    float dq[4], out[4];
    fm__quat_from_axis_angle(ax, urand(r, 0, deg) * 0.01745329f, dq);
    fm__quat_mul(dq, q, out);
    fm__quat_normalize(out);
    memcpy(q, out, sizeof out);
}

/* A positive's perturbation: what a tracked result may be off by (a few
 * percent of the face in position and scale, a few degrees), and now and
 * then another shot's expression (the regressor lags expressions briefly). */
static void perturb(const vtrainer *vt, fmt__rng *r, float *x, float s)
{
    const int ne = vt->in->n_expr;
    if (fmt__rng_uniform(r) < 0.25) {
        int o = fmt__rng_int(r, vt->in->n_shots);
        memcpy(x, vt->in->setup_x + (size_t)o * (size_t)vt->dim, (size_t)ne * sizeof(float));
    }
    jitter_rot(r, x + ne, 4.0f);
    float *T = x + ne + 4;
    T[0] += urand(r, -0.04f, 0.04f) * s;
    T[1] += urand(r, -0.04f, 0.04f) * s;
    const float k = urand(r, 0.94f, 1.06f);
    for (int c = 0; c < 3; c++)
        T[c] /= k;
}

/* The projected face centre and size (pixels) of motion x: the neutral
 * landmarks' mean and largest extent at the depth of T. */
static void face_px(const vtrainer *vt, const float *x, float s, float *u, float *v, float *size)
{
    const float *T = x + vt->in->n_expr + 4, f = vt->in->focal;
    *u = 0.5f * (float)(vt->in->image_w - 1) + f * T[0] / -T[2];
    *v = 0.5f * (float)(vt->in->image_h - 1) - f * T[1] / -T[2];
    *size = f * s / -T[2];
}

/* A negative of the given kind (x starts at a shot's fitted motion). */
static void negative(const vtrainer *vt, fmt__rng *r, int kind, float *x, float s)
{
    const int ne = vt->in->n_expr, dim = vt->dim;
    float *T = x + ne + 4;
    const float Z0 = T[2];
    if (kind == 0) { /* the face shifted by 0.12-1 face sizes, any direction */
        perturb(vt, r, x, s);
        const float a = urand(r, 0, 6.2831853f), d = urand(r, 0.12f, 1.0f) * s;
        T[0] += d * cosf(a);
        T[1] += d * sinf(a);
    } else if (kind == 1) { /* mis-scaled about the same centre */
        perturb(vt, r, x, s);
        const float k = fmt__rng_uniform(r) < 0.5 ? urand(r, 0.5f, 0.83f) : urand(r, 1.2f, 2.0f);
        for (int c = 0; c < 3; c++)
            T[c] /= k;
    } else { /* anywhere in the frame, any setup pose, 0.5-2x the size */
        float u0, v0, s0;
        face_px(vt, x, s, &u0, &v0, &s0);
        for (int tries = 0; tries < 20; tries++) {
            const int o = fmt__rng_int(r, vt->in->n_shots);
            memcpy(x, vt->in->setup_x + (size_t)o * (size_t)dim, (size_t)(ne + 4) * sizeof(float));
            const float k = expf(urand(r, logf(0.5f), logf(2.0f)));
            const float Z = Z0 / k, f = vt->in->focal;
            const float u = urand(r, 0, (float)vt->in->image_w), v = urand(r, 0, (float)vt->in->image_h);
            T[2] = Z;
            T[0] = (u - 0.5f * (float)(vt->in->image_w - 1)) * -Z / f;
            T[1] = -(v - 0.5f * (float)(vt->in->image_h - 1)) * -Z / f;
            /* on a shot, not where its face is (that is a positive) */
            if (kind == 3 || hypotf(u - u0, v - v0) > 0.12f * s0 || k < 0.83f || k > 1.2f)
                break;
        }
    }
}

/* Three images of what a camera may show instead of a face: uniform noise,
 * a diagonal gradient, and blurred noise (blobs at a few face-feature scales). */
static void make_synth(uint8_t *img, int w, int h, uint64_t seed)
{
    fmt__rng r;
    fmt__rng_seed(&r, seed, VERIFY_STREAM + 1, 0);
    const size_t n = (size_t)w * (size_t)h;
    for (size_t i = 0; i < n; i++)
        img[i] = (uint8_t)fmt__rng_int(&r, 256);
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++)
            img[n + (size_t)y * (size_t)w + (size_t)x] =
                (uint8_t)(255.0f * (float)(x + y) / (float)(w + h > 2 ? w + h - 2 : 1));
    /* blurred noise: a box filter of a coarse random grid, bilinearly upsampled */
    const int cell = w / 24 > 2 ? w / 24 : 2, gw = w / cell + 2, gh = h / cell + 2;
    float *g = malloc((size_t)gw * (size_t)gh * sizeof *g);
    if (!g) {
        memset(img + 2 * n, 128, n);
        return;
    }
    for (int i = 0; i < gw * gh; i++)
        g[i] = (float)fmt__rng_uniform(&r) * 255.0f;
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++) {
            float fx = (float)x / (float)cell, fy = (float)y / (float)cell;
            int ix = (int)fx, iy = (int)fy;
            float ax = fx - (float)ix, ay = fy - (float)iy;
            const float *c = g + (size_t)iy * (size_t)gw + (size_t)ix;
            float val = (1 - ay) * ((1 - ax) * c[0] + ax * c[1]) + ay * ((1 - ax) * c[gw] + ax * c[gw + 1]);
            img[2 * n + (size_t)y * (size_t)w + (size_t)x] = (uint8_t)(val < 0 ? 0 : (val > 255 ? 255 : val));
        }
    free(g);
}

/* A regressed sample of shot i: the model's cascade (two passes, as a start
 * runs) from a box-like start near the face (neutral, frontal, shifted by up
 * to 0.4 face sizes, scaled 0.6-1.6x), classified by where it ended: within
 * 5 % of the face size (landmark RMSE) a face, beyond 10 % not (the results
 * a tracker really produces from a bad start), in between unused. */
static fm_status regressed(const vtrainer *vt, fmt__rng *r, int i, float *x, float s, vsample *out)
{
    const fmt_train_input *in = vt->in;
    const int ne = in->n_expr, nl = in->n_landmarks;
    const float *xs = in->setup_x + (size_t)i * (size_t)vt->dim;
    memset(x, 0, (size_t)ne * sizeof(float));
    x[ne] = 1;
    x[ne + 1] = x[ne + 2] = x[ne + 3] = 0;
    float *T = x + ne + 4;
    const float a = urand(r, 0, 6.2831853f), d = urand(r, 0, 0.4f) * s;
    T[0] += d * cosf(a);
    T[1] += d * sinf(a);
    const float k = expf(urand(r, logf(0.6f), logf(1.6f)));
    for (int c = 0; c < 3; c++)
        T[c] /= k;
    for (int pass = 0; pass < 2; pass++) {
        fm_status st = fmt_regress_apply(vt->m, &in->images[i], x);
        if (st != FM_OK)
            return st;
    }
    float work[3 * FM_MAX_LANDMARKS], uv[2 * FM_MAX_LANDMARKS], gt[2 * FM_MAX_LANDMARKS];
    fmt_project_landmarks(vt->m, x, work, uv);
    fmt_project_landmarks(vt->m, xs, work, gt);
    double e = 0;
    for (int q = 0; q < 2 * nl; q++)
        e += ((double)uv[q] - gt[q]) * ((double)uv[q] - gt[q]);
    e = sqrt(e / nl);
    const double s_px = in->focal * s / -xs[ne + 6];
    out->kind = 4;
    if (!(e == e) || !(x[ne + 6] < -1.0f) || e > 0.10 * s_px) {
        out->pos = 0;
        if (!(x[ne + 6] < -1.0f) || !(e == e)) /* behind the camera: the tracker drops it anyway */
            out->fold = -1;
    } else if (e < 0.05 * s_px) {
        out->pos = 1;
    } else {
        out->fold = -1;
    }
    return FM_OK;
}

static fm_image sample_image(const vtrainer *vt, int img)
{
    const fmt_train_input *in = vt->in;
    if (img < in->n_shots)
        return in->images[img];
    const size_t n = (size_t)in->image_w * (size_t)in->image_h;
    fm_image im = {vt->synth + (size_t)(img - in->n_shots) * n, in->image_w, in->image_h, in->image_w, 1};
    return im;
}

/* The samples of the verifier's points at motion x (runtime spec). */
static void verify_appearance_off(const fmt_model *m, const fm_image *img, const int32_t off[2], const float *x,
                                  uint8_t *out)
{
    const fmt_verifier *vf = &m->verify;
    fmt_stage st;
    memset(&st, 0, sizeof st);
    st.n_points = vf->n_points;
    st.point_landmark = vf->point_landmark;
    st.point_offset = vf->point_offset;
    float work[3 * FM_MAX_LANDMARKS];
    int32_t xy[2 * FM_MAX_POINTS];
    uint8_t raw[FM_MAX_POINTS];
    fmt__appearance_off(m, &st, img, off, x, work, xy, raw, out);
}

static void verify_appearance(const fmt_model *m, const fm_image *img, const float *x, uint8_t *out)
{
    static const int32_t none[2] = {0, 0};
    verify_appearance_off(m, img, none, x, out);
}

static int bin_of(const uint8_t *v, const uint16_t *pair, const int16_t *th, int depth)
{
    int b = 0;
    for (int f = 0; f < depth; f++)
        b |= ((int)v[pair[2 * f]] - (int)v[pair[2 * f + 1]] > th[f]) << f;
    return b;
}

static int32_t score_sum(const fmt_verifier *vf, const uint8_t *v, int n_ferns)
{
    int32_t sum = 0;
    const int nb = 1 << vf->depth;
    for (int k = 0; k < n_ferns; k++) {
        const int b = bin_of(v, vf->pair + (size_t)k * (size_t)vf->depth * 2,
                             vf->thresh + (size_t)k * (size_t)vf->depth, vf->depth);
        sum += vf->score[(size_t)k * (size_t)nb + (size_t)b];
    }
    return sum;
}

float fmt_verify_margin(const fmt_model *m, const fm_image *img, const float *x)
{
    const fmt_verifier *vf = &m->verify;
    if (vf->n_ferns <= 0)
        return 0.0f;
    uint8_t v[FM_MAX_POINTS];
    verify_appearance(m, img, x, v);
    return (float)(score_sum(vf, v, vf->n_ferns) - vf->threshold) * vf->unit;
}

/* Boost n_ferns ferns on the samples whose fold != hold (hold < 0: all),
 * with the weights w and bins bin (n each) of this boost's own. */
static void boost(const vtrainer *vt, fmt_verifier *vf, int hold, uint64_t seed, double *w, int *bin)
{
    const int n = vt->n, depth = vf->depth, nb = 1 << depth;
    const int np = vt->np, nc = vt->p->candidates;
    int cp = 0, cn = 0;
    for (int j = 0; j < n; j++)
        if (vt->s[j].fold != hold && vt->s[j].fold >= 0)
            vt->s[j].pos ? cp++ : cn++;
    for (int j = 0; j < n; j++) {
        w[j] = vt->s[j].fold == hold || vt->s[j].fold < 0 ? 0 : (vt->s[j].pos ? 0.5 / cp : 0.5 / cn);
    }
    const double eps = 1.0 / (double)(cp + cn);
    for (int k = 0; k < vf->n_ferns; k++) {
        fmt__rng r;
        fmt__rng_seed(&r, seed, VERIFY_STREAM + 2, (uint64_t)k);
        uint16_t *pair = vf->pair + (size_t)k * (size_t)depth * 2;
        int16_t *th = vf->thresh + (size_t)k * (size_t)depth;
        for (int j = 0; j < n; j++)
            bin[j] = 0;
        for (int f = 0; f < depth; f++) {
            double best = INFINITY;
            int ba = 0, bb = 1, bt = 0;
            for (int c = 0; c < nc; c++) {
                int a = fmt__rng_int(&r, np), b = fmt__rng_int(&r, np - 1);
                b += b >= a;
                /* a threshold where the data are: the difference in a random sample */
                const uint8_t *ca = vt->vc + (size_t)a * (size_t)n, *cb = vt->vc + (size_t)b * (size_t)n;
                const int qs = fmt__rng_int(&r, n);
                int t = ((int)ca[qs] - (int)cb[qs]) / 2;
                double W[2][32]; /* depth <= 5 */
                const int nb2 = 2 << f;
                memset(W, 0, sizeof W);
                for (int j = 0; j < n; j++) {
                    if (w[j] == 0)
                        continue;
                    int bit = (int)ca[j] - (int)cb[j] > t;
                    W[vt->s[j].pos][bin[j] | (bit << f)] += w[j];
                }
                double z = 0;
                for (int q = 0; q < nb2; q++)
                    z += sqrt(W[0][q] * W[1][q]);
                if (z < best) {
                    best = z;
                    ba = a;
                    bb = b;
                    bt = t;
                }
            }
            pair[2 * f] = (uint16_t)ba;
            pair[2 * f + 1] = (uint16_t)bb;
            th[f] = (int16_t)bt;
            const uint8_t *ca = vt->vc + (size_t)ba * (size_t)n, *cb = vt->vc + (size_t)bb * (size_t)n;
            for (int j = 0; j < n; j++)
                bin[j] |= ((int)ca[j] - (int)cb[j] > bt) << f;
        }
        double Wp[1 << FMT_MAX_FERN_DEPTH], Wn[1 << FMT_MAX_FERN_DEPTH];
        memset(Wp, 0, sizeof Wp);
        memset(Wn, 0, sizeof Wn);
        for (int j = 0; j < n; j++)
            (vt->s[j].pos ? Wp : Wn)[bin[j]] += w[j];
        int16_t *sc = vf->score + (size_t)k * (size_t)nb;
        for (int q = 0; q < nb; q++) {
            double h = 0.5 * log((Wp[q] + eps) / (Wn[q] + eps));
            h = h > MAX_BIN_SCORE ? MAX_BIN_SCORE : (h < -MAX_BIN_SCORE ? -MAX_BIN_SCORE : h);
            sc[q] = (int16_t)lrint(h * SCORE_STEPS);
        }
        double tot = 0;
        for (int j = 0; j < n; j++) {
            if (w[j] == 0)
                continue;
            const double h = (double)sc[bin[j]] / SCORE_STEPS;
            w[j] *= exp(vt->s[j].pos ? -h : h);
            tot += w[j];
        }
        for (int j = 0; j < n && tot > 0; j++)
            w[j] /= tot;
    }
}

static int cmp_float(const void *a, const void *b)
{
    float x = *(const float *)a, y = *(const float *)b;
    return (x > y) - (x < y);
}

static fm_status set_err(char *err, size_t n, const char *msg, fm_status st)
{
    if (err && n)
        snprintf(err, n, "%s", msg);
    return st;
}

static int alloc_verifier(fmt_verifier *vf, const fmt_verify_params *p)
{
    memset(vf, 0, sizeof *vf);
    vf->n_points = p->n_points;
    vf->depth = p->depth;
    vf->n_ferns = p->n_ferns;
    vf->unit = 1.0f / SCORE_STEPS;
    vf->point_landmark = calloc((size_t)p->n_points, sizeof *vf->point_landmark);
    vf->point_offset = calloc((size_t)p->n_points * 3, sizeof *vf->point_offset);
    vf->pair = calloc((size_t)p->n_ferns * (size_t)p->depth * 2, sizeof *vf->pair);
    vf->thresh = calloc((size_t)p->n_ferns * (size_t)p->depth, sizeof *vf->thresh);
    vf->score = calloc((size_t)p->n_ferns << p->depth, sizeof *vf->score);
    return vf->point_landmark && vf->point_offset && vf->pair && vf->thresh && vf->score;
}

static void free_verifier(fmt_verifier *vf)
{
    free(vf->point_landmark);
    free(vf->point_offset);
    free(vf->pair);
    free(vf->thresh);
    free(vf->score);
    memset(vf, 0, sizeof *vf);
}

/* The samples of shot i (fmt__parallel item): the fitted motion, the
 * perturbed positives, the negatives and the regressed starts, from the
 * shot's own stream into its own rows. */
static fm_status shot_samples(void *ctx, int i)
{
    vtrainer *vt = ctx;
    const fmt_verify_params *prm = vt->p;
    const float s = fm__face_size(vt->in->b0, vt->in->n_landmarks);
    fmt__rng r;
    fmt__rng_seed(&r, prm->seed, VERIFY_STREAM + 3, (uint64_t)i);
    for (int k = 0, j = i * vt->per_shot; k < vt->per_shot; k++, j++) {
        float *x = vt->x + (size_t)j * (size_t)vt->dim;
        memcpy(x, vt->in->setup_x + (size_t)i * (size_t)vt->dim, (size_t)vt->dim * sizeof(float));
        vt->s[j].img = i;
        vt->s[j].fold = i % prm->folds;
        vt->s[j].pos = k <= prm->n_pos;
        if (k == 0)
            continue;
        if (k <= prm->n_pos) {
            vt->s[j].kind = 1;
            perturb(vt, &r, x, s);
            continue;
        }
        if (k > prm->n_pos + prm->n_neg) {
            fm_status st = regressed(vt, &r, i, x, s, &vt->s[j]);
            if (st != FM_OK)
                return st;
            continue;
        }
        /* 40 % shifted, 20 % scaled, 40 % elsewhere in the shot */
        const int q = (k - prm->n_pos - 1) % 5;
        vt->s[j].kind = q < 2 ? 0 : (q == 2 ? 1 : 2);
        negative(vt, &r, vt->s[j].kind, x, s);
    }
    return FM_OK;
}

/* Boost item (fmt__parallel): 1 the final verifier on every shot (into
 * m->verify), the others the verifiers of the folds f = 0, 2, 3, ... in
 * order, each then scoring the held-out samples of its fold. The boosts are
 * independent, each with its own weights and bins. The final one (on all
 * shots, the longest) is item 1 so that with two threads, which take the
 * even and the odd items, the work splits about evenly. */
static fm_status boost_item(void *ctx, int item)
{
    vtrainer *vt = ctx;
    const fmt_verify_params *prm = vt->p;
    double *w = vt->w + (size_t)item * (size_t)vt->n;
    int *bin = vt->bin + (size_t)item * (size_t)vt->n;
    if (item == 1) {
        boost(vt, &vt->m->verify, -1, prm->seed, w, bin);
        return FM_OK;
    }
    const int f = item == 0 ? 0 : item - 1;
    fmt_verifier *vf = &vt->fold_vf[f];
    boost(vt, vf, f, prm->seed + (uint64_t)f + 1, w, bin);
    for (int j = 0; j < vt->n; j++)
        if (vt->s[j].fold == f)
            vt->score[j] = (float)score_sum(vf, vt->v + (size_t)j * (size_t)vt->np, vf->n_ferns) * vf->unit;
    return FM_OK;
}

fm_status fmt_verify_train(const fmt_train_input *in, const fmt_verify_params *prm, fmt_model *m,
                           fmt_verify_report *rep, char *err, size_t err_size)
{
    fmt_verify_params def;
    if (!prm) {
        fmt_verify_params_default(&def);
        prm = &def;
    }
    fmt_verify_report local;
    if (!rep)
        rep = &local;
    memset(rep, 0, sizeof *rep);
    if (!in || !m || in->n_shots < 2 || in->n_landmarks != m->n_landmarks || in->n_expr != m->n_expr ||
        prm->n_points < 2 || prm->n_points > FM_MAX_POINTS || prm->n_ferns < 1 ||
        prm->n_ferns > FM_MAX_FERNS || prm->depth < 1 || prm->depth > 5 || prm->candidates < 1 ||
        prm->n_pos < 0 || prm->n_neg < 1 || prm->folds < 2 || prm->folds > 64 || prm->threads < 1 ||
        !(prm->reject_rate >= 0) || !(prm->reject_rate < 0.5f) || !(prm->crop_share >= 0 && prm->crop_share <= 1))
        return set_err(err, err_size, "verify: bad arguments", FM_E_ARG);
    free_verifier(&m->verify);

    vtrainer vt;
    memset(&vt, 0, sizeof vt);
    vt.in = in;
    vt.p = prm;
    vt.m = m;
    vt.dim = fmt_dim(in->n_expr);
    vt.np = prm->n_points;
    const int ns = in->n_shots, per_shot = 1 + prm->n_pos + prm->n_neg + prm->n_regressed;
    const int n_syn = ns * prm->n_neg / 8 + 1;
    vt.n = ns * per_shot + n_syn;
    vt.per_shot = per_shot;
    const size_t npix = (size_t)in->image_w * (size_t)in->image_h;
    const size_t n_boosts = (size_t)prm->folds + 1;
    fm_status st = FM_E_NOMEM;
    float *boxes = fmt__shot_boxes(in); /* for the frame-border windows */
    vt.fold_vf = calloc((size_t)prm->folds, sizeof *vt.fold_vf);
    vt.s = calloc((size_t)vt.n, sizeof *vt.s);
    vt.x = malloc((size_t)vt.n * (size_t)vt.dim * sizeof *vt.x);
    vt.v = malloc((size_t)vt.n * (size_t)vt.np);
    vt.vc = malloc((size_t)vt.n * (size_t)vt.np);
    vt.synth = malloc(N_SYNTH * npix);
    vt.w = malloc(n_boosts * (size_t)vt.n * sizeof *vt.w);
    vt.bin = malloc(n_boosts * (size_t)vt.n * sizeof *vt.bin);
    vt.score = malloc((size_t)vt.n * sizeof *vt.score);
    if (!boxes || !vt.fold_vf || !vt.s || !vt.x || !vt.v || !vt.vc || !vt.synth || !vt.w ||
        !vt.bin || !vt.score || !alloc_verifier(&m->verify, prm))
        goto out;
    for (int f = 0; f < prm->folds; f++)
        if (!alloc_verifier(&vt.fold_vf[f], prm))
            goto out;
    make_synth(vt.synth, in->image_w, in->image_h, prm->seed);

    /* the sample points: as the regressor's (a landmark, an offset in a ball
     * of a tenth of the face size), shared by the fold models */
    const float s = fm__face_size(in->b0, in->n_landmarks);
    /* The points hang on the landmarks that expressions move least (at most
     * the median of every landmark's largest blendshape displacement): the
     * verifier tells the user's face from what is not, and must not reject
     * the face for an expression the setup never showed. Sampling the mouth
     * and jaw, it scored Talking Face frames with the mouth open wider than in
     * any setup shot down to -14, far below true faces elsewhere (-2.7). */
    int *still = malloc((size_t)in->n_landmarks * sizeof *still), n_still = 0;
    float *reach = malloc((size_t)in->n_landmarks * sizeof *reach);
    if (!still || !reach) {
        free(still);
        free(reach);
        goto out;
    }
    for (int k = 0; k < in->n_landmarks; k++) {
        float mx = 0;
        for (int e = 0; e < in->n_expr; e++) {
            const float *d = in->deltas + ((size_t)e * (size_t)in->n_landmarks + (size_t)k) * 3;
            const float len = sqrtf(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
            mx = len > mx ? len : mx;
        }
        reach[k] = mx;
    }
    /* and not on silhouette (contour) landmarks: their surroundings turn
     * from cheek to background as the head turns (with them, an fmsynth yaw
     * sweep to 25 deg lost 81 of 250 frames as "no face") */
    for (int c = 0; c < m->n_contour; c++)
        if (m->contour_landmark[c] >= 0 && m->contour_landmark[c] < in->n_landmarks)
            reach[m->contour_landmark[c]] = INFINITY;
    for (int k = 0; k < in->n_landmarks; k++) {
        if (reach[k] == INFINITY)
            continue;
        int below = 0, equal = 0;
        for (int o = 0; o < in->n_landmarks; o++) {
            below += reach[o] < reach[k];
            equal += reach[o] == reach[k];
        }
        if (2 * below < in->n_landmarks + equal) /* at or below the median */
            still[n_still++] = k;
    }
    free(reach);
    fmt__rng r;
    fmt__rng_seed(&r, prm->seed, VERIFY_STREAM, 0);
    for (int q = 0; q < vt.np; q++) {
        m->verify.point_landmark[q] = n_still > 0 ? still[fmt__rng_int(&r, n_still)] : fmt__rng_int(&r, in->n_landmarks);
        float d[3], n2;
        do {
            for (int c = 0; c < 3; c++)
                d[c] = urand(&r, -1, 1);
            n2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
        } while (n2 > 1.0f);
        for (int c = 0; c < 3; c++)
            m->verify.point_offset[3 * q + c] = 0.1f * s * d[c];
    }
    free(still);
    for (int f = 0; f < prm->folds; f++) {
        memcpy(vt.fold_vf[f].point_landmark, m->verify.point_landmark, (size_t)vt.np * sizeof(int32_t));
        memcpy(vt.fold_vf[f].point_offset, m->verify.point_offset, (size_t)vt.np * 3 * sizeof(float));
    }

    /* the samples: per shot (each from its own stream, so on threads), then
     * the synthetic negatives */
    st = fmt__parallel(ns, prm->threads, shot_samples, &vt);
    if (st != FM_OK)
        goto out;
    int j = ns * per_shot;
    fmt__rng_seed(&r, prm->seed, VERIFY_STREAM + 4, 0);
    for (int k = 0; k < n_syn; k++, j++) {
        float *x = vt.x + (size_t)j * (size_t)vt.dim;
        const int i = fmt__rng_int(&r, ns);
        memcpy(x, in->setup_x + (size_t)i * (size_t)vt.dim, (size_t)vt.dim * sizeof(float));
        vt.s[j].img = ns + k % N_SYNTH;
        vt.s[j].fold = k % prm->folds;
        vt.s[j].kind = 3;
        negative(&vt, &r, 3, x, s);
    }
    /* With relit copies of the shots (fmtrain --relight): half of the
     * samples of a shot, faces and non-faces alike, read one of its relit
     * copies instead, so that a face under a light the setup never saw is
     * still a face to the verifier (trained on the shots alone it rejected
     * the true face under hard side light), and a shifted window under that
     * light is still none. */
    /* With re-expressed copies (fmtrain --reexpress), a third of the other
     * samples of a shot read one of them, with the copy's expression: a face
     * whose mouth opens wider than in any shot is still a face (trained on
     * the shots alone the verifier rejected such Talking Face frames at their
     * true pose, so that a restart there failed). */
    for (j = 0; j < vt.n; j++) {
        fm_image im = sample_image(&vt, vt.s[j].img);
        int relit = 0;
        if (in->n_relit > 0 && vt.s[j].img < ns) {
            fmt__rng_seed(&r, prm->seed, VERIFY_STREAM + 5, (uint64_t)j);
            if (fmt__rng_uniform(&r) < 0.5) {
                im = in->relit[(size_t)fmt__rng_int(&r, in->n_relit) * (size_t)ns + (size_t)vt.s[j].img];
                relit = 1;
            }
        }
        if (!relit && in->n_reexpr > 0 && vt.s[j].img < ns) {
            fmt__rng_seed(&r, prm->seed, VERIFY_STREAM + 6, (uint64_t)j);
            if (fmt__rng_uniform(&r) < 1.0 / 3.0) {
                const size_t c = (size_t)fmt__rng_int(&r, in->n_reexpr) * (size_t)ns + (size_t)vt.s[j].img;
                im = in->reexpr[c];
                memcpy(vt.x + (size_t)j * (size_t)vt.dim, in->reexpr_x + c * (size_t)vt.dim,
                       (size_t)in->n_expr * sizeof(float));
            }
        }
        /* the frame border through the face (crop_share), faces and
         * non-faces alike: the border alone must not decide */
        int16_t c[4] = {0, 0, (int16_t)in->image_w, (int16_t)in->image_h};
        if (prm->crop_share > 0 && vt.s[j].img < ns) {
            fmt__rng_seed(&r, prm->seed, VERIFY_STREAM + 7, (uint64_t)j);
            fmt__draw_crop(&r, prm->crop_share, boxes + 4 * (size_t)vt.s[j].img, in->image_w, in->image_h, c);
        }
        fm_image view;
        int32_t off[2];
        fmt__crop_view(&im, c, &view, off);
        verify_appearance_off(m, &view, off, vt.x + (size_t)j * (size_t)vt.dim,
                              vt.v + (size_t)j * (size_t)vt.np);
    }
    for (j = 0; j < vt.n; j++)
        for (int q = 0; q < vt.np; q++)
            vt.vc[(size_t)q * (size_t)vt.n + (size_t)j] = vt.v[(size_t)j * (size_t)vt.np + (size_t)q];

    /* the boosts, on threads: the final verifier on every shot, and for the
     * held-out scores fold f's, trained on the other folds, scoring fold f */
    st = fmt__parallel(prm->folds + 1, prm->threads, boost_item, &vt);
    if (st != FM_OK)
        goto out;
    int npos = 0, nneg = 0, nk[5] = {0, 0, 0, 0, 0};
    float *ps = malloc((size_t)vt.n * sizeof *ps), *ng = malloc((size_t)vt.n * sizeof *ng);
    if (!ps || !ng) {
        free(ps);
        free(ng);
        st = FM_E_NOMEM;
        goto out;
    }
    /* the threshold on what a tracker reports on the face: the fitted
     * motions and the starts the cascade brought onto it (the perturbed
     * positives only widen what training calls a face) */
    for (j = 0; j < vt.n; j++)
        if (vt.s[j].fold >= 0 && vt.s[j].pos && vt.s[j].kind != 1)
            ps[npos++] = vt.score[j];
    qsort(ps, (size_t)npos, sizeof *ps, cmp_float);
    const float thr = ps[(int)floorf(prm->reject_rate * (float)npos)];
    npos = 0;
    for (j = 0; j < vt.n; j++)
        if (vt.s[j].fold < 0)
            continue;
        else if (vt.s[j].pos)
            ps[npos++] = vt.score[j];
        else
            ng[nneg++] = vt.score[j];
    qsort(ps, (size_t)npos, sizeof *ps, cmp_float);
    qsort(ng, (size_t)nneg, sizeof *ng, cmp_float);
    int fr = 0, fa = 0, fak[5] = {0, 0, 0, 0, 0}, fr_tracked = 0, n_tracked = 0;
    for (j = 0; j < vt.n; j++) {
        if (vt.s[j].fold < 0)
            continue;
        if (vt.s[j].pos) {
            fr += vt.score[j] < thr;
            fr_tracked += vt.score[j] < thr && vt.s[j].kind != 1;
            n_tracked += vt.s[j].kind != 1;
        } else {
            fa += vt.score[j] >= thr;
            fak[vt.s[j].kind] += vt.score[j] >= thr;
            nk[vt.s[j].kind]++;
        }
    }
    /* AUC: pairs (positive, negative) ordered right, ties half */
    double pairs = 0;
    for (int a = 0, b = 0, b2 = 0; a < npos; a++) {
        while (b < nneg && ng[b] < ps[a])
            b++;
        b2 = b;
        while (b2 < nneg && ng[b2] == ps[a])
            b2++;
        pairs += b + 0.5 * (b2 - b);
    }
    free(ps);
    free(ng);
    rep->n_pos = npos;
    rep->n_neg = nneg;
    rep->threshold = thr;
    rep->false_reject = (float)fr / (float)npos;
    rep->false_reject_tracked = (float)fr_tracked / (float)(n_tracked > 0 ? n_tracked : 1);
    rep->false_accept = (float)fa / (float)nneg;
    for (int k = 0; k < 5; k++)
        rep->false_accept_kind[k] = nk[k] ? (float)fak[k] / (float)nk[k] : 0.0f;
    rep->auc = (float)(pairs / ((double)npos * (double)nneg));

    /* the final verifier was boosted with the folds' */
    m->verify.threshold = (int32_t)floorf(thr * SCORE_STEPS);
    if (prm->verbose)
        fprintf(stderr,
                "fmtrain: verifier %d ferns x %d on %d points; held-out %d faces, %d non-faces: "
                "AUC %.4f, threshold %.3f rejects %.1f %% of faces (%.1f %% of the unperturbed), "
                "accepts %.2f %% of non-faces "
                "(shifted %.2f, scaled %.2f, elsewhere %.2f, noise %.2f, regressed %.2f %%)\n",
                m->verify.n_ferns, m->verify.depth, vt.np, npos, nneg, (double)rep->auc, (double)thr,
                100.0 * rep->false_reject, 100.0 * rep->false_reject_tracked, 100.0 * rep->false_accept,
                100.0 * rep->false_accept_kind[0], 100.0 * rep->false_accept_kind[1],
                100.0 * rep->false_accept_kind[2], 100.0 * rep->false_accept_kind[3],
                100.0 * rep->false_accept_kind[4]);
    st = FM_OK;
out:
    if (st != FM_OK) {
        free_verifier(&m->verify);
        set_err(err, err_size, "verify: out of memory", st);
    }
    for (int f = 0; vt.fold_vf && f < prm->folds; f++)
        free_verifier(&vt.fold_vf[f]);
    free(vt.fold_vf);
    free(vt.vc);
    free(vt.s);
    free(vt.x);
    free(vt.v);
    free(vt.synth);
    free(vt.w);
    free(vt.bin);
    free(vt.score);
    free(boxes);
    return st;
}
