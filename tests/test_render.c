/* Check suite: the OSMesa renderer (tools/render) on the procedural head.
 *
 * The central check: the key-colour pass paints a square on every landmark
 * through the GL frustum, and the centroid of each painted blob must sit on
 * fm__project() of the landmark, so images and ground truth agree.
 * Every test renders inside its own forked process (Check's default): the
 * parent never touches OpenGL. */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "face/face.h"
#include "face/procedural.h"
#include "fm.h"
#include "render/render.h"
#include "runtime/geometry.h"

static fmf_face face;

static void load_face(void)
{
    char err[256];
    fmf_face_init(&face);
    ck_assert_msg(fmf_face_synth(&face, 7, err, sizeof err) == FM_OK, "fmf_face_synth: %s", err);
    ck_assert_int_gt(face.n_tris, 0);
    ck_assert_int_gt(face.n_landmarks, 0);
}

static fmr_renderer *new_renderer(int w, int h)
{
    char err[256];
    fmr_renderer *r = NULL;
    ck_assert_msg(fmr_create(&r, &face, w, h, err, sizeof err) == FM_OK, "fmr_create: %s", err);
    return r;
}

static void make_view(fmr_view *v, float focal, float yaw, float pitch, float roll, float dist,
                      const float *w_ex)
{
    static const float ay[3] = {0, 1, 0}, ax[3] = {1, 0, 0}, az[3] = {0, 0, 1};
    float qy[4], qx[4], qz[4], t[4];
    fm__quat_from_axis_angle(ay, yaw * (float)M_PI / 180, qy);
    fm__quat_from_axis_angle(ax, pitch * (float)M_PI / 180, qx);
    fm__quat_from_axis_angle(az, roll * (float)M_PI / 180, qz);
    fm__quat_mul(qy, qx, t);
    fm__quat_mul(t, qz, v->rot);
    v->focal = focal;
    v->w_id = NULL;
    v->w_ex = w_ex;
    v->trans[0] = 0.7f;
    v->trans[1] = 1.3f;
    v->trans[2] = -dist;
}

/* Render the key pass in as many passes as needed so that no two squares of
 * one pass are within `gap` px, and measure each landmark's blob. Returns the
 * number of landmarks measured (full blobs only: a square partly hidden by
 * the surface has a biased centroid); err_max / err_mean in px. */
static int measure_keys(fmr_renderer *r, const fmr_view *v, int w, int h, float size,
                        double *err_max, double *err_mean, double bias[2])
{
    int nl = face.n_landmarks;
    float *uv = malloc(sizeof(float) * 2 * (size_t)nl);
    int *pass = malloc(sizeof(int) * (size_t)nl);
    uint8_t *paint = malloc((size_t)nl);
    uint8_t *img = malloc((size_t)w * (size_t)h * 3);
    ck_assert(uv && pass && paint && img);
    fmr_project_landmarks(&face, v, w, h, uv);
    float gap = size + 3;
    int n_pass = 0;
    for (int k = 0; k < nl; k++) {
        pass[k] = -1;
        if (!isfinite(uv[2 * k]) || uv[2 * k] < 4 || uv[2 * k + 1] < 4 || uv[2 * k] > w - 5 ||
            uv[2 * k + 1] > h - 5)
            continue;
        for (int p = 0; pass[k] < 0; p++) {
            int ok = 1;
            for (int j = 0; j < k && ok; j++)
                if (pass[j] == p && fabsf(uv[2 * j] - uv[2 * k]) < gap &&
                    fabsf(uv[2 * j + 1] - uv[2 * k + 1]) < gap)
                    ok = 0;
            if (ok)
                pass[k] = p;
            if (p + 1 > n_pass && ok)
                n_pass = p + 1;
        }
    }
    int n_meas = 0;
    double sum = 0, mx = 0;
    for (int p = 0; p < n_pass; p++) {
        for (int k = 0; k < nl; k++)
            paint[k] = pass[k] == p;
        ck_assert_int_eq(fmr_render_keys(r, v, size, paint, img), FM_OK);
        for (int k = 0; k < nl; k++) {
            if (pass[k] != p)
                continue;
            uint8_t c[3];
            fmr_key_colour(k, c);
            double sx = 0, sy = 0;
            int n = 0, bx0 = w, by0 = h, bx1 = -1, by1 = -1;
            int x0 = (int)uv[2 * k] - 6, y0 = (int)uv[2 * k + 1] - 6;
            for (int y = y0; y <= y0 + 12; y++)
                for (int x = x0; x <= x0 + 12; x++) {
                    if (x < 0 || y < 0 || x >= w || y >= h)
                        continue;
                    const uint8_t *q = img + ((size_t)y * (size_t)w + (size_t)x) * 3;
                    if (q[0] == c[0] && q[1] == c[1] && q[2] == c[2]) {
                        sx += x;
                        sy += y;
                        n++;
                        bx0 = x < bx0 ? x : bx0;
                        bx1 = x > bx1 ? x : bx1;
                        by0 = y < by0 ? y : by0;
                        by1 = y > by1 ? y : by1;
                    }
                }
            /* Only whole squares: a full rectangle of the pixel count a square
             * of this size at this position covers on each axis (a partly
             * hidden square has a biased centroid). */
            int want_w = (int)(ceil(uv[2 * k] + 0.5 * size) - ceil(uv[2 * k] - 0.5 * size));
            int want_h = (int)(ceil(uv[2 * k + 1] + 0.5 * size) - ceil(uv[2 * k + 1] - 0.5 * size));
            int bw = bx1 - bx0 + 1, bh = by1 - by0 + 1;
            if (n == 0 || n != bw * bh || bw != want_w || bh != want_h)
                continue;
            double ex = sx / n - uv[2 * k], ey = sy / n - uv[2 * k + 1], e = hypot(ex, ey);
            bias[0] += ex;
            bias[1] += ey;
            sum += e;
            if (e > mx)
                mx = e;
            n_meas++;
        }
    }
    *err_max = mx;
    *err_mean = n_meas ? sum / n_meas : 0;
    free(uv);
    free(pass);
    free(paint);
    free(img);
    return n_meas;
}

START_TEST(test_keys_match_projection)
{
    load_face();
    const int w = 320, h = 240;
    float *w_ex = calloc((size_t)face.n_expr + 1, sizeof *w_ex);
    int j = fmf_face_find_expr(&face, "jawOpen");
    if (j >= 0)
        w_ex[j] = 0.5f;
    j = fmf_face_find_expr(&face, "mouthSmile_L");
    if (j >= 0)
        w_ex[j] = 0.7f;
    fmr_renderer *r = new_renderer(w, h);
    /* yaw, pitch, roll, distance, focal, min share of landmarks measured */
    static const float poses[][6] = {
        {0, 0, 0, 40, 300, 0.6f},   {25, 0, 0, 40, 300, 0.4f}, {-20, 10, 5, 45, 330, 0.4f},
        {5, -15, -12, 38, 280, 0.5f}, {0, 0, 0, 60, 450, 0.6f},
    };
    double bias[2] = {0, 0};
    int n_all = 0;
    for (size_t i = 0; i < sizeof poses / sizeof poses[0]; i++) {
        fmr_view v;
        make_view(&v, poses[i][4], poses[i][0], poses[i][1], poses[i][2], poses[i][3],
                  i % 2 ? w_ex : NULL);
        double mx, mean;
        int n = measure_keys(r, &v, w, h, 3.5f, &mx, &mean, bias);
        n_all += n;
        ck_assert_msg(n >= (int)(poses[i][5] * (float)face.n_landmarks),
                      "pose %zu: only %d of %d landmarks measured", i, n, face.n_landmarks);
        /* A square of 3.5 px covers pixels whose centroid is within 0.25 px
         * of its centre per axis (0.354 px in all), so more means the
         * frustum disagrees with fm__project (half a pixel off, say). */
        ck_assert_msg(mx < 0.40, "pose %zu: key blob %.3f px from the projection", i, mx);
        ck_assert_msg(mean < 0.25, "pose %zu: mean key error %.3f px", i, mean);
    }
    /* The rasterization error of each blob is zero-mean (uniform in
     * +-0.25 px per axis), so the mean signed error over all blobs measures
     * any systematic offset between GL and fm__project to about 0.01 px. */
    ck_assert_msg(fabs(bias[0] / n_all) < 0.05 && fabs(bias[1] / n_all) < 0.05,
                  "systematic key offset (%.4f, %.4f) px over %d blobs", bias[0] / n_all,
                  bias[1] / n_all, n_all);
    fmr_destroy(r);
    free(w_ex);
    fmf_face_free(&face);
}
END_TEST

/* The rendered face must cover the landmarks: each landmark's pixel in a lit
 * render differs from the background-only image. */
START_TEST(test_face_where_landmarks_are)
{
    load_face();
    const int w = 160, h = 120;
    fmr_renderer *r = new_renderer(w, h);
    fmr_lighting L;
    ck_assert_int_eq(fmr_lighting_preset("office", &L), FM_OK);
    L.noise_sigma = 0;
    fmr_view v;
    make_view(&v, 150, 0, 0, 0, 40, NULL);
    uint8_t *img = malloc((size_t)w * h * 3), *bg = malloc((size_t)w * h * 3);
    ck_assert_int_eq(fmr_render(r, &v, &L, 1, img), FM_OK);
    v.trans[0] = 1000; /* the face far out of view: background only */
    ck_assert_int_eq(fmr_render(r, &v, &L, 1, bg), FM_OK);
    v.trans[0] = 0.7f;
    float *uv = malloc(sizeof(float) * 2 * (size_t)face.n_landmarks);
    ck_assert_int_eq(fmr_project_landmarks(&face, &v, w, h, uv), face.n_landmarks);
    int covered = 0;
    for (int k = 0; k < face.n_landmarks; k++) {
        int x = (int)lroundf(uv[2 * k]), y = (int)lroundf(uv[2 * k + 1]);
        ck_assert(x >= 0 && y >= 0 && x < w && y < h);
        size_t o = ((size_t)y * w + (size_t)x) * 3;
        covered += memcmp(img + o, bg + o, 3) != 0;
    }
    ck_assert_int_ge(covered, face.n_landmarks - 2);
    free(uv);
    free(img);
    free(bg);
    fmr_destroy(r);
    fmf_face_free(&face);
}
END_TEST

/* Depth-test visibility agrees with the key pass: a landmark is visible when
 * its key square shows; turning the head hides landmarks of the far side. */
START_TEST(test_visibility)
{
    load_face();
    const int w = 320, h = 240;
    fmr_renderer *r = new_renderer(w, h);
    int nl = face.n_landmarks;
    uint8_t *vis = malloc((size_t)nl), *img = malloc((size_t)w * h * 3);
    uint8_t *one = calloc((size_t)nl, 1);
    static const float yaws[] = {0, 35, 70};
    int n_vis[3];
    for (int i = 0; i < 3; i++) {
        fmr_view v;
        make_view(&v, 300, yaws[i], 0, 0, 45, NULL);
        int agree = 0;
        n_vis[i] = 0;
        fmr_lighting L;
        fmr_lighting_preset("office", &L);
        ck_assert_int_eq(fmr_render(r, &v, &L, 1, img), FM_OK);
        ck_assert_int_eq(fmr_visibility(r, &v, vis), FM_OK);
        for (int k = 0; k < nl; k++) {
            /* one landmark per pass, so no square hides another */
            memset(one, 0, (size_t)nl);
            one[k] = 1;
            ck_assert_int_eq(fmr_render_keys(r, &v, 2.5f, one, img), FM_OK);
            uint8_t c[3];
            fmr_key_colour(k, c);
            int shown = 0;
            for (size_t p = 0; p < (size_t)w * h && !shown; p++)
                shown = img[3 * p] == c[0] && img[3 * p + 1] == c[1] && img[3 * p + 2] == c[2];
            agree += shown == vis[k];
            n_vis[i] += vis[k];
        }
        ck_assert_msg(agree >= nl - 3, "yaw %g: depth visibility agrees with the key pass for %d of %d",
                      (double)yaws[i], agree, nl);
    }
    ck_assert_int_ge(n_vis[0], nl - 8); /* inner lip and contour points can hide */
    ck_assert_msg(n_vis[2] < n_vis[0] - 5, "visible: %d frontal, %d at yaw 70", n_vis[0], n_vis[2]);
    fmr_view v;
    make_view(&v, 300, 0, 0, 0, 45, NULL);
    v.trans[0] = 500; /* out of the image: nothing visible */
    fmr_lighting L;
    fmr_lighting_preset("office", &L);
    ck_assert_int_eq(fmr_render(r, &v, &L, 1, img), FM_OK);
    ck_assert_int_eq(fmr_visibility(r, &v, vis), FM_OK);
    for (int k = 0; k < nl; k++)
        ck_assert_int_eq(vis[k], 0);
    free(vis);
    free(img);
    free(one);
    fmr_destroy(r);
    fmf_face_free(&face);
}
END_TEST

/* Mean absolute RGB difference of a and b inside the box [x0,x1]x[y0,y1]. */
static double box_diff(const uint8_t *a, const uint8_t *b, int w, int x0, int y0, int x1, int y1)
{
    double d = 0;
    int n = 0;
    for (int y = y0; y <= y1; y++)
        for (int x = x0; x <= x1; x++)
            for (int c = 0; c < 3; c++, n++) {
                size_t o = ((size_t)y * (size_t)w + (size_t)x) * 3 + (size_t)c;
                d += abs((int)a[o] - (int)b[o]);
            }
    return n ? d / n : 0;
}

/* Expressions show where they should: jawOpen changes the mouth (iBUG
 * landmarks 48-67) far more than the brows; browInnerUp the reverse. Cast
 * shadows change the image. */
START_TEST(test_expressions_and_shadows_visible)
{
    load_face();
    ck_assert_int_eq(face.n_landmarks, 68);
    const int w = 320, h = 240;
    size_t n = (size_t)w * h * 3;
    fmr_renderer *r = new_renderer(w, h);
    fmr_lighting L;
    ck_assert_int_eq(fmr_lighting_preset("office", &L), FM_OK);
    L.noise_sigma = 0;
    float *w_ex = calloc((size_t)face.n_expr + 1, sizeof *w_ex);
    fmr_view v;
    make_view(&v, 300, 0, 0, 0, 40, w_ex);
    uint8_t *base = malloc(n), *img = malloc(n);
    ck_assert_int_eq(fmr_render(r, &v, &L, 1, base), FM_OK);
    float uv[2 * 68];
    fmr_project_landmarks(&face, &v, w, h, uv);
    /* boxes around the mouth (48-67) and the brows (17-26) */
    int box[2][4];
    const int ranges[2][2] = {{48, 67}, {17, 26}};
    for (int b = 0; b < 2; b++) {
        float x0 = 1e9f, y0 = 1e9f, x1 = -1e9f, y1 = -1e9f;
        for (int k = ranges[b][0]; k <= ranges[b][1]; k++) {
            x0 = fminf(x0, uv[2 * k]), x1 = fmaxf(x1, uv[2 * k]);
            y0 = fminf(y0, uv[2 * k + 1]), y1 = fmaxf(y1, uv[2 * k + 1]);
        }
        box[b][0] = (int)x0 - 3, box[b][1] = (int)y0 - 4, box[b][2] = (int)x1 + 3, box[b][3] = (int)y1 + 4;
        ck_assert(box[b][0] >= 0 && box[b][1] >= 0 && box[b][2] < w && box[b][3] < h);
    }
    static const char *const shapes[2] = {"jawOpen", "browInnerUp"};
    for (int e = 0; e < 2; e++) {
        int j = fmf_face_find_expr(&face, shapes[e]);
        ck_assert_msg(j >= 0, "the procedural head has no %s", shapes[e]);
        memset(w_ex, 0, (size_t)face.n_expr * sizeof *w_ex);
        w_ex[j] = 1;
        ck_assert_int_eq(fmr_render(r, &v, &L, 1, img), FM_OK);
        double dm = box_diff(base, img, w, box[0][0], box[0][1], box[0][2], box[0][3]);
        double db = box_diff(base, img, w, box[1][0], box[1][1], box[1][2], box[1][3]);
        if (e == 0)
            ck_assert_msg(dm > 10 && dm > 3 * db, "jawOpen: mouth %.2f, brows %.2f", dm, db);
        else
            ck_assert_msg(db > 5 && db > 2 * dm, "browInnerUp: brows %.2f, mouth %.2f", db, dm);
    }
    memset(w_ex, 0, (size_t)face.n_expr * sizeof *w_ex);
    ck_assert_int_eq(fmr_lighting_preset("sun_harsh", &L), FM_OK);
    L.noise_sigma = 0;
    ck_assert_int_eq(fmr_render(r, &v, &L, 1, base), FM_OK);
    L.shadows = 0;
    ck_assert_int_eq(fmr_render(r, &v, &L, 1, img), FM_OK);
    double ds = box_diff(base, img, w, 0, 0, w - 1, h - 1);
    ck_assert_msg(ds > 0.5, "cast shadows change the image by only %.3f", ds);
    /* shadows only darken */
    for (size_t i = 0; i < n; i++)
        ck_assert_int_le(base[i], img[i]);
    free(base);
    free(img);
    free(w_ex);
    fmr_destroy(r);
    fmf_face_free(&face);
}
END_TEST

static double image_mean(const uint8_t *img, size_t n)
{
    double s = 0;
    for (size_t i = 0; i < n; i++)
        s += img[i];
    return s / (double)n;
}

START_TEST(test_lighting_presets_differ)
{
    load_face();
    const int w = 160, h = 120;
    size_t n = (size_t)w * h * 3;
    int np = 0;
    while (fmr_lighting_names[np])
        np++;
    ck_assert_int_eq(np, 7);
    fmr_renderer *r = new_renderer(w, h);
    fmr_view v;
    make_view(&v, 150, 10, 0, 0, 40, NULL);
    uint8_t *img = malloc(n * (size_t)np);
    double mean[8];
    for (int i = 0; i < np; i++) {
        fmr_lighting L;
        ck_assert_int_eq(fmr_lighting_preset(fmr_lighting_names[i], &L), FM_OK);
        ck_assert_str_eq(L.name, fmr_lighting_names[i]);
        ck_assert_int_eq(fmr_render(r, &v, &L, 3, img + n * (size_t)i), FM_OK);
        mean[i] = image_mean(img + n * (size_t)i, n);
    }
    for (int a = 0; a < np; a++)
        for (int b = a + 1; b < np; b++) {
            double d = 0;
            for (size_t i = 0; i < n; i++)
                d += abs((int)img[n * (size_t)a + i] - (int)img[n * (size_t)b + i]);
            d /= (double)n;
            ck_assert_msg(d > 4.0, "%s and %s differ by only %.2f levels per pixel",
                          fmr_lighting_names[a], fmr_lighting_names[b], d);
        }
    /* The paper's three setup environments differ in overall brightness. */
    ck_assert_msg(fabs(mean[0] - mean[1]) > 3 && fabs(mean[0] - mean[2]) > 3 &&
                      fabs(mean[1] - mean[2]) > 3,
                  "office %.1f outdoor %.1f dim %.1f", mean[0], mean[1], mean[2]);
    fmr_lighting L;
    ck_assert_int_eq(fmr_lighting_preset("nope", &L), FM_E_ARG);
    free(img);
    fmr_destroy(r);
    fmf_face_free(&face);
}
END_TEST

START_TEST(test_deterministic)
{
    load_face();
    const int w = 160, h = 120;
    size_t n = (size_t)w * h * 3;
    fmr_renderer *r1 = new_renderer(w, h), *r2 = new_renderer(w, h);
    ck_assert_int_eq(fmr_set_background(r1, FMR_BG_CLUTTERED, 9), FM_OK);
    ck_assert_int_eq(fmr_set_background(r2, FMR_BG_CLUTTERED, 9), FM_OK);
    fmr_lighting L;
    ck_assert_int_eq(fmr_lighting_preset("dim", &L), FM_OK); /* noise and blur */
    fmr_view v;
    make_view(&v, 150, -15, 5, 3, 45, NULL);
    uint8_t *a = malloc(n), *b = malloc(n), *c = malloc(n);
    ck_assert_int_eq(fmr_render(r1, &v, &L, 42, a), FM_OK);
    ck_assert_int_eq(fmr_render(r2, &v, &L, 42, b), FM_OK);
    ck_assert_int_eq(fmr_render(r1, &v, &L, 43, c), FM_OK);
    ck_assert_msg(memcmp(a, b, n) == 0, "same inputs and seed, different bytes");
    ck_assert_msg(memcmp(a, c, n) != 0, "another noise seed gave the same bytes");
    ck_assert_int_eq(fmr_set_background(r2, FMR_BG_CLUTTERED, 10), FM_OK);
    ck_assert_int_eq(fmr_render(r2, &v, &L, 42, b), FM_OK);
    ck_assert_msg(memcmp(a, b, n) != 0, "another background seed gave the same bytes");
    free(a);
    free(b);
    free(c);
    fmr_destroy(r1);
    fmr_destroy(r2);
    fmf_face_free(&face);
}
END_TEST

static double plane_var(const uint8_t *img, size_t n)
{
    double m = image_mean(img, n), s = 0;
    for (size_t i = 0; i < n; i++)
        s += (img[i] - m) * (img[i] - m);
    return s / (double)n;
}

START_TEST(test_backgrounds)
{
    load_face();
    const int w = 160, h = 120;
    size_t n = (size_t)w * h * 3;
    fmr_renderer *r = new_renderer(w, h);
    fmr_lighting L;
    ck_assert_int_eq(fmr_lighting_preset("office", &L), FM_OK);
    L.noise_sigma = 0;
    fmr_view v;
    make_view(&v, 150, 0, 0, 0, 40, NULL);
    v.trans[0] = 1000; /* background only */
    uint8_t *img[3];
    double var[3];
    for (int k = 0; k < 3; k++) {
        img[k] = malloc(n);
        ck_assert_int_eq(fmr_set_background(r, (fmr_background_kind)k, 5), FM_OK);
        ck_assert_int_eq(fmr_render(r, &v, &L, 1, img[k]), FM_OK);
        var[k] = plane_var(img[k], n);
    }
    ck_assert_msg(var[1] > 2 * var[0] && var[2] > 2 * var[0], "variances %.1f %.1f %.1f", var[0],
                  var[1], var[2]);
    ck_assert(memcmp(img[1], img[2], n) != 0);
    ck_assert_int_eq(fmr_background_parse("plain"), FMR_BG_PLAIN);
    ck_assert_int_eq(fmr_background_parse("textured"), FMR_BG_TEXTURED);
    ck_assert_int_eq(fmr_background_parse("cluttered"), FMR_BG_CLUTTERED);
    ck_assert_int_eq(fmr_background_parse("stripes"), -1);
    ck_assert_int_eq(fmr_set_background(r, (fmr_background_kind)7, 1), FM_E_ARG);
    for (int k = 0; k < 3; k++)
        free(img[k]);
    fmr_destroy(r);
    fmf_face_free(&face);
}
END_TEST

/* The software camera needs no GL: gain, white balance, gamma and noise. */
START_TEST(test_camera_effects)
{
    const int w = 200, h = 100;
    size_t n = (size_t)w * h * 3;
    uint8_t *img = malloc(n);
    fmr_lighting L;
    ck_assert_int_eq(fmr_lighting_preset("office", &L), FM_OK);
    L.noise_sigma = 0;
    L.gain = 2.0f;
    L.wb[0] = 1.0f, L.wb[1] = 0.5f, L.wb[2] = 1.0f;
    memset(img, 60, n);
    fmr_camera_effects(img, w, h, &L, 1);
    ck_assert_int_eq(img[0], 120);
    ck_assert_int_eq(img[1], 60);
    ck_assert_int_eq(img[2], 120);
    L.gain = 1, L.wb[1] = 1, L.gamma = 2.0f;
    memset(img, 64, n);
    fmr_camera_effects(img, w, h, &L, 1);
    ck_assert_int_eq(img[0], (int)lround(255 * sqrt(64 / 255.0)));
    L.gamma = 1, L.noise_sigma = 5;
    memset(img, 128, n);
    fmr_camera_effects(img, w, h, &L, 1);
    double m = image_mean(img, n), sd = sqrt(plane_var(img, n));
    ck_assert_msg(fabs(m - 128) < 0.3, "noise mean %.3f", m);
    ck_assert_msg(fabs(sd - 5) < 0.3, "noise sigma %.3f, want 5", sd);
    free(img);
    fmr_rng g1, g2;
    fmr_rng_seed(&g1, 5);
    fmr_rng_seed(&g2, 5);
    double s = 0, s2 = 0;
    for (int i = 0; i < 20000; i++) {
        double a = fmr_rng_normal(&g1);
        ck_assert(a == fmr_rng_normal(&g2));
        s += a, s2 += a * a;
    }
    ck_assert(fabs(s / 20000) < 0.03 && fabs(s2 / 20000 - 1) < 0.05);
}
END_TEST

START_TEST(test_bad_arguments)
{
    char err[256];
    fmr_renderer *r = (fmr_renderer *)&err;
    fmf_face empty;
    fmf_face_init(&empty);
    ck_assert_int_eq(fmr_create(&r, &empty, 64, 64, err, sizeof err), FM_E_UNSUPPORTED);
    ck_assert_ptr_null(r);
    ck_assert(strstr(err, "mesh") != NULL);
    load_face();
    ck_assert_int_eq(fmr_create(&r, &face, 0, 64, err, sizeof err), FM_E_ARG);
    ck_assert_int_eq(fmr_create(&r, &face, 64, 5000, err, sizeof err), FM_E_ARG);
    /* A triangle index out of range is caught, not rendered. */
    int32_t saved = face.tris[5];
    face.tris[5] = face.n_verts;
    ck_assert_int_eq(fmr_create(&r, &face, 64, 64, err, sizeof err), FM_E_UNSUPPORTED);
    face.tris[5] = saved;
    ck_assert_int_eq(fmr_create(&r, &face, 64, 48, err, sizeof err), FM_OK);
    fmr_view v;
    make_view(&v, 60, 0, 0, 0, 40, NULL);
    fmr_lighting L;
    fmr_lighting_preset("office", &L);
    uint8_t img[64 * 48 * 3];
    v.focal = 0;
    ck_assert_int_eq(fmr_render(r, &v, &L, 1, img), FM_E_ARG);
    v.focal = NAN;
    ck_assert_int_eq(fmr_render_keys(r, &v, 3.5f, NULL, img), FM_E_ARG);
    v.focal = 60;
    ck_assert_int_eq(fmr_render_keys(r, &v, 0, NULL, img), FM_E_ARG);
    /* Behind the camera: projections are NaN, nothing is painted. */
    v.trans[2] = 40;
    float uv[2 * FM_MAX_LANDMARKS];
    ck_assert_int_le(face.n_landmarks, FM_MAX_LANDMARKS);
    ck_assert_int_eq(fmr_project_landmarks(&face, &v, 64, 48, uv), 0);
    ck_assert(isnan(uv[0]) && isnan(uv[1]));
    ck_assert_int_eq(fmr_render_keys(r, &v, 3.5f, NULL, img), FM_OK);
    for (size_t i = 0; i < sizeof img; i++)
        ck_assert_int_eq(img[i], 0);
    fmr_destroy(r);
    fmr_destroy(NULL);
    fmf_face_free(&face);
}
END_TEST

static Suite *render_suite(void)
{
    Suite *s = suite_create("render");
    TCase *tc = tcase_create("render");
    tcase_set_timeout(tc, 120);
    tcase_add_test(tc, test_keys_match_projection);
    tcase_add_test(tc, test_face_where_landmarks_are);
    tcase_add_test(tc, test_visibility);
    tcase_add_test(tc, test_expressions_and_shadows_visible);
    tcase_add_test(tc, test_lighting_presets_differ);
    tcase_add_test(tc, test_deterministic);
    tcase_add_test(tc, test_backgrounds);
    tcase_add_test(tc, test_camera_effects);
    tcase_add_test(tc, test_bad_arguments);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(render_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed == 0 ? EXIT_SUCCESS : EXIT_FAILURE;
}
