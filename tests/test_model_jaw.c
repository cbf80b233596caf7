/* Check suite: the jaw line under head rotation, end to end on synthetic data
 * (issue 12). The procedural head (jaw 0-16 flagged silhouette) -> fmsynth
 * setup with --contour-truth (the jaw labels on the face's outline, as a
 * labeller clicks them, not on fixed surface points) -> fmtrain (a reduced
 * configuration) -> fmsynth video --motion sweep (the yaw 0, +25, 0, -25, 0
 * degrees, talking) with the same contour truth -> libfm tracking from the
 * first frame's landmarks. Asserts that the jaw error at 15-25 degrees of yaw
 * is at most 1.5 times the frontal one (|yaw| < 5 degrees): the contour
 * section must carry the fit's slides to the turned poses. Prints the jaw
 * error of the model's fixed points too (fm_model_project_fixed, same
 * motion), which is what the bound is about. The bound is on the 3D result (the
 * model's projection of the motion, fm_model_project: what the contour
 * section does); the reported landmarks, moved by the model's 2D refinement,
 * must be better frontally by 8 % at least and not worse turned (they are
 * better on both, by more when frontal: their own ratio is printed, not
 * bounded). TEST_JAW_TRAIN_OPTS adds fmtrain
 * options (to compare settings by hand). Needs $FM_BUILD/bin/fmsynth and
 * fmtrain; writes only under $FM_TMP. */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "face/face.h"
#include "face/procedural.h"
#include "fm.h"
#include "io/motion_csv.h"
#include "io/video.h"
#include "test_tool_util.h"

#define N_JAW 17
#define N_FRAMES 120

static char g_dir[256], g_bin[256];

static void run(const char *cmd) { tt_run(g_dir, cmd); }

/* RMSE over the jaw landmarks 0..16 of xy against the truth row. */
static double jaw_rmse(const float *xy, const float *gt)
{
    double s = 0;
    for (int k = 0; k < N_JAW; k++) {
        double dx = xy[2 * k] - gt[2 * k], dy = xy[2 * k + 1] - gt[2 * k + 1];
        s += dx * dx + dy * dy;
    }
    return sqrt(s / N_JAW);
}

START_TEST(test_jaw_yaw_sweep)
{
    const char *tmp = getenv("FM_TMP"), *build = getenv("FM_BUILD");
    const char *opts = getenv("TEST_JAW_TRAIN_OPTS") ? getenv("TEST_JAW_TRAIN_OPTS") : "";
    snprintf(g_dir, sizeof g_dir, "%s/jaw", tmp ? tmp : "/tmp");
    snprintf(g_bin, sizeof g_bin, "%s/bin", build ? build : "build");
    char cmd[4096], path[1024], err[512];
    snprintf(cmd, sizeof cmd, "rm -rf '%s' && mkdir -p '%s'", g_dir, g_dir);
    ck_assert_int_eq(system(cmd), 0);

    fmf_face face;
    fmf_face_init(&face);
    ck_assert_int_eq(fmf_face_synth(&face, 1, err, sizeof err), FM_OK);
    for (int k = 0; k < face.n_landmarks; k++) /* the layout this test scores */
        ck_assert_int_eq(face.landmarks[k].silhouette, k < N_JAW);
    snprintf(path, sizeof path, "%s/face.fmf", g_dir);
    ck_assert_int_eq(fmf_face_write(&face, path, err, sizeof err), FM_OK);
    fmf_face_free(&face);

    snprintf(cmd, sizeof cmd,
             "%s/fmsynth setup --model %s/face.fmf --out %s/setup --gray --format pnm --seed 1 --identity zero "
             "--contour-truth",
             g_bin, g_dir, g_dir);
    run(cmd);
    snprintf(cmd, sizeof cmd, "%s/fmtrain -q --ferns 60 --stages 5 --aug-rot 8 --aug-expr 4 %s %s/setup %s/model.bin",
             g_bin, opts, g_dir, g_dir);
    run(cmd);
    snprintf(cmd, sizeof cmd,
             "%s/fmsynth video --model %s/face.fmf --out %s/video.y4m --gt %s/gt.csv --frames %d --motion sweep "
             "--contour-truth --lighting office --background plain --seed 2 --identity zero",
             g_bin, g_dir, g_dir, g_dir, N_FRAMES);
    run(cmd);

    size_t need;
    snprintf(path, sizeof path, "%s/model.bin", g_dir);
    void *mm;
    fm_model *m = tt_load_model(path, &mm);
    fm_model_info info;
    fm_model_info_get(m, &info);
    ck_assert_int_eq(info.n_landmarks, 68);
    ck_assert_int_gt(info.n_contour, 0);
    fm_tracker_config cfg;
    fm_tracker_config_default(&cfg);
    ck_assert_int_eq(fm_tracker_size(m, &cfg, &need), FM_OK);
    void *tm = malloc(need);
    fm_tracker *t;
    ck_assert_int_eq(fm_tracker_init(tm, need, m, &cfg, FM_VERSION_NUMBER, &t), FM_OK);

    fmio_csv_table gt;
    snprintf(path, sizeof path, "%s/gt.csv", g_dir);
    ck_assert_int_eq(fmio_csv_read(path, &gt, err, sizeof err), FM_OK);
    ck_assert_int_eq(gt.n_rows, N_FRAMES);
    int cx0 = fmio_csv_col(&gt, "x0"), cqw = fmio_csv_col(&gt, "qw");
    ck_assert_int_ge(cx0, 0);
    ck_assert_int_ge(cqw, 0);
    snprintf(path, sizeof path, "%s/video.y4m", g_dir);
    fmio_source *src;
    ck_assert_int_eq(fmio_source_open(path, NULL, &src, err, sizeof err), FM_OK);
    /* [0] frontal (|yaw| < 5 deg), [1] turned (15..25 deg); the 3D result
     * (contour), its fixed points, the reported (refined) landmarks */
    double sum[2][3] = {{0, 0, 0}, {0, 0, 0}}, max_yaw = 0;
    int cnt[2] = {0, 0}, lost = 0;
    for (long i = 0; i < gt.n_rows; i++) {
        fmio_frame fr;
        ck_assert_int_eq(fmio_source_next(src, &fr, err, sizeof err), FM_OK);
        ck_assert(!fr.eof);
        fm_image im;
        ck_assert_int_eq(fmio_image_as_fm(&fr.image, &im), FM_OK);
        float xy[2 * 68], fixed[2 * 68], proj[2 * 68];
        for (int k = 0; k < 2 * 68; k++)
            xy[k] = (float)fmio_csv_get(&gt, i, cx0 + k);
        if (i == 0)
            ck_assert_int_eq(fm_tracker_start_landmarks(t, &im, xy, 68), FM_OK);
        fm_result r;
        if (fm_track(t, &im, &r) != FM_OK) {
            lost++;
            continue;
        }
        ck_assert_int_eq(fm_model_project_fixed(m, &r.motion, im.width, im.height, fixed, 2 * 68), FM_OK);
        ck_assert_int_eq(fm_model_project(m, &r.motion, im.width, im.height, proj, 2 * 68), FM_OK);
        /* the head's yaw: the rotated forward axis about the vertical */
        double w = fmio_csv_get(&gt, i, cqw), x = fmio_csv_get(&gt, i, cqw + 1), y = fmio_csv_get(&gt, i, cqw + 2),
               z = fmio_csv_get(&gt, i, cqw + 3);
        double yaw = fabs(atan2(2 * (x * z + w * y), 1 - 2 * (x * x + y * y))) * 180.0 / M_PI;
        max_yaw = yaw > max_yaw ? yaw : max_yaw;
        int b = yaw < 5 ? 0 : yaw >= 15 && yaw <= 25 ? 1 : -1;
        if (b < 0)
            continue;
        sum[b][0] += jaw_rmse(proj, xy);
        sum[b][1] += jaw_rmse(fixed, xy);
        sum[b][2] += jaw_rmse(r.landmarks, xy);
        cnt[b]++;
    }
    fmio_source_close(src);
    ck_assert_int_eq(lost, 0);
    ck_assert_msg(max_yaw > 24, "the sweep reached only %.1f deg", max_yaw);
    ck_assert_int_ge(cnt[0], 10);
    ck_assert_int_ge(cnt[1], 10);
    double front = sum[0][0] / cnt[0], side = sum[1][0] / cnt[1];
    double rfront = sum[0][2] / cnt[0], rside = sum[1][2] / cnt[1];
    fprintf(stderr,
            "jaw yaw sweep: jaw RMSE |yaw| < 5: %.3f px (%d frames), 15-25 deg: %.3f px (%d frames), ratio %.2f; "
            "fixed points %.3f / %.3f px; reported (2D refinement %d stages) %.3f / %.3f px, ratio %.2f\n",
            front, cnt[0], side, cnt[1], side / front, sum[0][1] / cnt[0], sum[1][1] / cnt[1], info.n_refine2d,
            rfront, rside, rside / rfront);
    ck_assert_msg(side <= 1.5 * front, "jaw RMSE at 15-25 deg %.3f px > 1.5 x the frontal %.3f px", side, front);
    /* the labels on the outline are a floor for the 3D model (its jaw points
     * are surface points): the refinement must take a visible part of it */
    ck_assert_msg(info.n_refine2d > 0 && rfront <= 0.92 * front,
                  "the 2D refinement did not improve the frontal jaw: %.3f px against %.3f", rfront, front);
    ck_assert_msg(rfront <= front + 0.1 && rside <= side + 0.1,
                  "the 2D refinement made the jaw worse: %.3f / %.3f px against %.3f / %.3f", rfront, rside, front,
                  side);
    fmio_csv_table_free(&gt);
    free(tm);
    free(mm);
}
END_TEST

static Suite *jaw_suite(void)
{
    Suite *s = suite_create("model_jaw");
    TCase *tc = tcase_create("jaw");
    tcase_set_timeout(tc, 300);
    tcase_add_test(tc, test_jaw_yaw_sweep);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(jaw_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed == 0 ? EXIT_SUCCESS : EXIT_FAILURE;
}
