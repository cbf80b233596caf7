/*
 * bench_rt.c - runtime speed and size at the paper's parameters (T = 7,
 * P = 300, K = 200, F = 5, 60 setup shots, 53 expressions: dim 60, 68
 * landmarks) on a synthetic model with random ferns and a synthetic 640x480
 * textured frame. Needs no data. Prints model bytes (8- and 16-bit bins),
 * model memory, tracker bytes, and per-frame time (median, p99) for the float
 * reference, scalar fixed point and SIMD fixed point, one thread.
 * The real-video figures are made by tools/fmbench.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "machine.h"
#include "fm.h"
#include "model.h"
#include "../tests/test_model_fixture.h"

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
