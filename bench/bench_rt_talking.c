/*
 * bench_rt_talking - the runtime on real video: the FGNet Talking Face
 * sequence with the ICT FaceKit model and the Talking Face landmark map.
 * Setup = the 60 frames franck_{5*i} (i = 0..59, frames 0..295) with their
 * landmarks and expression '-'; fmtrain (paper defaults); then libfm tracks
 * frames 300..499 in order from frame 300's landmarks. Prints the mean
 * landmark RMSE over all 68 points and over the 50 core points (15-67 without
 * 31, 36, 66) and the jaw (0-14), the per-frame time (median, p99) and the
 * lost frames; then the same with the model's fixed landmark points instead
 * of the silhouette candidates (fm_model_project_fixed) and the mean error
 * per jaw point.
 *
 * Data: $FM_DATA (default ../shared/data, relative to the repository root);
 * prints "skipped: ..." and succeeds when it is absent. Needs
 * $FM_BUILD/bin/fmface and fmtrain. Works in $FM_TMP (default /tmp).
 * BENCH_RT_L=N sets L (default: the library's).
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

static double now_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e3 + (double)ts.tv_nsec * 1e-6;
}

static int cmp_d(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

static int is_core(int k)
{
    return k >= 15 && k != 31 && k != 36 && k != 66;
}

static int sh(const char *cmd)
{
    fprintf(stderr, "bench_rt_talking: %s\n", cmd);
    return system(cmd);
}

int main(void)
{
    const char *build = getenv("FM_BUILD") ? getenv("FM_BUILD") : "build";
    const char *tmp = getenv("FM_TMP") ? getenv("FM_TMP") : "/tmp";
    char tf[1024], ict[1024], dir[1024], cmd[8192], path[2048], err[512];
    if (!bench_talking_data(tf, ict, sizeof tf))
        return 0;
    char cpu[256] = "unknown CPU";
    fmio_cpu_model(cpu, sizeof cpu);
    printf("machine: %s\n", cpu);
    snprintf(dir, sizeof dir, "%s/bench_rt_talking", tmp);
    snprintf(cmd, sizeof cmd, "rm -rf '%s' && mkdir -p '%s/setup'", dir, dir);
    if (sh(cmd) != 0)
        return 1;
    snprintf(cmd, sizeof cmd,
             "%s/bin/fmface import ict '%s' '%s/face.fmf' --landmarks '%s/tf68_to_ict_barycentric.txt' "
             "--silhouette 0-14 >/dev/null",
             build, ict, dir, tf);
    if (sh(cmd) != 0)
        return 1;
    /* the setup directory: links to the frames, copies of their landmarks */
    snprintf(path, sizeof path, "%s/setup/setup.ini", dir);
    FILE *f = fopen(path, "w");
    if (!f)
        return 1;
    fprintf(f, "model = ../face.fmf\n");
    fclose(f);
    snprintf(path, sizeof path, "%s/setup/manifest.tsv", dir);
    f = fopen(path, "w");
    if (!f)
        return 1;
    fprintf(f, "image\texpression\tlighting\n");
    for (int i = 0; i < 60; i++) {
        char src[4096], dst[2048];
        snprintf(src, sizeof src, "%s/images/franck_%05d.jpg", tf, 5 * i);
        if (src[0] != '/') { /* make the link absolute */
            char cwd[1024];
            if (getcwd(cwd, sizeof cwd))
                snprintf(src, sizeof src, "%s/%s/images/franck_%05d.jpg", cwd, tf, 5 * i);
        }
        snprintf(dst, sizeof dst, "%s/setup/franck_%05d.jpg", dir, 5 * i);
        if (symlink(src, dst) != 0) {
            fprintf(stderr, "bench_rt_talking: %s: %s\n", dst, strerror(errno));
            return 1;
        }
        snprintf(cmd, sizeof cmd, "cp '%s/points/franck_%05d.pts' '%s/setup/'", tf, 5 * i, dir);
        if (system(cmd) != 0)
            return 1;
        fprintf(f, "franck_%05d.jpg\t-\ttf\n", 5 * i);
    }
    fclose(f);
    double t0 = now_ms();
    snprintf(cmd, sizeof cmd, "%s/bin/fmtrain -q '%s/setup' '%s/model.bin' > '%s/train.log' 2>&1",
             build, dir, dir, dir);
    if (sh(cmd) != 0) {
        fprintf(stderr, "bench_rt_talking: fmtrain failed, see %s/train.log\n", dir);
        return 1;
    }
    double t_train = now_ms() - t0;

    /* model and tracker */
    snprintf(path, sizeof path, "%s/model.bin", dir);
    void *mm;
    fm_model *m = bench_load_model(path, &mm);
    if (!m)
        return 1;
    size_t need;
    fm_tracker_config cfg;
    fm_tracker_config_default(&cfg);
    if (getenv("BENCH_RT_L"))
        cfg.n_init = atoi(getenv("BENCH_RT_L"));
    fm_tracker_size(m, &cfg, &need);
    void *tm = malloc(need);
    fm_tracker *t;
    if (fm_tracker_init(tm, need, m, &cfg, FM_VERSION_NUMBER, &t) != FM_OK)
        return 1;

    double sum_all = 0, sum_core = 0, sum_jaw = 0, fix_all = 0, fix_jaw = 0, ms[200];
    double jaw_pt[15] = {0};
    int frames = 0, lost = 0;
    for (int i = 300; i < 500; i++) {
        fmio_image im;
        float *gt = NULL;
        int ng = 0;
        snprintf(path, sizeof path, "%s/images/franck_%05d.jpg", tf, i);
        if (fmio_image_load(path, FMIO_GRAY, &im, err, sizeof err) != FM_OK) {
            fprintf(stderr, "bench_rt_talking: %s\n", err);
            return 1;
        }
        snprintf(path, sizeof path, "%s/points/franck_%05d.pts", tf, i);
        if (fmio_pts_read(path, 68, &gt, &ng, err, sizeof err) != FM_OK) {
            fprintf(stderr, "bench_rt_talking: %s\n", err);
            return 1;
        }
        fm_image fi;
        fmio_image_as_fm(&im, &fi);
        if (i == 300 && fm_tracker_start_landmarks(t, &fi, gt, 68) != FM_OK) {
            fprintf(stderr, "bench_rt_talking: start failed\n");
            return 1;
        }
        fm_result r;
        double a = now_ms();
        fm_status st = fm_track(t, &fi, &r);
        ms[i - 300] = now_ms() - a;
        if (st != FM_OK) {
            lost++;
            fm_tracker_start_landmarks(t, &fi, gt, 68); /* a benchmark: restart on the truth */
        } else {
            double sa = 0, sc = 0, sj = 0, fa = 0, fj = 0;
            float fixed[136];
            fm_model_project_fixed(m, &r.motion, fi.width, fi.height, fixed, 136);
            for (int k = 0; k < 68; k++) {
                double dx = r.landmarks[2 * k] - gt[2 * k], dy = r.landmarks[2 * k + 1] - gt[2 * k + 1];
                double fx = fixed[2 * k] - gt[2 * k], fy = fixed[2 * k + 1] - gt[2 * k + 1];
                sa += dx * dx + dy * dy;
                fa += fx * fx + fy * fy;
                if (is_core(k))
                    sc += dx * dx + dy * dy;
                if (k < 15) {
                    sj += dx * dx + dy * dy;
                    fj += fx * fx + fy * fy;
                    jaw_pt[k] += sqrt(dx * dx + dy * dy);
                }
            }
            sum_all += sqrt(sa / 68);
            sum_core += sqrt(sc / 50);
            sum_jaw += sqrt(sj / 15);
            fix_all += sqrt(fa / 68);
            fix_jaw += sqrt(fj / 15);
            frames++;
        }
        free(gt);
        fmio_image_free(&im);
    }
    qsort(ms, 200, sizeof *ms, cmp_d);
    fm_model_info info;
    fm_model_info_get(m, &info);
    printf("talking face: setup 60 frames (0..295 step 5), fmtrain %.1f s, model %zu bytes, %d expressions, "
           "%d initial shapes, L = %d\n",
           t_train / 1e3, info.file_bytes, info.n_expr, info.n_init, cfg.n_init);
    printf("talking face: frames 300..499 from frame 300's landmarks: %d tracked, %d lost; mean RMSE "
           "all 68 %.3f px (target 2.7), core 50 %.3f px (target 2.0); fm_track median %.3f ms, p99 %.3f ms\n",
           frames, lost, frames ? sum_all / frames : 0.0, frames ? sum_core / frames : 0.0, ms[100],
           ms[197]);
    printf("talking face: jaw 0-14 %.3f px; %d contour landmarks in the model; with the fixed landmark "
           "points instead (fm_model_project_fixed): all 68 %.3f px, jaw 0-14 %.3f px\n",
           frames ? sum_jaw / frames : 0.0, info.n_contour, frames ? fix_all / frames : 0.0,
           frames ? fix_jaw / frames : 0.0);
    printf("talking face: mean error per jaw point 0..14 (px):");
    for (int k = 0; k < 15; k++)
        printf(" %.1f", frames ? jaw_pt[k] / frames : 0.0);
    printf("\n");
    free(tm);
    free(mm);
    return 0;
}
