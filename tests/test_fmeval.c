/* Check suite: fmeval compare on hand-made ground truth and tracker CSVs
 * whose errors are known exactly. */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "io/motion_csv.h"

#define N_LM 68
#define N_FRAMES 20

static const char *env_or(const char *name, const char *fallback)
{
    const char *v = getenv(name);
    return v && *v ? v : fallback;
}

static const char *expr_names[2] = {"jawOpen", "eyeBlink_L"};

/* Ground truth: a still face; landmark k at (100 + 3k, 200 + (k % 7)), with
 * 36 and 45 exactly 100 px apart. */
static void gt_points(float *xy)
{
    for (int k = 0; k < N_LM; k++) {
        xy[2 * k] = 100.0f + 3.0f * (float)k;
        xy[2 * k + 1] = 200.0f + (float)(k % 7);
    }
    xy[2 * 36] = 300;
    xy[2 * 36 + 1] = 150;
    xy[2 * 45] = 400;
    xy[2 * 45 + 1] = 150;
}

static void write_csv(const char *path, fmio_csv_kind kind, float dx, float dy, float jitter,
                      float dexpr, float yaw_deg, const float dt[3], int lost_frame)
{
    char err[256];
    fmio_csv_writer *w;
    ck_assert_msg(fmio_csv_writer_open(path, kind, 2, expr_names, N_LM, &w, err, sizeof err) == FM_OK,
                  "%s", err);
    for (int f = 0; f < N_FRAMES; f++) {
        fm_motion m;
        memset(&m, 0, sizeof m);
        m.n_expr = 2;
        m.expr[0] = 0.3f + dexpr;
        m.expr[1] = 0.5f - dexpr;
        float half = yaw_deg * (float)M_PI / 360.0f;
        m.rot[0] = cosf(half);
        m.rot[2] = sinf(half);
        m.trans[0] = dt[0];
        m.trans[1] = dt[1];
        m.trans[2] = -60.0f + dt[2];
        float xy[2 * N_LM];
        gt_points(xy);
        float j = (f % 2) ? jitter : -jitter;
        for (int k = 0; k < N_LM; k++) {
            xy[2 * k] += dx + j;
            xy[2 * k + 1] += dy;
        }
        ck_assert(fmio_csv_writer_row(w, f, f / 25.0, f != lost_frame, 0.9f, &m, xy, err, sizeof err) ==
                  FM_OK);
    }
    ck_assert(fmio_csv_writer_close(w, err, sizeof err) == FM_OK);
}

/* Run fmeval and return its JSON line in out. */
static int run_fmeval(const char *args, char *out, size_t n)
{
    char cmd[2048];
    snprintf(cmd, sizeof cmd, "%s/bin/fmeval compare %s", env_or("FM_BUILD", "build"), args);
    FILE *p = popen(cmd, "r");
    ck_assert(p != NULL);
    out[0] = 0;
    if (!fgets(out, (int)n, p))
        out[0] = 0;
    return pclose(p);
}

static double json_num(const char *json, const char *key)
{
    char pat[64];
    snprintf(pat, sizeof pat, "\"%s\": ", key);
    const char *p = strstr(json, pat);
    ck_assert_msg(p != NULL, "no %s in %s", key, json);
    return strtod(p + strlen(pat), NULL);
}

START_TEST(test_constant_offset)
{
    const char *tmp = env_or("FM_TMP", "/tmp");
    char gt[512], tr[512], args[1200], out[4096];
    snprintf(gt, sizeof gt, "%s/eval_gt.csv", tmp);
    snprintf(tr, sizeof tr, "%s/eval_tr.csv", tmp);
    float zero[3] = {0, 0, 0}, dt[3] = {1, 2, 2};
    write_csv(gt, FMIO_CSV_GT, 0, 0, 0, 0, 0, zero, -1);
    write_csv(tr, FMIO_CSV_TRACK, 3, 4, 0, 0.1f, 10, dt, 7);
    snprintf(args, sizeof args, "%s %s --format json", gt, tr);
    ck_assert_int_eq(run_fmeval(args, out, sizeof out), 0);
    ck_assert_int_eq((int)json_num(out, "frames"), N_FRAMES);
    ck_assert_int_eq((int)json_num(out, "lost"), 1);
    ck_assert_int_eq((int)json_num(out, "points"), N_LM);
    /* every point is off by (3, 4): RMSE 5 px in every frame */
    ck_assert_double_eq_tol(json_num(out, "rmse_mean_px"), 5.0, 1e-4);
    ck_assert_double_eq_tol(json_num(out, "rmse_max_px"), 5.0, 1e-4);
    ck_assert_double_eq_tol(json_num(out, "under_5px"), 0.0, 1e-9); /* strictly under */
    ck_assert_double_eq_tol(json_num(out, "under_6.5px"), 1.0, 1e-9);
    ck_assert_double_eq_tol(json_num(out, "rmse_mean_iod"), 0.05, 1e-6);
    ck_assert_double_eq_tol(json_num(out, "expr_mae"), 0.1, 1e-6);
    ck_assert_int_eq((int)json_num(out, "expr_columns"), 2);
    ck_assert_double_eq_tol(json_num(out, "rot_err_deg"), 10.0, 1e-3);
    ck_assert_double_eq_tol(json_num(out, "trans_err_cm"), 3.0, 1e-4);
    ck_assert_double_eq_tol(json_num(out, "jitter_px"), 0.0, 1e-6);

    /* --tracked-only drops the lost frame; a subset of points changes nothing here */
    snprintf(args, sizeof args, "%s %s --format json --tracked-only --points 15-67 --exclude 31,36,66", gt, tr);
    ck_assert_int_eq(run_fmeval(args, out, sizeof out), 0);
    ck_assert_int_eq((int)json_num(out, "frames"), N_FRAMES - 1);
    ck_assert_int_eq((int)json_num(out, "points"), 50);
    ck_assert_double_eq_tol(json_num(out, "rmse_mean_px"), 5.0, 1e-4);
}
END_TEST

START_TEST(test_jitter)
{
    const char *tmp = env_or("FM_TMP", "/tmp");
    char gt[512], tr[512], args[1200], out[4096];
    snprintf(gt, sizeof gt, "%s/jit_gt.csv", tmp);
    snprintf(tr, sizeof tr, "%s/jit_tr.csv", tmp);
    float zero[3] = {0, 0, 0};
    write_csv(gt, FMIO_CSV_GT, 0, 0, 0, 0, 0, zero, -1);
    /* x alternates -0.5, +0.5: |x[t+1] - 2x[t] + x[t-1]| = 2 px; RMSE 0.5 px */
    write_csv(tr, FMIO_CSV_TRACK, 0, 0, 0.5f, 0, 0, zero, -1);
    snprintf(args, sizeof args, "%s %s --format json", gt, tr);
    ck_assert_int_eq(run_fmeval(args, out, sizeof out), 0);
    ck_assert_double_eq_tol(json_num(out, "jitter_px"), 2.0, 1e-4);
    ck_assert_double_eq_tol(json_num(out, "gt_jitter_px"), 0.0, 1e-9);
    ck_assert_int_eq((int)json_num(out, "still_frames"), N_FRAMES - 2);
    ck_assert_double_eq_tol(json_num(out, "rmse_mean_px"), 0.5, 1e-4);
    ck_assert_double_eq_tol(json_num(out, "under_2px"), 1.0, 1e-9);
}
END_TEST

START_TEST(test_errors)
{
    const char *tmp = env_or("FM_TMP", "/tmp");
    char gt[512], bad[512], args[1200], out[4096];
    snprintf(gt, sizeof gt, "%s/err_gt.csv", tmp);
    snprintf(bad, sizeof bad, "%s/err_bad.csv", tmp);
    float zero[3] = {0, 0, 0};
    write_csv(gt, FMIO_CSV_GT, 0, 0, 0, 0, 0, zero, -1);
    FILE *f = fopen(bad, "w");
    ck_assert(f != NULL);
    fputs("frame,x0,y0\n0,1,2\n1,oops,3\n", f);
    fclose(f);
    /* a malformed row: non-zero exit, message names the file */
    snprintf(args, sizeof args, "%s %s --format json 2>%s/err_msg.txt", gt, bad, tmp);
    ck_assert_int_ne(run_fmeval(args, out, sizeof out), 0);
    char msgpath[600], msg[1024] = {0};
    snprintf(msgpath, sizeof msgpath, "%s/err_msg.txt", tmp);
    f = fopen(msgpath, "r");
    ck_assert(f != NULL);
    ck_assert(fgets(msg, sizeof msg, f) != NULL);
    fclose(f);
    ck_assert_msg(strstr(msg, "err_bad.csv") != NULL, "message does not name the file: %s", msg);
    /* missing file and landmark-count mismatch */
    snprintf(args, sizeof args, "%s %s/does_not_exist.csv 2>/dev/null", gt, tmp);
    ck_assert_int_ne(run_fmeval(args, out, sizeof out), 0);
    f = fopen(bad, "w");
    fputs("frame,x0,y0\n0,1,2\n", f);
    fclose(f);
    snprintf(args, sizeof args, "%s %s 2>/dev/null", gt, bad);
    ck_assert_int_ne(run_fmeval(args, out, sizeof out), 0);
    snprintf(args, sizeof args, "%s %s --points 70-80 2>/dev/null", gt, gt);
    ck_assert_int_ne(run_fmeval(args, out, sizeof out), 0);
}
END_TEST

int main(void)
{
    Suite *s = suite_create("fmeval");
    TCase *tc = tcase_create("compare");
    tcase_add_test(tc, test_constant_offset);
    tcase_add_test(tc, test_jitter);
    tcase_add_test(tc, test_errors);
    suite_add_tcase(s, tc);
    SRunner *sr = srunner_create(s);
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed == 0 ? EXIT_SUCCESS : EXIT_FAILURE;
}
