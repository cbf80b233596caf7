/*
 * bench_start_talking - starts from rough face boxes on real video, and the
 * face verifier's false rejects (issue 12 ask 4): the FGNet Talking Face
 * sequence with the ICT FaceKit model, setup = the 60 frames franck_{5*i}
 * (frames 0..295, as bench_rt_talking), fmtrain defaults (verifier
 * included), then on frames 300..499:
 *
 *  1. start grid: on every 10th frame, boxes made from the true landmarks'
 *     bounding box scaled 0.7 / 0.85 / 1 / 1.2 / 1.5 and shifted by
 *     -25 / 0 / +25 % of its width and height (45 boxes a frame, 900 in all);
 *     each start (fm_tracker_start_box) is followed by 3 frames of
 *     fm_track. Reported: starts that reach the face (core-50 RMSE < 5 px)
 *     within those 3 frames, and frames reported tracked while more than
 *     20 px (core-50 RMSE) off;
 *  2. tracking 300..499 from frame 300's landmarks: lost frames (a false
 *     reject when the result is on the face) and the verifier's margins;
 *  3. jumps: after a tracked frame, the next frames' content moved by 80-150
 *     px: frames reported tracked more than 20 px off.
 * Each with the verifier (the defaults) and without (cfg.verify = 0, the
 * tracker as before the verifier).
 *
 * Environment: FM_DATA (default ../shared/data; absent: "skipped"), FM_BUILD
 * (default build), FM_TMP (default /tmp; works in $FM_TMP/bench_start_talking),
 * START_TRAIN_OPTS (extra fmtrain options), START_REUSE=1 (keep a model.bin
 * trained there before).
 */
#include <errno.h>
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

#define NL 68
#define FIRST 300
#define LAST 499

static fmio_image g_img[LAST + 1];
static float *g_gt[LAST + 1];

/* RMSE over the core 50 points (15-67 without 31, 36, 66), optionally
 * against the truth moved by (dx, dy). */
static double core_err(const float *lm, const float *gt, float dx, float dy)
{
    double s = 0;
    int n = 0;
    for (int k = 15; k < NL; k++) {
        if (k == 31 || k == 36 || k == 66)
            continue;
        double ex = lm[2 * k] - gt[2 * k] - dx, ey = lm[2 * k + 1] - gt[2 * k + 1] - dy;
        s += ex * ex + ey * ey;
        n++;
    }
    return sqrt(s / n);
}

static fm_image frame_of(int i)
{
    fm_image fi;
    fmio_image_as_fm(&g_img[i], &fi);
    return fi;
}

typedef struct {
    int starts, reached, start_lost, bad_frames;
    int track_lost, track_lost_on_face;
    double margin_min, margin_p01;
    int jump_frames, jump_bad;
    double start_ms;
} result;

static int cmp_d(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static void run(fm_tracker *t, result *res)
{
    static const float scales[5] = {0.7f, 0.85f, 1.0f, 1.2f, 1.5f}, shifts[3] = {-0.25f, 0, 0.25f};
    memset(res, 0, sizeof *res);
    double ms = 0;
    for (int f0 = FIRST; f0 + 2 <= LAST; f0 += 10) {
        float mn[2] = {INFINITY, INFINITY}, mx[2] = {-INFINITY, -INFINITY};
        for (int k = 0; k < NL; k++)
            for (int c = 0; c < 2; c++) {
                float v = g_gt[f0][2 * k + c];
                mn[c] = v < mn[c] ? v : mn[c];
                mx[c] = v > mx[c] ? v : mx[c];
            }
        const float bw = mx[0] - mn[0], bh = mx[1] - mn[1], cx = 0.5f * (mn[0] + mx[0]),
                    cy = 0.5f * (mn[1] + mx[1]);
        for (int si = 0; si < 5; si++)
            for (int xi = 0; xi < 3; xi++)
                for (int yi = 0; yi < 3; yi++) {
                    const float w = scales[si] * bw, h = scales[si] * bh;
                    fm_image im = frame_of(f0);
                    struct timespec a, b;
                    clock_gettime(CLOCK_MONOTONIC, &a);
                    fm_status st = fm_tracker_start_box(t, &im, cx + shifts[xi] * bw - 0.5f * w,
                                                        cy + shifts[yi] * bh - 0.5f * h, w, h);
                    clock_gettime(CLOCK_MONOTONIC, &b);
                    ms += (double)(b.tv_sec - a.tv_sec) * 1e3 + (double)(b.tv_nsec - a.tv_nsec) * 1e-6;
                    res->starts++;
                    res->start_lost += st != FM_OK;
                    int ok = 0;
                    for (int i = f0; i <= f0 + 2 && st == FM_OK; i++) {
                        fm_result r;
                        im = frame_of(i);
                        if ((st = fm_track(t, &im, &r)) != FM_OK)
                            break;
                        double e = core_err(r.landmarks, g_gt[i], 0, 0);
                        ok |= e < 5.0;
                        res->bad_frames += e > 20.0;
                    }
                    res->reached += ok;
                }
    }
    res->start_ms = ms / res->starts;

    /* tracking from frame 300's landmarks */
    double margins[LAST - FIRST + 1];
    int nm = 0;
    fm_image im = frame_of(FIRST);
    fm_tracker_start_landmarks(t, &im, g_gt[FIRST], NL);
    for (int i = FIRST; i <= LAST; i++) {
        fm_result r;
        im = frame_of(i);
        fm_status st = fm_track(t, &im, &r);
        if (st == FM_OK) {
            margins[nm++] = r.verify;
        } else {
            res->track_lost++;
            /* on the face: the result was within 10 px (core) of the truth */
            res->track_lost_on_face += core_err(r.landmarks, g_gt[i], 0, 0) < 10.0;
            fm_tracker_start_landmarks(t, &im, g_gt[i], NL);
        }
    }
    qsort(margins, (size_t)nm, sizeof *margins, cmp_d);
    res->margin_min = nm ? margins[0] : 0;
    res->margin_p01 = nm ? margins[nm / 100] : 0;

    /* jumps: 4 per 50 frames, content moved by 80-150 px for 3 frames */
    static const int jumps[4][2] = {{80, 0}, {-120, 0}, {0, 100}, {150, -40}};
    const int W = g_img[FIRST].width, H = g_img[FIRST].height;
    uint8_t *sh = malloc((size_t)W * (size_t)H);
    for (int f0 = FIRST; f0 + 3 <= LAST; f0 += 12) {
        const int dx = jumps[(f0 / 12) % 4][0], dy = jumps[(f0 / 12) % 4][1];
        im = frame_of(f0);
        fm_result r;
        if (fm_tracker_start_landmarks(t, &im, g_gt[f0], NL) != FM_OK || fm_track(t, &im, &r) != FM_OK)
            continue;
        for (int i = f0 + 1; i <= f0 + 3; i++) {
            const fmio_image *src = &g_img[i];
            for (int y = 0; y < H; y++)
                for (int x = 0; x < W; x++) {
                    int sx = x - dx, sy = y - dy;
                    sx = sx < 0 ? 0 : (sx >= W ? W - 1 : sx);
                    sy = sy < 0 ? 0 : (sy >= H ? H - 1 : sy);
                    sh[(size_t)y * (size_t)W + (size_t)x] = src->data[(size_t)sy * (size_t)src->width + (size_t)sx];
                }
            fm_image sim = {sh, W, H, W, 1};
            if (fm_track(t, &sim, &r) != FM_OK)
                break;
            res->jump_frames++;
            res->jump_bad += core_err(r.landmarks, g_gt[i], (float)dx, (float)dy) > 20.0;
        }
    }
    free(sh);
}

static void print(const char *who, const result *r)
{
    printf("%s: start grid %d boxes: %d reached the face (< 5 px core) within 3 frames (%.1f %%), %d starts "
           "lost, %d frames > 20 px off reported tracked; start %.2f ms mean\n",
           who, r->starts, r->reached, 100.0 * r->reached / r->starts, r->start_lost, r->bad_frames, r->start_ms);
    printf("%s: tracking 300..499 from 300's landmarks: %d lost (%d of them within 10 px of the truth); "
           "margin min %.2f, 1 %% quantile %.2f\n",
           who, r->track_lost, r->track_lost_on_face, r->margin_min, r->margin_p01);
    printf("%s: jumps of 80-150 px: %d frames reported tracked after the jump, %d of them > 20 px off\n", who,
           r->jump_frames, r->jump_bad);
}

int main(void)
{
    const char *build = getenv("FM_BUILD") ? getenv("FM_BUILD") : "build";
    const char *tmp = getenv("FM_TMP") ? getenv("FM_TMP") : "/tmp";
    const char *opts = getenv("START_TRAIN_OPTS") ? getenv("START_TRAIN_OPTS") : "";
    const int reuse = getenv("START_REUSE") && atoi(getenv("START_REUSE"));
    char tf[1024], ict[1024], dir[1024], cmd[16384], path[8192], err[512];
    if (!bench_talking_data(tf, ict, sizeof tf))
        return 0;
    struct stat stt;
    char cpu[256] = "unknown CPU", abs_tf[4096];
    fmio_cpu_model(cpu, sizeof cpu);
    printf("machine: %s\n", cpu);
    if (!realpath(tf, abs_tf)) {
        fprintf(stderr, "bench_start_talking: %s: %s\n", tf, strerror(errno));
        return 1;
    }
    snprintf(dir, sizeof dir, "%s/bench_start_talking", tmp);
    snprintf(path, sizeof path, "%s/model.bin", dir);
    if (!(reuse && stat(path, &stt) == 0)) {
        /* the setup directory written by the shell: links and landmark copies */
        if (snprintf(cmd, sizeof cmd,
                 "set -e; rm -rf '%s'; mkdir -p '%s/setup'; cd '%s/setup'; "
                 "printf 'model = ../face.fmf\\n' > setup.ini; printf 'image\\texpression\\tlighting\\n' > manifest.tsv; "
                 "for i in $(seq 0 5 295); do n=$(printf 'franck_%%05d' $i); ln -s '%s'/images/$n.jpg .; "
                 "cp '%s'/points/$n.pts .; printf '%%s.jpg\\t-\\ttf\\n' $n >> manifest.tsv; done",
                 dir, dir, dir, abs_tf, abs_tf) >= (int)sizeof cmd || system(cmd) != 0)
            return 1;
        if (snprintf(cmd, sizeof cmd,
                 "%s/bin/fmface import ict '%s' '%s/face.fmf' --landmarks '%s/tf68_to_ict_barycentric.txt' "
                 "--silhouette 0-14 >/dev/null && %s/bin/fmtrain %s '%s/setup' '%s' > '%s/train.log' 2>&1",
                 build, ict, dir, abs_tf, build, opts, dir, path, dir) >= (int)sizeof cmd)
            return 1;
        fprintf(stderr, "bench_start_talking: %s\n", cmd);
        if (system(cmd) != 0) {
            fprintf(stderr, "bench_start_talking: training failed, see %s/train.log\n", dir);
            return 1;
        }
    }
    snprintf(cmd, sizeof cmd, "grep '^train: verifier' '%s/train.log'", dir);
    if (system(cmd) != 0)
        printf("(no verifier line in %s/train.log)\n", dir);
    for (int i = FIRST; i <= LAST; i++) {
        int ng = 0;
        snprintf(path, sizeof path, "%s/points/franck_%05d.pts", abs_tf, i);
        if (fmio_pts_read(path, NL, &g_gt[i], &ng, err, sizeof err) != FM_OK) {
            fprintf(stderr, "bench_start_talking: %s\n", err);
            return 1;
        }
        snprintf(path, sizeof path, "%s/images/franck_%05d.jpg", abs_tf, i);
        if (fmio_image_load(path, FMIO_GRAY, &g_img[i], err, sizeof err) != FM_OK) {
            fprintf(stderr, "bench_start_talking: %s\n", err);
            return 1;
        }
    }
    void *mm = NULL;
    char model_path[1100];
    snprintf(model_path, sizeof model_path, "%s/model.bin", dir);
    fm_model *m = bench_load_model(model_path, &mm);
    if (!m)
        return 1;
    fm_model_info info;
    fm_model_info_get(m, &info);
    printf("model: %d verifier ferns\n", info.n_verify_ferns);
    for (int v = 1; v >= 0; v--) {
        fm_tracker_config cfg;
        fm_tracker_config_default(&cfg);
        cfg.verify = v;
        size_t need;
        fm_tracker_size(m, &cfg, &need);
        void *tm = malloc(need);
        fm_tracker *t;
        if (fm_tracker_init(tm, need, m, &cfg, FM_VERSION_NUMBER, &t) != FM_OK)
            return 1;
        result r;
        run(t, &r);
        print(v ? "verifier on " : "verifier off", &r);
        free(tm);
    }
    free(mm);
    return 0;
}
