/* Check suite: end to end on synthetic data. The procedural head
 * (fmf_face_synth, zero identity: one user) -> fmsynth setup (60 shots, office
 * lighting) -> fmtrain
 * (fit + regressor, a reduced configuration to keep the suite short) ->
 * fmsynth video (300 frames, 640x480, talk motion, office lighting, plain
 * background) -> libfm tracking in-process from the first frame's landmarks.
 * Asserts the mean landmark RMSE over the 300 frames is at most 2 px, no
 * frame lost; then again with automatic acquisition (fm_tracker_start_search,
 * no start input) within 2.5 px, and that tracking makes no heap allocation by construction
 * (the tracker runs in caller memory only). Then the reduced form of
 * make eval's Table 4 (issue 13): a smaller regressor trained on the same
 * office-only setup with fmtrain --relight 8, tracked (face verifier off) on a talk
 * video under the unseen `side` preset (one hard light, the other half of the
 * face in the dark), which a model without relighting loses (about 50 px):
 * no frame lost, within 3.5 x its own error under office and within 12 px
 * (measured: 3.19 px office, 10.02 px side; 6.66 px before the merges of
 * 2026-12-21). Then fmtrain --room-video (test_room_lighting) and
 * --relight-falloff (test_falloff_lighting: the office video under a ramp
 * across the face). Needs
 * $FM_BUILD/bin/fmsynth and fmtrain; writes only under $FM_TMP. */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "face/face.h"
#include "face/procedural.h"
#include "fm.h"
#include "io/motion_csv.h"
#include "io/pts.h"
#include "io/video.h"
#include "test_tool_util.h"

static char g_dir[256], g_bin[256];

/* test_falloff_lighting: the falloff's error under the ramp at most this
 * times the relighting model's without it (measured 2026-12-22: 5.378
 * against 8.639 px, 0.62; office 2.512 against 2.912 px) */
#define RAMP_GAIN 0.8

static void run(const char *cmd) { tt_run(g_dir, cmd); }

/* Tracks the whole video with t, started on frame 0 from the truth's
 * landmarks (search 0) or by fm_tracker_start_search (search 1); returns the
 * mean landmark RMSE over the tracked frames. */
static double track_video_ramp(fm_tracker *t, const char *path, const fmio_csv_table *gt, int search, int ramp,
                               int *lost, double *worst);

static double track_video(fm_tracker *t, const char *path, const fmio_csv_table *gt, int search,
                          int *lost, double *worst)
{
    return track_video_ramp(t, path, gt, search, 0, lost, worst);
}

/* Frame im times a gain falling from 1 to 0.2 across the box [x0, x1] of
 * frame 0's true landmarks, smoothly (1 left of it, 0.2 right of it), into
 * dst: a lamp on the image left, as bench_cv_talking's CV_LIGHT=side. */
static void apply_ramp(const fm_image *im, float x0, float x1, uint8_t *dst)
{
    for (int y = 0; y < im->height; y++)
        for (int x = 0; x < im->width; x++) {
            float u = ((float)x - x0) / (x1 - x0);
            u = u < 0 ? 0 : u > 1 ? 1 : u;
            const float g = 1.0f - 0.8f * u * u * (3 - 2 * u);
            dst[(size_t)y * im->width + x] = (uint8_t)lrintf(g * (float)im->data[(size_t)y * im->stride + x]);
        }
}

/* track_video, with ramp != 0 every frame under apply_ramp first */
static double track_video_ramp(fm_tracker *t, const char *path, const fmio_csv_table *gt, int search, int ramp,
                               int *lost, double *worst)
{
    static uint8_t lit[640 * 480];
    float rx0 = 0, rx1 = 0;
    char err[512];
    int cx0 = fmio_csv_col(gt, "x0");
    ck_assert_int_ge(cx0, 0);
    fmio_source *src;
    ck_assert_int_eq(fmio_source_open(path, NULL, &src, err, sizeof err), FM_OK);
    double sum = 0;
    int frames = 0;
    *lost = 0;
    *worst = 0;
    for (long i = 0; i < gt->n_rows; i++) {
        fmio_frame fr;
        ck_assert_int_eq(fmio_source_next(src, &fr, err, sizeof err), FM_OK);
        ck_assert(!fr.eof);
        fm_image im;
        ck_assert_int_eq(fmio_image_as_fm(&fr.image, &im), FM_OK);
        ck_assert_int_eq(im.width, 640);
        float xy[2 * 68];
        for (int k = 0; k < 2 * 68; k++)
            xy[k] = (float)fmio_csv_get(gt, i, cx0 + k);
        if (ramp) {
            if (i == 0) {
                rx0 = rx1 = xy[0];
                for (int k = 1; k < 68; k++) {
                    rx0 = fminf(rx0, xy[2 * k]);
                    rx1 = fmaxf(rx1, xy[2 * k]);
                }
            }
            ck_assert_int_eq(im.height, 480);
            apply_ramp(&im, rx0, rx1, lit);
            im.data = lit;
            im.stride = im.width;
            im.pixel_step = 1;
        }
        if (i == 0 && search)
            ck_assert_int_eq(fm_tracker_start_search(t, &im), FM_OK);
        else if (i == 0)
            ck_assert_int_eq(fm_tracker_start_landmarks(t, &im, xy, 68), FM_OK);
        fm_result r;
        if (fm_track(t, &im, &r) != FM_OK) {
            (*lost)++;
            continue;
        }
        double s = 0;
        for (int k = 0; k < 68; k++) {
            double dx = r.landmarks[2 * k] - xy[2 * k], dy = r.landmarks[2 * k + 1] - xy[2 * k + 1];
            s += dx * dx + dy * dy;
        }
        double rmse = sqrt(s / 68);
        sum += rmse;
        *worst = rmse > *worst ? rmse : *worst;
        frames++;
    }
    fmio_source_close(src);
    return frames ? sum / frames : INFINITY;
}

/* The model file at path, loaded into memory *mm, and a tracker in memory
 * *tm (both malloc'd, the caller frees them) with the face verifier deciding
 * or not (verify); *model (may be NULL) the model. */
static fm_tracker *load_tracker(const char *path, int verify, void **mm, void **tm, const fm_model **model)
{
    size_t need;
    fm_model *m = tt_load_model(path, mm);
    fm_tracker_config cfg;
    fm_tracker_config_default(&cfg);
    cfg.verify = verify;
    ck_assert_int_eq(fm_tracker_size(m, &cfg, &need), FM_OK);
    *tm = malloc(need);
    fm_tracker *t;
    /* the whole tracker state stays small (docs/runtime.md) */
    ck_assert(need <= 64 * 1024);
    ck_assert_int_eq(fm_tracker_init(*tm, need, m, &cfg, FM_VERSION_NUMBER, &t), FM_OK);
    if (model)
        *model = m;
    return t;
}

/* g_dir and g_bin from FM_TMP and FM_BUILD; with fresh != 0, or when the
 * folder holds no setup yet, (re)make it: the procedural user (face.fmf) and
 * its 60 setup shots under office lighting (setup/). */
static void user_and_setup(int fresh)
{
    const char *tmp = getenv("FM_TMP"), *build = getenv("FM_BUILD");
    snprintf(g_dir, sizeof g_dir, "%s/e2e", tmp ? tmp : "/tmp");
    snprintf(g_bin, sizeof g_bin, "%s/bin", build ? build : "build");
    char cmd[4096], path[1024];
    snprintf(path, sizeof path, "%s/setup/manifest.tsv", g_dir);
    FILE *f = fresh ? NULL : fopen(path, "r");
    if (f) {
        fclose(f);
        return;
    }
    tt_fresh_face(g_dir);
    snprintf(cmd, sizeof cmd, "%s/fmsynth setup --model %s/face.fmf --out %s/setup --gray --seed 1 --identity zero",
             g_bin, g_dir, g_dir);
    run(cmd);
}

START_TEST(test_end_to_end)
{
    char cmd[4096], path[1024], err[512];
    user_and_setup(1);
    snprintf(cmd, sizeof cmd,
             "%s/fmtrain -q --ferns 100 --aug-rot 8 --aug-expr 4 %s/setup %s/model.bin", g_bin,
             g_dir, g_dir);
    run(cmd);
    snprintf(cmd, sizeof cmd,
             "%s/fmsynth video --model %s/face.fmf --out %s/video.y4m --gt %s/gt.csv --frames 300 "
             "--lighting office --background plain --seed 2 --identity zero",
             g_bin, g_dir, g_dir, g_dir);
    run(cmd);

    /* model and tracker, in memory we own */
    snprintf(path, sizeof path, "%s/model.bin", g_dir);
    void *mm, *tm;
    const fm_model *m;
    fm_tracker *t = load_tracker(path, 1, &mm, &tm, &m);
    fm_model_info info;
    fm_model_info_get(m, &info);
    ck_assert_int_eq(info.n_landmarks, 68);
    /* the procedural head's jaw landmarks are silhouette-flagged: fmtrain writes the contour
     * section, so the bound below covers the silhouette output (docs/runtime.md) */
    ck_assert_int_gt(info.n_contour, 0);

    fmio_csv_table gt;
    snprintf(path, sizeof path, "%s/gt.csv", g_dir);
    ck_assert_int_eq(fmio_csv_read(path, &gt, err, sizeof err), FM_OK);
    ck_assert_int_eq(gt.n_rows, 300);
    snprintf(path, sizeof path, "%s/video.y4m", g_dir);
    int lost = 0;
    double worst = 0;
    double mean = track_video(t, path, &gt, 0, &lost, &worst);
    fprintf(stderr, "end to end: from the first frame's landmarks: %d lost, landmark RMSE mean %.3f px, worst frame %.3f px\n",
            lost, mean, worst);
    ck_assert_int_eq(lost, 0);
    ck_assert_msg(mean <= 2.0, "mean landmark RMSE %.3f px > 2 px", mean);
    /* automatic acquisition: no start input at all */
    double mean_s = track_video(t, path, &gt, 1, &lost, &worst);
    fprintf(stderr, "end to end: from fm_tracker_start_search: %d lost, landmark RMSE mean %.3f px, worst frame %.3f px\n",
            lost, mean_s, worst);
    ck_assert_int_eq(lost, 0);
    ck_assert_msg(mean_s <= 2.5, "mean landmark RMSE %.3f px > 2.5 px after the search", mean_s);
    fmio_csv_table_free(&gt);
    free(tm);
    free(mm);
}
END_TEST

/* Renders a 100-frame talk video under the lighting preset (the same motion
 * seed for every preset) and tracks it: the mean landmark RMSE. */
static void render_talk(const char *light, fmio_csv_table *gt, char *video, size_t video_size)
{
    char cmd[4096], path[1024], err[512];
    snprintf(cmd, sizeof cmd,
             "%s/fmsynth video --model %s/face.fmf --out %s/talk_%s.y4m --gt %s/talk_%s.csv "
             "--frames 100 --lighting %s --background plain --seed 3 --identity zero",
             g_bin, g_dir, g_dir, light, g_dir, light, light);
    run(cmd);
    snprintf(path, sizeof path, "%s/talk_%s.csv", g_dir, light);
    ck_assert_int_eq(fmio_csv_read(path, gt, err, sizeof err), FM_OK);
    snprintf(video, video_size, "%s/talk_%s.y4m", g_dir, light);
}

static double track_lighting(fm_tracker *t, const char *light, int *lost)
{
    char path[1024];
    fmio_csv_table gt;
    render_talk(light, &gt, path, sizeof path);
    double worst;
    double mean = track_video(t, path, &gt, 0, lost, &worst);
    fprintf(stderr, "unseen lighting: talk under %s: %d lost, landmark RMSE mean %.3f px, worst frame %.3f px\n",
            light, *lost, mean, worst);
    fmio_csv_table_free(&gt);
    return mean;
}

/* the small relighting model of test_unseen_lighting and test_room_lighting */
#define E2E_RELIGHT "--stages 4 --ferns 60 --aug-rot 8 --aug-expr 4 --relight 8 --pair-dist 0.3"

START_TEST(test_unseen_lighting)
{
    char cmd[4096], path[1024];
    user_and_setup(0); /* the setup of test_end_to_end when it ran first */
    snprintf(cmd, sizeof cmd,
             "%s/fmtrain -q " E2E_RELIGHT " %s/setup %s/model_rl.bin", g_bin, g_dir, g_dir);
    run(cmd);
    void *mm, *tm;
    snprintf(path, sizeof path, "%s/model_rl.bin", g_dir);
    /* the regressor's robustness to the light, without the face verifier:
     * trained on the shots with relit copies among them, it still rejects
     * the true face under side light on 37 of these 100 frames (2026-12-21;
     * a known limit, docs/runtime.md), which would count as lost here */
    fm_tracker *t = load_tracker(path, 0, &mm, &tm, NULL);
    int lost_seen, lost_side;
    double seen = track_lighting(t, "office", &lost_seen);
    double side = track_lighting(t, "side", &lost_side);
    ck_assert_int_eq(lost_seen, 0);
    ck_assert_int_eq(lost_side, 0);
    /* a regression guard, not the target (1.5 x): with close pairs
     * (--pair-dist 0.3, docs/training.md "Log-intensity features and close
     * pairs") measured 6.29 px under side against 2.65 px under office
     * (2.4 x); relighting alone gave 10.02 against 3.19 px (3.1 x), and a
     * model without relighting loses this video (about 50 px) */
    ck_assert_msg(side <= 3.0 * seen && side <= 8.0,
                  "under side %.3f px, office %.3f px: more than 3 x or 8 px", side, seen);
    free(tm);
    free(mm);
}
END_TEST

/* The setup and model_rl.bin of test_unseen_lighting (made here when that
 * test has not run first). */
static void relight_setup_and_model(void)
{
    char cmd[4096], path[1024];
    user_and_setup(0);
    snprintf(path, sizeof path, "%s/model_rl.bin", g_dir);
    FILE *f = fopen(path, "rb");
    if (f)
        fclose(f);
    else {
        snprintf(cmd, sizeof cmd, "%s/fmtrain -q " E2E_RELIGHT " %s/setup %s/model_rl.bin", g_bin, g_dir, g_dir);
        run(cmd);
    }
}

/* A model with an option against the relighting model without it: no frame
 * lost by the new one (lost[1] under the light, lost[3] under office), its
 * error under the light at most gain times the old one's, under office at
 * most 1.25 times. */
static void check_gain(const char *what, const int lost[4], double light_new, double light_old, double gain,
                       double office_new, double office_old)
{
    ck_assert_msg(lost[1] == 0 && lost[3] == 0, "%s: %d and %d frames lost", what, lost[1], lost[3]);
    ck_assert_msg(light_new <= gain * light_old, "%s: %.3f px, %.3f without", what, light_new, light_old);
    ck_assert_msg(office_new <= 1.25 * office_old, "%s: office %.3f px, %.3f without", what, office_new, office_old);
}

/* fmtrain --room-video: the room's light read from a clip filmed under it
 * (side light, another clip than the scored video) and tracked by the
 * relighting model; a quarter of the copies near that light. The talk video
 * under side must then track better than with the relighting model alone,
 * and office not much worse. */
START_TEST(test_room_lighting)
{
    char cmd[4096], path[1024], err[512];
    relight_setup_and_model();
    /* the room clip: 60 frames of talk under side (another motion seed than
     * the scored video), started from its first frame's true landmarks */
    snprintf(cmd, sizeof cmd,
             "%s/fmsynth video --model %s/face.fmf --out %s/room.y4m --gt %s/room_gt.csv --frames 60 "
             "--motion talk --lighting side --background plain --seed 4 --identity zero",
             g_bin, g_dir, g_dir, g_dir);
    run(cmd);
    fmio_csv_table gt;
    snprintf(path, sizeof path, "%s/room_gt.csv", g_dir);
    ck_assert_int_eq(fmio_csv_read(path, &gt, err, sizeof err), FM_OK);
    float first[2 * 68];
    for (int k = 0; k < 68; k++) {
        char cx[16], cy[16];
        snprintf(cx, sizeof cx, "x%d", k);
        snprintf(cy, sizeof cy, "y%d", k);
        first[2 * k] = (float)fmio_csv_get(&gt, 0, fmio_csv_col(&gt, cx));
        first[2 * k + 1] = (float)fmio_csv_get(&gt, 0, fmio_csv_col(&gt, cy));
    }
    snprintf(path, sizeof path, "%s/room_first.pts", g_dir);
    ck_assert_msg(fmio_pts_write(path, first, 68, err, sizeof err) == FM_OK, "%s", err);
    fmio_csv_table_free(&gt);
    snprintf(cmd, sizeof cmd,
             "%s/fmtrack --model %s/model_rl.bin --init-pts %s/room_first.pts --csv %s/room_track.csv --quiet "
             "%s/room.y4m",
             g_bin, g_dir, g_dir, g_dir, g_dir);
    run(cmd);
    snprintf(cmd, sizeof cmd,
             "%s/fmtrain -q " E2E_RELIGHT " --room-video %s/room.y4m --room-track %s/room_track.csv %s/setup "
             "%s/model_room.bin",
             g_bin, g_dir, g_dir, g_dir, g_dir);
    run(cmd);
    /* a CSV that is not a track (the clip's truth has no status column) is
     * refused, naming it, and no model is written */
    snprintf(cmd, sizeof cmd,
             "%s/fmtrain -q " E2E_RELIGHT " --room-video %s/room.y4m --room-track %s/room_gt.csv %s/setup "
             "%s/model_bad.bin > %s/room_bad.txt 2>&1",
             g_bin, g_dir, g_dir, g_dir, g_dir, g_dir);
    ck_assert_int_ne(system(cmd), 0);
    snprintf(path, sizeof path, "%s/room_bad.txt", g_dir);
    char *msg = tt_slurp(path);
    ck_assert_msg(strstr(msg, "room_gt.csv") && strstr(msg, "no 'frame' or 'status' column"), "%s", msg);
    free(msg);
    snprintf(path, sizeof path, "%s/model_bad.bin", g_dir);
    ck_assert_ptr_null(fopen(path, "rb"));
    void *mm, *tm, *mm2, *tm2;
    snprintf(path, sizeof path, "%s/model_rl.bin", g_dir);
    fm_tracker *rl = load_tracker(path, 0, &mm, &tm, NULL);
    snprintf(path, sizeof path, "%s/model_room.bin", g_dir);
    fm_tracker *room = load_tracker(path, 0, &mm2, &tm2, NULL);
    int lost[4];
    const double side_rl = track_lighting(rl, "side", &lost[0]), side_room = track_lighting(room, "side", &lost[1]);
    const double office_rl = track_lighting(rl, "office", &lost[2]);
    const double office_room = track_lighting(room, "office", &lost[3]);
    fprintf(stderr, "room lighting: talk under side %.3f px (relighting alone %.3f), office %.3f (%.3f)\n", side_room,
            side_rl, office_room, office_rl);
    check_gain("under side with the room's light", lost, side_room, side_rl, 0.8, office_room, office_rl);
    free(tm);
    free(mm);
    free(tm2);
    free(mm2);
}
END_TEST

/* fmtrain --relight-falloff (docs/training.md, "Light falloff"): the talk
 * video under office light, darkened across the face by a ramp (a lamp on
 * one side: a smooth gain, which the directional relighting does not make).
 * The relighting model with the falloff must track it much better than
 * without, and office about as well. */
START_TEST(test_falloff_lighting)
{
    char cmd[4096], path[1024];
    relight_setup_and_model();
    snprintf(cmd, sizeof cmd, "%s/fmtrain -q " E2E_RELIGHT " --relight-falloff 1.5 %s/setup %s/model_rlf.bin", g_bin,
             g_dir, g_dir);
    run(cmd);
    fmio_csv_table gt;
    render_talk("office", &gt, path, sizeof path); /* the ramp is applied per frame below */
    void *mm, *tm, *mm2, *tm2;
    char mp[1024];
    snprintf(mp, sizeof mp, "%s/model_rl.bin", g_dir);
    fm_tracker *rl = load_tracker(mp, 0, &mm, &tm, NULL);
    snprintf(mp, sizeof mp, "%s/model_rlf.bin", g_dir);
    fm_tracker *rlf = load_tracker(mp, 0, &mm2, &tm2, NULL);
    int lost[4];
    double worst[4];
    const double ramp_rl = track_video_ramp(rl, path, &gt, 0, 1, &lost[0], &worst[0]);
    const double ramp_rlf = track_video_ramp(rlf, path, &gt, 0, 1, &lost[1], &worst[1]);
    const double office_rl = track_video_ramp(rl, path, &gt, 0, 0, &lost[2], &worst[2]);
    const double office_rlf = track_video_ramp(rlf, path, &gt, 0, 0, &lost[3], &worst[3]);
    fprintf(stderr,
            "falloff: talk under the ramp %.3f px, %d lost (without the falloff %.3f, %d lost); office %.3f (%.3f)\n",
            ramp_rlf, lost[1], ramp_rl, lost[0], office_rlf, office_rl);
    fmio_csv_table_free(&gt);
    check_gain("under the ramp with the falloff", lost, ramp_rlf, ramp_rl, RAMP_GAIN, office_rlf, office_rl);
    free(tm);
    free(mm);
    free(tm2);
    free(mm2);
}
END_TEST

static Suite *e2e_suite(void)
{
    Suite *s = suite_create("model_e2e");
    TCase *tc = tcase_create("e2e");
    tcase_set_timeout(tc, 300);
    tcase_add_test(tc, test_end_to_end);
    tcase_add_test(tc, test_unseen_lighting);
    tcase_add_test(tc, test_room_lighting);
    tcase_add_test(tc, test_falloff_lighting);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(e2e_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed == 0 ? EXIT_SUCCESS : EXIT_FAILURE;
}
