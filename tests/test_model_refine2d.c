/* Check suite: the optional 2D landmark refinement section of model.bin
 * (docs/model-format.md, runtime/refine2d.h) - its frame geometry, writer ->
 * reader round trip, corrupt sections rejected, and the tracker applying a
 * hand-made refinement exactly (a constant move of every landmark, computed
 * by hand), the same at every kernel level, and not at all with
 * cfg.refine2d = 0. */
#include <check.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fm.h"
#include "runtime/format/model_format.h"
#include "runtime/format/model_internal.h"
#include "runtime/refine2d.h"
#include "runtime/sample.h"
#include "test_model_fixture.h"
#include "test_model_load.h"
#include "trainer/model.h"

/* n_stages refinement stages of n_ferns depth-2 ferns on 10 points. With
 * shift_u, shift_v finite, every bin of every fern moves every landmark by
 * (shift_u, shift_v) / n_ferns per stage (frame units, cm); else random bins. */
static void add_refine2d(fmt_model *m, int n_stages, int n_ferns, float shift_u, float shift_v)
{
    const int nl = m->n_landmarks, D = 2 * nl, depth = 2, nb = 1 << depth;
    m->n_refine2d = n_stages;
    m->refine2d_depth = depth;
    m->refine2d = calloc((size_t)n_stages, sizeof(fmt_stage));
    for (int t = 0; t < n_stages; t++) {
        fmt_stage *s = &m->refine2d[t];
        s->n_points = 10;
        s->point_landmark = calloc(10, sizeof(int32_t));
        s->point_offset = calloc(30, sizeof(float));
        for (int q = 0; q < 10; q++) {
            s->point_landmark[q] = q % nl;
            for (int c = 0; c < 3; c++)
                s->point_offset[3 * q + c] = (fx_rand() - 0.5f) * 1.5f;
        }
        s->n_ferns = n_ferns;
        s->ferns = calloc((size_t)n_ferns, sizeof(fmt_fern));
        for (int k = 0; k < n_ferns; k++) {
            fmt_fern *f = &s->ferns[k];
            for (int j = 0; j < depth; j++) {
                f->pair_a[j] = (uint16_t)(j % 10);
                f->pair_b[j] = (uint16_t)((j + 3) % 10);
                f->thresh[j] = (int16_t)((fx_rand() - 0.5f) * 40.0f);
            }
            f->bins = calloc((size_t)nb * D, sizeof(float));
            for (int i = 0; i < nb * D; i++)
                f->bins[i] = isfinite(shift_u) ? ((i % D) % 2 == 0 ? shift_u : shift_v) / (float)n_ferns
                                               : (fx_rand() - 0.5f) * 0.2f;
        }
    }
}

static uint8_t *refine_model(size_t *n, int n_stages, float su, float sv)
{
    fmt_model fm;
    fx_tracking_model(&fm, 5);
    add_refine2d(&fm, n_stages, 4, su, sv);
    uint8_t *buf;
    ck_assert_int_eq(fmt_model_serialize(&fm, &buf, n), FM_OK);
    fmt_model_free(&fm);
    return buf;
}

START_TEST(test_frame_geometry)
{
    fm__refine2d_frame fr;
    const float id[4] = {1, 0, 0, 0}, t[3] = {0, 0, -60};
    ck_assert(fm__refine2d_frame_init(&fr, id, t, 600.0f));
    ck_assert_float_eq_tol(fr.s, 10.0f, 1e-6f);
    ck_assert_float_eq_tol(fr.e1x, 1.0f, 1e-6f);
    ck_assert_float_eq_tol(fr.e1y, 0.0f, 1e-6f);
    /* a point 1 cm along the head's x and 2 cm along its y (up) from landmark 1 */
    const float lm[4] = {100, 50, 200, 80};
    const uint16_t plm[1] = {1};
    const float off[3] = {1, 2, 0.5f};
    int32_t xy[2];
    fm__refine2d_points(&fr, lm, plm, off, 1, xy);
    ck_assert_int_eq(xy[0], 210 << FM_SAMPLE_FRAC_BITS);
    ck_assert_int_eq(xy[1], 60 << FM_SAMPLE_FRAC_BITS);
    /* a roll of 90 degrees about the view axis: the head's x axis points up
     * in the image, e1 = (0, -1) */
    float q[4];
    const float z[3] = {0, 0, 1};
    fm__quat_from_axis_angle(z, 1.5707963f, q);
    const float far[3] = {0, 0, -120};
    ck_assert(fm__refine2d_frame_init(&fr, q, far, 600.0f));
    ck_assert_float_eq_tol(fr.s, 5.0f, 1e-6f);
    ck_assert_float_eq_tol(fr.e1x, 0.0f, 1e-6f);
    ck_assert_float_eq_tol(fr.e1y, -1.0f, 1e-6f);
    /* the move and its inverse */
    float p[4] = {10, 20, 30, 40};
    const float d[4] = {0.5f, -1.0f, 2.0f, 0.25f};
    fm__refine2d_move(&fr, d, 2, p);
    /* du along e1 = up, dv along e2 = (1, 0): landmark 0 moves (-5, -2.5) */
    ck_assert_float_eq_tol(p[0], 10.0f - 5.0f, 1e-4f);
    ck_assert_float_eq_tol(p[1], 20.0f - 2.5f, 1e-4f);
    const float r[4] = {p[0] - 10, p[1] - 20, p[2] - 30, p[3] - 40};
    float back[4];
    fm__refine2d_to_frame(&fr, r, 2, back);
    for (int i = 0; i < 4; i++)
        ck_assert_float_eq_tol(back[i], d[i], 1e-5f);
    /* behind the camera or at it: nothing to refine */
    const float behind[3] = {0, 0, 5};
    ck_assert(!fm__refine2d_frame_init(&fr, id, behind, 600.0f));
}
END_TEST

START_TEST(test_round_trip)
{
    size_t n0 = 0, n = 0;
    fmt_model plain;
    fx_tracking_model(&plain, 5);
    uint8_t *b0;
    ck_assert_int_eq(fmt_model_serialize(&plain, &b0, &n0), FM_OK);
    fmt_model_free(&plain);
    uint8_t *buf = refine_model(&n, 3, NAN, NAN);
    /* 4 section bytes + 3 stages of 10 points, 32 scales, 4 ferns of depth 2 */
    const size_t stage = 4 + 10 * 14 + 32 * 4 + 4 * fm__model_fern_bytes(2, 32, 8);
    ck_assert_uint_eq(n, n0 + 4 + 3 * stage);
    ck_assert_uint_eq(buf[6] & FM_MODEL_FLAG_REFINE2D, FM_MODEL_FLAG_REFINE2D);
    ck_assert_uint_eq(b0[6] & FM_MODEL_FLAG_REFINE2D, 0);
    fm_model *m;
    ck_assert_int_eq(load(buf, n, &m), FM_OK);
    fm_model_info info;
    ck_assert_int_eq(fm_model_info_get(m, &info), FM_OK);
    ck_assert_int_eq(info.n_refine2d, 3);
    ck_assert_int_eq(m->refine2d_depth, 2);
    ck_assert_int_eq(m->refine2d_dim, 32);
    ck_assert_int_eq(m->refine2d_dim_pad, 32);
    ck_assert_int_eq(m->refine2d[2].n_points, 10);
    ck_assert_int_eq(m->refine2d[2].n_ferns, 4);
    ck_assert_int_eq(load(b0, n0, &m), FM_OK);
    ck_assert_int_eq(fm_model_info_get(m, &info), FM_OK);
    ck_assert_int_eq(info.n_refine2d, 0);
    free(b0);
    free(buf);
}
END_TEST

START_TEST(test_corrupt_section)
{
    size_t n = 0, n0 = 0;
    uint8_t *buf = refine_model(&n, 2, NAN, NAN);
    fmt_model plain;
    fx_tracking_model(&plain, 5);
    uint8_t *b0;
    ck_assert_int_eq(fmt_model_serialize(&plain, &b0, &n0), FM_OK);
    fmt_model_free(&plain);
    const size_t sec = n0 - 4; /* the section's first byte */
    uint8_t *c = malloc(n);
    fm_model *m;
    struct {
        size_t at;
        uint8_t v;
        fm_status want;
    } cases[] = {
        {sec, 0, FM_E_MODEL_CORRUPT},                /* no stages */
        {sec, 9, FM_E_MODEL_LIMIT},                  /* beyond FM_MODEL_MAX_REFINE2D */
        {sec, 3, FM_E_MODEL_CORRUPT},                /* more stages than the file holds */
        {sec + 1, 0, FM_E_MODEL_CORRUPT},            /* depth 0 */
        {sec + 1, 9, FM_E_MODEL_LIMIT},              /* depth over 8 */
        {sec + 2, 1, FM_E_MODEL_CORRUPT},            /* reserved */
        {sec + 4 + 2, 0, FM_E_MODEL_CORRUPT},        /* stage 0: ferns 0 (then its bytes do not add up) */
        {sec + 4 + 4, 200, FM_E_MODEL_CORRUPT},      /* point 0's landmark 200 >= 16 */
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        memcpy(c, buf, n);
        c[cases[i].at] = cases[i].v;
        fix_crc(c, n);
        ck_assert_msg(load(c, n, &m) == cases[i].want, "case %zu: %s", i, fm_strerror(load(c, n, &m)));
    }
    /* the flag without the section: the plain file with bit 3 set */
    memcpy(c, b0, n0);
    c[6] |= FM_MODEL_FLAG_REFINE2D;
    fix_crc(c, n0);
    ck_assert_int_eq(load(c, n0, &m), FM_E_MODEL_CORRUPT);
    /* the section without the flag */
    memcpy(c, buf, n);
    c[6] &= (uint8_t)~FM_MODEL_FLAG_REFINE2D;
    fix_crc(c, n);
    ck_assert_int_eq(load(c, n, &m), FM_E_MODEL_CORRUPT);
    free(c);
    free(b0);
    free(buf);
}
END_TEST

START_TEST(test_writer_rejects)
{
    fmt_model fm;
    fx_tracking_model(&fm, 5);
    add_refine2d(&fm, 1, 2, NAN, NAN);
    uint8_t *buf = NULL;
    size_t n = 0;
    fm.refine2d[0].point_landmark[3] = 16; /* no such landmark */
    ck_assert_int_eq(fmt_model_serialize(&fm, &buf, &n), FM_E_ARG);
    fm.refine2d[0].point_landmark[3] = 3;
    fm.refine2d[0].ferns[1].bins[5] = NAN;
    ck_assert_int_eq(fmt_model_serialize(&fm, &buf, &n), FM_E_ARG);
    fm.refine2d[0].ferns[1].bins[5] = 0;
    fm.refine2d_depth = 0;
    ck_assert_int_eq(fmt_model_serialize(&fm, &buf, &n), FM_E_ARG);
    fm.refine2d_depth = 2;
    ck_assert_int_eq(fmt_model_serialize(&fm, &buf, &n), FM_OK);
    free(buf);
    fmt_model_free(&fm);
}
END_TEST

static uint8_t g_img[240][320];

/* The defaults, with nothing that would lose the fixture's flat "face". */
static void lenient_config(fm_tracker_config *cfg)
{
    fm_tracker_config_default(cfg);
    cfg->lost_contrast = 0;
    cfg->lost_spread_px = 1e4f;
}

/* Tracks the fixture texture once from setup shot 0 with cfg, into r. */
static void track_once(const fm_model *m, const fm_tracker_config *cfg, fm_result *r)
{
    size_t need;
    ck_assert_int_eq(fm_tracker_size(m, cfg, &need), FM_OK);
    void *tm = malloc(need);
    fm_tracker *t;
    ck_assert_int_eq(fm_tracker_init(tm, need, m, cfg, FM_VERSION_NUMBER, &t), FM_OK);
    fm_image im = {&g_img[0][0], 320, 240, 320, 1};
    fm_motion mo;
    memset(&mo, 0, sizeof mo);
    mo.n_expr = 4;
    mo.rot[0] = 1;
    mo.trans[2] = -60;
    ck_assert_int_eq(fm_tracker_start_motion(t, &im, &mo), FM_OK);
    ck_assert_int_eq(fm_track(t, &im, r), FM_OK);
    free(tm);
}

START_TEST(test_tracker_applies_it)
{
    fx_texture(&g_img[0][0], 320, 240, 320, 3, 0, 0);
    /* 2 stages, each moving every landmark by (0.3, -0.2) cm in the frame */
    size_t n = 0;
    uint8_t *buf = refine_model(&n, 2, 0.3f, -0.2f);
    fm_model *m;
    ck_assert_int_eq(load(buf, n, &m), FM_OK);
    fm_tracker_config cfg;
    lenient_config(&cfg);
    fm_result on, off, scalar;
    track_once(m, &cfg, &on);
    cfg.force_scalar = 1;
    track_once(m, &cfg, &scalar);
    cfg.force_scalar = 0;
    cfg.refine2d = 0;
    track_once(m, &cfg, &off);
    /* the refinement does not touch the motion */
    ck_assert_mem_eq(&on.motion, &off.motion, sizeof on.motion);
    float proj[2 * 16];
    ck_assert_int_eq(fm_model_project(m, &on.motion, 320, 240, proj, 32), FM_OK);
    ck_assert_mem_eq(off.landmarks, proj, sizeof proj);
    /* every landmark moved by s (0.6 e1 - 0.4 e2) */
    fm__refine2d_frame fr;
    ck_assert(fm__refine2d_frame_init(&fr, on.motion.rot, on.motion.trans, m->focal));
    const float du = 0.6f, dv = -0.4f;
    const float ex = fr.s * (du * fr.e1x - dv * fr.e1y), ey = fr.s * (du * fr.e1y + dv * fr.e1x);
    for (int k = 0; k < 16; k++) {
        ck_assert_float_eq_tol(on.landmarks[2 * k] - proj[2 * k], ex, 2e-3f);
        ck_assert_float_eq_tol(on.landmarks[2 * k + 1] - proj[2 * k + 1], ey, 2e-3f);
    }
    ck_assert(fabsf(ex) + fabsf(ey) > 3.0f); /* a move one can see */
    /* the scalar specification gives the same bytes */
    ck_assert_mem_eq(on.landmarks, scalar.landmarks, sizeof proj);
    free(buf);
}
END_TEST

/* Every SIMD level the machine has tracks the fixture to the scalar
 * specification's landmarks, byte for byte. */
static void levels_agree(const fm_model *m, const fm_tracker_config *base)
{
    fm_tracker_config cfg = *base;
    cfg.force_scalar = 1;
    fm_result ref;
    track_once(m, &cfg, &ref);
    cfg.force_scalar = 0;
    for (int level = FM_KERNELS_SSE2; level <= fm_kernels_best() && level <= FM_KERNELS_AVX2; level++) {
        cfg.max_kernels = level;
        fm_result r;
        track_once(m, &cfg, &r);
        ck_assert_msg(!memcmp(r.landmarks, ref.landmarks, sizeof(float) * 32), "level %s differs",
                      fm_kernels_name(level));
    }
}

START_TEST(test_random_refine_kernels_agree)
{
    /* random bins and thresholds: every kernel level, the same landmarks */
    fx_texture(&g_img[0][0], 320, 240, 320, 9, 0, 0);
    size_t n = 0;
    uint8_t *buf = refine_model(&n, 3, NAN, NAN);
    fm_model *m;
    ck_assert_int_eq(load(buf, n, &m), FM_OK);
    fm_tracker_config cfg;
    lenient_config(&cfg);
    levels_agree(m, &cfg);
    free(buf);
}
END_TEST

/* The refinement's moves in a basis (fmtrain --refine2d-rank): a stage of
 * full rank stays plain; a constant move (rank 1) survives a rank-2 basis
 * exactly; the file's layout is the spec's; every kernel level gives the
 * same landmarks; a rank over the runtime's limit or over the dimension is
 * rejected at load. */
START_TEST(test_factored_refinement)
{
    fx_texture(&g_img[0][0], 320, 240, 320, 3, 0, 0);
    fm_tracker_config cfg;
    lenient_config(&cfg);
    /* the constant move: plain, then factored */
    fmt_model fm;
    fx_tracking_model(&fm, 5);
    add_refine2d(&fm, 2, 4, 0.3f, -0.2f);
    uint8_t *b0;
    size_t n0 = 0;
    ck_assert_int_eq(fmt_model_serialize(&fm, &b0, &n0), FM_OK);
    double kept[2];
    ck_assert_int_eq(fmt_model_factor_refine2d(&fm, 32, 0, kept), FM_OK);
    ck_assert_int_eq(fm.refine2d[0].rank, 0); /* full rank saves nothing */
    ck_assert_int_eq(fmt_model_factor_refine2d(&fm, 2, 0, kept), FM_OK);
    ck_assert_int_eq(fm.refine2d[0].rank, 2);
    ck_assert_int_eq(fm.refine2d[1].rank, 2);
    ck_assert(kept[0] > 0.999999 && kept[1] > 0.999999);
    ck_assert_int_eq(fmt_model_factor_refine2d(&fm, 2, 0, kept), FM_E_ARG); /* factored already */
    uint8_t *b1;
    size_t n1 = 0;
    ck_assert_int_eq(fmt_model_serialize(&fm, &b1, &n1), FM_OK);
    fmt_model_free(&fm);
    ck_assert_uint_eq(b1[6] & FM_MODEL_FLAG_BASIS, FM_MODEL_FLAG_BASIS);
    fm_model *m0, *m1;
    ck_assert_int_eq(load(b0, n0, &m0), FM_OK);
    fm_result plain, fact;
    track_once(m0, &cfg, &plain);
    uint8_t *keep = malloc(n1);
    memcpy(keep, b1, n1);
    ck_assert_int_eq(load(keep, n1, &m1), FM_OK);
    track_once(m1, &cfg, &fact);
    ck_assert_mem_eq(&plain.motion, &fact.motion, sizeof plain.motion);
    for (int k = 0; k < 32; k++)
        ck_assert_float_eq_tol(fact.landmarks[k], plain.landmarks[k], 5e-3f);
    free(keep);
    free(b0);
    free(b1);

    /* a basis that would not save bytes is not made: 6 coefficients of 4
     * bins of 4 ferns and 6 rows of 32 floats outweigh 4 x 4 x 32 bytes */
    fx_tracking_model(&fm, 5);
    add_refine2d(&fm, 1, 4, NAN, NAN);
    ck_assert_int_eq(fmt_model_factor_refine2d(&fm, 6, 0, NULL), FM_OK);
    ck_assert_int_eq(fm.refine2d[0].rank, 0);
    fmt_model_free(&fm);
    /* random bins at rank 3: the layout, the kernel levels, the rejects */
    fx_tracking_model(&fm, 5);
    add_refine2d(&fm, 3, 4, NAN, NAN);
    ck_assert_int_eq(fmt_model_factor_refine2d(&fm, 3, 0, NULL), FM_OK);
    ck_assert_int_eq(fmt_model_serialize(&fm, &b1, &n1), FM_OK);
    fmt_model_free(&fm);
    /* each stage: counts, 10 points, rank and reserved, 3 x 32 basis floats,
     * 3 scales, 4 ferns of 3-wide bins */
    const size_t stage = 4 + 10 * 14 + 4 + 3 * 32 * 4 + 3 * 4 + 4 * fm__model_fern_bytes(2, 3, 8);
    const size_t sec = n1 - 4 - (4 + 3 * stage); /* before the CRC: the section last */
    ck_assert_uint_eq(b1[sec], 3);
    ck_assert_uint_eq(b1[sec + 4 + 4 + 140], 3); /* stage 0's rank, little-endian u16 */
    ck_assert_int_eq(load(b1, n1, &m1), FM_OK);
    ck_assert_int_eq(m1->refine2d[0].rank, 3);
    levels_agree(m1, &cfg);
    uint8_t *c = malloc(n1);
    const struct {
        unsigned rank;
        fm_status want;
    } bad[] = {{FM_MODEL_MAX_REFINE2D_RANK + 1, FM_E_MODEL_CORRUPT}, {33, FM_E_MODEL_CORRUPT}};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        memcpy(c, b1, n1);
        c[sec + 4 + 4 + 140] = (uint8_t)bad[i].rank;
        fix_crc(c, n1);
        ck_assert_int_eq(load(c, n1, &m1), bad[i].want);
    }
    free(c);
    free(b1);
}
END_TEST

static Suite *refine2d_suite(void)
{
    Suite *s = suite_create("model_refine2d");
    TCase *tc = tcase_create("refine2d");
    tcase_add_test(tc, test_frame_geometry);
    tcase_add_test(tc, test_round_trip);
    tcase_add_test(tc, test_corrupt_section);
    tcase_add_test(tc, test_writer_rejects);
    tcase_add_test(tc, test_tracker_applies_it);
    tcase_add_test(tc, test_random_refine_kernels_agree);
    tcase_add_test(tc, test_factored_refinement);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(refine2d_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    free(g_mem);
    return failed == 0 ? EXIT_SUCCESS : EXIT_FAILURE;
}
