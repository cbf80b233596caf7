/* Check suite: robustness to the background (docs/training.md, "Backgrounds").
 *
 * The user's setup shots and the video tracked later do not share a
 * background. With fmsynth setup's default (--background mixed: each shot on
 * its own background) a small model tracks videos on backgrounds the setup
 * never had: fmface synth -> fmsynth setup (320x240, defaults) -> fmtrain
 * (small) -> fmsynth video (textured, cluttered; other seeds) -> fmtrack
 * --init-pts -> fmeval compare --format json. The old default (a plain setup)
 * fails these bounds on this configuration (cluttered video: 3.95 px mean,
 * 5.82 px worst frame; the mixed setup: 1.68 / 2.34 px).
 * Rendering happens in the tools' processes only. */
#include <check.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>

#include "face/face.h"
#include "face/procedural.h"
#include "io/motion_csv.h"

#define SIZE "320x240"
#define FRAMES 40

static const char *env_or(const char *name, const char *dflt)
{
    const char *v = getenv(name);
    return v && *v ? v : dflt;
}

static char g_dir[512];

static int run(const char *cmd)
{
    char full[4096];
    snprintf(full, sizeof full, "%s >>%s/log.txt 2>&1", cmd, g_dir);
    int rc = system(full);
    return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

static char *slurp(const char *path)
{
    FILE *fp = fopen(path, "rb");
    if (!fp)
        return NULL;
    fseek(fp, 0, SEEK_END);
    long n = ftell(fp);
    fseek(fp, 0, SEEK_SET);
    char *b = calloc((size_t)n + 1, 1);
    if (b && fread(b, 1, (size_t)n, fp) != (size_t)n) {
        free(b);
        b = NULL;
    }
    fclose(fp);
    return b;
}

/* The value after "key": in fmeval's JSON line; -1 when missing. */
static double json_num(const char *json, const char *key)
{
    char k[64];
    snprintf(k, sizeof k, "\"%s\": ", key);
    const char *p = strstr(json, k);
    return p ? strtod(p + strlen(k), NULL) : -1;
}

/* The first ground-truth row's landmarks as an ibug .pts file. */
static void first_row_pts(const char *csv_path, const char *pts_path)
{
    char err[512];
    fmio_csv_table t;
    ck_assert_msg(fmio_csv_read(csv_path, &t, err, sizeof err) == FM_OK, "%s", err);
    int c = fmio_csv_col(&t, "x0"), n = 0;
    ck_assert(c >= 0);
    char name[32];
    for (;; n++) {
        snprintf(name, sizeof name, "x%d", n);
        if (fmio_csv_col(&t, name) < 0)
            break;
    }
    ck_assert_int_gt(n, 0);
    FILE *f = fopen(pts_path, "w");
    ck_assert(f != NULL);
    fprintf(f, "version: 1\nn_points: %d\n{\n", n);
    for (int k = 0; k < n; k++)
        fprintf(f, "%.4f %.4f\n", fmio_csv_get(&t, 0, c + 2 * k), fmio_csv_get(&t, 0, c + 2 * k + 1));
    fprintf(f, "}\n");
    ck_assert_int_eq(fclose(f), 0);
    fmio_csv_table_free(&t);
}

START_TEST(test_unseen_backgrounds)
{
    snprintf(g_dir, sizeof g_dir, "%s/background", env_or("FM_TMP", "/tmp"));
    mkdir(g_dir, 0777);
    const char *bin = env_or("FM_BUILD", "build");
    char err[512], head[600], cmd[3000], path[700];
    fmf_face f;
    fmf_face_init(&f);
    ck_assert_msg(fmf_face_synth(&f, 1, err, sizeof err) == FM_OK, "%s", err);
    snprintf(head, sizeof head, "%s/head.fmf", g_dir);
    ck_assert_msg(fmf_face_write(&f, head, err, sizeof err) == FM_OK, "%s", err);
    fmf_face_free(&f);

    /* The setup with fmsynth's default background. */
    snprintf(cmd, sizeof cmd,
             "rm -rf %s/setup && %s/bin/fmsynth setup --model %s --out %s/setup --size " SIZE
             " --gray --seed 2 --identity zero",
             g_dir, bin, head, g_dir);
    ck_assert_msg(run(cmd) == 0, "fmsynth setup failed (see %s/log.txt)", g_dir);
    snprintf(path, sizeof path, "%s/setup/truth.txt", g_dir);
    char *truth = slurp(path);
    ck_assert_msg(truth && strstr(truth, "\nbackground = mixed\n"), "setup default is not mixed");
    free(truth);
    snprintf(cmd, sizeof cmd,
             "%s/bin/fmtrain --stages 5 --points 150 --ferns 80 --depth 4 --beta 100 "
             "--aug-rot 4 --aug-expr 2 --threads 2 %s/setup %s/model.bin",
             bin, g_dir, g_dir);
    ck_assert_msg(run(cmd) == 0, "fmtrain failed (see %s/log.txt)", g_dir);

    static const char *const bgs[] = {"textured", "cluttered"};
    double sum_mean = 0, worst = 0;
    for (int b = 0; b < 2; b++) {
        snprintf(cmd, sizeof cmd,
                 "%s/bin/fmsynth video --model %s --out %s/%s.y4m --gt %s/%s.csv --frames %d "
                 "--size " SIZE " --seed 11 --identity zero --background %s",
                 bin, head, g_dir, bgs[b], g_dir, bgs[b], FRAMES, bgs[b]);
        ck_assert_msg(run(cmd) == 0, "fmsynth video failed (see %s/log.txt)", g_dir);
        char csv[700], pts[700];
        snprintf(csv, sizeof csv, "%s/%s.csv", g_dir, bgs[b]);
        snprintf(pts, sizeof pts, "%s/%s.pts", g_dir, bgs[b]);
        first_row_pts(csv, pts);
        snprintf(cmd, sizeof cmd,
                 "%s/bin/fmtrack --model %s/model.bin --init-pts %s %s/%s.y4m --csv %s/%s_track.csv "
                 "--landmarks --quiet",
                 bin, g_dir, pts, g_dir, bgs[b], g_dir, bgs[b]);
        ck_assert_msg(run(cmd) == 0, "fmtrack failed (see %s/log.txt)", g_dir);
        snprintf(cmd, sizeof cmd,
                 "{ %s/bin/fmeval compare %s %s/%s_track.csv --format json >%s/%s_eval.json; }", bin,
                 csv, g_dir, bgs[b], g_dir, bgs[b]);
        ck_assert_msg(run(cmd) == 0, "fmeval failed (see %s/log.txt)", g_dir);
        snprintf(path, sizeof path, "%s/%s_eval.json", g_dir, bgs[b]);
        char *js = slurp(path);
        ck_assert(js != NULL);
        double frames = json_num(js, "frames"), lost = json_num(js, "lost");
        double mean = json_num(js, "rmse_mean_px"), mx = json_num(js, "rmse_max_px");
        free(js);
        printf("test_background: mixed setup -> %s video: %g frames, %g lost, RMSE mean %.3f px, "
               "max %.3f px\n",
               bgs[b], frames, lost, mean, mx);
        ck_assert_int_eq((int)frames, FRAMES);
        ck_assert_msg(lost == 0, "%s: %g frames lost", bgs[b], lost);
        ck_assert_msg(mean > 0 && mean < 2.5, "%s: RMSE mean %g px", bgs[b], mean);
        sum_mean += mean;
        worst = mx > worst ? mx : worst;
    }
    ck_assert_msg(sum_mean / 2 < 2.0, "RMSE mean over the two videos %g px", sum_mean / 2);
    ck_assert_msg(worst < 4.5, "worst frame %g px", worst);
}
END_TEST

static Suite *background_suite(void)
{
    Suite *s = suite_create("background");
    TCase *tc = tcase_create("background");
    tcase_set_timeout(tc, 240);
    tcase_add_test(tc, test_unseen_backgrounds);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(background_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
