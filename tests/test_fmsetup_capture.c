/* Check suite: fmsetup capture (issue 15), the setup protocol's shots from
 * a file-backed source standing in for the camera, as a user runs it.
 *
 * main() writes the procedural head (fmface synth) and renders a 60-frame fmsynth video of
 * it (320x240). The capture takes shot k from frame k (countdown 0); the
 * shots' .pts come from the video's ground truth of those frames (in a
 * build with dlib `fmsetup label` would place them: test_fmsetup tests
 * that), and fmtrain trains a small model on the directory as written. A
 * second pass under another lighting tag with a countdown of 0.1 s skips 3
 * frames per shot (30 fps) and runs out of video after 15 shots: the
 * manifest keeps the first pass and gets those 15. Then the bad inputs.
 * Writes only under $FM_TMP/fmsetup_capture. */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <sys/stat.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>

#include "check_main.h"
#include "io/motion_csv.h"
#include "io/pts.h"
#include "io/setup.h"
#include "test_tool_util.h"

#define W 320
#define H 240
#define N_FRAMES 60
#define TRAIN_OPTS "-q --stages 3 --ferns 30 --points 80 --aug-grid 4 --aug-rot 2 --aug-expr 1"

static char g_bin[256], g_tmp[256], g_video[512], g_gt[512], g_face[512];
static int g_ready;

static int run(const char *tag, const char *cmd)
{
    char full[8192];
    snprintf(full, sizeof full, "%s >%s/%s.out 2>%s/%s.err", cmd, g_tmp, tag, g_tmp, tag);
    int rc = system(full);
    return rc == -1 || !WIFEXITED(rc) ? -1 : WEXITSTATUS(rc);
}

static char *slurp(const char *tag, const char *ext)
{
    char p[640];
    snprintf(p, sizeof p, "%s/%s.%s", g_tmp, tag, ext);
    return tt_slurp(p);
}

/* Manifest rows (lines after the header). */
static int manifest_rows(const char *dir)
{
    char p[640];
    snprintf(p, sizeof p, "%s/manifest.tsv", dir);
    char *m = tt_slurp(p);
    ck_assert_ptr_nonnull(m);
    int n = -1;
    for (char *c = m; *c; c++)
        n += *c == '\n';
    free(m);
    return n;
}

START_TEST(test_capture_then_train)
{
    ck_assert_msg(g_ready, "fixture rendering failed (see %s/fixture.err)", g_tmp);
    char dir[600], cmd[4096], err[1024];
    snprintf(dir, sizeof dir, "%s/cap", g_tmp);
    snprintf(cmd, sizeof cmd, "rm -rf '%s' && %s/fmsetup capture %s --source %s --model %s "
             "--countdown 0", dir, g_bin, dir, g_video, g_face);
    ck_assert_int_eq(run("capture", cmd), 0);
    char *o = slurp("capture", "out");
    /* the plain-language instruction of every shot, in protocol order */
    ck_assert_msg(o && strstr(o, "[ 1/60] Relaxed, neutral face; look straight into the camera.") &&
                      strstr(o, "[16/60] Open your mouth wide; look straight into the camera.") &&
                      strstr(o, "[60/60] Wink"),
                  "%s", o ? o : "(none)");
    free(o);
    ck_assert_int_eq(manifest_rows(dir), 60);

    /* The setup directory as fmtrain reads it, with the requested
     * expression of each shot in the face model's names. */
    fmio_setup s;
    ck_assert_int_eq(fmio_setup_read_flags(dir, FMIO_SETUP_NO_LANDMARKS, &s, err, sizeof err), FM_OK);
    ck_assert_int_eq(s.n_shots, 60);
    ck_assert_str_eq(s.shots[0].image, "shot00_neutral_room.png");
    ck_assert_int_eq(s.shots[0].prior, FMIO_PRIOR_NEUTRAL);
    ck_assert_str_eq(s.shots[15].image, "shot15_mouth_open_room.png");
    ck_assert_int_eq(s.shots[15].prior, FMIO_PRIOR_WEIGHTS);
    ck_assert_int_eq(s.shots[15].n_weights, 1);
    ck_assert_str_eq(s.shots[15].weights[0].name, "jawOpen");
    ck_assert_str_eq(s.shots[59].lighting, "room");

    /* Shot k is frame k: each image is the video's frame, and its truth
     * landmarks become the shot's .pts. */
    fmio_csv_table gt;
    ck_assert_int_eq(fmio_csv_read(g_gt, &gt, err, sizeof err), FM_OK);
    int x0 = fmio_csv_col(&gt, "x0");
    ck_assert_int_ge(x0, 0);
    int nl = (gt.n_cols - x0) / 2;
    float *xy = malloc(sizeof(float) * 2 * (size_t)nl);
    for (int i = 0; i < s.n_shots; i++) {
        for (int k = 0; k < 2 * nl; k++)
            xy[k] = (float)fmio_csv_get(&gt, i, x0 + k);
        ck_assert_int_eq(fmio_pts_write(s.shots[i].pts_path, xy, nl, err, sizeof err), FM_OK);
    }
    free(xy);
    fmio_image im;
    ck_assert_int_eq(fmio_setup_load_image(&s, 59, FMIO_RGB, &im, err, sizeof err), FM_OK);
    ck_assert_int_eq(im.width, W);
    ck_assert_int_eq(im.height, H);
    fmio_image_free(&im);
    fmio_csv_table_free(&gt);
    fmio_setup_free(&s);

    snprintf(cmd, sizeof cmd, "%s/fmtrain %s %s %s/model.bin", g_bin, TRAIN_OPTS, dir, dir);
    int rc = run("train", cmd);
    char *e = slurp("train", "err");
    ck_assert_msg(rc == 0, "fmtrain failed (%d): %s", rc, e ? e : "");
    free(e);
    char path[700];
    void *mem;
    snprintf(path, sizeof path, "%s/model.bin", dir);
    fm_model *m = tt_load_model(path, &mem);
    fm_model_info info;
    fm_model_info_get(m, &info);
    ck_assert_int_eq(info.image_width, W);
    ck_assert_int_eq(info.image_height, H);
    free(mem);

    /* Another lighting pass: the first pass stays, the new rows are added.
     * 0.1 s at 30 fps skips 3 frames a shot: 60 frames give 15 shots. */
    snprintf(cmd, sizeof cmd, "%s/fmsetup capture %s --source %s --countdown 0.1 --lighting dim -q",
             g_bin, dir, g_video);
    ck_assert_int_eq(run("pass2", cmd), 1);
    e = slurp("pass2", "err");
    ck_assert_msg(e && strstr(e, "ended after 15 of 60 shots"), "%s", e ? e : "");
    free(e);
    ck_assert_int_eq(manifest_rows(dir), 75);
    ck_assert_int_eq(fmio_setup_read_flags(dir, FMIO_SETUP_NO_LANDMARKS, &s, err, sizeof err), FM_OK);
    ck_assert_str_eq(s.shots[60].image, "shot00_neutral_dim.png");
    ck_assert_str_eq(s.shots[60].lighting, "dim");
    fmio_setup_free(&s);

    /* Recapturing a shot replaces its row and drops its stale .pts. */
    snprintf(cmd, sizeof cmd, "%s/fmsetup capture %s --source %s --countdown 0 -q", g_bin, dir,
             g_video);
    ck_assert_int_eq(run("pass3", cmd), 0);
    ck_assert_int_eq(manifest_rows(dir), 75);
    snprintf(path, sizeof path, "%s/shot00_neutral_room.pts", dir);
    FILE *f = fopen(path, "r");
    ck_assert_msg(f == NULL, "%s survived the recapture of its image", path);
}
END_TEST

START_TEST(test_capture_bad_inputs)
{
    ck_assert_msg(g_ready, "fixture rendering failed (see %s/fixture.err)", g_tmp);
    char cmd[4096];
    snprintf(cmd, sizeof cmd, "%s/fmsetup capture %s/b1 --source %s --model %s --lighting 'a/b'",
             g_bin, g_tmp, g_video, g_face);
    ck_assert_int_eq(run("badtag", cmd), 2);
    snprintf(cmd, sizeof cmd, "%s/fmsetup capture %s/b1 --source %s --model %s --countdown -1",
             g_bin, g_tmp, g_video, g_face);
    ck_assert_int_eq(run("badcount", cmd), 2);
    snprintf(cmd, sizeof cmd, "%s/fmsetup capture %s/b1 --model %s", g_bin, g_tmp, g_face);
    ck_assert_int_eq(run("nosource", cmd), 2);
    snprintf(cmd, sizeof cmd, "%s/fmsetup capture %s/b2 --source %s", g_bin, g_tmp, g_video);
    ck_assert_int_eq(run("nomodel", cmd), 1);
    char *e = slurp("nomodel", "err");
    ck_assert_msg(e && strstr(e, "needs the face model (--model FILE)"), "%s", e ? e : "");
    free(e);
    snprintf(cmd, sizeof cmd, "%s/fmsetup capture %s/b3 --source %s/none.y4m --model %s", g_bin,
             g_tmp, g_tmp, g_face);
    ck_assert_int_eq(run("nofile", cmd), 1);
    e = slurp("nofile", "err");
    ck_assert_msg(e && strstr(e, "none.y4m"), "%s", e ? e : "");
    free(e);
    /* a source that cannot be opened leaves no directory behind, and neither
     * does a face model that cannot be read */
    char path[2048];
    struct stat sb;
    snprintf(path, sizeof path, "%s/b3", g_tmp);
    ck_assert_msg(stat(path, &sb) != 0, "%s was left behind by a failed capture", path);
    snprintf(cmd, sizeof cmd, "%s/fmsetup capture %s/b4 --source %s --model %s/none.fmf", g_bin, g_tmp,
             g_video, g_tmp);
    ck_assert_int_eq(run("nofmf", cmd), 1);
    e = slurp("nofmf", "err");
    ck_assert_msg(e && strstr(e, "none.fmf"), "%s", e ? e : "");
    free(e);
    snprintf(path, sizeof path, "%s/b4", g_tmp);
    ck_assert_msg(stat(path, &sb) != 0, "%s was left behind by a failed capture", path);
}
END_TEST

int main(void)
{
    snprintf(g_bin, sizeof g_bin, "%s/bin", check_env_or("FM_BUILD", "build"));
    snprintf(g_tmp, sizeof g_tmp, "%s/fmsetup_capture", check_env_or("FM_TMP", "/tmp"));
    snprintf(g_face, sizeof g_face, "%s/face.fmf", g_tmp);
    snprintf(g_video, sizeof g_video, "%s/video.y4m", g_tmp);
    snprintf(g_gt, sizeof g_gt, "%s/gt.csv", g_tmp);
    /* The video is rendered by fmsynth in its own process: no GL in this
     * runner before srunner_run_all forks the tests. */
    char cmd[4096];
    snprintf(cmd, sizeof cmd, "rm -rf '%s' && mkdir -p '%s'", g_tmp, g_tmp);
    int ok = system(cmd) == 0;
    snprintf(cmd, sizeof cmd, "%s/fmface synth %s && %s/fmsynth video --model %s --out %s --gt %s --frames %d "
             "--size %dx%d --seed 21 --identity zero --motion sweep --color",
             g_bin, g_face, g_bin, g_face, g_video, g_gt, N_FRAMES, W, H);
    g_ready = ok && run("fixture", cmd) == 0;
    Suite *s = suite_create("fmsetup_capture");
    TCase *tc = tcase_create("capture");
    tcase_set_timeout(tc, 600);
    tcase_add_test(tc, test_capture_then_train);
    tcase_add_test(tc, test_capture_bad_inputs);
    suite_add_tcase(s, tc);
    return check_run_suite(s);
}
