/*
 * bench_rt.c - runtime speed and size at the paper's parameters (T = 7,
 * P = 300, K = 200, F = 5, 60 setup shots, 53 expressions: dim 60, 68
 * landmarks) on a synthetic model with random ferns and a synthetic 640x480
 * textured frame. Needs no data. Prints model bytes (8- and 16-bit bins),
 * model memory, tracker bytes, and per-frame time (median, p99) for the float
 * reference, scalar fixed point and SIMD fixed point, one thread; and the
 * time of one call of each hot kernel at every kernel level this CPU runs.
 * The real-video figures are made by tools/fmbench.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "../tests/test_model_fixture.h"
#include "fm.h"
#include "io/machine.h"
#include "runtime/kernels/kernels.h"
#include "trainer/model.h"

static double now_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e3 + (double)ts.tv_nsec * 1e-6;
}

/* CPU time of this thread: on a shared machine, preemption by other
 * processes does not count (their cache pollution still does). */
static double cpu_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return (double)ts.tv_sec * 1e3 + (double)ts.tv_nsec * 1e-6;
}

static int cmp_d(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

/* ---- kernel microbenchmarks: one call at the paper's sizes, best of reps ---- */

enum { KB_P = 300, KB_NL3 = 204, KB_NE = 53, KB_DIM = 64, KB_K = 200, KB_INIT = 3600, KB_NS3 = 48 };

typedef struct kb_data {
    fm_image im;
    float lm3[KB_NL3 + 4] __attribute__((aligned(32)));
    float off[3 * KB_P];
    uint16_t lm[KB_P];
    fm__proj pr;
    int32_t xy[2 * KB_P];
    uint8_t v[KB_P + 16], vn[KB_P];
    float b0[KB_NL3] __attribute__((aligned(32))), out[KB_NL3] __attribute__((aligned(32)));
    float *deltas, *init_rc, a[KB_NS3] __attribute__((aligned(32)));
    int idx[KB_NE];
    float coef[KB_NE];
    int8_t *bins;
    const int8_t *rows[KB_K];
    uint8_t lshift[KB_K];
    int32_t acc[KB_DIM], lo[KB_DIM], hi[KB_DIM];
} kb_data;

static void kb_fill(kb_data *d, const fm_image *im)
{
    d->im = *im;
    for (int i = 0; i < KB_NL3 + 4; i++)
        d->lm3[i] = 8.0f * (fx_rand() - 0.5f);
    for (int p = 0; p < KB_P; p++) {
        d->lm[p] = (uint16_t)(fx_rand() * 67.99f);
        for (int c = 0; c < 3; c++)
            d->off[3 * p + c] = fx_rand() - 0.5f;
    }
    const float R[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    memcpy(d->pr.R, R, sizeof R);
    d->pr.T[0] = d->pr.T[1] = 0;
    d->pr.T[2] = -60;
    d->pr.focal = 800;
    d->pr.cx = 320;
    d->pr.cy = 240;
    d->deltas = malloc(sizeof(float) * KB_NE * KB_NL3);
    for (int i = 0; i < KB_NE * KB_NL3; i++)
        d->deltas[i] = fx_rand() - 0.5f;
    for (int i = 0; i < KB_NL3; i++)
        d->b0[i] = fx_rand();
    for (int e = 0; e < KB_NE; e++) {
        d->idx[e] = e;
        d->coef[e] = fx_rand();
    }
    /* shapes around a at spreads from close to far, so that most rows are
     * left after a part, as on real models */
    d->init_rc = malloc(sizeof(float) * KB_INIT * KB_NS3);
    for (int i = 0; i < KB_NS3; i++)
        d->a[i] = 4.0f * (fx_rand() - 0.5f);
    for (int r = 0; r < KB_INIT; r++) {
        const float u = fx_rand(), spread = 0.05f + 2.0f * u * u;
        for (int i = 0; i < KB_NS3; i++)
            d->init_rc[r * KB_NS3 + i] = d->a[i] + spread * (fx_rand() - 0.5f);
    }
    /* 200 ferns of 32 rows of 64 bytes, one row each, as a stage selects */
    d->bins = malloc((size_t)KB_K * 32 * KB_DIM);
    for (size_t i = 0; i < (size_t)KB_K * 32 * KB_DIM; i++)
        d->bins[i] = (int8_t)(fx_rand() * 40.0f - 20.0f);
    for (int k = 0; k < KB_K; k++) {
        d->rows[k] = d->bins + ((size_t)k * 32 + (size_t)(fx_rand() * 31.99f)) * KB_DIM;
        d->lshift[k] = 3;
    }
    for (int i = 0; i < KB_DIM; i++) {
        d->lo[i] = -30000;
        d->hi[i] = 30000;
    }
}

/* the best time of one call (us) over reps, per kernel */
#define KB_TIME(best, reps, call)                                                                 \
    do {                                                                                          \
        best = 1e9;                                                                               \
        for (int r_ = 0; r_ < (reps); r_++) {                                                     \
            double t0_ = now_ms();                                                                \
            call;                                                                                 \
            double t1_ = (now_ms() - t0_) * 1e3;                                                  \
            best = t1_ < best ? t1_ : best;                                                       \
        }                                                                                         \
    } while (0)

static void kernel_bench(const fm_image *im)
{
    static kb_data d;
    kb_fill(&d, im);
    printf("kernels, one call at paper size, best of 2000 (us): project 300 points | sample 300 | "
           "hist-norm 300 | blend 53 expr | fern sums 200 x dim 64 | nearest of 3600 x 48\n");
    for (int level = 0; level <= fm__kernels_max_level(); level++) {
        fm__kernels k;
        fm__kernels_init_level(&k, level);
        double t[6];
        KB_TIME(t[0], 2000, k.project(&d.pr, d.lm3, d.lm, d.off, KB_P, d.xy));
        KB_TIME(t[1], 2000, k.sample(&d.im, d.xy, KB_P, d.v));
        KB_TIME(t[2], 2000, k.hist(d.v, KB_P, d.vn));
        KB_TIME(t[3], 2000, k.blend(d.out, d.b0, d.deltas, KB_NL3, d.idx, d.coef, KB_NE, KB_NL3));
        KB_TIME(t[4], 2000, (memset(d.acc, 0, sizeof d.acc), k.accumulate_rows8(d.acc, d.rows, d.lshift, KB_K, KB_DIM, KB_NE, d.lo, d.hi)));
        int ni[5];
        float nd[5];
        KB_TIME(t[5], 500, k.nearest(d.a, d.init_rc, KB_NS3, KB_NS3, KB_INIT, 5, ni, nd));
        printf("  level %d (project=%s sample=%s hist=%s ferns8=%s blend=%s nearest=%s): "
               "%.2f | %.2f | %.2f | %.2f | %.2f | %.2f\n",
               level, k.project_name, k.sample_name, k.hist_name, k.rows8_name, k.blend_name,
               k.nearest_name, t[0], t[1], t[2], t[3], t[4], t[5]);
    }
    free(d.deltas);
    free(d.init_rc);
    free(d.bins);
}

int main(int argc, char **argv)
{
    /* optional argument: run only config 0 (float), 1 (scalar) or 2 (SIMD), e.g. for perf */
    int only = argc > 1 ? atoi(argv[1]) : -1;
    char cpu[256];
    fmio_cpu_model(cpu, sizeof cpu);
    printf("machine: %s\n", cpu);
    fx_params p;
    fx_default(&p);
    p.n_expr = 53;
    p.n_landmarks = 68;
    p.n_setup = 60;
    p.n_stages = 7;
    p.n_points = 300;
    p.n_ferns = 200;
    p.depth = 5;
    p.bin_amp = 0.02f;
    fmt_model fm;
    fx_build(&fm, &p, 2024);
    uint8_t *buf, *buf16;
    size_t n, n16;
    if (fmt_model_serialize(&fm, &buf, &n) != FM_OK || fmt_model_serialize_ex(&fm, 16, &buf16, &n16) != FM_OK) {
        fprintf(stderr, "bench_rt: serialize failed\n");
        return 1;
    }
    printf("paper parameters: T=7 P=300 K=200 F=5 setup=60 dim=60 landmarks=68\n");
    printf("model.bin: %zu bytes with 8-bit bins (%.2f MiB), %zu bytes with 16-bit bins\n", n,
           (double)n / 1048576.0, n16);
    free(buf16);
    size_t need;
    fm_model *m;
    if (fm_model_measure(buf, n, &need) != FM_OK)
        return 1;
    void *mm = malloc(need);
    double t0 = now_ms();
    if (fm_model_init(mm, need, buf, n, &m) != FM_OK)
        return 1;
    printf("model memory: %zu bytes (init %.1f ms)\n", need, now_ms() - t0);
    free(buf);

    static uint8_t img[480][640];
    fx_rng = 5;
    for (int y = 0; y < 480; y++)
        for (int x = 0; x < 640; x++) {
            float v = 128 + 40 * sinf(0.05f * (float)x + 0.3f) * cosf(0.07f * (float)y) +
                      20 * (fx_rand() - 0.5f);
            img[y][x] = (uint8_t)(v < 0 ? 0 : (v > 255 ? 255 : v));
        }
    fm_image im = {&img[0][0], 640, 480, 640, 1};
    kernel_bench(&im);
    const char *names[3] = {"float reference", "scalar fixed", "SIMD fixed"};
    const int frames = 300;
    double *ms = malloc(sizeof(double) * (size_t)frames), *cms = malloc(sizeof(double) * (size_t)frames);
    for (int c = 0; c < 3; c++) {
        if (only >= 0 && c != only)
            continue;
        fm_tracker_config cfg;
        fm_tracker_config_default(&cfg);
        cfg.float_reference = c == 0;
        cfg.force_scalar = c < 2;
        cfg.lost_spread_px = 1e9f;
        fm_tracker_size(m, &cfg, &need);
        void *tm = malloc(need);
        fm_tracker *t;
        if (fm_tracker_init(tm, need, m, &cfg, FM_VERSION_NUMBER, &t) != FM_OK)
            return 1;
        if (c == 0)
            printf("tracker state: %zu bytes (L = %d)\n", need, cfg.n_init);
        fm_result r;
        int lost = 0;
        fm_tracker_start_box(t, &im, 220, 140, 200, 200);
        for (int f = 0; f < frames; f++) {
            double a = now_ms(), ca = cpu_ms();
            fm_status st = fm_track(t, &im, &r);
            cms[f] = cpu_ms() - ca;
            ms[f] = now_ms() - a;
            if (st != FM_OK) {
                lost++;
                fm_tracker_start_box(t, &im, 220, 140, 200, 200);
            }
        }
        qsort(ms, (size_t)frames, sizeof *ms, cmp_d);
        qsort(cms, (size_t)frames, sizeof *cms, cmp_d);
        printf("%-16s wall median %.3f ms p99 %.3f ms | thread cpu median %.3f ms p99 %.3f ms "
               "(%d restarts) | %s\n",
               names[c], ms[frames / 2], ms[frames * 99 / 100], cms[frames / 2],
               cms[frames * 99 / 100], lost, fm_tracker_kernels(t));
        free(tm);
    }
    free(ms);
    free(cms);
    free(mm);
    fmt_model_free(&fm);
    return 0;
}
