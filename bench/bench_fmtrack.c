/* bench_fmtrack: fmtrack's per-frame work without rendering: decode one
 * 640x480 MJPEG frame to gray (libjpeg-turbo via tools/io), track it
 * (fm_track), write its CSV row (tools/io motion CSV writer, to a file in
 * $FM_TMP). Two ways, interleaved frame by frame on one video:
 *   full: every frame decoded whole (fmtrack --no-crop);
 *   crop: what fmtrack does by default: only the box the tracker will read
 *         (fmtk_next_crop: the last call's fm_tracker_footprint plus a
 *         margin) is decoded (fmio_jpeg_decode_crop); a frame whose reads
 *         leave it is tracked again on its whole decode (fmtk_frame_crop).
 * Prints per mode the median wall time per frame (decode + track + CSV),
 * the mean of each part and the CPU time, checks that both CSVs are equal
 * byte for byte, and prints the machine and its load. With valgrind on the
 * PATH it then runs itself twice under callgrind (one mode each, one pass
 * over the video) and prints the instructions per frame counted inside
 * the per-frame function only (BENCH_FMTRACK_CALLGRIND=0 skips that).
 * Targets: <= 0.5 ms per frame (issue 18), <= 2 ms (issue 6).
 *
 * The model and the video come from the project's own chain, run here in
 * child processes (the procedural head, fmsynth setup/video at 640x480,
 * fmtrain with the paper's default parameters), in $FM_TMP (or /tmp); the
 * video is fmsynth's (seed 5, colour, 120 frames) encoded at JPEG quality
 * 90 in memory, as a webcam sends MJPEG. Set FMTRACK_BENCH_MODEL=model.bin
 * and FMTRACK_BENCH_Y4M=video.y4m (640x480, FMTRACK_BENCH_PTS=first.pts) to
 * measure your own instead. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "face/face.h"
#include "face/procedural.h"
#include "fm.h"
#include "io/file.h"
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

/* One way of decoding (full or crop) with its own tracker and CSV. */
typedef struct {
    const char *name;
    int crop;
    fmtk_tracker trk;
    fmtk_outputs out;
    char csv[1200];
    fmio_image gray;
    fm_result res_hold;
    int have_crop, box[4];
    double *tt, td, tk, tc, tcpu, area;
    int n_t, n_tracked;
} mode;

static double load_avg(void)
{
    double l = 0;
    FILE *f = fopen("/proc/loadavg", "r");
    if (f) {
        if (fscanf(f, "%lf", &l) != 1)
            l = 0;
        fclose(f);
    }
    return l;
}

static fm_status mode_open(mode *q, const fm_tracker_config *cfg, const char *model,
                           const char *pts, int nf, char *err, size_t err_size)
{
    fm_status st = fmtk_open(&q->trk, model, cfg, err, err_size);
    if (st)
        return st;
    float *xy = NULL;
    int npts = 0;
    if ((st = fmio_pts_read(pts, q->trk.info.n_landmarks, &xy, &npts, err, err_size)))
        return st;
    memcpy(q->trk.init_pts, xy, sizeof(float) * 2 * (size_t)npts);
    q->trk.have_init_pts = 1;
    free(xy);
    fmtk_output_opts oo = {q->csv, NULL, NULL, 1, 0};
    if ((st = fmtk_outputs_open(&q->out, &oo, q->trk.info.n_expr, fmtk_expr_names(&q->trk),
                                q->trk.info.n_landmarks, err, err_size)))
        return st;
    q->tt = calloc((size_t)nf * 3, sizeof *q->tt);
    return q->tt ? FM_OK : FM_E_NOMEM;
}

/* The work of one tracked frame (a function of its own, so that callgrind
 * counts it alone: --toggle-collect): decode, track, CSV, as fmtrack's loop
 * does them. Returns 1 tracked, 0 lost, -1 error. */
static inline __attribute__((always_inline)) int frame_body(mode *q, const uint8_t *jpg,
                                                             size_t len, int i, double t[4],
                                                             char *err, size_t err_size)
{
    t[0] = now_s();
    int valid[4];
    if (fmio_jpeg_decode_crop(jpg, len, q->have_crop ? q->box : NULL, "bench", &q->gray, valid, err,
                              err_size))
        return -1;
    fm_image im;
    fmio_image_as_fm(&q->gray, &im);
    t[1] = now_s();
    const int whole = valid[0] == 0 && valid[1] == 0 && valid[2] == im.width - 1 &&
                      valid[3] == im.height - 1;
    int ok = whole ? -1 : fmtk_frame_crop(&q->trk, &im, valid, &q->res_hold);
    if (ok < 0) {
        if (!whole) { /* the reads left the box: the whole frame, as fmio_source_refill */
            if (fmio_jpeg_decode_crop(jpg, len, NULL, "bench", &q->gray, valid, err, err_size))
                return -1;
            fmio_image_as_fm(&q->gray, &im);
        }
        ok = fmtk_frame(&q->trk, &im, &q->res_hold);
    }
    q->area += (double)(valid[2] - valid[0] + 1) * (valid[3] - valid[1] + 1) /
               ((double)im.width * im.height);
    t[2] = now_s();
    if (fmtk_outputs_frame(&q->out, i, i / 30.0, &q->res_hold, err, err_size))
        return -1;
    if (q->crop)
        q->have_crop = fmtk_next_crop(&q->trk, im.width, im.height, q->box);
    t[3] = now_s();
    return ok;
}

__attribute__((noinline)) static int bench_frame_work(mode *q, const uint8_t *jpg, size_t len,
                                                      int i, double t[4], char *err,
                                                      size_t err_size)
{
    return frame_body(q, jpg, len, i, t, err, err_size);
}

/* A frame where the tracker (re)starts: the same work, not counted. */
__attribute__((noinline)) static int bench_frame_start(mode *q, const uint8_t *jpg, size_t len,
                                                       int i, double t[4], char *err,
                                                       size_t err_size)
{
    return frame_body(q, jpg, len, i, t, err, err_size);
}

static int mode_frame(mode *q, const uint8_t *jpg, size_t len, int i, char *err, size_t err_size)
{
    double t[4], c0 = cpu_s();
    const int was_started = q->trk.started;
    int ok = was_started ? bench_frame_work(q, jpg, len, i, t, err, err_size)
                         : bench_frame_start(q, jpg, len, i, t, err, err_size);
    if (ok < 0)
        return -1;
    if (!was_started)
        return 0; /* a (re)start is not the per-frame work */
    q->tcpu += cpu_s() - c0;
    q->n_tracked += ok;
    q->tt[q->n_t++] = t[3] - t[0];
    q->td += t[1] - t[0];
    q->tk += t[2] - t[1];
    q->tc += t[3] - t[2];
    return 0;
}

static int files_equal(const char *a, const char *b)
{
    uint8_t *da = NULL, *db = NULL;
    size_t la = 0, lb = 0;
    char e[512];
    const int ok = fmio_read_file(a, (size_t)1 << 30, &da, &la, e, sizeof e) == FM_OK &&
                   fmio_read_file(b, (size_t)1 << 30, &db, &lb, e, sizeof e) == FM_OK &&
                   la == lb && memcmp(da, db, la) == 0;
    free(da);
    free(db);
    return ok;
}

/* Under callgrind, each mode once: the instructions inside bench_frame_work
 * (decode + track + CSV of the tracked frames), per frame. */
static void callgrind_rows(const char *dir)
{
    const char *cg = getenv("BENCH_FMTRACK_CALLGRIND");
    if ((cg && strcmp(cg, "0") == 0) || system("valgrind --version >/dev/null 2>&1") != 0) {
        printf("bench_fmtrack: callgrind: skipped (%s)\n",
               cg ? "BENCH_FMTRACK_CALLGRIND=0" : "no valgrind on the PATH");
        return;
    }
    char self[1024];
    ssize_t n = readlink("/proc/self/exe", self, sizeof self - 1);
    if (n <= 0)
        return;
    self[n] = 0;
    double ir[2] = {0, 0};
    for (int k = 0; k < 2; k++) {
        const char *name = k ? "crop" : "full";
        char cmd[4096], out[1200], line[512];
        snprintf(out, sizeof out, "%s/callgrind.%s.out", dir, name);
        snprintf(cmd, sizeof cmd,
                 "BENCH_FMTRACK_ONLY=%s valgrind --tool=callgrind --callgrind-out-file=%s "
                 "--collect-atstart=no '--toggle-collect=bench_frame_work*' %s 2>/dev/null",
                 name, out, self);
        FILE *p = popen(cmd, "r");
        int frames = 0;
        while (p && fgets(line, sizeof line, p))
            sscanf(line, "frames %d", &frames);
        if (p)
            pclose(p);
        FILE *f = fopen(out, "r");
        double total = 0;
        while (f && fgets(line, sizeof line, f))
            if (sscanf(line, "totals: %lf", &total) == 1 || sscanf(line, "summary: %lf", &total) == 1)
                break;
        if (f)
            fclose(f);
        ir[k] = frames > 0 ? total / frames : 0;
    }
    printf("bench_fmtrack: callgrind: instructions per frame (decode + track + CSV): full %.2f M, "
           "crop %.2f M (%.0f %% of full)\n",
           ir[0] / 1e6, ir[1] / 1e6, ir[0] > 0 ? 100.0 * ir[1] / ir[0] : 0.0);
}

/* A YUYV camera (no camera here: the frames as a raw YUYV file, Y = the
 * gray decode, neutral chroma, read by the "yuyv:" source through the V4L2
 * source's own conversion): per frame, the Y bytes copied to a gray image
 * then tracked, against the buffer tracked in place (opts.luma_in_place,
 * pixel step 2); interleaved; the results must be equal. */
static int yuyv_rows(const char *dir, uint8_t **jpg, const size_t *jlen, int nf, const char *model,
                     const char *pts, char *err, size_t err_size)
{
    static fmtk_tracker trk[2];
    fmio_source *s[2] = {NULL, NULL};
    double *tt[2];
    int n_t[2] = {0, 0}, w = 0, h = 0, differ = 0;
    char path[1200], spec[1300];
    snprintf(path, sizeof path, "%s/video.yuyv", dir);
    FILE *f = fopen(path, "wb");
    fmio_image gray;
    memset(&gray, 0, sizeof gray);
    for (int i = 0; f && i < nf; i++) {
        if (fmio_jpeg_decode(jpg[i], jlen[i], FMIO_GRAY, "bench", &gray, err, err_size))
            return 1;
        w = gray.width;
        h = gray.height;
        for (size_t p = 0; p < (size_t)w * h; p++) {
            fputc(gray.data[p], f);
            fputc(128, f);
        }
    }
    fmio_image_free(&gray);
    if (!f || fclose(f) != 0)
        return 1;
    snprintf(spec, sizeof spec, "yuyv:%dx%d:%s", w, h, path);
    for (int k = 0; k < 2; k++) {
        float *xy = NULL;
        int npts = 0;
        fmio_source_opts so = {FMIO_GRAY, 0, 0, 0, 0, k};
        if (fmtk_open(&trk[k], model, NULL, err, err_size) ||
            fmio_pts_read(pts, trk[k].info.n_landmarks, &xy, &npts, err, err_size) ||
            fmio_source_open(spec, &so, &s[k], err, err_size))
            return 1;
        memcpy(trk[k].init_pts, xy, sizeof(float) * 2 * (size_t)npts);
        trk[k].have_init_pts = 1;
        free(xy);
        if (!(tt[k] = calloc((size_t)nf, sizeof *tt[k])))
            return 1;
    }
    for (int i = 0; i < nf; i++) {
        fm_result res[2];
        for (int k = 0; k < 2; k++) {
            const int was_started = trk[k].started;
            fmio_frame fr;
            double t0 = now_s();
            if (fmio_source_next(s[k], &fr, err, err_size) || fr.eof)
                return 1;
            fmtk_frame(&trk[k], &fr.luma, &res[k]);
            double t1 = now_s();
            if (was_started)
                tt[k][n_t[k]++] = t1 - t0;
            if (k == 1 && fr.luma.pixel_step != 2) {
                snprintf(err, err_size, "the in-place frame has pixel step %d", fr.luma.pixel_step);
                return 1;
            }
        }
        differ |= memcmp(&res[0].raw_motion, &res[1].raw_motion, sizeof res[0].raw_motion) != 0;
    }
    for (int k = 0; k < 2; k++)
        qsort(tt[k], (size_t)n_t[k], sizeof *tt[k], cmp_d);
    printf("bench_fmtrack: yuyv %dx%d (no camera: a raw YUYV file, read + converted as a camera's "
           "buffer; both read 0.6 MB a frame): Y copied + track median %.3f ms, tracked in place "
           "(pixel step 2) %.3f ms; "
           "results %s\n",
           w, h, 1e3 * tt[0][n_t[0] / 2], 1e3 * tt[1][n_t[1] / 2],
           differ ? "DIFFERENT" : "identical");
    for (int k = 0; k < 2; k++) {
        fmtk_close(&trk[k]);
        fmio_source_close(s[k]);
        free(tt[k]);
    }
    remove(path);
    return differ;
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
        /* the callgrind children reuse the parent's video */
        if (!(getenv("BENCH_FMTRACK_ONLY") && stat(pts, &sb) == 0) && sh(cmd) != 0)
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
    fmio_source_opts so = {FMIO_RGB, 0, 0, 0, 0, 0};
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
    /* the same frames as a file, for fmtrack by hand (fmtrack --no-crop) */
    char mj[1200];
    snprintf(mj, sizeof mj, "%s/video.mjpeg", dir);
    FILE *mf = getenv("BENCH_FMTRACK_ONLY") ? NULL : fopen(mj, "wb");
    for (int i = 0; mf && i < nf; i++)
        fwrite(jpg[i], 1, jlen[i], mf);
    if (mf)
        fclose(mf);

    const char *only = getenv("BENCH_FMTRACK_ONLY"); /* "full" or "crop": a callgrind child */
    static mode m[2];
    m[0].name = "full";
    m[1].name = "crop";
    for (int k = 0; k < 2; k++) {
        fm_tracker_config cfg;
        fm_tracker_config_default(&cfg);
        cfg.footprint = k == 1; /* as fmtrack: only the cropping tracker keeps it */
        m[k].crop = k == 1;
        char csv[1200];
        snprintf(csv, sizeof csv, "%s/%s.csv", dir, m[k].name);
        snprintf(m[k].csv, sizeof m[k].csv, "%s", csv);
        if (mode_open(&m[k], &cfg, model, pts, nf, err, sizeof err)) {
            fprintf(stderr, "bench_fmtrack: %s\n", err);
            return 1;
        }
    }
    const int reps = only ? 1 : 3;
    for (int r = 0; r < reps; r++) {
        for (int k = 0; k < 2; k++) {
            fm_reset(m[k].trk.tracker);
            m[k].trk.started = m[k].trk.ever_started = m[k].trk.have_last = 0;
            m[k].have_crop = 0;
        }
        for (int i = 0; i < nf; i++)
            for (int k = 0; k < 2; k++) {
                if (only && strcmp(only, m[k].name) != 0)
                    continue;
                if (mode_frame(&m[k], jpg[i], jlen[i], i, err, sizeof err)) {
                    fprintf(stderr, "bench_fmtrack: %s: frame %d: %s\n", m[k].name, i, err);
                    return 1;
                }
            }
    }
    for (int k = 0; k < 2; k++)
        if (fmtk_outputs_close(&m[k].out, err, sizeof err)) {
            fprintf(stderr, "bench_fmtrack: %s\n", err);
            return 1;
        }
    if (only) { /* the callgrind child: the parent reads this line */
        int k = strcmp(only, "crop") == 0;
        printf("frames %d\n", m[k].n_t);
        if (k)
            printf("decoded again whole %ld, mean decoded area %.1f %%\n", m[k].trk.n_refills,
                   100.0 * m[k].area / m[k].n_t);
        return 0;
    }
    fm_model_info info = m[0].trk.info;
    char cpu[256];
    fmio_cpu_model(cpu, sizeof cpu);
    printf("bench_fmtrack: machine: %s, %ld logical CPUs, load average %.2f\n", cpu,
           sysconf(_SC_NPROCESSORS_ONLN), load_avg());
    printf("bench_fmtrack: model %s: %d expr, %d landmarks, T=%d K=%d P=%d F=%d, kernels %s\n",
           model, info.n_expr, info.n_landmarks, info.n_stages, info.n_ferns, info.n_points,
           info.fern_depth, fm_tracker_kernels(m[0].trk.tracker));
    printf("bench_fmtrack: video: fmsynth, %d frames %dx%d MJPEG (quality 90, %.0f KB each), "
           "%d passes; (re)start frames not timed\n",
           nf, w, h, (double)jlen[0] / 1024, reps);
    for (int k = 0; k < 2; k++) {
        mode *q = &m[k];
        qsort(q->tt, (size_t)q->n_t, sizeof *q->tt, cmp_d);
        double mean = (q->td + q->tk + q->tc) / q->n_t, med = q->tt[q->n_t / 2];
        printf("bench_fmtrack: %s: per frame median %.3f ms (p95 %.3f); mean decode %.3f + track "
               "%.3f + CSV %.3f = %.3f ms; CPU %.3f ms; %d tracked of %d",
               q->name, 1e3 * med, 1e3 * q->tt[q->n_t * 95 / 100], 1e3 * q->td / q->n_t,
               1e3 * q->tk / q->n_t, 1e3 * q->tc / q->n_t, 1e3 * mean, 1e3 * q->tcpu / q->n_t,
               q->n_tracked, q->n_t);
        if (q->crop)
            printf("; %ld cropped, %ld decoded again whole, mean decoded area %.1f %%",
                   q->trk.n_cropped, q->trk.n_refills, 100.0 * q->area / q->n_t);
        printf("\n");
    }
    const double med_crop = m[1].tt[m[1].n_t / 2];
    int same = files_equal(m[0].csv, m[1].csv);
    printf("bench_fmtrack: crop: MJPEG %dx%d decode + track + CSV median %.3f ms (full %.3f ms): "
           "target <= 0.5 ms: %s; <= 2 ms: %s\n",
           w, h, 1e3 * med_crop, 1e3 * m[0].tt[m[0].n_t / 2], med_crop <= 0.5e-3 ? "met" : "NOT met",
           med_crop <= 2e-3 ? "met" : "NOT met");
    printf("bench_fmtrack: CSV of crop and full: %s\n",
           same ? "identical byte for byte" : "DIFFERENT");
    if (!same)
        return 1;
    if (yuyv_rows(dir, jpg, jlen, nf, model, pts, err, sizeof err)) {
        fprintf(stderr, "bench_fmtrack: yuyv: %s\n", err);
        return 1;
    }
    callgrind_rows(dir);
    for (int k = 0; k < 2; k++)
        fmtk_close(&m[k].trk);
    return 0;
}
