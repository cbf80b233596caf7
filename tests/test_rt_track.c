/* Check suite (runtime only, runs cross-built under qemu too): the committed
 * hand model fixtures/runtime/hand-model.bin through the tracker, whose
 * update is known exactly, in the SIMD, scalar and float-reference paths;
 * and the malformed fixtures with the error each must give. */
#include <check.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fm.h"
#include "runtime/format/model_format.h"

static uint8_t *read_all(const char *path, size_t *n)
{
    FILE *f = fopen(path, "rb");
    ck_assert_msg(f != NULL, "%s missing (run from the repo root)", path);
    static uint8_t buf[1 << 16];
    *n = fread(buf, 1, sizeof buf, f);
    fclose(f);
    uint8_t *out = malloc(*n + 1);
    memcpy(out, buf, *n);
    return out;
}

START_TEST(test_bad_fixtures)
{
    static const struct {
        const char *file;
        fm_status want;
    } cases[] = {
        {"fixtures/runtime/bad/truncated.bin", FM_E_MODEL_TRUNCATED},
        {"fixtures/runtime/bad/magic.bin", FM_E_MODEL_MAGIC},
        {"fixtures/runtime/bad/version.bin", FM_E_MODEL_VERSION},
        {"fixtures/runtime/bad/checksum.bin", FM_E_MODEL_CHECKSUM},
        {"fixtures/runtime/bad/landmark-index.bin", FM_E_MODEL_CORRUPT},
        {"fixtures/runtime/bad/depth.bin", FM_E_MODEL_LIMIT},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        size_t n, need;
        uint8_t *b = read_all(cases[i].file, &n);
        fm_status st = fm_model_measure(b, n, &need);
        ck_assert_msg(st == cases[i].want, "%s: got %s, want %s", cases[i].file, fm_status_name(st),
                      fm_status_name(cases[i].want));
        uint8_t mem[64];
        fm_model *m = (fm_model *)mem;
        ck_assert_int_eq(fm_model_init(mem, sizeof mem, b, n, &m), cases[i].want);
        ck_assert_ptr_null(m);
        free(b);
    }
}
END_TEST

static uint8_t g_img[240][320];

/* A tracker of m with the hand-model test's settings (one initial shape,
 * no start passes, no contrast test on the flat frame) plus the caller's
 * force_scalar, float_reference and refine_px, started from the same box,
 * and its first two frames in *r0 and *r. */
static void hand_two_frames(const fm_model *m, const fm_image *im, int force_scalar, int float_reference,
                            float refine_px, fm_result *r0, fm_result *r)
{
    size_t need;
    fm_tracker_config cfg;
    fm_tracker_config_default(&cfg);
    cfg.n_init = 1;
    cfg.start_passes = 0;
    cfg.lost_contrast = 0; /* a flat frame: the known update needs no contrast */
    cfg.force_scalar = force_scalar;
    cfg.float_reference = float_reference;
    cfg.refine_px = refine_px;
    ck_assert_int_eq(fm_tracker_size(m, &cfg, &need), FM_OK);
    void *tm = malloc(need);
    fm_tracker *t;
    ck_assert_int_eq(fm_tracker_init(tm, need, m, &cfg, FM_VERSION_NUMBER, &t), FM_OK);
    ck_assert_int_eq(fm_tracker_start_box(t, im, 100, 60, 120, 120), FM_OK);
    ck_assert_int_eq(fm_track(t, im, r0), FM_OK);
    ck_assert_int_eq(fm_track(t, im, r), FM_OK);
    free(tm);
}

START_TEST(test_hand_model_paths)
{
    size_t n, need;
    uint8_t *blob = read_all("fixtures/runtime/hand-model.bin", &n);
    ck_assert_int_eq(fm_model_measure(blob, n, &need), FM_OK);
    void *mm = malloc(need);
    fm_model *m;
    ck_assert_int_eq(fm_model_init(mm, need, blob, n, &m), FM_OK);
    free(blob);
    fm_model_info info;
    fm_model_info_get(m, &info);
    ck_assert_int_eq(info.n_expr, 2);
    ck_assert_int_eq(info.n_landmarks, 8);
    memset(g_img, 128, sizeof g_img);
    fm_image im = {&g_img[0][0], 320, 240, 320, 1};
    fm_motion got[3];
    for (int path = 0; path < 3; path++) {
        /* one pass per frame (the second-pass rule: below) */
        fm_result r0, r;
        hand_two_frames(m, &im, path == 1, path == 2, 0.0f, &r0, &r);
        /* every fern adds (0.1, +-0.4 / -0.3, ..., tx 0.2): see fx_hand_model */
        ck_assert_float_eq_tol(r.motion.expr[0], 0.8f, 2e-3f);
        ck_assert_float_eq_tol(r.motion.expr[1], 0.7f, 2e-3f);
        /* the regression's own step (raw_motion); the reported motion is
         * the temporal filter's, which on the first frame of this sudden
         * 12 px/frame motion already follows most of the way */
        ck_assert_float_eq_tol(r.raw_motion.trans[0] - r0.raw_motion.trans[0], 1.2f, 2e-3f);
        ck_assert(r.motion.trans[0] <= r.raw_motion.trans[0] &&
                  r.motion.trans[0] - r0.motion.trans[0] >= 0.75f * 1.2f);
        ck_assert_float_eq_tol(r.motion.trans[2], -60.0f, 0.05f);
        got[path] = r.motion;
    }
    ck_assert_mem_eq(&got[0], &got[1], sizeof got[0]); /* SIMD == scalar, bit for bit */
    /* cfg.refine_px: this model moves the face 1.2 cm = 12 px per pass, so
     * with the default threshold of 10 px every frame gets a second pass
     * (twice the step), and with 15 px none does */
    fm_tracker_config dcfg;
    fm_tracker_config_default(&dcfg);
    ck_assert(dcfg.refine_px == 10.0f);
    for (int k = 0; k < 2; k++) {
        fm_result r0, r;
        hand_two_frames(m, &im, 0, 0, k == 0 ? dcfg.refine_px : 15.0f, &r0, &r);
        ck_assert_float_eq_tol(r.raw_motion.trans[0] - r0.raw_motion.trans[0], (k == 0 ? 2.4f : 1.2f), 4e-3f);
    }
    /* the integer clamp bound is exact to one bin unit (0.4 / 127 / 128 here) */
    for (int e = 0; e < 2; e++)
        ck_assert_float_eq_tol(got[0].expr[e], got[2].expr[e], 5e-5f);
    free(mm);
}
END_TEST

/* fm_tracker_config.max_kernels: the names round-trip, every level of this
 * architecture's ladder runs (a cap above the CPU's best gives its best),
 * gives the same motion as the scalar spec bit for bit, and another
 * architecture's level is refused. */
/* _i 1: the hand model with its bins in a basis of rank 4
 * (fixtures/runtime/hand-model-basis.bin): every level gives the scalar
 * motion through the basis stage too. */
START_TEST(test_kernel_cap)
{
    for (int l = FM_KERNELS_BEST; l <= FM_KERNELS_NEON; l++) {
        int back = -1;
        ck_assert_int_eq(fm_kernels_parse(fm_kernels_name(l), &back), FM_OK);
        ck_assert_int_eq(back, l);
    }
    int v = 7;
    ck_assert_int_eq(fm_kernels_parse("SSE41", &v), FM_OK);
    ck_assert_int_eq(v, FM_KERNELS_SSE41);
    ck_assert_int_eq(fm_kernels_parse("sse5", &v), FM_E_ARG);
    ck_assert_int_eq(fm_kernels_parse(NULL, &v), FM_E_ARG);
    ck_assert_int_eq(v, FM_KERNELS_SSE41);
    ck_assert_ptr_null(fm_kernels_name(-1));
    ck_assert_ptr_null(fm_kernels_name(FM_KERNELS_NEON + 1));
    ck_assert_int_eq(fm_tracker_kernel_level(NULL), 0);

    size_t n, need;
    uint8_t *blob = read_all(_i ? "fixtures/runtime/hand-model-basis.bin" : "fixtures/runtime/hand-model.bin",
                             &n);
    ck_assert_int_eq(fm_model_measure(blob, n, &need), FM_OK);
    ck_assert_int_eq((blob[6] & FM_MODEL_FLAG_BASIS) != 0, _i);
    void *mm = malloc(need);
    fm_model *m;
    ck_assert_int_eq(fm_model_init(mm, need, blob, n, &m), FM_OK);
    free(blob);
    memset(g_img, 128, sizeof g_img);
    for (int i = 0; i < 64; i++) /* some texture, so the samples differ */
        g_img[60 + i][100 + 2 * i] = (uint8_t)(i * 4);
    fm_image im = {&g_img[0][0], 320, 240, 320, 1};
#if defined(__x86_64__) || defined(__i386__)
    static const int ladder[] = {FM_KERNELS_SCALAR, FM_KERNELS_SSE2, FM_KERNELS_SSSE3,
                                 FM_KERNELS_SSE41, FM_KERNELS_AVX2};
    const int foreign = FM_KERNELS_NEON;
#else
    static const int ladder[] = {FM_KERNELS_SCALAR, FM_KERNELS_NEON};
    const int foreign = FM_KERNELS_SSE2;
#endif
    const int best = fm_kernels_best();
    fm_motion ref;
    for (size_t i = 0; i < sizeof ladder / sizeof ladder[0]; i++) {
        fm_tracker_config cfg;
        fm_tracker_config_default(&cfg);
        ck_assert_int_eq(cfg.max_kernels, FM_KERNELS_BEST);
        cfg.max_kernels = ladder[i];
        cfg.n_init = 1; /* as hand_two_frames: the hand model's known update */
        cfg.start_passes = 0;
        cfg.lost_contrast = 0;
        ck_assert_int_eq(fm_tracker_size(m, &cfg, &need), FM_OK);
        void *tm = malloc(need);
        fm_tracker *t;
        ck_assert_int_eq(fm_tracker_init(tm, need, m, &cfg, FM_VERSION_NUMBER, &t), FM_OK);
        /* the ladder is in order: the level run is the cap or the CPU's best */
        ck_assert_int_eq(fm_tracker_kernel_level(t), ladder[i] < best ? ladder[i] : best);
        fm_result r;
        ck_assert_int_eq(fm_tracker_start_box(t, &im, 100, 60, 120, 120), FM_OK);
        ck_assert_int_eq(fm_track(t, &im, &r), FM_OK);
        if (i == 0)
            ref = r.motion;
        else
            ck_assert_msg(memcmp(&ref, &r.motion, sizeof ref) == 0, "%s (%s) differs from scalar",
                          fm_kernels_name(ladder[i]), fm_tracker_kernels(t));
        free(tm);
    }
    fm_tracker_config cfg;
    fm_tracker_config_default(&cfg);
    uint8_t mem[1 << 15];
    fm_tracker *t;
    cfg.max_kernels = foreign;
    ck_assert_int_eq(fm_tracker_init(mem, sizeof mem, m, &cfg, FM_VERSION_NUMBER, &t), FM_E_UNSUPPORTED);
    cfg.max_kernels = FM_KERNELS_NEON + 1;
    ck_assert_int_eq(fm_tracker_size(m, &cfg, &need), FM_E_ARG);
    /* force_scalar still means scalar, whatever the cap */
    cfg.max_kernels = FM_KERNELS_BEST;
    cfg.force_scalar = 1;
    ck_assert_int_eq(fm_tracker_size(m, &cfg, &need), FM_OK);
    ck_assert(need <= sizeof mem);
    ck_assert_int_eq(fm_tracker_init(mem, sizeof mem, m, &cfg, FM_VERSION_NUMBER, &t), FM_OK);
    ck_assert_int_eq(fm_tracker_kernel_level(t), FM_KERNELS_SCALAR);
    free(mm);
}
END_TEST

static Suite *track_suite(void)
{
    Suite *s = suite_create("rt_track");
    TCase *tc = tcase_create("track");
    tcase_add_test(tc, test_bad_fixtures);
    tcase_add_test(tc, test_hand_model_paths);
    tcase_add_loop_test(tc, test_kernel_cap, 0, 2);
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
