/* Check suite: the relighting augmentation (src/trainer/relight.c) and how
 * the trainer uses the relit copies (augment.c).
 *   - a tessellated sphere in front of the camera, its image rendered here
 *     analytically (ray-sphere intersection, Lambertian under a light from the
 *     camera); relit under a side light, the face pixels must match the
 *     analytic rendering under that light up to the overall gain, the
 *     background must be the original times bg_gain;
 *   - determinism: the same copies whatever the thread count;
 *   - bad input gives FM_E_ARG;
 *   - the train set: no relit copies = every sample on its own image; with
 *     copies, about relight_share of the samples on a copy of their own shot.
 */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "trainer/relight.h"
#include "trainer/train.h"

#define W 160
#define H 120
#define FOCAL 150.0f
#define RAD 4.0f  /* sphere radius, cm */
#define DIST 20.0f /* sphere centre at (0, 0, -DIST) */
#define NLAT 48
#define NLON 96

typedef struct sphere {
    int nv, nt;
    float *v;    /* model coordinates, centred at the origin */
    int32_t *t;
} sphere;

static void sphere_make(sphere *s)
{
    s->nv = (NLAT + 1) * NLON;
    s->nt = 2 * NLAT * NLON;
    s->v = malloc((size_t)s->nv * 3 * sizeof *s->v);
    s->t = malloc((size_t)s->nt * 3 * sizeof *s->t);
    ck_assert(s->v && s->t);
    for (int i = 0; i <= NLAT; i++)
        for (int j = 0; j < NLON; j++) {
            float th = 3.14159265f * (float)i / NLAT, ph = 2 * 3.14159265f * (float)j / NLON;
            float *p = s->v + 3 * (i * NLON + j);
            p[0] = RAD * sinf(th) * cosf(ph);
            p[1] = RAD * cosf(th);
            p[2] = RAD * sinf(th) * sinf(ph);
        }
    int k = 0;
    for (int i = 0; i < NLAT; i++)
        for (int j = 0; j < NLON; j++) {
            int a = i * NLON + j, b = i * NLON + (j + 1) % NLON, c = a + NLON, d = b + NLON;
            /* counter-clockwise seen from outside */
            int32_t t1[3] = {a, b, c}, t2[3] = {b, d, c};
            memcpy(s->t + 3 * k++, t1, sizeof t1);
            memcpy(s->t + 3 * k++, t2, sizeof t2);
        }
}

static void sphere_free(sphere *s)
{
    free(s->v);
    free(s->t);
}

/* The analytic image: albedo * (amb + (1 - amb) max(0, n . d)) on the sphere,
 * a horizontal ramp behind it; mask[o] = 1 on the sphere, 2 within 3 px of its
 * outline (left out of the comparisons), 0 off it. hair: the sphere's top
 * (n_y > HAIR_NY) has a third of the albedo, mask 3 (a dark cap, as hair is
 * on a head). */
#define HAIR_NY 0.45f
static void render(const float d[3], float amb, float albedo, int hair, uint8_t *img, uint8_t *mask)
{
    const float cx = 0.5f * (W - 1), cy = 0.5f * (H - 1);
    const float r_px = FOCAL * RAD / sqrtf(DIST * DIST - RAD * RAD);
    for (int y = 0; y < H; y++)
        for (int x = 0; x < W; x++) {
            const int o = y * W + x;
            float dir[3] = {((float)x - cx) / FOCAL, -((float)y - cy) / FOCAL, -1};
            float n2 = dir[0] * dir[0] + dir[1] * dir[1] + 1;
            /* |t dir - C|^2 = RAD^2, C = (0, 0, -DIST) */
            float b = DIST, disc = b * b - n2 * (DIST * DIST - RAD * RAD);
            float rr = sqrtf((x - cx) * (x - cx) + (y - cy) * (y - cy));
            if (disc > 0) {
                float t = (b - sqrtf(disc)) / n2;
                float n[3] = {t * dir[0] / RAD, t * dir[1] / RAD, (t * dir[2] + DIST) / RAD};
                float lam = n[0] * d[0] + n[1] * d[1] + n[2] * d[2];
                const int cap = hair && n[1] > HAIR_NY;
                float v = (cap ? albedo / 3 : albedo) * (amb + (1 - amb) * (lam > 0 ? lam : 0));
                img[o] = (uint8_t)lroundf(v > 255 ? 255 : v);
                mask[o] = fabsf(rr - r_px) < 3 ? 2 : cap ? 3 : 1;
            } else {
                img[o] = (uint8_t)(40 + x / 2);
                mask[o] = fabsf(rr - r_px) < 3 ? 2 : 0;
            }
        }
}

static void pose(float *x)
{
    x[0] = 1;
    x[1] = x[2] = x[3] = 0;
    x[4] = 0;
    x[5] = 0;
    x[6] = -DIST;
}

START_TEST(test_relight_sphere)
{
    sphere s;
    sphere_make(&s);
    const fmt_relight_mesh mesh = {s.nv, s.nt, 0, s.v, NULL, s.t, 0, NULL, NULL};
    static uint8_t src[W * H], want[W * H], got[W * H], mask[W * H], m2[W * H];
    const float front[3] = {0, 0, 1}, side[3] = {1, 0, 0};
    render(front, 0.1f, 220, 0, src, mask);
    render(side, 0.2f, 220, 0, want, m2);
    float x[7];
    pose(x);
    fmt_light L = {{1, 0, 0}, 0.2f, 1.0f, 0.5f, 1.0f, 0.0f, 1, 0};
    fm_image im = {src, W, H, W, 1};
    int face_px = 0;
    ck_assert_int_eq(fmt_relight_image(&mesh, &im, x, FOCAL, &L, 1, got, &face_px), FM_OK);
    /* the mesh covers the sphere's disc */
    int disc = 0;
    for (int o = 0; o < W * H; o++)
        disc += mask[o] == 1;
    ck_assert_int_gt(face_px, disc * 9 / 10);
    /* the relit sphere is the side-lit one up to the gain: the best scale,
     * then the mean relative error */
    double sw = 0, sg = 0;
    for (int o = 0; o < W * H; o++)
        if (mask[o] == 1) {
            sw += want[o];
            sg += got[o];
        }
    ck_assert(sg > 0);
    const double k = sw / sg;
    double err = 0, err_flat = 0, mean_w = sw / disc;
    double sum_left = 0, sum_right = 0;
    int n_left = 0, n_right = 0;
    for (int o = 0; o < W * H; o++) {
        if (mask[o] == 1) {
            err += fabs(k * got[o] - want[o]);
            err_flat += fabs(mean_w - want[o]);
            /* the light is on the image right: the left half is the ambient */
            if (o % W < W / 2 - 15) {
                sum_left += got[o];
                n_left++;
            }
            if (o % W > W / 2 + 15) {
                sum_right += got[o];
                n_right++;
            }
        } else if (mask[o] == 0) {
            ck_assert_int_le(abs((int)got[o] - (int)lroundf(0.5f * src[o])), 1);
        }
    }
    err /= disc;
    err_flat /= disc;
    fprintf(stderr, "relight sphere: %d face px, mean |error| %.2f gray levels (%.2f for a flat guess), gain %.3f\n",
            face_px, err, err_flat, k);
    ck_assert_msg(err < 0.25 * err_flat, "relit error %.2f vs %.2f for a flat image", err, err_flat);
    ck_assert_msg(err < 10.0, "relit error %.2f gray levels", err);
    ck_assert(n_left > 0 && n_right > 0);
    ck_assert_msg(sum_left / n_left < 0.6 * sum_right / n_right, "left %.1f, right %.1f",
                  sum_left / n_left, sum_right / n_right);
    /* gain 1 keeps the face's mean brightness, but for what clips at 255 */
    double so = 0;
    for (int o = 0; o < W * H; o++)
        if (mask[o] == 1)
            so += src[o];
    ck_assert_msg(fabs(sg - so) < 0.25 * so, "face mean %.1f, original %.1f", sg / disc, so / disc);
    sphere_free(&s);
}
END_TEST

/* Mean |k got - want| over the mask-1 pixels, k the best gain. */
static double gain_matched_error(const uint8_t *got, const uint8_t *want, const uint8_t *mask)
{
    double sw = 0, sg = 0, err = 0;
    int n = 0;
    for (int o = 0; o < W * H; o++)
        if (mask[o] == 1) {
            sw += want[o];
            sg += got[o];
            n++;
        }
    ck_assert(sg > 0 && n > 0);
    for (int o = 0; o < W * H; o++)
        if (mask[o] == 1)
            err += fabs(sw / sg * got[o] - want[o]);
    return err / n;
}

/* The ratio got / src over the pixels lo..hi px outside the sphere's
 * outline on its left (side_sign -1) or right (+1). */
static void band_ratio(const uint8_t *src, const uint8_t *got, int side_sign, float lo, float hi, double *ratio)
{
    const float cx = 0.5f * (W - 1), cy = 0.5f * (H - 1);
    const float r_px = FOCAL * RAD / sqrtf(DIST * DIST - RAD * RAD);
    double sg = 0, ss = 0;
    for (int y = 0; y < H; y++)
        for (int x = 0; x < W; x++) {
            const float dx = (float)x - cx, dy = (float)y - cy, rr = sqrtf(dx * dx + dy * dy);
            if (rr < r_px + lo || rr > r_px + hi || (float)side_sign * dx < 0.8f * rr)
                continue;
            sg += got[y * W + x];
            ss += src[y * W + x];
        }
    ck_assert(ss > 0);
    *ratio = sg / ss;
}

/* The falloff (fmt_light.falloff): under a light from the image right the
 * background far right of the sphere brightens against the far left, by at
 * least 2 x and at most exp(falloff x their distance / the disc's width),
 * and a light on the camera axis has none. */
START_TEST(test_relight_falloff)
{
    sphere s;
    sphere_make(&s);
    static uint8_t src[W * H], mask[W * H], a[W * H], b[W * H];
    const float front[3] = {0, 0, 1};
    render(front, 0.3f, 200, 0, src, mask);
    float x[7];
    pose(x);
    const fm_image im = {src, W, H, W, 1};
    const fmt_relight_mesh mesh = {s.nv, s.nt, 0, s.v, NULL, s.t, 0, NULL, NULL};
    fmt_light side = {{1, 0, 0}, 0.2f, 1.0f, 0.8f, 1.0f, 0.0f, 0, 0};
    fmt_light axis = {{0, 0, 1}, 0.2f, 1.0f, 0.8f, 1.0f, 0.0f, 0, 1.5f};
    double left, right;
    ck_assert_int_eq(fmt_relight_image(&mesh, &im, x, FOCAL, &side, 7, a, NULL), FM_OK);
    band_ratio(src, a, -1, 40, 60, &left);
    band_ratio(src, a, 1, 40, 60, &right);
    ck_assert_msg(fabs(right / left - 1) < 0.03, "no falloff: left %.3f right %.3f", left, right);
    side.falloff = 1.5f;
    ck_assert_int_eq(fmt_relight_image(&mesh, &im, x, FOCAL, &side, 7, b, NULL), FM_OK);
    band_ratio(src, b, -1, 40, 60, &left);
    band_ratio(src, b, 1, 40, 60, &right);
    ck_assert_msg(right / left > 2.0, "falloff 1.5: the right %.3f, the left %.3f", right, left);
    /* the bands' centres are about 2 (r + 50) px apart, the disc 2 r + 1 wide */
    const float r_px = FOCAL * RAD / sqrtf(DIST * DIST - RAD * RAD);
    const double bound = exp(1.5 * (2.0 * (r_px + 60)) / (2.0 * r_px + 1.0));
    ck_assert_msg(right / left < bound, "right / left %.3f over the bound %.3f", right / left, bound);
    /* a light on the camera axis falls off nowhere across the image */
    ck_assert_int_eq(fmt_relight_image(&mesh, &im, x, FOCAL, &axis, 7, b, NULL), FM_OK);
    band_ratio(src, b, -1, 40, 60, &left);
    band_ratio(src, b, 1, 40, 60, &right);
    ck_assert_msg(fabs(right / left - 1) < 0.03, "light on the axis: left %.3f right %.3f", left, right);
    sphere_free(&s);
}
END_TEST

START_TEST(test_relight_landmark_hull)
{
    /* A sphere with a dark cap (hair): fitted over the whole mesh, the
     * original shading takes the cap's albedo for light from below; fitted
     * inside the landmarks (a ring of points below the cap) it does not, and
     * the relit skin matches the side-lit rendering better. */
    sphere s;
    sphere_make(&s);
    enum { NL = 12 };
    float lm[NL * 3];
    for (int k = 0; k < NL; k++) {
        const float a = 2 * 3.14159265f * (float)k / NL;
        float n[3] = {0.55f * cosf(a), 0.5f * sinf(a) - 0.15f, 0};
        n[2] = sqrtf(1 - n[0] * n[0] - n[1] * n[1]);
        for (int c = 0; c < 3; c++)
            lm[3 * k + c] = RAD * n[c];
    }
    const fmt_relight_mesh whole = {s.nv, s.nt, 0, s.v, NULL, s.t, 0, NULL, NULL};
    const fmt_relight_mesh inner = {s.nv, s.nt, 0, s.v, NULL, s.t, NL, lm, NULL};
    static uint8_t src[W * H], want[W * H], got[W * H], mask[W * H], m2[W * H];
    const float front[3] = {0, 0.6f, 0.8f}, side[3] = {1, 0, 0};
    render(front, 0.15f, 220, 1, src, mask);
    render(side, 0.2f, 220, 1, want, m2);
    float x[7];
    pose(x);
    fmt_light L = {{1, 0, 0}, 0.2f, 1.0f, 1.0f, 1.0f, 0.0f, 1, 0};
    fm_image im = {src, W, H, W, 1};
    ck_assert_int_eq(fmt_relight_image(&whole, &im, x, FOCAL, &L, 1, got, NULL), FM_OK);
    const double e_whole = gain_matched_error(got, want, mask);
    ck_assert_int_eq(fmt_relight_image(&inner, &im, x, FOCAL, &L, 1, got, NULL), FM_OK);
    const double e_inner = gain_matched_error(got, want, mask);
    fprintf(stderr, "relight hull: mean |error| on the skin %.2f gray levels inside the landmarks, %.2f over the "
                    "whole mesh\n", e_inner, e_whole);
    ck_assert_msg(e_inner < 0.7 * e_whole, "inside the landmarks %.2f, whole mesh %.2f", e_inner, e_whole);
    /* landmarks behind the camera or too few of them: the whole mesh */
    const fmt_relight_mesh two = {s.nv, s.nt, 0, s.v, NULL, s.t, 2, lm, NULL};
    uint8_t *a = malloc((size_t)W * H);
    ck_assert_ptr_nonnull(a);
    ck_assert_int_eq(fmt_relight_image(&two, &im, x, FOCAL, &L, 1, a, NULL), FM_OK);
    ck_assert_int_eq(fmt_relight_image(&whole, &im, x, FOCAL, &L, 1, got, NULL), FM_OK);
    ck_assert(memcmp(a, got, (size_t)W * H) == 0);
    /* landmarks without their expression deltas are refused */
    const fmt_relight_mesh bad = {s.nv, s.nt, 1, s.v, s.v, s.t, NL, lm, NULL};
    ck_assert_int_eq(fmt_relight_image(&bad, &im, x, FOCAL, &L, 1, a, NULL), FM_E_ARG);
    free(a);
    sphere_free(&s);
}
END_TEST

/* One mesh of two copies of s: the first moved by big, the second scaled by
 * k and moved by small (model coordinates); *v and *t are malloc'd. */
static void two_spheres(const sphere *s, const float big[3], const float small[3], float k, float **v,
                        int32_t **t)
{
    const int nv = s->nv, nt = s->nt;
    *v = malloc((size_t)2 * nv * 3 * sizeof **v);
    *t = malloc((size_t)2 * nt * 3 * sizeof **t);
    ck_assert(*v && *t);
    for (int i = 0; i < nv; i++)
        for (int a = 0; a < 3; a++) {
            (*v)[3 * i + a] = s->v[3 * i + a] + big[a];
            (*v)[3 * (nv + i) + a] = k * s->v[3 * i + a] + small[a];
        }
    for (int i = 0; i < 3 * nt; i++) {
        (*t)[i] = s->t[i];
        (*t)[3 * nt + i] = s->t[i] + nv;
    }
}

START_TEST(test_relight_shadow)
{
    /* two spheres: the front one (nearer the camera, to the image right)
     * shades the one behind it from a light on the right */
    sphere s;
    sphere_make(&s);
    float *v;
    int32_t *t;
    const float big[3] = {-5, 0, 0}, small[3] = {2, 0, 1};
    two_spheres(&s, big, small, 0.5f, &v, &t);
    const fmt_relight_mesh mesh = {2 * s.nv, 2 * s.nt, 0, v, NULL, t, 0, NULL, NULL};
    static uint8_t src[W * H], a[W * H], b[W * H];
    memset(src, 150, sizeof src);
    float x[7];
    pose(x);
    fm_image im = {src, W, H, W, 1};
    fmt_light L = {{1, 0, 0}, 0.1f, 1.0f, 1.0f, 1.0f, 0.0f, 1, 0};
    ck_assert_int_eq(fmt_relight_image(&mesh, &im, x, FOCAL, &L, 1, a, NULL), FM_OK);
    L.shadows = 0;
    ck_assert_int_eq(fmt_relight_image(&mesh, &im, x, FOCAL, &L, 1, b, NULL), FM_OK);
    /* the big sphere's right side (towards the small one, facing the light)
     * is darker with shadows on, the small sphere is not */
    const float cx = 0.5f * (W - 1), cy = 0.5f * (H - 1);
    int u_big = (int)lroundf(cx + FOCAL * (-5 + 0.9f * RAD) / DIST), v0 = (int)lroundf(cy);
    int u_small = (int)lroundf(cx + FOCAL * (2 + 0.4f * RAD) / (DIST - 1));
    fprintf(stderr, "relight shadow: big sphere right %d (no shadows %d), small sphere %d (%d)\n",
            a[v0 * W + u_big], b[v0 * W + u_big], a[v0 * W + u_small], b[v0 * W + u_small]);
    ck_assert_int_lt(a[v0 * W + u_big] + 20, b[v0 * W + u_big]);
    ck_assert_int_le(abs(a[v0 * W + u_small] - b[v0 * W + u_small]), 25);
    free(v);
    free(t);
    sphere_free(&s);
}
END_TEST

/* The first t > 1e-4 where the ray o + t u meets the sphere (c, r), or -1. */
static float ray_sphere(const float o[3], const float u[3], const float c[3], float r)
{
    float oc[3] = {o[0] - c[0], o[1] - c[1], o[2] - c[2]};
    float b = oc[0] * u[0] + oc[1] * u[1] + oc[2] * u[2], uu = u[0] * u[0] + u[1] * u[1] + u[2] * u[2];
    float cc = oc[0] * oc[0] + oc[1] * oc[1] + oc[2] * oc[2] - r * r, disc = b * b - uu * cc;
    if (disc < 0)
        return -1;
    float t = (-b - sqrtf(disc)) / uu;
    if (t <= 1e-4f)
        t = (-b + sqrtf(disc)) / uu;
    return t > 1e-4f ? t : -1;
}

/* The sphere and a small one above and in front of it (PAIR_C, PAIR_R),
 * ray-traced under the light d with cast shadows: 200 (amb + (1 - amb)
 * max(0, n . d) vis); shadow[o] = 1 where the big sphere is in the small
 * one's shadow, 2 on the spheres' other pixels (0 within 3 px of an outline,
 * where the mesh and the spheres may differ), 0 off them. */
static const float PAIR_C[2][3] = {{0, 0, -DIST}, {0, 3.5f, -DIST + 5.5f}}, PAIR_R[2] = {RAD, 0.25f * RAD};
static void render_pair(const float d[3], float amb, uint8_t *img, uint8_t *shadow)
{
    const float(*C)[3] = PAIR_C, *R = PAIR_R;
    const float cx = 0.5f * (W - 1), cy = 0.5f * (H - 1), o0[3] = {0, 0, 0};
    for (int y = 0; y < H; y++)
        for (int x = 0; x < W; x++) {
            const int o = y * W + x;
            const float u[3] = {((float)x - cx) / FOCAL, -((float)y - cy) / FOCAL, -1};
            float t0 = ray_sphere(o0, u, C[0], R[0]), t1 = ray_sphere(o0, u, C[1], R[1]);
            int k = t1 > 0 && (t0 < 0 || t1 < t0) ? 1 : t0 > 0 ? 0 : -1;
            img[o] = 30;
            shadow[o] = 0;
            if (k < 0)
                continue;
            const float t = k ? t1 : t0, p[3] = {t * u[0], t * u[1], t * u[2]};
            const float n[3] = {(p[0] - C[k][0]) / R[k], (p[1] - C[k][1]) / R[k], (p[2] - C[k][2]) / R[k]};
            float lam = n[0] * d[0] + n[1] * d[1] + n[2] * d[2];
            const int shaded = lam > 0 && ray_sphere(p, d, C[1 - k], R[1 - k]) > 0;
            lam = lam > 0 && !shaded ? lam : 0;
            img[o] = (uint8_t)lroundf(200 * (amb + (1 - amb) * lam));
            int edge = 0;
            for (int q = 0; q < 2; q++) {
                /* the outline: the rays 3 px either side of this one meet sphere q or not */
                int in = 0;
                for (int e = -1; e <= 1; e += 2) {
                    const float ux[3] = {u[0] + 3.0f * e / FOCAL, u[1], u[2]}, uy[3] = {u[0], u[1] + 3.0f * e / FOCAL, u[2]};
                    in += (ray_sphere(o0, ux, C[q], R[q]) > 0) + (ray_sphere(o0, uy, C[q], R[q]) > 0);
                }
                edge |= in > 0 && in < 4;
            }
            shadow[o] = edge ? 0 : shaded && k == 0 ? 1 : 2;
        }
}

START_TEST(test_relight_source_shadow)
{
    /* The shot lit from above and in front, the small sphere casting its
     * shadow on the big one's face; relit from the camera, where nothing
     * visible shades the big sphere, the shadowed patch must come out as
     * bright as the analytic rendering says (the shot's shadow is not kept),
     * up to the gain. */
    sphere s;
    sphere_make(&s);
    float *v;
    int32_t *t;
    /* model coordinates: pose() moves them by -DIST in z */
    const float big[3] = {PAIR_C[0][0], PAIR_C[0][1], PAIR_C[0][2] + DIST};
    const float small[3] = {PAIR_C[1][0], PAIR_C[1][1], PAIR_C[1][2] + DIST};
    two_spheres(&s, big, small, PAIR_R[1] / RAD, &v, &t);
    const fmt_relight_mesh mesh = {2 * s.nv, 2 * s.nt, 0, v, NULL, t, 0, NULL, NULL};
    static uint8_t src[W * H], want[W * H], got[W * H], sh_src[W * H], sh_new[W * H];
    const float d_src[3] = {0.0f, 0.6f, 0.8f}, d_new[3] = {0, 0, 1};
    render_pair(d_src, 0.2f, src, sh_src);
    render_pair(d_new, 0.2f, want, sh_new);
    float x[7];
    pose(x);
    fm_image im = {src, W, H, W, 1};
    fmt_light L = {{0, 0, 1}, 0.2f, 1.0f, 1.0f, 1.0f, 0.0f, 1, 0};
    ck_assert_int_eq(fmt_relight_image(&mesh, &im, x, FOCAL, &L, 1, got, NULL), FM_OK);
    /* the gain from the pixels lit in both, then got / want in the patch the
     * shot has in shadow: 0.20 when the estimate ignores the shot's shadows
     * (measured), 0.64 with them (not 1: the fit's constant c0, which is all
     * that lights the patch, is above the true ambient) */
    double sw = 0, sg = 0, rs = 0;
    int n_lit = 0, n_sh = 0;
    for (int o = 0; o < W * H; o++) {
        if (sh_src[o] == 2 && sh_new[o] == 2) {
            sw += want[o];
            sg += got[o];
            n_lit++;
        }
    }
    ck_assert(n_lit > 500 && sg > 0);
    const double k = sw / sg;
    for (int o = 0; o < W * H; o++)
        if (sh_src[o] == 1 && sh_new[o] == 2 && want[o] > 0) {
            rs += k * got[o] / want[o];
            n_sh++;
        }
    ck_assert_int_gt(n_sh, 50);
    rs /= n_sh;
    fprintf(stderr, "relight source shadow: %d px in the shot's shadow, relit / true %.3f there\n", n_sh, rs);
    ck_assert_msg(rs > 0.5 && rs < 1.3, "relit / true in the shot's shadow %.3f", rs);
    free(v);
    free(t);
    sphere_free(&s);
}
END_TEST

START_TEST(test_relight_threads_and_args)
{
    sphere s;
    sphere_make(&s);
    const fmt_relight_mesh mesh = {s.nv, s.nt, 0, s.v, NULL, s.t, 0, NULL, NULL};
    static uint8_t p0[W * H], p1[W * H], mask[W * H];
    const float front[3] = {0, 0, 1};
    render(front, 0.3f, 200, 0, p0, mask);
    render(front, 0.5f, 180, 0, p1, mask);
    fm_image im[2] = {{p0, W, H, W, 1}, {p1, W, H, W, 1}};
    float x[14];
    pose(x);
    pose(x + 7);
    x[7 + 4] = 1.5f;
    uint8_t *o1 = NULL, *o2 = NULL;
    ck_assert_int_eq(fmt_relight_shots(&mesh, 2, im, x, FOCAL, 3, 5, 1, &o1), FM_OK);
    ck_assert_int_eq(fmt_relight_shots(&mesh, 2, im, x, FOCAL, 3, 5, 2, &o2), FM_OK);
    ck_assert(memcmp(o1, o2, (size_t)6 * W * H) == 0);
    /* the copies differ from each other (random lights) */
    ck_assert(memcmp(o1, o1 + (size_t)2 * W * H, (size_t)W * H) != 0);
    free(o2);
    ck_assert_int_eq(fmt_relight_shots(&mesh, 2, im, x, FOCAL, 3, 6, 2, &o2), FM_OK);
    ck_assert(memcmp(o1, o2, (size_t)6 * W * H) != 0); /* another seed, other lights */
    free(o1);
    free(o2);
    /* bad input */
    uint8_t *o3 = (uint8_t *)1;
    ck_assert_int_eq(fmt_relight_shots(&mesh, 0, im, x, FOCAL, 3, 5, 1, &o3), FM_E_ARG);
    ck_assert_ptr_null(o3);
    ck_assert_int_eq(fmt_relight_shots(&mesh, 2, im, x, FOCAL, 0, 5, 1, &o3), FM_E_ARG);
    fm_image bad[2] = {{p0, W, H, W, 1}, {p1, W - 1, H, W, 1}};
    ck_assert_int_eq(fmt_relight_shots(&mesh, 2, bad, x, FOCAL, 1, 5, 1, &o3), FM_E_ARG);
    ck_assert_int_eq(fmt_relight_shots(NULL, 2, im, x, FOCAL, 1, 5, 1, &o3), FM_E_ARG);
    fmt_light L;
    fmt_light_random(1, 2, &L);
    uint8_t out[W * H];
    ck_assert_int_eq(fmt_relight_image(&mesh, &im[0], x, -1.0f, &L, 1, out, NULL), FM_E_ARG);
    s.t[5] = s.nv; /* a triangle index out of range */
    ck_assert_int_eq(fmt_relight_image(&mesh, &im[0], x, FOCAL, &L, 1, out, NULL), FM_E_ARG);
    /* random lights are unit directions within the documented ranges */
    for (int i = 0; i < 200; i++) {
        fmt_light_random(3, (uint64_t)i, &L);
        float n = L.dir[0] * L.dir[0] + L.dir[1] * L.dir[1] + L.dir[2] * L.dir[2];
        ck_assert(fabsf(n - 1) < 1e-4f);
        ck_assert(L.ambient >= 0.05f && L.ambient <= 0.5f);
        ck_assert(L.face_gain > 0.3f && L.face_gain < 1.6f && L.gamma > 0.7f && L.gamma < 1.3f);
    }
    sphere_free(&s);
}
END_TEST

static float angle_deg(const float a[3], const float b[3])
{
    float d = (a[0] * b[0] + a[1] * b[1] + a[2] * b[2]) /
              sqrtf((a[0] * a[0] + a[1] * a[1] + a[2] * a[2]) * (b[0] * b[0] + b[1] * b[1] + b[2] * b[2]));
    return acosf(d > 1 ? 1 : (d < -1 ? -1 : d)) * (180.0f / 3.14159265f);
}

/* The light read back from a shot (fmtrain --room-video): the sphere rendered
 * under a hard side light, a light from above-left and a soft near-frontal
 * one, each read to within 4 degrees and 0.04 of its ambient share. Then
 * the lights near a light stay in its cap and ambient range,
 * n_near_copies 0 is fmt_relight_shots byte for byte, and bad counts are
 * refused. */
START_TEST(test_relight_estimate)
{
    sphere s;
    sphere_make(&s);
    const fmt_relight_mesh mesh = {s.nv, s.nt, 0, s.v, NULL, s.t, 0, NULL, NULL};
    static uint8_t img[W * H], mask[W * H];
    const float dirs[3][3] = {{-0.95f, 0.15f, 0.25f}, {-0.45f, 0.85f, 0.3f}, {0.3f, 0.2f, 0.93f}};
    const float amb[3] = {0.1f, 0.08f, 0.3f};
    float x[7];
    pose(x);
    fm_image im = {img, W, H, W, 1};
    for (int k = 0; k < 3; k++) {
        render(dirs[k], amb[k], 220, 0, img, mask);
        fmt_light L;
        ck_assert_int_eq(fmt_relight_estimate(&mesh, &im, x, FOCAL, &L), FM_OK);
        const float err = angle_deg(L.dir, dirs[k]);
        fprintf(stderr, "relight estimate: light %d read %.1f deg off, ambient %.3f (true %.2f)\n", k,
                (double)err, (double)L.ambient, (double)amb[k]);
        ck_assert_msg(err < 4.0f, "light %d: %.1f deg off", k, (double)err);
        ck_assert_msg(fabsf(L.ambient - amb[k]) < 0.04f, "light %d: ambient %.3f, true %.2f", k,
                      (double)L.ambient, (double)amb[k]);
    }
    ck_assert_int_eq(fmt_relight_estimate(&mesh, &im, x, FOCAL, NULL), FM_E_ARG);
    ck_assert_int_eq(fmt_relight_estimate(&mesh, &im, x, -1.0f, &(fmt_light){{0, 0, 1}, 0, 1, 1, 1, 0, 1, 0}),
                     FM_E_ARG);
    /* near lights */
    const fmt_light centre = {{-0.95f, 0.15f, 0.25f}, 0.1f, 1, 1, 1, 0, 1, 0};
    float max_err = 0, sum_err = 0;
    for (int i = 0; i < 500; i++) {
        fmt_light L;
        fmt_light_near(7, (uint64_t)i, &centre, &L);
        const float e = angle_deg(L.dir, centre.dir);
        max_err = e > max_err ? e : max_err;
        sum_err += e;
        ck_assert(fabsf(L.dir[0] * L.dir[0] + L.dir[1] * L.dir[1] + L.dir[2] * L.dir[2] - 1) < 1e-4f);
        ck_assert(L.ambient >= 0.1f * FMT_NEAR_AMBIENT_LO - 1e-6f && L.ambient <= 0.1f * FMT_NEAR_AMBIENT_HI + 1e-6f);
    }
    ck_assert_msg(max_err <= FMT_NEAR_CAP_DEG + 0.1f, "a near light %.1f deg off", (double)max_err);
    ck_assert_msg(sum_err / 500 > 0.4f * FMT_NEAR_CAP_DEG, "near lights %.1f deg off on average",
                  (double)(sum_err / 500));
    /* the copies */
    static uint8_t p1[W * H];
    render(dirs[2], 0.3f, 200, 0, p1, mask);
    fm_image shots[2] = {{img, W, H, W, 1}, {p1, W, H, W, 1}};
    float x2[14];
    pose(x2);
    pose(x2 + 7);
    uint8_t *o1 = NULL, *o2 = NULL, *o3 = NULL;
    ck_assert_int_eq(fmt_relight_shots(&mesh, 2, shots, x2, FOCAL, 3, 5, 1, &o1), FM_OK);
    ck_assert_int_eq(fmt_relight_shots_near(&mesh, 2, shots, x2, FOCAL, 3, NULL, 0, 0, 0.0f, 5, 2, &o2), FM_OK);
    ck_assert(memcmp(o1, o2, (size_t)6 * W * H) == 0);
    free(o2);
    ck_assert_int_eq(fmt_relight_shots_near(&mesh, 2, shots, x2, FOCAL, 3, &centre, 1, 1, 0.0f, 5, 2, &o2), FM_OK);
    /* copy 0 of each shot is near the centre, copies 1-2 as before */
    ck_assert(memcmp(o1, o2, (size_t)2 * W * H) != 0);
    ck_assert(memcmp(o1 + (size_t)2 * W * H, o2 + (size_t)2 * W * H, (size_t)4 * W * H) == 0);
    /* the near copy of the frontally lit shot is lit from the image left
     * (the centre's light), so its left half is the brighter */
    double left = 0, right = 0;
    for (int y = 0; y < H; y++)
        for (int xx = 0; xx < W; xx++)
            if (mask[y * W + xx] == 1)
                *(xx < W / 2 ? &left : &right) += o2[y * W + xx];
    ck_assert_msg(left > 1.5 * right, "near copy: left %.0f, right %.0f", left, right);
    /* a falloff (drawn per copy up to the bound) changes every copy */
    uint8_t *o4 = NULL;
    ck_assert_int_eq(fmt_relight_shots_near(&mesh, 2, shots, x2, FOCAL, 3, NULL, 0, 0, 1.5f, 5, 2, &o4), FM_OK);
    for (int k = 0; k < 6; k++)
        ck_assert(memcmp(o1 + (size_t)k * W * H, o4 + (size_t)k * W * H, (size_t)W * H) != 0);
    free(o4);
    ck_assert_int_eq(fmt_relight_shots_near(&mesh, 2, shots, x2, FOCAL, 3, NULL, 0, 0, -1.0f, 5, 2, &o3), FM_E_ARG);
    ck_assert_int_eq(fmt_relight_shots_near(&mesh, 2, shots, x2, FOCAL, 3, NULL, 0, 1, 0.0f, 5, 2, &o3), FM_E_ARG);
    ck_assert_int_eq(fmt_relight_shots_near(&mesh, 2, shots, x2, FOCAL, 3, &centre, 1, 4, 0.0f, 5, 2, &o3), FM_E_ARG);
    ck_assert_int_eq(fmt_relight_shots_near(&mesh, 2, shots, x2, FOCAL, 3, &centre, 1, -1, 0.0f, 5, 2, &o3), FM_E_ARG);
    ck_assert_ptr_null(o3);
    free(o1);
    free(o2);
    sphere_free(&s);
}
END_TEST

START_TEST(test_train_set_relit)
{
    enum { NS = 6, NL = 4, NE = 1 };
    static uint8_t px[(NS + 2 * NS) * 16];
    fm_image im[NS], rl[2 * NS];
    for (int i = 0; i < NS; i++)
        im[i] = (fm_image){px + 16 * i, 4, 4, 4, 1};
    for (int i = 0; i < 2 * NS; i++)
        rl[i] = (fm_image){px + 16 * (NS + i), 4, 4, 4, 1};
    float sx[NS * (NE + 7)], b0[NL * 3];
    for (int i = 0; i < NS * (NE + 7); i++)
        sx[i] = (i % (NE + 7)) == NE ? 1.0f : (i % (NE + 7)) == NE + 6 ? -50.0f : 0.0f;
    for (int i = 0; i < NL * 3; i++)
        b0[i] = (float)(i % 5);
    float deltas[NL * 3] = {0};
    fmt_train_input in = {0};
    in.n_shots = NS;
    in.images = im;
    in.setup_x = sx;
    in.n_expr = NE;
    in.n_landmarks = NL;
    in.b0 = b0;
    in.deltas = deltas;
    in.focal = 100;
    in.image_w = in.image_h = 4;
    fmt_train_params p;
    fmt_train_params_default(&p);
    fmt__train_set ts;
    ck_assert_int_eq(fmt__augment(&in, &p, &ts), FM_OK);
    for (int j = 0; j < ts.n; j++)
        ck_assert_ptr_eq(fmt__train_set_image(&in, &ts, j), &im[ts.shot[j]]);
    fmt__train_set_free(&ts);
    in.n_relit = 2;
    in.relit = rl;
    ck_assert_int_eq(fmt__augment(&in, &p, &ts), FM_OK);
    int on_copy = 0, on_k[2] = {0, 0};
    for (int j = 0; j < ts.n; j++) {
        const fm_image *g = fmt__train_set_image(&in, &ts, j);
        if (g == &im[ts.shot[j]])
            continue;
        int k = g == &rl[ts.shot[j]] ? 0 : g == &rl[NS + ts.shot[j]] ? 1 : -1;
        ck_assert_int_ge(k, 0); /* a copy of the sample's own shot */
        on_k[k]++;
        on_copy++;
    }
    const double share = (double)on_copy / ts.n;
    ck_assert_msg(fabs(share - p.relight_share) < 0.05, "share on copies %.3f", share);
    ck_assert_int_gt(on_k[0], ts.n / 6);
    ck_assert_int_gt(on_k[1], ts.n / 6);
    fmt__train_set_free(&ts);
    p.relight_share = 0;
    ck_assert_int_eq(fmt__augment(&in, &p, &ts), FM_OK);
    for (int j = 0; j < ts.n; j++)
        ck_assert_ptr_eq(fmt__train_set_image(&in, &ts, j), &im[ts.shot[j]]);
    fmt__train_set_free(&ts);
}
END_TEST

static Suite *relight_suite(void)
{
    Suite *s = suite_create("relight");
    TCase *tc = tcase_create("relight");
    tcase_set_timeout(tc, 60);
    tcase_add_test(tc, test_relight_sphere);
    tcase_add_test(tc, test_relight_falloff);
    tcase_add_test(tc, test_relight_landmark_hull);
    tcase_add_test(tc, test_relight_shadow);
    tcase_add_test(tc, test_relight_source_shadow);
    tcase_add_test(tc, test_relight_threads_and_args);
    tcase_add_test(tc, test_relight_estimate);
    tcase_add_test(tc, test_train_set_relit);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(relight_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed == 0 ? EXIT_SUCCESS : EXIT_FAILURE;
}
