/* Check suite: the fmeval commands that `make eval` (scripts/eval.sh) builds
 * on: compare --per-frame/--thresholds/--brief, plot (SVG), pts-csv and face. */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>

#include "face/face.h"
#include "io/motion_csv.h"
#include "io/pts.h"

#define N_LM 68

static const char *env_or(const char *name, const char *fallback)
{
    const char *v = getenv(name);
    return v && *v ? v : fallback;
}

/* Run "fmeval ARGS"; its first stdout line into out; the exit status. */
static int fmeval(const char *args, char *out, size_t n)
{
    char cmd[4096];
    snprintf(cmd, sizeof cmd, "%s/bin/fmeval %s", env_or("FM_BUILD", "build"), args);
    FILE *p = popen(cmd, "r");
    ck_assert(p != NULL);
    char sink[4096];
    if (!out) {
        out = sink;
        n = sizeof sink;
    }
    out[0] = 0;
    if (!fgets(out, (int)n, p))
        out[0] = 0;
    while (fgets(sink, sizeof sink, p))
        ;
    int st = pclose(p);
    return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
}

static char *slurp(const char *path)
{
    FILE *f = fopen(path, "rb");
    ck_assert_msg(f != NULL, "cannot read %s", path);
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    char *s = malloc((size_t)n + 1);
    ck_assert(s != NULL);
    ck_assert_int_eq((long)fread(s, 1, (size_t)n, f), n);
    s[n] = 0;
    fclose(f);
    return s;
}

/* Ground truth and tracker CSVs of n_frames, tracker off by (dx(f), 0). */
static void write_pair(const char *gt, const char *tr, int n_frames, double (*dx)(int))
{
    char err[256];
    fmio_csv_writer *wg, *wt;
    ck_assert(fmio_csv_writer_open(gt, FMIO_CSV_GT, 0, NULL, N_LM, &wg, err, sizeof err) == FM_OK);
    ck_assert(fmio_csv_writer_open(tr, FMIO_CSV_TRACK, 0, NULL, N_LM, &wt, err, sizeof err) == FM_OK);
    for (int f = 0; f < n_frames; f++) {
        fm_motion m;
        memset(&m, 0, sizeof m);
        m.rot[0] = 1;
        m.trans[2] = -60;
        float g[2 * N_LM], t[2 * N_LM];
        for (int k = 0; k < N_LM; k++) {
            g[2 * k] = 200.0f + 2.0f * (float)k;
            g[2 * k + 1] = 100.0f + (float)(k % 9);
            t[2 * k] = g[2 * k] + (float)dx(f);
            t[2 * k + 1] = g[2 * k + 1];
        }
        ck_assert(fmio_csv_writer_row(wg, 10 + f, f / 30.0, 1, 1, &m, g, err, sizeof err) == FM_OK);
        ck_assert(fmio_csv_writer_row(wt, 10 + f, f / 30.0, 1, 1, &m, t, err, sizeof err) == FM_OK);
    }
    ck_assert(fmio_csv_writer_close(wg, err, sizeof err) == FM_OK);
    ck_assert(fmio_csv_writer_close(wt, err, sizeof err) == FM_OK);
}

static double ramp(int f)
{
    return 0.5 * f; /* RMSE of frame f: 0.5 f px */
}

START_TEST(test_per_frame_thresholds)
{
    const char *tmp = env_or("FM_TMP", "/tmp");
    char gt[512], tr[512], pf[512], args[2048], out[4096];
    snprintf(gt, sizeof gt, "%s/tools_gt.csv", tmp);
    snprintf(tr, sizeof tr, "%s/tools_tr.csv", tmp);
    snprintf(pf, sizeof pf, "%s/tools_pf.csv", tmp);
    write_pair(gt, tr, 20, ramp);
    /* errors 0, 0.5, ..., 9.5: 7 under 3.5, 10 under 5, 13 under 6.5, 16 under 8 */
    snprintf(args, sizeof args, "compare %s %s --thresholds 3.5,5,6.5,8 --format markdown --brief --label T4 --per-frame %s",
             gt, tr, pf);
    ck_assert_int_eq(fmeval(args, out, sizeof out), 0);
    ck_assert_str_eq(out, "| T4 | 35.0% | 50.0% | 65.0% | 80.0% | 4.75 |\n");
    snprintf(args, sizeof args, "compare %s %s --thresholds 1 --format json", gt, tr);
    ck_assert_int_eq(fmeval(args, out, sizeof out), 0);
    ck_assert_msg(strstr(out, "\"under_1px\": 0.1,") != NULL, "%s", out);
    ck_assert_msg(strstr(out, "under_2px") == NULL, "%s", out);

    fmio_csv_table t;
    char err[256];
    ck_assert_msg(fmio_csv_read(pf, &t, err, sizeof err) == FM_OK, "%s", err);
    ck_assert_int_eq(t.n_rows, 20);
    int cf = fmio_csv_col(&t, "frame"), ce = fmio_csv_col(&t, "rmse_px"), ci = fmio_csv_col(&t, "rmse_iod");
    ck_assert(cf >= 0 && ce >= 0 && ci >= 0);
    double iod = hypot(2.0 * (45 - 36), (double)(45 % 9 - 36 % 9));
    for (long r = 0; r < t.n_rows; r++) {
        ck_assert_double_eq_tol(fmio_csv_get(&t, r, cf), 10.0 + (double)r, 1e-9);
        ck_assert_double_eq_tol(fmio_csv_get(&t, r, ce), 0.5 * (double)r, 1e-5);
        ck_assert_double_eq_tol(fmio_csv_get(&t, r, ci), 0.5 * (double)r / iod, 1e-5);
    }
    fmio_csv_table_free(&t);

    snprintf(args, sizeof args, "compare %s %s --thresholds 3,x 2>/dev/null", gt, tr);
    ck_assert_int_eq(fmeval(args, NULL, 0), 2);
    snprintf(args, sizeof args, "compare %s %s --thresholds -1 2>/dev/null", gt, tr);
    ck_assert_int_eq(fmeval(args, NULL, 0), 2);
    snprintf(args, sizeof args, "compare %s %s --per-frame %s/no/such/dir/pf.csv 2>/dev/null", gt, tr, tmp);
    ck_assert_int_ne(fmeval(args, NULL, 0), 0);
}
END_TEST

/* The points="..." list of the n-th <polyline class="series">: count of x,y
 * pairs, all within [0,w] x [0,h]. */
static int polyline_points(const char *svg, int nth, double w, double h)
{
    const char *p = svg;
    for (int i = 0; i <= nth; i++) {
        p = strstr(p, "<polyline class=\"series\"");
        ck_assert_msg(p != NULL, "polyline %d missing", nth);
        p++;
    }
    p = strstr(p, "points=\"");
    ck_assert(p != NULL);
    p += 8;
    int n = 0;
    while (*p != '"') {
        char *end;
        double x = strtod(p, &end);
        ck_assert_msg(end != p && *end == ',', "bad point at %.20s", p);
        p = end + 1;
        double y = strtod(p, &end);
        ck_assert(end != p);
        p = end;
        ck_assert_msg(x >= 0 && x <= w && y >= 0 && y <= h, "point %g,%g outside", x, y);
        n++;
        while (*p == ' ')
            p++;
    }
    return n;
}

static int count_of(const char *s, const char *what)
{
    int n = 0;
    for (const char *p = strstr(s, what); p; p = strstr(p + 1, what))
        n++;
    return n;
}

START_TEST(test_plot_svg)
{
    const char *tmp = env_or("FM_TMP", "/tmp");
    char a[512], b[512], svg[512], args[2048];
    snprintf(a, sizeof a, "%s/plot_a.csv", tmp);
    snprintf(b, sizeof b, "%s/plot_b.csv", tmp);
    FILE *f = fopen(a, "w");
    ck_assert(f != NULL);
    fputs("frame,rmse_px,rmse_iod\n", f);
    for (int i = 0; i < 37; i++)
        fprintf(f, "%d,%g,\n", i, i == 5 ? 50.0 : 1.0 + 0.1 * i); /* one error beyond the axis */
    fclose(f);
    f = fopen(b, "w");
    fputs("frame,rmse_px\n3,2\n4,2.5\n5,1\n", f);
    fclose(f);

    snprintf(svg, sizeof svg, "%s/plot_frames.svg", tmp);
    snprintf(args, sizeof args, "plot %s --title 'A & B <test>' --xlabel 'frame (from 300)' 'a<b=%s' B=%s", svg,
             a, b);
    ck_assert_int_eq(fmeval(args, NULL, 0), 0);
    char *s = slurp(svg);
    ck_assert(strncmp(s, "<?xml version=\"1.0\"", 19) == 0);
    ck_assert(strstr(s, "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"720\" height=\"400\"") != NULL);
    ck_assert(strstr(s, "</svg>\n") != NULL && strstr(s, "</svg>\n")[7] == 0);
    ck_assert_int_eq(count_of(s, "<polyline class=\"series\""), 2);
    ck_assert_int_eq(polyline_points(s, 0, 720, 400), 37);
    ck_assert_int_eq(polyline_points(s, 1, 720, 400), 3);
    /* text is escaped; every element that opens closes */
    ck_assert(strstr(s, "A &amp; B &lt;test&gt;") != NULL);
    ck_assert(strstr(s, ">a&lt;b</text>") != NULL);
    ck_assert(strstr(s, ">frame (from 300)</text>") != NULL);
    ck_assert_int_eq(count_of(s, "<text"), count_of(s, "</text>"));
    ck_assert_int_eq(count_of(s, "<"), count_of(s, ">"));
    free(s);

    snprintf(svg, sizeof svg, "%s/plot_cdf.svg", tmp);
    snprintf(args, sizeof args, "plot %s --kind cdf --xmax 5 A=%s B=%s", svg, a, b);
    ck_assert_int_eq(fmeval(args, NULL, 0), 0);
    s = slurp(svg);
    /* a step curve: the origin, two points per frame, the end of the axis */
    ck_assert_int_eq(polyline_points(s, 0, 720, 400), 2 + 2 * 37);
    ck_assert_int_eq(polyline_points(s, 1, 720, 400), 2 + 2 * 3);
    free(s);

    /* bad input: no NAME=, missing column, missing file, bad kind; nothing written */
    snprintf(svg, sizeof svg, "%s/plot_bad.svg", tmp);
    remove(svg);
    snprintf(args, sizeof args, "plot %s %s 2>/dev/null", svg, a);
    ck_assert_int_ne(fmeval(args, NULL, 0), 0);
    f = fopen(b, "w");
    fputs("frame,err\n1,2\n", f);
    fclose(f);
    snprintf(args, sizeof args, "plot %s B=%s 2>/dev/null", svg, b);
    ck_assert_int_ne(fmeval(args, NULL, 0), 0);
    snprintf(args, sizeof args, "plot %s B=%s/none.csv 2>/dev/null", svg, tmp);
    ck_assert_int_ne(fmeval(args, NULL, 0), 0);
    snprintf(args, sizeof args, "plot %s --kind pie A=%s 2>/dev/null", svg, a);
    ck_assert_int_eq(fmeval(args, NULL, 0), 2);
    f = fopen(svg, "r");
    ck_assert(f == NULL);
}
END_TEST

START_TEST(test_pts_csv)
{
    const char *tmp = env_or("FM_TMP", "/tmp");
    char path[600], pat[600], csv[600], args[2048], err[256];
    for (int fr = 4; fr <= 6; fr++) {
        float xy[6] = {(float)fr, 1.5f, 2.25f, (float)(10 * fr), -3.0f, 0.125f};
        snprintf(path, sizeof path, "%s/pc_%03d.pts", tmp, fr);
        ck_assert(fmio_pts_write(path, xy, 3, err, sizeof err) == FM_OK);
    }
    snprintf(pat, sizeof pat, "%s/pc_%%03d.pts", tmp);
    snprintf(csv, sizeof csv, "%s/pc.csv", tmp);
    snprintf(args, sizeof args, "pts-csv %s --frames 4-6 --start 0 %s", csv, pat);
    ck_assert_int_eq(fmeval(args, NULL, 0), 0);
    fmio_csv_table t;
    ck_assert_msg(fmio_csv_read(csv, &t, err, sizeof err) == FM_OK, "%s", err);
    ck_assert_int_eq(t.n_rows, 3);
    ck_assert_int_eq(t.n_cols, 7);
    for (long r = 0; r < 3; r++) {
        ck_assert_double_eq_tol(fmio_csv_get(&t, r, fmio_csv_col(&t, "frame")), (double)r, 1e-9);
        ck_assert_double_eq_tol(fmio_csv_get(&t, r, fmio_csv_col(&t, "x0")), 4.0 + (double)r, 1e-9);
        ck_assert_double_eq_tol(fmio_csv_get(&t, r, fmio_csv_col(&t, "y1")), 40.0 + 10.0 * (double)r, 1e-9);
        ck_assert_double_eq_tol(fmio_csv_get(&t, r, fmio_csv_col(&t, "y2")), 0.125, 1e-9);
    }
    fmio_csv_table_free(&t);
    /* default numbering: the frame numbers themselves */
    snprintf(args, sizeof args, "pts-csv %s --frames 5-6 %s", csv, pat);
    ck_assert_int_eq(fmeval(args, NULL, 0), 0);
    ck_assert(fmio_csv_read(csv, &t, err, sizeof err) == FM_OK);
    ck_assert_double_eq_tol(fmio_csv_get(&t, 0, fmio_csv_col(&t, "frame")), 5.0, 1e-9);
    fmio_csv_table_free(&t);
    /* a missing frame: error, and the CSV of the run before is kept as it
     * was (no half-written one in its place, docs/bad-inputs.md) */
    char *before = slurp(csv);
    snprintf(args, sizeof args, "pts-csv %s --frames 4-7 %s 2>/dev/null", csv, pat);
    ck_assert_int_eq(fmeval(args, NULL, 0), 1);
    char *after = slurp(csv);
    ck_assert_str_eq(after, before);
    free(before);
    free(after);
    /* a pattern without (or with two) conversions, bad ranges */
    snprintf(args, sizeof args, "pts-csv %s --frames 4-6 %s/pc.pts 2>/dev/null", csv, tmp);
    ck_assert_int_eq(fmeval(args, NULL, 0), 2);
    snprintf(args, sizeof args, "pts-csv %s --frames 4-6 %s/%%d_%%s.pts 2>/dev/null", csv, tmp);
    ck_assert_int_eq(fmeval(args, NULL, 0), 2);
    snprintf(args, sizeof args, "pts-csv %s --frames 6-4 %s 2>/dev/null", csv, pat);
    ck_assert_int_eq(fmeval(args, NULL, 0), 2);
}
END_TEST

START_TEST(test_face)
{
    const char *tmp = env_or("FM_TMP", "/tmp");
    char path[600], args[2048], err[512];
    snprintf(path, sizeof path, "%s/eval_user.fmf", tmp);
    snprintf(args, sizeof args, "face %s --seed 3", path);
    ck_assert_int_eq(fmeval(args, NULL, 0), 0);
    fmf_face f;
    fmf_face_init(&f);
    ck_assert_msg(fmf_face_read(&f, path, err, sizeof err) == FM_OK, "%s", err);
    ck_assert_int_eq(f.n_landmarks, 68);
    ck_assert_int_gt(f.n_expr, 0);
    ck_assert_int_gt(f.n_tris, 0);
    fmf_face_free(&f);
    snprintf(args, sizeof args, "face %s --seed x 2>/dev/null", path);
    ck_assert_int_eq(fmeval(args, NULL, 0), 2);
    snprintf(args, sizeof args, "face %s/no/dir/u.fmf 2>/dev/null", tmp);
    ck_assert_int_eq(fmeval(args, NULL, 0), 1);
}
END_TEST

/* Outputs that are not files are refused, naming them, and stay as they
 * were; an old output survives a failed run (tools/io/outfile.h). */
START_TEST(test_outputs_refused)
{
    const char *tmp = env_or("FM_TMP", "/tmp");
    char a[600], b[600], args[4096], msg[600];
    snprintf(a, sizeof a, "%s/ref_a.csv", tmp);
    snprintf(b, sizeof b, "%s/ref_b.csv", tmp);
    write_pair(a, b, 5, ramp);
    snprintf(msg, sizeof msg, "%s/ref_msg.txt", tmp);
    char pf[600];
    snprintf(pf, sizeof pf, "%s/ref_pf.csv", tmp);
    snprintf(args, sizeof args, "compare %s %s --per-frame %s", a, b, pf);
    ck_assert_int_eq(fmeval(args, NULL, 0), 0);
    static const char *const cmds[] = {"plot /dev/full A=%s", "face /dev/full", "plot %s A=%s",
                                       "compare %s %s --per-frame /dev/null"};
    static const char *const want[] = {"/dev/full: not a regular file",
                                       "/dev/full: not a regular file", "is a directory",
                                       "/dev/null: not a regular file"};
    for (int i = 0; i < 4; i++) {
        char c[1400];
        if (i == 0)
            snprintf(c, sizeof c, cmds[i], pf);
        else if (i == 2)
            snprintf(c, sizeof c, cmds[i], tmp, pf);
        else if (i == 3)
            snprintf(c, sizeof c, cmds[i], a, b);
        else
            snprintf(c, sizeof c, "%s", cmds[i]);
        snprintf(args, sizeof args, "%s 2>%s", c, msg);
        ck_assert_msg(fmeval(args, NULL, 0) == 1, "%s", c);
        char *m = slurp(msg);
        ck_assert_msg(strstr(m, want[i]), "%s: %s", c, m);
        free(m);
    }
    struct stat sb;
    ck_assert_int_eq(stat("/dev/full", &sb), 0);
    ck_assert(S_ISCHR(sb.st_mode));
    ck_assert_int_eq(stat("/dev/null", &sb), 0);
    ck_assert(S_ISCHR(sb.st_mode));
}
END_TEST

int main(void)
{
    Suite *s = suite_create("fmeval_tools");
    TCase *tc = tcase_create("tools");
    tcase_add_test(tc, test_per_frame_thresholds);
    tcase_add_test(tc, test_plot_svg);
    tcase_add_test(tc, test_pts_csv);
    tcase_add_test(tc, test_face);
    tcase_add_test(tc, test_outputs_refused);
    tcase_set_timeout(tc, 60);
    suite_add_tcase(s, tc);
    SRunner *sr = srunner_create(s);
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed == 0 ? EXIT_SUCCESS : EXIT_FAILURE;
}
