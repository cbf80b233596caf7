/* Check suite: libfmio motion CSV - head angles (convention and round trip),
 * GT and tracker CSV written then read back by column name, and malformed
 * CSVs with file:line messages. */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "io/motion_csv.h"
#include "io/number.h"
#include "runtime/geometry.h"
#include "test_io_util.h"

static const char *tmp_path(const char *name)
{
    return io_tmp_path("io_csv_", name);
}

START_TEST(test_ypr_convention)
{
    const float nz[3] = {0, 0, 1}, nx[3] = {1, 0, 0};
    float q[4], r[3], ypr[3];
    /* yaw +30: the face normal turns toward +X (image right) */
    float a[3] = {30, 0, 0};
    fmio_ypr_deg_to_quat(a, q);
    ck_assert_float_eq_tol(q[0], cosf(15.0f * (float)M_PI / 180), 1e-6f);
    ck_assert_float_eq_tol(q[2], sinf(15.0f * (float)M_PI / 180), 1e-6f);
    fm__quat_rotate(q, nz, r);
    ck_assert(r[0] > 0.49f && r[0] < 0.51f);
    /* pitch +20: the face looks down (normal y < 0) */
    float b[3] = {0, 20, 0};
    fmio_ypr_deg_to_quat(b, q);
    fm__quat_rotate(q, nz, r);
    ck_assert(r[1] < -0.3f);
    /* roll +10: +X goes toward +Y (counter-clockwise on screen) */
    float c[3] = {0, 0, 10};
    fmio_ypr_deg_to_quat(c, q);
    fm__quat_rotate(q, nx, r);
    ck_assert(r[1] > 0.17f);
    fmio_quat_to_ypr_deg(q, ypr);
    ck_assert_float_eq_tol(ypr[2], 10.0f, 1e-4f);
    ck_assert_float_eq_tol(ypr[0], 0.0f, 1e-4f);
    /* identity */
    float id[4] = {1, 0, 0, 0};
    fmio_quat_to_ypr_deg(id, ypr);
    for (int i = 0; i < 3; i++)
        ck_assert_float_eq_tol(ypr[i], 0.0f, 1e-6f);
}
END_TEST

START_TEST(test_ypr_round_trip)
{
    srand(7);
    for (int t = 0; t < 2000; t++) {
        float a[3] = {(float)(rand() % 35900) / 100.0f - 179.5f,
                      (float)(rand() % 17800) / 100.0f - 89.0f,
                      (float)(rand() % 35900) / 100.0f - 179.5f};
        float q[4], back[3];
        fmio_ypr_deg_to_quat(a, q);
        fmio_quat_to_ypr_deg(q, back);
        for (int i = 0; i < 3; i++)
            ck_assert_msg(fabsf(back[i] - a[i]) < 0.02f, "case %d angle %d: %g vs %g", t, i,
                          (double)back[i], (double)a[i]);
        /* -q is the same rotation */
        float nq[4] = {-q[0], -q[1], -q[2], -q[3]};
        fmio_quat_to_ypr_deg(nq, back);
        ck_assert(fabsf(back[1] - a[1]) < 0.02f);
    }
    /* gimbal lock: pitch 90 still reproduces the rotation */
    float a[3] = {25, 90, 0}, q[4], back[3], q2[4];
    fmio_ypr_deg_to_quat(a, q);
    fmio_quat_to_ypr_deg(q, back);
    fmio_ypr_deg_to_quat(back, q2);
    float dot = q[0] * q2[0] + q[1] * q2[1] + q[2] * q2[2] + q[3] * q2[3];
    ck_assert_float_eq_tol(fabsf(dot), 1.0f, 1e-4f);
}
END_TEST

static void fill_motion(fm_motion *m, int n_expr, int k)
{
    memset(m, 0, sizeof *m);
    m->n_expr = n_expr;
    for (int i = 0; i < n_expr; i++)
        m->expr[i] = 0.1f * (float)i + 0.013f * (float)k + 1e-7f;
    float a[3] = {10.0f + k, -5.5f, 3.25f};
    fmio_ypr_deg_to_quat(a, m->rot);
    m->trans[0] = 1.5f + 0.1f * k;
    m->trans[1] = -2.0f / 3.0f;
    m->trans[2] = -60.123456f;
}

START_TEST(test_gt_and_track_round_trip)
{
    char err[512];
    const char *names[3] = {"jawOpen", "mouthSmile_L", "browInnerUp"};
    float lm[4] = {320.5f, 240.25f, 1.0f / 3.0f, 479.999f};
    for (int kind = 0; kind < 2; kind++) {
        const char *p = tmp_path(kind ? "track.csv" : "gt.csv");
        fmio_csv_writer *w;
        ck_assert_int_eq(fmio_csv_writer_open(p, kind ? FMIO_CSV_TRACK : FMIO_CSV_GT, 3, names, 2,
                                              &w, err, sizeof err),
                         FM_OK);
        fm_motion m[3];
        for (int k = 0; k < 3; k++) {
            fill_motion(&m[k], 3, k);
            ck_assert_int_eq(fmio_csv_writer_row(w, k, k / 30.0, k != 1, 0.75f, &m[k],
                                                 kind && k == 2 ? NULL : lm, err, sizeof err),
                             FM_OK);
        }
        fm_motion bad;
        fill_motion(&bad, 2, 0);
        ck_assert_int_eq(fmio_csv_writer_row(w, 3, 0, 1, 1, &bad, NULL, err, sizeof err),
                         FM_E_ARG);
        ck_assert_int_eq(fmio_csv_writer_close(w, err, sizeof err), FM_OK);
        /* the header, exactly */
        FILE *f = fopen(p, "r");
        char line[1024];
        ck_assert_ptr_nonnull(fgets(line, sizeof line, f));
        fclose(f);
        ck_assert_str_eq(line, kind ? "frame,time_s,status,confidence,tx,ty,tz,qw,qx,qy,qz,"
                                      "yaw_deg,pitch_deg,roll_deg,jawOpen,mouthSmile_L,"
                                      "browInnerUp,x0,y0,x1,y1\n"
                                    : "frame,time_s,tx,ty,tz,qw,qx,qy,qz,jawOpen,mouthSmile_L,"
                                      "browInnerUp,x0,y0,x1,y1\n");
        fmio_csv_table t;
        ck_assert_int_eq(fmio_csv_read(p, &t, err, sizeof err), FM_OK);
        ck_assert_int_eq(t.n_rows, 3);
        ck_assert_int_eq(t.n_cols, kind ? 21 : 16);
        for (int k = 0; k < 3; k++) {
            ck_assert(fmio_csv_get(&t, k, fmio_csv_col(&t, "frame")) == k);
            ck_assert_double_eq_tol(fmio_csv_get(&t, k, fmio_csv_col(&t, "time_s")), k / 30.0,
                                    1e-6);
            /* %.9g: floats come back exactly */
            ck_assert((float)fmio_csv_get(&t, k, fmio_csv_col(&t, "tz")) == m[k].trans[2]);
            ck_assert((float)fmio_csv_get(&t, k, fmio_csv_col(&t, "ty")) == m[k].trans[1]);
            ck_assert((float)fmio_csv_get(&t, k, fmio_csv_col(&t, "qx")) == m[k].rot[1]);
            ck_assert((float)fmio_csv_get(&t, k, fmio_csv_col(&t, "browInnerUp")) ==
                      m[k].expr[2]);
            double x1 = fmio_csv_get(&t, k, fmio_csv_col(&t, "x1"));
            if (kind && k == 2)
                ck_assert(isnan(x1));
            else
                ck_assert((float)x1 == lm[2]);
            if (kind) {
                ck_assert(fmio_csv_get(&t, k, fmio_csv_col(&t, "status")) == (k != 1));
                ck_assert_double_eq_tol(fmio_csv_get(&t, k, fmio_csv_col(&t, "yaw_deg")),
                                        10.0 + k, 1e-4);
                ck_assert_double_eq_tol(fmio_csv_get(&t, k, fmio_csv_col(&t, "roll_deg")), 3.25,
                                        1e-4);
            }
        }
        ck_assert_int_eq(fmio_csv_col(&t, "nothing"), -1);
        ck_assert(isnan(fmio_csv_get(&t, 3, 0)));
        fmio_csv_table_free(&t);
    }
}
END_TEST

START_TEST(test_writer_rejects_bad_names)
{
    char err[256];
    fmio_csv_writer *w;
    const char *bad1[] = {"a,b"};
    const char *bad2[] = {"tx"};
    const char *bad3[] = {"smile", "smile"};
    const char *bad4[] = {"x3"};
    const char *p = tmp_path("names.csv");
    ck_assert_int_eq(fmio_csv_writer_open(p, FMIO_CSV_GT, 1, bad1, 0, &w, err, sizeof err),
                     FM_E_ARG);
    ck_assert_int_eq(fmio_csv_writer_open(p, FMIO_CSV_GT, 1, bad2, 0, &w, err, sizeof err),
                     FM_E_ARG);
    ck_assert_int_eq(fmio_csv_writer_open(p, FMIO_CSV_GT, 2, bad3, 0, &w, err, sizeof err),
                     FM_E_ARG);
    ck_assert_int_eq(fmio_csv_writer_open(p, FMIO_CSV_GT, 1, bad4, 0, &w, err, sizeof err),
                     FM_E_ARG);
    ck_assert_ptr_null(w);
    ck_assert_int_eq(fmio_csv_writer_open("/nonexistent/x.csv", FMIO_CSV_GT, 0, NULL, 0, &w, err,
                                          sizeof err),
                     FM_E_IO);
    ck_assert_ptr_nonnull(strstr(err, "/nonexistent/x.csv"));
}
END_TEST

static void expect_csv_error(const char *text, const char *where, const char *what)
{
    char err[512], want[600];
    const char *p = tmp_path("bad.csv");
    io_write_text(p, text);
    fmio_csv_table t;
    ck_assert_int_eq(fmio_csv_read(p, &t, err, sizeof err), FM_E_PARSE);
    ck_assert_int_eq(t.n_rows, 0);
    ck_assert_ptr_null(t.names);
    snprintf(want, sizeof want, "%s:%s:", p, where);
    ck_assert_msg(strstr(err, want) != NULL, "'%s' lacks '%s'", err, want);
    ck_assert_msg(strstr(err, what) != NULL, "'%s' lacks '%s'", err, what);
}

START_TEST(test_csv_malformed)
{
    expect_csv_error("frame,tx\n0,1\n1,abc\n", "3", "'tx'");
    expect_csv_error("frame,tx\n0,1,2\n", "2", "fields");
    expect_csv_error("frame,tx\n0\n", "2", "fields");
    expect_csv_error("", "1", "empty");
    expect_csv_error("frame,frame\n", "1", "twice");
    expect_csv_error("frame,,tx\n", "1", "no name");
    expect_csv_error("frame,status\n0,maybe\n", "2", "'status'");
    char err[256];
    fmio_csv_table t;
    ck_assert_int_eq(fmio_csv_read("/nonexistent.csv", &t, err, sizeof err), FM_E_IO);
    /* CRLF and blank lines are fine */
    const char *p = tmp_path("crlf.csv");
    io_write_text(p, "frame,tx\r\n0,1.5\r\n\r\n1,2.5\r\n");
    ck_assert_int_eq(fmio_csv_read(p, &t, err, sizeof err), FM_OK);
    ck_assert_int_eq(t.n_rows, 2);
    ck_assert(fmio_csv_get(&t, 1, 1) == 2.5);
    fmio_csv_table_free(&t);
}
END_TEST

/* io/number.h: the readers' and the tools' options' one number parser. */
START_TEST(test_number_parsing)
{
    double d = -1;
    float f[4] = {0};
    long l = -1;
    ck_assert(fmio_parse_double(" 2.5\t", &d) && d == 2.5);
    ck_assert(!fmio_parse_double("", &d) && !fmio_parse_double("2.5x", &d));
    ck_assert(!fmio_parse_double("nan", &d) && !fmio_parse_double("1e999", &d));
    ck_assert(!fmio_parse_double("inf", &d) && d == 2.5); /* untouched on failure */
    ck_assert(fmio_parse_float("-3", &f[0]) && f[0] == -3.0f);
    ck_assert(!fmio_parse_float("1e39", &f[0]));
    ck_assert(fmio_parse_long("42", 1, 100, &l) && l == 42);
    ck_assert(!fmio_parse_long("0", 1, 100, &l) && !fmio_parse_long("4.5", 1, 100, &l) && l == 42);
    ck_assert(fmio_parse_floats("1,2.5,-3,4", 4, f, ','));
    ck_assert(f[0] == 1.0f && f[1] == 2.5f && f[2] == -3.0f && f[3] == 4.0f);
    ck_assert(!fmio_parse_floats("1,2,3", 4, f, ','));     /* too few */
    ck_assert(!fmio_parse_floats("1,2,3,4,5", 4, f, ',')); /* too many */
    ck_assert(!fmio_parse_floats("1,,3,4", 4, f, ','));    /* an empty field */
    ck_assert(!fmio_parse_floats("1,2,3,nan", 4, f, ','));
    ck_assert(fmio_parse_floats("7", 1, f, ',') && f[0] == 7.0f);
    ck_assert(fmio_parse_option("test", "--x", "0.5", 0, 1, &d) && d == 0.5);
    ck_assert(!fmio_parse_option("test", "--x", "1.5", 0, 1, &d) && d == 0.5);
    ck_assert(!fmio_parse_option("test", "--x", "0.5s", 0, 1, &d));
}
END_TEST

static Suite *csv_suite(void)
{
    Suite *s = suite_create("io_csv");
    TCase *tc = tcase_create("csv");
    tcase_add_test(tc, test_ypr_convention);
    tcase_add_test(tc, test_ypr_round_trip);
    tcase_add_test(tc, test_gt_and_track_round_trip);
    tcase_add_test(tc, test_writer_rejects_bad_names);
    tcase_add_test(tc, test_csv_malformed);
    tcase_add_test(tc, test_number_parsing);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(csv_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed == 0 ? EXIT_SUCCESS : EXIT_FAILURE;
}
