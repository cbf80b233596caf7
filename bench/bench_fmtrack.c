/* bench_fmtrack: fmtrack's per-frame work without rendering: decode one
 * 640x480 MJPEG frame to gray (libjpeg via tools/io), track it (fm_track),
 * write its CSV row (tools/io motion CSV writer, to /dev/null). Target: at
 * most 2 ms per frame.
 *
 * The model and the video come from the project's own chain, run here in
 * child processes (the procedural head, fmsynth setup/video at 640x480,
 * fmtrain with the paper's default parameters), in $FM_TMP (or /tmp); set
 * FMTRACK_BENCH_MODEL=model.bin and FMTRACK_BENCH_Y4M=video.y4m (640x480,
 * FMTRACK_BENCH_PTS=first.pts) to measure your own instead. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

#include "face/face.h"
#include "face/procedural.h"
#include "fm.h"
#include "io/image.h"
#include "io/machine.h"
#include "io/motion_csv.h"
#include "io/pts.h"
#include "io/video.h"

/* fmtrack's own per-frame code (a tool, not a library: compiled in here). */
#include "fmtrack/arkit.c"
#include "fmtrack/osc.c"
#include "fmtrack/output.c"
#include "fmtrack/track.c"

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static double cpu_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int sh(const char *cmd)
{
    fprintf(stderr, "bench_fmtrack: %s\n", cmd);
    return system(cmd);
}

static int cmp_d(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

int main(void)
{
    const char *build = getenv("FM_BUILD") ? getenv("FM_BUILD") : "build";
    const char *tmp = getenv("FM_TMP") ? getenv("FM_TMP") : "/tmp";
    char dir[1024], model[1200], y4m[1200], gt[1200], pts[1200], cmd[8192], err[512];
    snprintf(dir, sizeof dir, "%s/bench_fmtrack", tmp);
    mkdir(tmp, 0777);
    mkdir(dir, 0777);
    const char *um = getenv("FMTRACK_BENCH_MODEL"), *uv = getenv("FMTRACK_BENCH_Y4M"),
               *up = getenv("FMTRACK_BENCH_PTS");
    if (um && uv && up) {
        snprintf(model, sizeof model, "%s", um);
        snprintf(y4m, sizeof y4m, "%s", uv);
        snprintf(pts, sizeof pts, "%s", up);
    } else {
        snprintf(model, sizeof model, "%s/model.bin", dir);
        snprintf(y4m, sizeof y4m, "%s/video.y4m", dir);
        snprintf(gt, sizeof gt, "%s/gt.csv", dir);
        snprintf(pts, sizeof pts, "%s/first.pts", dir);
        struct stat sb;
        if (stat(model, &sb) != 0) {
            fmf_face head;
            char fp[1200];
            snprintf(fp, sizeof fp, "%s/face.fmf", dir);
            fmf_face_init(&head);
            if (fmf_face_synth(&head, 1, err, sizeof err) ||
                fmf_face_write(&head, fp, err, sizeof err)) {
                fprintf(stderr, "bench_fmtrack: procedural head: %s\n", err);
                return 1;
            }
            fmf_face_free(&head);
            snprintf(cmd, sizeof cmd,
                     "%s/bin/fmsynth setup --model %s/face.fmf --out %s/setup --identity zero "
                     ">/dev/null && "
                     "%s/bin/fmtrain -q %s/setup %s",
                     build, dir, dir, build, dir, model);
            if (sh(cmd) != 0) {
                fprintf(stderr, "bench_fmtrack: building the model failed\n");
                return 1;
            }
        }
        snprintf(cmd, sizeof cmd,
                 "%s/bin/fmsynth video --model %s/face.fmf --out %s --gt %s --frames 120 "
                 "--seed 5 --color --identity zero >/dev/null",
                 build, dir, y4m, gt);
        if (sh(cmd) != 0)
            return 1;
        /* first.pts from the ground truth's row 0 */
        fmio_csv_table t;
        if (fmio_csv_read(gt, &t, err, sizeof err)) {
            fprintf(stderr, "bench_fmtrack: %s\n", err);
            return 1;
        }
        float xy[2 * FM_MAX_LANDMARKS];
        int n = 0;
        for (; n < FM_MAX_LANDMARKS; n++) {
            char a[16], b[16];
            snprintf(a, sizeof a, "x%d", n);
            snprintf(b, sizeof b, "y%d", n);
            if (fmio_csv_col(&t, a) < 0)
                break;
            xy[2 * n] = (float)fmio_csv_get(&t, 0, fmio_csv_col(&t, a));
            xy[2 * n + 1] = (float)fmio_csv_get(&t, 0, fmio_csv_col(&t, b));
        }
        fmio_csv_table_free(&t);
        if (fmio_pts_write(pts, xy, n, err, sizeof err)) {
            fprintf(stderr, "bench_fmtrack: %s\n", err);
            return 1;
        }
    }

    /* The video as colour JPEG frames in memory (MJPEG as a webcam sends it,
     * quality 90), decoded to gray as fmtrack does. */
    fmio_source *src;
    fmio_source_opts so = {FMIO_RGB, 0, 0, 0, 0};
    if (fmio_source_open(y4m, &so, &src, err, sizeof err)) {
        fprintf(stderr, "bench_fmtrack: %s\n", err);
        return 1;
    }
    int nf = 0, cap = 256;
    uint8_t **jpg = calloc((size_t)cap, sizeof *jpg);
    size_t *jlen = calloc((size_t)cap, sizeof *jlen);
    int w = 0, h = 0;
    for (;;) {
        fmio_frame fr;
        if (fmio_source_next(src, &fr, err, sizeof err) || fr.eof || nf >= cap)
            break;
        w = fr.image.width;
        h = fr.image.height;
        if (fmio_jpeg_encode(&fr.image, 90, &jpg[nf], &jlen[nf], err, sizeof err))
            break;
        nf++;
    }
    fmio_source_close(src);

    /* The model, tracker and CSV output exactly as fmtrack makes them. */
    static fmtk_tracker trk;
    static fmtk_outputs out;
    if (fmtk_open(&trk, model, NULL, err, sizeof err)) {
        fprintf(stderr, "bench_fmtrack: %s\n", err);
        return 1;
    }
    fm_model_info info = trk.info;
    float *xy = NULL;
    int npts = 0;
    if (fmio_pts_read(pts, info.n_landmarks, &xy, &npts, err, sizeof err)) {
        fprintf(stderr, "bench_fmtrack: %s\n", err);
        return 1;
    }
    memcpy(trk.init_pts, xy, sizeof(float) * 2 * (size_t)npts);
    trk.have_init_pts = 1;
    free(xy);
    fmtk_output_opts oo = {"/dev/null", NULL, NULL, 1, 0};
    if (fmtk_outputs_open(&out, &oo, info.n_expr, fmtk_expr_names(&trk), info.n_landmarks, err,
                          sizeof err)) {
        fprintf(stderr, "bench_fmtrack: %s\n", err);
        return 1;
    }

    fmio_image gray;
    memset(&gray, 0, sizeof gray);
    fm_result res;
    int reps = 3, n_t = 0, n_tracked = 0;
    double *tt = calloc((size_t)(nf * reps), sizeof *tt);
    double td = 0, tk = 0, tc = 0, tcpu = 0;
    for (int r = 0; r < reps; r++) {
        fm_reset(trk.tracker);
        trk.started = trk.ever_started = trk.have_last = 0;
        for (int i = 0; i < nf; i++) {
            double c0 = cpu_s();
            double t0 = now_s();
            if (fmio_jpeg_decode(jpg[i], jlen[i], FMIO_GRAY, "bench", &gray, err, sizeof err))
                return 1;
            fm_image im;
            fmio_image_as_fm(&gray, &im);
            double t1 = now_s();
            int was_started = trk.started;
            int ok = fmtk_frame(&trk, &im, &res);
            double t2 = now_s();
            if (fmtk_outputs_frame(&out, i, i / 30.0, &res, err, sizeof err))
                return 1;
            double t3 = now_s();
            double c1 = cpu_s();
            if (!was_started)
                continue; /* a (re)start is not the per-frame work */
            n_tracked += ok;
            tt[n_t++] = t3 - t0;
            td += t1 - t0;
            tk += t2 - t1;
            tc += t3 - t2;
            tcpu += c1 - c0;
        }
    }
    fmtk_outputs_close(&out, err, sizeof err);
    qsort(tt, (size_t)n_t, sizeof *tt, cmp_d);
    double mean = (td + tk + tc) / n_t;
    char cpu[256];
    fmio_cpu_model(cpu, sizeof cpu);
    printf("bench_fmtrack: machine: %s\n", cpu);
    printf("bench_fmtrack: model %s: %d expr, %d landmarks, T=%d K=%d P=%d F=%d, kernels %s\n",
           model, info.n_expr, info.n_landmarks, info.n_stages, info.n_ferns, info.n_points,
           info.fern_depth, fm_tracker_kernels(trk.tracker));
    printf("bench_fmtrack: %d frames %dx%d MJPEG (quality 90, %.0f KB each), %d tracked\n", n_t, w, h,
           (double)jlen[0] / 1024, n_tracked);
    printf("bench_fmtrack: per frame: decode %.3f ms + track %.3f ms + CSV %.3f ms = %.3f ms "
           "(median %.3f, p95 %.3f) target <= 2 ms: %s\n",
           1e3 * td / n_t, 1e3 * tk / n_t, 1e3 * tc / n_t, 1e3 * mean, 1e3 * tt[n_t / 2],
           1e3 * tt[n_t * 95 / 100], mean <= 2e-3 ? "met" : "NOT met");
    double load[3] = {0, 0, 0};
    FILE *la = fopen("/proc/loadavg", "r");
    if (la) {
        if (fscanf(la, "%lf %lf %lf", &load[0], &load[1], &load[2]) != 3)
            load[0] = 0;
        fclose(la);
    }
    printf("bench_fmtrack: per frame CPU time (this thread) %.3f ms; median wall %.3f ms: %s "
           "(load average %.2f: wall means suffer on a shared machine)\n",
           1e3 * tcpu / n_t, 1e3 * tt[n_t / 2], tt[n_t / 2] <= 2e-3 ? "met" : "NOT met", load[0]);
    return 0;
}
