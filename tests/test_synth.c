/* Check suite: the fmsynth tool ($FM_BUILD/bin/fmsynth) on the procedural
 * head: setup directories read back by libfmio with the truth consistent,
 * the GT CSV read back and re-derived from its own motion columns, the same
 * seed giving the same bytes, the motion being smooth and co-articulated, and
 * bad arguments failing cleanly. Rendering happens in the child processes
 * (the tool), never in this process. */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>

#include "face/face.h"
#include "face/procedural.h"
#include "io/image.h"
#include "io/motion_csv.h"
#include "io/setup.h"
#include "io/video.h"
#include "render/render.h"

static const char *tmpdir(void)
{
    const char *t = getenv("FM_TMP");
    return t ? t : "/tmp";
}

static char model_path[512];

/* The procedural head as a model file in FM_TMP (no GL involved). */
static void write_model(fmf_face *f)
{
    char err[512];
    fmf_face_init(f);
    ck_assert_msg(fmf_face_synth(f, 3, err, sizeof err) == FM_OK, "%s", err);
    snprintf(model_path, sizeof model_path, "%s/synth_head.fmf", tmpdir());
    ck_assert_msg(fmf_face_write(f, model_path, err, sizeof err) == FM_OK, "%s", err);
}

static int run(const char *args, const char *tag)
{
    char cmd[4096];
    const char *b = getenv("FM_BUILD");
    snprintf(cmd, sizeof cmd, "%s/bin/fmsynth %s >%s/%s.out 2>%s/%s.err", b ? b : "build", args,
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
    if (b && fread(b, 1, (size_t)n, fp) != (size_t)n) {
        free(b);
        b = NULL;
    }
    fclose(fp);
    if (len)
        *len = (size_t)n;
    return b;
}

static char *err_text(const char *tag)
{
    char path[600];
    snprintf(path, sizeof path, "%s/%s.err", tmpdir(), tag);
    char *s = slurp(path, NULL);
    return s ? s : calloc(1, 1);
}

static int same_file(const char *a, const char *b)
{
    size_t na, nb;
    char *x = slurp(a, &na), *y = slurp(b, &nb);
    int same = x && y && na == nb && memcmp(x, y, na) == 0;
    free(x);
    free(y);
    return same;
}

/* Parse "identity = a b c ..." and "focal = F" from a truth.txt side file. */
static void read_truth_txt(const char *path, float *focal, float *w_id, int n_id)
{
    char *t = slurp(path, NULL);
    ck_assert_msg(t != NULL, "%s missing", path);
    char *p = strstr(t, "\nfocal = ");
    ck_assert(p != NULL);
    *focal = strtof(p + 9, NULL);
    p = strstr(t, "\nidentity =");
    ck_assert(p != NULL);
    p += 11;
    for (int i = 0; i < n_id; i++)
        w_id[i] = strtof(p, &p);
    free(t);
}

/* Landmarks of each CSV row re-derived from the row's own motion columns
 * (no GL): the CSV is self-consistent and parses back exactly. */
static void check_rows_consistent(const fmf_face *f, const fmio_csv_table *t, const float *w_id,
                                  float focal, int w, int h)
{
    int c_t = fmio_csv_col(t, "tx"), c_q = fmio_csv_col(t, "qw");
    int c_e = fmio_csv_col(t, f->expr_names[0]), c_x = fmio_csv_col(t, "x0");
    ck_assert(c_t >= 0 && c_q == c_t + 3 && c_e == c_q + 4 && c_x == c_e + f->n_expr);
    ck_assert_int_eq(t->n_cols, c_x + 2 * f->n_landmarks);
    float *wex = malloc(sizeof(float) * (size_t)f->n_expr);
    float *uv = malloc(sizeof(float) * 2 * (size_t)f->n_landmarks);
    for (long r = 0; r < t->n_rows; r++) {
        fmr_view v;
        v.focal = focal;
        v.w_id = w_id;
        v.w_ex = wex;
        for (int j = 0; j < f->n_expr; j++) {
            wex[j] = (float)fmio_csv_get(t, r, c_e + j);
            ck_assert(wex[j] >= 0 && wex[j] <= 1);
        }
        double qn = 0;
        for (int i = 0; i < 4; i++) {
            v.rot[i] = (float)fmio_csv_get(t, r, c_q + i);
            qn += v.rot[i] * v.rot[i];
        }
        ck_assert_msg(fabs(qn - 1) < 1e-5, "row %ld: |q|^2 = %g", r, qn);
        for (int i = 0; i < 3; i++)
            v.trans[i] = (float)fmio_csv_get(t, r, c_t + i);
        fmr_project_landmarks(f, &v, w, h, uv);
        for (int k = 0; k < 2 * f->n_landmarks; k++) {
            double got = fmio_csv_get(t, r, c_x + k);
            ck_assert_msg(fabs(got - uv[k]) < 1e-3, "row %ld landmark column %d: %g vs %g", r, k, got,
                          (double)uv[k]);
        }
    }
    free(wex);
    free(uv);
}

/* DIR/NAME: frame,v0..v(n-1) with 0/1 cells; the first row shows at least
 * min_first landmarks (frontal in a setup), and some row hides some. */
static void check_visibility_csv(const char *dir, const char *name, long n_rows, int n_landmarks,
                                 int min_first)
{
    char path[700], err[512];
    snprintf(path, sizeof path, "%s/%s", dir, name);
    fmio_csv_table t;
    ck_assert_msg(fmio_csv_read(path, &t, err, sizeof err) == FM_OK, "%s", err);
    ck_assert_int_eq(t.n_rows, n_rows);
    ck_assert_int_eq(t.n_cols, 1 + n_landmarks);
    ck_assert_int_eq(fmio_csv_col(&t, "v0"), 1);
    int min_vis = n_landmarks, first = 0;
    for (long r = 0; r < t.n_rows; r++) {
        ck_assert(fmio_csv_get(&t, r, 0) == (double)r);
        int n = 0;
        for (int k = 0; k < n_landmarks; k++) {
            double v = fmio_csv_get(&t, r, 1 + k);
            ck_assert(v == 0 || v == 1);
            n += v == 1;
        }
        if (r == 0)
            first = n;
        min_vis = n < min_vis ? n : min_vis;
    }
    ck_assert_msg(first >= min_first, "row 0 shows %d of %d landmarks", first, n_landmarks);
    ck_assert_msg(min_vis < n_landmarks, "no row hides a landmark");
    fmio_csv_table_free(&t);
}

START_TEST(test_setup_dir)
{
    fmf_face f;
    write_model(&f);
    char dir[600], args[2048], path[700], err[512];
    snprintf(dir, sizeof dir, "%s/synth_setup", tmpdir());
    snprintf(args, sizeof args, "setup --model %s --out %s --size 160x120 --seed 5 --lighting office,dim",
             model_path, dir);
    ck_assert_msg(run(args, "setup") == 0, "fmsynth setup failed: %s", err_text("setup"));
    fmio_setup s;
    ck_assert_msg(fmio_setup_read(dir, &s, err, sizeof err) == FM_OK, "%s", err);
    ck_assert_int_eq(s.n_shots, 120);
    ck_assert_int_eq(s.n_points, f.n_landmarks);
    ck_assert_msg(fabs(s.focal - 0.95 * 160) < 1e-3, "focal %g", s.focal);
    int n_office = 0, n_neutral = 0, n_weights = 0;
    for (int i = 0; i < s.n_shots; i++) {
        n_office += strcmp(s.shots[i].lighting, "office") == 0;
        n_neutral += s.shots[i].prior == FMIO_PRIOR_NEUTRAL;
        if (s.shots[i].prior == FMIO_PRIOR_WEIGHTS) {
            n_weights++;
            for (int j = 0; j < s.shots[i].n_weights; j++)
                ck_assert_msg(fmf_face_find_expr(&f, s.shots[i].weights[j].name) >= 0,
                              "manifest names '%s', not in the model", s.shots[i].weights[j].name);
        }
    }
    ck_assert_int_eq(n_office, 60);
    ck_assert_int_eq(n_neutral, 30);
    ck_assert_int_eq(n_weights, 90);
    /* The copied model is the model. */
    ck_assert(same_file(s.model_path, model_path));
    /* An image is what the manifest says it is. */
    fmio_image im = {0};
    ck_assert_msg(fmio_setup_load_image(&s, 17, FMIO_NATIVE, &im, err, sizeof err) == FM_OK, "%s", err);
    ck_assert_int_eq(im.width, 160);
    ck_assert_int_eq(im.height, 120);
    ck_assert_int_eq(im.channels, 3);
    fmio_image_free(&im);
    /* The default background is mixed: each shot its own, all three kinds,
     * listed in truth.txt; the corners (background) differ between shots. */
    snprintf(path, sizeof path, "%s/truth.txt", dir);
    char *tt = slurp(path, NULL);
    ck_assert(tt && strstr(tt, "\nbackground = mixed\n"));
    char *sb = strstr(tt, "\nshot_backgrounds =");
    ck_assert(sb != NULL);
    int n_kind[3] = {0, 0, 0}, n_listed = 0;
    for (char *q = sb + 19; *q && *q != '\n';) {
        while (*q == ' ')
            q++;
        n_kind[0] += !strncmp(q, "plain:", 6);
        n_kind[1] += !strncmp(q, "textured:", 9);
        n_kind[2] += !strncmp(q, "cluttered:", 10);
        n_listed++;
        while (*q && *q != ' ' && *q != '\n')
            q++;
    }
    free(tt);
    ck_assert_int_eq(n_listed, 120);
    ck_assert_int_eq(n_kind[0] + n_kind[1] + n_kind[2], 120);
    ck_assert(n_kind[0] == 40 && n_kind[1] == 40 && n_kind[2] == 40);
    uint8_t corner[3][3];
    for (int i = 0; i < 3; i++) {
        ck_assert_msg(fmio_setup_load_image(&s, i, FMIO_NATIVE, &im, err, sizeof err) == FM_OK, "%s",
                      err);
        memcpy(corner[i], im.data, 3);
        fmio_image_free(&im);
    }
    ck_assert(memcmp(corner[0], corner[1], 3) || memcmp(corner[1], corner[2], 3));
    ck_assert(memcmp(corner[0], corner[2], 3) != 0);
    /* The truth: one CSV row per manifest row, the noise-free landmarks
     * (= the .pts, since --landmark-noise is 0), re-derived from the motion. */
    fmio_csv_table t;
    snprintf(path, sizeof path, "%s/truth.csv", dir);
    ck_assert_msg(fmio_csv_read(path, &t, err, sizeof err) == FM_OK, "%s", err);
    ck_assert_int_eq(t.n_rows, 120);
    int c_x = fmio_csv_col(&t, "x0");
    for (int i = 0; i < s.n_shots; i++)
        for (int k = 0; k < 2 * s.n_points; k++)
            ck_assert(fabs(fmio_csv_get(&t, i, c_x + k) - s.shots[i].landmarks[k]) < 1e-3);
    /* Every shot under each lighting has the same motion. */
    for (int i = 0; i < 60; i++)
        for (int c = 0; c < c_x; c++)
            if (c != fmio_csv_col(&t, "frame"))
                ck_assert(fmio_csv_get(&t, i, c) == fmio_csv_get(&t, i + 60, c));
    float focal, *w_id = calloc((size_t)f.n_id + 1, sizeof *w_id);
    snprintf(path, sizeof path, "%s/truth.txt", dir);
    read_truth_txt(path, &focal, w_id, f.n_id);
    ck_assert(fabsf(focal - 152) < 1e-3);
    check_rows_consistent(&f, &t, w_id, focal, 160, 120);
    /* The requested weights of an expression shot are its true weights. */
    for (int i = 15; i < 60; i++)
        for (int j = 0; j < s.shots[i].n_weights; j++) {
            int c = fmio_csv_col(&t, s.shots[i].weights[j].name);
            ck_assert(fabs(fmio_csv_get(&t, i, c) - s.shots[i].weights[j].weight) < 1e-6);
        }
    fmio_csv_table_free(&t);
    fmio_setup_free(&s);
    free(w_id);
    fmf_face_free(&f);
}
END_TEST

START_TEST(test_setup_noise_and_gray)
{
    fmf_face f;
    write_model(&f);
    char dir[600], args[2048], path[700], err[512];
    snprintf(dir, sizeof dir, "%s/synth_setup_noise", tmpdir());
    snprintf(args, sizeof args,
             "setup --model %s --out %s --size 160x120 --seed 8 --landmark-noise 1.5 --gray --identity zero "
             "--format jpg",
             model_path, dir);
    ck_assert_msg(run(args, "setup_noise") == 0, "fmsynth setup failed: %s", err_text("setup_noise"));
    fmio_setup s;
    ck_assert_msg(fmio_setup_read(dir, &s, err, sizeof err) == FM_OK, "%s", err);
    ck_assert_int_eq(s.n_shots, 60);
    fmio_image im = {0};
    ck_assert_msg(fmio_setup_load_image(&s, 0, FMIO_NATIVE, &im, err, sizeof err) == FM_OK, "%s", err);
    ck_assert_int_eq(im.channels, 1);
    fmio_image_free(&im);
    ck_assert(strstr(s.shots[0].image, ".jpg") != NULL);
    fmio_csv_table t;
    snprintf(path, sizeof path, "%s/truth.csv", dir);
    ck_assert_msg(fmio_csv_read(path, &t, err, sizeof err) == FM_OK, "%s", err);
    int c_x = fmio_csv_col(&t, "x0");
    double s2 = 0, s1 = 0;
    long n = 0;
    for (int i = 0; i < s.n_shots; i++)
        for (int k = 0; k < 2 * s.n_points; k++) {
            double d = s.shots[i].landmarks[k] - fmio_csv_get(&t, i, c_x + k);
            s1 += d, s2 += d * d, n++;
        }
    double sd = sqrt(s2 / (double)n);
    ck_assert_msg(fabs(sd - 1.5) < 0.1, "labelling noise sigma %.3f, want 1.5", sd);
    ck_assert_msg(fabs(s1 / (double)n) < 0.1, "labelling noise mean %.3f", s1 / (double)n);
    float focal, *w_id = calloc((size_t)f.n_id + 1, sizeof *w_id);
    snprintf(path, sizeof path, "%s/truth.txt", dir);
    read_truth_txt(path, &focal, w_id, f.n_id);
    for (int i = 0; i < f.n_id; i++)
        ck_assert(w_id[i] == 0.0f);
    check_visibility_csv(dir, "visibility.csv", 60, f.n_landmarks, f.n_landmarks - 8);
    fmio_csv_table_free(&t);
    fmio_setup_free(&s);
    free(w_id);
    fmf_face_free(&f);
}
END_TEST

START_TEST(test_video_gt_and_seed)
{
    fmf_face f;
    write_model(&f);
    char args[2048], y1[600], y2[600], y3[600], c1[600], c2[600], c3[600], err[512];
    const char *T = tmpdir();
    snprintf(y1, sizeof y1, "%s/synth_v1.y4m", T);
    snprintf(y2, sizeof y2, "%s/synth_v2.y4m", T);
    snprintf(y3, sizeof y3, "%s/synth_v3.y4m", T);
    snprintf(c1, sizeof c1, "%s/synth_v1.csv", T);
    snprintf(c2, sizeof c2, "%s/synth_v2.csv", T);
    snprintf(c3, sizeof c3, "%s/synth_v3.csv", T);
    const char *common = "--frames 24 --size 160x120 --motion free --background cluttered --lighting outdoor";
    snprintf(args, sizeof args, "video --model %s --out %s --gt %s %s --seed 4 --visibility %s/synth_v1_vis.csv",
             model_path, y1, c1, common, T);
    ck_assert_msg(run(args, "video1") == 0, "fmsynth video failed: %s", err_text("video1"));
    snprintf(args, sizeof args, "video --model %s --out %s --gt %s %s --seed 4", model_path, y2, c2, common);
    ck_assert_msg(run(args, "video2") == 0, "fmsynth video failed: %s", err_text("video2"));
    snprintf(args, sizeof args, "video --model %s --out %s --gt %s %s --seed 5", model_path, y3, c3, common);
    ck_assert_msg(run(args, "video3") == 0, "fmsynth video failed: %s", err_text("video3"));
    ck_assert_msg(same_file(y1, y2), "the same seed gave different video bytes");
    ck_assert_msg(same_file(c1, c2), "the same seed gave different GT bytes");
    ck_assert_msg(!same_file(y1, y3) && !same_file(c1, c3), "another seed gave the same output");

    /* The video: 24 gray frames of 160x120 at 30 fps. */
    fmio_source *src;
    ck_assert_msg(fmio_source_open(y1, NULL, &src, err, sizeof err) == FM_OK, "%s", err);
    ck_assert(fabs(fmio_source_fps(src) - 30) < 1e-9);
    int n_frames = 0;
    fmio_frame fr;
    while (fmio_source_next(src, &fr, err, sizeof err) == FM_OK && !fr.eof) {
        ck_assert_int_eq(fr.image.width, 160);
        ck_assert_int_eq(fr.image.height, 120);
        n_frames++;
    }
    fmio_source_close(src);
    ck_assert_int_eq(n_frames, 24);

    /* The GT: the documented header, frame/time columns, self-consistent. */
    size_t len;
    char *text = slurp(c1, &len);
    ck_assert(text != NULL);
    ck_assert_msg(strncmp(text, "frame,time_s,tx,ty,tz,qw,qx,qy,qz,", 34) == 0, "header: %.60s", text);
    char want[128];
    snprintf(want, sizeof want, "qz,%s,", f.expr_names[0]);
    ck_assert(strstr(text, want) != NULL);
    free(text);
    fmio_csv_table t;
    ck_assert_msg(fmio_csv_read(c1, &t, err, sizeof err) == FM_OK, "%s", err);
    ck_assert_int_eq(t.n_rows, 24);
    for (long r = 0; r < t.n_rows; r++) {
        ck_assert(fmio_csv_get(&t, r, fmio_csv_col(&t, "frame")) == (double)r);
        ck_assert(fabs(fmio_csv_get(&t, r, fmio_csv_col(&t, "time_s")) - r / 30.0) < 1e-6);
    }
    float focal, *w_id = calloc((size_t)f.n_id + 1, sizeof *w_id);
    char info[600];
    snprintf(info, sizeof info, "%s/synth_v1.txt", T);
    read_truth_txt(info, &focal, w_id, f.n_id);
    check_rows_consistent(&f, &t, w_id, focal, 160, 120);
    check_visibility_csv(T, "synth_v1_vis.csv", 24, f.n_landmarks, 0);
    fmio_csv_table_free(&t);
    free(w_id);
    fmf_face_free(&f);
}
END_TEST

/* 15 s of "talk": the motion is smooth, the jaw opens, the eyes blink and
 * several blendshapes move together. Every frame is rendered, so the images
 * are tiny. */
START_TEST(test_video_motion_quality)
{
    fmf_face f;
    write_model(&f);
    char args[2048], y[600], c[600], err[512];
    snprintf(y, sizeof y, "%s/synth_long.y4m", tmpdir());
    snprintf(c, sizeof c, "%s/synth_long.csv", tmpdir());
    snprintf(args, sizeof args, "video --model %s --out %s --gt %s --frames 450 --size 32x24 --seed 11",
             model_path, y, c);
    ck_assert_msg(run(args, "video_long") == 0, "fmsynth video failed: %s", err_text("video_long"));
    fmio_csv_table t;
    ck_assert_msg(fmio_csv_read(c, &t, err, sizeof err) == FM_OK, "%s", err);
    int c_q = fmio_csv_col(&t, "qw"), c_e = fmio_csv_col(&t, f.expr_names[0]);
    int jaw = fmio_csv_col(&t, "jawOpen"), blink = fmio_csv_col(&t, "eyeBlink_L");
    ck_assert(jaw >= 0 && blink >= 0);
    double max_dang = 0, max_jaw = 0, max_blink = 0;
    int co = 0;
    for (long r = 0; r < t.n_rows; r++) {
        int active = 0;
        for (int j = 0; j < f.n_expr; j++)
            active += fmio_csv_get(&t, r, c_e + j) > 0.1;
        co += active >= 3;
        max_jaw = fmax(max_jaw, fmio_csv_get(&t, r, jaw));
        max_blink = fmax(max_blink, fmio_csv_get(&t, r, blink));
        if (r == 0)
            continue;
        double d = 0;
        for (int i = 0; i < 4; i++)
            d += fmio_csv_get(&t, r, c_q + i) * fmio_csv_get(&t, r - 1, c_q + i);
        double ang = 2 * acos(fmin(1.0, fabs(d))) * 180 / M_PI;
        max_dang = fmax(max_dang, ang);
    }
    ck_assert_msg(max_dang < 3.0, "head turns %.2f deg in one frame (talk)", max_dang);
    ck_assert_msg(max_jaw > 0.2, "the jaw never opens (max %.2f)", max_jaw);
    ck_assert_msg(max_blink > 0.8, "no blink in 15 s (max %.2f)", max_blink);
    ck_assert_msg(co > t.n_rows / 4, "only %d of %ld frames move 3 or more blendshapes", co, t.n_rows);
    fmio_csv_table_free(&t);
    fmf_face_free(&f);
}
END_TEST

/* The identity follows --identity-seed (default --seed): one person in a
 * setup and in a video of another seed. */
START_TEST(test_identity_seed)
{
    fmf_face f;
    write_model(&f);
    char args[2048];
    const char *T = tmpdir();
    const char *v[3] = {"--seed 7", "--seed 8 --identity-seed 7", "--seed 8"};
    float w[3][64], focal;
    ck_assert_int_le(f.n_id, 64);
    for (int i = 0; i < 3; i++) {
        char tag[32], txt[600];
        snprintf(tag, sizeof tag, "ident%d", i);
        snprintf(args, sizeof args, "video --model %s --out %s/%s.y4m --gt %s/%s.csv --frames 1 --size 32x24 %s",
                 model_path, T, tag, T, tag, v[i]);
        ck_assert_msg(run(args, tag) == 0, "fmsynth video failed: %s", err_text(tag));
        snprintf(txt, sizeof txt, "%s/%s.txt", T, tag);
        read_truth_txt(txt, &focal, w[i], f.n_id);
    }
    ck_assert(f.n_id > 0);
    ck_assert(memcmp(w[0], w[1], sizeof(float) * (size_t)f.n_id) == 0);
    ck_assert(memcmp(w[0], w[2], sizeof(float) * (size_t)f.n_id) != 0);
    fmf_face_free(&f);
}
END_TEST

/* The gallery: four small PNG sheets of the documented sizes. */
START_TEST(test_gallery)
{
    fmf_face f;
    write_model(&f);
    char args[2048], dir[600], path[700], err[512];
    snprintf(dir, sizeof dir, "%s/synth_gallery", tmpdir());
    snprintf(args, sizeof args, "gallery --model %s --out %s", model_path, dir);
    ck_assert_msg(run(args, "gallery") == 0, "fmsynth gallery failed: %s", err_text("gallery"));
    static const char *const names[4] = {"fmsynth_lighting_setup.png", "fmsynth_lighting_unseen.png",
                                         "fmsynth_setup.png", "fmsynth_backgrounds.png"};
    static const int w[4] = {480, 640, 480, 640}, h[4] = {120, 120, 240, 120};
    for (int i = 0; i < 4; i++) {
        snprintf(path, sizeof path, "%s/%s", dir, names[i]);
        fmio_image im = {0};
        ck_assert_msg(fmio_image_load(path, FMIO_NATIVE, &im, err, sizeof err) == FM_OK, "%s", err);
        ck_assert_int_eq(im.width, w[i]);
        ck_assert_int_eq(im.height, h[i]);
        fmio_image_free(&im);
        struct stat st;
        ck_assert(stat(path, &st) == 0);
        ck_assert_msg(st.st_size < 80 * 1024, "%s is %ld bytes", names[i], (long)st.st_size);
    }
    fmf_face_free(&f);
}
END_TEST

START_TEST(test_bad_arguments)
{
    fmf_face f;
    write_model(&f);
    char args[2048];
    const char *T = tmpdir();
    snprintf(args, sizeof args, "setup --model %s --out %s/bad1 --lighting office,moon", model_path, T);
    ck_assert_int_ne(run(args, "bad1"), 0);
    char *e = err_text("bad1");
    ck_assert_msg(strstr(e, "moon") != NULL, "stderr: %s", e);
    free(e);
    snprintf(args, sizeof args, "setup --model %s/no_such.fmf --out %s/bad2", T, T);
    ck_assert_int_ne(run(args, "bad2"), 0);
    e = err_text("bad2");
    ck_assert_msg(strstr(e, "no_such.fmf") != NULL, "stderr: %s", e);
    free(e);
    snprintf(args, sizeof args, "video --model %s --out %s/bad3.y4m --frames 3", model_path, T);
    ck_assert_int_ne(run(args, "bad3"), 0);
    e = err_text("bad3");
    ck_assert_msg(strstr(e, "--gt") != NULL, "stderr: %s", e);
    free(e);
    snprintf(args, sizeof args, "video --model %s --out %s/bad4.y4m --gt %s/bad4.csv --frames 3 --motion wild",
             model_path, T, T);
    ck_assert_int_ne(run(args, "bad4"), 0);
    snprintf(args, sizeof args, "video --model %s --out %s/bad9.y4m --gt %s/bad9.csv --frames 3 --background mixed",
             model_path, T, T);
    ck_assert_int_ne(run(args, "bad9"), 0);
    e = err_text("bad9");
    ck_assert_msg(strstr(e, "setup only") != NULL, "stderr: %s", e);
    free(e);
    snprintf(args, sizeof args, "setup --model %s --out %s/bad5 --size 10x10", model_path, T);
    ck_assert_int_ne(run(args, "bad5"), 0);
    ck_assert_int_ne(run("frobnicate", "bad6"), 0);
    /* A model without landmarks renders videos but cannot make a setup. */
    char err[512], nolm[600];
    fmf_landmark *lm = f.landmarks;
    int32_t nl = f.n_landmarks;
    f.landmarks = NULL;
    f.n_landmarks = 0;
    snprintf(nolm, sizeof nolm, "%s/synth_nolm.fmf", T);
    ck_assert_msg(fmf_face_write(&f, nolm, err, sizeof err) == FM_OK, "%s", err);
    f.landmarks = lm;
    f.n_landmarks = nl;
    snprintf(args, sizeof args, "setup --model %s --out %s/bad7 --size 64x48", nolm, T);
    ck_assert_int_ne(run(args, "bad7"), 0);
    e = err_text("bad7");
    ck_assert_msg(strstr(e, "no landmarks") != NULL, "stderr: %s", e);
    free(e);
    snprintf(args, sizeof args, "video --model %s --out %s/ok8.y4m --gt %s/ok8.csv --frames 2 --size 64x48",
             nolm, T, T);
    ck_assert_msg(run(args, "ok8") == 0, "video without landmarks: %s", err_text("ok8"));
    /* Outputs (docs/bad-inputs.md): a device is refused and stays one; a
     * --gt that cannot be written fails the run and the video written
     * before (ok8.y4m) stays as it was, with no temporary left. */
    snprintf(args, sizeof args, "video --model %s --out /dev/full --gt %s/d.csv --frames 2 --size 64x48",
             nolm, T);
    ck_assert_int_eq(run(args, "dev"), 1);
    e = err_text("dev");
    ck_assert_msg(strstr(e, "/dev/full: not a regular file") != NULL, "stderr: %s", e);
    free(e);
    struct stat sb;
    ck_assert_int_eq(stat("/dev/full", &sb), 0);
    ck_assert(S_ISCHR(sb.st_mode));
    char ok8[600];
    snprintf(ok8, sizeof ok8, "%s/ok8.y4m", T);
    size_t n_before, n_after;
    char *before = slurp(ok8, &n_before);
    snprintf(args, sizeof args, "video --model %s --out %s --gt %s --frames 5 --size 64x48 --seed 9",
             nolm, ok8, T);
    ck_assert_int_eq(run(args, "gt_dir"), 1);
    e = err_text("gt_dir");
    ck_assert_msg(strstr(e, "is a directory") != NULL, "stderr: %s", e);
    free(e);
    char *after = slurp(ok8, &n_after);
    ck_assert(n_before == n_after && memcmp(before, after, n_before) == 0);
    free(before);
    free(after);
    snprintf(args, sizeof args, "ls '%s' | grep -q 'ok8.y4m.tmp'", T);
    ck_assert_int_ne(system(args), 0);
    ck_assert_int_eq(run("--help", "help"), 0);
    char path[600];
    snprintf(path, sizeof path, "%s/help.out", T);
    char *h = slurp(path, NULL);
    ck_assert(h && strstr(h, "fmsynth setup") && strstr(h, "sun_harsh"));
    free(h);
    fmf_face_free(&f);
}
END_TEST

static Suite *synth_suite(void)
{
    Suite *s = suite_create("synth");
    TCase *tc = tcase_create("synth");
    tcase_set_timeout(tc, 240);
    tcase_add_test(tc, test_setup_dir);
    tcase_add_test(tc, test_setup_noise_and_gray);
    tcase_add_test(tc, test_video_gt_and_seed);
    tcase_add_test(tc, test_video_motion_quality);
    tcase_add_test(tc, test_identity_seed);
    tcase_add_test(tc, test_gallery);
    tcase_add_test(tc, test_bad_arguments);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(synth_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed == 0 ? EXIT_SUCCESS : EXIT_FAILURE;
}
