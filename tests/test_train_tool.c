/* Check suite: `fmtrain SETUP_DIR MODEL.bin` end to end (fit, then train,
 * then write) on a setup directory written by the test: a blob face
 * (src/trainer/regress_blob.c) saved as a vertex-only .fmf, its blob images
 * as PNGs and exact landmarks as .pts. The model must load in the runtime,
 * not depend on the thread count, and bad options must be refused. */
#include <check.h>
#include <signal.h>
#include <unistd.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>

#include "face/face.h"
#include "fm.h"
#include "io/image.h"
#include "io/pts.h"
#include "io/setup.h"
#include "runtime/geometry.h"
#include "trainer/train.h"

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

/* The info of model.bin bytes, which must load in the runtime; with expr1,
 * expression 1 must have that name. */
static fm_model_info loaded_info(const char *buf, size_t n, const char *expr1)
{
    size_t need;
    ck_assert_int_eq(fm_model_measure(buf, n, &need), FM_OK);
    void *mem = malloc(need);
    fm_model *m;
    ck_assert_int_eq(fm_model_init(mem, need, buf, n, &m), FM_OK);
    fm_model_info info;
    ck_assert_int_eq(fm_model_info_get(m, &info), FM_OK);
    if (expr1)
        ck_assert_str_eq(fm_model_expr_name(m, 1), expr1);
    free(mem);
    return info;
}

#define SMALL "--stages 2 --points 40 --ferns 20 --depth 4 --beta 40 --aug-rot 3 --aug-expr 2"

START_TEST(test_tool_trains_and_writes)
{
    write_blob_setup();
    char args[3200], out1[600], out2[600];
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
    fm_model_info info = loaded_info(b1, n1, "blob1");
    ck_assert_int_eq(info.n_stages, 2);
    ck_assert_int_eq(info.n_points, 40);
    ck_assert_int_eq(info.n_ferns, 20);
    ck_assert_int_eq(info.fern_depth, 4);
    ck_assert_int_eq(info.hist_norm, 1);
    ck_assert_int_eq(info.n_setup, NS);
    ck_assert_int_eq(info.image_width, W);
    ck_assert_int_eq(info.n_refine2d, 3); /* the default 2D refinement */
    free(b2);
    /* --refine2d 0 leaves it out, and --add-refine2d puts the same one back:
     * the file is byte for byte the full training's */
    char out3[600];
    snprintf(out3, sizeof out3, "%s/t3.bin", tmpdir());
    snprintf(args, sizeof args, SMALL " --refine2d 0 -q %s %s", g_dir, out2);
    ck_assert_int_eq(run(args, "train_r2d0"), 0);
    b2 = slurp(out2, &n2);
    ck_assert_int_eq(loaded_info(b2, n2, NULL).n_refine2d, 0);
    ck_assert_uint_lt(n2, n1);
    free(b2);
    snprintf(args, sizeof args, SMALL " -q --add-refine2d %s %s %s", out2, g_dir, out3);
    ck_assert_int_eq(run(args, "add_r2d"), 0);
    size_t n3;
    char *b3 = slurp(out3, &n3);
    ck_assert_ptr_nonnull(b3);
    ck_assert_msg(n3 == n1 && memcmp(b1, b3, n1) == 0, "--add-refine2d wrote another model than training");
    free(b3);
    free(b1);
    /* a model that has one already, or no model: a clear error, exit 1 */
    snprintf(args, sizeof args, SMALL " -q --add-refine2d %s %s %s/t4.bin", out3, g_dir, tmpdir());
    ck_assert_int_eq(run(args, "add_r2d_twice"), 1);
    se = output("add_r2d_twice", "err");
    ck_assert_msg(strstr(se, "t3.bin") && strstr(se, "has a 2D refinement already"), "%s", se);
    free(se);
    snprintf(args, sizeof args, SMALL " -q --add-refine2d %s/none.bin %s %s/t4.bin", tmpdir(), g_dir, tmpdir());
    ck_assert_int_eq(run(args, "add_r2d_none"), 1);
    se = output("add_r2d_none", "err");
    ck_assert_msg(strstr(se, "none.bin: cannot open"), "%s", se);
    free(se);
    /* --no-hist-norm and --bits 16 reach the model. */
    snprintf(args, sizeof args, SMALL " --no-hist-norm --bits 16 -q %s %s", g_dir, out2);
    ck_assert_int_eq(run(args, "train_nohn"), 0);
    b2 = slurp(out2, &n2);
    info = loaded_info(b2, n2, NULL);
    ck_assert_int_eq(info.hist_norm, 0);
    ck_assert_int_eq(info.bin_bits, 16);
    free(b2);
    /* --crop-share reaches the trainer: other ferns (and other bytes) */
    snprintf(args, sizeof args, SMALL " --crop-share 0.5 -q %s %s", g_dir, out1);
    ck_assert_int_eq(run(args, "train_crop"), 0);
    b1 = slurp(out1, &n1);
    b2 = slurp(out3, &n2); /* the default training of above */
    ck_assert_ptr_nonnull(b1);
    ck_assert_ptr_nonnull(b2);
    ck_assert(n1 != n2 || memcmp(b1, b2, n1) != 0);
    free(b1);
    free(b2);
    /* --appearance log reaches the model; --pair-dist changes the ferns */
    snprintf(args, sizeof args, SMALL " --appearance log -q %s %s", g_dir, out2);
    ck_assert_int_eq(run(args, "train_log"), 0);
    b2 = slurp(out2, &n2);
    ck_assert_int_eq(loaded_info(b2, n2, NULL).hist_norm, 2);
    snprintf(args, sizeof args, SMALL " --appearance log --pair-dist 0.2 -q %s %s", g_dir, out1);
    ck_assert_int_eq(run(args, "train_log_close"), 0);
    b1 = slurp(out1, &n1);
    ck_assert(n1 != n2 || memcmp(b1, b2, n1) != 0);
    free(b1);
    free(b2);
    /* --bin-rank 4 writes the bins in a basis (model.bin flag bit 4); the
     * default (off) and --bin-rank 20 (at least this model's dim 10) leave
     * it plain; --rebasis gives the plain model's ferns the same basis, and
     * refuses a model that has one */
    snprintf(args, sizeof args, SMALL " --bin-rank 4 -q %s %s", g_dir, out1);
    ck_assert_int_eq(run(args, "train_rank4"), 0);
    b1 = slurp(out1, &n1);
    ck_assert_uint_eq((unsigned char)b1[6] & 16u, 16u);
    ck_assert_int_eq(loaded_info(b1, n1, NULL).n_stages, 2);
    snprintf(args, sizeof args, SMALL " --bin-rank 20 --refine2d-rank off -q %s %s", g_dir, out2);
    ck_assert_int_eq(run(args, "train_rank20"), 0);
    b2 = slurp(out2, &n2);
    ck_assert_uint_eq((unsigned char)b2[6] & 16u, 0u);
    free(b2);
    /* the default: plain regressor bins, the refinement's moves in a
     * basis (--refine2d-rank 32), which sets the flag */
    snprintf(args, sizeof args, SMALL " -q %s %s", g_dir, out2);
    ck_assert_int_eq(run(args, "train_default"), 0);
    b2 = slurp(out2, &n2);
    ck_assert_uint_eq((unsigned char)b2[6] & 16u, 16u);
    ck_assert_int_ge(loaded_info(b2, n2, NULL).n_refine2d, 1);
    free(b2);
    char out5[600];
    snprintf(out5, sizeof out5, "%s/t5.bin", tmpdir());
    /* --rebasis of such a model: its refinement is factored already, and the
     * error says how to keep it (docs/training.md "Bin basis") */
    snprintf(args, sizeof args, "--rebasis -q %s %s", out2, out5);
    ck_assert_int_eq(run(args, "rebasis_default"), 1);
    se = output("rebasis_default", "err");
    ck_assert_msg(strstr(se, "in a basis already") && strstr(se, "--refine2d-rank off"), "%s", se);
    free(se);
    snprintf(args, sizeof args, "--rebasis -q --refine2d-rank off %s %s", out2, out5);
    ck_assert_int_eq(run(args, "rebasis_default_keep"), 0);
    snprintf(args, sizeof args, SMALL " --refine2d-rank off -q %s %s", g_dir, out2);
    ck_assert_int_eq(run(args, "train_r2d_plain"), 0);
    b2 = slurp(out2, &n2);
    ck_assert_uint_eq((unsigned char)b2[6] & 16u, 0u);
    free(b2);
    snprintf(args, sizeof args, "--rebasis -q --bin-rank 4 %s %s", out2, out5);
    ck_assert_int_eq(run(args, "rebasis"), 0);
    size_t n5;
    char *b5 = slurp(out5, &n5);
    ck_assert_uint_eq((unsigned char)b5[6] & 16u, 16u);
    ck_assert(n5 < n2);
    ck_assert_uint_eq(n5, n1); /* the same shapes as trained with --bin-rank 4 */
    ck_assert_int_eq(loaded_info(b5, n5, NULL).n_ferns, 20);
    /* --refine2d-rank with --rebasis factors the refinement too: the same
     * model but for the refinement's bins, fewer bytes, and it loads */
    const int n_r2d = loaded_info(b5, n5, NULL).n_refine2d;
    ck_assert_int_ge(n_r2d, 1);
    snprintf(args, sizeof args, "--rebasis -q --bin-rank 4 --refine2d-rank 3 %s %s", out2, out1);
    ck_assert_int_eq(run(args, "rebasis_r2d"), 0);
    size_t n6;
    char *b6 = slurp(out1, &n6);
    ck_assert_uint_lt(n6, n5);
    ck_assert_int_eq(loaded_info(b6, n6, NULL).n_refine2d, n_r2d);
    free(b6);
    free(b1);
    free(b5);
    snprintf(args, sizeof args, "--rebasis -q --bin-rank 4 %s %s", out5, out1);
    ck_assert_int_eq(run(args, "rebasis_twice"), 1);
    se = output("rebasis_twice", "err");
    ck_assert_msg(strstr(se, "in a basis already") != NULL, "%s", se);
    free(se);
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

/* fmtrain ARGS exits 2 (a bad option) and, with msg, says msg on stderr. */
static void refused(const char *args, const char *tag, const char *msg)
{
    ck_assert_int_eq(run(args, tag), 2);
    if (!msg)
        return;
    char *se = output(tag, "err");
    ck_assert_msg(strstr(se, msg) != NULL, "%s: %s", args, se);
    free(se);
}

START_TEST(test_tool_bad_options)
{
    refused("--depth 9 a b", "bad_depth", "--depth");
    refused("--iterations 0.5 a b", "bad_iterations", "--iterations needs an integer");
    refused("--points 2.5 a b", "bad_points", "integer");
    refused("--bits 12 a b", "bad_bits", NULL);
    refused("--appearance gamma a b", "bad_appearance", "raw, rank, log or logz");
    refused("--pair-dist -1 a b", "bad_pair_dist", NULL);
    refused("--crop-share 1.5 a b", "bad_crop_share", "--crop-share");
    refused("--relight-falloff 5 a b", "bad_falloff", "--relight-falloff");
    refused("--relight-falloff -1 a b", "bad_falloff_neg", "--relight-falloff");
    refused("--bin-rank 0 a b", "bad_rank0", NULL);
    refused("--bin-rank some a b", "bad_rank", "--bin-rank needs auto, off or");
    refused("--bin-energy 1.5 a b", "bad_energy", "--bin-energy");
    refused("--refine2d-rank 65 a b", "bad_r2d_rank", "--refine2d-rank needs auto, off or 1..64");
    refused("--relight 8 --room-video v.y4m a b", "bad_room_pair", "--room-video and --room-track go together");
    refused("--room-video v.y4m --room-track t.csv a b", "bad_room_relight", "--room-video needs relit copies");
    refused("--relight 8 --room-copies 2 a b", "bad_room_copies", "--room-copies needs --room-video");
    refused("--relight 8 --room-copies 256 a b", "bad_room_copies_range", "--room-copies");
    /* a clip or track that cannot be read is named before the fit */
    refused("--relight 8 --room-video /nonexistent/v.y4m --room-track t.csv a b", "bad_room_file",
            "--room-video /nonexistent/v.y4m: No such file");
    ck_assert_int_eq(run("--rebasis no-such.bin out.bin", "rebasis_missing"), 1);
    ck_assert_int_eq(run("--threads", "bad_threads"), 2);
    ck_assert_int_eq(run("--help", "help"), 0);
    char *so = output("help", "out");
    ck_assert_msg(strstr(so, "--ferns K") && strstr(so, "--no-hist-norm"), "%s", so);
    free(so);
}
END_TEST

/* ---- bad setups and outputs (docs/bad-inputs.md) -------------------------- */

/* A copy of the blob setup as tmp/<name>, its path in dir. */
static void copy_setup(const char *name, char *dir, size_t n)
{
    char cmd[2000];
    snprintf(dir, n, "%s/%s", tmpdir(), name);
    snprintf(cmd, sizeof cmd, "rm -rf '%s' && cp -r '%s' '%s'", dir, g_dir, dir);
    ck_assert_int_eq(system(cmd), 0);
}

/* Rewrites shot i's .pts in dir: every point moved to scale * p + shift. */
static void move_pts(const char *dir, int i, float scale, float shift)
{
    char path[800], err[512];
    float *xy;
    int n;
    snprintf(path, sizeof path, "%s/shot%02d.pts", dir, i);
    ck_assert_msg(fmio_pts_read(path, 0, &xy, &n, err, sizeof err) == FM_OK, "%s", err);
    for (int k = 0; k < 2 * n; k++)
        xy[k] = scale * xy[k] + shift;
    ck_assert_msg(fmio_pts_write(path, xy, n, err, sizeof err) == FM_OK, "%s", err);
    free(xy);
}

/* fmtrain --fit-only on dir must exit 1 before fitting, naming want. */
static void setup_fails(const char *tag, const char *dir, const char *want)
{
    char args[1600];
    snprintf(args, sizeof args, "--fit-only -q %s %s/%s.txt", dir, tmpdir(), tag);
    int rc = run(args, tag);
    char *se = output(tag, "err"), *so = output(tag, "out");
    ck_assert_msg(rc == 1, "%s: exit %d: %s", tag, rc, se);
    ck_assert_msg(strstr(se, want), "%s: no '%s' in: %s", tag, want, se);
    ck_assert_msg(!strstr(so, "fit:") && !strstr(so, "no suspect labels"), "%s: fitted: %s", tag,
                  so);
    free(se);
    free(so);
}

START_TEST(test_tool_bad_setups)
{
    write_blob_setup();
    char dir[600], path[800], cmd[2000];
    /* Every shot's landmarks outside the image (labels of a bigger image). */
    copy_setup("bad_out", dir, sizeof dir);
    for (int i = 0; i < NS; i++)
        move_pts(dir, i, 1.0f, 1000.0f);
    setup_fails("bad_out", dir, "shot00.pts: 24 of the 24 landmarks are outside the 160x120 image");
    /* One shot scaled by 1e30. */
    copy_setup("bad_scale", dir, sizeof dir);
    move_pts(dir, 3, 1e30f, 0.0f);
    setup_fails("bad_scale", dir, "shot03.pts:");
    /* All points on one pixel. */
    copy_setup("bad_pixel", dir, sizeof dir);
    move_pts(dir, 5, 0.0f, 60.0f);
    setup_fails("bad_pixel", dir, "shot05.pts: the landmarks span 0 x 0 px");
    /* Every shot the same landmarks. */
    copy_setup("bad_same", dir, sizeof dir);
    snprintf(cmd, sizeof cmd, "for i in 1 2 3 4 5 6 7; do cp '%s/shot00.pts' '%s/shot0'$i.pts; done",
             dir, dir);
    ck_assert_int_eq(system(cmd), 0);
    setup_fails("bad_same", dir, "all 8 shots have the same landmarks");
    /* A NaN: its line, and nothing about the landmark count. */
    copy_setup("bad_nan", dir, sizeof dir);
    snprintf(path, sizeof path, "%s/shot02.pts", dir);
    char *t = slurp(path, NULL);
    char *l = strstr(t, "\n{\n") + 3, *sp = strchr(l, ' ');
    FILE *fp = fopen(path, "w");
    fprintf(fp, "%.*snan%s", (int)(l - t), t, sp); /* the first x is NaN */
    fclose(fp);
    free(t);
    setup_fails("bad_nan", dir, "shot02.pts:4: point 1 of 24 is not a finite number");
    char *se = output("bad_nan", "err");
    ck_assert_msg(!strstr(se, "same landmark count"), "%s", se);
    free(se);
    /* A shot with another landmark count says so. */
    copy_setup("bad_count", dir, sizeof dir);
    float xy[20];
    for (int k = 0; k < 20; k++)
        xy[k] = 50.0f + (float)k;
    char err[512];
    snprintf(path, sizeof path, "%s/shot04.pts", dir);
    ck_assert_int_eq(fmio_pts_write(path, xy, 10, err, sizeof err), FM_OK);
    setup_fails("bad_count", dir, "shot04.pts:2: n_points is 10, expected 24");
    /* A copied .pts and few shots: warnings, the fit runs. */
    copy_setup("warn_copy", dir, sizeof dir);
    snprintf(cmd, sizeof cmd, "cp '%s/shot01.pts' '%s/shot06.pts'", dir, dir);
    ck_assert_int_eq(system(cmd), 0);
    char args[1600];
    snprintf(args, sizeof args, "--fit-only -q %s %s/warn_copy.txt", dir, tmpdir());
    ck_assert_int_eq(run(args, "warn_copy"), 0);
    se = output("warn_copy", "err");
    ck_assert_msg(strstr(se, "warning:") && strstr(se, "shot06.pts = ") &&
                      strstr(se, "shot01.pts (a copied file?)") && strstr(se, "only 8 shots"),
                  "%s", se);
    free(se);
}
END_TEST

/* The temporary of out in its folder (outfile.h: "OUT.tmpXXXXXX"), if any. */
static int has_temp(const char *folder, const char *base)
{
    char cmd[1200];
    snprintf(cmd, sizeof cmd, "ls '%s' | grep -q '^%s\\.tmp'", folder, base);
    return system(cmd) == 0;
}

START_TEST(test_tool_bad_outputs)
{
    write_blob_setup();
    char args[1600], out[600];
    /* A device is refused before anything else and stays a device. */
    snprintf(args, sizeof args, SMALL " %s /dev/full", g_dir);
    ck_assert_int_eq(run(args, "out_dev"), 1);
    char *se = output("out_dev", "err");
    ck_assert_msg(strstr(se, "/dev/full: not a regular file"), "%s", se);
    ck_assert_msg(!strstr(se, "shots of"), "read the setup first: %s", se);
    free(se);
    struct stat sb;
    ck_assert_int_eq(stat("/dev/full", &sb), 0);
    ck_assert(S_ISCHR(sb.st_mode));
    /* A directory, and a folder where nothing can be made: before the fit. */
    snprintf(args, sizeof args, SMALL " %s %s", g_dir, tmpdir());
    ck_assert_int_eq(run(args, "out_dir"), 1);
    se = output("out_dir", "err");
    ck_assert_msg(strstr(se, "is a directory"), "%s", se);
    free(se);
    snprintf(args, sizeof args, "--fit-only %s /proc/fit.txt", g_dir);
    ck_assert_int_eq(run(args, "out_proc"), 1);
    se = output("out_proc", "err");
    char *so = output("out_proc", "out");
    ck_assert_msg(strstr(se, "/proc/fit.txt: cannot write in the folder /proc"), "%s", se);
    ck_assert_msg(!strstr(so, "fit:"), "fitted before finding the bad path: %s", so);
    free(se);
    free(so);
    /* A failed run keeps the old model and leaves no temporary. */
    snprintf(out, sizeof out, "%s/keep.bin", tmpdir());
    FILE *f = fopen(out, "w");
    fputs("old model\n", f);
    fclose(f);
    snprintf(args, sizeof args, SMALL " %s/no_such_setup %s", tmpdir(), out);
    ck_assert_int_eq(run(args, "out_keep"), 1);
    char *t = slurp(out, NULL);
    ck_assert_str_eq(t, "old model\n");
    free(t);
    ck_assert(!has_temp(tmpdir(), "keep.bin"));
    /* SIGINT while it works: the temporary goes, the old model stays, and
     * fmtrain dies of the signal. */
    char exe[600], stages[16];
    const char *b = getenv("FM_BUILD");
    snprintf(exe, sizeof exe, "%s/bin/fmtrain", b ? b : "build");
    snprintf(stages, sizeof stages, "%d", FMT_TRAIN_MAX_STAGES);
    pid_t pid = fork();
    ck_assert_int_ge(pid, 0);
    if (pid == 0) {
        freopen("/dev/null", "w", stdout);
        freopen("/dev/null", "w", stderr);
        execl(exe, exe, "-q", "--stages", stages, "--ferns", "2000", g_dir, out, (char *)NULL);
        _exit(127);
    }
    int seen = 0;
    for (int i = 0; i < 400 && !seen; i++) {
        usleep(20000);
        seen = has_temp(tmpdir(), "keep.bin");
    }
    ck_assert_msg(seen, "fmtrain made no temporary");
    kill(pid, SIGINT);
    int status;
    ck_assert_int_eq(waitpid(pid, &status, 0), pid);
    ck_assert_msg(WIFSIGNALED(status) && WTERMSIG(status) == SIGINT, "status %d", status);
    t = slurp(out, NULL);
    ck_assert_str_eq(t, "old model\n");
    free(t);
    ck_assert(!has_temp(tmpdir(), "keep.bin"));
}
END_TEST

int main(void)
{
    Suite *s = suite_create("train_tool");
    TCase *tc = tcase_create("train_tool");
    tcase_set_timeout(tc, 120);
    tcase_add_test(tc, test_tool_trains_and_writes);
    tcase_add_test(tc, test_tool_bad_options);
    tcase_add_test(tc, test_tool_bad_setups);
    tcase_add_test(tc, test_tool_bad_outputs);
    suite_add_tcase(s, tc);
    SRunner *sr = srunner_create(s);
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
