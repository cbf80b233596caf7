/* Check suite: the temporal filter of the tracker (fm_tracker_config.smooth,
 * docs/runtime.md "Temporal filter"), on real tracker runs over generated
 * fixtures (a fixture model and a moving texture): off is bit-identical to
 * the tracker before the filter existed; on a still scene with noise the
 * jitter drops by a bound; a step and a ramp are followed within a few
 * frames; the state restarts on every start call, fm_reset and a loss; SIMD
 * and scalar kernels give the same filtered floats. */
#include <check.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fm.h"
#include "runtime/geometry.h"
#include "runtime/track/smooth.h"
#include "test_model_fixture.h"
#include "test_model_rig.h"
#include "trainer/model.h"

static uint8_t g_img[240][320];

static fm_image image(void)
{
    fm_image im = {&g_img[0][0], 320, 240, 320, 1};
    return im;
}

/* The fixture texture shifted by (dx, dy) pixels: the random ferns then see
 * a different image every frame, so the regression moves. */
static void texture(unsigned seed, float dx, float dy)
{
    fx_texture(&g_img[0][0], 320, 240, 320, seed, dx, dy);
}

static uint64_t fnv(uint64_t h, const void *data, size_t n)
{
    const uint8_t *b = data;
    for (size_t i = 0; i < n; i++) {
        h ^= b[i];
        h *= 0x100000001b3ull;
    }
    return h;
}

/* FNV-1a of 24 frames' status, motion and landmarks on a moving texture. */
static uint64_t run_hash(const fm_tracker_config *cfg)
{
    fmt_model fm;
    fx_tracking_model(&fm, 77);
    rig r;
    rig_open(&r, &fm, cfg);
    uint64_t h = 0xcbf29ce484222325ull;
    fm_image im = image();
    texture(3, 0, 0);
    ck_assert_int_eq(fm_tracker_start_box(r.tracker, &im, 100, 60, 120, 120), FM_OK);
    for (int f = 0; f < 24; f++) {
        texture(3, 0.7f * (float)f, 0.3f * (float)(f % 5));
        fm_result res;
        int st = fm_track(r.tracker, &im, &res);
        h = fnv(h, &st, sizeof st);
        h = fnv(h, res.motion.expr, (size_t)res.motion.n_expr * sizeof(float));
        h = fnv(h, res.motion.rot, sizeof res.motion.rot);
        h = fnv(h, res.motion.trans, sizeof res.motion.trans);
        h = fnv(h, res.landmarks, (size_t)(2 * res.n_landmarks) * sizeof(float));
    }
    rig_close(&r);
    fmt_model_free(&fm);
    return h;
}

/* The hashes of run_hash recorded on commit 50a34cf, before the filter
 * existed (the same with FM_NO_SIMD=1): SIMD and scalar fixed point, then
 * the float reference. smooth = 0 must give exactly these; they change only
 * when the tracker's regression itself is meant to change. */
#define HASH_FIXED 0xd511dab7f3128a49ull
#define HASH_FLOAT 0x2aad80e4f4d9c47dull

START_TEST(test_off_is_today)
{
    for (int mode = 0; mode < 3; mode++) {
        fm_tracker_config cfg;
        fm_tracker_config_default(&cfg);
        cfg.force_scalar = mode == 1;
        cfg.float_reference = mode == 2;
        cfg.lost_spread_px = 1000;
        cfg.smooth = 0;
        uint64_t h = run_hash(&cfg);
        ck_assert_msg(h == (mode == 2 ? HASH_FLOAT : HASH_FIXED), "mode %d: hash 0x%016llx", mode,
                      (unsigned long long)h);
        /* and the filter on changes them (the frames do move) */
        cfg.smooth = FM_SMOOTH_DEFAULT;
        ck_assert(run_hash(&cfg) != (mode == 2 ? HASH_FLOAT : HASH_FIXED));
    }
}
END_TEST

/* Mean second difference of n frames of nl landmarks (px/frame^2), as
 * fmeval and bench_cv_talking measure jitter. */
static double jitter(const float *lm, int n, int nl)
{
    double s = 0;
    for (int f = 1; f + 1 < n; f++)
        for (int k = 0; k < nl; k++) {
            const float *a = lm + (size_t)(f - 1) * 2 * nl + 2 * k, *b = a + 2 * nl, *c = b + 2 * nl;
            s += hypot(c[0] - 2 * b[0] + a[0], c[1] - 2 * b[1] + a[1]);
        }
    return s / ((double)(n - 2) * nl);
}

#define STILL_FRAMES 60

/* A still scene with sensor noise: the same texture every frame plus
 * uniform noise of +-3 gray levels, tracked from a box; landmarks into lm
 * (and the raw results' into raw). */
static void track_still(const fm_tracker_config *cfg, float *lm, float *raw, int *nl_out)
{
    fmt_model fm;
    fx_tracking_model(&fm, 91);
    rig r;
    rig_open(&r, &fm, cfg);
    fm_image im = image();
    texture(5, 0, 0);
    static uint8_t clean[240][320];
    memcpy(clean, g_img, sizeof clean);
    ck_assert_int_eq(fm_tracker_start_box(r.tracker, &im, 100, 60, 120, 120), FM_OK);
    unsigned rng = 12345;
    for (int f = 0; f < STILL_FRAMES; f++) {
        for (int y = 0; y < 240; y++)
            for (int x = 0; x < 320; x++) {
                rng = rng * 1664525u + 1013904223u;
                int v = clean[y][x] + (int)(rng >> 24) % 7 - 3;
                g_img[y][x] = (uint8_t)(v < 0 ? 0 : v > 255 ? 255 : v);
            }
        fm_result res;
        ck_assert_int_eq(fm_track(r.tracker, &im, &res), FM_OK);
        memcpy(lm + (size_t)f * 2 * res.n_landmarks, res.landmarks, (size_t)(2 * res.n_landmarks) * sizeof(float));
        float xy[2 * FM_MAX_LANDMARKS];
        ck_assert_int_eq(fm_model_project(r.model, &res.raw_motion, 320, 240, xy, 2 * FM_MAX_LANDMARKS), FM_OK);
        memcpy(raw + (size_t)f * 2 * res.n_landmarks, xy, (size_t)(2 * res.n_landmarks) * sizeof(float));
        *nl_out = res.n_landmarks;
    }
    rig_close(&r);
    fmt_model_free(&fm);
}

START_TEST(test_still_noise)
{
    static float lm0[STILL_FRAMES * 2 * FM_MAX_LANDMARKS], raw0[STILL_FRAMES * 2 * FM_MAX_LANDMARKS];
    static float lm1[STILL_FRAMES * 2 * FM_MAX_LANDMARKS], raw1[STILL_FRAMES * 2 * FM_MAX_LANDMARKS];
    fm_tracker_config cfg;
    fm_tracker_config_default(&cfg);
    cfg.lost_spread_px = 1000;
    int nl = 0;
    cfg.smooth = 0;
    track_still(&cfg, lm0, raw0, &nl);
    cfg.smooth = FM_SMOOTH_DEFAULT;
    track_still(&cfg, lm1, raw1, &nl);
    double j_off = jitter(lm0, STILL_FRAMES, nl), j_on = jitter(lm1, STILL_FRAMES, nl);
    double j_raw = jitter(raw1, STILL_FRAMES, nl);
    fprintf(stderr, "still scene with noise: jitter %.4f px/frame^2 off, %.4f with smooth %g (raw %.4f)\n",
            j_off, j_on, (double)FM_SMOOTH_DEFAULT, j_raw);
    ck_assert_msg(j_off > 0.05, "the fixture does not jitter (%.4f)", j_off);
    /* measured 0.66 of it (0.77 -> 0.51 px/frame^2): the noise here is
     * larger than the filter's V0, which opens it part of the way */
    ck_assert_msg(j_on < 0.75 * j_off, "jitter %.4f not under 0.75 of %.4f", j_on, j_off);
    /* the filter only reports: the raw motion is the unfiltered tracker's,
     * and with the filter off motion and raw_motion are one */
    ck_assert(memcmp(raw0, raw1, (size_t)(STILL_FRAMES * 2 * nl) * sizeof(float)) == 0);
    for (int i = 0; i < STILL_FRAMES * 2 * nl; i++) /* the tracker's projection vs fm_model_project */
        ck_assert_float_eq_tol(lm0[i], raw0[i], 1e-3f);
}
END_TEST

/* The filter alone (track/smooth.h) on a model of one landmark ring: a
 * step and a ramp in translation x are followed within a bounded lag, and
 * the quaternion path keeps its hemisphere and unit norm. */
#define NE 2
static void math_filter(fm__smooth *s)
{
    float b0[12 * 3], deltas[NE * 12 * 3];
    for (int k = 0; k < 12; k++) {
        float a = 6.2831853f * (float)k / 12.0f;
        b0[3 * k] = 6.0f * cosf(a);
        b0[3 * k + 1] = 7.0f * sinf(a);
        b0[3 * k + 2] = 0;
        for (int e = 0; e < NE; e++) {
            deltas[(e * 12 + k) * 3] = 0;
            deltas[(e * 12 + k) * 3 + 1] = e == 0 ? 1.0f : 0.5f;
            deltas[(e * 12 + k) * 3 + 2] = 0;
        }
    }
    fm__smooth_init(s, b0, deltas, NE, 12);
    ck_assert_float_eq_tol(s->expr_cm[0], 1.0f, 1e-6f);
    ck_assert_float_eq_tol(s->size_cm, sqrtf((36.0f + 49.0f) / 2.0f), 1e-4f);
}

static void rest(float *x)
{
    memset(x, 0, (NE + 7) * sizeof(float));
    x[0] = 0.3f;
    x[NE] = 1;
    x[NE + 6] = -60;
}

/* Frames of constant raw until translation x is within tol_px of it (0: not
 * within 30 frames). */
static int frames_to_follow(fm__smooth *s, const float *raw, float px_per_cm, float tol_px)
{
    float out[NE + 7];
    for (int f = 1; f <= 30; f++) {
        fm__smooth_apply(s, FM_SMOOTH_DEFAULT, 600, NE, raw, out);
        if (fabsf(out[NE + 4] - raw[NE + 4]) * px_per_cm < tol_px)
            return f;
    }
    return 0;
}

START_TEST(test_step_and_ramp)
{
    const float S = FM_SMOOTH_DEFAULT, focal = 600, px_per_cm = focal / 60.0f;
    fm__smooth s;
    math_filter(&s);
    float raw[NE + 7], out[NE + 7];
    rest(raw);
    ck_assert_float_eq(fm__smooth_apply(&s, S, focal, NE, raw, out), 1.0f); /* first frame: raw */
    ck_assert(memcmp(raw, out, sizeof raw) == 0);
    for (int f = 0; f < 5; f++)
        fm__smooth_apply(&s, S, focal, NE, raw, out);
    ck_assert(memcmp(raw, out, sizeof raw) == 0); /* constant in, constant out */
    /* a step of 2 cm (20 px) in x: within 0.1 px after 3 frames */
    raw[NE + 4] = 2.0f;
    int lag = frames_to_follow(&s, raw, px_per_cm, 0.1f);
    fprintf(stderr, "step of 20 px: within 0.1 px after %d frames\n", lag);
    ck_assert_msg(lag >= 1 && lag <= 3, "step followed in %d frames", lag);
    /* a small step of 0.5 px, at noise level, is followed too, slower */
    for (int f = 0; f < 30; f++)
        fm__smooth_apply(&s, S, focal, NE, raw, out);
    raw[NE + 4] += 0.05f;
    lag = frames_to_follow(&s, raw, px_per_cm, 0.05f);
    fprintf(stderr, "step of 0.5 px: within 0.05 px after %d frames\n", lag);
    ck_assert_msg(lag >= 1 && lag <= 8, "small step followed in %d frames", lag);
    /* a ramp of v px/frame in x lags at most S * V0 pixels once it runs
     * (the bound of smooth.c), and much less when fast */
    for (int vi = 0; vi < 3; vi++) {
        const float v = vi == 0 ? 0.3f : vi == 1 ? 1.0f : 5.0f;
        fm__smooth_reset(&s);
        rest(raw);
        fm__smooth_apply(&s, S, focal, NE, raw, out);
        float worst = 0;
        for (int f = 1; f <= 60; f++) {
            raw[NE + 4] += v / px_per_cm;
            fm__smooth_apply(&s, S, focal, NE, raw, out);
            const float l = (raw[NE + 4] - out[NE + 4]) * px_per_cm;
            if (f > 10)
                worst = l > worst ? l : worst;
        }
        fprintf(stderr, "ramp of %.1f px/frame: lag %.3f px (bound %.3f)\n", (double)v, (double)worst,
                (double)(S * FM__SMOOTH_V0));
        ck_assert(worst > 0 && worst <= S * FM__SMOOTH_V0);
        ck_assert(worst <= S * v / (1 + v / FM__SMOOTH_V0) * 1.01f);
    }
    /* coefficients stay in [0, 1] */
    rest(raw);
    fm__smooth_reset(&s);
    for (int f = 0; f < 20; f++) {
        raw[0] = (f & 1) ? 1.0f : 0.0f;
        fm__smooth_apply(&s, S, focal, NE, raw, out);
        ck_assert(out[0] >= 0 && out[0] <= 1);
    }
}
END_TEST

START_TEST(test_quaternion)
{
    const float S = FM_SMOOTH_DEFAULT, focal = 600;
    fm__smooth s;
    math_filter(&s);
    float raw[NE + 7], out[NE + 7];
    rest(raw);
    /* a head turning about y at 2 degrees per frame, through 180 degrees,
     * where the tracker's w >= 0 convention flips the quaternion's sign */
    const float axis[3] = {0, 1, 0};
    float worst = 0;
    for (int f = 0; f < 120; f++) {
        const float ang = 2.8f + 0.0349066f * (float)f;
        fm__quat_from_axis_angle(axis, ang, raw + NE);
        fm__quat_normalize(raw + NE);
        fm__smooth_apply(&s, S, focal, NE, raw, out);
        const float *q = out + NE;
        ck_assert_float_eq_tol(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3], 1.0f, 1e-5f);
        ck_assert(q[0] >= 0);
        float qc[4], d[4];
        fm__quat_conj(raw + NE, qc);
        fm__quat_mul(q, qc, d);
        const float e = fm__quat_angle(d);
        if (f > 10)
            worst = e > worst ? e : worst;
    }
    /* 2 deg/frame on the ring (RMS radius 6.5 cm) at 60 cm, f = 600: about
     * 2.3 px/frame; the lag in pixels is within the bound of smooth.c */
    const float lag_px = worst * s.rot_cm * focal / 60.0f;
    fprintf(stderr, "rotation of 2 deg/frame through 180: lag %.3f deg, %.3f px (bound %.3f)\n",
            (double)worst * 57.29578, (double)lag_px, (double)(S * FM__SMOOTH_V0));
    ck_assert(worst > 0 && lag_px <= S * FM__SMOOTH_V0);
}
END_TEST

/* The filter restarts on every start call, fm_reset and a loss: the first
 * result after each is the raw one (weight 1). */
START_TEST(test_reset)
{
    fmt_model fm;
    fx_tracking_model(&fm, 77);
    fm_tracker_config cfg;
    fm_tracker_config_default(&cfg);
    cfg.lost_spread_px = 1000;
    ck_assert(cfg.smooth == FM_SMOOTH_DEFAULT && cfg.smooth > 0);
    rig r;
    rig_open(&r, &fm, &cfg);
    fm_image im = image();
    fm_result res;
    for (int how = 0; how < 5; how++) {
        texture(3, 0, 0);
        ck_assert_int_eq(fm_tracker_start_box(r.tracker, &im, 100, 60, 120, 120), FM_OK);
        for (int f = 0; f < 6; f++) {
            texture(3, 1.5f * (float)f, 0);
            ck_assert_int_eq(fm_track(r.tracker, &im, &res), FM_OK);
        }
        ck_assert(res.smooth_weight < 1.0f);
        ck_assert(memcmp(&res.motion, &res.raw_motion, sizeof res.motion) != 0);
        fm_motion start = res.raw_motion;
        fm_status st = FM_OK;
        float xy[2 * FM_MAX_LANDMARKS];
        switch (how) {
        case 0: st = fm_tracker_start_box(r.tracker, &im, 100, 60, 120, 120); break;
        case 1: st = fm_tracker_start_motion(r.tracker, &im, &start); break;
        case 2:
            fm_model_project(r.model, &start, 320, 240, xy, 2 * FM_MAX_LANDMARKS);
            st = fm_tracker_start_landmarks(r.tracker, &im, xy, 16);
            break;
        case 3:
            ck_assert_int_eq(fm_reset(r.tracker), FM_OK);
            st = fm_tracker_start_motion(r.tracker, &im, &start);
            break;
        case 4: /* lost (the face off the frame), then a start */
            ck_assert_int_eq(fm_tracker_start_box(r.tracker, &im, 2000, 2000, 100, 100), FM_E_LOST);
            ck_assert_int_eq(fm_track(r.tracker, &im, &res), FM_E_LOST);
            ck_assert_float_eq(res.smooth_weight, 1.0f);
            texture(3, 0, 0);
            ck_assert_int_eq(fm_tracker_start_motion(r.tracker, &im, &start), FM_OK);
            for (int f = 0; f < 6; f++) {
                texture(3, 1.5f * (float)f, 0);
                ck_assert_int_eq(fm_track(r.tracker, &im, &res), FM_OK);
            }
            ck_assert(res.smooth_weight < 1.0f);
            /* lost in fm_track: a flat frame is no face */
            memset(g_img, 90, sizeof g_img);
            ck_assert_int_eq(fm_track(r.tracker, &im, &res), FM_E_LOST);
            ck_assert_float_eq(res.smooth_weight, 1.0f);
            ck_assert(memcmp(&res.motion, &res.raw_motion, sizeof res.motion) == 0);
            texture(3, 0, 0);
            st = fm_tracker_start_motion(r.tracker, &im, &start);
            break;
        }
        ck_assert_int_eq(st, FM_OK);
        ck_assert_int_eq(fm_track(r.tracker, &im, &res), FM_OK);
        ck_assert_msg(res.smooth_weight == 1.0f, "case %d: weight %g", how, (double)res.smooth_weight);
        ck_assert(memcmp(&res.motion, &res.raw_motion, sizeof res.motion) == 0);
    }
    /* the strength is checked */
    fm_tracker_config bad = cfg;
    size_t need;
    bad.smooth = -1;
    ck_assert_int_eq(fm_tracker_size(r.model, &bad, &need), FM_E_ARG);
    bad.smooth = NAN;
    ck_assert_int_eq(fm_tracker_size(r.model, &bad, &need), FM_E_ARG);
    rig_close(&r);
    fmt_model_free(&fm);
}
END_TEST

/* SIMD, scalar and float-reference trackers filter the same floats: the
 * filtered motion of SIMD and scalar is bit-identical (float reference:
 * within its usual distance of the fixed point). */
START_TEST(test_kernels_agree)
{
    fmt_model fm;
    fx_tracking_model(&fm, 77);
    rig r[2];
    for (int i = 0; i < 2; i++) {
        fm_tracker_config cfg;
        fm_tracker_config_default(&cfg);
        cfg.force_scalar = i;
        cfg.lost_spread_px = 1000;
        rig_open(&r[i], &fm, &cfg);
    }
    fm_image im = image();
    texture(3, 0, 0);
    for (int i = 0; i < 2; i++)
        ck_assert_int_eq(fm_tracker_start_box(r[i].tracker, &im, 100, 60, 120, 120), FM_OK);
    for (int f = 0; f < 16; f++) {
        texture(3, 0.5f * (float)f, 0);
        fm_result res[2];
        for (int i = 0; i < 2; i++)
            ck_assert_int_eq(fm_track(r[i].tracker, &im, &res[i]), FM_OK);
        ck_assert(memcmp(&res[0].motion, &res[1].motion, sizeof res[0].motion) == 0);
        ck_assert(memcmp(res[0].landmarks, res[1].landmarks, (size_t)(2 * res[0].n_landmarks) * sizeof(float)) == 0);
        ck_assert(res[0].smooth_weight == res[1].smooth_weight);
    }
    for (int i = 0; i < 2; i++)
        rig_close(&r[i]);
    fmt_model_free(&fm);
}
END_TEST

static Suite *smooth_suite(void)
{
    Suite *s = suite_create("model_smooth");
    TCase *tc = tcase_create("smooth");
    tcase_set_timeout(tc, 60);
    tcase_add_test(tc, test_off_is_today);
    tcase_add_test(tc, test_still_noise);
    tcase_add_test(tc, test_step_and_ramp);
    tcase_add_test(tc, test_quaternion);
    tcase_add_test(tc, test_reset);
    tcase_add_test(tc, test_kernels_agree);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(smooth_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed == 0 ? EXIT_SUCCESS : EXIT_FAILURE;
}
