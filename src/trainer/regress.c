/*
 * regress.c - the two-level boosted fern regressor (paper §2.3, Algorithm 1;
 * §3 histogram normalization), trained on the augmented set of augment.c.
 *
 * Per stage t: P index-offset points; the appearance vectors V_i (Eq. 6) of
 * all N samples from their current x^c; then K ferns of F features, each
 * feature the pixel pair (a, b) maximizing corr(y, V_a - V_b) for a random
 * projection y of the scaled delta-x (Table 1), found with the covariance
 * trick of explicit shape regression:
 *     corr(y, V_a - V_b) = (cov(y, V_a) - cov(y, V_b))
 *                          / sqrt(var(y) (var V_a + var V_b - 2 cov(V_a, V_b)))
 * where cov(V_a, V_b) (P x P, exact integer sums) is computed once per stage,
 * and cov(y, V_p) = sum_d Y_d C[d][p] with C = cov(scaled delta-x, V) a
 * dim x P matrix computed at the start of the stage and updated after every
 * fern from the per-bin sums of V (C changes by -s_d/N sum_b u_bd (S_bp -
 * n_b m_p)); var(y) is the same for every pair and drops out of the argmax.
 * The per-fern update of C is exact except where a coefficient was clamped,
 * which the next stage's recomputation absorbs. Each fern's update of x^c
 * (x += bin output, clamp the coefficients) is fused into the next pass over
 * the samples; quaternions are renormalized at the end of each stage, as the
 * runtime does.
 *
 * Determinism: work is cut into fixed chunks of samples (independent of the
 * thread count); each chunk writes its own partial sums, reduced in chunk
 * order (integer sums are exact anyway); every random decision is drawn by
 * the main thread from streams named by (seed, purpose, index).
 */
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <time.h>

#include "runtime/geometry.h"
#include "runtime/kernels/kernels.h"
#include "runtime/sample.h"
#include "train.h"

/* The hot loops (row adds, axpys, clamps) need the loop vectorizer, which
 * -O2 only runs with a cost model too cheap for them. O3 does not permit
 * reassociation of float sums, so results stay exactly reproducible. */
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC optimize("O3")
#endif

/* The passes over all samples (bin sums, covariance blocks, C) also in an
 * AVX2 build, chosen at load time by the CPU (GCC's function clones on
 * glibc): they are element-wise float and exact integer operations, which
 * give the same results in any vector width, so the model does not depend
 * on the clone. */
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__linux__)
#define PASS_CLONES __attribute__((target_clones("avx2", "default")))
#else
#define PASS_CLONES
#endif

#define CHUNK 2048     /* samples per work item */
#define COV_BLOCK 256  /* samples per covariance block (int16 dot products fit int32) */
#define ERR_SUBSET 16384
#define VBLK 16        /* appearance rows are padded to a multiple of VBLK bytes */
#define DBLK 8         /* motion rows are padded to a multiple of DBLK floats */
#define SUB_BLOCK 256  /* samples per 16-bit bin-sum block (256 * 255 < 65536) */

#define STREAM_POINTS 0x706f696eu /* "poin" */
#define STREAM_FERN 0x6665726eu   /* "fern" */
#define STREAM_NOISE 0x6e6f6973u  /* "nois" */

void fmt_train_params_default(fmt_train_params *p)
{
    memset(p, 0, sizeof *p);
    p->n_stages = 7;
    p->n_points = 300;
    p->n_ferns = 200;
    p->fern_depth = 5;
    p->beta = 150.0f;
    p->learning_rate = 0.5f;
    p->pixel_noise = 10.0f;
    p->aug_grid = 27;
    p->aug_rot = 32;
    p->aug_expr = 10;
    p->grid_xy = 0.1f;
    p->grid_z = 0.3f;
    p->offset_radius = 0.1f;
    p->offsets = FMT_OFFSETS_BALL;
    p->relight_share = 0.75f;
    p->reexpr_share = 0.3f;
    p->crop_share = FMT_CROP_SHARE_DEFAULT;
    p->hist_norm = 1;
    p->select = FMT_SELECT_LANDMARKS;
    p->threads = 2;
    p->seed = 1;
}

/* ---- appearance (Eq. 5-6) and the reference cascade ---------------------- */

void fmt_appearance(const fmt_model *m, const fmt_stage *st, const fm_image *img, const float *x,
                    float *work, int32_t *xy, uint8_t *raw, uint8_t *out)
{
    static const int32_t none[2] = {0, 0};
    fmt__appearance_off(m, st, img, none, x, work, xy, raw, out);
}

void fmt__appearance_off(const fmt_model *m, const fmt_stage *st, const fm_image *img, const int32_t off[2],
                         const float *x, float *work, int32_t *xy, uint8_t *raw, uint8_t *out)
{
    /* The runtime's own projection kernel (the scalar spec, fm__project_c),
     * so training and run-time sample coordinates are identical by
     * construction. */
    const int ne = m->n_expr;
    fm__blend_points(m->b0, m->deltas, ne, m->n_landmarks, x, work);
    fm__camera cam;
    fm__camera_init(&cam, m->focal, m->image_w, m->image_h);
    fm__proj pr;
    fm__quat_to_mat(x + ne, pr.R);
    memcpy(pr.T, x + ne + 4, sizeof pr.T);
    pr.focal = cam.focal;
    pr.cx = cam.cx;
    pr.cy = cam.cy;
    /* the kernel takes 16-bit landmark indices: convert a chunk at a time */
    enum { LM_CHUNK = 256 };
    uint16_t lm16[LM_CHUNK];
    for (int p0 = 0; p0 < st->n_points; p0 += LM_CHUNK) {
        int n = st->n_points - p0 < LM_CHUNK ? st->n_points - p0 : LM_CHUNK;
        for (int i = 0; i < n; i++)
            lm16[i] = (uint16_t)st->point_landmark[p0 + i];
        fm__project_c(&pr, work, lm16, st->point_offset + 3 * p0, n, xy + 2 * p0);
    }
    fmt__to_window(xy, st->n_points, off);
    fmt__sample_normalized(img, xy, st->n_points, m->hist_norm, raw, out);
}

void fmt__sample_normalized(const fm_image *img, const int32_t *xy, int n, int mode, uint8_t *raw,
                            uint8_t *out)
{
    switch (mode) {
    case FM_APPEARANCE_RANK:
        fm__sample_bilinear_c(img, xy, n, raw);
        fm__hist_normalize_c(raw, n, out);
        break;
    case FM_APPEARANCE_LOG:
        fm__sample_bilinear_c(img, xy, n, out);
        fm__log_normalize_c(out, n, out);
        break;
    case FM_APPEARANCE_LOGZ:
        fm__sample_bilinear_c(img, xy, n, raw);
        fm__log_standardize_c(raw, n, out);
        break;
    default:
        fm__sample_bilinear_c(img, xy, n, out);
    }
}

static int fern_bin(const fmt_fern *fe, int depth, const uint8_t *v)
{
    int b = 0;
    for (int f = 0; f < depth; f++)
        b |= ((int)v[fe->pair_a[f]] - (int)v[fe->pair_b[f]] > fe->thresh[f]) << f;
    return b;
}

fm_status fmt_regress_apply(const fmt_model *m, const fm_image *img, float *x)
{
    if (!m || !img || !x || fm_image_check(img) != FM_OK || m->n_stages < 1)
        return FM_E_ARG;
    int maxp = 1;
    for (int t = 0; t < m->n_stages; t++)
        maxp = m->stages[t].n_points > maxp ? m->stages[t].n_points : maxp;
    float *work = malloc((size_t)m->n_landmarks * 3 * sizeof *work);
    int32_t *xy = malloc((size_t)maxp * 2 * sizeof *xy);
    uint8_t *raw = malloc((size_t)maxp * 2);
    if (!work || !xy || !raw) {
        free(work);
        free(xy);
        free(raw);
        return FM_E_NOMEM;
    }
    const int dim = fmt_dim(m->n_expr);
    for (int t = 0; t < m->n_stages; t++) {
        const fmt_stage *st = &m->stages[t];
        uint8_t *v = raw + maxp;
        fmt_appearance(m, st, img, x, work, xy, raw, v);
        if (st->rank > 0) { /* the coefficients summed, expanded once, clamped once */
            float c[FM_MAX_EXPR + 7] = {0};
            for (int k = 0; k < st->n_ferns; k++) {
                const fmt_fern *fe = &st->ferns[k];
                const float *q = fe->coef + (size_t)fern_bin(fe, m->fern_depth, v) * st->rank;
                for (int j = 0; j < st->rank; j++)
                    c[j] += q[j];
            }
            for (int j = 0; j < st->rank; j++)
                for (int d = 0; d < dim; d++)
                    x[d] += c[j] * st->basis[(size_t)j * dim + d];
            for (int d = 0; d < m->n_expr; d++)
                x[d] = x[d] < 0.0f ? 0.0f : (x[d] > 1.0f ? 1.0f : x[d]);
        } else
            for (int k = 0; k < st->n_ferns; k++) {
                const fmt_fern *fe = &st->ferns[k];
                fmt__apply_delta(x, fe->bins + (size_t)fern_bin(fe, m->fern_depth, v) * dim,
                                 m->n_expr);
            }
        fm__quat_normalize(x + m->n_expr);
    }
    free(work);
    free(xy);
    free(raw);
    return FM_OK;
}

/* ---- a fixed-partition thread pool -------------------------------------- */

typedef void (*job_fn)(void *ctx, int item, int tid);

typedef struct pool {
    int n;
    pthread_t *th;
    pthread_mutex_t mu;
    pthread_cond_t cv_go, cv_done;
    unsigned gen;
    int pending, quit;
    job_fn fn;
    void *ctx;
    int n_items;
    int next; /* the next unclaimed item */
} pool;

typedef struct pool_arg {
    pool *p;
    int tid;
} pool_arg;

/* Threads claim items in turn (so a descheduled thread does not hold the
 * others up): which thread runs an item never changes a result, since every
 * item writes only its own outputs (or exact integer per-thread sums). */
static void pool_share(pool *p, int tid)
{
    int it;
    while ((it = __atomic_fetch_add(&p->next, 1, __ATOMIC_RELAXED)) < p->n_items)
        p->fn(p->ctx, it, tid);
}

static void *pool_main(void *arg)
{
    pool_arg *a = arg;
    pool *p = a->p;
    unsigned seen = 0;
    pthread_mutex_lock(&p->mu);
    for (;;) {
        while (p->gen == seen && !p->quit)
            pthread_cond_wait(&p->cv_go, &p->mu);
        if (p->quit)
            break;
        seen = p->gen;
        pthread_mutex_unlock(&p->mu);
        pool_share(p, a->tid);
        pthread_mutex_lock(&p->mu);
        if (--p->pending == 0)
            pthread_cond_signal(&p->cv_done);
    }
    pthread_mutex_unlock(&p->mu);
    return NULL;
}

static int pool_start(pool *p, int n, pool_arg *args)
{
    memset(p, 0, sizeof *p);
    p->n = n;
    pthread_mutex_init(&p->mu, NULL);
    pthread_cond_init(&p->cv_go, NULL);
    pthread_cond_init(&p->cv_done, NULL);
    p->th = calloc((size_t)n, sizeof *p->th);
    if (!p->th)
        return -1;
    for (int i = 1; i < n; i++) {
        args[i].p = p;
        args[i].tid = i;
        if (pthread_create(&p->th[i], NULL, pool_main, &args[i]) != 0) {
            p->n = i; /* run with the threads we have: results do not depend on it */
            break;
        }
    }
    return 0;
}

static void pool_run(pool *p, job_fn fn, void *ctx, int n_items)
{
    p->fn = fn;
    p->ctx = ctx;
    p->n_items = n_items;
    p->next = 0;
    if (p->n > 1) {
        pthread_mutex_lock(&p->mu);
        p->pending = p->n - 1;
        p->gen++;
        pthread_cond_broadcast(&p->cv_go);
        pthread_mutex_unlock(&p->mu);
    }
    pool_share(p, 0);
    if (p->n > 1) {
        pthread_mutex_lock(&p->mu);
        while (p->pending > 0)
            pthread_cond_wait(&p->cv_done, &p->mu);
        pthread_mutex_unlock(&p->mu);
    }
}

static void pool_stop(pool *p)
{
    if (p->th) {
        pthread_mutex_lock(&p->mu);
        p->quit = 1;
        pthread_cond_broadcast(&p->cv_go);
        pthread_mutex_unlock(&p->mu);
        for (int i = 1; i < p->n; i++)
            pthread_join(p->th[i], NULL);
    }
    free(p->th);
    pthread_mutex_destroy(&p->mu);
    pthread_cond_destroy(&p->cv_go);
    pthread_cond_destroy(&p->cv_done);
}

/* ---- the trainer state --------------------------------------------------- */

/* Scratch of one worker thread. */
typedef struct thread_buf {
    float *work;   /* nl3p + 4 (the project kernel may read a float past a triple), 16-byte aligned */
    int32_t *xy;   /* 2 * Pp */
    uint8_t *raw;  /* Pp */
    int16_t *blk;  /* Pp * COV_BLOCK */
    uint64_t *pp;  /* Pp * Pp sums of V_a V_b (a <= b) */
    uint64_t *ps;  /* Pp sums of V_p */
    float *acc;    /* dim * Pp */
    float *vf;     /* Pp */
    float *dxf;    /* nb * dp */
    uint16_t *v16; /* nb * Pp */
} thread_buf;

typedef struct trainer {
    const fmt_train_input *in;
    const fmt_train_params *prm;
    fmt_model *m;
    const fmt__train_set *ts;
    int N, dim, dp, ne, L, P, Pp, F, nb, nt, n_chunks, n_blocks;
    float lo[FM_MAX_EXPR + 7 + DBLK], hi[FM_MAX_EXPR + 7 + DBLK]; /* clamp bounds per entry */
    float *gtp;       /* n_targets * dp: setup_x, then reexpr_x, padded */
    float *bins_p;    /* nb * dp: the current fern's outputs, padded */
    float *upd;       /* nb * dp: the previous fern's outputs, not yet applied */
    int pending;      /* 1: upd (with bin[]) is still to be added to xc */
    uint8_t *Vt;      /* P * N: the appearance vectors by column (feature ranges) */
    float scale[FM_MAX_EXPR + 7];
    int stage;        /* the stage being trained */
    float *jac;       /* 2L * dim: mean d(landmark px) / d(x_d) over the shots (FMT_SELECT_LANDMARKS) */
    float *xc;        /* N * dp current guesses (padding zero) */
    uint8_t *V;       /* N * Pp appearance vectors (padding bytes zero) */
    uint8_t *bin;     /* N */
    const fmt_stage *st;
    const fmt_fern *fern;
    struct thread_buf *tb; /* nt per-thread buffers */
    /* per stage */
    double *mean;     /* Pp */
    double *C;        /* dim * Pp: cov(scaled delta-x_d, V_p) */
    float *w;         /* Pp * Pp: 1 / sqrt(var(V_a - V_b)), 0 if constant */
    double *e2;       /* Pp: E[V_p^2] */
    /* per chunk */
    double *ch_cs;    /* n_chunks * dim * Pp */
    double *ch_ds;    /* n_chunks * dim */
    int *ch_min, *ch_max; /* n_chunks * F */
    int32_t *ch_cnt;  /* n_chunks * nb */
    double *ch_dx;    /* n_chunks * nb * dp */
    uint32_t *ch_vs;  /* n_chunks * nb * Pp */
    double *ch_err;   /* n_chunks * 3: sum |dx'|^2, sum px error, count */
    float *gt_uv;     /* n_targets * L * 2 */
    int err_stride;
    /* The appearance vectors are sampled with the runtime's SIMD kernels
     * (kernels.h: the same bytes as fmt_appearance's scalar spec), on the
     * padded copies of the blendshapes they take. */
    fm__kernels kern;
    fm__camera cam;
    int nl3p;         /* 3 * n_landmarks rounded up to 4 */
    float *b0_pad;    /* nl3p, 16-byte aligned, padding zero */
    float *deltas_pad; /* n_expr * nl3p, likewise */
    uint16_t *lm16;   /* P: the stage's point landmarks as the project kernel takes them */
    /* wall seconds of the stage's parts, for the verbose log */
    double t_sample, t_stats, t_select, t_passes, t_reduce;
} trainer;

static const float *gt_x(const trainer *tr, int i)
{
    return tr->gtp + (size_t)fmt__train_set_target(tr->in, tr->ts, i) * tr->dp;
}

static void chunk_range(const trainer *tr, int item, int *i0, int *i1)
{
    *i0 = item * CHUNK;
    *i1 = *i0 + CHUNK < tr->N ? *i0 + CHUNK : tr->N;
}

/* fmt_appearance of sample x into v, with the kernel table: the blend of the
 * non-zero coefficients (what fm__blend_points skips, the tracker's blend()
 * skips too), the project kernel, the sampler and the histogram kernel. */
static void sample_appearance(const trainer *tr, const fm_image *img, const int32_t off[2], const float *x,
                              thread_buf *b, uint8_t *v)
{
    const int ne = tr->ne, P = tr->P;
    int idx[FM_MAX_EXPR], n_nz = 0;
    float coef[FM_MAX_EXPR];
    for (int e = 0; e < ne; e++)
        if (x[e] != 0.0f) {
            idx[n_nz] = e;
            coef[n_nz++] = x[e];
        }
    tr->kern.blend(b->work, tr->b0_pad, tr->deltas_pad, tr->nl3p, idx, coef, n_nz, tr->nl3p);
    fm__proj pr;
    fm__quat_to_mat(x + ne, pr.R);
    memcpy(pr.T, x + ne + 4, sizeof pr.T);
    pr.focal = tr->cam.focal;
    pr.cx = tr->cam.cx;
    pr.cy = tr->cam.cy;
    tr->kern.project(&pr, b->work, tr->lm16, tr->st->point_offset, P, b->xy);
    fmt__to_window(b->xy, P, off);
    switch (tr->m->hist_norm) {
    case FM_APPEARANCE_RANK:
        tr->kern.sample(img, b->xy, P, b->raw);
        tr->kern.hist(b->raw, P, v);
        break;
    case FM_APPEARANCE_LOG:
        tr->kern.sample(img, b->xy, P, v);
        fm__log_normalize_c(v, P, v);
        break;
    case FM_APPEARANCE_LOGZ:
        tr->kern.sample(img, b->xy, P, b->raw);
        fm__log_standardize_c(b->raw, P, v);
        break;
    default:
        tr->kern.sample(img, b->xy, P, v);
    }
}

static void job_appearance(void *ctx, int item, int tid)
{
    trainer *tr = ctx;
    int i0, i1;
    chunk_range(tr, item, &i0, &i1);
    const double sigma = tr->prm->pixel_noise;
    for (int i = i0; i < i1; i++) {
        uint8_t *v = tr->V + (size_t)i * tr->Pp;
        fm_image view;
        int32_t off[2];
        fmt__train_set_view(tr->in, tr->ts, i, &view, off);
        sample_appearance(tr, &view, off, tr->xc + (size_t)i * tr->dp, &tr->tb[tid], v);
        if (sigma > 0) {
            /* training-time noise on the appearance vector (a regularizer: the 60
             * images' exact gray levels cannot be memorized); one stream per
             * stage and sample, so the thread partition cannot change it */
            fmt__rng r;
            fmt__rng_seed(&r, tr->prm->seed, STREAM_NOISE, (uint64_t)tr->stage * (uint64_t)tr->N + (uint64_t)i);
            fmt__noise_add(&r, sigma, v, tr->P);
        }
    }
}

/* Sums of V_p and V_a V_b over a block of samples, transposed to int16 so the
 * dot products vectorize (pmaddwd-style), accumulated per thread in exact
 * 64-bit integers (so the thread partition cannot change them). */
PASS_CLONES static void job_cov(void *ctx, int item, int tid)
{
    trainer *tr = ctx;
    const int Pp = tr->Pp, P = tr->P;
    int16_t *blk = tr->tb[tid].blk;
    uint64_t *pp = tr->tb[tid].pp, *ps = tr->tb[tid].ps;
    const int i0 = item * COV_BLOCK;
    const int n = i0 + COV_BLOCK < tr->N ? COV_BLOCK : tr->N - i0;
    for (int s = 0; s < COV_BLOCK; s++) {
        const uint8_t *row = tr->V + (size_t)(i0 + s) * Pp;
        for (int p = 0; p < P; p++)
            blk[(size_t)p * COV_BLOCK + s] = s < n ? (int16_t)row[p] : 0;
    }
    for (int a = 0; a < P; a++) {
        const int16_t *x = blk + (size_t)a * COV_BLOCK;
        int32_t sum = 0;
        for (int s = 0; s < COV_BLOCK; s++)
            sum += x[s];
        ps[a] += (uint64_t)sum;
        for (int b = a & ~3; b < P; b += 4) {
            const int16_t *y0 = blk + (size_t)b * COV_BLOCK;
            const int16_t *y1 = y0 + COV_BLOCK, *y2 = y1 + COV_BLOCK, *y3 = y2 + COV_BLOCK;
            int32_t s0 = 0, s1 = 0, s2 = 0, s3 = 0;
            for (int s = 0; s < COV_BLOCK; s++) {
                int32_t v = x[s];
                s0 += v * y0[s];
                s1 += v * y1[s];
                s2 += v * y2[s];
                s3 += v * y3[s];
            }
            uint64_t *o = pp + (size_t)a * Pp + b;
            o[0] += (uint64_t)s0;
            o[1] += (uint64_t)s1;
            o[2] += (uint64_t)s2;
            o[3] += (uint64_t)s3;
        }
    }
}

static void scaled_delta(const trainer *tr, int i, float *d)
{
    const float *x = gt_x(tr, i), *c = tr->xc + (size_t)i * tr->dp;
    for (int j = 0; j < tr->dim; j++)
        d[j] = tr->scale[j] * (x[j] - c[j]);
}

/* Per chunk: sum_i d'_id V_ip (float within the chunk) and sum_i d'_id. */
PASS_CLONES static void job_C(void *ctx, int item, int tid)
{
    trainer *tr = ctx;
    const int Pp = tr->Pp, dim = tr->dim;
    float *restrict acc = tr->tb[tid].acc, *restrict vf = tr->tb[tid].vf;
    double *ds = tr->ch_ds + (size_t)item * dim;
    memset(acc, 0, (size_t)dim * Pp * sizeof *acc);
    for (int d = 0; d < dim; d++)
        ds[d] = 0;
    int i0, i1;
    chunk_range(tr, item, &i0, &i1);
    float dx[FM_MAX_EXPR + 7];
    for (int i = i0; i < i1; i++) {
        const uint8_t *restrict row = tr->V + (size_t)i * Pp;
        for (int p0 = 0; p0 < Pp; p0 += VBLK)
            for (int j = 0; j < VBLK; j++)
                vf[p0 + j] = (float)row[p0 + j];
        scaled_delta(tr, i, dx);
        for (int d = 0; d < dim; d++) {
            const float a = dx[d];
            float *restrict ad = acc + (size_t)d * Pp;
            ds[d] += a;
            for (int p0 = 0; p0 < Pp; p0 += VBLK)
                for (int j = 0; j < VBLK; j++)
                    ad[p0 + j] += a * vf[p0 + j];
        }
    }
    double *cs = tr->ch_cs + (size_t)item * dim * Pp;
    for (size_t k = 0; k < (size_t)dim * Pp; k++)
        cs[k] = acc[k];
}

static void job_minmax(void *ctx, int item, int tid)
{
    trainer *tr = ctx;
    (void)tid;
    const fmt_fern *fe = tr->fern;
    int *lo = tr->ch_min + (size_t)item * tr->F, *hi = tr->ch_max + (size_t)item * tr->F;
    int i0, i1;
    chunk_range(tr, item, &i0, &i1);
    for (int f = 0; f < tr->F; f++) {
        const uint8_t *restrict va = tr->Vt + (size_t)fe->pair_a[f] * tr->N;
        const uint8_t *restrict vb = tr->Vt + (size_t)fe->pair_b[f] * tr->N;
        int l = 256, h = -256;
        for (int i = i0; i < i1; i++) {
            int d = (int)va[i] - (int)vb[i];
            l = d < l ? d : l;
            h = d > h ? d : h;
        }
        lo[f] = l;
        hi[f] = h;
    }
}

static void job_transpose(void *ctx, int item, int tid)
{
    trainer *tr = ctx;
    (void)tid;
    int i0, i1;
    chunk_range(tr, item, &i0, &i1);
    for (int p = 0; p < tr->P; p++) {
        uint8_t *restrict col = tr->Vt + (size_t)p * tr->N;
        for (int i = i0; i < i1; i++)
            col[i] = tr->V[(size_t)i * tr->Pp + p];
    }
}

/* x += bin output, clamp: the same operations as fmt__apply_delta (so the
 * reference cascade reproduces training bit for bit), on padded rows so the
 * loops vectorize. Quaternions are renormalized at the end of the stage. */
static void apply_update(const trainer *tr, float *restrict x, const float *restrict d)
{
    const float *restrict lob = tr->lo, *restrict hib = tr->hi;
    for (int j0 = 0; j0 < tr->dp; j0 += DBLK)
        for (int j = 0; j < DBLK; j++) {
            float v = x[j0 + j] + d[j0 + j];
            const float lo = lob[j0 + j], hi = hib[j0 + j];
            x[j0 + j] = v < lo ? lo : (v > hi ? hi : v);
        }
}

PASS_CLONES static void job_bins(void *ctx, int item, int tid)
{
    trainer *tr = ctx;
    const int dp = tr->dp, Pp = tr->Pp, nb = tr->nb;
    int32_t *cnt = tr->ch_cnt + (size_t)item * nb;
    double *dx = tr->ch_dx + (size_t)item * nb * dp;
    uint32_t *vs = tr->ch_vs + (size_t)item * nb * Pp;
    float *df = tr->tb[tid].dxf;
    uint16_t *v16 = tr->tb[tid].v16;
    memset(cnt, 0, (size_t)nb * sizeof *cnt);
    memset(vs, 0, (size_t)nb * Pp * sizeof *vs);
    memset(df, 0, (size_t)nb * dp * sizeof *df);
    int i0, i1;
    chunk_range(tr, item, &i0, &i1);
    for (int s0 = i0; s0 < i1; s0 += SUB_BLOCK) {
        const int s1 = s0 + SUB_BLOCK < i1 ? s0 + SUB_BLOCK : i1;
        memset(v16, 0, (size_t)nb * Pp * sizeof *v16);
        for (int i = s0; i < s1; i++) {
            const uint8_t *restrict v = tr->V + (size_t)i * Pp;
#if defined(__GNUC__)
            if (i + 6 < s1) { /* rows of a few samples ahead: the pass is memory-bound */
                const char *pv = (const char *)(v + 6 * (size_t)Pp);
                const char *px = (const char *)(tr->xc + (size_t)(i + 6) * dp);
                for (int o = 0; o < Pp; o += 64)
                    __builtin_prefetch(pv + o);
                for (int o = 0; o < dp * 4; o += 64)
                    __builtin_prefetch(px + o, 1);
            }
#endif
            if (tr->pending) /* the previous fern's update, fused into this pass */
                apply_update(tr, tr->xc + (size_t)i * dp, tr->upd + (size_t)tr->bin[i] * dp);
            const int b = fern_bin(tr->fern, tr->F, v);
            tr->bin[i] = (uint8_t)b;
            cnt[b]++;
            const float *restrict x = gt_x(tr, i), *restrict c = tr->xc + (size_t)i * dp;
            float *restrict o = df + (size_t)b * dp;
            for (int j0 = 0; j0 < dp; j0 += DBLK)
                for (int j = 0; j < DBLK; j++)
                    o[j0 + j] += x[j0 + j] - c[j0 + j];
            uint16_t *restrict sv = v16 + (size_t)b * Pp;
            for (int p0 = 0; p0 < Pp; p0 += VBLK)
                for (int j = 0; j < VBLK; j++)
                    sv[p0 + j] = (uint16_t)(sv[p0 + j] + v[p0 + j]);
        }
        for (size_t k = 0; k < (size_t)nb * Pp; k++)
            vs[k] += v16[k];
    }
    for (size_t k = 0; k < (size_t)nb * dp; k++)
        dx[k] = df[k];
}

/* The end of a stage: the last fern's update, then renormalize. */
static void job_finish(void *ctx, int item, int tid)
{
    trainer *tr = ctx;
    (void)tid;
    int i0, i1;
    chunk_range(tr, item, &i0, &i1);
    for (int i = i0; i < i1; i++) {
        float *x = tr->xc + (size_t)i * tr->dp;
        if (tr->pending)
            apply_update(tr, x, tr->upd + (size_t)tr->bin[i] * tr->dp);
        fm__quat_normalize(x + tr->ne);
    }
}

void fmt_project_landmarks(const fmt_model *m, const float *x, float *work, float *uv)
{
    const int ne = m->n_expr;
    fm__blend_points(m->b0, m->deltas, ne, m->n_landmarks, x, work);
    fm__camera cam;
    fm__camera_init(&cam, m->focal, m->image_w, m->image_h);
    fm__rigid rg;
    memcpy(rg.rot, x + ne, sizeof rg.rot);
    memcpy(rg.trans, x + ne + 4, sizeof rg.trans);
    for (int k = 0; k < m->n_landmarks; k++) {
        float c[3];
        fm__rigid_apply(&rg, work + 3 * k, c);
        if (!fm__project(&cam, c, uv + 2 * k))
            uv[2 * k] = uv[2 * k + 1] = (float)NAN;
    }
}

static void job_err(void *ctx, int item, int tid)
{
    trainer *tr = ctx;
    double *e = tr->ch_err + 3 * (size_t)item;
    e[0] = e[1] = e[2] = 0;
    int i0, i1;
    chunk_range(tr, item, &i0, &i1);
    float dx[FM_MAX_EXPR + 7], uv[2 * FM_MAX_LANDMARKS];
    for (int i = i0; i < i1; i++) {
        scaled_delta(tr, i, dx);
        double s = 0;
        for (int j = 0; j < tr->dim; j++)
            s += (double)dx[j] * dx[j];
        e[0] += s;
        if (i % tr->err_stride)
            continue;
        fmt_project_landmarks(tr->m, tr->xc + (size_t)i * tr->dp, tr->tb[tid].work, uv);
        const float *g = tr->gt_uv + (size_t)fmt__train_set_target(tr->in, tr->ts, i) * tr->L * 2;
        double sum = 0;
        int cnt = 0;
        for (int k = 0; k < tr->L; k++) {
            float du = uv[2 * k] - g[2 * k], dv = uv[2 * k + 1] - g[2 * k + 1];
            if (du == du && dv == dv) {
                sum += sqrt((double)du * du + (double)dv * dv);
                cnt++;
            }
        }
        if (cnt) {
            e[1] += sum / cnt;
            e[2] += 1;
        }
    }
}

static void measure_error(trainer *tr, pool *pl, float *err_px, float *err_dx)
{
    pool_run(pl, job_err, tr, tr->n_chunks);
    double s0 = 0, s1 = 0, s2 = 0;
    for (int c = 0; c < tr->n_chunks; c++) {
        s0 += tr->ch_err[3 * c];
        s1 += tr->ch_err[3 * c + 1];
        s2 += tr->ch_err[3 * c + 2];
    }
    *err_dx = (float)sqrt(s0 / tr->N);
    *err_px = s2 > 0 ? (float)(s1 / s2) : 0.0f;
}

/* ---- one stage ------------------------------------------------------------ */

/* The convex hull (x, y) of the neutral landmarks b0 (fmt__convex_hull);
 * n_hull corners in hull[2 * n_hull], pts room for 2 L floats. */
static int landmark_hull(const float *b0, int L, float *pts, float *hull)
{
    for (int k = 0; k < L; k++)
        pts[2 * k] = b0[3 * k], pts[2 * k + 1] = b0[3 * k + 1];
    return fmt__convex_hull(pts, L, hull);
}

/* Eq. 5: P (landmark, offset) pairs. FMT_OFFSETS_BALL: offsets uniform in the
 * ball of the radius; FMT_OFFSETS_HULL: the same ball, but a point whose
 * (x, y) at the rest pose falls outside the convex hull of the neutral
 * landmarks is drawn again (at most 64 times, then the landmark itself), so
 * contour landmarks sample the face, not the background behind it. */
static void draw_points(trainer *tr, fmt_stage *st, int t, float radius, const float *hull,
                        int n_hull)
{
    fmt__rng r;
    fmt__rng_seed(&r, tr->prm->seed, STREAM_POINTS, (uint64_t)t);
    const float *b0 = tr->in->b0;
    for (int p = 0; p < tr->P; p++) {
        int k = fmt__rng_int(&r, tr->L);
        st->point_landmark[p] = k;
        double d[3], n2;
        for (int tries = 0;; tries++) {
            do {
                for (int a = 0; a < 3; a++)
                    d[a] = 2.0 * fmt__rng_uniform(&r) - 1.0;
                n2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
            } while (n2 > 1.0);
            if (n_hull == 0 ||
                fmt__inside_hull(hull, n_hull, b0[3 * k] + (float)(d[0] * radius),
                            b0[3 * k + 1] + (float)(d[1] * radius)))
                break;
            if (tries == 63) {
                d[0] = d[1] = d[2] = 0;
                break;
            }
        }
        for (int a = 0; a < 3; a++)
            st->point_offset[3 * p + a] = (float)(d[a] * radius);
    }
}

/* Close pairs (fmt_train_params.pair_dist): the weight of every pair of the
 * stage's points farther apart than pair_dist x the face size on the mean
 * face (landmark plus offset at the rest shape) is set to 0, so it scores 0 in
 * best_pair and is chosen only if no pair scores more (a stage whose points
 * have no close pair at all). */
static void drop_far_pairs(trainer *tr)
{
    const int P = tr->P, Pp = tr->Pp;
    const float *b0 = tr->in->b0;
    const fmt_stage *st = tr->st;
    const double lim = (double)tr->prm->pair_dist * fm__face_size(b0, tr->L);
    for (int a = 0; a < P; a++) {
        const float *pa = b0 + 3 * st->point_landmark[a], *oa = st->point_offset + 3 * a;
        for (int b = a + 1; b < P; b++) {
            const float *pb = b0 + 3 * st->point_landmark[b], *ob = st->point_offset + 3 * b;
            double d2 = 0;
            for (int k = 0; k < 3; k++) {
                double d = ((double)pa[k] + oa[k]) - ((double)pb[k] + ob[k]);
                d2 += d * d;
            }
            if (d2 > lim * lim)
                tr->w[(size_t)a * Pp + b] = tr->w[(size_t)b * Pp + a] = 0;
        }
    }
}

static void stage_statistics(trainer *tr, pool *pl)
{
    const int Pp = tr->Pp, P = tr->P, dim = tr->dim;
    for (int t = 0; t < tr->nt; t++) {
        memset(tr->tb[t].pp, 0, (size_t)Pp * Pp * sizeof *tr->tb[t].pp);
        memset(tr->tb[t].ps, 0, (size_t)Pp * sizeof *tr->tb[t].ps);
    }
    pool_run(pl, job_cov, tr, tr->n_blocks);
    const double N = (double)tr->N;
    for (int a = 0; a < Pp; a++) {
        uint64_t s = 0;
        for (int t = 0; t < tr->nt; t++)
            s += tr->tb[t].ps[a];
        tr->mean[a] = a < P ? (double)s / N : 0.0;
    }
    /* var(V_a - V_b) = E[Va^2] + E[Vb^2] - 2 E[Va Vb] - (m_a - m_b)^2 */
    double *e2 = tr->e2;
    for (int a = 0; a < P; a++) {
        uint64_t s = 0;
        for (int t = 0; t < tr->nt; t++)
            s += tr->tb[t].pp[(size_t)a * Pp + a];
        e2[a] = (double)s / N;
    }
    for (int a = 0; a < P; a++) {
        tr->w[(size_t)a * Pp + a] = 0;
        for (int b = a + 1; b < P; b++) {
            uint64_t s = 0;
            for (int t = 0; t < tr->nt; t++)
                s += tr->tb[t].pp[(size_t)a * Pp + b];
            double dm = tr->mean[a] - tr->mean[b];
            double var = e2[a] + e2[b] - 2.0 * (double)s / N - dm * dm;
            float w = var > 1e-6 ? (float)(1.0 / sqrt(var)) : 0.0f;
            tr->w[(size_t)a * Pp + b] = tr->w[(size_t)b * Pp + a] = w;
        }
    }
    if (tr->prm->pair_dist > 0)
        drop_far_pairs(tr);
    pool_run(pl, job_C, tr, tr->n_chunks);
    for (int d = 0; d < dim; d++) {
        double sd = 0;
        for (int c = 0; c < tr->n_chunks; c++)
            sd += tr->ch_ds[(size_t)c * dim + d];
        for (int p = 0; p < Pp; p++) {
            double s = 0;
            for (int c = 0; c < tr->n_chunks; c++)
                s += tr->ch_cs[((size_t)c * dim + d) * Pp + p];
            tr->C[(size_t)d * Pp + p] = p < P ? (s - sd * tr->mean[p]) / N : 0.0;
        }
    }
}

int fmt__landmark_jacobian_at(const fmt_model *m, const float *x0, double *jac)
{
    const int ne = m->n_expr, dim = ne + 7, L = m->n_landmarks;
    float *work = malloc((size_t)L * 3 * sizeof *work);
    float *up = malloc((size_t)L * 2 * sizeof *up), *um = malloc((size_t)L * 2 * sizeof *um);
    int ok = work && up && um;
    for (int d = 0; ok && d < dim; d++) {
        /* coefficients 0.02, quaternion 0.002 (~0.2 deg), translation 0.05 cm */
        float h = d < ne ? 0.02f : d < ne + 4 ? 0.002f : 0.05f;
        float xp[FM_MAX_EXPR + 7], xm[FM_MAX_EXPR + 7];
        memcpy(xp, x0, (size_t)dim * sizeof *xp);
        memcpy(xm, x0, (size_t)dim * sizeof *xm);
        xp[d] += h;
        xm[d] -= h;
        if (d >= ne && d < ne + 4) {
            fm__quat_normalize(xp + ne);
            fm__quat_normalize(xm + ne);
        }
        fmt_project_landmarks(m, xp, work, up);
        fmt_project_landmarks(m, xm, work, um);
        for (int k = 0; k < 2 * L; k++) {
            double g = ((double)up[k] - um[k]) / (2.0 * h);
            jac[(size_t)k * dim + d] = g == g ? g : 0.0;
        }
    }
    free(work);
    free(up);
    free(um);
    return ok;
}

/* jac (2L x dim) = the mean over the setup shots of the Jacobian of the
 * projected landmarks (px) with respect to the motion vector at the shot's
 * fitted motion (fmt__landmark_jacobian_at). Returns 0 when out of memory. */
static int landmark_jacobian(const fmt_model *m, const fmt_train_input *in, float *jac)
{
    const int dim = m->n_expr + 7, L = m->n_landmarks;
    double *acc = calloc((size_t)2 * L * dim, sizeof *acc);
    double *one = malloc((size_t)2 * L * dim * sizeof *one);
    int ok = acc && one;
    for (int i = 0; ok && i < in->n_shots; i++) {
        ok = fmt__landmark_jacobian_at(m, in->setup_x + (size_t)i * dim, one);
        for (size_t k = 0; ok && k < (size_t)2 * L * dim; k++)
            acc[k] += one[k] / in->n_shots;
    }
    for (size_t k = 0; ok && k < (size_t)2 * L * dim; k++)
        jac[k] = (float)acc[k];
    free(acc);
    free(one);
    return ok;
}

/* The pair (a, b) maximizing corr(Y . delta-x', V_a - V_b). */
static void best_pair(const trainer *tr, const double *Y, double *c, int *pa, int *pb)
{
    const int P = tr->P, Pp = tr->Pp;
    for (int p = 0; p < P; p++) {
        double s = 0;
        for (int d = 0; d < tr->dim; d++)
            s += Y[d] * tr->C[(size_t)d * Pp + p];
        c[p] = s;
    }
    double best = -1;
    int ba = 0, bb = 1;
    for (int a = 0; a < P; a++) {
        const float *wa = tr->w + (size_t)a * Pp;
        for (int b = a + 1; b < P; b++) {
            double v = (c[a] - c[b]) * wa[b];
            double av = fabs(v);
            if (av > best) {
                best = av;
                ba = v >= 0 ? a : b;
                bb = v >= 0 ? b : a;
            }
        }
    }
    *pa = ba;
    *pb = bb;
}

static double now_s(void);

static void train_fern(trainer *tr, pool *pl, fmt_fern *fe, int t, int k, double *c)
{
    const int dim = tr->dim, Pp = tr->Pp, P = tr->P, nb = tr->nb;
    double t0 = now_s();
    fmt__rng r;
    fmt__rng_seed(&r, tr->prm->seed, STREAM_FERN, (uint64_t)t * (uint64_t)tr->prm->n_ferns + (uint64_t)k);
    double Y[FM_MAX_EXPR + 7];
    for (int f = 0; f < tr->F; f++) {
        if (tr->jac) {
            /* Y = J^T y with y Gaussian over the 2L landmark coordinates: then
             * Y . delta-x = y . (J delta-x), a random projection of the landmark
             * displacement. */
            for (int d = 0; d < dim; d++)
                Y[d] = 0;
            for (int row = 0; row < 2 * tr->L; row++) {
                double yk = fmt__rng_normal(&r);
                const float *jr = tr->jac + (size_t)row * dim;
                for (int d = 0; d < dim; d++)
                    Y[d] += yk * jr[d];
            }
        } else {
            for (int d = 0; d < dim; d++)
                Y[d] = fmt__rng_normal(&r);
        }
        int a, b;
        best_pair(tr, Y, c, &a, &b);
        fe->pair_a[f] = (uint16_t)a;
        fe->pair_b[f] = (uint16_t)b;
    }
    tr->fern = fe;
    double t1 = now_s();
    tr->t_select += t1 - t0;
    pool_run(pl, job_minmax, tr, tr->n_chunks);
    for (int f = 0; f < tr->F; f++) {
        int lo = 256, hi = -256;
        for (int ch = 0; ch < tr->n_chunks; ch++) {
            lo = tr->ch_min[ch * tr->F + f] < lo ? tr->ch_min[ch * tr->F + f] : lo;
            hi = tr->ch_max[ch * tr->F + f] > hi ? tr->ch_max[ch * tr->F + f] : hi;
        }
        /* thresh in [lo, hi - 1]: both sides of the split are non-empty. */
        fe->thresh[f] = (int16_t)(hi > lo ? lo + fmt__rng_int(&r, hi - lo) : lo);
    }
    pool_run(pl, job_bins, tr, tr->n_chunks);
    double t2 = now_s();
    tr->t_passes += t2 - t1;
    /* Eq. 7: sum / (|Omega_b| + beta) = 1 / (1 + beta/|Omega|) * mean. */
    double beta = tr->prm->beta, nu = tr->prm->learning_rate > 0 ? tr->prm->learning_rate : 1.0;
    for (int b = 0; b < nb; b++) {
        long n = 0;
        for (int ch = 0; ch < tr->n_chunks; ch++)
            n += tr->ch_cnt[(size_t)ch * nb + b];
        for (int d = 0; d < dim; d++) {
            double s = 0;
            for (int ch = 0; ch < tr->n_chunks; ch++)
                s += tr->ch_dx[((size_t)ch * nb + b) * tr->dp + d];
            fe->bins[(size_t)b * dim + d] = n > 0 ? (float)(nu * s / ((double)n + beta)) : 0.0f;
            tr->bins_p[(size_t)b * tr->dp + d] = fe->bins[(size_t)b * dim + d];
        }
        /* C[d][p] -= s_d u_bd (S_bp - n_b m_p) / N */
        if (n == 0)
            continue;
        double *g = c; /* reuse as (S_bp - n_b m_p) / N */
        for (int p = 0; p < P; p++) {
            uint64_t s = 0;
            for (int ch = 0; ch < tr->n_chunks; ch++)
                s += tr->ch_vs[((size_t)ch * nb + b) * Pp + p];
            g[p] = ((double)s - (double)n * tr->mean[p]) / (double)tr->N;
        }
        for (int d = 0; d < dim; d++) {
            double u = (double)tr->scale[d] * fe->bins[(size_t)b * dim + d];
            if (u == 0)
                continue;
            double *Cd = tr->C + (size_t)d * Pp;
            for (int p = 0; p < P; p++)
                Cd[p] -= u * g[p];
        }
    }
    /* This fern's update is applied by the next pass over the samples. */
    float *tmp = tr->upd;
    tr->upd = tr->bins_p;
    tr->bins_p = tmp;
    tr->pending = 1;
    tr->t_reduce += now_s() - t2;
}

/* ---- setup and the main loop ------------------------------------------- */

static int set_err(char *err, size_t n, const char *msg)
{
    if (err && n)
        snprintf(err, n, "%s", msg);
    return FM_E_ARG;
}

static fm_status check_input(const fmt_train_input *in, const fmt_train_params *p, char *err,
                             size_t n)
{
    if (!in || in->n_shots < 2 || in->n_shots > 65535 || !in->images || !in->setup_x)
        return set_err(err, n, "train: need at least 2 shots with images and fitted motions");
    if (in->n_expr < 0 || in->n_expr > FM_MAX_EXPR || in->n_landmarks < 1 ||
        in->n_landmarks > FM_MAX_LANDMARKS || !in->b0 || (in->n_expr > 0 && !in->deltas))
        return set_err(err, n, "train: bad blendshape basis (n_expr, n_landmarks, b0, deltas)");
    if (!(in->focal > 0) || in->image_w < 2 || in->image_h < 2)
        return set_err(err, n, "train: bad focal or image size");
    for (int i = 0; i < in->n_shots; i++) {
        if (fm_image_check(&in->images[i]) != FM_OK || in->images[i].width != in->image_w ||
            in->images[i].height != in->image_h) {
            if (err && n)
                snprintf(err, n, "train: shot %d: invalid image or not %dx%d", i, in->image_w,
                         in->image_h);
            return FM_E_ARG;
        }
        const float *x = in->setup_x + (size_t)i * fmt_dim(in->n_expr);
        for (int j = 0; j < fmt_dim(in->n_expr); j++)
            if (!isfinite(x[j])) {
                if (err && n)
                    snprintf(err, n, "train: shot %d: non-finite motion", i);
                return FM_E_ARG;
            }
    }
    if (in->n_relit < 0 || in->n_relit > 255 || (in->n_relit > 0 && !in->relit))
        return set_err(err, n, "train: bad relit copies (n_relit 0..255 with images)");
    for (long k = 0; k < (long)in->n_relit * in->n_shots; k++)
        if (fm_image_check(&in->relit[k]) != FM_OK || in->relit[k].width != in->image_w ||
            in->relit[k].height != in->image_h)
            return set_err(err, n, "train: a relit copy is invalid or not the shots' size");
    if (in->n_reexpr < 0 || in->n_relit + in->n_reexpr > 255 ||
        (in->n_reexpr > 0 && (!in->reexpr || !in->reexpr_x)))
        return set_err(err, n, "train: bad re-expressed copies (n_relit + n_reexpr <= 255, images and motions)");
    for (long k = 0; k < (long)in->n_reexpr * in->n_shots; k++) {
        if (fm_image_check(&in->reexpr[k]) != FM_OK || in->reexpr[k].width != in->image_w ||
            in->reexpr[k].height != in->image_h)
            return set_err(err, n, "train: a re-expressed copy is invalid or not the shots' size");
        for (int j = 0; j < fmt_dim(in->n_expr); j++)
            if (!isfinite(in->reexpr_x[(size_t)k * fmt_dim(in->n_expr) + j]))
                return set_err(err, n, "train: a re-expressed copy has a non-finite motion");
    }
    if (p->n_stages < 1 || p->n_stages > FMT_TRAIN_MAX_STAGES || p->n_points < 2 ||
        p->n_points > 65535 || p->n_ferns < 1 || p->fern_depth < 1 ||
        p->fern_depth > FMT_MAX_FERN_DEPTH || !(p->beta >= 0) || p->threads < 1 ||
        p->threads > 256 || p->aug_grid < 0 || p->aug_rot < 0 || p->aug_expr < 0 ||
        !(p->grid_xy >= 0) || !(p->grid_z >= 0) || !(p->offset_radius >= 0) ||
        p->hist_norm < FM_APPEARANCE_RAW || p->hist_norm > FM_APPEARANCE_LOGZ || !(p->pair_dist >= 0) ||
        !(p->pixel_noise >= 0 && p->pixel_noise <= 255) ||
        !(p->relight_share >= 0 && p->relight_share <= 1) || !(p->reexpr_share >= 0 && p->reexpr_share <= 1) ||
        !(p->crop_share >= 0 && p->crop_share <= 1))
        return set_err(err, n, "train: parameter out of range");
    return FM_OK;
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static fm_status fill_model_header(const fmt_train_input *in, const fmt_train_params *p,
                                   const fmt__train_set *ts, fmt_model *m)
{
    const int ne = in->n_expr, L = in->n_landmarks, dim = fmt_dim(ne), ns = in->n_shots;
    m->n_expr = ne;
    m->n_landmarks = L;
    m->focal = in->focal;
    m->image_w = in->image_w;
    m->image_h = in->image_h;
    m->expr_names = calloc((size_t)(ne > 0 ? ne : 1), sizeof *m->expr_names);
    m->b0 = malloc((size_t)L * 3 * sizeof *m->b0);
    m->deltas = malloc((size_t)(ne > 0 ? ne : 1) * L * 3 * sizeof *m->deltas);
    m->n_setup = ns;
    m->setup_x = malloc((size_t)ns * dim * sizeof *m->setup_x);
    m->n_aug = ts->n;
    m->aug_expr_src = malloc((size_t)ts->n * sizeof *m->aug_expr_src);
    m->aug_rot_src = malloc((size_t)ts->n * sizeof *m->aug_rot_src);
    m->aug_trans = malloc((size_t)ts->n * 3 * sizeof *m->aug_trans);
    m->fern_depth = p->fern_depth;
    m->n_stages = p->n_stages;
    m->hist_norm = p->hist_norm;
    m->stages = calloc((size_t)p->n_stages, sizeof *m->stages);
    if (!m->expr_names || !m->b0 || !m->deltas || !m->setup_x || !m->aug_expr_src ||
        !m->aug_rot_src || !m->aug_trans || !m->stages)
        return FM_E_NOMEM;
    for (int j = 0; j < ne; j++) {
        if (in->expr_names)
            snprintf(m->expr_names[j], FMT_NAME_MAX, "%s", in->expr_names[j]);
        else
            snprintf(m->expr_names[j], FMT_NAME_MAX, "expr%d", j);
    }
    memcpy(m->b0, in->b0, (size_t)L * 3 * sizeof *m->b0);
    if (ne > 0)
        memcpy(m->deltas, in->deltas, (size_t)ne * L * 3 * sizeof *m->deltas);
    memcpy(m->setup_x, in->setup_x, (size_t)ns * dim * sizeof *m->setup_x);
    memcpy(m->aug_expr_src, ts->expr_src, (size_t)ts->n * sizeof *m->aug_expr_src);
    memcpy(m->aug_rot_src, ts->rot_src, (size_t)ts->n * sizeof *m->aug_rot_src);
    memcpy(m->aug_trans, ts->trans, (size_t)ts->n * 3 * sizeof *m->aug_trans);
    const size_t nbins = (size_t)1 << p->fern_depth;
    for (int t = 0; t < p->n_stages; t++) {
        fmt_stage *st = &m->stages[t];
        st->n_points = p->n_points;
        st->point_landmark = malloc((size_t)p->n_points * sizeof *st->point_landmark);
        st->point_offset = malloc((size_t)p->n_points * 3 * sizeof *st->point_offset);
        st->n_ferns = p->n_ferns;
        st->ferns = calloc((size_t)p->n_ferns, sizeof *st->ferns);
        if (!st->point_landmark || !st->point_offset || !st->ferns)
            return FM_E_NOMEM;
        for (int k = 0; k < p->n_ferns; k++) {
            st->ferns[k].bins = calloc(nbins * dim, sizeof *st->ferns[k].bins);
            if (!st->ferns[k].bins)
                return FM_E_NOMEM;
        }
    }
    return FM_OK;
}

static void count_lighting(const fmt_train_input *in, int verbose, int *n_tags)
{
    int *seen = malloc((size_t)in->n_shots * sizeof *seen);
    int n = 0;
    for (int i = 0; i < in->n_shots && seen; i++) {
        int tag = in->lighting ? in->lighting[i] : 0, k;
        for (k = 0; k < n && seen[k] != tag; k++)
            ;
        if (k < n)
            continue;
        seen[n++] = tag;
        if (verbose) {
            int cnt = 0;
            for (int j = 0; j < in->n_shots; j++)
                cnt += (in->lighting ? in->lighting[j] : 0) == tag;
            fprintf(stderr, "fmtrain: lighting tag %d: %d shots\n", tag, cnt);
        }
    }
    free(seen);
    *n_tags = n;
}

static float translation_sigma(const fmt_train_input *in, const fmt__train_set *ts)
{
    const int dim = fmt_dim(in->n_expr);
    double var = 0;
    for (int a = 0; a < 3; a++) {
        double s = 0, s2 = 0;
        for (int j = 0; j < ts->n; j++) {
            double d = (double)in->setup_x[(size_t)ts->shot[j] * dim + in->n_expr + 4 + a] -
                       ts->trans[3 * (size_t)j + a];
            s += d;
            s2 += d * d;
        }
        double mu = s / ts->n;
        var += s2 / ts->n - mu * mu;
    }
    double sigma = sqrt(var / 3.0);
    return sigma > 1e-6 ? (float)sigma : 1.0f;
}

/* n zeroed floats, 16-byte aligned as the SIMD kernels require (free()d). */
static float *aligned_floats(size_t n)
{
    void *p = NULL;
    if (posix_memalign(&p, 64, n * sizeof(float)) != 0)
        return NULL;
    memset(p, 0, n * sizeof(float));
    return p;
}

#define T_ALLOC_(arr, count)                                                                      \
    do {                                                                                         \
        (arr) = calloc((size_t)(count), sizeof *(arr));                                          \
        if (!(arr))                                                                              \
            goto nomem;                                                                          \
    } while (0)

fm_status fmt_train(const fmt_train_input *in, const fmt_train_params *prm, fmt_model *out,
                    fmt_train_summary *sum, char *err, size_t err_size)
{
    fmt_train_params defaults;
    if (!prm) {
        fmt_train_params_default(&defaults);
        prm = &defaults;
    }
    if (!out)
        return set_err(err, err_size, "train: no output model");
    fm_status st = check_input(in, prm, err, err_size);
    if (st != FM_OK)
        return st;
    const double t_start = now_s();
    fmt_train_summary local;
    if (!sum)
        sum = &local;
    memset(sum, 0, sizeof *sum);

    fmt__train_set ts;
    st = fmt__augment(in, prm, &ts);
    if (st != FM_OK) {
        set_err(err, err_size, st == FM_E_NOMEM ? "train: out of memory (augmentation)"
                                                : "train: augmentation counts too large");
        return st;
    }
    trainer tr;
    memset(&tr, 0, sizeof tr);
    pool pl;
    pool_arg *pargs = NULL;
    double *cbuf = NULL;
    int pool_ok = 0;
    tr.in = in;
    tr.prm = prm;
    tr.m = out;
    tr.ts = &ts;
    tr.N = ts.n;
    tr.ne = in->n_expr;
    tr.dim = fmt_dim(in->n_expr);
    tr.dp = (tr.dim + DBLK - 1) / DBLK * DBLK;
    for (int j = 0; j < tr.dp; j++) {
        tr.lo[j] = j < tr.ne ? 0.0f : -INFINITY;
        tr.hi[j] = j < tr.ne ? 1.0f : INFINITY;
    }
    tr.L = in->n_landmarks;
    tr.P = prm->n_points;
    tr.Pp = (prm->n_points + VBLK - 1) / VBLK * VBLK;
    tr.F = prm->fern_depth;
    tr.nb = 1 << prm->fern_depth;
    tr.nt = prm->threads;
    tr.n_chunks = (tr.N + CHUNK - 1) / CHUNK;
    tr.n_blocks = (tr.N + COV_BLOCK - 1) / COV_BLOCK;
    tr.err_stride = (tr.N + ERR_SUBSET - 1) / ERR_SUBSET;
    const size_t Pp = (size_t)tr.Pp, dim = (size_t)tr.dim, nb = (size_t)tr.nb, nch = (size_t)tr.n_chunks;

    st = fill_model_header(in, prm, &ts, out);
    if (st != FM_OK)
        goto nomem;
    out->translation_sigma = translation_sigma(in, &ts);
    for (int j = 0; j < tr.dim; j++)
        tr.scale[j] = j < tr.ne ? 4.0f : (j < tr.ne + 4 ? 8.0f : 1.0f / out->translation_sigma);
    if (prm->select == FMT_SELECT_LANDMARKS) {
        /* Unscaled delta-x; the metric comes from the Jacobian instead. */
        for (int j = 0; j < tr.dim; j++)
            tr.scale[j] = 1.0f;
        T_ALLOC_(tr.jac, (size_t)2 * tr.L * dim);
        if (!landmark_jacobian(out, in, tr.jac))
            goto nomem;
    }
    count_lighting(in, prm->verbose, &sum->n_light_tags);

    T_ALLOC_(tr.xc, (size_t)tr.N * tr.dp);
    const int n_targets = (1 + in->n_reexpr) * in->n_shots;
    T_ALLOC_(tr.gtp, (size_t)n_targets * tr.dp);
    T_ALLOC_(tr.bins_p, nb * tr.dp);
    T_ALLOC_(tr.upd, nb * tr.dp);
    T_ALLOC_(tr.Vt, (size_t)tr.N * tr.P);
    T_ALLOC_(tr.V, (size_t)tr.N * Pp);
    T_ALLOC_(tr.bin, tr.N);
    T_ALLOC_(tr.tb, tr.nt);
    fm__kernels_init(&tr.kern, prm->scalar_kernels);
    fm__camera_init(&tr.cam, out->focal, out->image_w, out->image_h);
    tr.nl3p = (3 * tr.L + 3) / 4 * 4;
    if (!(tr.b0_pad = aligned_floats((size_t)tr.nl3p)) ||
        !(tr.deltas_pad = aligned_floats((size_t)(tr.ne > 0 ? tr.ne : 1) * tr.nl3p)))
        goto nomem;
    memcpy(tr.b0_pad, in->b0, (size_t)tr.L * 3 * sizeof *tr.b0_pad);
    for (int e = 0; e < tr.ne; e++)
        memcpy(tr.deltas_pad + (size_t)e * tr.nl3p, in->deltas + (size_t)e * tr.L * 3,
               (size_t)tr.L * 3 * sizeof *tr.deltas_pad);
    T_ALLOC_(tr.lm16, tr.P);
    for (int t = 0; t < tr.nt; t++) {
        if (!(tr.tb[t].work = aligned_floats((size_t)tr.nl3p + 4)))
            goto nomem;
        T_ALLOC_(tr.tb[t].xy, 2 * Pp);
        T_ALLOC_(tr.tb[t].raw, Pp);
        T_ALLOC_(tr.tb[t].blk, Pp * COV_BLOCK);
        T_ALLOC_(tr.tb[t].pp, Pp * Pp);
        T_ALLOC_(tr.tb[t].ps, Pp);
        T_ALLOC_(tr.tb[t].acc, dim * Pp);
        T_ALLOC_(tr.tb[t].vf, Pp);
        T_ALLOC_(tr.tb[t].dxf, nb * tr.dp);
        T_ALLOC_(tr.tb[t].v16, nb * Pp);
    }
    T_ALLOC_(tr.mean, Pp);
    T_ALLOC_(tr.C, dim * Pp);
    T_ALLOC_(tr.w, Pp * Pp);
    T_ALLOC_(tr.ch_cs, nch * dim * Pp);
    T_ALLOC_(tr.ch_ds, nch * dim);
    T_ALLOC_(tr.ch_min, nch * (size_t)tr.F);
    T_ALLOC_(tr.ch_max, nch * (size_t)tr.F);
    T_ALLOC_(tr.ch_cnt, nch * nb);
    T_ALLOC_(tr.ch_dx, nch * nb * tr.dp);
    T_ALLOC_(tr.ch_vs, nch * nb * Pp);
    T_ALLOC_(tr.ch_err, nch * 3);
    T_ALLOC_(tr.gt_uv, (size_t)n_targets * tr.L * 2);
    T_ALLOC_(cbuf, Pp);
    T_ALLOC_(tr.e2, Pp);
    T_ALLOC_(pargs, tr.nt);

    for (int j = 0; j < tr.N; j++)
        fmt__train_set_init_x(&ts, in->setup_x, tr.ne, j, tr.xc + (size_t)j * tr.dp);
    for (int i = 0; i < n_targets; i++) {
        const float *xt = i < in->n_shots ? in->setup_x + (size_t)i * dim
                                          : in->reexpr_x + (size_t)(i - in->n_shots) * dim;
        memcpy(tr.gtp + (size_t)i * tr.dp, xt, dim * sizeof(float));
        fmt_project_landmarks(out, xt, tr.tb[0].work, tr.gt_uv + (size_t)i * tr.L * 2);
    }

    if (pool_start(&pl, tr.nt, pargs) != 0)
        goto nomem;
    pool_ok = 1;
    sum->n_samples = tr.N;
    sum->n_stages = prm->n_stages;
    measure_error(&tr, &pl, &sum->err_px[0], &sum->err_dx[0]);
    if (prm->verbose)
        fprintf(stderr,
                "fmtrain: %d shots, %d samples, T=%d P=%d K=%d F=%d beta=%g, %d thread(s), "
                "appearance %s, pair distance %g, sigma %.3f cm\nfmtrain: initial error %.3f px, |dx'| %.4f "
                "(augmentation and set-up %.2f s)\n",
                in->n_shots, tr.N, prm->n_stages, tr.P, prm->n_ferns, tr.F, (double)prm->beta,
                pl.n,
                prm->hist_norm == FM_APPEARANCE_LOGZ   ? "logz"
                : prm->hist_norm == FM_APPEARANCE_LOG  ? "log"
                : prm->hist_norm == FM_APPEARANCE_RANK ? "rank"
                                                       : "raw",
                (double)prm->pair_dist, (double)out->translation_sigma,
                (double)sum->err_px[0], (double)sum->err_dx[0], now_s() - t_start);

    if (prm->verbose && tr.N > 500000)
        fprintf(stderr,
                "fmtrain: note: %d samples from %d shots (about %.0f MB): the augmented set grows "
                "with the square of the shot count; the paper uses about 60 shots in all, or "
                "lower --aug-rot / --aug-expr\n",
                tr.N, in->n_shots, (double)tr.N * (2.0 * tr.P + 4.0 * tr.dp + 1) / 1048576.0);
    const float radius = prm->offset_radius * fm__face_size(in->b0, in->n_landmarks);
    int n_hull = 0;
    float *hull = NULL;
    if (prm->offsets == FMT_OFFSETS_HULL) {
        float *pts = malloc((size_t)in->n_landmarks * 2 * sizeof *pts);
        hull = malloc(((size_t)in->n_landmarks + 1) * 4 * sizeof *hull);
        if (!pts || !hull) {
            free(pts);
            free(hull);
            goto nomem;
        }
        n_hull = landmark_hull(in->b0, in->n_landmarks, pts, hull);
        free(pts);
    }
    double last_print = now_s();
    /* The ETA keeps the two kinds of work apart: each stage first samples
     * every training vector and its statistics (most of a stage's time when
     * the set is large), then trains ferns; extrapolating the first fern's
     * elapsed time over every fern would count the first stage's sampling
     * n_ferns x n_stages times. */
    double stage_setup_s = 0, fern_s = 0;
    for (int t = 0; t < prm->n_stages; t++) {
        fmt_stage *stg = &out->stages[t];
        const double stage_t0 = now_s();
        draw_points(&tr, stg, t, radius, hull, n_hull);
        for (int p = 0; p < tr.P; p++)
            tr.lm16[p] = (uint16_t)stg->point_landmark[p];
        tr.st = stg;
        tr.stage = t;
        tr.t_select = tr.t_passes = tr.t_reduce = 0;
        pool_run(&pl, job_appearance, &tr, tr.n_chunks);
        pool_run(&pl, job_transpose, &tr, tr.n_chunks);
        const double stats_t0 = now_s();
        tr.t_sample = stats_t0 - stage_t0;
        stage_statistics(&tr, &pl);
        tr.t_stats = now_s() - stats_t0;
        stage_setup_s += now_s() - stage_t0;
        for (int k = 0; k < prm->n_ferns; k++) {
            const double fern_t0 = now_s();
            train_fern(&tr, &pl, &stg->ferns[k], t, k, cbuf);
            double now = now_s(), el = now - t_start;
            fern_s += now - fern_t0;
            const double done = (double)t * prm->n_ferns + k + 1;
            const double ferns_left = (double)prm->n_stages * prm->n_ferns - done;
            const double eta = ferns_left * (fern_s / done) +
                               (double)(prm->n_stages - 1 - t) * (stage_setup_s / (t + 1));
            if (prm->progress)
                prm->progress(prm->progress_user, t, prm->n_stages, k + 1, prm->n_ferns, el, eta);
            if (prm->verbose && now - last_print >= 2.0) {
                fprintf(stderr, "fmtrain: stage %d/%d fern %d/%d  elapsed %.1f s  ETA %.1f s\n",
                        t + 1, prm->n_stages, k + 1, prm->n_ferns, el, eta);
                last_print = now;
            }
        }
        pool_run(&pl, job_finish, &tr, tr.n_chunks);
        tr.pending = 0;
        measure_error(&tr, &pl, &sum->err_px[t + 1], &sum->err_dx[t + 1]);
        if (prm->verbose)
            fprintf(stderr, "fmtrain: stage %d/%d done: error %.3f px, |dx'| %.4f, %.1f s (appearance %.2f s, "
                            "statistics %.2f s, ferns: select %.2f s, sample passes %.2f s, bin sums %.2f s)\n",
                    t + 1, prm->n_stages, (double)sum->err_px[t + 1], (double)sum->err_dx[t + 1],
                    now_s() - t_start, tr.t_sample, tr.t_stats, tr.t_select, tr.t_passes, tr.t_reduce);
    }
    free(hull);
    st = FM_OK;
    goto done;
nomem:
    st = FM_E_NOMEM;
    set_err(err, err_size, "train: out of memory");
    fmt_model_free(out);
    fmt_model_init(out);
done:
    if (pool_ok)
        pool_stop(&pl);
    for (int t = 0; tr.tb && t < tr.nt; t++) {
        thread_buf *b = &tr.tb[t];
        free(b->work);
        free(b->xy);
        free(b->raw);
        free(b->blk);
        free(b->pp);
        free(b->ps);
        free(b->acc);
        free(b->vf);
        free(b->dxf);
        free(b->v16);
    }
    free(tr.tb);
    free(tr.b0_pad);
    free(tr.deltas_pad);
    free(tr.lm16);
    free(tr.xc);
    free(tr.gtp);
    free(tr.bins_p);
    free(tr.upd);
    free(tr.Vt);
    free(tr.V);
    free(tr.bin);
    free(tr.mean);
    free(tr.C);
    free(tr.w);
    free(tr.ch_cs);
    free(tr.ch_ds);
    free(tr.ch_min);
    free(tr.ch_max);
    free(tr.ch_cnt);
    free(tr.ch_dx);
    free(tr.ch_vs);
    free(tr.ch_err);
    free(tr.gt_uv);
    free(tr.jac);
    free(pargs);
    free(cbuf);
    free(tr.e2);
    fmt__train_set_free(&ts);
    sum->seconds = now_s() - t_start;
    struct rusage ru;
    if (getrusage(RUSAGE_SELF, &ru) == 0)
        sum->peak_rss_kb = ru.ru_maxrss;
    if (st == FM_OK && prm->verbose)
        fprintf(stderr, "fmtrain: trained %d samples in %.1f s, peak memory %.0f MB\n", tr.N,
                sum->seconds, (double)sum->peak_rss_kb / 1024.0);
    return st;
}
