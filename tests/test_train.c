/* Check suite: the regressor trainer (augment.c, regress.c) on synthetic
 * "blob face" images with exact ground truth, rendered in this file: the
 * landmarks of a small procedural face model, projected for a motion x and
 * splatted as soft Gaussian dots of different intensities on a textured
 * background. Also a float reference of Algorithm 2 (initialization from the
 * training set, L cascades, median) that tracks a held-out blob video. */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>

#include "face/face.h"
#include "face/procedural.h"
#include "fm.h"
#include "io/image.h"
#include "io/motion_csv.h"
#include "io/setup.h"
#include "io/video.h"
#include "runtime/geometry.h"
#include "runtime/sample.h"
#include "trainer/fit.h"
#include "trainer/model.h"
#include "trainer/train.h"

#define W 160
#define H 120
#define NL 24
#define NE 3
#define DIM (NE + 7)
#define FOCAL 200.0f

typedef fmt__blob_face blob_face;

static uint32_t lcg(uint32_t *s)
{
    *s = *s * 1664525u + 1013904223u;
    return *s >> 8;
}

static float frand(uint32_t *s, float lo, float hi)
{
    return lo + (hi - lo) * (float)(lcg(s) & 0xffff) / 65535.0f;
}

static void project_lm(const blob_face *f, const float *x, float *uv)
{
    fmt__blob_landmarks(f, x, FOCAL, W, H, uv);
}

static void render(const blob_face *f, const float *x, float gain, float offset, uint8_t *img)
{
    fmt__blob_render(f, x, FOCAL, W, H, gain, offset, img);
}

static void random_motion(uint32_t *s, float *x, float max_deg)
{
    for (int e = 0; e < NE; e++)
        x[e] = lcg(s) % 3 == 0 ? 0.0f : frand(s, 0.0f, 1.0f);
    float axis[3] = {frand(s, -1, 1), frand(s, -1, 1), frand(s, -0.3f, 0.3f)};
    fm__quat_from_axis_angle(axis, frand(s, 0, max_deg) * 3.14159265f / 180.0f, x + NE);
    fm__quat_normalize(x + NE);
    x[NE + 4] = frand(s, -2, 2);
    x[NE + 5] = frand(s, -2, 2);
    x[NE + 6] = frand(s, -63, -57);
}

static float landmark_error(const blob_face *f, const float *x, const float *truth)
{
    float a[NL * 2], b[NL * 2];
    project_lm(f, x, a);
    project_lm(f, truth, b);
    double s = 0;
    for (int k = 0; k < NL; k++)
        s += hypot(a[2 * k] - b[2 * k], a[2 * k + 1] - b[2 * k + 1]);
    return (float)(s / NL);
}

/* ---- the shared training fixture ----------------------------------------- */

#define NS 10
static blob_face g_face;
static uint8_t g_pix[NS][W * H];
static fm_image g_img[NS];
static float g_x[NS * DIM];
static int g_light[NS];

static void make_setup(void)
{
    ck_assert_int_eq(fmt__blob_face_make(&g_face, NL, NE, 1), FM_OK);
    uint32_t s = 777;
    for (int i = 0; i < NS; i++) {
        random_motion(&s, g_x + i * DIM, 15.0f);
        g_light[i] = i % 2;
        render(&g_face, g_x + i * DIM, i % 2 ? 0.7f : 1.0f, i % 2 ? 20.0f : 0.0f, g_pix[i]);
        g_img[i] = (fm_image){g_pix[i], W, H, W, 1};
    }
}

static void small_input(fmt_train_input *in)
{
    memset(in, 0, sizeof *in);
    in->n_shots = NS;
    in->images = g_img;
    in->setup_x = g_x;
    in->lighting = g_light;
    in->n_expr = NE;
    in->n_landmarks = NL;
    in->b0 = g_face.b0;
    in->deltas = g_face.deltas;
    in->focal = FOCAL;
    in->image_w = W;
    in->image_h = H;
}

static void small_params(fmt_train_params *p, int threads)
{
    fmt_train_params_default(p);
    p->n_stages = 3;
    p->n_points = 60;
    p->n_ferns = 30;
    p->fern_depth = 4;
    p->beta = 40;
    p->aug_grid = 27;
    p->aug_rot = 4;
    p->aug_expr = 3;
    p->threads = threads;
    p->seed = 42;
}

static fmt_model g_model;
static fmt_train_summary g_sum;

static void train_once(void)
{
    make_setup();
    fmt_train_input in;
    fmt_train_params p;
    small_input(&in);
    small_params(&p, 2);
    fmt_model_init(&g_model);
    char err[256] = "";
    fm_status st = fmt_train(&in, &p, &g_model, &g_sum, err, sizeof err);
    ck_assert_msg(st == FM_OK, "fmt_train: %s", err);
}

static void train_free(void)
{
    fmt_model_free(&g_model);
    fmt__blob_face_free(&g_face);
}

/* ---- tests ----------------------------------------------------------------- */

START_TEST(test_augment_counts)
{
    fmt_train_input in;
    fmt_train_params p;
    small_input(&in);
    fmt_train_params_default(&p);
    fmt__train_set ts;
    ck_assert_int_eq(fmt__augment(&in, &p, &ts), FM_OK);
    /* 27 grid + 9 * 32 rotations + 9 * 10 expressions per image */
    ck_assert_int_eq(ts.n, NS * (27 + (NS - 1) * (32 + 10)));
    const int per = 27 + (NS - 1) * 42;
    const float s = fm__face_size(g_face.b0, NL);
    for (int j = 0; j < ts.n; j++) {
        int i = j / per, r = j % per;
        ck_assert_int_eq(ts.shot[j], i);
        if (r < 27) {
            ck_assert_int_eq(ts.expr_src[j], i);
            ck_assert_int_eq(ts.rot_src[j], i);
        } else if (r < 27 + (NS - 1) * 32) {
            ck_assert_int_eq(ts.expr_src[j], i);
            ck_assert_int_ne(ts.rot_src[j], i);
        } else {
            ck_assert_int_ne(ts.expr_src[j], i);
            ck_assert_int_eq(ts.rot_src[j], i);
        }
        const float *T = g_x + i * DIM + NE + 4;
        for (int a = 0; a < 3; a++) {
            float lim = (a < 2 ? p.grid_xy : p.grid_z) * s * 1.26f;
            ck_assert_float_le(fabsf(ts.trans[3 * j + a] - T[a]), lim);
        }
    }
    /* The grid covers the corners: min and max z deltas are near +-grid_z*s. */
    float zmin = 1e9f, zmax = -1e9f;
    for (int j = 0; j < 27; j++) {
        float dz = ts.trans[3 * j + 2] - g_x[NE + 6];
        zmin = fminf(zmin, dz);
        zmax = fmaxf(zmax, dz);
    }
    ck_assert_float_lt(zmin, -0.7f * p.grid_z * s);
    ck_assert_float_gt(zmax, 0.7f * p.grid_z * s);
    fmt__train_set_free(&ts);
    /* Counts are configurable. */
    p.aug_grid = 8;
    p.aug_rot = 2;
    p.aug_expr = 0;
    ck_assert_int_eq(fmt__augment(&in, &p, &ts), FM_OK);
    ck_assert_int_eq(ts.n, NS * (8 + (NS - 1) * 2));
    fmt__train_set_free(&ts);
}
END_TEST

/* The frame-border windows (crop_share, docs/training.md "Faces at the frame
 * border"): where they cut, how often, that they draw from a stream of their
 * own, and that sampling a window is exactly sampling an image whose pixels
 * beyond the window repeat its border (what a camera frame's edge does to
 * the sampler). */
START_TEST(test_crop_windows)
{
    const float box[4] = {40, 30, 120, 100};
    fmt__rng r, r0;
    fmt__rng_seed(&r, 5, 77, 0);
    fmt__rng_seed(&r0, 5, 77, 0);
    int cut[4] = {0, 0, 0, 0}, two = 0;
    for (int k = 0; k < 2000; k++) {
        int16_t c[4], c0[4];
        fmt__draw_crop(&r, 1.0, box, W, H, c);
        fmt__draw_crop(&r0, 0.0, box, W, H, c0);
        ck_assert(c0[0] == 0 && c0[1] == 0 && c0[2] == W && c0[3] == H);
        ck_assert(r.s == r0.s); /* the same draws whatever the share */
        ck_assert(c[0] >= 0 && c[1] >= 0 && c[2] <= W && c[3] <= H && c[2] - c[0] >= 2 && c[3] - c[1] >= 2);
        const int sides = (c[0] > 0) + (c[1] > 0) + (c[2] < W) + (c[3] < H);
        ck_assert(sides == 1 || sides == 2);
        two += sides == 2;
        /* each cut lies between the box's outer edge and 45 % of the way in */
        if (c[0] > 0) {
            ck_assert(c[0] >= 40 && c[0] <= 40 + 36 + 1);
            cut[0]++;
        }
        if (c[1] > 0) {
            ck_assert(c[1] >= 30 && c[1] <= 30 + 32 + 1);
            cut[1]++;
        }
        if (c[2] < W) {
            ck_assert(c[2] <= 120 && c[2] >= 120 - 36 - 1);
            cut[2]++;
        }
        if (c[3] < H) {
            ck_assert(c[3] <= 100 && c[3] >= 100 - 32 - 1);
            cut[3]++;
        }
        if (sides == 2) /* adjacent sides, never opposite ones */
            ck_assert(!((c[0] > 0 && c[2] < W) || (c[1] > 0 && c[3] < H)));
    }
    for (int q = 0; q < 4; q++)
        ck_assert_msg(cut[q] > 500 * 1.25 * 0.85 && cut[q] < 500 * 1.25 * 1.15, "side %d cut %d times", q, cut[q]);
    ck_assert_msg(two > 2000 * 0.25 * 0.8 && two < 2000 * 0.25 * 1.2, "two sides %d times", two);

    /* the box of the finite points only; none: the box stays */
    const float pts[8] = {3, 4, NAN, 1, -2, 9, 5, INFINITY};
    float pb[4] = {7, 7, 7, 7};
    ck_assert_int_eq(fmt__box_of_points(pts, 4, pb), 2);
    ck_assert(pb[0] == -2 && pb[1] == 4 && pb[2] == 3 && pb[3] == 9);
    ck_assert_int_eq(fmt__box_of_points(pts + 2, 1, pb), 0);
    ck_assert(pb[0] == -2 && pb[3] == 9);

    /* a window samples as the border-repeated image does, bit for bit */
    static uint8_t px[W * H], rep[W * H];
    uint32_t seed = 9;
    for (int i = 0; i < W * H; i++)
        px[i] = (uint8_t)(lcg(&seed) & 255);
    const fm_image img = {px, W, H, W, 1};
    const int16_t c[4] = {23, 11, 97, 70};
    for (int y = 0; y < H; y++)
        for (int x = 0; x < W; x++) {
            int sx = x < c[0] ? c[0] : x >= c[2] ? c[2] - 1 : x, sy = y < c[1] ? c[1] : y >= c[3] ? c[3] - 1 : y;
            rep[y * W + x] = px[sy * W + sx];
        }
    const fm_image rimg = {rep, W, H, W, 1};
    fm_image view;
    int32_t off[2];
    fmt__crop_view(&img, c, &view, off);
    ck_assert(view.width == 74 && view.height == 59 && off[0] == 23 * 256 && off[1] == 11 * 256);
    enum { NP = 4000 };
    static int32_t xy[2 * NP], xyv[2 * NP];
    for (int i = 0; i < NP; i++) {
        xy[2 * i] = (int32_t)(lcg(&seed) % (unsigned)((W + 40) * 256)) - 20 * 256;
        xy[2 * i + 1] = (int32_t)(lcg(&seed) % (unsigned)((H + 40) * 256)) - 20 * 256;
        xyv[2 * i] = xy[2 * i] - off[0];
        xyv[2 * i + 1] = xy[2 * i + 1] - off[1];
    }
    static uint8_t a[NP], b[NP];
    fm__sample_bilinear_c(&view, xyv, NP, a);
    fm__sample_bilinear_c(&rimg, xy, NP, b);
    ck_assert(memcmp(a, b, NP) == 0);

    /* the train set: about crop_share of the samples cut, inside their shot's
     * landmark box's reach; the rest of the set as without crops */
    fmt_train_input in;
    fmt_train_params p;
    small_input(&in);
    fmt_train_params_default(&p);
    p.crop_share = 0;
    fmt__train_set t0, t1;
    ck_assert_int_eq(fmt__augment(&in, &p, &t0), FM_OK);
    ck_assert_ptr_null(t0.crop);
    p.crop_share = 0.3f;
    ck_assert_int_eq(fmt__augment(&in, &p, &t1), FM_OK);
    ck_assert_ptr_nonnull(t1.crop);
    ck_assert_int_eq(t0.n, t1.n);
    ck_assert(memcmp(t0.trans, t1.trans, (size_t)t0.n * 3 * sizeof(float)) == 0);
    ck_assert(memcmp(t0.rot_src, t1.rot_src, (size_t)t0.n * sizeof(uint16_t)) == 0);
    float *boxes = fmt__shot_boxes(&in);
    ck_assert_ptr_nonnull(boxes);
    int n_cut = 0;
    for (int j = 0; j < t1.n; j++) {
        const int16_t *cj = t1.crop + 4 * j;
        if (cj[0] == 0 && cj[1] == 0 && cj[2] == W && cj[3] == H)
            continue;
        n_cut++;
        const float *bx = boxes + 4 * t1.shot[j];
        ck_assert(!(bx[0] == 0 && bx[1] == 0 && bx[2] == W && bx[3] == H)); /* its landmarks project */
        /* every cut is within the shot's landmark box (the face is cut) */
        if (cj[0] > 0)
            ck_assert(cj[0] >= floorf(bx[0]) && cj[0] <= ceilf(bx[2]));
        if (cj[3] < H)
            ck_assert(cj[3] >= floorf(bx[1]) && cj[3] <= ceilf(bx[3]));
    }
    const double share = (double)n_cut / t1.n;
    ck_assert_msg(fabs(share - 0.3) < 0.03, "share cut %.3f", share);
    free(boxes);
    fmt__train_set_free(&t0);
    fmt__train_set_free(&t1);
}
END_TEST

START_TEST(test_error_decreases)
{
    ck_assert_int_eq(g_sum.n_samples, NS * (27 + (NS - 1) * 7));
    ck_assert_int_eq(g_sum.n_light_tags, 2);
    ck_assert_int_eq(g_sum.n_stages, 3);
    fprintf(stderr, "test_train: %d samples, error per stage (px):", g_sum.n_samples);
    for (int t = 0; t <= 3; t++)
        fprintf(stderr, " %.3f", (double)g_sum.err_px[t]);
    fprintf(stderr, "\n");
    for (int t = 0; t < 3; t++) {
        ck_assert_msg(g_sum.err_px[t + 1] < g_sum.err_px[t], "stage %d: %g px -> %g px", t + 1,
                      (double)g_sum.err_px[t], (double)g_sum.err_px[t + 1]);
        ck_assert_msg(g_sum.err_dx[t + 1] < g_sum.err_dx[t], "stage %d: |dx'| %g -> %g", t + 1,
                      (double)g_sum.err_dx[t], (double)g_sum.err_dx[t + 1]);
    }
    ck_assert_msg(g_sum.err_px[3] < 0.7f * g_sum.err_px[0], "error %g px -> %g px",
                  (double)g_sum.err_px[0], (double)g_sum.err_px[3]);
    /* The model holds what the runtime needs. */
    ck_assert_int_eq(g_model.n_stages, 3);
    ck_assert_int_eq(g_model.fern_depth, 4);
    ck_assert_int_eq(g_model.n_setup, NS);
    ck_assert_int_eq(g_model.n_aug, g_sum.n_samples);
    ck_assert_int_eq(g_model.hist_norm, 1);
    ck_assert_float_gt(g_model.translation_sigma, 0.1f);
    for (int t = 0; t < 3; t++) {
        const fmt_stage *st = &g_model.stages[t];
        ck_assert_int_eq(st->n_points, 60);
        ck_assert_int_eq(st->n_ferns, 30);
        for (int p = 0; p < 60; p++) {
            ck_assert_int_lt(st->point_landmark[p], NL);
            ck_assert_int_ge(st->point_landmark[p], 0);
        }
        for (int k = 0; k < 30; k++)
            for (int f = 0; f < 4; f++) {
                ck_assert_int_lt(st->ferns[k].pair_a[f], 60);
                ck_assert_int_lt(st->ferns[k].pair_b[f], 60);
                ck_assert_int_ne(st->ferns[k].pair_a[f], st->ferns[k].pair_b[f]);
                ck_assert_int_le(abs(st->ferns[k].thresh[f]), 255);
            }
    }
}
END_TEST

static void assert_models_equal(const fmt_model *a, const fmt_model *b)
{
    ck_assert_int_eq(a->n_stages, b->n_stages);
    ck_assert_int_eq(a->n_aug, b->n_aug);
    ck_assert(memcmp(a->aug_trans, b->aug_trans, (size_t)a->n_aug * 3 * sizeof(float)) == 0);
    ck_assert(a->translation_sigma == b->translation_sigma);
    const int nbins = 1 << a->fern_depth, dim = fmt_dim(a->n_expr);
    for (int t = 0; t < a->n_stages; t++) {
        const fmt_stage *sa = &a->stages[t], *sb = &b->stages[t];
        ck_assert(memcmp(sa->point_landmark, sb->point_landmark, (size_t)sa->n_points * 4) == 0);
        ck_assert(memcmp(sa->point_offset, sb->point_offset, (size_t)sa->n_points * 12) == 0);
        for (int k = 0; k < sa->n_ferns; k++) {
            const fmt_fern *fa = &sa->ferns[k], *fb = &sb->ferns[k];
            ck_assert(memcmp(fa->pair_a, fb->pair_a, sizeof fa->pair_a) == 0);
            ck_assert(memcmp(fa->pair_b, fb->pair_b, sizeof fa->pair_b) == 0);
            ck_assert(memcmp(fa->thresh, fb->thresh, sizeof fa->thresh) == 0);
            ck_assert_msg(memcmp(fa->bins, fb->bins, (size_t)nbins * dim * sizeof(float)) == 0,
                          "stage %d fern %d bins differ", t, k);
        }
    }
}

/* The pixel noise's fast path (regress_noise.c): its approximation of the
 * Box-Muller normal stays far inside the margin it assumes (1e-13), and the
 * bytes it writes are those of the plain formula, at several noise levels. */
START_TEST(test_noise_exact)
{
    fmt__rng r;
    fmt__rng_seed(&r, 9, 1, 2);
    double worst = 0;
    for (int k = 0; k < 1000000; k++) {
        const uint64_t a = fmt__rng_u64(&r), b = fmt__rng_u64(&r);
        const double d = fabs(fmt__noise_normal_approx(a, b) - fmt__rng_normal_of(a, b));
        worst = d > worst ? d : worst;
    }
    /* the ends: u = 1 and the smallest u, every quarter turn of v */
    const uint64_t ends_a[] = {0, 1, 2047, 2048, ~0ULL, ~0ULL - 4096, 1ULL << 63};
    for (size_t i = 0; i < sizeof ends_a / sizeof ends_a[0]; i++)
        for (uint64_t q = 0; q < 16; q++) {
            const uint64_t b = q << 60;
            const double d = fabs(fmt__noise_normal_approx(ends_a[i], b) - fmt__rng_normal_of(ends_a[i], b));
            worst = d > worst ? d : worst;
        }
    ck_assert_msg(worst < 3e-14, "approximation off by %g", worst);
    const double sigmas[] = {10, 0.5, 64, 255};
    uint8_t v[300], ref[300];
    for (int si = 0; si < 4; si++)
        for (int rep = 0; rep < 500; rep++) {
            fmt__rng g, g2;
            fmt__rng_seed(&g, 5, 7, (uint64_t)(si * 1000 + rep));
            for (int p = 0; p < 300; p++)
                v[p] = ref[p] = (uint8_t)fmt__rng_int(&g, 256);
            const int n = 1 + rep % 300; /* partial blocks too */
            fmt__rng_seed(&g, 11, 3, (uint64_t)rep);
            g2 = g;
            fmt__noise_add(&g, sigmas[si], v, n);
            for (int p = 0; p < n; p++)
                ref[p] = fmt__round_gray(ref[p] + sigmas[si] * fmt__rng_normal(&g2));
            ck_assert_msg(memcmp(v, ref, 300) == 0, "sigma %g, vector %d differs", sigmas[si], rep);
            ck_assert_uint_eq(g.s, g2.s); /* the same draws consumed */
        }
}
END_TEST

START_TEST(test_threads_identical)
{
    fmt_train_input in;
    fmt_train_params p;
    small_input(&in);
    fmt_model m1, m3;
    fmt_model_init(&m1);
    fmt_model_init(&m3);
    /* one thread, and the runtime's scalar kernels (the spec) for the
     * appearance vectors instead of the SIMD ones: the same model */
    small_params(&p, 1);
    p.scalar_kernels = 1;
    ck_assert_int_eq(fmt_train(&in, &p, &m1, NULL, NULL, 0), FM_OK);
    small_params(&p, 3);
    ck_assert_int_eq(fmt_train(&in, &p, &m3, NULL, NULL, 0), FM_OK);
    /* g_model was trained with 2 threads. */
    assert_models_equal(&m1, &g_model);
    assert_models_equal(&m3, &g_model);
    uint8_t *b1, *b2;
    size_t n1, n2;
    ck_assert_int_eq(fmt_model_serialize(&m1, &b1, &n1), FM_OK);
    ck_assert_int_eq(fmt_model_serialize(&g_model, &b2, &n2), FM_OK);
    ck_assert_uint_eq(n1, n2);
    ck_assert(memcmp(b1, b2, n1) == 0);
    free(b1);
    free(b2);
    fmt_model_free(&m1);
    fmt_model_free(&m3);
}
END_TEST

/* A model of the small setup with the small parameters but for these;
 * training must succeed. */
static void train_variant(uint64_t seed, int n_stages, int n_ferns, float pair_dist, fmt_model *m)
{
    fmt_train_input in;
    fmt_train_params p;
    small_input(&in);
    small_params(&p, 2);
    p.seed = seed;
    p.n_stages = n_stages;
    p.n_ferns = n_ferns;
    p.pair_dist = pair_dist;
    fmt_model_init(m);
    ck_assert_int_eq(fmt_train(&in, &p, m, NULL, NULL, 0), FM_OK);
}

START_TEST(test_seed_changes_model)
{
    fmt_model m;
    train_variant(43, 1, 2, 0.0f, &m);
    ck_assert(memcmp(m.stages[0].point_offset, g_model.stages[0].point_offset, 60 * 12) != 0);
    fmt_model_free(&m);
}
END_TEST

/* Count the points (b0[k] + d).xy of a stage outside the convex hull of the
 * b0 xy, tested as: beyond every landmark along one of 720 directions. */
static int points_outside_hull(const fmt_stage *st, const float *b0, int L)
{
    int n_out = 0;
    for (int p = 0; p < st->n_points; p++) {
        int k = st->point_landmark[p];
        float qx = b0[3 * k] + st->point_offset[3 * p], qy = b0[3 * k + 1] + st->point_offset[3 * p + 1];
        for (int a = 0; a < 720; a++) {
            double ang = a * 3.14159265358979 / 360, ux = cos(ang), uy = sin(ang), best = -1e30;
            for (int j = 0; j < L; j++)
                best = fmax(best, ux * b0[3 * j] + uy * b0[3 * j + 1]);
            if (ux * qx + uy * qy > best + 1e-4) {
                n_out++;
                break;
            }
        }
    }
    return n_out;
}

/* --offsets hull: every sample point stays over the face (inside the hull
 * of the neutral landmarks), within the radius; the default ball has points
 * outside it. */
START_TEST(test_offsets_hull)
{
    fmt_train_input in;
    fmt_train_params p;
    small_input(&in);
    small_params(&p, 2);
    p.n_stages = 2;
    p.n_ferns = 2;
    p.offset_radius = 0.2f;
    fmt_model ball, hull;
    fmt_model_init(&ball);
    fmt_model_init(&hull);
    ck_assert_int_eq(fmt_train(&in, &p, &ball, NULL, NULL, 0), FM_OK);
    p.offsets = FMT_OFFSETS_HULL;
    ck_assert_int_eq(fmt_train(&in, &p, &hull, NULL, NULL, 0), FM_OK);
    float radius = 0.2f * fm__face_size(g_face.b0, NL);
    int out_ball = 0, n_zero = 0;
    for (int t = 0; t < 2; t++) {
        out_ball += points_outside_hull(&ball.stages[t], g_face.b0, NL);
        ck_assert_int_eq(points_outside_hull(&hull.stages[t], g_face.b0, NL), 0);
        for (int q = 0; q < hull.stages[t].n_points; q++) {
            const float *d = hull.stages[t].point_offset + 3 * q;
            float r = sqrtf(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
            ck_assert(r <= radius * 1.0001f);
            n_zero += r == 0;
        }
    }
    ck_assert_msg(out_ball >= 10, "only %d of 120 ball points outside the hull", out_ball);
    ck_assert_int_le(n_zero, 2); /* the fallback is rare */
    fmt_model_free(&ball);
    fmt_model_free(&hull);
}
END_TEST

/* The distance on the mean face between the two points of a fern feature. */
static float pair_distance(const fmt_stage *st, int a, int b)
{
    double d2 = 0;
    for (int k = 0; k < 3; k++) {
        double d = ((double)g_face.b0[3 * st->point_landmark[a] + k] + st->point_offset[3 * a + k]) -
                   ((double)g_face.b0[3 * st->point_landmark[b] + k] + st->point_offset[3 * b + k]);
        d2 += d * d;
    }
    return (float)sqrt(d2);
}

/* Close pairs: with pair_dist every feature pairs two points at most that far
 * apart on the mean face; without it (the same points: the point draw does
 * not depend on it) many features pair points farther apart. */
START_TEST(test_pair_dist)
{
    fmt_model close;
    train_variant(42, 2, 10, 0.25f, &close); /* g_model's seed */
    const float lim = 0.25f * fm__face_size(g_face.b0, NL);
    int far_any = 0, n = 0;
    for (int t = 0; t < 2; t++)
        for (int k = 0; k < 10; k++)
            for (int f = 0; f < close.fern_depth; f++, n++) {
                const fmt_fern *fe = &close.stages[t].ferns[k];
                ck_assert_float_le(pair_distance(&close.stages[t], fe->pair_a[f], fe->pair_b[f]),
                                   lim * 1.0001f);
                const fmt_fern *fa = &g_model.stages[t].ferns[k];
                far_any += pair_distance(&g_model.stages[t], fa->pair_a[f], fa->pair_b[f]) > lim;
            }
    ck_assert_msg(far_any >= n / 4, "only %d of %d features of the default model pair far points",
                  far_any, n);
    fmt_train_input in;
    fmt_train_params p;
    small_input(&in);
    small_params(&p, 2);
    p.pair_dist = -1;
    fmt_model bad;
    fmt_model_init(&bad);
    ck_assert_int_eq(fmt_train(&in, &p, &bad, NULL, NULL, 0), FM_E_ARG);
    fmt_model_free(&close);
}
END_TEST

/* The cascade reproduces training: applied to a training sample's initial
 * guess on its image, the float reference lands where training left it, so
 * its landmark error is on the order of the training error. */
START_TEST(test_reference_on_training_samples)
{
    fmt_train_input in;
    fmt_train_params p;
    small_input(&in);
    small_params(&p, 2);
    fmt__train_set ts;
    ck_assert_int_eq(fmt__augment(&in, &p, &ts), FM_OK);
    double e0 = 0, e1 = 0;
    int n = 0;
    for (int j = 0; j < ts.n; j += 7, n++) {
        float x[DIM];
        fmt__train_set_init_x(&ts, g_x, NE, j, x);
        const float *truth = g_x + ts.shot[j] * DIM;
        e0 += landmark_error(&g_face, x, truth);
        ck_assert_int_eq(fmt_regress_apply(&g_model, &g_img[ts.shot[j]], x), FM_OK);
        e1 += landmark_error(&g_face, x, truth);
    }
    e0 /= n;
    e1 /= n;
    ck_assert_msg(fabs(e0 - g_sum.err_px[0]) < 0.25 * g_sum.err_px[0], "initial %g vs %g", e0,
                  (double)g_sum.err_px[0]);
    ck_assert_msg(fabs(e1 - g_sum.err_px[3]) < 0.25 * g_sum.err_px[3] + 0.05, "final %g vs %g", e1,
                  (double)g_sum.err_px[3]);
    fmt__train_set_free(&ts);
}
END_TEST

/* Mean landmark error after the cascade from perturbed starts on held-out
 * blob images under the lighting (gain, offset). */
static double held_out_error(const fmt_model *m, float gain, float offset, double *err0)
{
    static uint8_t pix[W * H];
    fm_image img = {pix, W, H, W, 1};
    uint32_t s = 2024;
    double e = 0, e0 = 0;
    const int n = 16;
    for (int j = 0; j < n; j++) {
        float truth[DIM], x[DIM];
        random_motion(&s, truth, 12.0f);
        render(&g_face, truth, gain, offset, pix);
        memcpy(x, truth, sizeof x);
        for (int e_ = 0; e_ < NE; e_++)
            x[e_] = fminf(1.0f, fmaxf(0.0f, x[e_] + frand(&s, -0.3f, 0.3f)));
        x[NE + 4] += frand(&s, -1.0f, 1.0f);
        x[NE + 5] += frand(&s, -1.0f, 1.0f);
        x[NE + 6] += frand(&s, -2.0f, 2.0f);
        e0 += landmark_error(&g_face, x, truth);
        ck_assert_int_eq(fmt_regress_apply(m, &img, x), FM_OK);
        e += landmark_error(&g_face, x, truth);
    }
    *err0 = e0 / n;
    return e / n;
}

/* §3: under a lighting no shot has (darker and flatter), the regressor with
 * histogram normalization stays accurate; without it, it degrades more. */
START_TEST(test_hist_norm_unseen_lighting)
{
    fmt_train_input in;
    fmt_train_params p;
    small_input(&in);
    small_params(&p, 2);
    p.hist_norm = 0;
    fmt_model off;
    fmt_model_init(&off);
    ck_assert_int_eq(fmt_train(&in, &p, &off, NULL, NULL, 0), FM_OK);
    ck_assert_int_eq(off.hist_norm, 0);
    double s0, s1, o0, o1;
    double seen_on = held_out_error(&g_model, 1.0f, 0.0f, &s0);
    double seen_off = held_out_error(&off, 1.0f, 0.0f, &s1);
    double on = held_out_error(&g_model, 0.45f, 70.0f, &o0);
    double offe = held_out_error(&off, 0.45f, 70.0f, &o1);
    fprintf(stderr,
            "test_train: held-out blobs from %.2f px: seen lighting %.2f px (hist-norm) / %.2f px "
            "(none); unseen lighting %.2f px / %.2f px\n",
            s0, seen_on, seen_off, on, offe);
    ck_assert_msg(on < 0.6 * o0, "hist-norm, unseen lighting: %g -> %g px", o0, on);
    ck_assert_msg(on < offe, "unseen lighting: hist-norm %g px, none %g px", on, offe);
    fmt_model_free(&off);
}
END_TEST

/* ---- a float reference of Algorithm 2 --------------------------------- */

static void rc(const fmt_model *m, const float *expr, const float *rot, float *out)
{
    fm__reconstruct_rotated(m->b0, m->deltas, m->n_expr, m->n_landmarks, expr, rot, out);
}

static double dist2(const float *a, const float *b, int n)
{
    double s = 0;
    for (int i = 0; i < n; i++)
        s += ((double)a[i] - b[i]) * ((double)a[i] - b[i]);
    return s;
}

static int cmp_float(const void *a, const void *b)
{
    float x = *(const float *)a, y = *(const float *)b;
    return (x > y) - (x < y);
}

#define ALG2_L 5

/* x' -> x for image img (Algorithm 2 with L initial guesses). */
static void alg2(const fmt_model *m, const fm_image *img, const float *xp, float *xo)
{
    const int ne = m->n_expr, nl = m->n_landmarks, dim = fmt_dim(ne);
    float S[FM_MAX_LANDMARKS * 3], Si[FM_MAX_LANDMARKS * 3];
    rc(m, xp, xp + ne, S);
    int s_best = 0;
    double d_best = 1e300;
    for (int i = 0; i < m->n_setup; i++) {
        const float *xs = m->setup_x + (size_t)i * dim;
        rc(m, xs, xs + ne, Si);
        double d = dist2(S, Si, 3 * nl);
        if (d < d_best) {
            d_best = d;
            s_best = i;
        }
    }
    const float *Rs = m->setup_x + (size_t)s_best * dim + ne;
    float Rpi[4], Rb[4];
    fm__quat_conj(xp + ne, Rpi);
    fm__quat_mul(Rs, Rpi, Rb);
    for (int k = 0; k < nl; k++)
        fm__quat_rotate(Rb, S + 3 * k, S + 3 * k);
    int best[ALG2_L];
    double bd[ALG2_L];
    for (int l = 0; l < ALG2_L; l++) {
        best[l] = 0;
        bd[l] = 1e300;
    }
    for (int j = 0; j < m->n_aug; j++) {
        const float *ea = m->setup_x + (size_t)m->aug_expr_src[j] * dim;
        const float *ra = m->setup_x + (size_t)m->aug_rot_src[j] * dim + ne;
        rc(m, ea, ra, Si);
        double d = dist2(S, Si, 3 * nl);
        for (int l = 0; l < ALG2_L; l++)
            if (d < bd[l]) {
                for (int q = ALG2_L - 1; q > l; q--) {
                    bd[q] = bd[q - 1];
                    best[q] = best[q - 1];
                }
                bd[l] = d;
                best[l] = j;
                break;
            }
    }
    float res[ALG2_L][FM_MAX_EXPR + 7];
    /* x_l = M_b x_l*: rotation R' R_s^-1 R_l, translation T' (M_b maps the
     * merged (R_s, T_l) onto x'). */
    float Rsi[4], Rtmp[4];
    fm__quat_conj(Rs, Rsi);
    for (int l = 0; l < ALG2_L; l++) {
        const int j = best[l];
        float *x = res[l];
        memcpy(x, m->setup_x + (size_t)m->aug_expr_src[j] * dim, (size_t)ne * sizeof *x);
        fm__quat_mul(Rsi, m->setup_x + (size_t)m->aug_rot_src[j] * dim + ne, Rtmp);
        fm__quat_mul(xp + ne, Rtmp, x + ne);
        fm__quat_normalize(x + ne);
        memcpy(x + ne + 4, xp + ne + 4, 3 * sizeof *x);
        ck_assert_int_eq(fmt_regress_apply(m, img, x), FM_OK);
    }
    for (int d = 0; d < dim; d++) {
        float v[ALG2_L];
        for (int l = 0; l < ALG2_L; l++)
            v[l] = res[l][d];
        qsort(v, ALG2_L, sizeof v[0], cmp_float);
        xo[d] = v[ALG2_L / 2];
    }
    fm__quat_normalize(xo + ne);
}

#define N_FRAMES 24

/* Held-out frames: the face moves smoothly from x0 (frame 0) on. */
static void video_truth(const float *x0, int f, float *truth)
{
    float ph = 6.2831853f * (float)f / N_FRAMES;
    memcpy(truth, x0, DIM * sizeof *truth);
    truth[0] = 0.5f + 0.4f * sinf(ph);
    truth[NE + 4] = x0[NE + 4] + 1.2f * sinf(ph);
    truth[NE + 5] = x0[NE + 5] + 0.8f * sinf(2 * ph);
    float axis[3] = {0, 1, 0}, qy[4];
    fm__quat_from_axis_angle(axis, 0.12f * sinf(ph), qy);
    fm__quat_mul(qy, x0 + NE, truth + NE);
}

START_TEST(test_reference_tracks_video)
{
    const int n_frames = N_FRAMES;
    float truth[DIM], prev[DIM], cur[DIM];
    static uint8_t pix[W * H];
    fm_image img = {pix, W, H, W, 1};
    double err_track = 0, err_hold = 0;
    float x0[DIM];
    uint32_t s = 4242;
    random_motion(&s, x0, 8.0f);
    memcpy(prev, x0, sizeof prev);
    float start[DIM];
    memcpy(start, x0, sizeof start);
    for (int f = 1; f <= n_frames; f++) {
        video_truth(x0, f, truth);
        render(&g_face, truth, 0.85f, 10.0f, pix); /* a lighting not in training */
        alg2(&g_model, &img, prev, cur);
        err_track += landmark_error(&g_face, cur, truth);
        err_hold += landmark_error(&g_face, start, truth);
        memcpy(prev, cur, sizeof prev);
    }
    err_track /= n_frames;
    err_hold /= n_frames;
    fprintf(stderr, "test_train: blob video: tracking %.2f px, holding the first pose %.2f px\n",
            err_track, err_hold);
    ck_assert_msg(err_track < 0.6 * err_hold, "tracking %g px vs holding %g px", err_track,
                  err_hold);
    ck_assert_msg(err_track < 3.0, "tracking error %g px", err_track);
}
END_TEST

/* model.bin round trip: the writer's bytes load in the runtime, which then
 * tracks the held-out video with the trained regressor (fixed point). */
START_TEST(test_runtime_tracks_video)
{
    uint8_t *buf;
    size_t n, need;
    ck_assert_int_eq(fmt_model_serialize(&g_model, &buf, &n), FM_OK);
    ck_assert_int_eq(fm_model_measure(buf, n, &need), FM_OK);
    void *mem = malloc(need);
    fm_model *rm;
    ck_assert_int_eq(fm_model_init(mem, need, buf, n, &rm), FM_OK);
    fm_model_info info;
    ck_assert_int_eq(fm_model_info_get(rm, &info), FM_OK);
    ck_assert_int_eq(info.n_expr, NE);
    ck_assert_int_eq(info.n_landmarks, NL);
    ck_assert_int_eq(info.n_stages, 3);
    ck_assert_int_eq(info.n_points, 60);
    ck_assert_int_eq(info.n_ferns, 30);
    ck_assert_int_eq(info.fern_depth, 4);
    ck_assert_int_eq(info.hist_norm, 1);
    ck_assert_int_eq(info.n_setup, NS);
    fm_tracker_config cfg;
    fm_tracker_config_default(&cfg);
    ck_assert_int_eq(fm_tracker_size(rm, &cfg, &need), FM_OK);
    void *tmem = malloc(need);
    fm_tracker *tk;
    ck_assert_int_eq(fm_tracker_init(tmem, need, rm, &cfg, FM_VERSION_NUMBER, &tk), FM_OK);

    static uint8_t pix[W * H];
    fm_image img = {pix, W, H, W, 1};
    float x0[DIM], truth[DIM], uv[NL * 2];
    uint32_t s = 4242;
    random_motion(&s, x0, 8.0f);
    render(&g_face, x0, 0.85f, 10.0f, pix);
    project_lm(&g_face, x0, uv);
    ck_assert_int_eq(fm_tracker_start_landmarks(tk, &img, uv, NL), FM_OK);
    double err = 0, hold = 0;
    for (int f = 1; f <= N_FRAMES; f++) {
        video_truth(x0, f, truth);
        render(&g_face, truth, 0.85f, 10.0f, pix);
        fm_result r;
        ck_assert_int_eq(fm_track(tk, &img, &r), FM_OK);
        float x[DIM];
        memcpy(x, r.motion.expr, NE * sizeof *x);
        memcpy(x + NE, r.motion.rot, 4 * sizeof *x);
        memcpy(x + NE + 4, r.motion.trans, 3 * sizeof *x);
        err += landmark_error(&g_face, x, truth);
        hold += landmark_error(&g_face, x0, truth);
    }
    err /= N_FRAMES;
    hold /= N_FRAMES;
    fprintf(stderr, "test_train: blob video, runtime fm_track on model.bin (%zu bytes): %.2f px "
            "(holding the first pose %.2f px)\n", n, err, hold);
    ck_assert_msg(err < 0.6 * hold, "runtime tracking %g px vs holding %g px", err, hold);
    ck_assert_msg(err < 3.0, "runtime tracking error %g px", err);
    free(tmem);
    free(mem);
    free(buf);
}
END_TEST

START_TEST(test_bad_input)
{
    fmt_train_input in;
    fmt_train_params p;
    fmt_model m;
    fmt_model_init(&m);
    char err[200];
    small_input(&in);
    small_params(&p, 1);
    in.n_shots = 1;
    ck_assert_int_eq(fmt_train(&in, &p, &m, NULL, err, sizeof err), FM_E_ARG);
    ck_assert_ptr_nonnull(strstr(err, "shots"));
    small_input(&in);
    in.image_w = 161;
    ck_assert_int_eq(fmt_train(&in, &p, &m, NULL, err, sizeof err), FM_E_ARG);
    ck_assert_ptr_nonnull(strstr(err, "shot 0"));
    small_input(&in);
    p.fern_depth = 9;
    ck_assert_int_eq(fmt_train(&in, &p, &m, NULL, err, sizeof err), FM_E_ARG);
    small_params(&p, 1);
    p.n_points = 1;
    ck_assert_int_eq(fmt_train(&in, &p, &m, NULL, err, sizeof err), FM_E_ARG);
    small_params(&p, 1);
    float bad[NS * DIM];
    memcpy(bad, g_x, sizeof bad);
    bad[3 * DIM + 2] = NAN;
    in.setup_x = bad;
    ck_assert_int_eq(fmt_train(&in, &p, &m, NULL, err, sizeof err), FM_E_ARG);
    ck_assert_ptr_nonnull(strstr(err, "shot 3"));
    ck_assert_ptr_null(m.stages);
}
END_TEST

/* ---- end to end on fmsynth renders of the procedural head --------------- */

static const char *env_or(const char *name, const char *def)
{
    const char *v = getenv(name);
    return v && *v ? v : def;
}

static int run_tool(const char *cmd)
{
    char full[2400];
    snprintf(full, sizeof full, "%s >>%s/train_e2e.log 2>&1", cmd, env_or("FM_TMP", "/tmp"));
    int rc = system(full);
    return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

#define E2E_W 160
#define E2E_H 120
#define E2E_FRAMES 30

/* fmsynth setup (60 shots, 160x120) -> fit -> train -> the float reference
 * of Algorithm 2 tracks a held-out fmsynth video of the same person, in the
 * setup's office light (the setup on fmsynth's default mixed backgrounds, the
 * video on a plain one; tests/test_background.c covers unseen backgrounds). */
START_TEST(test_fmsynth_end_to_end)
{
    char base[400], cmd[2048], err[512], path[600];
    snprintf(base, sizeof base, "%s/train_e2e", env_or("FM_TMP", "/tmp"));
    mkdir(base, 0777);
    const char *bin = env_or("FM_BUILD", "build");
    fmf_face head;
    fmf_face_init(&head);
    ck_assert_msg(fmf_face_synth(&head, 1, err, sizeof err) == FM_OK, "%s", err);
    snprintf(path, sizeof path, "%s/head.fmf", base);
    ck_assert_msg(fmf_face_write(&head, path, err, sizeof err) == FM_OK, "%s", err);
    snprintf(cmd, sizeof cmd,
             "%s/bin/fmsynth setup --model %s --out %s/setup --size %dx%d --gray --seed 2 "
             "--lighting office",
             bin, path, base, E2E_W, E2E_H);
    ck_assert_int_eq(run_tool(cmd), 0);
    snprintf(cmd, sizeof cmd,
             "%s/bin/fmsynth video --model %s --out %s/talk.y4m --gt %s/talk.csv --frames %d "
             "--size %dx%d --seed 2 --lighting office --background plain",
             bin, path, base, base, E2E_FRAMES, E2E_W, E2E_H);
    ck_assert_int_eq(run_tool(cmd), 0);

    /* The setup, as fmtrain reads it. */
    fmio_setup st;
    snprintf(path, sizeof path, "%s/setup", base);
    ck_assert_msg(fmio_setup_read(path, &st, err, sizeof err) == FM_OK, "%s", err);
    const int ns = st.n_shots, ne = head.n_expr, dim = fmt_dim(ne);
    fmio_image *ims = calloc((size_t)ns, sizeof *ims);
    fm_image *fims = calloc((size_t)ns, sizeof *fims);
    float *priors = calloc((size_t)ns * ne, sizeof *priors);
    fmt_fit_shot *shots = calloc((size_t)ns, sizeof *shots);
    for (int i = 0; i < ns; i++) {
        ck_assert_msg(fmio_setup_load_image(&st, i, FMIO_GRAY, &ims[i], err, sizeof err) == FM_OK,
                      "%s", err);
        fims[i] = (fm_image){ims[i].data, ims[i].width, ims[i].height, ims[i].width, 1};
        shots[i].landmarks = st.shots[i].landmarks;
        shots[i].prior_known = st.shots[i].prior != FMIO_PRIOR_UNKNOWN;
        shots[i].expr_prior = priors + (size_t)i * ne;
        for (int w = 0; w < st.shots[i].n_weights; w++) {
            int j = fmf_face_find_expr(&head, st.shots[i].weights[w].name);
            ck_assert_int_ge(j, 0);
            priors[(size_t)i * ne + j] = st.shots[i].weights[w].weight;
        }
    }
    fmt_fit_params fp;
    fmt_fit_params_default(&fp);
    fp.fit_focal = 0;
    fmt_fit_result fit;
    fmt_fit_result_init(&fit);
    ck_assert_msg(fmt_fit(&head, ns, shots, E2E_W, E2E_H, (float)st.focal, &fp, &fit, err,
                          sizeof err) == FM_OK,
                  "%s", err);

    fmt_train_input in;
    memset(&in, 0, sizeof in);
    in.n_shots = ns;
    in.images = fims;
    in.setup_x = fit.x;
    in.n_expr = ne;
    in.n_landmarks = fit.n_landmarks;
    in.b0 = fit.lm_b0;
    in.deltas = fit.lm_deltas;
    in.focal = fit.focal;
    in.image_w = E2E_W;
    in.image_h = E2E_H;
    fmt_train_params p;
    fmt_train_params_default(&p);
    p.n_stages = 5;
    p.n_points = 150;
    p.n_ferns = 80;
    p.fern_depth = 4;
    p.beta = 100;
    p.aug_rot = 4;
    p.aug_expr = 2;
    fmt_model m;
    fmt_model_init(&m);
    fmt_train_summary sum;
    ck_assert_msg(fmt_train(&in, &p, &m, &sum, err, sizeof err) == FM_OK, "%s", err);
    for (int t = 0; t < p.n_stages; t++)
        ck_assert_msg(sum.err_px[t + 1] < sum.err_px[t], "stage %d: %g -> %g px", t + 1,
                      (double)sum.err_px[t], (double)sum.err_px[t + 1]);

    /* The held-out video and its truth. */
    fmio_csv_table gt;
    snprintf(path, sizeof path, "%s/talk.csv", base);
    ck_assert_msg(fmio_csv_read(path, &gt, err, sizeof err) == FM_OK, "%s", err);
    ck_assert_int_eq(gt.n_rows, E2E_FRAMES);
    static const char *rig_cols[7] = {"qw", "qx", "qy", "qz", "tx", "ty", "tz"};
    int col[FM_MAX_EXPR + 7], lmcol[2 * FM_MAX_LANDMARKS];
    for (int j = 0; j < ne; j++)
        col[j] = fmio_csv_col(&gt, head.expr_names[j]);
    for (int j = 0; j < 7; j++)
        col[ne + j] = fmio_csv_col(&gt, rig_cols[j]);
    for (int j = 0; j < dim; j++)
        ck_assert_int_ge(col[j], 0);
    for (int k = 0; k < m.n_landmarks; k++) {
        char nx[16], ny[16];
        snprintf(nx, sizeof nx, "x%d", k);
        snprintf(ny, sizeof ny, "y%d", k);
        lmcol[2 * k] = fmio_csv_col(&gt, nx);
        lmcol[2 * k + 1] = fmio_csv_col(&gt, ny);
        ck_assert_int_ge(lmcol[2 * k] | lmcol[2 * k + 1], 0);
    }
    fmio_source *src;
    snprintf(path, sizeof path, "%s/talk.y4m", base);
    ck_assert_msg(fmio_source_open(path, NULL, &src, err, sizeof err) == FM_OK, "%s", err);
    float prev[FM_MAX_EXPR + 7], cur[FM_MAX_EXPR + 7], x0[FM_MAX_EXPR + 7];
    float work[3 * FM_MAX_LANDMARKS], uv[2 * FM_MAX_LANDMARKS], uv0[2 * FM_MAX_LANDMARKS];
    double err_track = 0, err_hold = 0;
    int n_scored = 0;
    for (int f = 0; f < E2E_FRAMES; f++) {
        fmio_frame fr;
        ck_assert_msg(fmio_source_next(src, &fr, err, sizeof err) == FM_OK, "%s", err);
        ck_assert(!fr.eof);
        const double *row = gt.values + (size_t)f * gt.n_cols;
        if (f == 0) { /* start from the true motion of frame 0 */
            for (int j = 0; j < dim; j++)
                x0[j] = (float)row[col[j]];
            fm__quat_normalize(x0 + ne);
            memcpy(prev, x0, sizeof prev);
            fmt_project_landmarks(&m, x0, work, uv0);
            continue;
        }
        fm_image img = {fr.image.data, fr.image.width, fr.image.height, fr.image.width, 1};
        alg2(&m, &img, prev, cur);
        memcpy(prev, cur, sizeof prev);
        fmt_project_landmarks(&m, cur, work, uv);
        double e = 0, h = 0;
        for (int k = 0; k < m.n_landmarks; k++) {
            double gx = row[lmcol[2 * k]], gy = row[lmcol[2 * k + 1]];
            e += hypot(uv[2 * k] - gx, uv[2 * k + 1] - gy);
            h += hypot(uv0[2 * k] - gx, uv0[2 * k + 1] - gy);
        }
        if (getenv("FM_TRAIN_E2E_FRAMES"))
            fprintf(stderr, "frame %d: %.2f px (holding frame 0: %.2f)\n", f, e / m.n_landmarks,
                    h / m.n_landmarks);
        err_track += e / m.n_landmarks;
        err_hold += h / m.n_landmarks;
        n_scored++;
    }
    err_track /= n_scored;
    err_hold /= n_scored;
    fprintf(stderr,
            "test_train: fmsynth %dx%d end to end: %d samples, training error %.2f -> %.2f px; "
            "float reference on the held-out video: %.2f px (holding frame 0: %.2f px)\n",
            E2E_W, E2E_H, sum.n_samples, (double)sum.err_px[0], (double)sum.err_px[p.n_stages],
            err_track, err_hold);
    ck_assert_msg(err_track < 0.3 * err_hold, "tracking %g px vs holding %g px", err_track,
                  err_hold);
    ck_assert_msg(err_track < 2.0, "tracking error %g px", err_track);
    fmio_source_close(src);
    fmio_csv_table_free(&gt);
    fmt_model_free(&m);
    fmt_fit_result_free(&fit);
    for (int i = 0; i < ns; i++)
        fmio_image_free(&ims[i]);
    free(ims);
    free(fims);
    free(priors);
    free(shots);
    fmio_setup_free(&st);
    fmf_face_free(&head);
}
END_TEST

static Suite *train_suite(void)
{
    Suite *s = suite_create("train");
    TCase *tc = tcase_create("train");
    tcase_add_unchecked_fixture(tc, train_once, train_free);
    tcase_set_timeout(tc, 120);
    tcase_add_test(tc, test_augment_counts);
    tcase_add_test(tc, test_crop_windows);
    tcase_add_test(tc, test_error_decreases);
    tcase_add_test(tc, test_noise_exact);
    tcase_add_test(tc, test_threads_identical);
    tcase_add_test(tc, test_seed_changes_model);
    tcase_add_test(tc, test_offsets_hull);
    tcase_add_test(tc, test_reference_on_training_samples);
    tcase_add_test(tc, test_reference_tracks_video);
    tcase_add_test(tc, test_runtime_tracks_video);
    tcase_add_test(tc, test_hist_norm_unseen_lighting);
    tcase_add_test(tc, test_pair_dist);
    tcase_add_test(tc, test_bad_input);
    suite_add_tcase(s, tc);
    TCase *e2e = tcase_create("fmsynth");
    tcase_set_timeout(e2e, 300);
    tcase_add_test(e2e, test_fmsynth_end_to_end);
    suite_add_tcase(s, e2e);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(train_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
