/*
 * fmbench - per-frame tracking time of a model on a video, in-process, one
 * thread: the float reference, scalar fixed point and SIMD fixed point side
 * by side, with the model bytes, model memory, tracker state bytes and the
 * heap allocations made while tracking (counted by this tool's own malloc
 * hook; libfm must make none).
 *
 *   fmbench MODEL.bin VIDEO [--frames N] [--box X,Y,W,H | --pts FILE] [--L N]
 *
 * All frames are decoded into memory first, so only fm_track is timed.
 * FM_FORCE_SCALAR=1 in the environment makes the "SIMD" run scalar too (the
 * library itself never reads the environment).
 */
#define _GNU_SOURCE
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fm.h"
#include "io/file.h"
#include "io/machine.h"
#include "io/number.h"
#include "io/pts.h"
#include "io/version.h"
#include "io/video.h"

/* ---- allocation counting hook ------------------------------------------- */
/* glibc exports its allocator as __libc_*; defining malloc & co. here routes
 * every allocation of the process through a counter. Not under ASan, which
 * owns malloc itself. */
#if defined(__SANITIZE_ADDRESS__)
#define FMB_COUNTING 0
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define FMB_COUNTING 0
#endif
#endif
#ifndef FMB_COUNTING
#if defined(__GLIBC__)
#define FMB_COUNTING 1
#else
#define FMB_COUNTING 0
#endif
#endif

static volatile unsigned long g_allocs;

#if FMB_COUNTING
extern void *__libc_malloc(size_t);
extern void *__libc_calloc(size_t, size_t);
extern void *__libc_realloc(void *, size_t);
extern void *__libc_memalign(size_t, size_t);
extern void __libc_free(void *);

void *malloc(size_t n)
{
    g_allocs++;
    return __libc_malloc(n);
}
void *calloc(size_t a, size_t b)
{
    g_allocs++;
    return __libc_calloc(a, b);
}
void *realloc(void *p, size_t n)
{
    g_allocs++;
    return __libc_realloc(p, n);
}
void free(void *p)
{
    __libc_free(p);
}
void *memalign(size_t al, size_t n);
void *memalign(size_t al, size_t n)
{
    g_allocs++;
    return __libc_memalign(al, n);
}
void *aligned_alloc(size_t al, size_t n)
{
    g_allocs++;
    return __libc_memalign(al, n);
}
int posix_memalign(void **out, size_t al, size_t n)
{
    g_allocs++;
    void *p = __libc_memalign(al, n);
    if (!p)
        return ENOMEM;
    *out = p;
    return 0;
}
#endif

/* ---- helpers --------------------------------------------------------------- */

static double ms_of(const struct timespec *a, const struct timespec *b)
{
    return (double)(b->tv_sec - a->tv_sec) * 1e3 + (double)(b->tv_nsec - a->tv_nsec) * 1e-6;
}

static int cmp_d(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

static void usage(FILE *f)
{
    fprintf(f,
            "usage: fmbench MODEL.bin VIDEO [options]\n"
            "Times fm_track per frame (median, p99; wall and thread CPU time) for the float\n"
            "reference, scalar fixed point and SIMD fixed point, in-process, one thread.\n"
            "VIDEO is anything the io library opens (Y4M, MJPEG, image folder, ...).\n"
            "  --frames N        frames to use (default 300)\n"
            "  --box X,Y,W,H     start box on the first frame (default: centred, 40%% of the width)\n"
            "  --pts FILE        start from these landmarks of the first frame (.pts)\n"
            "  --L N             initial shapes per frame (default: the library's)\n"
            "  --only RUN        only one run: float, scalar or simd (e.g. for perf)\n"
            "  --lost-spread PX  lost threshold on the spread of the L results (default: the library's)\n"
            "  --smooth FRAMES   temporal filter strength, 0 off (default: the library's)\n"
            "  --help            this text\n"
            "  --version         the libfm version (as the first argument)\n"
            "Env FM_FORCE_SCALAR=1: the SIMD run uses the scalar kernels too;\n"
            "    FM_KERNELS=LEVEL: the SIMD run uses kernels up to LEVEL (best, scalar, sse2,\n"
            "    ssse3, sse4.1, avx2, neon).\n");
}

typedef struct {
    fmio_image *frames;
    int n;
} clip;

static int load_clip(const char *spec, int max, clip *c)
{
    char err[512];
    fmio_source *src;
    if (fmio_source_open(spec, NULL, &src, err, sizeof err) != FM_OK) {
        fprintf(stderr, "fmbench: %s\n", err);
        return 0;
    }
    c->frames = calloc((size_t)max, sizeof *c->frames);
    c->n = 0;
    while (c->n < max) {
        fmio_frame fr;
        fm_status st = fmio_source_next(src, &fr, err, sizeof err);
        if (st == FM_E_PARSE) {
            fprintf(stderr, "fmbench: %s: skipping a bad frame: %s\n", spec, err);
            continue;
        }
        if (st != FM_OK) {
            fprintf(stderr, "fmbench: %s: %s\n", spec, err);
            fmio_source_close(src);
            return 0;
        }
        if (fr.eof)
            break;
        fmio_image *im = &c->frames[c->n];
        if (fmio_image_alloc(im, fr.image.width, fr.image.height, 1, err, sizeof err) != FM_OK) {
            fprintf(stderr, "fmbench: %s\n", err);
            fmio_source_close(src);
            return 0;
        }
        memcpy(im->data, fr.image.data, (size_t)im->width * (size_t)im->height);
        c->n++;
    }
    fmio_source_close(src);
    if (c->n == 0) {
        fprintf(stderr, "fmbench: %s: no frames\n", spec);
        return 0;
    }
    return 1;
}

static fm_image as_fm(const fmio_image *im)
{
    fm_image f = {im->data, im->width, im->height, im->width, 1};
    return f;
}

/* The tracker configuration of every run: the defaults and the options
 * given (L, lost_spread, smooth: 0, 0, -1 when not given). */
static void bench_config(fm_tracker_config *cfg, int L, float lost_spread, float smooth)
{
    fm_tracker_config_default(cfg);
    if (L)
        cfg->n_init = L;
    if (lost_spread > 0)
        cfg->lost_spread_px = lost_spread;
    if (smooth >= 0)
        cfg->smooth = smooth;
}

int main(int argc, char **argv)
{
    const char *model_path = NULL, *video = NULL, *pts = NULL;
    int frames = 300, L = 0, have_box = 0;
    float lost_spread = 0, smooth = -1;
    int only = -1;
    float box[4] = {0, 0, 0, 0};
    if (fmio_version_option(argc, argv, "fmbench"))
        return 0;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--help") || !strcmp(argv[i], "-h")) {
            usage(stdout);
            return 0;
        } else if (!strcmp(argv[i], "--frames") && i + 1 < argc) {
            long v;
            if (!fmio_parse_long(argv[++i], 1, 100000, &v)) {
                fprintf(stderr, "fmbench: --frames must be 1..100000\n");
                return 2;
            }
            frames = (int)v;
        } else if (!strcmp(argv[i], "--L") && i + 1 < argc) {
            long v;
            if (!fmio_parse_long(argv[++i], 1, FM_MAX_L, &v)) {
                fprintf(stderr, "fmbench: --L must be 1..%d\n", FM_MAX_L);
                return 2;
            }
            L = (int)v;
        } else if (!strcmp(argv[i], "--only") && i + 1 < argc) {
            const char *o = argv[++i];
            only = !strcmp(o, "float") ? 0 : !strcmp(o, "scalar") ? 1 : !strcmp(o, "simd") ? 2 : -2;
            if (only == -2) {
                fprintf(stderr, "fmbench: --only wants float, scalar or simd\n");
                return 2;
            }
        } else if (!strcmp(argv[i], "--lost-spread") && i + 1 < argc) {
            if (!fmio_parse_float(argv[++i], &lost_spread) || !(lost_spread > 0)) {
                fprintf(stderr, "fmbench: --lost-spread must be > 0\n");
                return 2;
            }
        } else if (!strcmp(argv[i], "--smooth") && i + 1 < argc) {
            if (!fmio_parse_float(argv[++i], &smooth) || !(smooth >= 0 && smooth <= 1000)) {
                fprintf(stderr, "fmbench: --smooth must be in 0..1000\n");
                return 2;
            }
        } else if (!strcmp(argv[i], "--box") && i + 1 < argc) {
            if (!fmio_parse_floats(argv[++i], 4, box, ',') || !(box[2] > 1 && box[3] > 1)) {
                fprintf(stderr, "fmbench: --box wants X,Y,W,H with W, H > 1\n");
                return 2;
            }
            have_box = 1;
        } else if (!strcmp(argv[i], "--pts") && i + 1 < argc) {
            pts = argv[++i];
        } else if (argv[i][0] == '-' && argv[i][1]) {
            /* the options above that take a value end up here when it is missing */
            static const char *const valued[] = {"--frames", "--L", "--only", "--lost-spread",
                                                 "--smooth", "--box", "--pts"};
            const char *why = "unknown option";
            for (size_t k = 0; k < sizeof valued / sizeof valued[0]; k++)
                if (!strcmp(argv[i], valued[k]))
                    why = "a value is missing after";
            fprintf(stderr, "fmbench: %s %s (see --help)\n", why, argv[i]);
            return 2;
        } else if (!model_path) {
            model_path = argv[i];
        } else if (!video) {
            video = argv[i];
        } else {
            fprintf(stderr, "fmbench: too many arguments (see --help)\n");
            return 2;
        }
    }
    if (!model_path || !video) {
        usage(stderr);
        return 2;
    }

    /* model */
    char err[512];
    uint8_t *blob = NULL;
    size_t got = 0;
    if (fmio_read_file(model_path, (size_t)1 << 30, &blob, &got, err, sizeof err) != FM_OK) {
        fprintf(stderr, "fmbench: %s\n", err);
        return 1;
    }
    size_t need;
    fm_status st = fm_model_measure(blob, got, &need);
    if (st != FM_OK) {
        fprintf(stderr, "fmbench: %s: %s\n", model_path, fm_strerror(st));
        return 1;
    }
    void *model_mem = malloc(need);
    fm_model *model;
    if ((st = fm_model_init(model_mem, need, blob, got, &model)) != FM_OK) {
        fprintf(stderr, "fmbench: %s: %s\n", model_path, fm_strerror(st));
        return 1;
    }
    free(blob);
    fm_model_info info;
    fm_model_info_get(model, &info);

    clip c;
    unsigned long hook0 = g_allocs;
    if (!load_clip(video, frames, &c))
        return 1;
    unsigned long hook_load = g_allocs - hook0;
    float *start_xy = NULL;
    if (pts) {
        int n = 0;
        if (fmio_pts_read(pts, info.n_landmarks, &start_xy, &n, err, sizeof err) != FM_OK) {
            fprintf(stderr, "fmbench: %s\n", err);
            return 1;
        }
    }
    if (!have_box && !pts) {
        box[2] = 0.4f * (float)c.frames[0].width;
        box[3] = box[2];
        box[0] = 0.5f * ((float)c.frames[0].width - box[2]);
        box[1] = 0.5f * ((float)c.frames[0].height - box[3]);
    }

    char cpu[256];
    fmio_cpu_model(cpu, sizeof cpu);
    printf("machine: %s, libfm %s\n", cpu, fm_version());
    printf("model: %s: %zu bytes (memory %zu): T=%d P=%d K=%d F=%d, %d expressions, %d landmarks, "
           "%d setup, %d initial shapes, %d-bit bins, appearance %s\n",
           model_path, info.file_bytes, info.memory_bytes, info.n_stages, info.n_points, info.n_ferns,
           info.fern_depth, info.n_expr, info.n_landmarks, info.n_setup, info.n_init, info.bin_bits,
           info.hist_norm == 3   ? "logz"
           : info.hist_norm == 2 ? "log"
           : info.hist_norm == 1 ? "rank"
                                 : "raw");
    printf("video: %s: %d frames of %dx%d (decoding made %lu heap allocations: the counting hook %s)\n",
           video, c.n, c.frames[0].width, c.frames[0].height, hook_load,
           FMB_COUNTING ? (hook_load ? "works" : "SEES NOTHING") : "is off");
    const char *env = getenv("FM_FORCE_SCALAR");
    int force = env && !strcmp(env, "1");
    if (force)
        printf("FM_FORCE_SCALAR=1: the SIMD run uses the scalar kernels\n");
    /* FM_KERNELS=LEVEL caps the SIMD run's kernels (the library reads no
     * environment; fm_tracker_config.max_kernels) */
    int max_kernels = FM_KERNELS_BEST;
    const char *kenv = getenv("FM_KERNELS");
    if (kenv && *kenv) {
        if (fm_kernels_parse(kenv, &max_kernels) != FM_OK) {
            fprintf(stderr, "fmbench: FM_KERNELS=%s: expected best, scalar, sse2, ssse3, sse4.1, avx2 or neon\n",
                    kenv);
            return 2;
        }
        printf("FM_KERNELS=%s: the SIMD run uses kernels up to %s\n", kenv, fm_kernels_name(max_kernels));
    }

    const char *names[3] = {"float reference", "scalar fixed", "SIMD fixed"};
    double *wall = malloc(sizeof(double) * (size_t)c.n), *cpu_t = malloc(sizeof(double) * (size_t)c.n);
    float *lm[3];
    for (int k = 0; k < 3; k++)
        lm[k] = calloc((size_t)c.n * 2 * FM_MAX_LANDMARKS, sizeof(float));
    int ok[3] = {0, 0, 0};
    for (int k = 0; k < 3; k++) {
        if (only >= 0 && k != only)
            continue;
        fm_tracker_config cfg;
        bench_config(&cfg, L, lost_spread, smooth);
        cfg.float_reference = k == 0;
        cfg.force_scalar = k == 1 || force;
        cfg.max_kernels = max_kernels;
        fm_tracker_size(model, &cfg, &need);
        void *tm = malloc(need);
        fm_tracker *t;
        if ((st = fm_tracker_init(tm, need, model, &cfg, FM_VERSION_NUMBER, &t)) != FM_OK) {
            fprintf(stderr, "fmbench: tracker: %s\n", fm_strerror(st));
            return 1;
        }
        if (k == (only >= 0 ? only : 0))
            printf("tracker state: %zu bytes (L = %d)\n", need, cfg.n_init);
        fm_image im0 = as_fm(&c.frames[0]);
        st = pts ? fm_tracker_start_landmarks(t, &im0, start_xy, info.n_landmarks)
                 : fm_tracker_start_box(t, &im0, box[0], box[1], box[2], box[3]);
        if (st != FM_OK && st != FM_E_LOST) {
            fprintf(stderr, "fmbench: start: %s\n", fm_strerror(st));
            return 1;
        }
        int lost = 0, have_last = 0;
        static fm_result r;
        static float last_xy[2 * FM_MAX_LANDMARKS];
        unsigned long a0 = g_allocs;
        for (int i = 0; i < c.n; i++) {
            fm_image im = as_fm(&c.frames[i]);
            struct timespec w0, w1, c0, c1;
            clock_gettime(CLOCK_MONOTONIC, &w0);
            clock_gettime(CLOCK_THREAD_CPUTIME_ID, &c0);
            st = fm_track(t, &im, &r);
            clock_gettime(CLOCK_THREAD_CPUTIME_ID, &c1);
            clock_gettime(CLOCK_MONOTONIC, &w1);
            wall[i] = ms_of(&w0, &w1);
            cpu_t[i] = ms_of(&c0, &c1);
            if (st == FM_OK) {
                ok[k]++;
                memcpy(lm[k] + (size_t)i * 2 * FM_MAX_LANDMARKS, r.landmarks, sizeof r.landmarks);
                memcpy(last_xy, r.landmarks, sizeof(float) * 2 * (size_t)info.n_landmarks);
                have_last = 1;
            } else {
                lost++;
                for (int j = 0; j < 2 * FM_MAX_LANDMARKS; j++)
                    lm[k][(size_t)i * 2 * FM_MAX_LANDMARKS + (size_t)j] = NAN;
                /* restart from the last tracked landmarks, as fmtrack does
                 * (else as at the first frame); the restart is not timed */
                if (have_last)
                    fm_tracker_start_landmarks(t, &im, last_xy, info.n_landmarks);
                else if (pts)
                    fm_tracker_start_landmarks(t, &im, start_xy, info.n_landmarks);
                else
                    fm_tracker_start_box(t, &im, box[0], box[1], box[2], box[3]);
            }
        }
        unsigned long allocs = g_allocs - a0;
        qsort(wall, (size_t)c.n, sizeof *wall, cmp_d);
        qsort(cpu_t, (size_t)c.n, sizeof *cpu_t, cmp_d);
        int p99 = (c.n * 99) / 100;
        p99 = p99 >= c.n ? c.n - 1 : p99;
        char allocs_s[32];
        if (FMB_COUNTING)
            snprintf(allocs_s, sizeof allocs_s, "%lu", allocs);
        else
            snprintf(allocs_s, sizeof allocs_s, "n/a (ASan)");
        printf("%-16s wall median %.3f ms p99 %.3f ms | cpu median %.3f ms p99 %.3f ms | "
               "tracked %d/%d, lost %d | allocations while tracking: %s | kernels: %s\n",
               names[k], wall[c.n / 2], wall[p99], cpu_t[c.n / 2], cpu_t[p99], ok[k], c.n, lost,
               allocs_s, fm_tracker_kernels(t));
        free(tm);
    }
    /* Fixed point against the float reference on the same frames from the
     * same state: each frame, both start from the float path's previous
     * motion (no start passes) and track it; the landmarks are compared. (The
     * independent runs above drift apart: tracking feeds back its own
     * result, so they are not the same input after the first difference.) */
    if (only < 0) {
        fm_tracker_config cf, cx;
        bench_config(&cf, L, lost_spread, smooth);
        cf.start_passes = 0;
        cx = cf;
        cf.float_reference = 1;
        cx.force_scalar = force;
        cx.max_kernels = max_kernels;
        size_t nf, nx;
        fm_tracker_size(model, &cf, &nf);
        fm_tracker_size(model, &cx, &nx);
        void *mf = malloc(nf), *mx = malloc(nx);
        fm_tracker *tf, *tx;
        fm_tracker_init(mf, nf, model, &cf, FM_VERSION_NUMBER, &tf);
        fm_tracker_init(mx, nx, model, &cx, FM_VERSION_NUMBER, &tx);
        fm_image im0 = as_fm(&c.frames[0]);
        if (pts)
            fm_tracker_start_landmarks(tf, &im0, start_xy, info.n_landmarks);
        else
            fm_tracker_start_box(tf, &im0, box[0], box[1], box[2], box[3]);
        static fm_result rf, rx;
        double worst = 0, sum = 0;
        long cnt = 0;
        int used = 0, within = 0;
        for (int i = 0; i < c.n; i++) {
            fm_image im = as_fm(&c.frames[i]);
            if (i > 0 && rf.state == FM_STATE_TRACKED) {
                fm_tracker_start_motion(tf, &im, &rf.motion);
                fm_tracker_start_motion(tx, &im, &rf.motion);
            } else {
                fm_motion m0;
                fm_track(tf, &im, &rf);
                if (rf.state != FM_STATE_TRACKED)
                    continue;
                m0 = rf.motion;
                fm_tracker_start_motion(tf, &im, &m0);
                fm_tracker_start_motion(tx, &im, &m0);
            }
            fm_status s1 = fm_track(tf, &im, &rf), s2 = fm_track(tx, &im, &rx);
            if (s1 != FM_OK || s2 != FM_OK)
                continue;
            used++;
            double fw = 0;
            for (int j = 0; j < 2 * info.n_landmarks; j++) {
                double d = fabs((double)rx.landmarks[j] - rf.landmarks[j]);
                fw = d > fw ? d : fw;
                sum += d;
                cnt++;
            }
            worst = fw > worst ? fw : worst;
            within += fw <= 0.1;
        }
        printf("SIMD fixed vs float reference, same frames from the same state: mean %.4f px, "
               "max %.4f px; %d of %d frames within 0.1 px\n",
               cnt ? sum / (double)cnt : 0.0, worst, within, used);
        free(mf);
        free(mx);
    }
    for (int k = 0; k < 3; k++)
        free(lm[k]);
    free(wall);
    free(cpu_t);
    for (int i = 0; i < c.n; i++)
        fmio_image_free(&c.frames[i]);
    free(c.frames);
    free(start_xy);
    free(model_mem);
    return 0;
}
