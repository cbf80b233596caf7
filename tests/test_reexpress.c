/* Check suite: re-expressed copies of the setup shots (src/trainer/reexpress.c)
 * and how the trainer uses them (augment.c, regress.c).
 *   - a flat sheet facing the camera with a mouth-like slot and one
 *     blendshape that moves its lower half down (opening the slot); its
 *     images are rendered here from a texture painted on the surface. The
 *     sheet rendered at expression 0.4 and warped to 0.95 must match the sheet
 *     rendered at 0.95 on the surface and the widened slot must show what the
 *     shot's slot showed; a closed slot that opens must be dark (the shot's
 *     darkest face tone); pixels far from the sheet are copied;
 *   - the identity warp reproduces the image;
 *   - fmt_reexpress_motion: plain exaggeration inside the bounds, and what a
 *     coefficient cannot carry past 1 moves to a blendshape that moves the
 *     mesh the same way;
 *   - determinism across thread counts, bad input;
 *   - the train set: the share of samples on a copy, and their target row.
 */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "check_main.h"
#include "trainer/reexpress.h"
#include "trainer/train.h"

#define W 160
#define H 120
#define FOCAL 200.0f
#define DIST 20.0f /* the sheet at z = -DIST */
#define NX 41      /* sheet vertices per row */
#define NY 41
#define HALF 5.0f  /* the sheet spans +-HALF cm */
#define DROP 1.0f  /* the blendshape moves the lower half down by DROP cm */

typedef struct sheet {
    int nv, nt;
    float *b0, *delta;
    int32_t *tris;
} sheet;

/* The slot: the cells of row NY / 2 - 1 (between the upper and the lower
 * half) with |x| < 2 cm have no triangles, so the lower half moving down
 * opens it like a mouth. */
static int in_slot(int i, int j)
{
    float x = -HALF + 2 * HALF * ((float)j + 0.5f) / (NX - 1);
    return i == NY / 2 - 1 && fabsf(x) < 2.0f;
}

static void sheet_make(sheet *s)
{
    s->nv = NX * NY;
    s->b0 = malloc((size_t)s->nv * 3 * sizeof *s->b0);
    s->delta = calloc((size_t)s->nv * 3, sizeof *s->delta);
    s->tris = malloc((size_t)(NX - 1) * (NY - 1) * 6 * sizeof *s->tris);
    ck_assert(s->b0 && s->delta && s->tris);
    for (int i = 0; i < NY; i++)
        for (int j = 0; j < NX; j++) {
            float *p = s->b0 + 3 * (i * NX + j);
            p[0] = -HALF + 2 * HALF * (float)j / (NX - 1);
            /* row NY / 2 starts on row NY / 2 - 1: at expression 0 the slot
             * (and the row of cells it sits in) is closed */
            p[1] = HALF - 2 * HALF * (float)(i < NY / 2 ? i : i - 1) / (NY - 1);
            p[2] = 0;
            /* rows below the slot move down; the middle row is the lower lip */
            if (i >= NY / 2)
                s->delta[3 * (i * NX + j) + 1] = -DROP;
        }
    s->nt = 0;
    for (int i = 0; i < NY - 1; i++)
        for (int j = 0; j < NX - 1; j++) {
            if (in_slot(i, j))
                continue;
            int a = i * NX + j, b = a + 1, c = a + NX, d = c + 1;
            /* counter-clockwise seen from +z (the camera) in a y-up frame */
            int32_t t1[3] = {a, c, b}, t2[3] = {b, c, d};
            memcpy(s->tris + 3 * s->nt++, t1, sizeof t1);
            memcpy(s->tris + 3 * s->nt++, t2, sizeof t2);
        }
}

static void sheet_free(sheet *s)
{
    free(s->b0);
    free(s->delta);
    free(s->tris);
}

static fmt_relight_mesh mesh_of(const sheet *s)
{
    return (fmt_relight_mesh){s->nv, s->nt, 1, s->b0, s->delta, s->tris, 0, NULL, NULL};
}

/* The painted surface: smooth stripes in the sheet's own coordinates (so
 * they move with it), 60..220 gray. */
static float paint(float u, float v) { return 140.0f + 80.0f * sinf(1.3f * u) * cosf(1.1f * v); }

/* Render the sheet at expression e: every pixel the mesh covers gets the
 * paint of its surface point (from the rest-pose coordinates by the
 * barycentrics), the rest is background 90. cover receives 1 on the mesh. */
static void render(const sheet *s, float e, uint8_t *img, uint8_t *cover)
{
    fmt_relight_mesh m = mesh_of(s);
    float x[8] = {e, 1, 0, 0, 0, 0, 0, -DIST};
    float *P = malloc((size_t)s->nv * 3 * sizeof *P), *xy = malloc((size_t)s->nv * 2 * sizeof *xy);
    float *key = malloc((size_t)s->nv * sizeof *key), *zb = malloc(W * H * sizeof *zb);
    float *bary = malloc(W * H * 2 * sizeof *bary);
    int32_t *tid = malloc(W * H * sizeof *tid);
    ck_assert(P && xy && key && zb && bary && tid);
    fmt__pose_mesh(&m, x, FOCAL, W, H, P, xy, key);
    for (int o = 0; o < W * H; o++) {
        zb[o] = INFINITY;
        tid[o] = -1;
    }
    fmt__raster(xy, key, s->tris, s->nt, NULL, W, H, zb, tid, bary);
    for (int o = 0; o < W * H; o++) {
        cover[o] = tid[o] >= 0;
        if (tid[o] < 0) {
            img[o] = 90;
            continue;
        }
        const int32_t *t = s->tris + 3 * tid[o];
        float l1 = bary[2 * o], l2 = bary[2 * o + 1], l0 = 1 - l1 - l2;
        float u = l0 * s->b0[3 * t[0]] + l1 * s->b0[3 * t[1]] + l2 * s->b0[3 * t[2]];
        float v = l0 * s->b0[3 * t[0] + 1] + l1 * s->b0[3 * t[1] + 1] + l2 * s->b0[3 * t[2] + 1];
        img[o] = (uint8_t)lroundf(paint(u, v));
    }
    free(P);
    free(xy);
    free(key);
    free(zb);
    free(bary);
    free(tid);
}

/* Warp the sheet rendered at e_src to e_new; the mean |warped - rendered|
 * over the pixels of the sheet at e_new, and over the pixels of the open slot
 * at e_new (more than 1 px from its edge) the share that are dark (at most
 * the shot's 5th percentile face tone) and the share showing the background
 * (90). */
static double warp_case(const sheet *s, float e_src, float e_new, double *dark, double *bg, float *moved)
{
    fmt_relight_mesh m = mesh_of(s);
    static uint8_t a[W * H], b[W * H], out[W * H], ca[W * H], cb[W * H];
    render(s, e_src, a, ca);
    render(s, e_new, b, cb);
    fm_image src = {a, W, H, W, 1};
    float xa[8] = {e_src, 1, 0, 0, 0, 0, 0, -DIST}, xb[8] = {e_new, 1, 0, 0, 0, 0, 0, -DIST};
    ck_assert_int_eq(fmt_reexpress_image(&m, &src, xa, xb, FOCAL, out, moved), FM_OK);
    /* dark: at most the shot's 5th percentile face tone */
    long hist[256] = {0}, n_face = 0, acc = 0;
    for (int o = 0; o < W * H; o++)
        if (ca[o]) {
            hist[a[o]]++;
            n_face++;
        }
    int dark_max = 0;
    while (dark_max < 255 && (acc += hist[dark_max]) <= n_face / 20)
        dark_max++;
    double err = 0;
    long n = 0, slot = 0, n_dark = 0, n_bg = 0, far = 0, far_same = 0;
    for (int y = 1; y < H - 1; y++)
        for (int x = 1; x < W - 1; x++) {
            int o = y * W + x;
            if (cb[o]) {
                err += fabs((double)out[o] - b[o]);
                n++;
            }
            int inner = !cb[o] && !cb[o - 1] && !cb[o + 1] && !cb[o - W] && !cb[o + W];
            if (inner && x > W / 2 - 30 && x < W / 2 + 30 && y > H / 2 - 20 && y < H / 2 + 20) {
                slot++;
                n_dark += out[o] <= dark_max;
                n_bg += out[o] == 90;
            }
            if (x < 5 || x >= W - 5) {
                far++;
                far_same += out[o] == a[o];
            }
        }
    ck_assert_int_gt(slot, 50);
    ck_assert_int_eq(far_same, far); /* far from the sheet: copied */
    *dark = (double)n_dark / slot;
    *bg = (double)n_bg / slot;
    printf("reexpress sheet %.2f -> %.2f: %ld face px, mean |warped - rendered| %.2f gray levels; slot %ld px, "
           "%.0f %% dark, %.0f %% background; largest move %.2f px\n",
           (double)e_src, (double)e_new, n, err / n, slot, 100 * *dark, 100 * *bg, (double)*moved);
    return err / n;
}

START_TEST(test_warp_matches_rendering)
{
    sheet s;
    sheet_make(&s);
    double dark, bg;
    float moved;
    /* an open slot opening further: the face matches the rendering, and the
     * slot shows what the shot's slot showed (the background), stretched */
    double err = warp_case(&s, 0.4f, 0.95f, &dark, &bg, &moved);
    ck_assert_msg(err < 2.0, "warped vs rendered: %.2f", err);
    /* 0.55 cm at 20 cm with f = 200 px: 5.5 px (off the pixel grid) */
    ck_assert_msg(fabsf(moved - 5.5f) < 0.3f, "largest displacement %.2f px", (double)moved);
    /* (bilinear samples of a 4 px gap mix in its edges) */
    ck_assert_msg(bg > 0.5 && dark < 0.1, "%.2f of the slot shows the background, %.2f dark", bg, dark);
    /* a closed slot opening: the shot shows no inside, so the slot is dark */
    err = warp_case(&s, 0.0f, 0.75f, &dark, &bg, &moved);
    ck_assert_msg(err < 2.0, "warped vs rendered: %.2f", err);
    ck_assert_msg(dark > 0.8, "%.2f of the slot is dark", dark);

    /* the identity warp is the image */
    fmt_relight_mesh m = mesh_of(&s);
    static uint8_t a[W * H], c[W * H], out[W * H];
    render(&s, 0.3f, a, c);
    fm_image src = {a, W, H, W, 1};
    float xa[8] = {0.3f, 1, 0, 0, 0, 0, 0, -DIST};
    ck_assert_int_eq(fmt_reexpress_image(&m, &src, xa, xa, FOCAL, out, &moved), FM_OK);
    int maxd = 0;
    for (int o = 0; o < W * H; o++) {
        int d = abs((int)out[o] - a[o]);
        maxd = d > maxd ? d : maxd;
    }
    ck_assert_int_le(maxd, 1);
    ck_assert(moved < 1e-3f);
    sheet_free(&s);
}
END_TEST

START_TEST(test_motion_exaggeration)
{
    /* two shots, two coefficients; the mean is (0.4, 0.1) */
    enum { NE2 = 2 };
    float x[2 * (NE2 + 7)] = {0.2f, 0.0f, 1, 0, 0, 0, 1, 2, -50, 0.6f, 0.2f, 1, 0, 0, 0, 1, 2, -50};
    float out[NE2 + 7];
    /* inside the bounds: mean + gain (e - mean) */
    fmt_reexpress_motion(NE2, 2, x, 1, 1.5f, NULL, out);
    ck_assert_float_eq_tol(out[0], 0.7f, 1e-6f);
    ck_assert_float_eq_tol(out[1], 0.25f, 1e-6f);
    for (int k = NE2; k < NE2 + 7; k++)
        ck_assert_float_eq(out[k], x[NE2 + 7 + k]); /* the pose is the shot's */
    /* past the bound: 0.4 + 4 (0.6 - 0.4) = 1.2 and 0.1 + 4 * 0.1 = 0.5 */
    fmt_reexpress_motion(NE2, 2, x, 1, 4.0f, NULL, out);
    ck_assert_float_eq_tol(out[0], 1.0f, 1e-6f); /* 1.2 clamped */
    /* with two blendshapes that move the mesh alike (G all ones), what the
     * first cannot carry past 1 is carried by the second: e0 + e1 = 1.2 + 0.5 */
    double G[4] = {1, 1, 1, 1};
    fmt_reexpress_motion(NE2, 2, x, 1, 4.0f, G, out);
    ck_assert_float_eq_tol(out[0] + out[1], 1.7f, 2e-3f);
    ck_assert(out[0] <= 1.0f && out[1] <= 1.0f && out[0] >= 0 && out[1] >= 0);
    /* independent blendshapes: plain clamping */
    double I[4] = {1, 0, 0, 1};
    fmt_reexpress_motion(NE2, 2, x, 1, 4.0f, I, out);
    ck_assert_float_eq_tol(out[0], 1.0f, 1e-4f);
    ck_assert_float_eq_tol(out[1], 0.5f, 1e-4f);
}
END_TEST

START_TEST(test_shots_deterministic)
{
    sheet s;
    sheet_make(&s);
    fmt_relight_mesh m = mesh_of(&s);
    static uint8_t a[3][W * H], c[W * H];
    fm_image im[3];
    float x[3 * 8];
    for (int i = 0; i < 3; i++) {
        render(&s, 0.1f + 0.3f * (float)i, a[i], c);
        im[i] = (fm_image){a[i], W, H, W, 1};
        float xi[8] = {0.1f + 0.3f * (float)i, 1, 0, 0, 0, 0, 0, -DIST};
        memcpy(x + 8 * i, xi, sizeof xi);
    }
    uint8_t *p1, *p2;
    float *x1, *x2;
    ck_assert_int_eq(fmt_reexpress_shots(&m, 3, im, x, FOCAL, 2, 1.5f, 2.0f, 7, 1, &p1, &x1), FM_OK);
    ck_assert_int_eq(fmt_reexpress_shots(&m, 3, im, x, FOCAL, 2, 1.5f, 2.0f, 7, 3, &p2, &x2), FM_OK);
    ck_assert(memcmp(p1, p2, (size_t)6 * W * H) == 0);
    ck_assert(memcmp(x1, x2, 6 * 8 * sizeof *x1) == 0);
    /* shot 2 (0.7, mean 0.4) at gain 1.5..2: 0.85..1.0 */
    for (int k = 0; k < 2; k++)
        ck_assert(x1[(k * 3 + 2) * 8] >= 0.85f - 1e-5f && x1[(k * 3 + 2) * 8] <= 1.0f);
    free(p1);
    free(p2);
    free(x1);
    free(x2);
    /* bad input */
    ck_assert_int_eq(fmt_reexpress_shots(&m, 3, im, x, FOCAL, 0, 1.5f, 2.0f, 7, 1, &p1, &x1), FM_E_ARG);
    ck_assert_ptr_null(p1);
    ck_assert_int_eq(fmt_reexpress_shots(&m, 3, im, x, FOCAL, 2, 2.0f, 1.5f, 7, 1, &p1, &x1), FM_E_ARG);
    ck_assert_int_eq(fmt_reexpress_shots(&m, 3, im, x, -1.0f, 2, 1.5f, 2.0f, 7, 1, &p1, &x1), FM_E_ARG);
    int32_t bad = s.tris[4];
    s.tris[4] = s.nv;
    ck_assert_int_eq(fmt_reexpress_image(&m, &im[0], x, x, FOCAL, c, NULL), FM_E_ARG);
    s.tris[4] = bad;
    sheet_free(&s);
}
END_TEST

START_TEST(test_train_set_targets)
{
    /* 4 shots of a dummy input: 2 relit and 3 re-expressed copies */
    static uint8_t px[W * H];
    fm_image im[4], rel[8], rx[12];
    float x[4 * 8], rxx[12 * 8];
    for (int i = 0; i < 4; i++)
        im[i] = (fm_image){px, W, H, W, 1};
    for (int i = 0; i < 8; i++)
        rel[i] = im[0];
    for (int i = 0; i < 12; i++)
        rx[i] = im[0];
    memset(x, 0, sizeof x);
    memset(rxx, 0, sizeof rxx);
    float b0[3] = {0, 0, 0};
    fmt_train_input in;
    memset(&in, 0, sizeof in);
    in.n_shots = 4;
    in.images = im;
    in.setup_x = x;
    in.n_expr = 1;
    in.n_landmarks = 1;
    in.b0 = b0;
    in.deltas = b0;
    in.focal = FOCAL;
    in.image_w = W;
    in.image_h = H;
    in.n_relit = 2;
    in.relit = rel;
    in.n_reexpr = 3;
    in.reexpr = rx;
    in.reexpr_x = rxx;
    fmt_train_params p;
    fmt_train_params_default(&p);
    p.relight_share = 0.5f;
    p.reexpr_share = 0.4f;
    fmt__train_set ts;
    ck_assert_int_eq(fmt__augment(&in, &p, &ts), FM_OK);
    long own = 0, relit = 0, re = 0;
    for (int j = 0; j < ts.n; j++) {
        int l = ts.light[j], row = fmt__train_set_target(&in, &ts, j);
        const fm_image *img = fmt__train_set_image(&in, &ts, j);
        if (l == 0) {
            own++;
            ck_assert_int_eq(row, ts.shot[j]);
            ck_assert_ptr_eq(img, &im[ts.shot[j]]);
        } else if (l <= 2) {
            relit++;
            ck_assert_int_eq(row, ts.shot[j]);
            ck_assert_ptr_eq(img, &rel[(l - 1) * 4 + ts.shot[j]]);
        } else {
            re++;
            ck_assert_int_le(l, 5);
            ck_assert_int_eq(row, (l - 2) * 4 + ts.shot[j]);
            ck_assert_ptr_eq(img, &rx[(l - 3) * 4 + ts.shot[j]]);
        }
    }
    /* expected shares: relit 0.5, re-expressed 0.5 * 0.4 = 0.2, own 0.3 */
    double n = ts.n;
    printf("reexpress train set: %d samples, own %.3f relit %.3f re-expressed %.3f\n", ts.n, own / n,
           relit / n, re / n);
    ck_assert(fabs(relit / n - 0.5) < 0.05 && fabs(re / n - 0.2) < 0.05 && fabs(own / n - 0.3) < 0.05);
    fmt__train_set_free(&ts);
}
END_TEST

int main(void)
{
    Suite *s = suite_create("reexpress");
    TCase *tc = tcase_create("core");
    tcase_set_timeout(tc, 60);
    tcase_add_test(tc, test_warp_matches_rendering);
    tcase_add_test(tc, test_motion_exaggeration);
    tcase_add_test(tc, test_shots_deterministic);
    tcase_add_test(tc, test_train_set_targets);
    suite_add_tcase(s, tc);
    return check_run_suite(s);
}
