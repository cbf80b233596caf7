/* Check suite: `fmtrain SETUP_DIR MODEL.bin` end to end (fit, then train,
 * then write) on a setup directory written by the test: a blob face
 * (src/trainer/regress_blob.c) saved as a vertex-only .fmf, its blob images
 * as PNGs and exact landmarks as .pts. The model must load in the runtime,
 * not depend on the thread count, and bad options must be refused. */
#include <check.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>

#include "face.h"
#include "fm.h"
#include "geometry.h"
#include "image.h"
#include "setup.h"
#include "train.h"

#define W 160
#define H 120
#define NL 24
#define NE 3
#define DIM (NE + 7)
#define NS 8
#define FOCAL 200.0f

static const char *tmpdir(void)
{
    const char *t = getenv("FM_TMP");
    return t ? t : "/tmp";
}

static int run(const char *args, const char *tag)
{
    char cmd[2048];
    const char *b = getenv("FM_BUILD");
    snprintf(cmd, sizeof cmd, "%s/bin/fmtrain %s >%s/%s.out 2>%s/%s.err", b ? b : "build", args,
             tmpdir(), tag, tmpdir(), tag);
    int rc = system(cmd);
    return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

static char *slurp(const char *path, size_t *len)
{
    FILE *fp = fopen(path, "rb");
    if (!fp)
        return NULL;
    fseek(fp, 0, SEEK_END);
    long n = ftell(fp);
    fseek(fp, 0, SEEK_SET);
    char *b = calloc((size_t)n + 1, 1);
    if (fread(b, 1, (size_t)n, fp) != (size_t)n)
        n = 0;
    fclose(fp);
    if (len)
        *len = (size_t)n;
    return b;
}

static char *output(const char *tag, const char *ext)
{
    char path[600];
    snprintf(path, sizeof path, "%s/%s.%s", tmpdir(), tag, ext);
    char *s = slurp(path, NULL);
    return s ? s : calloc(1, 1);
}

static char g_dir[400];

/* The setup directory: face.fmf, 8 shots with priors = the true weights. */
static void write_blob_setup(void)
{
    fmt__blob_face bf;
    ck_assert_int_eq(fmt__blob_face_make(&bf, NL, NE, 5), FM_OK);
    fmf_face f;
    fmf_face_init(&f);
    f.n_verts = NL;
    f.neutral = malloc(sizeof(float) * NL * 3);
    memcpy(f.neutral, bf.b0, sizeof(float) * NL * 3);
    f.n_expr = NE;
    f.expr_names = calloc(NE, sizeof *f.expr_names);
    f.expr_basis = malloc(sizeof(float) * NE * NL * 3);
    memcpy(f.expr_basis, bf.deltas, sizeof(float) * NE * NL * 3);
    f.n_landmarks = NL;
    f.landmarks = calloc(NL, sizeof *f.landmarks);
    for (int k = 0; k < NL; k++) {
        f.landmarks[k].v[0] = f.landmarks[k].v[1] = f.landmarks[k].v[2] = k;
        f.landmarks[k].w[0] = 1;
    }
    for (int e = 0; e < NE; e++)
        snprintf(f.expr_names[e], FMF_NAME_MAX, "blob%d", e);
    char err[512], path[1024];
    snprintf(g_dir, sizeof g_dir, "%s/train_setup", tmpdir());
    mkdir(g_dir, 0777);
    snprintf(path, sizeof path, "%s/face.fmf", g_dir);
    ck_assert_msg(fmf_face_write(&f, path, err, sizeof err) == FM_OK, "%s", err);

    fmio_setup st;
    memset(&st, 0, sizeof st);
    st.model = "face.fmf";
    st.focal = FOCAL;
    st.n_points = NL;
    st.n_shots = NS;
    fmio_shot shots[NS];
    fmio_expr_weight ws[NS][NE];
    char names[NS][32];
    float lm[NS][NL * 2];
    memset(shots, 0, sizeof shots);
    st.shots = shots;
    fmio_image im;
    ck_assert_int_eq(fmio_image_alloc(&im, W, H, 1, err, sizeof err), FM_OK);
    uint32_t s = 99;
    for (int i = 0; i < NS; i++) {
        float x[DIM];
        for (int e = 0; e < NE; e++) {
            s = s * 1664525u + 1013904223u;
            x[e] = (e + i) % 3 == 0 ? 0.0f : (float)((s >> 8) % 1000) / 1000.0f;
        }
        float axis[3] = {(float)(i % 3) - 1.0f, (float)(i % 2) - 0.5f, 0.1f};
        fm__quat_from_axis_angle(axis, 0.04f * (float)i, x + NE);
        x[NE + 4] = 0.3f * (float)(i % 4) - 0.5f;
        x[NE + 5] = 0.2f * (float)(i % 3) - 0.2f;
        x[NE + 6] = -60.0f + 0.5f * (float)(i % 2);
        fmt__blob_render(&bf, x, FOCAL, W, H, i % 2 ? 0.8f : 1.0f, i % 2 ? 15.0f : 0.0f, im.data);
        snprintf(names[i], sizeof names[i], "shot%02d.png", i);
        snprintf(path, sizeof path, "%s/%s", g_dir, names[i]);
        ck_assert_msg(fmio_image_save_png(path, &im, err, sizeof err) == FM_OK, "%s", err);
        /* exact landmarks */
        ck_assert(fmt__blob_landmarks(&bf, x, FOCAL, W, H, lm[i]));
        shots[i].image = names[i];
        shots[i].landmarks = lm[i];
        shots[i].lighting = i % 2 ? "dim" : "office";
        shots[i].weights = ws[i];
        for (int e = 0; e < NE; e++)
            if (x[e] > 0) {
                ws[i][shots[i].n_weights].name = f.expr_names[e];
                ws[i][shots[i].n_weights].weight = x[e];
                shots[i].n_weights++;
            }
        shots[i].prior = shots[i].n_weights ? FMIO_PRIOR_WEIGHTS : FMIO_PRIOR_NEUTRAL;
    }
    ck_assert_msg(fmio_setup_write(g_dir, &st, err, sizeof err) == FM_OK, "%s", err);
    fmio_image_free(&im);
    fmf_face_free(&f);
    fmt__blob_face_free(&bf);
}

#define SMALL "--stages 2 --points 40 --ferns 20 --depth 4 --beta 40 --aug-rot 3 --aug-expr 2"

START_TEST(test_tool_trains_and_writes)
{
    write_blob_setup();
    char args[1600], out1[600], out2[600];
    snprintf(out1, sizeof out1, "%s/t2.bin", tmpdir());
    snprintf(out2, sizeof out2, "%s/t1.bin", tmpdir());
    snprintf(args, sizeof args, SMALL " --threads 2 %s %s", g_dir, out1);
    int rc = run(args, "train2");
    char *so = output("train2", "out"), *se = output("train2", "err");
    ck_assert_msg(rc == 0, "rc %d: %s", rc, se);
    ck_assert_msg(strstr(so, "train: ") && strstr(so, "2 lighting tag(s)"), "%s", so);
    ck_assert_msg(strstr(so, "error per stage"), "%s", so);
    ck_assert_msg(strstr(se, "lighting tag 1 = 'dim'") && strstr(se, "stage 2/2"), "%s", se);
    /* The three stage errors printed decrease. */
    const char *e = strstr(so, "error per stage (mean landmark px):");
    ck_assert_ptr_nonnull(e);
    double a, b, c;
    ck_assert_int_eq(sscanf(e + strlen("error per stage (mean landmark px):"), "%lf %lf %lf", &a,
                            &b, &c),
                     3);
    ck_assert_msg(b < a && c < b, "errors %g %g %g", a, b, c);
    free(so);
    free(se);
    snprintf(args, sizeof args, SMALL " --threads 1 -q %s %s", g_dir, out2);
    ck_assert_int_eq(run(args, "train1"), 0);
    size_t n1, n2;
    char *b1 = slurp(out1, &n1), *b2 = slurp(out2, &n2);
    ck_assert_ptr_nonnull(b1);
    ck_assert_ptr_nonnull(b2);
    ck_assert_uint_eq(n1, n2);
    ck_assert_msg(memcmp(b1, b2, n1) == 0, "1 and 2 threads wrote different models");
    /* The runtime loads it. */
    size_t need;
    ck_assert_int_eq(fm_model_measure(b1, n1, &need), FM_OK);
    void *mem = malloc(need);
    fm_model *m;
    ck_assert_int_eq(fm_model_init(mem, need, b1, n1, &m), FM_OK);
    fm_model_info info;
    ck_assert_int_eq(fm_model_info_get(m, &info), FM_OK);
    ck_assert_int_eq(info.n_stages, 2);
    ck_assert_int_eq(info.n_points, 40);
    ck_assert_int_eq(info.n_ferns, 20);
    ck_assert_int_eq(info.fern_depth, 4);
    ck_assert_int_eq(info.hist_norm, 1);
    ck_assert_int_eq(info.n_setup, NS);
    ck_assert_int_eq(info.image_width, W);
    ck_assert_str_eq(fm_model_expr_name(m, 1), "blob1");
    free(mem);
    free(b1);
    free(b2);
    /* --no-hist-norm and --bits 16 reach the model. */
    snprintf(args, sizeof args, SMALL " --no-hist-norm --bits 16 -q %s %s", g_dir, out2);
    ck_assert_int_eq(run(args, "train_nohn"), 0);
    b2 = slurp(out2, &n2);
    ck_assert_int_eq(fm_model_measure(b2, n2, &need), FM_OK);
    mem = malloc(need);
    ck_assert_int_eq(fm_model_init(mem, need, b2, n2, &m), FM_OK);
    ck_assert_int_eq(fm_model_info_get(m, &info), FM_OK);
    ck_assert_int_eq(info.hist_norm, 0);
    ck_assert_int_eq(info.bin_bits, 16);
    free(mem);
    free(b2);
    /* An output that cannot be written: a clear error naming it, exit 1. */
    snprintf(out2, sizeof out2, "%s/no-such-dir/m.bin", tmpdir());
    snprintf(args, sizeof args, SMALL " %s %s", g_dir, out2);
    ck_assert_int_eq(run(args, "train_badout"), 1);
    se = output("train_badout", "err");
    ck_assert_msg(strstr(se, "no-such-dir/m.bin") && strstr(se, "cannot write"), "%s", se);
    ck_assert_msg(strstr(se, "stage 1/") == NULL, "trained before finding the bad path: %s", se);
    free(se);
}
END_TEST

START_TEST(test_tool_bad_options)
{
    ck_assert_int_eq(run("--depth 9 a b", "bad_depth"), 2);
    char *se = output("bad_depth", "err");
    ck_assert_msg(strstr(se, "--depth") != NULL, "%s", se);
    free(se);
    ck_assert_int_eq(run("--points 2.5 a b", "bad_points"), 2);
    se = output("bad_points", "err");
    ck_assert_msg(strstr(se, "integer") != NULL, "%s", se);
    free(se);
    ck_assert_int_eq(run("--bits 12 a b", "bad_bits"), 2);
    ck_assert_int_eq(run("--threads", "bad_threads"), 2);
    ck_assert_int_eq(run("--help", "help"), 0);
    char *so = output("help", "out");
    ck_assert_msg(strstr(so, "--ferns K") && strstr(so, "--no-hist-norm"), "%s", so);
    free(so);
}
END_TEST

int main(void)
{
    Suite *s = suite_create("train_tool");
    TCase *tc = tcase_create("train_tool");
    tcase_set_timeout(tc, 120);
    tcase_add_test(tc, test_tool_trains_and_writes);
    tcase_add_test(tc, test_tool_bad_options);
    suite_add_tcase(s, tc);
    SRunner *sr = srunner_create(s);
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
