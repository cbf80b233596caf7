/* Check suite: the optional contour section of model.bin (silhouette
 * landmarks, docs/model-format.md) - writer -> reader round trip, corrupt
 * sections rejected, models without it unchanged, and the runtime's choice
 * of the silhouette candidate for a rotated head (hand-computed). */
#include <check.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fm.h"
#include "runtime/format/model_format.h"
#include "runtime/format/model_internal.h"
#include "test_model_fixture.h"
#include "test_model_load.h"
#include "trainer/contour.h"
#include "trainer/model.h"

/* Adds a contour section with n_cand random candidates for landmarks lm[]. */
static void add_contour(fmt_model *m, int nc, const int *lm, int n_cand)
{
    m->n_contour = nc;
    m->n_cand = n_cand;
    m->contour_landmark = malloc((size_t)nc * sizeof(int32_t));
    memcpy(m->contour_landmark, lm, (size_t)nc * sizeof(int32_t));
    size_t nc3 = (size_t)nc * (size_t)n_cand * 3;
    m->cand_b0 = malloc(nc3 * sizeof(float));
    m->cand_deltas = malloc((nc3 * (size_t)m->n_expr + 1) * sizeof(float));
    for (size_t i = 0; i < nc3; i++)
        m->cand_b0[i] = (fx_rand() - 0.5f) * 10.0f;
    for (size_t i = 0; i < nc3 * (size_t)m->n_expr; i++)
        m->cand_deltas[i] = fx_rand() - 0.5f;
}

static uint8_t *contour_model(size_t *n, fmt_model *keep)
{
    fmt_model fm;
    fx_params p;
    fx_default(&p);
    fx_build(&fm, &p, 11);
    const int lm[3] = {1, 4, 7};
    add_contour(&fm, 3, lm, 5);
    fm.contour_rule = FM_CONTOUR_YAW_MAP;
    fm.contour_map = malloc(6 * sizeof(float));
    for (int i = 0; i < 6; i++)
        fm.contour_map[i] = (fx_rand() - 0.5f) * 8.0f;
    uint8_t *buf;
    ck_assert_int_eq(fmt_model_serialize(&fm, &buf, n), FM_OK);
    if (keep)
        *keep = fm;
    else
        fmt_model_free(&fm);
    return buf;
}

START_TEST(test_round_trip)
{
    fmt_model fm;
    size_t n;
    uint8_t *buf = contour_model(&n, &fm);
    ck_assert_uint_eq(buf[6] | (buf[7] << 8), FM_MODEL_FLAG_CONTOUR);
    fm_model *m;
    ck_assert_int_eq(load(buf, n, &m), FM_OK);
    fm_model_info info;
    fm_model_info_get(m, &info);
    ck_assert_int_eq(info.n_contour, 3);
    ck_assert_uint_eq(info.file_bytes, n);
    ck_assert_int_eq(m->n_contour, 3);
    ck_assert_int_eq(m->n_cand, 5);
    ck_assert_int_eq(m->contour_rule, FM_CONTOUR_YAW_MAP);
    ck_assert(memcmp(m->contour_map, fm.contour_map, 6 * sizeof(float)) == 0);
    for (int c = 0; c < 3; c++) {
        ck_assert_int_eq(m->contour_lm[c], fm.contour_landmark[c]);
        /* landmark 1 of the ring (x = 6 cos(2 pi k / 12)) is at +X, 4 and 7 at -X */
        ck_assert_int_eq(m->contour_side[c], c == 0 ? 1 : -1);
    }
    const size_t nc3 = 3 * 5 * 3;
    ck_assert(memcmp(m->cand_b0, fm.cand_b0, nc3 * sizeof(float)) == 0);
    ck_assert(memcmp(m->cand_deltas, fm.cand_deltas, nc3 * (size_t)fm.n_expr * sizeof(float)) == 0);
    /* the section costs 8 + 10 C + 12 C M (1 + E) bytes over the same model without it */
    fmt_model plain = fm;
    plain.n_contour = 0;
    uint8_t *b2;
    size_t n2;
    ck_assert_int_eq(fmt_model_serialize(&plain, &b2, &n2), FM_OK);
    ck_assert_uint_eq(n - n2, 8 + 10 * 3 + 12 * 3 * 5 * (1 + (size_t)fm.n_expr));
    ck_assert_uint_eq(b2[6] | (b2[7] << 8), 0);
    ck_assert_int_eq(load(b2, n2, &m), FM_OK);
    fm_model_info_get(m, &info);
    ck_assert_int_eq(info.n_contour, 0);
    free(b2);
    free(buf);
    fmt_model_free(&fm);
}
END_TEST

static void put16(uint8_t *p, unsigned v)
{
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
}

/* Offsets: the section is the last thing before the CRC. */
START_TEST(test_corrupt_section)
{
    size_t n, need;
    uint8_t *buf = contour_model(&n, NULL);
    const size_t ne = 3, sec = 8 + 10 * 3 + 12 * 3 * 5 * (1 + ne);
    /* n_contour, n_cand, rule, reserved, 3 indices (o + 8), 6 map floats
     * (o + 14), the candidates (o + 38) */
    const size_t o = n - 4 - sec;
    ck_assert_int_eq(fm_model_measure(buf, n, &need), FM_OK);
    uint8_t *orig = malloc(n);
    memcpy(orig, buf, n);
    struct {
        size_t off;
        unsigned v;
    } cases[] = {
        {o + 8, 12},      /* landmark index = n_landmarks */
        {o + 8, 500},     /* far out of range */
        {o + 10, 1},      /* not increasing (1, 1, 7) */
        {o + 12, 2},      /* decreasing (1, 4, 2) */
        {o + 4, 2},       /* unknown rule */
        {o + 6, 1},       /* reserved */
        {o + 16, 0x7f80}, /* high half of the first map float: +inf */
        {o, 0},           /* n_contour 0 with the flag set */
        {o, 13},          /* n_contour > n_landmarks */
        {o + 2, 0},       /* n_cand 0 */
        {o + 2, 33},      /* n_cand > FM_MODEL_MAX_CAND */
        {o + 2, 6},       /* sizes no longer add up */
        {o + 40, 0x7fc0}, /* high half of the first candidate x: NaN */
        {6, 0},           /* flag cleared: the section is trailing garbage */
        {6, 3},           /* an unknown flag bit */
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        memcpy(buf, orig, n);
        put16(buf + cases[i].off, cases[i].v);
        fix_crc(buf, n);
        ck_assert_msg(fm_model_measure(buf, n, &need) == FM_E_MODEL_CORRUPT, "case %zu", i);
    }
    /* the same bytes unmutated still load, and a flipped byte fails the CRC */
    memcpy(buf, orig, n);
    ck_assert_int_eq(fm_model_measure(buf, n, &need), FM_OK);
    buf[o + 20] ^= 0x40;
    ck_assert_int_eq(fm_model_measure(buf, n, &need), FM_E_MODEL_CHECKSUM);
    /* truncated inside the section */
    for (size_t cut = o; cut < n; cut += 7) {
        memcpy(buf, orig, n);
        ck_assert(fm_model_measure(buf, cut, &need) != FM_OK);
    }
    free(orig);
    free(buf);
}
END_TEST

START_TEST(test_writer_rejects)
{
    fmt_model fm;
    fx_params p;
    fx_default(&p);
    fx_build(&fm, &p, 5);
    const int lm[2] = {2, 9};
    add_contour(&fm, 2, lm, 4);
    uint8_t *buf = NULL;
    size_t n;
    fm.contour_landmark[1] = 12; /* >= n_landmarks */
    ck_assert_int_eq(fmt_model_serialize(&fm, &buf, &n), FM_E_ARG);
    fm.contour_landmark[1] = 2; /* not increasing */
    ck_assert_int_eq(fmt_model_serialize(&fm, &buf, &n), FM_E_ARG);
    fm.contour_landmark[1] = 9;
    fm.cand_b0[5] = NAN;
    ck_assert_int_eq(fmt_model_serialize(&fm, &buf, &n), FM_E_ARG);
    fm.cand_b0[5] = 0;
    fm.n_cand = 0;
    ck_assert_int_eq(fmt_model_serialize(&fm, &buf, &n), FM_E_ARG);
    fm.n_cand = 4;
    fm.contour_rule = 2;
    ck_assert_int_eq(fmt_model_serialize(&fm, &buf, &n), FM_E_ARG);
    fm.contour_rule = FM_CONTOUR_YAW_MAP;
    fm.contour_map = calloc(4, sizeof(float));
    fm.contour_map[3] = INFINITY;
    ck_assert_int_eq(fmt_model_serialize(&fm, &buf, &n), FM_E_ARG);
    fm.contour_map[3] = 1.0f;
    ck_assert_int_eq(fmt_model_serialize(&fm, &buf, &n), FM_OK);
    free(buf);
    fmt_model_free(&fm);
}
END_TEST

/* Without the section fm_model_project is fm_model_project_fixed, and the
 * committed hand fixture (written before the section existed) loads. */
START_TEST(test_without_section)
{
    fmt_model fm;
    fx_params p;
    fx_default(&p);
    fx_build(&fm, &p, 3);
    uint8_t *buf;
    size_t n;
    ck_assert_int_eq(fmt_model_serialize(&fm, &buf, &n), FM_OK);
    fm_model *m;
    ck_assert_int_eq(load(buf, n, &m), FM_OK);
    fm_motion mo;
    memset(&mo, 0, sizeof mo);
    mo.n_expr = 3;
    mo.expr[1] = 0.4f;
    mo.rot[0] = 0.9f;
    mo.rot[2] = 0.3f;
    mo.trans[2] = -60;
    float a[24], b[24];
    ck_assert_int_eq(fm_model_project(m, &mo, 320, 240, a, 24), FM_OK);
    ck_assert_int_eq(fm_model_project_fixed(m, &mo, 320, 240, b, 24), FM_OK);
    ck_assert(memcmp(a, b, sizeof a) == 0);
    ck_assert_int_eq(fm_model_project_fixed(m, &mo, 320, 240, b, 23), FM_E_SMALL_BUFFER);
    free(buf);
    fmt_model_free(&fm);

    FILE *f = fopen(FX_HAND_MODEL_PATH, "rb");
    ck_assert_msg(f != NULL, "%s missing (run from the repo root)", FX_HAND_MODEL_PATH);
    uint8_t data[16384];
    size_t got = fread(data, 1, sizeof data, f);
    fclose(f);
    ck_assert_uint_eq(data[6] | (data[7] << 8), 0);
    ck_assert_int_eq(load(data, got, &m), FM_OK);
    fm_model_info info;
    fm_model_info_get(m, &info);
    ck_assert_int_eq(info.n_contour, 0);
}
END_TEST

/*
 * The silhouette of a head turned about its vertical axis. Landmark 0 of the
 * ring (x = +6) and landmark 6 (x = -6) get 5 candidates on a circle of
 * radius 7 cm around the model's Y axis, at azimuths 40, 60, 80, 100, 120
 * degrees from +Z toward their side (mirrored for landmark 6). A yaw of a
 * (rotation about +Y) puts a +X candidate at world azimuth theta + a and a -X
 * one at theta - a. At T = (0, 0, -60), u - cx = f R sin(w) / (60 - R cos(w))
 * for world azimuth w is largest at cos w = 7 / 60 (w = 83.3 deg). Values of
 * R sin(w) / (60 - R cos(w)): w = 70: 0.11419, 80: 0.11727, 90: 0.11667,
 * 100: 0.11262, 110: 0.10543. So:
 *   yaw 0:   both sides: w = 40..120, the 80 deg candidate, index 2;
 *   yaw +30: +X side w = 70..150 -> index 1 (w = 90); -X side w = 10..90
 *            -> index 4 (w = 90; 70 gives less);
 *   yaw -30: mirrored: +X index 4, -X index 1.
 * Expression 0 moves every candidate up by 1 cm, so with a0 = 0.5 v moves
 * by -f 0.5 / -Z' at the chosen candidate.
 */
static void circle_point(float theta_deg, float side, float y, float out[3])
{
    float t = theta_deg * 3.14159265f / 180.0f;
    out[0] = side * 7.0f * sinf(t);
    out[1] = y;
    out[2] = 7.0f * cosf(t);
}

/* The fixture model with the candidates above for landmarks 0 and 6;
 * expression 0 lifts every candidate by 1 cm. */
static void circle_model(fmt_model *fm)
{
    fx_params p;
    fx_default(&p);
    fx_build(fm, &p, 9);
    const int lm[2] = {0, 6};
    add_contour(fm, 2, lm, 5);
    for (int c = 0; c < 2; c++)
        for (int j = 0; j < 5; j++) {
            float *q = fm->cand_b0 + (size_t)(c * 5 + j) * 3;
            circle_point(40.0f + 20.0f * (float)j, c == 0 ? 1.0f : -1.0f, -1.0f, q);
            for (int e = 0; e < 3; e++)
                for (int d = 0; d < 3; d++)
                    fm->cand_deltas[(size_t)e * 30 + (size_t)(c * 5 + j) * 3 + (size_t)d] =
                        e == 0 && d == 1 ? 1.0f : 0.0f;
        }
}

/* By hand: a rotation by angle (rad) about Y, T = (0, 0, -60), the pinhole
 * of fm.h with f = 600 at 320 x 240. */
static void project_by_hand(const float pm[3], float angle, float uv[2])
{
    float ca = cosf(angle), sa = sinf(angle);
    float X = ca * pm[0] + sa * pm[2], Y = pm[1], Z = -sa * pm[0] + ca * pm[2] - 60.0f;
    uv[0] = 159.5f + 600.0f * X / -Z;
    uv[1] = 119.5f - 600.0f * Y / -Z;
}

START_TEST(test_rotated_head)
{
    fmt_model fm;
    circle_model(&fm);
    const int lm[2] = {0, 6};
    uint8_t *buf;
    size_t n;
    ck_assert_int_eq(fmt_model_serialize(&fm, &buf, &n), FM_OK);
    fm_model *m;
    ck_assert_int_eq(load(buf, n, &m), FM_OK);
    const float yaw[3] = {0.0f, 30.0f, -30.0f};
    const int want[3][2] = {{2, 2}, {1, 4}, {4, 1}};
    for (int a = 0; a < 3; a++)
        for (int ex = 0; ex < 2; ex++) {
            fm_motion mo;
            memset(&mo, 0, sizeof mo);
            mo.n_expr = 3;
            mo.expr[0] = ex ? 0.5f : 0.0f;
            mo.expr[2] = 0.3f; /* moves the fixed points only (random deltas) */
            float h = yaw[a] * 3.14159265f / 360.0f;
            mo.rot[0] = cosf(h);
            mo.rot[2] = sinf(h);
            mo.trans[2] = -60.0f;
            float xy[24], fixed[24];
            ck_assert_int_eq(fm_model_project(m, &mo, 320, 240, xy, 24), FM_OK);
            ck_assert_int_eq(fm_model_project_fixed(m, &mo, 320, 240, fixed, 24), FM_OK);
            for (int k = 1; k < 12; k++) /* others: the fixed points */
                if (k != 6) {
                    ck_assert_float_eq(xy[2 * k], fixed[2 * k]);
                    ck_assert_float_eq(xy[2 * k + 1], fixed[2 * k + 1]);
                }
            for (int c = 0; c < 2; c++) {
                float side = c == 0 ? 1.0f : -1.0f, pm[3];
                circle_point(40.0f + 20.0f * (float)want[a][c], side, -1.0f + 0.5f * (float)ex, pm);
                float uv[2];
                project_by_hand(pm, 2 * h, uv);
                const float u = uv[0], v = uv[1];
                int k = lm[c];
                ck_assert_msg(fabsf(xy[2 * k] - u) < 1e-3f && fabsf(xy[2 * k + 1] - v) < 1e-3f,
                              "yaw %g expr %d landmark %d: (%g, %g), want candidate %d (%g, %g)",
                              (double)yaw[a], ex, k, (double)xy[2 * k], (double)xy[2 * k + 1],
                              want[a][c], (double)u, (double)v);
            }
        }
    free(buf);
    fmt_model_free(&fm);
}
END_TEST

/*
 * FM_CONTOUR_YAW_MAP on the same candidates: index c0 + c1 * yaw with yaw the
 * azimuth atan2(v.x, v.z) of v = R^-1 (-T). For a rotation a about +Y and
 * T = (0, 0, -60): R^-1 (0, 0, 60) = 60 (-sin a, 0, cos a), so yaw = -a.
 * Landmark 0: c0 = 2, c1 = -3 / rad; landmark 6: c0 = 1.5, c1 = 0. So at
 * a = 0: candidates 2 and halfway between 1 and 2; a = 0.25 rad: 2.75 (3/4
 * of the way from 2 to 3); a = 1 rad: 5 clamped to 4; a = -1: -1 clamped to 0.
 */
START_TEST(test_yaw_map)
{
    fmt_model fm;
    circle_model(&fm);
    const int lm[2] = {0, 6};
    fm.contour_rule = FM_CONTOUR_YAW_MAP;
    fm.contour_map = malloc(4 * sizeof(float));
    fm.contour_map[0] = 2.0f;
    fm.contour_map[1] = -3.0f;
    fm.contour_map[2] = 1.5f;
    fm.contour_map[3] = 0.0f;
    uint8_t *buf;
    size_t n;
    ck_assert_int_eq(fmt_model_serialize(&fm, &buf, &n), FM_OK);
    fm_model *m;
    ck_assert_int_eq(load(buf, n, &m), FM_OK);
    const float yaw[4] = {0.0f, 0.25f, 1.0f, -1.0f}, want0[4] = {2.0f, 2.75f, 4.0f, 0.0f};
    for (int a = 0; a < 4; a++) {
        fm_motion mo;
        memset(&mo, 0, sizeof mo);
        mo.n_expr = 3;
        mo.rot[0] = cosf(yaw[a] / 2);
        mo.rot[2] = sinf(yaw[a] / 2);
        mo.trans[2] = -60.0f;
        float xy[24];
        ck_assert_int_eq(fm_model_project(m, &mo, 320, 240, xy, 24), FM_OK);
        for (int c = 0; c < 2; c++) {
            float f = c == 0 ? want0[a] : 1.5f, side = c == 0 ? 1.0f : -1.0f;
            int j0 = (int)f < 4 ? (int)f : 3;
            float t = f - (float)j0, p0[3], p1[3], pm[3];
            circle_point(40.0f + 20.0f * (float)j0, side, -1.0f, p0);
            circle_point(40.0f + 20.0f * (float)(j0 + 1), side, -1.0f, p1);
            for (int d = 0; d < 3; d++)
                pm[d] = p0[d] + t * (p1[d] - p0[d]);
            float uv[2];
            project_by_hand(pm, yaw[a], uv);
            const float u = uv[0], v = uv[1];
            int k = lm[c];
            ck_assert_msg(fabsf(xy[2 * k] - u) < 2e-3f && fabsf(xy[2 * k + 1] - v) < 2e-3f,
                          "rotation %g landmark %d: (%g, %g), want index %g (%g, %g)", (double)yaw[a],
                          k, (double)xy[2 * k], (double)xy[2 * k + 1], (double)f, (double)u, (double)v);
        }
    }
    free(buf);
    fmt_model_free(&fm);
}
END_TEST

/*
 * The trainer side (fmt_contour_build) on a faceted cylinder of radius 7 cm
 * about the Y axis (azimuths -120..120 deg in 2 deg steps, heights -4..4).
 * Landmarks: 0 and 1 silhouette at azimuth +-60 deg, 2 silhouette on the
 * midline, 3..5 ordinary. Two shots: frontal (camera yaw 0) and turned by
 * -20 deg about Y (camera yaw +20 deg); the fit slid landmark 0 to the
 * vertices at (64 deg, y 1) and (70 deg, y 0), landmark 1 to (-64, 1) and
 * (-56, 0), landmark 2 to (4, -3) and (-2, -2). Expected with the slides: the
 * yaw map, candidate j the Gaussian-weighted mean of the two slid points at
 * the knot j * 20/7 deg (sigma 20/7 deg), deltas the mesh's (0, 1, 0), index
 * 0 at yaw 0 and M - 1 at 20 deg; without shot_lm the outermost rule over
 * front/back degrees on the horizontal sections (the axis of the rays: x =
 * mean landmark x = 0, z = mean landmark z - half the landmark width).
 */
#define CY_NA 121
#define CY_NY 9
static float cy_az(int i) { return (-120.0f + 2.0f * (float)i) * 3.14159265f / 180.0f; }
static int cy_vert(int az_deg, int y) { return ((az_deg + 120) / 2) * CY_NY + (y + 4); }

START_TEST(test_build_cylinder)
{
    const float D = 3.14159265f / 180.0f;
    fmf_face face;
    memset(&face, 0, sizeof face);
    face.n_verts = CY_NA * CY_NY;
    face.neutral = malloc((size_t)face.n_verts * 3 * sizeof(float));
    for (int i = 0; i < CY_NA; i++)
        for (int j = 0; j < CY_NY; j++) {
            float *v = face.neutral + (size_t)(i * CY_NY + j) * 3;
            v[0] = 7.0f * sinf(cy_az(i));
            v[1] = (float)(j - 4);
            v[2] = 7.0f * cosf(cy_az(i));
        }
    face.n_tris = 2 * (CY_NA - 1) * (CY_NY - 1);
    face.tris = malloc((size_t)face.n_tris * 3 * sizeof(int32_t));
    int nt = 0;
    for (int i = 0; i + 1 < CY_NA; i++)
        for (int j = 0; j + 1 < CY_NY; j++) {
            int a = i * CY_NY + j, b = a + CY_NY, c = a + 1, d = b + 1;
            int32_t t[6] = {a, b, d, a, d, c};
            memcpy(face.tris + 3 * nt, t, sizeof t);
            nt += 2;
        }
    const float lm_az[6] = {60, -60, 0, 30, -30, 0}, lm_y[6] = {0.5f, 0.5f, -3, 2, 2, 2};
    const int sil[6] = {1, 1, 1, 0, 0, 0};
    face.n_landmarks = 6;
    face.landmarks = calloc(6, sizeof(fmf_landmark));
    fmt_fit_result fit;
    memset(&fit, 0, sizeof fit);
    fit.n_shots = 2;
    fit.n_landmarks = 6;
    fit.n_expr = 1;
    fit.n_verts = face.n_verts;
    fit.B0 = face.neutral;
    fit.deltas = malloc((size_t)face.n_verts * 3 * sizeof(float));
    for (int v = 0; v < face.n_verts; v++) {
        fit.deltas[3 * v] = fit.deltas[3 * v + 2] = 0;
        fit.deltas[3 * v + 1] = 1;
    }
    fit.lm_b0 = malloc(18 * sizeof(float));
    fit.lm_deltas = calloc(18, sizeof(float));
    float cz = 0, xmin = 1e9f, xmax = -1e9f;
    for (int k = 0; k < 6; k++) {
        face.landmarks[k].silhouette = (uint8_t)sil[k];
        fit.lm_b0[3 * k] = 7.0f * sinf(lm_az[k] * D);
        fit.lm_b0[3 * k + 1] = lm_y[k];
        fit.lm_b0[3 * k + 2] = 7.0f * cosf(lm_az[k] * D);
        cz += fit.lm_b0[3 * k + 2] / 6.0f;
        xmin = fminf(xmin, fit.lm_b0[3 * k]);
        xmax = fmaxf(xmax, fit.lm_b0[3 * k]);
    }
    cz -= 0.5f * (xmax - xmin);
    fit.shot_lm = calloc(12, sizeof(fmf_landmark));
    const int slid[2][2][2] = {{{64, 1}, {70, 0}}, {{-64, 1}, {-56, 0}}}; /* [lm][shot] az, y */
    for (int k = 0; k < 2; k++)
        for (int sh = 0; sh < 2; sh++) {
            fmf_landmark *l = &fit.shot_lm[sh * 6 + k];
            l->v[0] = l->v[1] = l->v[2] = cy_vert(slid[k][sh][0], slid[k][sh][1]);
            l->w[0] = 1.0f;
        }
    const int slid_mid[2][2] = {{4, -3}, {-2, -2}};
    for (int sh = 0; sh < 2; sh++) {
        fmf_landmark *l = &fit.shot_lm[sh * 6 + 2];
        l->v[0] = l->v[1] = l->v[2] = cy_vert(slid_mid[sh][0], slid_mid[sh][1]);
        l->w[0] = 1.0f;
    }
    fit.x = calloc(16, sizeof(float));
    fit.x[1] = 1.0f;
    fit.x[7] = -60.0f;
    fit.x[9] = cosf(-10.0f * D); /* rotation by -20 deg about Y */
    fit.x[11] = sinf(-10.0f * D);
    fit.x[15] = -60.0f;

    fmt_model m;
    fmt_model_init(&m);
    const int M = 8;
    ck_assert_int_eq(fmt_contour_build(&face, &fit, M, 30, 40, &m), FM_OK);
    ck_assert_int_eq(m.n_contour, 3);
    ck_assert_int_eq(m.n_cand, M);
    ck_assert_int_eq(m.contour_landmark[0], 0);
    ck_assert_int_eq(m.contour_landmark[1], 1);
    ck_assert_int_eq(m.contour_landmark[2], 2);
    ck_assert_int_eq(m.contour_rule, FM_CONTOUR_YAW_MAP);
    const size_t nc3 = 3 * (size_t)M * 3;
    /* knots 0 .. 20 deg (the shots' camera yaws) in steps of 20/7 deg; the
     * kernel's sigma is the step or FMT_CONTOUR_BAND_DEG, the larger;
     * candidate j = the slid points weighted by it */
    const double step = 20.0 / (M - 1), sigma = step > FMT_CONTOUR_BAND_DEG ? step : FMT_CONTOUR_BAND_DEG;
    for (int c = 0; c < 3; c++) {
        int v0 = c < 2 ? cy_vert(slid[c][0][0], slid[c][0][1]) : cy_vert(slid_mid[0][0], slid_mid[0][1]);
        int v1 = c < 2 ? cy_vert(slid[c][1][0], slid[c][1][1]) : cy_vert(slid_mid[1][0], slid_mid[1][1]);
        for (int j = 0; j < M; j++) {
            double u0 = j * step / sigma, u1 = (20.0 - j * step) / sigma;
            double w0 = exp(-0.5 * u0 * u0), w1 = exp(-0.5 * u1 * u1);
            const float *q = m.cand_b0 + (size_t)(c * M + j) * 3, *d = m.cand_deltas + (size_t)(c * M + j) * 3;
            for (int k = 0; k < 3; k++) {
                double want = (w0 * face.neutral[3 * (size_t)v0 + (size_t)k] + w1 * face.neutral[3 * (size_t)v1 + (size_t)k]) /
                              (w0 + w1);
                ck_assert_msg(fabs(q[k] - want) < 1e-4, "landmark %d candidate %d axis %d: %g, want %g", c, j, k,
                              (double)q[k], want);
                ck_assert_float_eq_tol(d[k], k == 1 ? 1.0f : 0.0f, 1e-5f);
            }
            ck_assert((size_t)(d - m.cand_deltas) < nc3);
        }
        /* index 0 at yaw 0, M - 1 at 20 deg: there the nearer shot's slid point dominates */
        ck_assert_float_eq_tol(m.contour_map[2 * c], 0.0f, 1e-5f);
        ck_assert_float_eq_tol(m.contour_map[2 * c + 1] * 20.0f * D, (float)(M - 1), 1e-3f);
        const double far = exp(-0.5 * (20.0 / sigma) * (20.0 / sigma)); /* the other shot's weight */
        ck_assert_float_eq_tol(m.cand_b0[(size_t)(c * M) * 3], face.neutral[3 * (size_t)v0],
                               (float)(2 * 7 * far) + 1e-4f);
        ck_assert_float_eq_tol(m.cand_b0[(size_t)(c * M + M - 1) * 3], face.neutral[3 * (size_t)v1],
                               (float)(2 * 7 * far) + 1e-4f);
    }
    /* setup yaws that do not vary: one kernel mean everywhere, map 0 */
    fit.x[9] = 1.0f;
    fit.x[11] = 0.0f;
    ck_assert_int_eq(fmt_contour_build(&face, &fit, M, 30, 40, &m), FM_OK);
    ck_assert(m.contour_map[0] == 0.0f && m.contour_map[1] == 0.0f);
    ck_assert_float_eq_tol(m.cand_b0[0], m.cand_b0[(size_t)(M - 1) * 3], 1e-6f);
    /* without the fit's slides: the outermost rule, 30 deg front .. 40 deg back */
    fmf_landmark *shot_lm = fit.shot_lm;
    fit.shot_lm = NULL;
    ck_assert_int_eq(fmt_contour_build(&face, &fit, M, 30, 40, &m), FM_OK);
    ck_assert_int_eq(m.contour_rule, FM_CONTOUR_OUTERMOST);
    ck_assert_int_eq(m.n_contour, 2);
    float th0 = atan2f(fit.lm_b0[0], fit.lm_b0[2] - cz);
    ck_assert_float_eq_tol(atan2f(m.cand_b0[0], m.cand_b0[2] - cz), th0 - 30 * D, 1e-3f);
    const float *last = m.cand_b0 + (size_t)(M - 1) * 3;
    ck_assert_float_eq_tol(atan2f(last[0], last[2] - cz), th0 + 40 * D, 1e-3f);
    /* no mesh: no section */
    face.n_tris = 0;
    ck_assert_int_eq(fmt_contour_build(&face, &fit, M, 30, 40, &m), FM_OK);
    ck_assert_int_eq(m.n_contour, 0);
    fmt_model_free(&m);
    free(face.neutral);
    free(face.tris);
    free(face.landmarks);
    free(fit.deltas);
    free(fit.lm_b0);
    free(fit.lm_deltas);
    free(fit.x);
    free(shot_lm);
}
END_TEST

static Suite *contour_suite(void)
{
    Suite *s = suite_create("model_contour");
    TCase *tc = tcase_create("contour");
    tcase_add_test(tc, test_round_trip);
    tcase_add_test(tc, test_corrupt_section);
    tcase_add_test(tc, test_writer_rejects);
    tcase_add_test(tc, test_without_section);
    tcase_add_test(tc, test_rotated_head);
    tcase_add_test(tc, test_yaw_map);
    tcase_add_test(tc, test_build_cylinder);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(contour_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    free(g_mem);
    return failed == 0 ? EXIT_SUCCESS : EXIT_FAILURE;
}
