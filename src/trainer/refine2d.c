/*
 * refine2d.c - training the 2D landmark refinement (refine2d.h).
 *
 * 1. Samples. The runtime loads the model being built (only through fm.h)
 *    and tracks every setup shot (or one of its relit copies) from per_shot
 *    perturbed versions of its labels: a start (fm_tracker_start_landmarks)
 *    and one fm_track, as a video frame would be. The reported landmarks are
 *    the sample's start;
 *    for half the samples the reported motion is moved a little further
 *    (noise_px, noise_expr) and projected again, because on its own training
 *    shots the tracker is better than on new frames. The target of a sample
 *    is its shot's labels.
 * 2. Stages. Per stage, n_points points, each a landmark and a head-frame
 *    offset uniform in a ball (runtime/refine2d.h); every sample's pixels at
 *    its current landmarks, normalized as the model's stages are; then
 *    n_ferns ferns fitted to the residuals (labels minus the current
 *    landmarks, in the frame of the sample's motion) as Algorithm 1's inner
 *    level: each feature the pixel pair best correlated with a random
 *    projection of the residuals (the covariance trick of regress.c), a
 *    random threshold within the pair's range, bins the shrunk mean residual
 *    (Eq. 7) times the learning rate. The samples' landmarks then move by the
 *    stage's output, and the next stage samples there.
 *
 * Determinism: every random draw comes from a stream named by (seed,
 * purpose, index); the samples are tracked in parallel into their own slots,
 * and everything after is single-threaded (a few seconds).
 */
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "refine2d.h"
#include "runtime/format/model_format.h"
#include "runtime/geometry.h"
#include "runtime/refine2d.h"
#include "runtime/sample.h"
#include "train.h"

/* the trainer's limit is the format's */
typedef char refine2d_limit_matches[FMT_REFINE2D_MAX_STAGES == FM_MODEL_MAX_REFINE2D ? 1 : -1];

#define STREAM_START 0x72327374u  /* "r2st" */
#define STREAM_POINTS 0x72327074u /* "r2pt" */
#define STREAM_FERN 0x72326672u   /* "r2fr" */
#define STREAM_NOISE 0x72326e6fu  /* "r2no" */
#define STREAM_CROP 0x72326370u   /* "r2cp" */

void fmt_refine2d_params_default(fmt_refine2d_params *p)
{
    memset(p, 0, sizeof *p);
    p->n_stages = 3;
    p->n_points = 200;
    p->n_ferns = 100;
    p->depth = 4;
    p->beta = 20.0f;
    p->learning_rate = 0.5f;
    p->radius = 0.04f;
    p->per_shot = 80;
    p->noise_px = 1.5f;
    p->noise_expr = 0.05f;
    p->pixel_noise = 0.0f;
    p->threads = 2;
    p->seed = 1;
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int set_err(char *err, size_t n, const char *msg)
{
    if (err && n)
        snprintf(err, n, "%s", msg);
    return 0;
}

/* One training sample: where the tracker left the landmarks on its image. */
typedef struct {
    int ok;             /* 0: the start or the frame was lost (not used) */
    int shot;
    const fm_image *img;
    int16_t crop[4];    /* the part of img it sees (fmt__draw_crop) */
    float rot[4], trans[3];
    float *lm;          /* 2 nl, moved stage by stage */
} sample;

typedef struct {
    const fmt_refine2d_input *in;
    const fmt_refine2d_params *p;
    const fm_model *model;
    int nl;
    float focal;
    sample *smp;
    float *lm_all;
    int n_samples, tid, n_threads;
    fm_status status;
    uint8_t *cut;       /* a shot's size: a cropped sample's image, its border replicated */
} gen_job;

static float clamp01(float v)
{
    return v < 0 ? 0 : (v > 1 ? 1 : v);
}

/* The perturbed start of sample j of shot i: its labels moved as a whole
 * (about 3 px across, 3 % in scale and 3 degrees of roll about their
 * centroid), as a face detector or the previous frame would leave them. */
static void start_labels(const fmt_refine2d_params *p, const float *lab, int nl, int i, int j, float *out)
{
    fmt__rng r;
    fmt__rng_seed(&r, p->seed, STREAM_START, (uint64_t)i * (uint64_t)p->per_shot + (uint64_t)j);
    const float dx = 3.0f * (float)fmt__rng_normal(&r), dy = 3.0f * (float)fmt__rng_normal(&r);
    const float sc = 1.0f + 0.03f * (float)fmt__rng_normal(&r);
    const float a = (float)(3.0 * M_PI / 180.0 * fmt__rng_normal(&r)), ca = cosf(a), sa = sinf(a);
    double cx = 0, cy = 0;
    int n = 0;
    for (int k = 0; k < nl; k++)
        if (isfinite(lab[2 * k]) && isfinite(lab[2 * k + 1])) {
            cx += lab[2 * k];
            cy += lab[2 * k + 1];
            n++;
        }
    cx /= n > 0 ? n : 1;
    cy /= n > 0 ? n : 1;
    for (int k = 0; k < nl; k++) {
        const float u = lab[2 * k] - (float)cx, v = lab[2 * k + 1] - (float)cy;
        out[2 * k] = (float)cx + dx + sc * (ca * u - sa * v);
        out[2 * k + 1] = (float)cy + dy + sc * (sa * u + ca * v);
    }
}

/* The frame-border window of sample k (fmt_refine2d_params crop_share),
 * around the finite labels lab of its shot. */
static void draw_window(const fmt_refine2d_params *p, const float *lab, int nl, int k, int W, int H, int16_t c[4])
{
    float box[4] = {0, 0, (float)W, (float)H};
    fmt__box_of_points(lab, nl, box);
    fmt__rng r;
    fmt__rng_seed(&r, p->seed, STREAM_CROP, (uint64_t)k);
    fmt__draw_crop(&r, p->crop_share, box, W, H, c);
}

/* img outside the window c replaced by the window's border pixels, into
 * out (img's size, stride its width): what the sampler's clamp to the
 * window reads, so that fm_track sees the frame border there. */
static fm_image replicate_border(const fm_image *img, const int16_t c[4], uint8_t *out)
{
    const int W = img->width, H = img->height;
    for (int y = 0; y < H; y++) {
        const int sy = y < c[1] ? c[1] : (y >= c[3] ? c[3] - 1 : y);
        const uint8_t *row = img->data + (ptrdiff_t)sy * img->stride;
        for (int x = 0; x < W; x++) {
            const int sx = x < c[0] ? c[0] : (x >= c[2] ? c[2] - 1 : x);
            out[(size_t)y * (size_t)W + (size_t)x] = row[(ptrdiff_t)sx * img->pixel_step];
        }
    }
    fm_image im = {out, W, H, W, 1};
    return im;
}

/* Track sample k (shot k / per_shot) and store where its landmarks ended. */
static void gen_one(gen_job *g, fm_tracker *tr, int k)
{
    const fmt_refine2d_params *p = g->p;
    const int nl = g->nl, ns = g->in->n_shots;
    const int i = k / p->per_shot, j = k % p->per_shot;
    sample *s = &g->smp[k];
    s->lm = g->lm_all + (size_t)k * 2 * (size_t)nl;
    s->shot = i;
    fmt__rng r;
    fmt__rng_seed(&r, p->seed, STREAM_NOISE, (uint64_t)k);
    const int copy = g->in->n_relit > 0 ? fmt__rng_int(&r, g->in->n_relit + 1) : 0;
    s->img = copy == 0 ? &g->in->images[i] : &g->in->relit[(size_t)(copy - 1) * (size_t)ns + (size_t)i];
    const float *lab = g->in->labels + (size_t)i * 2 * (size_t)nl;
    draw_window(p, lab, nl, k, s->img->width, s->img->height, s->crop);
    const int cut = s->crop[0] > 0 || s->crop[1] > 0 || s->crop[2] < s->img->width || s->crop[3] < s->img->height;
    const fm_image seen = cut ? replicate_border(s->img, s->crop, g->cut) : *s->img;
    /* the start's landmarks go in s->lm until the result replaces them */
    start_labels(p, lab, nl, i, j, s->lm);
    fm_result res;
    if (fm_tracker_start_landmarks(tr, &seen, s->lm, nl) != FM_OK || fm_track(tr, &seen, &res) != FM_OK)
        return;
    fm_motion out = res.motion;
    if (j % 2 == 1) { /* half the samples a little off the tracked result */
        const float cm_per_px = -out.trans[2] / g->focal;
        for (int e = 0; e < out.n_expr; e++)
            out.expr[e] = clamp01(out.expr[e] + p->noise_expr * (float)fmt__rng_normal(&r));
        out.trans[0] += p->noise_px * cm_per_px * (float)fmt__rng_normal(&r);
        out.trans[1] += p->noise_px * cm_per_px * (float)fmt__rng_normal(&r);
        if (fm_model_project(g->model, &out, s->img->width, s->img->height, s->lm, 2 * nl) != FM_OK)
            return;
    } else {
        memcpy(s->lm, res.landmarks, (size_t)(2 * nl) * sizeof(float));
    }
    for (int c = 0; c < 2 * nl; c++)
        if (!isfinite(s->lm[c]))
            return;
    memcpy(s->rot, out.rot, sizeof s->rot);
    memcpy(s->trans, out.trans, sizeof s->trans);
    s->ok = 1;
}

static void *gen_main(void *arg)
{
    gen_job *g = arg;
    fm_tracker_config cfg;
    fm_tracker_config_default(&cfg);
    /* the regression as fm_track runs it, with nothing that stops a sample */
    cfg.smooth = 0;
    cfg.verify = 0;
    cfg.refine2d = 0;
    cfg.lost_spread_px = 1e5f;
    cfg.lost_outside = 1.0f;
    cfg.lost_contrast = 0.0f;
    size_t need = 0;
    if (fm_tracker_size(g->model, &cfg, &need) != FM_OK) {
        g->status = FM_E_ARG;
        return NULL;
    }
    void *mem = malloc(need);
    g->cut = malloc((size_t)g->in->images[0].width * (size_t)g->in->images[0].height);
    fm_tracker *tr = NULL;
    if (!mem || !g->cut || fm_tracker_init(mem, need, g->model, &cfg, FM_VERSION_NUMBER, &tr) != FM_OK) {
        g->status = mem && g->cut ? FM_E_ARG : FM_E_NOMEM;
        free(mem);
        free(g->cut);
        return NULL;
    }
    for (int k = g->tid; k < g->n_samples; k += g->n_threads)
        gen_one(g, tr, k);
    free(mem);
    free(g->cut);
    return NULL;
}

/* Track every sample, p->threads trackers in parallel (each sample in its
 * own slot: the result does not depend on the thread count). */
static fm_status generate(const fmt_refine2d_input *in, const fmt_refine2d_params *p, const fm_model_info *info,
                          const fm_model *model, sample *smp, float *lm_all, int n_samples)
{
    enum { MAX_THREADS = 16 };
    const int nt = p->threads < 1 ? 1 : (p->threads > MAX_THREADS ? MAX_THREADS : p->threads);
    gen_job jobs[MAX_THREADS];
    pthread_t th[MAX_THREADS];
    int started[MAX_THREADS] = {0};
    for (int t = 0; t < nt; t++) {
        jobs[t] = (gen_job){in, p, model, info->n_landmarks, info->focal, smp, lm_all, n_samples, t, nt, FM_OK, NULL};
        if (t > 0)
            started[t] = pthread_create(&th[t], NULL, gen_main, &jobs[t]) == 0;
    }
    gen_main(&jobs[0]);
    fm_status st = jobs[0].status;
    for (int t = 1; t < nt; t++) {
        if (started[t])
            pthread_join(th[t], NULL);
        else
            gen_main(&jobs[t]); /* no thread: do its share here */
        st = st == FM_OK ? jobs[t].status : st;
    }
    return st;
}

/* The residuals of the samples in their frames (dim = 2 nl; missing labels
 * and unusable samples give 0) into Y, and the mean landmark error in px. */
static double residuals(const fmt_refine2d_input *in, const sample *smp, int n, int nl, float focal,
                        float *Y, float *pix)
{
    double err = 0;
    long cnt = 0;
    const int dim = 2 * nl;
    for (int k = 0; k < n; k++) {
        float *y = Y + (size_t)k * (size_t)dim;
        memset(y, 0, (size_t)dim * sizeof *y);
        if (!smp[k].ok)
            continue;
        fm__refine2d_frame fr;
        if (!fm__refine2d_frame_init(&fr, smp[k].rot, smp[k].trans, focal))
            continue;
        const float *lab = in->labels + (size_t)smp[k].shot * (size_t)dim;
        for (int c = 0; c < dim; c++)
            pix[c] = lab[c] - smp[k].lm[c];
        fm__refine2d_to_frame(&fr, pix, nl, y);
        for (int l = 0; l < nl; l++) {
            if (!isfinite(y[2 * l]) || !isfinite(y[2 * l + 1])) {
                y[2 * l] = y[2 * l + 1] = 0;
                continue;
            }
            err += sqrt((double)pix[2 * l] * pix[2 * l] + (double)pix[2 * l + 1] * pix[2 * l + 1]);
            cnt++;
        }
    }
    return cnt ? err / (double)cnt : 0.0;
}

/* What one stage's training works on. */
typedef struct {
    int N, P, D, F, nb;
    const uint8_t *V;   /* N x P samples */
    float *Y;           /* N x D residuals, updated after every fern */
    float *out;         /* N x D: the stage's output so far */
    double *mean, *w;   /* P means; P x P: 1 / sd(V_a - V_b) (0 on the diagonal) */
    double *c, *yv;     /* P: cov(y, V_p); N: the projection y */
    int *bin;           /* N */
    double *sum;        /* nb x D */
    long *cnt;          /* nb */
} stage_work;

/* Per-pair normalization of the correlation trick: w[a][b] = 1 / sqrt(var
 * V_a + var V_b - 2 cov(V_a, V_b)), 0 when the difference is constant. */
static void pair_weights(stage_work *s)
{
    const int N = s->N, P = s->P;
    for (int p = 0; p < P; p++) {
        double a = 0;
        for (int n = 0; n < N; n++)
            a += s->V[(size_t)n * P + p];
        s->mean[p] = a / N;
    }
    double *cov = s->w; /* first the covariances, then in place the weights */
    for (int a = 0; a < P; a++)
        for (int b = a; b < P; b++) {
            double acc = 0;
            for (int n = 0; n < N; n++) {
                const uint8_t *v = s->V + (size_t)n * P;
                acc += ((double)v[a] - s->mean[a]) * ((double)v[b] - s->mean[b]);
            }
            cov[(size_t)a * P + b] = cov[(size_t)b * P + a] = acc / N;
        }
    for (int a = 0; a < P; a++)
        for (int b = a + 1; b < P; b++) {
            double var = cov[(size_t)a * P + a] + cov[(size_t)b * P + b] - 2 * cov[(size_t)a * P + b];
            double w = var > 1e-9 ? 1.0 / sqrt(var) : 0.0;
            cov[(size_t)a * P + b] = w; /* the upper triangle holds the weights */
        }
}

/* The pair (a, b) maximizing |corr(y, V_a - V_b)| for the projection y of
 * the residuals on a random direction, oriented so that corr > 0. */
static void best_pair(stage_work *s, fmt__rng *r, uint16_t *pa, uint16_t *pb)
{
    const int N = s->N, P = s->P, D = s->D;
    double dir[2 * FM_MAX_LANDMARKS];
    for (int d = 0; d < D; d++)
        dir[d] = fmt__rng_normal(r);
    double ym = 0;
    for (int n = 0; n < N; n++) {
        const float *y = s->Y + (size_t)n * D;
        double v = 0;
        for (int d = 0; d < D; d++)
            v += dir[d] * y[d];
        s->yv[n] = v;
        ym += v;
    }
    ym /= N;
    for (int p = 0; p < P; p++)
        s->c[p] = 0;
    for (int n = 0; n < N; n++) {
        const double yc = s->yv[n] - ym;
        const uint8_t *v = s->V + (size_t)n * P;
        for (int p = 0; p < P; p++)
            s->c[p] += yc * (double)v[p];
    }
    double best = -1;
    int ba = 0, bb = 1;
    for (int a = 0; a < P; a++)
        for (int b = a + 1; b < P; b++) {
            double v = (s->c[a] - s->c[b]) * s->w[(size_t)a * P + b];
            if (fabs(v) > best) {
                best = fabs(v);
                ba = v >= 0 ? a : b;
                bb = v >= 0 ? b : a;
            }
        }
    *pa = (uint16_t)ba;
    *pb = (uint16_t)bb;
}

/* One fern on the stage's samples: features, thresholds, bins; the
 * residuals and the stage output take its update. */
static void train_fern(stage_work *s, const fmt_refine2d_params *p, fmt_fern *fe, fmt__rng *r)
{
    const int N = s->N, P = s->P, D = s->D, F = s->F, nb = s->nb;
    for (int f = 0; f < F; f++) {
        best_pair(s, r, &fe->pair_a[f], &fe->pair_b[f]);
        int lo = 256, hi = -256;
        for (int n = 0; n < N; n++) {
            const uint8_t *v = s->V + (size_t)n * P;
            int dlt = (int)v[fe->pair_a[f]] - (int)v[fe->pair_b[f]];
            lo = dlt < lo ? dlt : lo;
            hi = dlt > hi ? dlt : hi;
        }
        /* in [lo, hi - 1]: both sides of the split non-empty */
        fe->thresh[f] = (int16_t)(hi > lo ? lo + fmt__rng_int(r, hi - lo) : lo);
    }
    memset(s->sum, 0, (size_t)nb * D * sizeof *s->sum);
    memset(s->cnt, 0, (size_t)nb * sizeof *s->cnt);
    for (int n = 0; n < N; n++) {
        const uint8_t *v = s->V + (size_t)n * P;
        int b = 0;
        for (int f = 0; f < F; f++)
            b |= ((int)v[fe->pair_a[f]] - (int)v[fe->pair_b[f]] > fe->thresh[f]) << f;
        s->bin[n] = b;
        s->cnt[b]++;
        const float *y = s->Y + (size_t)n * D;
        double *acc = s->sum + (size_t)b * D;
        for (int d = 0; d < D; d++)
            acc[d] += y[d];
    }
    const double nu = p->learning_rate > 0 ? p->learning_rate : 1.0;
    for (int b = 0; b < nb; b++)
        for (int d = 0; d < D; d++)
            fe->bins[(size_t)b * D + d] =
                s->cnt[b] > 0 ? (float)(nu * s->sum[(size_t)b * D + d] / ((double)s->cnt[b] + p->beta)) : 0.0f;
    for (int n = 0; n < N; n++) {
        const float *o = fe->bins + (size_t)s->bin[n] * D;
        float *y = s->Y + (size_t)n * D, *acc = s->out + (size_t)n * D;
        for (int d = 0; d < D; d++) {
            y[d] -= o[d];
            acc[d] += o[d];
        }
    }
}

/* The stage's points: landmark uniform, offset uniform in the ball. */
static int draw_points(fmt_stage *st, const fmt_refine2d_params *p, int t, int nl, float radius)
{
    st->n_points = p->n_points;
    st->point_landmark = malloc((size_t)p->n_points * sizeof *st->point_landmark);
    st->point_offset = malloc((size_t)p->n_points * 3 * sizeof *st->point_offset);
    if (!st->point_landmark || !st->point_offset)
        return 0;
    fmt__rng r;
    fmt__rng_seed(&r, p->seed, STREAM_POINTS, (uint64_t)t);
    for (int i = 0; i < p->n_points; i++) {
        st->point_landmark[i] = fmt__rng_int(&r, nl);
        float o[3];
        do {
            for (int c = 0; c < 3; c++)
                o[c] = (float)(2.0 * fmt__rng_uniform(&r) - 1.0);
        } while (o[0] * o[0] + o[1] * o[1] + o[2] * o[2] > 1.0f);
        for (int c = 0; c < 3; c++)
            st->point_offset[3 * i + c] = radius * o[c];
    }
    return 1;
}

/* The samples' normalized pixels at the stage's points around their current
 * landmarks (unusable samples: zeros), plus the optional pixel noise. */
static void sample_stage(const fmt_stage *st, const fm_model_info *info, const fmt_refine2d_params *p, int t,
                         const sample *smp, int N, uint8_t *V, int32_t *xy, uint16_t *plm, uint8_t *raw)
{
    const int P = st->n_points;
    for (int i = 0; i < P; i++)
        plm[i] = (uint16_t)st->point_landmark[i];
    for (int n = 0; n < N; n++) {
        uint8_t *v = V + (size_t)n * P;
        fm__refine2d_frame fr;
        if (!smp[n].ok || !fm__refine2d_frame_init(&fr, smp[n].rot, smp[n].trans, info->focal)) {
            memset(v, 0, (size_t)P);
            continue;
        }
        fm__refine2d_points(&fr, smp[n].lm, plm, st->point_offset, P, xy);
        fm_image view;
        int32_t off[2];
        fmt__crop_view(smp[n].img, smp[n].crop, &view, off);
        fmt__to_window(xy, P, off);
        fmt__sample_normalized(&view, xy, P, info->hist_norm, raw, v);
        if (p->pixel_noise > 0) {
            fmt__rng r;
            fmt__rng_seed(&r, p->seed, STREAM_NOISE, ((uint64_t)t << 32) + (uint64_t)n + 0x100000000ull);
            for (int i = 0; i < P; i++) {
                double q = v[i] + p->pixel_noise * fmt__rng_normal(&r);
                v[i] = (uint8_t)(q < 0 ? 0 : (q > 255 ? 255 : lround(q)));
            }
        }
    }
}

static fm_status check_args(const fmt_refine2d_input *in, const fmt_refine2d_params *p, const fm_model_info *info,
                            char *err, size_t err_size)
{
    if (in->n_shots < 1 || in->n_shots != info->n_setup || (in->n_relit > 0 && !in->relit) || in->n_relit < 0)
        return set_err(err, err_size, "2D refinement: the shots are not the model's setup shots"), FM_E_ARG;
    if (p->n_stages < 1 || p->n_stages > FM_MODEL_MAX_REFINE2D || p->n_points < 2 ||
        p->n_points > FM_MAX_POINTS || p->n_ferns < 1 || p->n_ferns > FM_MAX_FERNS || p->depth < 1 ||
        p->depth > FMT_MAX_FERN_DEPTH || !(p->beta >= 0) || !(p->learning_rate > 0) ||
        !(p->learning_rate <= 1) || !(p->radius > 0) || p->per_shot < 1 || !(p->noise_px >= 0) ||
        !(p->noise_expr >= 0) || !(p->pixel_noise >= 0) || !(p->crop_share >= 0 && p->crop_share <= 1))
        return set_err(err, err_size, "2D refinement: parameters out of range"), FM_E_ARG;
    for (int i = 0; i < in->n_shots; i++)
        if (in->images[i].width != info->image_width || in->images[i].height != info->image_height)
            return set_err(err, err_size, "2D refinement: a shot is not of the model's image size"), FM_E_ARG;
    return FM_OK;
}

/* The face size in cm (the larger extent of the neutral landmarks, seen
 * frontally 60 cm away), for the points' ball. */
static float face_size_cm(const fm_model *model, const fm_model_info *info)
{
    fm_motion mo;
    memset(&mo, 0, sizeof mo);
    mo.n_expr = info->n_expr;
    mo.rot[0] = 1;
    mo.trans[2] = -60;
    float xy[2 * FM_MAX_LANDMARKS];
    if (fm_model_project(model, &mo, info->image_width, info->image_height, xy, 2 * FM_MAX_LANDMARKS) != FM_OK)
        return 14.0f;
    float lo[2] = {INFINITY, INFINITY}, hi[2] = {-INFINITY, -INFINITY};
    for (int k = 0; k < info->n_landmarks; k++)
        for (int c = 0; c < 2; c++) {
            const float v = xy[2 * k + c];
            lo[c] = v < lo[c] ? v : lo[c];
            hi[c] = v > hi[c] ? v : hi[c];
        }
    const float ext = hi[0] - lo[0] > hi[1] - lo[1] ? hi[0] - lo[0] : hi[1] - lo[1];
    return ext > 0 && isfinite(ext) ? ext * 60.0f / info->focal : 14.0f;
}

fm_status fmt_refine2d_train(const fmt_refine2d_input *in, const fmt_refine2d_params *prm, fmt_model *m,
                             fmt_refine2d_report *rep, char *err, size_t err_size)
{
    fmt_refine2d_params defaults;
    if (!prm) {
        fmt_refine2d_params_default(&defaults);
        prm = &defaults;
    }
    if (err && err_size)
        err[0] = 0;
    if (!in || !m || !in->images || !in->labels || !in->model)
        return set_err(err, err_size, "2D refinement: bad arguments"), FM_E_ARG;
    const double t0 = now_s();
    size_t need = 0;
    void *model_mem = NULL;
    fm_model *model = NULL;
    fm_model_info info;
    if (fm_model_measure(in->model, in->model_size, &need) != FM_OK || !(model_mem = malloc(need)) ||
        fm_model_init(model_mem, need, in->model, in->model_size, &model) != FM_OK ||
        fm_model_info_get(model, &info) != FM_OK) {
        free(model_mem);
        set_err(err, err_size, "2D refinement: the model so far does not load");
        return model_mem ? FM_E_ARG : FM_E_NOMEM;
    }
    fm_status st = info.n_landmarks == m->n_landmarks ? check_args(in, prm, &info, err, err_size) : FM_E_ARG;
    if (st != FM_OK) {
        if (info.n_landmarks != m->n_landmarks)
            set_err(err, err_size, "2D refinement: bad arguments");
        free(model_mem);
        return st;
    }
    fmt_stages_free(m->refine2d, m->n_refine2d);
    m->refine2d = NULL;
    m->n_refine2d = 0;
    m->refine2d_depth = 0;

    const int nl = info.n_landmarks, D = 2 * nl, P = prm->n_points, F = prm->depth, nb = 1 << F;
    const int N = in->n_shots * prm->per_shot;
    sample *smp = calloc((size_t)N, sizeof *smp);
    float *lm_all = malloc((size_t)N * D * sizeof *lm_all);
    stage_work s = {N, P, D, F, nb, NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL};
    uint8_t *V = malloc((size_t)N * P);
    s.Y = malloc((size_t)N * D * sizeof *s.Y);
    s.out = malloc((size_t)N * D * sizeof *s.out);
    s.mean = malloc((size_t)P * sizeof *s.mean);
    s.w = malloc((size_t)P * P * sizeof *s.w);
    s.c = malloc((size_t)P * sizeof *s.c);
    s.yv = malloc((size_t)N * sizeof *s.yv);
    s.bin = malloc((size_t)N * sizeof *s.bin);
    s.sum = malloc((size_t)nb * D * sizeof *s.sum);
    s.cnt = malloc((size_t)nb * sizeof *s.cnt);
    int32_t *xy = malloc((size_t)P * 2 * sizeof *xy);
    uint16_t *plm = malloc((size_t)P * sizeof *plm);
    uint8_t *raw = malloc((size_t)P);
    float *pix = malloc((size_t)D * sizeof *pix);
    fmt_stage *stages = calloc((size_t)prm->n_stages, sizeof *stages);
    s.V = V;
    st = FM_E_NOMEM;
    if (!smp || !lm_all || !V || !s.Y || !s.out || !s.mean || !s.w || !s.c || !s.yv || !s.bin || !s.sum ||
        !s.cnt || !xy || !plm || !raw || !pix || !stages) {
        set_err(err, err_size, "2D refinement: out of memory");
        goto done;
    }
    if ((st = generate(in, prm, &info, model, smp, lm_all, N)) != FM_OK) {
        set_err(err, err_size, "2D refinement: cannot run the tracker on the model so far");
        goto done;
    }
    /* the samples the tracker kept, in order */
    int n_ok = 0;
    for (int k = 0; k < N; k++)
        if (smp[k].ok)
            smp[n_ok++] = smp[k];
    if (n_ok < 2) {
        set_err(err, err_size, "2D refinement: the tracker lost every setup shot");
        st = FM_E_ARG;
        goto done;
    }
    s.N = n_ok;
    const double e0 = residuals(in, smp, n_ok, nl, info.focal, s.Y, pix);
    if (prm->verbose)
        fprintf(stderr, "fmtrain: 2D refinement: %d of %d starts tracked (%.1f s), mean landmark error %.3f px\n",
                n_ok, N, now_s() - t0, e0);
    if (rep) {
        memset(rep, 0, sizeof *rep);
        rep->n_samples = n_ok;
        rep->err_start_px = (float)e0;
    }
    const float radius = prm->radius * face_size_cm(model, &info);
    st = FM_E_NOMEM;
    for (int t = 0; t < prm->n_stages; t++) {
        fmt_stage *sg = &stages[t];
        if (!draw_points(sg, prm, t, nl, radius) || !(sg->ferns = calloc((size_t)prm->n_ferns, sizeof *sg->ferns))) {
            set_err(err, err_size, "2D refinement: out of memory");
            goto done;
        }
        sg->n_ferns = prm->n_ferns;
        sample_stage(sg, &info, prm, t, smp, n_ok, V, xy, plm, raw);
        pair_weights(&s);
        memset(s.out, 0, (size_t)n_ok * D * sizeof *s.out);
        for (int k = 0; k < prm->n_ferns; k++) {
            fmt_fern *fe = &sg->ferns[k];
            if (!(fe->bins = malloc((size_t)nb * D * sizeof *fe->bins))) {
                set_err(err, err_size, "2D refinement: out of memory");
                goto done;
            }
            fmt__rng r;
            fmt__rng_seed(&r, prm->seed, STREAM_FERN, (uint64_t)t * (uint64_t)prm->n_ferns + (uint64_t)k);
            train_fern(&s, prm, fe, &r);
        }
        /* the samples' landmarks move by the stage's output */
        for (int n = 0; n < n_ok; n++) {
            fm__refine2d_frame fr;
            if (smp[n].ok && fm__refine2d_frame_init(&fr, smp[n].rot, smp[n].trans, info.focal))
                fm__refine2d_move(&fr, s.out + (size_t)n * D, nl, smp[n].lm);
        }
        const double e = residuals(in, smp, n_ok, nl, info.focal, s.Y, pix);
        if (rep)
            rep->err_px[t] = (float)e;
        if (prm->verbose)
            fprintf(stderr, "fmtrain: 2D refinement: stage %d of %d, mean landmark error %.3f px (training "
                            "samples; %.1f s)\n",
                    t + 1, prm->n_stages, e, now_s() - t0);
    }
    m->refine2d = stages;
    m->n_refine2d = prm->n_stages;
    m->refine2d_depth = F;
    stages = NULL;
    st = FM_OK;
    if (rep)
        rep->seconds = now_s() - t0;
done:
    if (stages)
        fmt_stages_free(stages, prm->n_stages);
    free(model_mem);
    free(smp);
    free(lm_all);
    free(V);
    free(s.Y);
    free(s.out);
    free(s.mean);
    free(s.w);
    free(s.c);
    free(s.yv);
    free(s.bin);
    free(s.sum);
    free(s.cnt);
    free(xy);
    free(plm);
    free(raw);
    free(pix);
    return st;
}
