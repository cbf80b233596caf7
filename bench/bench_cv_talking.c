/*
 * bench_cv_talking - the cross-validated Talking Face benchmark (issue 12):
 * the headline accuracy figure of libfm on a real face.
 *
 * Frames 0..499 of the FGNet Talking Face video are cut into five folds of
 * 100 consecutive frames. Fold f is tracked from its first frame's
 * landmarks after training on a setup of 60 frames spread evenly over the
 * other 400, keeping a margin of 10 frames from the fold (so no setup frame
 * is within 10 frames of a tracked one). The face model is the ICT FaceKit
 * with the Talking Face barycentric landmark map and the jaw flagged as
 * silhouette (0-14), exactly as a user following the README would set it up.
 * Every default is to be chosen on the mean over the folds and seeds this
 * prints, never on one fold.
 *
 * Scored on every frame (frames reported lost included, with the landmarks
 * they returned; after a lost frame the benchmark restarts on the truth and
 * counts it): mean RMSE over all 68 points, the core 50 (15-67 without 31,
 * 36, 66) and the jaw (0-14); the jaw by head-yaw bin (|yaw| < 2, 2-5, > 5
 * deg; the yaw is the setup fit's pose of the frame's true landmarks, the
 * same for every run); the share of frames under 3 px (all 68); jitter on
 * still frames (the true landmarks move < 0.25 px/frame before and after:
 * mean second difference, as fmeval) against the truth's own; and the error
 * on the moving frames. After the mean, each jaw point's signed bias
 * (tracked - true, x and y) as a least-squares line against the fitted yaw:
 * the continuous relation the few frames beyond 5 deg cannot show in a bin.
 *
 * Environment:
 *   FM_DATA        data folder (default ../shared/data); absent: "skipped"
 *   CV_TF, CV_ICT  the talking-face and ict-facekit-lite folders, when they
 *                  are not FM_DATA/talking-face and FM_DATA/ict-facekit-lite
 *   FM_BUILD       build folder with bin/fmface, bin/fmtrain (default build)
 *   FM_TMP         work folder (default /tmp); results in $FM_TMP/cv_talking/TAG
 *   CV_TAG         name of this configuration (default "default")
 *   CV_SEEDS       fmtrain seeds, comma separated (default 1,2,3)
 *   CV_FOLDS       folds to run, comma separated (default 0,1,2,3,4)
 *   CV_TRAIN_OPTS  extra fmtrain options (default none)
 *   CV_FACE_OPTS   fmface import options after the landmark map
 *                  (default "--silhouette 0-14")
 *   CV_REUSE=1     reuse a model.bin already trained under the same TAG
 *   CV_DLIB=PATH   also run this dlib_ert peer binary (peers/dlib_ert.cpp)
 *                  on the same folds (one run per fold: it has no seed)
 *   BENCH_RT_L=N   the tracker's L (default: the library's)
 *   CV_FIXED=1     score the model's fixed landmark points (fm_model_project_fixed
 *                  of each frame's motion) instead of the silhouette contour
 *   CV_SMOOTH=x    the tracker's temporal filter strength
 *                  (fm_tracker_config.smooth; default: the library's; 0: off)
 *   CV_REFINE=px   the tracker's second-pass threshold (cfg.refine_px; 0: off)
 *   CV_R2D=0|1     the model's 2D landmark refinement applied or not (cfg.refine2d)
 *   CV_R2D_SMOOTH=x  the refinement's temporal filter (cfg.refine2d_smooth; 0: off)
 *   CV_VERIFY=0|1  the face verifier decides or only reports (cfg.verify)
 *   CV_LIGHT=name  the tracked frames (not the setup's) under a photometric
 *                  change of light before tracking (light_frame below): side
 *                  (the face's right half darkened to a fifth, a ramp across
 *                  it), top (the lower face darkened to 0.3, from above),
 *                  dim (0.35 x the gray levels), harsh (1.8 x - 40,
 *                  clipped); each adds noise (sigma 2.5 gray levels, a seed
 *                  per frame). Not a physical light: a real face's own
 *                  texture under a change no setup frame shows, the check of
 *                  the lighting issue's relighting on a real face.
 *   CV_LIGHT_DUMP=dir  also write each fold's first changed frame there (PGM)
 *   CV_LIGHT_CLIPS=dir  and every changed frame (LIGHT_FRAME.pgm): unlabelled
 *                  clips under the light, e.g. for fmtrain --room-video
 * Per-frame rows go to $FM_TMP/cv_talking/TAG/frames.tsv, the per-fold and
 * mean rows (libfm over its seeds, and the peer) to summary.tsv beside it.
 */
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "bench_model.h"
#include "fm.h"
#include "io/image.h"
#include "io/machine.h"
#include "io/pts.h"

#define N_FRAMES 500
#define FOLD_LEN 100
#define N_SETUP BENCH_CV_SETUP
#define NL 68
#define MAX_SEEDS 8
#define N_JAW 15

static const char *g_tf, *g_build, *g_data;
static char g_root[1024];
static float *g_gt[N_FRAMES];    /* true landmarks, 136 floats per frame */
static double g_yaw[N_FRAMES];   /* fitted yaw of the true landmarks, degrees */
static fmio_image g_img[N_FRAMES];
static int g_fixed; /* CV_FIXED=1: score fm_model_project_fixed instead of the contour */
static const char *const g_light_names[] = {"none", "side", "top", "dim", "harsh", NULL};
static int g_light; /* CV_LIGHT: index in g_light_names */

static double smooth01(double t)
{
    t = t < 0 ? 0 : t > 1 ? 1 : t;
    return t * t * (3 - 2 * t);
}

static void light_dump(const char *dir, int frame, const fm_image *fi)
{
    char path[1200], err[512];
    snprintf(path, sizeof path, "%s/%s_%05d.pgm", dir, g_light_names[g_light], frame);
    const fmio_image view = {fi->width, fi->height, 1, (uint8_t *)fi->data};
    if (fmio_image_save_pnm(path, &view, err, sizeof err) != FM_OK)
        fprintf(stderr, "bench_cv_talking: writing the changed frames: %s\n", err);
}

/* A standard normal draw from a 64-bit LCG state (Box-Muller). */
static double light_noise(uint64_t *st)
{
    double u[2];
    for (int k = 0; k < 2; k++) {
        *st = *st * 6364136223846793005ULL + 1442695040888963407ULL;
        u[k] = ((double)(*st >> 11) + 0.5) / 9007199254740992.0;
    }
    return sqrt(-2 * log(u[0])) * cos(6.283185307179586 * u[1]);
}

/* Frame `frame` of the fold under CV_LIGHT into dst (the frame's size).
 * The ramps span the fold's first true landmarks (box), so the change
 * stays on the face as it moves a little, as a fixed lamp would. */
static void light_frame(const fmio_image *src, const float *box_gt, int frame, uint8_t *dst)
{
    float x0 = box_gt[0], x1 = box_gt[0], y0 = box_gt[1], y1 = box_gt[1];
    for (int k = 1; k < NL; k++) {
        x0 = fminf(x0, box_gt[2 * k]);
        x1 = fmaxf(x1, box_gt[2 * k]);
        y0 = fminf(y0, box_gt[2 * k + 1]);
        y1 = fmaxf(y1, box_gt[2 * k + 1]);
    }
    uint64_t st = 0x9e3779b97f4a7c15ULL ^ (uint64_t)frame * 0x100000001b3ULL;
    for (int y = 0; y < src->height; y++)
        for (int x = 0; x < src->width; x++) {
            double v = src->data[(size_t)y * src->width + x];
            switch (g_light) {
            case 1: v *= 1 - 0.8 * smooth01((x - x0) / (x1 - x0)); break;
            case 2: v *= 1 - 0.7 * smooth01((y - y0) / (y1 - y0)); break;
            case 3: v *= 0.35; break;
            default: v = 1.8 * v - 40; break;
            }
            v += 2.5 * light_noise(&st);
            dst[(size_t)y * src->width + x] = (uint8_t)(v < 0 ? 0 : v > 255 ? 255 : lrint(v));
        }
}

static int is_core(int k)
{
    return k >= 15 && k != 31 && k != 36 && k != 66;
}

static int sh(const char *cmd)
{
    fprintf(stderr, "bench_cv_talking: %s\n", cmd);
    int r = system(cmd);
    return r;
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

static int parse_list(const char *s, int *out, int max)
{
    int n = 0;
    while (s && *s && n < max) {
        char *end;
        long v = strtol(s, &end, 10);
        if (end == s)
            break;
        out[n++] = (int)v;
        s = *end == ',' ? end + 1 : end;
    }
    return n;
}

/* A setup directory of the given frames with their true landmarks
 * (bench_model.h). */
static int make_setup(const char *dir, const char *face, const int *frames, int n)
{
    const float **labels = malloc((size_t)n * sizeof *labels);
    if (!labels)
        return -1;
    for (int i = 0; i < n; i++)
        labels[i] = g_gt[frames[i]];
    int rc = bench_tf_setup("bench_cv_talking", dir, face, g_tf, frames, n, labels, NL);
    free(labels);
    return rc;
}

/* The fold's setup frames (bench_model.h: the folds are shared with
 * bench_autolabel_talking). */
static int fold_setup(int fold, int *frames) { return bench_cv_fold_setup(fold, frames); }

/* Yaw of every frame from the setup fit of all 500 frames' true landmarks. */
static int reference_yaw(const char *face)
{
    char dir[1200], out[1300], cmd[4096];
    snprintf(dir, sizeof dir, "%s/yaw_setup", g_root);
    snprintf(out, sizeof out, "%s/yaw_fit.txt", g_root);
    struct stat st;
    if (stat(out, &st) != 0) {
        int all[N_FRAMES];
        for (int i = 0; i < N_FRAMES; i++)
            all[i] = i;
        if (make_setup(dir, face, all, N_FRAMES) != 0)
            return -1;
        snprintf(cmd, sizeof cmd, "%s/bin/fmtrain -q --fit-only '%s' '%s' > '%s/yaw_fit.log' 2>&1",
                 g_build, dir, out, g_root);
        if (sh(cmd) != 0) {
            fprintf(stderr, "bench_cv_talking: the reference fit failed, see %s/yaw_fit.log\n", g_root);
            return -1;
        }
    }
    FILE *f = fopen(out, "r");
    if (!f)
        return -1;
    char line[65536];
    int n_expr = -1, got = 0;
    while (fgets(line, sizeof line, f)) {
        if (strncmp(line, "expressions ", 12) == 0)
            n_expr = atoi(line + 12);
        if (strncmp(line, "shot ", 5) != 0 || n_expr < 0)
            continue;
        int frame;
        char *p = strstr(line, "franck_");
        if (!p || sscanf(p, "franck_%d", &frame) != 1 || frame < 0 || frame >= N_FRAMES)
            continue;
        p = strchr(p, ' '); /* residual next */
        double v[256];
        int nv = 0;
        char *end;
        while (p && nv < 256) {
            double d = strtod(p, &end);
            if (end == p)
                break;
            v[nv++] = d;
            p = end;
        }
        if (nv < 1 + n_expr + 7)
            continue;
        double w = v[1 + n_expr], x = v[2 + n_expr], y = v[3 + n_expr], z = v[4 + n_expr];
        /* rotation about the vertical axis of the rotated forward (+z) axis */
        double fx = 2 * (x * z + w * y), fz = 1 - 2 * (x * x + y * y);
        g_yaw[frame] = atan2(fx, fz) * 180.0 / M_PI;
        got++;
    }
    fclose(f);
    if (got != N_FRAMES) {
        fprintf(stderr, "bench_cv_talking: %s has %d of %d shots\n", out, got, N_FRAMES);
        return -1;
    }
    return 0;
}

/* Sums over frames (means are taken when printed), so that folds and seeds
 * add up frame by frame. */
typedef struct {
    double all, core, jaw, under3, jit, gt_jit, moving, n_moving;
    double jaw_bin[3], n_bin[3];
    /* sums for the signed bias of each jaw point against the fitted yaw,
     * a least-squares line per point and axis (tracked - true, px) */
    double by, byy, bd[N_JAW][2], byd[N_JAW][2];
    int frames, lost, still;
} score;

static int yaw_bin(double yaw)
{
    double a = fabs(yaw);
    return a < 2 ? 0 : a <= 5 ? 1 : 2;
}

/* Scores one fold's tracked landmarks tr (100 x 136) against the truth. */
static void score_fold(int fold, const float *tr, const int *lost_flag, score *s, FILE *rows, const char *who,
                       int seed)
{
    memset(s, 0, sizeof *s);
    int a = fold * FOLD_LEN;
    double rm[FOLD_LEN];
    for (int i = 0; i < FOLD_LEN; i++) {
        const float *g = g_gt[a + i], *t = tr + (size_t)i * 2 * NL;
        double sa = 0, sc = 0, sj = 0;
        for (int k = 0; k < NL; k++) {
            double dx = t[2 * k] - g[2 * k], dy = t[2 * k + 1] - g[2 * k + 1];
            double d2 = dx * dx + dy * dy;
            if (!(d2 == d2))
                d2 = 1e4; /* a missing point counts as 100 px off */
            sa += d2;
            if (is_core(k))
                sc += d2;
            if (k < N_JAW) {
                sj += d2;
                for (int c = 0; c < 2 && d2 < 1e4; c++) {
                    double d = c ? dy : dx;
                    s->bd[k][c] += d;
                    s->byd[k][c] += g_yaw[a + i] * d;
                }
            }
        }
        double ea = sqrt(sa / NL), ec = sqrt(sc / 50), ej = sqrt(sj / N_JAW);
        s->by += g_yaw[a + i];
        s->byy += g_yaw[a + i] * g_yaw[a + i];
        rm[i] = ea;
        s->all += ea;
        s->core += ec;
        s->jaw += ej;
        s->under3 += ea < 3.0;
        int b = yaw_bin(g_yaw[a + i]);
        s->jaw_bin[b] += ej;
        s->n_bin[b]++;
        s->lost += lost_flag[i];
        if (rows)
            fprintf(rows, "%s\t%d\t%d\t%d\t%.4f\t%.4f\t%.4f\t%.3f\t%d\n", who, seed, fold, a + i, ea, ec, ej,
                    g_yaw[a + i], lost_flag[i]);
    }
    /* jitter on still frames, error on moving ones */
    for (int i = 1; i < FOLD_LEN; i++) {
        const float *g0 = g_gt[a + i - 1], *g1 = g_gt[a + i];
        double vb = 0;
        for (int k = 0; k < NL; k++)
            vb += hypot(g1[2 * k] - g0[2 * k], g1[2 * k + 1] - g0[2 * k + 1]);
        vb /= NL;
        if (vb >= 0.25) {
            s->moving += rm[i];
            s->n_moving++;
        }
        if (i + 1 >= FOLD_LEN)
            continue;
        const float *g2 = g_gt[a + i + 1];
        const float *t0 = tr + (size_t)(i - 1) * 2 * NL, *t1 = t0 + 2 * NL, *t2 = t1 + 2 * NL;
        double va = 0, acc = 0, gacc = 0;
        for (int k = 0; k < NL; k++) {
            va += hypot(g2[2 * k] - g1[2 * k], g2[2 * k + 1] - g1[2 * k + 1]);
            acc += hypot(t2[2 * k] - 2 * t1[2 * k] + t0[2 * k], t2[2 * k + 1] - 2 * t1[2 * k + 1] + t0[2 * k + 1]);
            gacc += hypot(g2[2 * k] - 2 * g1[2 * k] + g0[2 * k], g2[2 * k + 1] - 2 * g1[2 * k + 1] + g0[2 * k + 1]);
        }
        va /= NL;
        if (vb < 0.25 && va < 0.25 && !lost_flag[i - 1] && !lost_flag[i] && !lost_flag[i + 1]) {
            s->jit += acc / NL;
            s->gt_jit += gacc / NL;
            s->still++;
        }
    }
    s->frames = FOLD_LEN;
}

static void *read_file(const char *path, long *n)
{
    FILE *f = fopen(path, "rb");
    if (!f)
        return NULL;
    fseek(f, 0, SEEK_END);
    *n = ftell(f);
    fseek(f, 0, SEEK_SET);
    void *b = malloc((size_t)*n);
    if (!b || fread(b, 1, (size_t)*n, f) != (size_t)*n) {
        free(b);
        b = NULL;
    }
    fclose(f);
    return b;
}

/* Tracks fold from its first frame's truth with model_path; fills tr. */
static int track_fold(const char *model_path, int fold, float *tr, int *lost_flag, double *ms_median,
                      int *no_result)
{
    long n;
    uint8_t *blob = read_file(model_path, &n);
    if (!blob)
        return -1;
    size_t need;
    fm_model *m;
    if (fm_model_measure(blob, (size_t)n, &need) != FM_OK)
        return -1;
    void *mm = malloc(need);
    if (fm_model_init(mm, need, blob, (size_t)n, &m) != FM_OK)
        return -1;
    free(blob);
    fm_tracker_config cfg;
    fm_tracker_config_default(&cfg);
    if (getenv("BENCH_RT_L"))
        cfg.n_init = atoi(getenv("BENCH_RT_L"));
    if (getenv("CV_SMOOTH"))
        cfg.smooth = (float)atof(getenv("CV_SMOOTH"));
    if (getenv("CV_R2D_SMOOTH"))
        cfg.refine2d_smooth = (float)atof(getenv("CV_R2D_SMOOTH"));
    if (getenv("CV_R2D"))
        cfg.refine2d = atoi(getenv("CV_R2D"));
    if (getenv("CV_REFINE"))
        cfg.refine_px = (float)atof(getenv("CV_REFINE"));
    if (getenv("CV_VERIFY"))
        cfg.verify = atoi(getenv("CV_VERIFY"));
    fm_tracker_size(m, &cfg, &need);
    void *tm = malloc(need);
    fm_tracker *t;
    if (fm_tracker_init(tm, need, m, &cfg, FM_VERSION_NUMBER, &t) != FM_OK)
        return -1;
    int a = fold * FOLD_LEN;
    double ms[FOLD_LEN];
    int n_ms = 0, started = 0;
    *no_result = 0;
    uint8_t *lit = g_light ? malloc((size_t)g_img[a].width * g_img[a].height) : NULL;
    if (g_light && !lit)
        return -1;
    for (int i = 0; i < FOLD_LEN; i++) {
        fm_image fi;
        fmio_image_as_fm(&g_img[a + i], &fi);
        if (lit) {
            light_frame(&g_img[a + i], g_gt[a], a + i, lit);
            fi.data = lit;
            if (i == 0 && getenv("CV_LIGHT_DUMP")) /* the fold's first frame, to look at */
                light_dump(getenv("CV_LIGHT_DUMP"), a, &fi);
            if (getenv("CV_LIGHT_CLIPS")) /* every frame: a clip of the fold under this light */
                light_dump(getenv("CV_LIGHT_CLIPS"), a + i, &fi);
        }
        /* Frame 0 starts on its truth; after a failed start (a light that
         * the model cannot follow: the verifier or the lost test refuses the
         * regressed start) every frame tries again on its own truth. A frame
         * with no result keeps the last result (the first frame's truth
         * before any), counted lost and in *no_result. */
        if (!started)
            started = fm_tracker_start_landmarks(t, &fi, g_gt[a + i], NL) == FM_OK;
        fm_result r;
        fm_status st = FM_E_LOST;
        if (started) {
            double t0 = now_s();
            st = fm_track(t, &fi, &r);
            ms[n_ms++] = (now_s() - t0) * 1e3;
            if (g_fixed) /* the model's fixed landmark points for the same motion */
                fm_model_project_fixed(m, &r.motion, fi.width, fi.height, r.landmarks, 2 * NL);
            for (int k = 0; k < 2 * NL; k++)
                tr[(size_t)i * 2 * NL + k] = r.landmarks[k];
            if (st != FM_OK) /* restart on the truth, counted */
                started = fm_tracker_start_landmarks(t, &fi, g_gt[a + i], NL) == FM_OK;
        } else {
            const float *held = i > 0 ? tr + (size_t)(i - 1) * 2 * NL : g_gt[a];
            memmove(tr + (size_t)i * 2 * NL, held, sizeof(float) * 2 * NL);
            (*no_result)++;
        }
        lost_flag[i] = st != FM_OK;
    }
    for (int i = 1; i < n_ms; i++) /* insertion sort for the median */
        for (int j = i; j > 0 && ms[j] < ms[j - 1]; j--) {
            double x = ms[j];
            ms[j] = ms[j - 1];
            ms[j - 1] = x;
        }
    *ms_median = n_ms > 0 ? ms[n_ms / 2] : 0;
    free(lit);
    free(tm);
    free(mm);
    return 0;
}

/* The dlib peer's CSV (frame,x0,y0,...) into tr. */
static int read_peer_csv(const char *path, float *tr)
{
    FILE *f = fopen(path, "r");
    if (!f)
        return -1;
    char line[16384];
    int rows = 0;
    for (int i = 0; i < FOLD_LEN * 2 * NL; i++)
        tr[i] = NAN;
    while (fgets(line, sizeof line, f)) {
        char *p = line, *end;
        long fr = strtol(p, &end, 10);
        if (end == p || *end != ',' || fr < 0 || fr >= FOLD_LEN)
            continue;
        p = end + 1;
        for (int k = 0; k < 2 * NL; k++) {
            tr[fr * 2 * NL + k] = strtof(p, &end);
            p = *end == ',' ? end + 1 : end;
        }
        rows++;
    }
    fclose(f);
    return rows == FOLD_LEN ? 0 : -1;
}

static void add(score *acc, const score *s)
{
    acc->all += s->all;
    acc->core += s->core;
    acc->jaw += s->jaw;
    acc->under3 += s->under3;
    acc->jit += s->jit;
    acc->gt_jit += s->gt_jit;
    acc->moving += s->moving;
    acc->n_moving += s->n_moving;
    for (int b = 0; b < 3; b++) {
        acc->jaw_bin[b] += s->jaw_bin[b];
        acc->n_bin[b] += s->n_bin[b];
    }
    acc->by += s->by;
    acc->byy += s->byy;
    for (int k = 0; k < N_JAW; k++)
        for (int c = 0; c < 2; c++) {
            acc->bd[k][c] += s->bd[k][c];
            acc->byd[k][c] += s->byd[k][c];
        }
    acc->frames += s->frames;
    acc->lost += s->lost;
    acc->still += s->still;
}

/* One row of summary.tsv (the machine-readable form of print_row, read by
 * scripts/eval.sh). */
static void summary_row(FILE *f, const char *who, const char *fold, const score *s)
{
    double n = s->frames > 0 ? s->frames : 1;
    fprintf(f, "%s\t%s\t%.4f\t%.4f\t%.4f\t%.2f\t%.4f\t%.4f\t%.4f\t%.0f\t%.0f\t%.0f\t%.4f\t%.4f\t%d\t%.4f\t%d\n", who,
            fold, s->all / n, s->core / n, s->jaw / n, 100.0 * s->under3 / n,
            s->n_bin[0] ? s->jaw_bin[0] / s->n_bin[0] : NAN, s->n_bin[1] ? s->jaw_bin[1] / s->n_bin[1] : NAN,
            s->n_bin[2] ? s->jaw_bin[2] / s->n_bin[2] : NAN, s->n_bin[0], s->n_bin[1], s->n_bin[2],
            s->still ? s->jit / s->still : NAN, s->still ? s->gt_jit / s->still : NAN, s->still,
            s->n_moving ? s->moving / s->n_moving : NAN, s->lost);
}

/* Frame-weighted means of s (folds have equal length, so this is also the
 * mean over folds and seeds). */
static void print_row(const char *label, const score *s)
{
    double n = s->frames > 0 ? s->frames : 1;
    printf("%-14s all68 %6.3f  core50 %6.3f  jaw %6.3f  <3px %5.1f%%  jaw|yaw|<2 %6.3f (%4.0f)  2-5 %6.3f (%4.0f)  "
           ">5 %6.3f (%3.0f)  jitter %.3f (gt %.3f, x%.2f, %d still)  moving %6.3f  lost %d\n",
           label, s->all / n, s->core / n, s->jaw / n, 100.0 * s->under3 / n,
           s->n_bin[0] ? s->jaw_bin[0] / s->n_bin[0] : NAN, s->n_bin[0], s->n_bin[1] ? s->jaw_bin[1] / s->n_bin[1] : NAN,
           s->n_bin[1], s->n_bin[2] ? s->jaw_bin[2] / s->n_bin[2] : NAN, s->n_bin[2],
           s->still ? s->jit / s->still : NAN, s->still ? s->gt_jit / s->still : NAN,
           s->gt_jit > 0 ? s->jit / s->gt_jit : NAN, s->still, s->n_moving ? s->moving / s->n_moving : NAN, s->lost);
}

/* Per jaw point, the least-squares line of its signed error (tracked - true,
 * x and y, px) against the fitted head yaw (deg, + = the face turned toward
 * image right): the bias at yaw 0 and its slope. A systematic error that
 * follows the yaw shows as a slope; noise does not. (A missing point is left
 * out of the sums, so a point missing often biases them slightly.) */
static void print_bias(const score *s)
{
    double n = s->frames, my = s->by / n, var = s->byy / n - my * my;
    printf("jaw bias vs yaw (tracked - true, px = a + b * yaw_deg; yaw mean %.2f, sd %.2f deg):\n", my,
           var > 0 ? sqrt(var) : 0.0);
    double mean_abs = 0;
    for (int k = 0; k < N_JAW; k++) {
        double ab[2][2];
        for (int c = 0; c < 2; c++) {
            double md = s->bd[k][c] / n, cov = s->byd[k][c] / n - my * md;
            ab[c][1] = var > 0 ? cov / var : 0.0;
            ab[c][0] = md - ab[c][1] * my;
        }
        mean_abs += hypot(s->bd[k][0] / n, s->bd[k][1] / n) / N_JAW;
        printf("  jaw %2d  dx %6.2f %+6.3f/deg  dy %6.2f %+6.3f/deg\n", k, ab[0][0], ab[0][1], ab[1][0], ab[1][1]);
    }
    printf("  mean |bias| of the jaw points %.3f px\n", mean_abs);
}

int main(void)
{
    g_data = getenv("FM_DATA") ? getenv("FM_DATA") : "../shared/data";
    g_build = getenv("FM_BUILD") ? getenv("FM_BUILD") : "build";
    const char *tmp = getenv("FM_TMP") ? getenv("FM_TMP") : "/tmp";
    const char *tag = getenv("CV_TAG") ? getenv("CV_TAG") : "default";
    const char *train_opts = getenv("CV_TRAIN_OPTS") ? getenv("CV_TRAIN_OPTS") : "";
    const char *face_opts = getenv("CV_FACE_OPTS") ? getenv("CV_FACE_OPTS") : "--silhouette 0-14";
    const char *dlib = getenv("CV_DLIB");
    int reuse = getenv("CV_REUSE") && atoi(getenv("CV_REUSE"));
    g_fixed = getenv("CV_FIXED") && atoi(getenv("CV_FIXED"));
    if (getenv("CV_LIGHT")) {
        for (g_light = 0; g_light_names[g_light] && strcmp(g_light_names[g_light], getenv("CV_LIGHT")); g_light++)
            ;
        if (!g_light_names[g_light]) {
            fprintf(stderr, "bench_cv_talking: CV_LIGHT: '%s' is not none, side, top, dim or harsh\n",
                    getenv("CV_LIGHT"));
            return 1;
        }
        if (g_light && dlib) {
            fprintf(stderr, "bench_cv_talking: CV_LIGHT with CV_DLIB: the peer reads the frames unchanged\n");
            return 1;
        }
    }
    int seeds[MAX_SEEDS], folds[5];
    int n_seeds = parse_list(getenv("CV_SEEDS") ? getenv("CV_SEEDS") : "1,2,3", seeds, MAX_SEEDS);
    int n_folds = parse_list(getenv("CV_FOLDS") ? getenv("CV_FOLDS") : "0,1,2,3,4", folds, 5);
    static char tf[1024], ict[1024], abs_tf[2048];
    snprintf(tf, sizeof tf, "%s", getenv("CV_TF") ? getenv("CV_TF") : "");
    snprintf(ict, sizeof ict, "%s", getenv("CV_ICT") ? getenv("CV_ICT") : "");
    if (!tf[0])
        snprintf(tf, sizeof tf, "%s/talking-face", g_data);
    if (!ict[0])
        snprintf(ict, sizeof ict, "%s/ict-facekit-lite", g_data);
    struct stat stt;
    if (stat(tf, &stt) != 0 || stat(ict, &stt) != 0) {
        printf("skipped: %s or %s not found (set FM_DATA)\n", tf, ict);
        return 0;
    }
    if (!realpath(tf, abs_tf)) {
        fprintf(stderr, "bench_cv_talking: %s: %s\n", tf, strerror(errno));
        return 1;
    }
    g_tf = abs_tf;
    for (int i = 0; i < n_folds; i++)
        if (folds[i] < 0 || folds[i] > 4) {
            fprintf(stderr, "bench_cv_talking: CV_FOLDS: fold %d is not 0..4\n", folds[i]);
            return 1;
        }
    if (n_seeds < 1 || n_folds < 1) {
        fprintf(stderr, "bench_cv_talking: CV_SEEDS and CV_FOLDS want comma-separated numbers\n");
        return 1;
    }
    char cpu[256] = "unknown CPU";
    fmio_cpu_model(cpu, sizeof cpu);
    double load[3] = {0};
    FILE *lf = fopen("/proc/loadavg", "r");
    if (lf) {
        if (fscanf(lf, "%lf %lf %lf", &load[0], &load[1], &load[2]) != 3)
            load[0] = load[1] = load[2] = 0;
        fclose(lf);
    }
    printf("machine: %s, load %.2f %.2f %.2f\n", cpu, load[0], load[1], load[2]);
    fm_tracker_config dcfg;
    fm_tracker_config_default(&dcfg);
    printf("config %s: fmtrain options '%s', fmface options '%s', light %s, seeds %s, folds %s, smooth %g\n", tag,
           train_opts, face_opts, g_light_names[g_light], getenv("CV_SEEDS") ? getenv("CV_SEEDS") : "1,2,3",
           getenv("CV_FOLDS") ? getenv("CV_FOLDS") : "0,1,2,3,4",
           getenv("CV_SMOOTH") ? atof(getenv("CV_SMOOTH")) : (double)dcfg.smooth);

    char cmd[8192], path[2048], err[512], face[1200];
    snprintf(g_root, sizeof g_root, "%s/cv_talking", tmp);
    snprintf(cmd, sizeof cmd, "mkdir -p '%s/%s'", g_root, tag);
    if (system(cmd) != 0)
        return 1;
    static char root_abs[PATH_MAX];
    if (!realpath(g_root, root_abs) || strlen(root_abs) >= sizeof g_root - 64) {
        fprintf(stderr, "bench_cv_talking: %s: %s\n", g_root, strerror(errno));
        return 1;
    }
    memcpy(g_root, root_abs, strlen(root_abs) + 1);

    /* the truth and the frames, once */
    for (int i = 0; i < N_FRAMES; i++) {
        int ng = 0;
        snprintf(path, sizeof path, "%s/points/franck_%05d.pts", g_tf, i);
        if (fmio_pts_read(path, NL, &g_gt[i], &ng, err, sizeof err) != FM_OK) {
            fprintf(stderr, "bench_cv_talking: %s\n", err);
            return 1;
        }
        snprintf(path, sizeof path, "%s/images/franck_%05d.jpg", g_tf, i);
        if (fmio_image_load(path, FMIO_GRAY, &g_img[i], err, sizeof err) != FM_OK) {
            fprintf(stderr, "bench_cv_talking: %s\n", err);
            return 1;
        }
    }
    /* the face model of this configuration */
    snprintf(face, sizeof face, "%s/%s/face.fmf", g_root, tag);
    snprintf(cmd, sizeof cmd,
             "%s/bin/fmface import ict '%s' '%s' --landmarks '%s/tf68_to_ict_barycentric.txt' %s >/dev/null",
             g_build, ict, face, g_tf, face_opts);
    if (sh(cmd) != 0)
        return 1;
    {
        /* the yaw reference uses the default face model, whatever the config */
        char ref_face[1300];
        snprintf(ref_face, sizeof ref_face, "%s/ref_face.fmf", g_root);
        if (stat(ref_face, &stt) != 0) {
            snprintf(cmd, sizeof cmd,
                     "%s/bin/fmface import ict '%s' '%s' --landmarks '%s/tf68_to_ict_barycentric.txt' "
                     "--silhouette 0-14 >/dev/null",
                     g_build, ict, ref_face, g_tf);
            if (sh(cmd) != 0)
                return 1;
        }
        if (reference_yaw(ref_face) != 0)
            return 1;
    }
    snprintf(path, sizeof path, "%s/%s/frames.tsv", g_root, tag);
    FILE *rows = fopen(path, "w");
    if (!rows)
        return 1;
    fprintf(rows, "who\tseed\tfold\tframe\tall68\tcore50\tjaw\tyaw_deg\tlost\n");
    snprintf(path, sizeof path, "%s/%s/summary.tsv", g_root, tag);
    FILE *summary = fopen(path, "w");
    if (!summary)
        return 1;
    fprintf(summary, "who\tfold\tall68\tcore50\tjaw\tunder3_pct\tjaw_yaw_lt2\tjaw_yaw_2_5\tjaw_yaw_gt5\tn_lt2\tn_2_5\t"
                     "n_gt5\tjitter\tgt_jitter\tstill_frames\tmoving\tlost\n");

    float *tr = malloc(sizeof(float) * FOLD_LEN * 2 * NL);
    int lost_flag[FOLD_LEN];
    score total = {0}, per_fold[5], fold_acc[5];
    memset(fold_acc, 0, sizeof fold_acc);
    double train_s = 0, ms_sum = 0;
    int runs = 0, total_no_result = 0;
    for (int fi = 0; fi < n_folds; fi++) {
        int fold = folds[fi], setup[N_SETUP];
        fold_setup(fold, setup);
        char fdir[1600];
        snprintf(fdir, sizeof fdir, "%s/%s/fold%d", g_root, tag, fold);
        snprintf(path, sizeof path, "%s/setup", fdir);
        if (make_setup(path, face, setup, N_SETUP) != 0)
            return 1;
        for (int si = 0; si < n_seeds; si++) {
            char model[1700];
            snprintf(model, sizeof model, "%s/model_s%d.bin", fdir, seeds[si]);
            if (!(reuse && stat(model, &stt) == 0)) {
                double t0 = now_s();
                snprintf(cmd, sizeof cmd, "%s/bin/fmtrain -q --seed %d %s '%s/setup' '%s' > '%s/train_s%d.log' 2>&1",
                         g_build, seeds[si], train_opts, fdir, model, fdir, seeds[si]);
                if (sh(cmd) != 0) {
                    fprintf(stderr, "bench_cv_talking: fmtrain failed, see %s/train_s%d.log\n", fdir, seeds[si]);
                    return 1;
                }
                train_s += now_s() - t0;
            }
            double ms;
            int no_result;
            if (track_fold(model, fold, tr, lost_flag, &ms, &no_result) != 0) {
                fprintf(stderr, "bench_cv_talking: tracking fold %d with %s failed\n", fold, model);
                return 1;
            }
            ms_sum += ms;
            runs++;
            score s;
            score_fold(fold, tr, lost_flag, &s, rows, "libfm", seeds[si]);
            char label[64];
            snprintf(label, sizeof label, "fold %d seed %d", fold, seeds[si]);
            print_row(label, &s);
            if (no_result > 0)
                printf("  fold %d seed %d: %d frames with no result (no start succeeded)\n", fold, seeds[si],
                       no_result);
            total_no_result += no_result;
            fflush(stdout);
            add(&fold_acc[fold], &s);
            add(&total, &s);
        }
        per_fold[fold] = fold_acc[fold];
    }
    printf("\nlibfm per fold (mean over %d seeds):\n", n_seeds);
    for (int fi = 0; fi < n_folds; fi++) {
        char label[64];
        snprintf(label, sizeof label, "fold %d", folds[fi]);
        print_row(label, &per_fold[folds[fi]]);
        snprintf(label, sizeof label, "%d", folds[fi]);
        summary_row(summary, "libfm", label, &per_fold[folds[fi]]);
    }
    printf("\nlibfm MEAN over %d folds x %d seeds (%s):\n", n_folds, n_seeds, tag);
    print_row("mean", &total);
    summary_row(summary, "libfm", "mean", &total);
    print_bias(&total);
    if (g_light)
        printf("light %s: %d frames with no result in all (counted lost, scored at the last result)\n",
               g_light_names[g_light], total_no_result);
    printf("fmtrain %.1f s per model (%s), fm_track median %.3f ms\n", runs ? train_s / runs : 0.0,
           reuse ? "reused models not counted" : "wall", ms_sum / runs);

    if (dlib) {
        score ptotal = {0};
        for (int fi = 0; fi < n_folds; fi++) {
            int fold = folds[fi];
            char fdir[1600];
            snprintf(fdir, sizeof fdir, "%s/%s/fold%d", g_root, tag, fold);
            snprintf(path, sizeof path, "%s/dlib.dat", fdir);
            if (!(reuse && stat(path, &stt) == 0)) {
                snprintf(cmd, sizeof cmd, "'%s' train '%s/setup' '%s' > '%s/dlib_train.log' 2>&1", dlib, fdir, path,
                         fdir);
                if (sh(cmd) != 0) {
                    fprintf(stderr, "bench_cv_talking: the dlib peer failed, see %s/dlib_train.log\n", fdir);
                    return 1;
                }
            }
            int a = fold * FOLD_LEN;
            snprintf(cmd, sizeof cmd, "'%s' track '%s' '%s/points/franck_%05d.pts' '%s/dlib.csv'", dlib, path,
                     g_tf, a, fdir);
            size_t len = strlen(cmd);
            for (int i = 0; i < FOLD_LEN && len + 64 < sizeof cmd; i++)
                len += (size_t)snprintf(cmd + len, sizeof cmd - len, " '%s/images/franck_%05d.jpg'", g_tf, a + i);
            snprintf(cmd + len, sizeof cmd - len, " > '%s/dlib_track.log' 2>&1", fdir);
            if (system(cmd) != 0) {
                fprintf(stderr, "bench_cv_talking: the dlib peer failed, see %s/dlib_track.log\n", fdir);
                return 1;
            }
            snprintf(path, sizeof path, "%s/dlib.csv", fdir);
            if (read_peer_csv(path, tr) != 0) {
                fprintf(stderr, "bench_cv_talking: %s: not %d frames\n", path, FOLD_LEN);
                return 1;
            }
            memset(lost_flag, 0, sizeof lost_flag);
            score s;
            score_fold(fold, tr, lost_flag, &s, rows, "dlib", 0);
            char label[64];
            snprintf(label, sizeof label, "dlib fold %d", fold);
            print_row(label, &s);
            snprintf(label, sizeof label, "%d", fold);
            summary_row(summary, "dlib", label, &s);
            add(&ptotal, &s);
        }
        printf("\ndlib ERT MEAN over %d folds (same setups):\n", n_folds);
        print_row("dlib mean", &ptotal);
        summary_row(summary, "dlib", "mean", &ptotal);
    }
    fclose(rows);
    fclose(summary);
    free(tr);
    for (int i = 0; i < N_FRAMES; i++) {
        free(g_gt[i]);
        fmio_image_free(&g_img[i]);
    }
    return 0;
}
