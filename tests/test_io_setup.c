/* Check suite: libfmio .pts files and setup directories - round trips, the
 * committed hand-written fixture, and malformed inputs (bad pts line, count
 * mismatch, manifest missing a column, unknown setup.ini key, bad weights,
 * duplicate or missing images) with status, file name and line. */
#include <check.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "io/pts.h"
#include "io/setup.h"
#include "test_io_util.h"

static const char *tmp_path(const char *name)
{
    return io_tmp_path("io_setup_", name);
}

/* err must contain every one of the needles. */
static void assert_msg(const char *err, const char *a, const char *b)
{
    ck_assert_msg(strstr(err, a) != NULL, "message '%s' lacks '%s'", err, a);
    if (b)
        ck_assert_msg(strstr(err, b) != NULL, "message '%s' lacks '%s'", err, b);
}

START_TEST(test_pts_round_trip)
{
    char err[512];
    float xy[6] = {1.5f, 2.25f, 0.1f, -3.0f, 639.123456f, 1e-7f};
    const char *p = tmp_path("a.pts");
    ck_assert_int_eq(fmio_pts_write(p, xy, 3, err, sizeof err), FM_OK);
    float *got;
    int n;
    ck_assert_int_eq(fmio_pts_read(p, 3, &got, &n, err, sizeof err), FM_OK);
    ck_assert_int_eq(n, 3);
    for (int i = 0; i < 6; i++)
        ck_assert_msg(got[i] == xy[i], "value %d: %.9g != %.9g", i, (double)got[i],
                      (double)xy[i]);
    free(got);
    /* Any count when expected_n is 0; CRLF line ends and spaces are fine. */
    io_write_text(p, "version: 1\r\nn_points:  2\r\n{\r\n 1 2 \r\n3\t4\r\n}\r\n\r\n");
    ck_assert_int_eq(fmio_pts_read(p, 0, &got, &n, err, sizeof err), FM_OK);
    ck_assert_int_eq(n, 2);
    ck_assert(got[3] == 4.0f);
    free(got);
}
END_TEST

static void expect_pts_error(const char *text, int expected, const char *line_tag)
{
    char err[512], want[600];
    const char *p = tmp_path("bad.pts");
    io_write_text(p, text);
    float *got = (float *)1;
    int n = 7;
    ck_assert_int_eq(fmio_pts_read(p, expected, &got, &n, err, sizeof err), FM_E_PARSE);
    ck_assert_ptr_null(got);
    ck_assert_int_eq(n, 0);
    snprintf(want, sizeof want, "%s:%s:", p, line_tag);
    assert_msg(err, want, NULL);
}

START_TEST(test_pts_malformed)
{
    char err[512];
    float *got;
    int n;
    ck_assert_int_eq(fmio_pts_read("fixtures/io/bad/bad_line.pts", 0, &got, &n, err, sizeof err),
                     FM_E_PARSE);
    assert_msg(err, "fixtures/io/bad/bad_line.pts:5:", "x y");
    expect_pts_error("version: 2\nn_points: 1\n{\n1 2\n}\n", 0, "1");
    expect_pts_error("version: 1\nn_points: 0\n{\n}\n", 0, "2");
    expect_pts_error("version: 1\nn_points: 2\n{\n1 2\n}\n", 0, "5");        /* too few */
    expect_pts_error("version: 1\nn_points: 1\n{\n1 2\n3 4\n}\n", 0, "5");   /* too many */
    expect_pts_error("version: 1\nn_points: 1\n{\n1 2 3\n}\n", 0, "4");      /* 3 numbers */
    expect_pts_error("version: 1\nn_points: 1\n{\nnan 2\n}\n", 0, "4");      /* not finite */
    expect_pts_error("version: 1\nn_points: 1\n1 2\n}\n", 0, "3");           /* no { */
    expect_pts_error("version: 1\nn_points: 1\n{\n1 2\n", 0, "5");           /* no } */
    expect_pts_error("version: 1\nn_points: 1\n{\n1 2\n}\nextra\n", 0, "6"); /* trailing */
    expect_pts_error("version: 1\nn_points: 2\n{\n1 2\n3 4\n}\n", 3, "2");   /* count */
    ck_assert_int_eq(fmio_pts_read("/nonexistent.pts", 0, &got, &n, err, sizeof err), FM_E_IO);
    assert_msg(err, "/nonexistent.pts", NULL);
}
END_TEST

START_TEST(test_setup_fixture)
{
    char err[512];
    fmio_setup s;
    ck_assert_int_eq(fmio_setup_read("fixtures/io/setup_min", &s, err, sizeof err), FM_OK);
    ck_assert_str_eq(s.model, "../head.fmf");
    ck_assert_str_eq(s.model_path, "fixtures/io/setup_min/../head.fmf");
    ck_assert(s.focal == 800.0);
    ck_assert_int_eq(s.n_shots, 2);
    ck_assert_int_eq(s.n_points, 3);
    ck_assert_str_eq(s.shots[0].image, "neutral.pgm");
    ck_assert_str_eq(s.shots[0].image_path, "fixtures/io/setup_min/neutral.pgm");
    ck_assert_str_eq(s.shots[0].pts_path, "fixtures/io/setup_min/neutral.pts");
    ck_assert_int_eq(s.shots[0].prior, FMIO_PRIOR_NEUTRAL);
    ck_assert_str_eq(s.shots[0].lighting, "office");
    ck_assert(s.shots[0].landmarks[0] == 1.5f && s.shots[0].landmarks[5] == 6.25f);
    ck_assert_int_eq(s.shots[1].prior, FMIO_PRIOR_WEIGHTS);
    ck_assert_int_eq(s.shots[1].n_weights, 2);
    ck_assert_str_eq(s.shots[1].weights[1].name, "mouthSmile_R");
    ck_assert(s.shots[1].weights[1].weight == 0.75f);
    ck_assert_str_eq(s.shots[1].lighting, "");
    fmio_image im;
    ck_assert_int_eq(fmio_setup_load_image(&s, 1, FMIO_GRAY, &im, err, sizeof err), FM_OK);
    ck_assert_int_eq(im.width, 4);
    ck_assert_int_eq(im.data[15], 'f');
    fmio_image_free(&im);
    ck_assert_int_eq(fmio_setup_load_image(&s, 2, FMIO_GRAY, &im, err, sizeof err), FM_E_ARG);
    fmio_setup_free(&s);
    ck_assert_int_eq(s.n_shots, 0);
}
END_TEST

START_TEST(test_setup_round_trip)
{
    char err[512];
    float lm[3][4] = {{1, 2, 3, 4}, {5.5f, 6.25f, 7, 8}, {0.1f, 0.2f, 0.3f, 0.4f}};
    fmio_expr_weight w[2] = {{"jawOpen", 0.5f}, {"browInnerUp", 0.123456789f}};
    fmio_shot shots[3];
    memset(shots, 0, sizeof shots);
    const char *names[3] = {"shot_000.png", "shot_001.jpg", "shot_002.pgm"};
    for (int i = 0; i < 3; i++) {
        shots[i].image = (char *)names[i];
        shots[i].landmarks = lm[i];
        shots[i].lighting = (char *)(i == 2 ? "dim" : "office");
    }
    shots[0].prior = FMIO_PRIOR_NEUTRAL;
    shots[1].prior = FMIO_PRIOR_WEIGHTS;
    shots[1].n_weights = 2;
    shots[1].weights = w;
    shots[2].prior = FMIO_PRIOR_UNKNOWN;
    fmio_setup s;
    memset(&s, 0, sizeof s);
    s.model = "user.fmf";
    s.focal = 812.5;
    s.n_points = 2;
    s.n_shots = 3;
    s.shots = shots;
    char dir[512];
    snprintf(dir, sizeof dir, "%s", tmp_path("dir"));
    ck_assert_int_eq(fmio_setup_write(dir, &s, err, sizeof err), FM_OK);
    /* The images are the caller's job. */
    fmio_image im;
    ck_assert_int_eq(fmio_image_alloc(&im, 8, 6, 1, err, sizeof err), FM_OK);
    memset(im.data, 100, 48);
    for (int i = 0; i < 3; i++) {
        char p[600];
        snprintf(p, sizeof p, "%s/%s", dir, names[i]);
        ck_assert_int_eq(fmio_image_save(p, &im, err, sizeof err), FM_OK);
    }
    fmio_image_free(&im);
    fmio_setup r;
    ck_assert_msg(fmio_setup_read(dir, &r, err, sizeof err) == FM_OK, "%s", err);
    ck_assert_str_eq(r.model, "user.fmf");
    ck_assert(r.focal == 812.5);
    ck_assert_int_eq(r.n_shots, 3);
    ck_assert_int_eq(r.n_points, 2);
    for (int i = 0; i < 3; i++) {
        ck_assert_str_eq(r.shots[i].image, names[i]);
        ck_assert_int_eq(r.shots[i].prior, shots[i].prior);
        ck_assert_str_eq(r.shots[i].lighting, shots[i].lighting);
        for (int k = 0; k < 4; k++)
            ck_assert(r.shots[i].landmarks[k] == lm[i][k]);
        fmio_image g;
        ck_assert_int_eq(fmio_setup_load_image(&r, i, FMIO_GRAY, &g, err, sizeof err), FM_OK);
        ck_assert_int_eq(g.width, 8);
        fmio_image_free(&g);
    }
    ck_assert_int_eq(r.shots[1].n_weights, 2);
    ck_assert_str_eq(r.shots[1].weights[0].name, "jawOpen");
    ck_assert(r.shots[1].weights[1].weight == 0.123456789f);
    fmio_setup_free(&r);
    /* Duplicates are refused on write too, also two images sharing a .pts. */
    shots[2].image = (char *)names[0];
    ck_assert_int_eq(fmio_setup_write(dir, &s, err, sizeof err), FM_E_ARG);
    shots[2].image = (char *)"shot_000.jpg";
    ck_assert_int_eq(fmio_setup_write(dir, &s, err, sizeof err), FM_E_ARG);
    ck_assert_ptr_nonnull(strstr(err, "shot_000.jpg"));
}
END_TEST

START_TEST(test_expression_parse)
{
    char err[256];
    fmio_shot sh;
    ck_assert_int_eq(fmio_parse_expression(" - ", &sh, err, sizeof err), FM_OK);
    ck_assert_int_eq(sh.prior, FMIO_PRIOR_UNKNOWN);
    ck_assert_int_eq(fmio_parse_expression("a=1, b = 0", &sh, err, sizeof err), FM_OK);
    ck_assert_int_eq(sh.n_weights, 2);
    ck_assert_str_eq(sh.weights[1].name, "b");
    for (int i = 0; i < 2; i++)
        free(sh.weights[i].name);
    free(sh.weights);
    const char *bad[] = {"", "a=1.5", "a=-0.1", "a=x", "a", "=0.5", "a=0.5,a=0.2", "a=0.5,",
                         "smile 0.5"};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        ck_assert_msg(fmio_parse_expression(bad[i], &sh, err, sizeof err) == FM_E_PARSE,
                      "'%s' accepted", bad[i]);
        ck_assert_int_eq(sh.n_weights, 0);
        ck_assert_ptr_null(sh.weights);
    }
}
END_TEST

static void expect_setup_error(const char *dir, fm_status want, const char *a, const char *b)
{
    char err[1024] = "";
    fmio_setup s;
    fm_status st = fmio_setup_read(dir, &s, err, sizeof err);
    ck_assert_msg(st == want, "%s: got %d (%s), want %d", dir, st, err, want);
    assert_msg(err, a, b);
    ck_assert_int_eq(s.n_shots, 0);
    ck_assert_ptr_null(s.shots);
}

START_TEST(test_setup_malformed_fixtures)
{
    expect_setup_error("fixtures/io/bad/setup_unknown_key", FM_E_PARSE,
                       "fixtures/io/bad/setup_unknown_key/setup.ini:3:", "'focus'");
    expect_setup_error("fixtures/io/bad/manifest_missing_column", FM_E_PARSE,
                       "fixtures/io/bad/manifest_missing_column/manifest.tsv:1:", "'lighting'");
    expect_setup_error("fixtures/io/bad/landmark_mismatch", FM_E_PARSE,
                       "fixtures/io/bad/landmark_mismatch/smile.pts:2:", "expected 3");
    expect_setup_error("fixtures/io/nonexistent", FM_E_IO, "fixtures/io/nonexistent", NULL);
}
END_TEST

/* Build a small setup in FM_TMP with the given manifest body and ini. */
static const char *make_dir(const char *name, const char *ini, const char *manifest)
{
    static char dir[512];
    snprintf(dir, sizeof dir, "%s", tmp_path(name));
    mkdir(dir, 0777);
    char p[700];
    snprintf(p, sizeof p, "%s/setup.ini", dir);
    io_write_text(p, ini);
    snprintf(p, sizeof p, "%s/manifest.tsv", dir);
    io_write_text(p, manifest);
    const char *files[] = {"a.pgm", "b.pgm"};
    for (int i = 0; i < 2; i++) {
        snprintf(p, sizeof p, "%s/%s", dir, files[i]);
        io_write_text(p, "P5 1 1 255\nx");
        snprintf(p, sizeof p, "%s/%c.pts", dir, 'a' + i);
        io_write_text(p, "version: 1\nn_points: 1\n{\n0 0\n}\n");
    }
    return dir;
}

START_TEST(test_setup_malformed_generated)
{
    char want[600], p[700];
    const char *ok_ini = "model = m.fmf\n";
    const char *d = make_dir("w", ok_ini, "image\texpression\tlighting\na.pgm\ta=2\tx\n");
    snprintf(want, sizeof want, "%s/manifest.tsv:2:", d);
    expect_setup_error(d, FM_E_PARSE, want, "[0, 1]");
    d = make_dir("dup", ok_ini,
                 "image\texpression\tlighting\na.pgm\t-\tx\n# comment\n\na.pgm\t-\ty\n");
    snprintf(want, sizeof want, "%s/manifest.tsv:5:", d);
    expect_setup_error(d, FM_E_PARSE, want, "twice");
    d = make_dir("stem", ok_ini, "image\texpression\tlighting\na.pgm\t-\tx\na.png\t-\tx\n");
    snprintf(p, sizeof p, "%s/a.png", d);
    io_write_text(p, "P5 1 1 255\nx");
    snprintf(want, sizeof want, "%s/manifest.tsv:3:", d);
    expect_setup_error(d, FM_E_PARSE, want, "a.pts");
    d = make_dir("noimg", ok_ini, "image\texpression\tlighting\nc.pgm\t-\tx\n");
    snprintf(want, sizeof want, "%s/c.pgm", d);
    expect_setup_error(d, FM_E_IO, want, "manifest.tsv:2:");
    d = make_dir("fields", ok_ini, "image\texpression\tlighting\na.pgm\t-\n");
    snprintf(want, sizeof want, "%s/manifest.tsv:2:", d);
    expect_setup_error(d, FM_E_PARSE, want, "fields");
    d = make_dir("nomodel", "focal = 500\n", "image\texpression\tlighting\na.pgm\t-\tx\n");
    snprintf(want, sizeof want, "%s/setup.ini", d);
    expect_setup_error(d, FM_E_PARSE, want, "model");
    d = make_dir("focal", "model = m\nfocal = -3\n", "image\texpression\tlighting\na.pgm\t-\tx\n");
    snprintf(want, sizeof want, "%s/setup.ini:2:", d);
    expect_setup_error(d, FM_E_PARSE, want, "focal");
    d = make_dir("empty", ok_ini, "image\texpression\tlighting\n");
    expect_setup_error(d, FM_E_PARSE, "manifest.tsv", "no shots");
    /* the missing .pts */
    d = make_dir("nopts", ok_ini, "image\texpression\tlighting\na.pgm\t-\tx\n");
    snprintf(p, sizeof p, "%s/a.pts", d);
    remove(p);
    expect_setup_error(d, FM_E_IO, p, "manifest.tsv:2:");
}
END_TEST

static Suite *setup_suite(void)
{
    Suite *s = suite_create("io_setup");
    TCase *tc = tcase_create("setup");
    tcase_add_test(tc, test_pts_round_trip);
    tcase_add_test(tc, test_pts_malformed);
    tcase_add_test(tc, test_setup_fixture);
    tcase_add_test(tc, test_setup_round_trip);
    tcase_add_test(tc, test_expression_parse);
    tcase_add_test(tc, test_setup_malformed_fixtures);
    tcase_add_test(tc, test_setup_malformed_generated);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(setup_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed == 0 ? EXIT_SUCCESS : EXIT_FAILURE;
}
