/* Check suite: the acceptance test end to end. `fmsynth setup`
 * renders the 60-shot protocol of the procedural head (fmf_face_synth) with
 * exact landmarks (noise-free, and with 1 px Gaussian landmark noise), the
 * focal is removed from setup.ini so it must be estimated, `fmtrain
 * --fit-only` fits it, and the dump is compared with fmsynth's truth.csv /
 * truth.txt. Rendering happens in the fmsynth child process only. */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "face/procedural.h"
#include "runtime/geometry.h"

#define MAXCOL 512

static const char *tmpdir(void)
{
    const char *t = getenv("FM_TMP");
    return t ? t : "/tmp";
}

static const char *build(void)
{
    const char *b = getenv("FM_BUILD");
    return b ? b : "build";
}

static int sh(const char *cmd)
{
    int rc = system(cmd);
    return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

/* Split a line at sep into at most max fields (in place). */
static int split(char *line, char sep, char **out, int max)
{
    int n = 0;
    line[strcspn(line, "\r\n")] = 0;
    char *p = line;
    while (n < max) {
        out[n++] = p;
        char *q = strchr(p, sep);
        if (!q)
            break;
        *q = 0;
        p = q + 1;
    }
    return n;
}

typedef struct fit_dump {
    double focal, mean_res;
    int n_shots, n_expr;
    char names[64][32];
    double x[64][80]; /* per shot: expr..., qw qx qy qz, tx ty tz */
    double res[64];
} fit_dump;

static void read_dump(const char *path, fit_dump *d)
{
    FILE *fp = fopen(path, "r");
    ck_assert_msg(fp != NULL, "no dump %s", path);
    static char line[65536];
    char *f[MAXCOL];
    memset(d, 0, sizeof *d);
    while (fgets(line, sizeof line, fp)) {
        int n = split(line, ' ', f, MAXCOL);
        if (!strcmp(f[0], "focal"))
            d->focal = atof(f[1]);
        else if (!strcmp(f[0], "mean_residual"))
            d->mean_res = atof(f[1]);
        else if (!strcmp(f[0], "expr_names")) {
            d->n_expr = n - 1;
            ck_assert_int_le(d->n_expr, 64);
            for (int j = 1; j < n; j++)
                snprintf(d->names[j - 1], sizeof d->names[0], "%s", f[j]);
        } else if (!strcmp(f[0], "shot")) {
            ck_assert_int_lt(d->n_shots, 64);
            ck_assert_int_eq(n, 3 + d->n_expr + 7);
            d->res[d->n_shots] = atof(f[2]);
            for (int t = 0; t < d->n_expr + 7; t++)
                d->x[d->n_shots][t] = atof(f[3 + t]);
            d->n_shots++;
        }
    }
    fclose(fp);
}

/* Compare the dump with truth.csv (same row order as the manifest). */
static void compare(const char *dir, const fit_dump *d, double focal_true, double *rot_max,
                    double *expr_mae)
{
    char path[600];
    snprintf(path, sizeof path, "%s/truth.csv", dir);
    FILE *fp = fopen(path, "r");
    ck_assert_ptr_nonnull(fp);
    static char line[65536], head[65536];
    char *hf[MAXCOL], *f[MAXCOL];
    ck_assert_ptr_nonnull(fgets(head, sizeof head, fp));
    int nh = split(head, ',', hf, MAXCOL);
    int col_q = -1, col_t = -1, col_e[64];
    for (int c = 0; c < nh; c++) {
        if (!strcmp(hf[c], "qw"))
            col_q = c;
        if (!strcmp(hf[c], "tx"))
            col_t = c;
    }
    for (int j = 0; j < d->n_expr; j++) {
        col_e[j] = -1;
        for (int c = 0; c < nh; c++)
            if (!strcmp(hf[c], d->names[j]))
                col_e[j] = c;
        ck_assert_msg(col_e[j] >= 0, "truth.csv has no column %s", d->names[j]);
    }
    ck_assert(col_q >= 0 && col_t >= 0);
    int row = 0;
    double mae = 0;
    *rot_max = 0;
    const int ne = d->n_expr;
    while (fgets(line, sizeof line, fp) && row < d->n_shots) {
        split(line, ',', f, MAXCOL);
        float qt[4], qf[4], qi[4], dq[4];
        for (int k = 0; k < 4; k++) {
            qt[k] = (float)atof(f[col_q + k]);
            qf[k] = (float)d->x[row][ne + k];
        }
        fm__quat_conj(qt, qi);
        fm__quat_mul(qf, qi, dq);
        double ang = fm__quat_angle(dq) * 180 / M_PI;
        if (ang > *rot_max)
            *rot_max = ang;
        for (int j = 0; j < ne; j++)
            mae += fabs(atof(f[col_e[j]]) - d->x[row][j]);
        row++;
    }
    fclose(fp);
    ck_assert_int_eq(row, d->n_shots);
    *expr_mae = mae / ((double)row * ne);
    fprintf(stderr, "fit_synth %s: focal %.2f (truth %.2f, %.2f%%), mean residual %.4f px, worst "
                    "rotation %.3f deg, expression MAE %.4f\n",
            dir, d->focal, focal_true, 100 * fabs(d->focal - focal_true) / focal_true,
            d->mean_res, *rot_max, *expr_mae);
}

/* Render a setup with fmsynth, drop its focal from setup.ini, fit it. */
static void synth_and_fit(const char *model, const char *name, double noise, fit_dump *d,
                          double *focal_true, char *dir, size_t dir_size)
{
    char cmd[2400], path[700];
    snprintf(dir, dir_size, "%s/%s", tmpdir(), name);
    snprintf(cmd, sizeof cmd,
             "%s/bin/fmsynth setup --model %s --out %s --gray --landmark-noise %g --threads 1 "
             ">%s/%s_synth.log 2>&1",
             build(), model, dir, noise, tmpdir(), name);
    ck_assert_msg(sh(cmd) == 0, "fmsynth failed: see %s/%s_synth.log", tmpdir(), name);
    /* The truth focal, then a setup.ini without it. */
    snprintf(path, sizeof path, "%s/truth.txt", dir);
    FILE *fp = fopen(path, "r");
    ck_assert_ptr_nonnull(fp);
    char line[1024];
    *focal_true = 0;
    while (fgets(line, sizeof line, fp))
        if (sscanf(line, "focal = %lf", focal_true) == 1)
            break;
    fclose(fp);
    ck_assert(*focal_true > 0);
    snprintf(path, sizeof path, "%s/setup.ini", dir);
    fp = fopen(path, "w");
    ck_assert_ptr_nonnull(fp);
    fprintf(fp, "model = model.fmf\n");
    fclose(fp);
    snprintf(cmd, sizeof cmd, "%s/bin/fmtrain --fit-only -q %s %s/%s_fit.txt >%s/%s_fit.log 2>&1",
             build(), dir, tmpdir(), name, tmpdir(), name);
    ck_assert_msg(sh(cmd) == 0, "fmtrain failed: see %s/%s_fit.log", tmpdir(), name);
    snprintf(path, sizeof path, "%s/%s_fit.txt", tmpdir(), name);
    read_dump(path, d);
    ck_assert_int_eq(d->n_shots, 60);
}

static const char *model_path(void)
{
    static char path[600];
    snprintf(path, sizeof path, "%s/fit_synth_head.fmf", tmpdir());
    fmf_face f;
    fmf_face_init(&f);
    char err[256];
    ck_assert_msg(fmf_face_synth(&f, 1, err, sizeof err) == FM_OK, "%s", err);
    ck_assert_msg(fmf_face_write(&f, path, err, sizeof err) == FM_OK, "%s", err);
    fmf_face_free(&f);
    return path;
}

START_TEST(test_synth_noise_free)
{
    static fit_dump d;
    double ft, rot, mae;
    char dir[600];
    synth_and_fit(model_path(), "fit_synth0", 0.0, &d, &ft, dir, sizeof dir);
    compare(dir, &d, ft, &rot, &mae);
    ck_assert_msg(fabs(d.focal - ft) < 0.03 * ft, "focal %g, truth %g", d.focal, ft);
    ck_assert_msg(d.mean_res < 0.1, "mean residual %g px", d.mean_res);
    ck_assert_msg(rot < 1.0, "rotation error %g deg", rot);
    ck_assert_msg(mae < 0.05, "expression MAE %g", mae);
}
END_TEST

START_TEST(test_synth_noise_1px)
{
    static fit_dump d;
    double ft, rot, mae;
    char dir[600];
    synth_and_fit(model_path(), "fit_synth1", 1.0, &d, &ft, dir, sizeof dir);
    compare(dir, &d, ft, &rot, &mae);
    ck_assert_msg(fabs(d.focal - ft) < 0.03 * ft, "focal %g, truth %g", d.focal, ft);
    /* At the noise level: < 1.2 px (the noise itself, sigma 1 px per
     * coordinate, has a mean length of 1.25 px; the fit absorbs a little). */
    ck_assert_msg(d.mean_res < 1.2 && d.mean_res > 0.8, "mean residual %g px", d.mean_res);
}
END_TEST

static Suite *fit_synth_suite(void)
{
    Suite *s = suite_create("fit_synth");
    TCase *tc = tcase_create("fmsynth_setup");
    tcase_set_timeout(tc, 300);
    tcase_add_test(tc, test_synth_noise_free);
    tcase_add_test(tc, test_synth_noise_1px);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(fit_synth_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
