/* Check suite: fmsetup label, the automatic landmarks of setup shots
 * (issue 14), run as a user runs it.
 *
 * main() renders, once, the procedural head's 60-shot setup at 320x240 with
 * fmsynth (the jaw truth on the face's outline, --contour-truth, as a
 * labeller clicks it and as the 68-point predictor places it) and a 40-frame
 * test video of the same face. The tests that need the detector (builds
 * with dlib, tools/detect) print "skipped" and pass in builds without it;
 * the usage and map-file errors are checked in every build.
 *
 * With dlib: a copy of the setup without its .pts is labelled by fmsetup;
 * the automatic landmarks are compared with the truth per point group
 * (jaw, brows, nose, eyes, mouth: printed, each mean asserted); then a small
 * model is trained (fmtrain as test_fmtrack's) on the automatic and on the
 * true landmarks and both track the video from its first frame's true
 * landmarks: the automatic one's landmark RMS is printed beside the true
 * one's and bounded (see test_model_on_auto_labels for what the bound is).
 * Then the correction list: a shot with no face (a blank image: exit 3, no
 * .pts written), an existing wrong .pts (kept, named as suspect) and
 * --force (replaced). Writes only under $FM_TMP/fmsetup. */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>

#include "check_main.h"
#include "detect/detect.h"
#include "face/face.h"
#include "face/procedural.h"
#include "io/image.h"
#include "io/motion_csv.h"
#include "io/pts.h"
#include "io/setup.h"
#include "test_tool_util.h"

#define W 320
#define H 240
#define N_FRAMES 40
#define NL 68
/* fmtrain options of the small model (test_fmtrack.c's) */
#define TRAIN_OPTS "-q --stages 5 --ferns 60 --points 120 --aug-grid 8 --aug-rot 4 --aug-expr 2"

static char g_bin[256], g_tmp[256], g_truth[512], g_auto[512], g_video[512], g_gt[512];
static char g_calface[512], g_cal[512];
static char g_chain_err[2048];
static int g_ready;

/* The iBUG point groups the errors are reported for. */
static const struct {
    const char *name;
    int first, last; /* inclusive */
    double max_px;   /* the asserted bound on the group's mean error */
    double max_cal_px; /* the same after fmsetup calibrate's calibration */
} g_groups[] = {
    /* Bounds: about 1.4x the means measured on another seed (3) of this
     * setup (jaw 6.6, brows 3.6, nose 1.8, eyes 2.6, mouth 2.8 px): the
     * predictor's own error on this rendered head, at 320x240 where the
     * face is about 100 px tall. Calibrated: about 1.4x the larger mean
     * of setup seeds 31 and 41 (jaw 2.77 / 2.43, brows 1.45 / 1.26, nose
     * 0.89 / 0.80, eyes 1.29 / 1.18, mouth 1.28 / 1.18 px). */
    {"jaw", 0, 16, 9.5, 3.9},
    {"brows", 17, 26, 5.0, 2.0},
    {"nose", 27, 35, 3.0, 1.25},
    {"eyes", 36, 47, 4.0, 1.8},
    {"mouth", 48, 67, 4.0, 1.8},
};
#define N_GROUPS (int)(sizeof g_groups / sizeof g_groups[0])
/* Calibrated labels are at most this fraction of the uncalibrated ones'
 * mean error (0.44 and 0.38 on setup seeds 31 and 41). */
#define CAL_GAIN 0.7
/* The bound on the tracked error of the model on calibrated automatic
 * labels over the one on true labels (test_model_on_auto_labels, which
 * says where it comes from; the goal is 1.3). */
#define MAX_RATIO 1.3

static int sh(const char *cmd)
{
    int rc = system(cmd);
    return rc == -1 || !WIFEXITED(rc) ? -1 : WEXITSTATUS(rc);
}

/* Runs a command with its output in FM_TMP/fmsetup/TAG.out/.err; exit status. */
static int run_tagged(const char *tag, const char *cmd)
{
    char full[8192];
    snprintf(full, sizeof full, "%s >%s/%s.out 2>%s/%s.err", cmd, g_tmp, tag, g_tmp, tag);
    return sh(full);
}

static char *slurp_tagged(const char *tag, const char *ext)
{
    char p[640];
    snprintf(p, sizeof p, "%s/%s.%s", g_tmp, tag, ext);
    return tt_slurp(p);
}

/* The end of a long tool output, for assertion messages (Check's are short). */
static const char *tail(const char *s)
{
    size_t n = s ? strlen(s) : 0;
    return !s ? "(none)" : n > 400 ? s + n - 400 : s;
}

static int chain(const char *what, const char *cmd)
{
    if (run_tagged("chain", cmd) == 0)
        return 0;
    char *e = slurp_tagged("chain", "err");
    snprintf(g_chain_err, sizeof g_chain_err, "%s failed: %s\n%s", what, cmd, e ? e : "");
    free(e);
    return -1;
}

static void build_chain(void)
{
    char cmd[4096], face[512], err[512];
    snprintf(face, sizeof face, "%s/face.fmf", g_tmp);
    snprintf(g_truth, sizeof g_truth, "%s/truth", g_tmp);
    snprintf(g_auto, sizeof g_auto, "%s/auto", g_tmp);
    snprintf(g_video, sizeof g_video, "%s/video.y4m", g_tmp);
    snprintf(g_gt, sizeof g_gt, "%s/gt.csv", g_tmp);
    snprintf(g_calface, sizeof g_calface, "%s/calface.fmf", g_tmp);
    snprintf(g_cal, sizeof g_cal, "%s/cal.txt", g_tmp);
    remove(g_cal); /* made by the first test that needs it (need_calibration) */
    /* The user's head (seed 3) and the one the calibration is rendered from
     * (seed 5: another texture; the calibration's identities are random,
     * the user's is zero): never the user's own face. */
    for (int pass = 0; pass < 2; pass++) {
        fmf_face head;
        fmf_face_init(&head);
        fm_status st = fmf_face_synth(&head, pass ? 5 : 3, err, sizeof err);
        if (st == FM_OK)
            st = fmf_face_write(&head, pass ? g_calface : face, err, sizeof err);
        fmf_face_free(&head);
        if (st) {
            snprintf(g_chain_err, sizeof g_chain_err, "procedural head: %s", err);
            return;
        }
    }
    /* Seeds 11 and 12: not seed 3, on which the bounds above were measured,
     * nor seed 7, on which the detector's threshold was chosen. */
    snprintf(cmd, sizeof cmd,
             "rm -rf '%s' && %s/fmsynth setup --model %s --out %s --size %dx%d --seed 11 "
             "--identity zero --contour-truth",
             g_truth, g_bin, face, g_truth, W, H);
    if (chain("fmsynth setup", cmd))
        return;
    snprintf(cmd, sizeof cmd,
             "%s/fmsynth video --model %s --out %s --gt %s --frames %d --size %dx%d --seed 12 "
             "--identity zero --contour-truth",
             g_bin, face, g_video, g_gt, N_FRAMES, W, H);
    if (chain("fmsynth video", cmd))
        return;
    g_ready = 1;
}

#define NEED_CHAIN() ck_assert_msg(g_ready, "setup chain: %s", g_chain_err)

/* The detector-to-face-model calibration (fmsetup calibrate) of the
 * procedural head, learned on renders of the seed-5 head with random
 * identities, poses and expressions under the setup's lighting (office),
 * made once by the first test that needs it (the tests run one after the
 * other). --mirror --boxes 5: the points averaged over the mirror image
 * and 5 boxes (label uses the calibration's); half the views near the
 * protocol's shots (calibrate's default --protocol 0.5). */
static void need_calibration(void)
{
    struct stat sb;
    if (stat(g_cal, &sb) == 0)
        return;
    char cmd[4096];
    snprintf(cmd, sizeof cmd,
             "%s/fmsetup calibrate -q --size %dx%d --lighting office --mirror --boxes 5 %s -o %s",
             g_bin,
             W, H, g_calface, g_cal);
    ck_assert_msg(run_tagged("calibrate", cmd) == 0, "%s", cmd);
    char *o = slurp_tagged("calibrate", "out");
    fprintf(stderr, "  %s", o ? o : "(no output)\n");
    free(o);
}


/* A copy of the truth setup at dir (images, setup.ini, manifest, model),
 * without its .pts files. */
static void copy_without_pts(const char *dir)
{
    char cmd[2048];
    snprintf(cmd, sizeof cmd, "rm -rf '%s' && cp -r '%s' '%s' && rm -f '%s'/*.pts", dir, g_truth,
             dir, dir);
    ck_assert_int_eq(sh(cmd), 0);
}

/* ---- usage and errors (every build) ------------------------------------------ */

START_TEST(test_usage_and_errors)
{
    NEED_CHAIN();
    char cmd[4096];
    snprintf(cmd, sizeof cmd, "%s/fmsetup", g_bin);
    ck_assert_int_eq(run_tagged("noargs", cmd), 2);
    snprintf(cmd, sizeof cmd, "%s/fmsetup --version", g_bin);
    ck_assert_int_eq(run_tagged("version", cmd), 0);
    char *o = slurp_tagged("version", "out");
    ck_assert_msg(o && strncmp(o, "fmsetup (libfm) ", 16) == 0, "%s", o ? o : "");
    free(o);
    snprintf(cmd, sizeof cmd, "%s/fmsetup label --bogus %s", g_bin, g_truth);
    ck_assert_int_eq(run_tagged("bogus", cmd), 2);
    snprintf(cmd, sizeof cmd, "%s/fmsetup label %s/no_such_dir", g_bin, g_tmp);
    ck_assert_int_eq(run_tagged("nodir", cmd), 1);
    char *e = slurp_tagged("nodir", "err");
    ck_assert_msg(e && strstr(e, "no_such_dir"), "%s", e ? e : "");
    free(e);

    /* A map file: a bad line names FILE:LINE, a missing landmark its index.
     * The map is read before the detector is loaded: checked in every build. */
    char dir[600], map[600];
    snprintf(dir, sizeof dir, "%s/maperr", g_tmp);
    copy_without_pts(dir);
    snprintf(map, sizeof map, "%s/bad.map", g_tmp);
    for (int pass = 0; pass < 2; pass++) {
        /* pass 0: an iBUG index out of range on line 3; 1: landmark 40 missing */
        FILE *f = fopen(map, "w");
        ck_assert_ptr_nonnull(f);
        fprintf(f, "# model ibug\n");
        for (int k = 0; k < (pass ? NL : 2); k++)
            if (k != 40)
                fprintf(f, "%d %d -1 extra columns ignored\n", k, pass || k == 0 ? k : 99);
        fclose(f);
        snprintf(cmd, sizeof cmd, "%s/fmsetup label --map %s %s", g_bin, map, dir);
        ck_assert_int_eq(run_tagged("badmap", cmd), 1);
        e = slurp_tagged("badmap", "err");
        ck_assert_msg(e && strstr(e, pass ? "model landmark 40 is not mapped" : "bad.map:3:"),
                      "%s", tail(e));
        free(e);
    }

    /* A corrupt --calibration file: exit 1 and a message naming the file
     * (and line), before the detector is loaded (every build). */
    static const struct {
        const char *text, *want;
    } bad_cal[] = {
        {"hello\n", "not a calibration file"},
        {"fmsetup-calibration 1\nlandmarks 5\ncomponents 0\nquadratic 0\nrefine 0 1\n",
         "a calibration of 5 landmarks, but the face model has 68"},
        {"fmsetup-calibration 1\nlandmarks 68\ncomponents 1\nquadratic 0\nrefine 0 1\n"
         "0 0.1 0.2 nan 0 0 0 0 0\n",
         "bad.cal:6: landmark 0: expected 8 finite numbers"},
        {"fmsetup-calibration 1\nlandmarks 68\ncomponents 0\nquadratic 0\nrefine 0 1\n"
         "0 0.1 0.2 0 0\n",
         "landmark 1 is missing"},
        {"fmsetup-calibration 1\nlandmarks 68\ncomponents 1\nquadratic 2\n",
         "bad.cal:4: expected 'quadratic Q'"},
        {"fmsetup-calibration 1\nlandmarks 68\ncomponents 0\nquadratic 0\nrefine 2 1\n",
         "bad.cal:5: expected 'refine MIRROR BOXES'"},
    };
    char cal[600];
    snprintf(cal, sizeof cal, "%s/bad.cal", g_tmp);
    for (size_t i = 0; i < sizeof bad_cal / sizeof bad_cal[0]; i++) {
        FILE *f = fopen(cal, "w");
        ck_assert_ptr_nonnull(f);
        fputs(bad_cal[i].text, f);
        fclose(f);
        snprintf(cmd, sizeof cmd, "%s/fmsetup label --calibration %s %s", g_bin, cal, dir);
        ck_assert_int_eq(run_tagged("badcal", cmd), 1);
        e = slurp_tagged("badcal", "err");
        ck_assert_msg(e && strstr(e, bad_cal[i].want), "case %d: %s", (int)i, tail(e));
        free(e);
    }
    snprintf(cmd, sizeof cmd, "%s/fmsetup calibrate %s", g_bin, g_calface);
    ck_assert_int_eq(run_tagged("calnoout", cmd), 2); /* no -o */
    snprintf(cmd, sizeof cmd, "%s/fmsetup calibrate --renders 2 %s -o %s", g_bin, g_calface, cal);
    ck_assert_int_eq(run_tagged("calfew", cmd), 2); /* under 8 renders */
    snprintf(cmd, sizeof cmd, "%s/fmsetup calibrate --lighting nowhere %s -o %s", g_bin,
             g_calface, cal);
    ck_assert_int_eq(run_tagged("callight", cmd), 2);
    snprintf(cmd, sizeof cmd, "%s/fmsetup calibrate --protocol 1.5 %s -o %s", g_bin, g_calface,
             cal);
    ck_assert_int_eq(run_tagged("calproto", cmd), 2); /* a share is 0-1 */
    /* An output that cannot be written is refused before the renders
     * (docs/bad-inputs.md), naming it */
    snprintf(cmd, sizeof cmd, "%s/fmsetup calibrate --renders 8 %s -o %s/no-such-dir/cal.txt", g_bin,
             g_calface, dir);
    ck_assert_int_eq(run_tagged("calbadout", cmd), 1);
    e = slurp_tagged("calbadout", "err");
    ck_assert_msg(e && strstr(e, "no-such-dir/cal.txt: cannot write") && !strstr(e, "views"), "%s", tail(e));
    free(e);
    snprintf(cmd, sizeof cmd, "%s/fmsetup calibrate --renders 8 %s -o %s", g_bin, g_calface, dir);
    ck_assert_int_eq(run_tagged("calbaddir", cmd), 1);
    e = slurp_tagged("calbaddir", "err");
    ck_assert_msg(e && strstr(e, "is a directory"), "%s", tail(e));
    free(e);

    /* Without dlib the command says why it cannot label. */
    if (!fmd_available()) {
        snprintf(cmd, sizeof cmd, "%s/fmsetup label %s", g_bin, dir);
        ck_assert_int_eq(run_tagged("nodlib", cmd), 1);
        e = slurp_tagged("nodlib", "err");
        ck_assert_msg(e && strstr(e, "without dlib"), "%s", e ? e : "");
        free(e);
    }
}
END_TEST

/* ---- automatic labels against the truth ------------------------------------------- */

/* Mean distance of dir's .pts from the truth's, per group (and all points). */
static void label_errors(const char *dir, double group_mean[N_GROUPS], double *all_mean)
{
    char err[512];
    fmio_setup truth, lab;
    ck_assert_msg(fmio_setup_read(g_truth, &truth, err, sizeof err) == FM_OK, "%s", err);
    ck_assert_msg(fmio_setup_read(dir, &lab, err, sizeof err) == FM_OK, "%s", err);
    ck_assert_int_eq(lab.n_shots, truth.n_shots);
    ck_assert_int_eq(lab.n_points, NL);
    double sum[N_GROUPS] = {0}, all = 0;
    long cnt[N_GROUPS] = {0};
    for (int i = 0; i < lab.n_shots; i++)
        for (int k = 0; k < NL; k++) {
            double d = hypot(lab.shots[i].landmarks[2 * k] - truth.shots[i].landmarks[2 * k],
                             lab.shots[i].landmarks[2 * k + 1] - truth.shots[i].landmarks[2 * k + 1]);
            all += d;
            for (int g = 0; g < N_GROUPS; g++)
                if (k >= g_groups[g].first && k <= g_groups[g].last) {
                    sum[g] += d;
                    cnt[g]++;
                }
        }
    for (int g = 0; g < N_GROUPS; g++)
        group_mean[g] = sum[g] / (double)cnt[g];
    *all_mean = all / ((double)lab.n_shots * NL);
    fmio_setup_free(&truth);
    fmio_setup_free(&lab);
}

/* Label a copy of the truth setup at dir (fmsetup label OPTS) and check
 * that every shot got its landmarks. */
static void label_copy(const char *dir, const char *opts, const char *tag)
{
    char cmd[4096];
    copy_without_pts(dir);
    snprintf(cmd, sizeof cmd, "%s/fmsetup label %s %s", g_bin, opts, dir);
    ck_assert_msg(run_tagged(tag, cmd) == 0, "%s", cmd);
    char *o = slurp_tagged(tag, "out");
    ck_assert_msg(o && strstr(o, "60 shots: 60 placed, 0 kept, 0 without a face"), "%s",
                  tail(o));
    free(o);
}

static void print_errors(const char *what, const double gm[N_GROUPS], double all)
{
    fprintf(stderr, "  %s, mean error against the truth: all %.2f px;", what, all);
    for (int g = 0; g < N_GROUPS; g++)
        fprintf(stderr, " %s %.2f", g_groups[g].name, gm[g]);
    fprintf(stderr, " px\n");
}

START_TEST(test_auto_labels)
{
    NEED_CHAIN();
    if (!tt_have_detector("test_auto_labels"))
        return;
    char dir[600], opts[700];
    double gm[N_GROUPS], all, cm[N_GROUPS], call;
    label_copy(g_auto, "", "label");
    label_errors(g_auto, gm, &all);
    print_errors("automatic labels", gm, all);
    for (int g = 0; g < N_GROUPS; g++)
        ck_assert_msg(gm[g] < g_groups[g].max_px, "%s: mean %.2f px (bound %.1f)",
                      g_groups[g].name, gm[g], g_groups[g].max_px);
    /* Calibrated: the predictor's constant and shape-dependent offsets from
     * the head's own landmark definitions removed. */
    need_calibration();
    snprintf(dir, sizeof dir, "%s/autocal", g_tmp);
    snprintf(opts, sizeof opts, "--calibration %s", g_cal);
    label_copy(dir, opts, "labelcal");
    label_errors(dir, cm, &call);
    print_errors("calibrated", cm, call);
    for (int g = 0; g < N_GROUPS; g++)
        ck_assert_msg(cm[g] < g_groups[g].max_cal_px, "calibrated %s: mean %.2f px (bound %.2f)",
                      g_groups[g].name, cm[g], g_groups[g].max_cal_px);
    ck_assert_msg(call < CAL_GAIN * all, "calibrated labels %.2f px, uncalibrated %.2f px", call,
                  all);
}
END_TEST

/* ---- a model trained on them ------------------------------------------------------ */

/* The truth's first video frame as a .pts (the start of both trackings). */
static void write_first_pts(const fmio_csv_table *gt, const char *path)
{
    float xy[2 * NL];
    int c0 = fmio_csv_col(gt, "x0");
    ck_assert_int_ge(c0, 0);
    for (int k = 0; k < 2 * NL; k++)
        xy[k] = (float)fmio_csv_get(gt, 0, c0 + k);
    char err[512];
    ck_assert_int_eq(fmio_pts_write(path, xy, NL, err, sizeof err), FM_OK);
}

/* Landmark RMS of a tracked CSV against the video's truth (every frame). */
static double track_rms(const char *csv, const fmio_csv_table *gt)
{
    fmio_csv_table t;
    char err[512];
    ck_assert_msg(fmio_csv_read(csv, &t, err, sizeof err) == FM_OK, "%s", err);
    ck_assert_int_eq(t.n_rows, gt->n_rows);
    int tc = fmio_csv_col(&t, "x0"), gc = fmio_csv_col(gt, "x0");
    ck_assert(tc >= 0 && gc >= 0);
    double se = 0;
    for (long r = 0; r < t.n_rows; r++)
        for (int k = 0; k < 2 * NL; k++) {
            double d = fmio_csv_get(&t, r, tc + k) - fmio_csv_get(gt, r, gc + k);
            se += d * d;
        }
    fmio_csv_table_free(&t);
    return sqrt(se / ((double)gt->n_rows * NL));
}

START_TEST(test_model_on_auto_labels)
{
    NEED_CHAIN();
    if (!tt_have_detector("test_model_on_auto_labels"))
        return;
    char cmd[8192], pts[600], err[512];
    /* test_auto_labels may have run in another process: label again, with
     * the calibration. */
    need_calibration();
    copy_without_pts(g_auto);
    snprintf(cmd, sizeof cmd, "%s/fmsetup label -q --calibration %s %s", g_bin, g_cal, g_auto);
    ck_assert_int_eq(run_tagged("label2", cmd), 0);
    fmio_csv_table gt;
    ck_assert_msg(fmio_csv_read(g_gt, &gt, err, sizeof err) == FM_OK, "%s", err);
    snprintf(pts, sizeof pts, "%s/first.pts", g_tmp);
    write_first_pts(&gt, pts);
    /* [model][0]: the 3D result (--no-refine2d, the projection of the
     * motion); [model][1]: the reported landmarks, 2D refinement included */
    double rms[2][2];
    static const char *const which[2] = {"truth", "auto"};
    for (int m = 0; m < 2; m++) {
        snprintf(cmd, sizeof cmd, "%s/fmtrain " TRAIN_OPTS " %s %s/%s.bin", g_bin,
                 m ? g_auto : g_truth, g_tmp, which[m]);
        ck_assert_msg(run_tagged("train", cmd) == 0, "%s", cmd);
        for (int r = 0; r < 2; r++) {
            snprintf(cmd, sizeof cmd,
                     "%s/fmtrack --model %s/%s.bin --init-pts %s --landmarks --csv %s/%s%d.csv %s %s",
                     g_bin, g_tmp, which[m], pts, g_tmp, which[m], r, r ? "" : "--no-refine2d", g_video);
            ck_assert_msg(run_tagged("track", cmd) == 0, "%s", cmd);
            snprintf(cmd, sizeof cmd, "%s/%s%d.csv", g_tmp, which[m], r);
            rms[m][r] = track_rms(cmd, &gt);
        }
    }
    fmio_csv_table_free(&gt);
    double ratio = rms[1][0] / rms[0][0];
    fprintf(stderr,
            "  tracking the video: model on true landmarks %.2f px, on automatic ones %.2f px "
            "(%.2f x); with the 2D refinement %.2f and %.2f px (%.2f x)\n",
            rms[0][0], rms[1][0], ratio, rms[0][1], rms[1][1], rms[1][1] / rms[0][1]);
    /* The goal: 1.3 x. Uncalibrated labels are 2.5-2.8 x (setup
     * seeds 11, 31, 41): the predictor's points sit 1-7 px from the head's
     * own landmark definitions and a model trained on them tracks those
     * points. Calibrated (fmsetup calibrate on another head's renders,
     * --mirror --boxes 5) on random views alone (--protocol 0): 1.38,
     * 1.23, 1.12, 1.13, 1.23, 0.98 x on setup seeds 11 (the test's), 31,
     * 41, 51, 61, 71 (mean 1.18). With half the views near the protocol's
     * shots (the default, which halves the labels' constant offsets): 1.10,
     * 0.92, 1.07, 0.89, 0.96, 0.96 x, and 1.16, 1.08, 0.86 x on seeds 11,
     * 31, 41 with fmtrain --seed 2 (mean of the nine 1.00, worst 1.16;
     * docs/results.md). The bound is the goal, on the 3D result
     * (what the labels do to the user's blendshapes and the regressor, as
     * measured before the 2D refinement existed): fmtrain trains no
     * refinement on automatic labels (setup.ini labels = automatic), while
     * the true-label model's refinement helps it (that ratio is printed). */
    ck_assert_msg(ratio < MAX_RATIO, "automatic labels: %.2f x the true labels' error", ratio);
    ck_assert_msg(rms[1][0] < 6.0 && rms[1][1] < 6.0, "automatic labels: %.2f / %.2f px", rms[1][0],
                  rms[1][1]);
}
END_TEST

/* ---- what is listed for correction ------------------------------------------------ */

START_TEST(test_correction_list)
{
    NEED_CHAIN();
    if (!tt_have_detector("test_correction_list"))
        return;
    char dir[600], cmd[4096], path[1024], err[512];
    snprintf(dir, sizeof dir, "%s/fix", g_tmp);
    copy_without_pts(dir);
    fmio_setup s;
    ck_assert_msg(fmio_setup_read(g_truth, &s, err, sizeof err) == FM_OK, "%s", err);
    /* Shot 1 shows no face: a flat gray image. */
    fmio_image blank;
    ck_assert_int_eq(fmio_image_alloc(&blank, W, H, 1, err, sizeof err), FM_OK);
    memset(blank.data, 128, (size_t)W * H);
    snprintf(path, sizeof path, "%s/%s", dir, s.shots[1].image);
    ck_assert_int_eq(fmio_image_save_png(path, &blank, err, sizeof err), FM_OK);
    fmio_image_free(&blank);
    /* Shot 2 has a hand-made .pts with every point clicked where the next
     * one is (a labelling slip no face can explain): kept, and the fit
     * names it. */
    float *wrong = malloc(sizeof(float) * 2 * NL);
    for (int k = 0; k < NL; k++) {
        wrong[2 * k] = s.shots[2].landmarks[2 * ((k + 1) % NL)];
        wrong[2 * k + 1] = s.shots[2].landmarks[2 * ((k + 1) % NL) + 1];
    }
    char pts2[1024], pts1[1024];
    snprintf(pts2, sizeof pts2, "%s/%s", dir, strrchr(s.shots[2].pts_path, '/') + 1);
    snprintf(pts1, sizeof pts1, "%s/%s", dir, strrchr(s.shots[1].pts_path, '/') + 1);
    ck_assert_int_eq(fmio_pts_write(pts2, wrong, NL, err, sizeof err), FM_OK);

    snprintf(cmd, sizeof cmd, "%s/fmsetup label %s", g_bin, dir);
    ck_assert_int_eq(run_tagged("fix", cmd), 3);
    char *o = slurp_tagged("fix", "out");
    ck_assert_ptr_nonnull(o);
    char want[512];
    snprintf(want, sizeof want, "%s (no face found)", s.shots[1].image);
    ck_assert_msg(strstr(o, want), "%s", tail(o));
    snprintf(want, sizeof want, "%s (suspect)", s.shots[2].image);
    ck_assert_msg(strstr(o, want), "%s", tail(o));
    ck_assert_msg(strstr(o, "58 placed, 1 kept, 1 without a face"), "%s", tail(o));
    free(o);
    struct stat sb;
    ck_assert_int_ne(stat(pts1, &sb), 0); /* no face: no .pts */
    float *xy;
    int n;
    ck_assert_int_eq(fmio_pts_read(pts2, NL, &xy, &n, err, sizeof err), FM_OK);
    ck_assert(memcmp(xy, wrong, sizeof(float) * 2 * NL) == 0); /* kept as it was */
    free(xy);

    /* --force replaces it with the predictor's points. */
    snprintf(cmd, sizeof cmd, "%s/fmsetup label --force -q %s", g_bin, dir);
    ck_assert_int_eq(run_tagged("force", cmd), 3);
    ck_assert_int_eq(fmio_pts_read(pts2, NL, &xy, &n, err, sizeof err), FM_OK);
    double d = 0;
    for (int k = 0; k < NL; k++)
        d += hypot(xy[2 * k] - s.shots[2].landmarks[2 * k],
                   xy[2 * k + 1] - s.shots[2].landmarks[2 * k + 1]) / NL;
    ck_assert_msg(d < 6, "after --force: %.2f px from the truth", d);
    free(xy);
    free(wrong);
    fmio_setup_free(&s);
}
END_TEST

int main(void)
{
    snprintf(g_bin, sizeof g_bin, "%s/bin", check_env_or("FM_BUILD", "build"));
    const char *t = check_env_or("FM_TMP", "/tmp");
    snprintf(g_tmp, sizeof g_tmp, "%s/fmsetup", t);
    mkdir(t, 0777);
    mkdir(g_tmp, 0777);
    build_chain();
    if (!g_ready)
        fprintf(stderr, "test_fmsetup: %s\n", g_chain_err);
    Suite *s = suite_create("fmsetup");
    TCase *tc = tcase_create("core");
    tcase_set_timeout(tc, 600); /* the calibration renders 600 views: ~40 s alone, minutes on a loaded machine */
    tcase_add_test(tc, test_usage_and_errors);
    tcase_add_test(tc, test_auto_labels);
    tcase_add_test(tc, test_model_on_auto_labels);
    tcase_add_test(tc, test_correction_list);
    suite_add_tcase(s, tc);
    return check_run_suite(s);
}
