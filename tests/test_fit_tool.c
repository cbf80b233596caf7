/* Check suite: `fmtrain --fit-only` on setup directories written by the test
 * (the analytic test head of fit_testface.h saved as .fmf, exact landmarks),
 * its report of suspect labels, and its error paths. */
#include <check.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "fit_testface.h"
#include "io/image.h"
#include "io/setup.h"

static const char *tmpdir(void)
{
    const char *t = getenv("FM_TMP");
    return t ? t : "/tmp";
}

static const char *tool(void)
{
    static char path[512];
    const char *b = getenv("FM_BUILD");
    snprintf(path, sizeof path, "%s/bin/fmtrain", b ? b : "build");
    return path;
}

static char *slurp(const char *path)
{
    FILE *fp = fopen(path, "rb");
    if (!fp)
        return calloc(1, 1);
    fseek(fp, 0, SEEK_END);
    long n = ftell(fp);
    fseek(fp, 0, SEEK_SET);
    char *b = calloc((size_t)n + 1, 1);
    if (fread(b, 1, (size_t)n, fp) != (size_t)n)
        b[0] = 0;
    fclose(fp);
    return b;
}

/* Write DIR with the face (DIR/face.fmf) and the setup s. n_points_written
 * may be less than the model's landmarks (a wrong setup). bad_name: put an
 * expression unknown to the model into shot 16's manifest entry. */
static void write_setup(const char *dir, const fmf_face *f, const tf_setup *s, int n_points_written,
                        int bad_name)
{
    char err[512], path[600];
    mkdir(dir, 0777);
    snprintf(path, sizeof path, "%s/face.fmf", dir);
    ck_assert_msg(fmf_face_write(f, path, err, sizeof err) == FM_OK, "%s", err);
    fmio_setup st;
    memset(&st, 0, sizeof st);
    st.model = "face.fmf";
    st.n_points = n_points_written;
    st.n_shots = s->n_shots;
    st.shots = calloc((size_t)s->n_shots, sizeof *st.shots);
    fmio_expr_weight *ws = calloc((size_t)s->n_shots * s->n_expr, sizeof *ws);
    char(*names)[32] = calloc((size_t)s->n_shots, sizeof *names);
    fmio_image im;
    ck_assert_int_eq(fmio_image_alloc(&im, s->w, s->h, 1, err, sizeof err), FM_OK);
    memset(im.data, 90, (size_t)s->w * s->h);
    for (int i = 0; i < s->n_shots; i++) {
        fmio_shot *sh = &st.shots[i];
        snprintf(names[i], sizeof names[i], "shot_%03d.png", i);
        sh->image = names[i];
        sh->landmarks = s->lm + (size_t)i * s->n_lm * 2;
        sh->lighting = "test";
        const float *pr = s->prior + (size_t)i * s->n_expr;
        sh->weights = ws + (size_t)i * s->n_expr;
        sh->n_weights = 0;
        for (int j = 0; j < s->n_expr; j++)
            if (pr[j] > 0) {
                sh->weights[sh->n_weights].name = f->expr_names[j];
                sh->weights[sh->n_weights].weight = pr[j];
                sh->n_weights++;
            }
        if (bad_name && i == 16) {
            sh->weights[0].name = "noSuchShape";
            sh->n_weights = 1;
        }
        sh->prior = sh->n_weights ? FMIO_PRIOR_WEIGHTS : FMIO_PRIOR_NEUTRAL;
        snprintf(path, sizeof path, "%s/%s", dir, names[i]);
        ck_assert_msg(fmio_image_save_png(path, &im, err, sizeof err) == FM_OK, "%s", err);
    }
    ck_assert_msg(fmio_setup_write(dir, &st, err, sizeof err) == FM_OK, "%s", err);
    fmio_image_free(&im);
    free(st.shots);
    free(ws);
    free(names);
}

static int run(const char *args, const char *tag)
{
    char cmd[2048];
    snprintf(cmd, sizeof cmd, "%s %s >%s/%s.out 2>%s/%s.err", tool(), args, tmpdir(), tag, tmpdir(),
             tag);
    int rc = system(cmd);
    return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

static char *output(const char *tag, const char *ext)
{
    char path[600];
    snprintf(path, sizeof path, "%s/%s.%s", tmpdir(), tag, ext);
    return slurp(path);
}

START_TEST(test_tool_fit_only)
{
    fmf_face f;
    tf_build_face(&f);
    tf_setup s;
    tf_make_setup(&f, &s, 10, 700.0f, 0.0, 0, 77);
    /* Mislabel shot 20's mouth. */
    float *bad = s.lm + (size_t)20 * s.n_lm * 2;
    for (int k = 32; k < 40; k++)
        bad[2 * k + 1] -= 15;
    char dir[512], args[1400], out[600];
    snprintf(dir, sizeof dir, "%s/fit_setup", tmpdir());
    snprintf(out, sizeof out, "%s/fit_out.txt", tmpdir());
    write_setup(dir, &f, &s, s.n_lm, 0);
    snprintf(args, sizeof args, "--fit-only %s %s", dir, out);
    int rc = run(args, "fit_only");
    char *so = output("fit_only", "out"), *se = output("fit_only", "err");
    ck_assert_msg(rc == 0, "rc %d: %s", rc, se);
    ck_assert_msg(strstr(so, "shot_019.png ") != NULL, "%s", so);
    ck_assert_msg(strstr(so, "suspect labels") && strstr(so, "shot_020.png ("), "%s", so);
    /* The mislabelled points are the mouth, 32..39. */
    const char *wl = strstr(so, "shot_020.png: worst landmarks ");
    ck_assert_msg(wl != NULL, "%s", so);
    int w0 = atoi(wl + strlen("shot_020.png: worst landmarks "));
    ck_assert_msg(w0 >= 32 && w0 <= 39, "worst landmark %d", w0);
    ck_assert_msg(strstr(se, "fit: iteration 1") != NULL, "no progress on stderr: %s", se);
    /* The dump. */
    FILE *fp = fopen(out, "r");
    ck_assert_ptr_nonnull(fp);
    char line[8192];
    double focal = 0;
    int nshot = 0, nid = 0, npr = 0, noff = 0;
    while (fgets(line, sizeof line, fp)) {
        if (sscanf(line, "focal %lf", &focal) == 1)
            continue;
        if (strncmp(line, "identity ", 9) == 0) {
            for (char *t = strtok(line + 9, " \n"); t; t = strtok(NULL, " \n"))
                nid++;
        }
        if (strncmp(line, "landmark_offset ", 16) == 0) {
            for (char *t = strtok(line + 16, " \n"); t; t = strtok(NULL, " \n")) {
                /* exact labels but one mislabelled shot: small offsets, 0 on the contour */
                ck_assert_msg(fabs(atof(t)) < 0.2, "landmark offset %s cm", t);
                noff++;
            }
        }
        if (strncmp(line, "point_residual_of ", 18) == 0) {
            int np = 0;
            for (char *t = strtok(line + 18, " \n"); t; t = strtok(NULL, " \n"))
                np++;
            ck_assert_int_eq(np, 1 + f.n_landmarks);
            npr++;
        }
        if (strncmp(line, "shot ", 5) == 0) {
            char name[64];
            double res;
            int n = 0;
            ck_assert_int_eq(sscanf(line, "shot %63s %lf%n", name, &res, &n), 2);
            int nx = 0;
            for (char *t = strtok(line + n, " \n"); t; t = strtok(NULL, " \n"))
                nx++;
            ck_assert_int_eq(nx, f.n_expr + 7);
            if (nshot != 20)
                ck_assert_msg(res < 1.0, "%s residual %g", name, res);
            nshot++;
        }
    }
    fclose(fp);
    ck_assert_int_eq(nshot, s.n_shots);
    ck_assert_int_eq(npr, s.n_shots);
    ck_assert_int_eq(nid, f.n_id);
    ck_assert_int_eq(noff, 3 * f.n_landmarks);
    ck_assert_msg(fabs(focal - 700) < 0.03 * 700, "focal %g", focal);
    free(so);
    free(se);
    /* A known focal on the command line is kept. */
    snprintf(args, sizeof args, "--fit-only -q --focal 690 %s %s", dir, out);
    ck_assert_int_eq(run(args, "fit_focal"), 0);
    char *dump = slurp(out);
    ck_assert_msg(strstr(dump, "focal 690.0000") != NULL, "%s", dump);
    free(dump);
    se = output("fit_focal", "err");
    ck_assert_msg(se[0] == 0, "quiet run wrote to stderr: %s", se);
    free(se);
    tf_setup_free(&s);
    fmf_face_free(&f);
}
END_TEST

START_TEST(test_tool_errors)
{
    char args[1400], dir[512];
    /* No such setup directory. */
    snprintf(args, sizeof args, "--fit-only %s/no-such-setup %s/x.txt", tmpdir(), tmpdir());
    ck_assert_int_ne(run(args, "err_missing"), 0);
    char *se = output("err_missing", "err");
    ck_assert_msg(strstr(se, "no-such-setup") != NULL, "%s", se);
    free(se);
    /* Usage errors. */
    ck_assert_int_eq(run("--fit-only onlyone", "err_usage"), 2);
    ck_assert_int_eq(run("--bogus a b", "err_opt"), 2);
    se = output("err_opt", "err");
    ck_assert_msg(strstr(se, "--bogus") != NULL, "%s", se);
    free(se);
    ck_assert_int_eq(run("--focal -3 a b", "err_focal"), 2);
    ck_assert_int_eq(run("--help", "help"), 0);
    char *so = output("help", "out");
    ck_assert(strstr(so, "--fit-only") != NULL);
    free(so);
    /* Landmark count of the shots differs from the model's. */
    fmf_face f;
    tf_build_face(&f);
    tf_setup s;
    tf_make_setup(&f, &s, 3, 700.0f, 0.0, 0, 5);
    snprintf(dir, sizeof dir, "%s/fit_setup_count", tmpdir());
    write_setup(dir, &f, &s, 30, 0);
    snprintf(args, sizeof args, "--fit-only %s %s/x.txt", dir, tmpdir());
    ck_assert_int_eq(run(args, "err_count"), 1);
    se = output("err_count", "err");
    ck_assert_msg(strstr(se, "30 landmarks") && strstr(se, "has 40"), "%s", se);
    free(se);
    /* An expression the model does not have. */
    snprintf(dir, sizeof dir, "%s/fit_setup_name", tmpdir());
    write_setup(dir, &f, &s, s.n_lm, 1);
    snprintf(args, sizeof args, "--fit-only %s %s/x.txt", dir, tmpdir());
    ck_assert_int_eq(run(args, "err_name"), 1);
    se = output("err_name", "err");
    ck_assert_msg(strstr(se, "noSuchShape") && strstr(se, "shot_016.png"), "%s", se);
    free(se);
    /* Unwritable output. */
    snprintf(dir, sizeof dir, "%s/fit_setup_count", tmpdir());
    write_setup(dir, &f, &s, s.n_lm, 0);
    snprintf(args, sizeof args, "--fit-only -q %s %s/no-dir/x.txt", dir, tmpdir());
    ck_assert_int_eq(run(args, "err_out"), 1);
    se = output("err_out", "err");
    ck_assert_msg(strstr(se, "no-dir/x.txt") != NULL, "%s", se);
    free(se);
    tf_setup_free(&s);
    fmf_face_free(&f);
}
END_TEST

static Suite *fit_tool_suite(void)
{
    Suite *s = suite_create("fit_tool");
    TCase *tc = tcase_create("fmtrain");
    tcase_set_timeout(tc, 120);
    tcase_add_test(tc, test_tool_fit_only);
    tcase_add_test(tc, test_tool_errors);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(fit_tool_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
