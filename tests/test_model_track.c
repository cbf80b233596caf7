/* Check suite: the tracker (Algorithm 2) on models built in the test: hand-
 * constructed ferns whose update is known, image-dependent ferns, fixed point
 * vs the float reference, SIMD vs scalar, start from landmarks and box, lost
 * and reset, and the no-allocation property of libfm.a. */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <unistd.h>

#include "fm.h"
#include "runtime/geometry.h"
#include "runtime/sample.h"
#include "test_model_fixture.h"
#include "test_model_rig.h"
#include "trainer/model.h"
#include "trainer/train.h"

static uint8_t g_img[480][640];

static fm_image image_of(int w, int h)
{
    fm_image im = {&g_img[0][0], w, h, 640, 1};
    return im;
}

START_TEST(test_known_update)
{
    fmt_model fm;
    fx_hand_model(&fm);
    fm_tracker_config cfg;
    fm_tracker_config_default(&cfg);
    cfg.n_init = 1;
    cfg.start_passes = 0;
    cfg.lost_contrast = 0; /* the known update runs on a flat frame */
    cfg.refine_px = 0;     /* one pass per frame: Algorithm 2's update alone */
    rig r;
    rig_open(&r, &fm, &cfg);
    memset(g_img, 128, sizeof g_img);
    fm_image im = image_of(320, 240);
    fm_result res;
    ck_assert_int_eq(fm_track(r.tracker, &im, &res), FM_E_NOT_STARTED);
    ck_assert_int_eq(res.state, FM_STATE_NONE);
    /* a box around the image centre: frontal, neutral, T = (tx, ty, tz) */
    ck_assert_int_eq(fm_tracker_start_box(r.tracker, &im, 100, 60, 120, 120), FM_OK);
    ck_assert_int_eq(fm_track(r.tracker, &im, &res), FM_OK);
    ck_assert_int_eq(res.state, FM_STATE_TRACKED);
    ck_assert_uint_eq(res.frame, 1);
    fm_motion first = res.motion;
    /* x_l = (a_s, R' R_s^-1 R_s = R' = I, T') then 6 fern updates */
    ck_assert_float_eq_tol(res.motion.expr[0], 0.8f, 2e-3f);
    ck_assert_float_eq_tol(res.motion.expr[1], 0.7f, 2e-3f); /* clamped at every update */
    ck_assert_float_eq_tol(res.motion.rot[0], 1.0f, 1e-6f);
    /* the box start placed the face: ring width 12 cm over 120 px at f = 600 */
    float tz = -600.0f * 12.0f / 120.0f;
    ck_assert_float_eq_tol(res.motion.trans[2], tz, 0.05f);
    /* second frame: translation x grows by another 6 * 0.2 */
    ck_assert_int_eq(fm_track(r.tracker, &im, &res), FM_OK);
    ck_assert_float_eq_tol(res.raw_motion.trans[0] - first.trans[0], 1.2f, 2e-3f); /* unfiltered */
    ck_assert_float_eq_tol(res.motion.expr[1], 0.7f, 2e-3f);
    ck_assert_uint_eq(res.frame, 2);
    /* landmarks are the projection of the motion */
    float xy[2 * FM_MAX_LANDMARKS];
    ck_assert_int_eq(fm_model_project(r.model, &res.motion, 320, 240, xy, 2 * FM_MAX_LANDMARKS), FM_OK);
    ck_assert_int_eq(res.n_landmarks, 8);
    for (int k = 0; k < 16; k++)
        ck_assert_float_eq_tol(res.landmarks[k], xy[k], 1e-3f);
    ck_assert_float_eq_tol(res.confidence, 1.0f, 1e-6f); /* L = 1: no spread */
    /* reset */
    ck_assert_int_eq(fm_reset(r.tracker), FM_OK);
    ck_assert_int_eq(fm_track(r.tracker, &im, &res), FM_E_NOT_STARTED);
    rig_close(&r);
    fmt_model_free(&fm);
}
END_TEST

/* cfg.lost_jump: the hand model moves the head 6 x 0.2 = 1.2 cm across the
 * view every frame, a twelfth of its 14 cm face; a bound 7 % below that move
 * loses the frame, one 7 % above keeps it, 0 turns the test off. */
START_TEST(test_lost_jump)
{
    fmt_model fm;
    fx_hand_model(&fm);
    float face = 0;
    for (int a = 0; a < 3; a++) {
        float lo = fm.b0[a], hi = fm.b0[a];
        for (int k = 1; k < fm.n_landmarks; k++) {
            lo = fminf(lo, fm.b0[3 * k + a]);
            hi = fmaxf(hi, fm.b0[3 * k + a]);
        }
        face = fmaxf(face, hi - lo);
    }
    ck_assert_float_eq_tol(face, 14.0f, 1e-4f);
    const float bounds[4] = {1.07f * 1.2f / face, 0.93f * 1.2f / face, 0.0f, FM_LOST_JUMP_DEFAULT};
    const fm_status want[4] = {FM_OK, FM_E_LOST, FM_OK, FM_OK};
    fm_motion mo; /* a tracked motion (the first case's), to start from */
    memset(g_img, 128, sizeof g_img);
    fm_image im = image_of(320, 240);
    for (int c = 0; c < 4; c++) {
        fm_tracker_config cfg;
        fm_tracker_config_default(&cfg);
        cfg.n_init = 1;
        cfg.start_passes = 0;
        cfg.lost_contrast = 0;
        cfg.refine_px = 0;
        cfg.lost_jump = bounds[c];
        rig r;
        rig_open(&r, &fm, &cfg);
        fm_result res;
        ck_assert_int_eq(fm_tracker_start_box(r.tracker, &im, 100, 60, 120, 120), FM_OK);
        for (int f = 0; f < 3; f++) {
            fm_status st = fm_track(r.tracker, &im, &res);
            ck_assert_msg(st == (f == 0 ? want[c] : want[c] == FM_OK ? FM_OK : FM_E_LOST),
                          "lost_jump %g frame %d: %s", (double)bounds[c], f, fm_strerror(st));
            ck_assert_int_eq(res.state, st == FM_OK ? FM_STATE_TRACKED : FM_STATE_LOST);
        }
        /* a start from a motion whose passes move the head 1.2 cm each */
        cfg.start_passes = 1;
        rig_close(&r);
        rig_open(&r, &fm, &cfg);
        if (c == 0)
            mo = res.motion;
        ck_assert_int_eq(fm_tracker_start_motion(r.tracker, &im, &mo), want[c]);
        rig_close(&r);
    }
    /* out of range */
    fm_tracker_config cfg;
    fm_tracker_config_default(&cfg);
    rig r;
    rig_open(&r, &fm, &cfg);
    size_t need;
    ck_assert_int_eq(fm_tracker_size(r.model, &cfg, &need), FM_OK);
    cfg.lost_jump = -1;
    ck_assert_int_eq(fm_tracker_size(r.model, &cfg, &need), FM_E_ARG);
    cfg.lost_jump = NAN;
    ck_assert_int_eq(fm_tracker_size(r.model, &cfg, &need), FM_E_ARG);
    rig_close(&r);
    fmt_model_free(&fm);
}
END_TEST

/* One fern comparing a point on the face's right (image right) with one on
 * its left: the brighter side decides the translation update. */
START_TEST(test_image_decides)
{
    fmt_model fm;
    fx_params p;
    fx_default(&p);
    p.n_expr = 1;
    p.n_landmarks = 8;
    p.n_setup = 1;
    p.n_stages = 1;
    p.n_points = 2;
    p.n_ferns = 1;
    p.depth = 1;
    fx_build(&fm, &p, 5);
    float *x = fm.setup_x;
    memset(x, 0, 8 * sizeof(float));
    x[1] = 1;
    x[7] = -60;
    fmt_stage *s = &fm.stages[0];
    s->point_landmark[0] = 0; /* angle 0: +X, image right */
    s->point_landmark[1] = 4; /* angle pi: -X, image left */
    memset(s->point_offset, 0, 6 * sizeof(float));
    fmt_fern *f = &s->ferns[0];
    f->pair_a[0] = 0;
    f->pair_b[0] = 1;
    f->thresh[0] = 0;
    memset(f->bins, 0, 16 * sizeof(float));
    f->bins[5] = -0.5f;    /* bin 0: right not brighter: trans x -0.5 */
    f->bins[8 + 5] = 0.5f; /* bin 1: right brighter: +0.5 */
    fm_tracker_config cfg;
    fm_tracker_config_default(&cfg);
    cfg.n_init = 1;
    cfg.start_passes = 0;
    for (int flip = 0; flip < 2; flip++) {
        for (int y = 0; y < 240; y++)
            for (int xx = 0; xx < 320; xx++)
                g_img[y][xx] = (uint8_t)(((xx >= 160) ^ flip) ? 200 : 50);
        rig r;
        rig_open(&r, &fm, &cfg);
        fm_image im = image_of(320, 240);
        ck_assert_int_eq(fm_tracker_start_box(r.tracker, &im, 99.5f, 59.5f, 120, 120), FM_OK);
        fm_result res;
        ck_assert_int_eq(fm_track(r.tracker, &im, &res), FM_OK);
        /* the box start put the ring centre at T x = 0 (box centred, ring symmetric) */
        float want = flip ? -0.5f : 0.5f;
        ck_assert_float_eq_tol(res.motion.trans[0], want, 0.02f);
        rig_close(&r);
    }
    fmt_model_free(&fm);
}
END_TEST

static void textured_image(unsigned seed)
{
    fx_texture(&g_img[0][0], 640, 480, 640, seed, 0, 0);
}

/* The same frames through three trackers: SIMD fixed point, scalar fixed
 * point (must be identical) and the float reference (within 0.1 px). */
/* _i 1: the same model with its bins in a basis of rank 6 (of 11). */
START_TEST(test_fixed_vs_float_vs_scalar)
{
    fmt_model fm;
    fx_tracking_model(&fm, 77);
    if (_i)
        ck_assert_int_eq(fmt_model_factor_bins(&fm, 6, 1.0, NULL), FM_OK);
    fm_tracker_config cfg[4];
    rig r[4];
    for (int i = 0; i < 4; i++) {
        fm_tracker_config_default(&cfg[i]);
        cfg[i].force_scalar = i == 1;
        cfg[i].float_reference = i >= 2;
        cfg[i].lost_spread_px = 1000;
        rig_open_bits(&r[i], &fm, &cfg[i], i == 3 ? 16 : 8);
    }
    ck_assert(strstr(fm_tracker_kernels(r[1].tracker), "sample=c") != NULL);
    ck_assert(strstr(fm_tracker_kernels(r[2].tracker), "float reference") != NULL);
    textured_image(3);
    fm_image im = image_of(640, 480); /* twice the training size: focal x2 */
    float worst = 0, worst16 = 0, first16 = 0;
    for (int i = 0; i < 4; i++)
        ck_assert_int_eq(fm_tracker_start_box(r[i].tracker, &im, 220, 140, 200, 200), FM_OK);
    for (int frame = 0; frame < 8; frame++) {
        fm_result res[4];
        for (int i = 0; i < 4; i++)
            ck_assert_int_eq(fm_track(r[i].tracker, &im, &res[i]), FM_OK);
        ck_assert_mem_eq(&res[0].motion, &res[1].motion, sizeof res[0].motion);
        for (int k = 0; k < 2 * res[0].n_landmarks; k++) {
            float d = fabsf(res[0].landmarks[k] - res[2].landmarks[k]);
            worst = d > worst ? d : worst;
            d = fabsf(res[0].landmarks[k] - res[3].landmarks[k]);
            worst16 = d > worst16 ? d : worst16;
            if (frame == 0)
                first16 = worst16;
        }
    }
    fprintf(stderr, "%sfixed vs float reference: max landmark difference %.4f px; "
                    "8-bit vs 16-bit bins (float): %.4f px on the first frame, %.4f px over 8\n",
            _i ? "basis: " : "", (double)worst, (double)first16, (double)worst16);
    ck_assert(worst <= 0.1f);
    /* 8-bit bins keep each fern's largest output to 1/127 (the per-fern shift
     * of model_write.c), so on the first frame, where both trackers come from
     * the same start, their landmarks agree within half a pixel (0.31 px
     * measured). From then on each starts from its own previous result and
     * this random regressor amplifies the gap (3.4 px by frame 8), which
     * measures the feedback, not the quantization: only the first frame is
     * bounded. */
    ck_assert_msg(first16 <= 0.5f, "8-bit vs 16-bit bins: %.4f px on the first frame", (double)first16);
    for (int i = 0; i < 4; i++)
        rig_close(&r[i]);
    fmt_model_free(&fm);
}
END_TEST

/* The runtime evaluates the regressor the trainer trained: with one setup
 * shot, x_l = (a_s, R', T'), and the result must match the trainer's float
 * cascade fmt_regress_apply from that x (16-bit bins: quantization far below
 * the tolerance), in each appearance mode (rank, log, logz, raw: the same ferns and
 * motions); the modes must also give different results, or the mode would
 * not reach the ferns. _i 1: the bins in a basis of rank 5 (of 11), whose
 * stage update (coefficients summed, expanded, clamped once) the cascade
 * evaluates the same way. */
START_TEST(test_matches_trainer_cascade)
{
    static const int modes[4] = {FM_APPEARANCE_RANK, FM_APPEARANCE_LOG, FM_APPEARANCE_LOGZ,
                                 FM_APPEARANCE_RAW};
    float first_xy[4][2];
    for (int mi = 0; mi < 4; mi++) {
        fmt_model fm;
        fx_params p;
        fx_default(&p);
        p.n_expr = 4;
        p.n_landmarks = 16;
        p.n_setup = 1;
        p.n_stages = 4;
        p.n_points = 60;
        p.n_ferns = 30;
        p.depth = 4;
        p.bin_amp = 0.2f;
        fx_build(&fm, &p, 99); /* reseeds fx_rand: every mode sees the same trials */
        fm.hist_norm = modes[mi];
        if (_i)
            ck_assert_int_eq(fmt_model_factor_bins(&fm, 5, 1.0, NULL), FM_OK);
        textured_image(8);
        fm_image im = image_of(320, 240);
        int worst_frame = -1;
        float worst = 0;
        for (int trial = 0; trial < 10; trial++) {
            fm_tracker_config cfg;
            fm_tracker_config_default(&cfg);
            cfg.n_init = 1;
            cfg.start_passes = 0;
            cfg.lost_spread_px = 1e9f;
            cfg.float_reference = trial & 1;
            rig r;
            rig_open_bits(&r, &fm, &cfg, 16);
            fm_motion mo;
            memset(&mo, 0, sizeof mo);
            mo.n_expr = p.n_expr;
            float ax[3] = {fx_rand() - 0.5f, fx_rand() - 0.5f, fx_rand() - 0.5f};
            fm__quat_from_axis_angle(ax, 0.3f * fx_rand(), mo.rot);
            mo.trans[0] = 3 * (fx_rand() - 0.5f);
            mo.trans[1] = 3 * (fx_rand() - 0.5f);
            mo.trans[2] = -60 + 5 * (fx_rand() - 0.5f);
            ck_assert_int_eq(fm_tracker_start_motion(r.tracker, &im, &mo), FM_OK);
            fm_result res;
            ck_assert_int_eq(fm_track(r.tracker, &im, &res), FM_OK);
            /* the trainer's cascade from x_l = (a_s, R', T') */
            float x[16];
            memcpy(x, fm.setup_x, (size_t)p.n_expr * sizeof(float));
            fm__quat_normalize(mo.rot);
            memcpy(x + p.n_expr, mo.rot, 4 * sizeof(float));
            memcpy(x + p.n_expr + 4, mo.trans, 3 * sizeof(float));
            ck_assert_int_eq(fmt_regress_apply(&fm, &im, x), FM_OK);
            fm_motion want;
            memset(&want, 0, sizeof want);
            want.n_expr = p.n_expr;
            memcpy(want.expr, x, (size_t)p.n_expr * sizeof(float));
            memcpy(want.rot, x + p.n_expr, 4 * sizeof(float));
            memcpy(want.trans, x + p.n_expr + 4, 3 * sizeof(float));
            float xy[2 * FM_MAX_LANDMARKS];
            fm_model_project(r.model, &want, 320, 240, xy, 2 * FM_MAX_LANDMARKS);
            for (int k = 0; k < 2 * p.n_landmarks; k++) {
                float d = fabsf(xy[k] - res.landmarks[k]);
                if (d > worst) {
                    worst = d;
                    worst_frame = trial;
                }
            }
            if (trial == 0)
                memcpy(first_xy[mi], res.landmarks, sizeof first_xy[mi]);
            rig_close(&r);
        }
        fprintf(stderr,
                "runtime vs trainer cascade%s, appearance mode %d: max landmark difference %.4f px "
                "(trial %d)\n",
                _i ? " (basis)" : "", modes[mi], (double)worst, worst_frame);
        ck_assert(worst <= 0.05f);
        for (int j = 0; j < mi; j++) /* the mode changes what the ferns see */
            ck_assert(fabsf(first_xy[j][0] - first_xy[mi][0]) +
                          fabsf(first_xy[j][1] - first_xy[mi][1]) > 1e-3f);
        fmt_model_free(&fm);
    }
}
END_TEST

START_TEST(test_start_landmarks)
{
    fmt_model fm;
    fx_params p;
    fx_default(&p);
    p.n_landmarks = 20;
    fx_build(&fm, &p, 31);
    fm_tracker_config cfg;
    fm_tracker_config_default(&cfg);
    cfg.start_passes = 0;
    rig r;
    rig_open(&r, &fm, &cfg);
    fm_motion truth;
    memset(&truth, 0, sizeof truth);
    truth.n_expr = p.n_expr;
    float ax[3] = {0.3f, 1.0f, 0.1f};
    fm__quat_from_axis_angle(ax, 0.35f, truth.rot);
    truth.trans[0] = 3;
    truth.trans[1] = -2;
    truth.trans[2] = -55;
    float xy[2 * FM_MAX_LANDMARKS];
    ck_assert_int_eq(fm_model_project(r.model, &truth, 320, 240, xy, 2 * FM_MAX_LANDMARKS), FM_OK);
    xy[6] = NAN; /* one landmark missing */
    textured_image(1);
    fm_image im = image_of(320, 240);
    ck_assert_int_eq(fm_tracker_start_landmarks(r.tracker, &im, xy, 20), FM_OK);
    /* start_passes = 0: the first fm_track regresses from the fitted pose;
     * with zero-mean random ferns the pose moves little, so check the fit
     * through a model with no stages instead: compare the projections */
    ck_assert_int_eq(fm_tracker_start_landmarks(r.tracker, &im, xy, 19), FM_E_ARG);
    float few[2 * FM_MAX_LANDMARKS];
    for (int k = 0; k < 40; k++)
        few[k] = k < 10 ? xy[k] : NAN;
    ck_assert_int_eq(fm_tracker_start_landmarks(r.tracker, &im, few, 20), FM_E_ARG);
    rig_close(&r);

    /* a model without stages: fm_track returns the initial shape's pose */
    for (int t = 0; t < fm.n_stages; t++) {
        free(fm.stages[t].point_landmark);
        free(fm.stages[t].point_offset);
        for (int k = 0; k < fm.stages[t].n_ferns; k++)
            free(fm.stages[t].ferns[k].bins);
        free(fm.stages[t].ferns);
    }
    fm.n_stages = 0;
    /* one setup shot at neutral expression and identity rotation: x_l = (0, R', T') */
    fm.n_setup = 1;
    memset(fm.setup_x, 0, (size_t)fmt_dim(p.n_expr) * sizeof(float));
    fm.setup_x[p.n_expr] = 1;
    fm.setup_x[p.n_expr + 6] = -60;
    fm.n_aug = 0;
    cfg.n_init = 1;
    rig_open(&r, &fm, &cfg);
    ck_assert_int_eq(fm_tracker_start_landmarks(r.tracker, &im, xy, 20), FM_OK);
    fm_result res;
    ck_assert_int_eq(fm_track(r.tracker, &im, &res), FM_OK);
    float qd[4], qc[4];
    fm__quat_conj(truth.rot, qc);
    fm__quat_mul(res.motion.rot, qc, qd);
    ck_assert_msg(fm__quat_angle(qd) < 2e-3f, "rotation error %g rad", (double)fm__quat_angle(qd));
    for (int c = 0; c < 3; c++)
        ck_assert_float_eq_tol(res.motion.trans[c], truth.trans[c], 0.05f);
    rig_close(&r);
    fmt_model_free(&fm);
}
END_TEST

START_TEST(test_lost_and_args)
{
    fmt_model fm;
    fx_params p;
    fx_default(&p);
    fx_build(&fm, &p, 41);
    fm_tracker_config cfg;
    fm_tracker_config_default(&cfg);
    cfg.start_passes = 0;
    rig r;
    rig_open(&r, &fm, &cfg);
    textured_image(2);
    fm_image im = image_of(320, 240);
    /* a face box far off the frame: every landmark outside -> lost */
    ck_assert_int_eq(fm_tracker_start_box(r.tracker, &im, 2000, 2000, 100, 100), FM_OK);
    fm_result res;
    ck_assert_int_eq(fm_track(r.tracker, &im, &res), FM_E_LOST);
    ck_assert_int_eq(res.state, FM_STATE_LOST);
    ck_assert_int_eq(fm_track(r.tracker, &im, &res), FM_E_LOST); /* stays lost until a start */
    ck_assert_int_eq(fm_tracker_start_box(r.tracker, &im, 100, 60, 120, 120), FM_OK);
    ck_assert_int_eq(fm_track(r.tracker, &im, &res), FM_OK);
    /* a tight spread threshold declares divergence */
    rig r2;
    cfg.lost_spread_px = 1e-4f;
    rig_open(&r2, &fm, &cfg);
    ck_assert_int_eq(fm_tracker_start_box(r2.tracker, &im, 100, 60, 120, 120), FM_OK);
    ck_assert_int_eq(fm_track(r2.tracker, &im, &res), FM_E_LOST);
    ck_assert(res.spread_px > 1e-4f && res.confidence < 1.0f);
    rig_close(&r2);
    /* a featureless frame is no face: lost (cfg.lost_contrast), whether
     * started from a box or by the search */
    memset(g_img, 90, sizeof g_img);
    ck_assert_int_eq(fm_tracker_start_box(r.tracker, &im, 100, 60, 120, 120), FM_OK); /* 0 passes */
    ck_assert_int_eq(fm_track(r.tracker, &im, &res), FM_E_LOST);
    ck_assert(res.state == FM_STATE_LOST && res.contrast < 1e-3f);
    ck_assert_int_eq(fm_tracker_start_search(r.tracker, &im), FM_E_LOST);
    textured_image(2);
    /* a 1x1 frame and a YUYV-like strided frame: no crash, a status */
    fm_image tiny = {&g_img[0][0], 1, 1, 1, 1};
    fm_status ts = fm_tracker_start_box(r.tracker, &tiny, 0, 0, 2, 2);
    ck_assert(ts == FM_OK || ts == FM_E_LOST);
    ts = fm_track(r.tracker, &tiny, &res);
    ck_assert(ts == FM_OK || ts == FM_E_LOST);
    fm_image yuyv = {&g_img[0][0], 320, 240, 640, 2};
    ts = fm_tracker_start_box(r.tracker, &yuyv, 100, 60, 120, 120);
    ck_assert(ts == FM_OK || ts == FM_E_LOST);
    ts = fm_track(r.tracker, &yuyv, &res);
    ck_assert(ts == FM_OK || ts == FM_E_LOST);
    /* bad arguments */
    ck_assert_int_eq(fm_tracker_start_search(NULL, &im), FM_E_ARG);
    fm_image bad = im;
    bad.stride = 10;
    ck_assert_int_eq(fm_track(r.tracker, &bad, &res), FM_E_IMAGE);
    ck_assert_int_eq(fm_tracker_start_box(r.tracker, &im, 0, 0, 0, 10), FM_E_ARG);
    ck_assert_int_eq(fm_tracker_start_box(r.tracker, &im, NAN, 0, 10, 10), FM_E_ARG);
    size_t need;
    fm_tracker_config c2;
    fm_tracker_config_default(&c2);
    c2.n_init = FM_MAX_L + 1;
    ck_assert_int_eq(fm_tracker_size(r.model, &c2, &need), FM_E_ARG);
    fm_tracker *t2;
    uint8_t mem[16];
    ck_assert_int_eq(fm_tracker_init(mem, sizeof mem, r.model, NULL, FM_VERSION_NUMBER + 1, &t2),
                     FM_E_VERSION);
    ck_assert_int_eq(fm_tracker_init(mem, sizeof mem, r.model, NULL, FM_VERSION_NUMBER, &t2),
                     FM_E_SMALL_BUFFER);
    rig_close(&r);
    fmt_model_free(&fm);
}
END_TEST

/* A face tracked wholly off the frame (lost_outside = 1 keeps it tracked):
 * the face-region warm-up of the next frame must not read outside the image.
 * The image starts right after an inaccessible page, so a read before row 0
 * faults (the forked test then fails). */
START_TEST(test_off_frame_reads_stay_inside)
{
    fmt_model fm;
    fx_params p;
    fx_default(&p);
    fx_build(&fm, &p, 43);
    fm_tracker_config cfg;
    fm_tracker_config_default(&cfg);
    cfg.start_passes = 0;
    cfg.lost_outside = 1.0f;
    cfg.lost_contrast = 0.0f;
    cfg.lost_spread_px = 1e6f;
    rig r;
    rig_open(&r, &fm, &cfg);
    long page = sysconf(_SC_PAGESIZE);
    size_t img_bytes = (size_t)320 * 240, span = ((img_bytes + (size_t)page - 1) / (size_t)page + 2) * (size_t)page;
    uint8_t *base = mmap(NULL, span, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    ck_assert(base != MAP_FAILED);
    ck_assert_int_eq(mprotect(base, (size_t)page, PROT_NONE), 0); /* guard before the image */
    uint8_t *pix = base + page;
    for (size_t i = 0; i < img_bytes; i++)
        pix[i] = (uint8_t)(i * 37u + (i >> 7));
    fm_image im = {pix, 320, 240, 320, 1};
    const float boxes[4][2] = {{-1500, -40}, {-600, 0}, {-3000, -3000}, {3000, 3000}};
    for (int b = 0; b < 4; b++) {
        ck_assert_int_eq(fm_tracker_start_box(r.tracker, &im, boxes[b][0], boxes[b][1], 120, 120), FM_OK);
        fm_result res;
        for (int f = 0; f < 3; f++) {
            fm_status st = fm_track(r.tracker, &im, &res);
            ck_assert(st == FM_OK || st == FM_E_LOST);
            if (st != FM_OK)
                break;
        }
    }
    munmap(base, span);
    rig_close(&r);
    fmt_model_free(&fm);
}
END_TEST

/* fm_tracker_footprint: a frame that agrees with another only inside the
 * box the call read gives the same result bit for bit (whatever lies
 * outside), with the tracker's state undone by copying its memory back;
 * on the scalar and the best kernels, with the face in the middle and
 * partly off the frame's left edge (the box then clamped to it). */
START_TEST(test_footprint_decides_nothing_outside)
{
    fmt_model fm;
    fx_tracking_model(&fm, 77);
    static uint8_t other[480][640];
    for (int level = 0; level < 2; level++) {
        fm_tracker_config cfg;
        fm_tracker_config_default(&cfg);
        cfg.lost_spread_px = 1000;
        cfg.force_scalar = level == 0;
        rig off;
        rig_open(&off, &fm, &cfg); /* footprint 0 */
        int box[4] = {-7, -7, -7, -7};
        ck_assert_int_eq(fm_tracker_footprint(off.tracker, box), FM_E_UNSUPPORTED);
        ck_assert_int_eq(fm_tracker_footprint(NULL, box), FM_E_ARG);
        rig_close(&off);
        cfg.footprint = 1;
        rig r;
        rig_open(&r, &fm, &cfg);
        ck_assert_int_eq(fm_tracker_footprint(r.tracker, NULL), FM_E_ARG);
        ck_assert_int_eq(fm_tracker_footprint(r.tracker, box), FM_E_NOT_STARTED);
        ck_assert_int_eq(box[0], -7); /* untouched */
        size_t need;
        ck_assert_int_eq(fm_tracker_size(r.model, &cfg, &need), FM_OK);
        void *undo = malloc(need);
        fm_image im = image_of(640, 480);
        const float start_x[2] = {220, -60};
        for (int b = 0; b < 2; b++) {
            fx_texture(&g_img[0][0], 640, 480, 640, 3, 0, 0);
            ck_assert_int_eq(fm_tracker_start_box(r.tracker, &im, start_x[b], 140, 200, 200), FM_OK);
            ck_assert_int_eq(fm_tracker_footprint(r.tracker, box), FM_OK);
            int at_edge = 0, tracked = 0;
            for (int frame = 0; frame < 6; frame++) {
                fx_texture(&g_img[0][0], 640, 480, 640, 3, 2.5f * (float)frame, 1.5f * (float)frame);
                memcpy(undo, r.tracker_mem, need);
                fm_result a, c;
                memset(&a, 0, sizeof a); /* fm_track sets fields, not padding */
                memset(&c, 0, sizeof c);
                const fm_status sa = fm_track(r.tracker, &im, &a);
                if (fm_tracker_footprint(r.tracker, box) != FM_OK)
                    break; /* lost before sampling: nothing to compare */
                ck_assert(0 <= box[0] && box[0] <= box[2] && box[2] <= 639);
                ck_assert(0 <= box[1] && box[1] <= box[3] && box[3] <= 479);
                ck_assert_msg(box[2] - box[0] < 600 || b == 1, "box %d..%d", box[0], box[2]);
                at_edge |= box[0] == 0;
                /* the same pixels inside the box, noise outside */
                for (int y = 0; y < 480; y++)
                    for (int x = 0; x < 640; x++)
                        other[y][x] = x >= box[0] && x <= box[2] && y >= box[1] && y <= box[3]
                                          ? g_img[y][x]
                                          : (uint8_t)((x * 131u + y * 71u + (unsigned)frame * 7u) ^ 0x5a);
                memcpy(r.tracker_mem, undo, need);
                fm_image io = {&other[0][0], 640, 480, 640, 1};
                const fm_status sc = fm_track(r.tracker, &io, &c);
                ck_assert_int_eq(sa, sc);
                ck_assert_mem_eq(&a, &c, sizeof a);
                int box2[4];
                ck_assert_int_eq(fm_tracker_footprint(r.tracker, box2), FM_OK);
                ck_assert_mem_eq(box, box2, sizeof box);
                tracked += sa == FM_OK;
                if (sa != FM_OK)
                    break;
            }
            ck_assert_int_ge(tracked, 1);
            if (b == 1)
                ck_assert_msg(at_edge, "the face off the left edge: the box starts at 0");
        }
        /* fm_reset forgets it */
        ck_assert_int_eq(fm_reset(r.tracker), FM_OK);
        ck_assert_int_eq(fm_tracker_footprint(r.tracker, box), FM_E_NOT_STARTED);
        free(undo);
        rig_close(&r);
    }
    fmt_model_free(&fm);
}
END_TEST

/* What libfm.a may call: an allowlist of ISO C99 <string.h> and <math.h>
 * functions (no GNU extensions: sincosf, which GCC makes of a sinf and a
 * cosf of the same angle, is not C99, and a strict libm has none; the
 * Makefile builds the runtime with -fno-builtin-sinf -fno-builtin-cosf),
 * and the compiler's own runtime (libgcc helpers, the stack protector, the
 * sanitizers). Everything else undefined in one object must be defined in
 * another of the archive. So the runtime is allocation-free and does no
 * I/O by construction (no malloc, no stdio, no getenv, no system calls). */
static int c99_allowed(const char *sym)
{
    static const char *const str[] = {"memcpy", "memmove", "memset", "memcmp", "memchr", "strlen",
                                      "strcmp", "strncmp", "strchr", "strrchr"};
    /* <math.h> of C99 (7.12), each also with the f suffix */
    static const char *const math[] = {
        "acos", "asin", "atan", "atan2", "cos", "sin", "tan", "acosh", "asinh", "atanh", "cosh",
        "sinh", "tanh", "exp", "exp2", "expm1", "frexp", "ldexp", "log", "log10", "log1p", "log2",
        "logb", "modf", "scalbn", "cbrt", "fabs", "hypot", "pow", "sqrt", "erf", "erfc", "ceil",
        "floor", "nearbyint", "rint", "lrint", "round", "lround", "trunc", "fmod", "remainder",
        "copysign", "nextafter", "fdim", "fmax", "fmin", "fma"};
    /* the toolchain's runtime, not libc */
    static const char *const prefix[] = {"__stack_chk_", "__x86.get_pc_thunk.", "__aeabi_",
                                         "__asan_", "__ubsan_", "__sanitizer_"};
    static const char *const exact[] = {"_GLOBAL_OFFSET_TABLE_", "__divdi3", "__udivdi3", "__moddi3",
                                        "__umoddi3", "__divmoddi4", "__udivmoddi4"};
    for (size_t i = 0; i < sizeof str / sizeof str[0]; i++)
        if (!strcmp(sym, str[i]))
            return 1;
    for (size_t i = 0; i < sizeof math / sizeof math[0]; i++) {
        size_t l = strlen(math[i]);
        if (!strncmp(sym, math[i], l) && (sym[l] == 0 || (sym[l] == 'f' && sym[l + 1] == 0)))
            return 1;
    }
    for (size_t i = 0; i < sizeof prefix / sizeof prefix[0]; i++)
        if (!strncmp(sym, prefix[i], strlen(prefix[i])))
            return 1;
    for (size_t i = 0; i < sizeof exact / sizeof exact[0]; i++)
        if (!strcmp(sym, exact[i]))
            return 1;
    return 0;
}

START_TEST(test_libfm_calls_only_c99)
{
    const char *b = getenv("FM_BUILD");
    char cmd[600];
    /* -A: every line names its object; U lines are references, others definitions */
    snprintf(cmd, sizeof cmd, "nm -A %s/lib/libfm.a 2>/dev/null", b ? b : "build");
    FILE *f = popen(cmd, "r");
    ck_assert_ptr_nonnull(f);
    static char defined[4096][64], undefined[4096][64];
    int nd = 0, nu = 0;
    char line[512];
    while (fgets(line, sizeof line, f)) {
        char type[8], sym[64];
        const char *p = strrchr(line, ':'); /* past "lib.a:obj.o:" */
        if (!p)
            continue;
        if (sscanf(p + 1, " U %63s", sym) == 1) {
            ck_assert_int_lt(nu, 4096);
            snprintf(undefined[nu++], sizeof undefined[0], "%s", sym);
        } else if (sscanf(p + 1, "%*s %7s %63s", type, sym) == 2 && strchr("TDBRtdbr", type[0])) {
            ck_assert_int_lt(nd, 4096);
            snprintf(defined[nd++], sizeof defined[0], "%s", sym);
        }
    }
    pclose(f);
    ck_assert_msg(nu > 5 && nd > 20, "nm listed %d references, %d definitions (is %s/lib/libfm.a there?)",
                  nu, nd, b ? b : "build");
    int libc = 0;
    for (int i = 0; i < nu; i++) {
        int inside = 0;
        for (int j = 0; j < nd && !inside; j++)
            inside = !strcmp(undefined[i], defined[j]);
        if (inside)
            continue;
        libc++;
        ck_assert_msg(c99_allowed(undefined[i]), "libfm.a calls %s, which is not on the C99 allowlist",
                      undefined[i]);
    }
    ck_assert_msg(libc >= 3, "only %d calls out of libfm.a (memcpy, memset, sqrtf at least)", libc);
    /* the list itself: a GNU extension and the forbidden calls are not on it */
    static const char *const never[] = {"sincosf", "sincos", "malloc", "free", "fopen", "printf",
                                        "getenv", "read", "write", "open", "exp10f"};
    for (size_t i = 0; i < sizeof never / sizeof never[0]; i++)
        ck_assert_msg(!c99_allowed(never[i]), "%s is allowed", never[i]);
}
END_TEST

static Suite *track_suite(void)
{
    Suite *s = suite_create("model_track");
    TCase *tc = tcase_create("track");
    tcase_set_timeout(tc, 60);
    tcase_add_test(tc, test_known_update);
    tcase_add_test(tc, test_lost_jump);
    tcase_add_test(tc, test_image_decides);
    tcase_add_loop_test(tc, test_fixed_vs_float_vs_scalar, 0, 2);
    tcase_add_loop_test(tc, test_matches_trainer_cascade, 0, 2);
    tcase_add_test(tc, test_start_landmarks);
    tcase_add_test(tc, test_lost_and_args);
    tcase_add_test(tc, test_off_frame_reads_stay_inside);
    tcase_add_test(tc, test_footprint_decides_nothing_outside);
    tcase_add_test(tc, test_libfm_calls_only_c99);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(track_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed == 0 ? EXIT_SUCCESS : EXIT_FAILURE;
}
