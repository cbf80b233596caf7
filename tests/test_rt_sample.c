/* Check suite: the scalar sampling and histogram-normalization specification
 * (src/runtime/sample.c) against hand-computed values. */
#include <check.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fm.h"
#include "runtime/sample.h"

START_TEST(test_to_fixed)
{
    ck_assert_int_eq(fm__to_fixed(0.0f), 0);
    ck_assert_int_eq(fm__to_fixed(1.0f), 256);
    ck_assert_int_eq(fm__to_fixed(2.5f), 640);
    ck_assert_int_eq(fm__to_fixed(-1.0f), -256);
    /* round half up: 1/512 -> 0.5 -> 1; -1/512 -> -0.5 -> 0 */
    ck_assert_int_eq(fm__to_fixed(1.0f / 512.0f), 1);
    ck_assert_int_eq(fm__to_fixed(-1.0f / 512.0f), 0);
    ck_assert_int_eq(fm__to_fixed(1e20f), 1 << 30);
    ck_assert_int_eq(fm__to_fixed(-1e20f), -(1 << 30));
    ck_assert_int_eq(fm__to_fixed(INFINITY), 1 << 30);
    ck_assert_int_eq(fm__to_fixed(NAN), -(1 << 30));
}
END_TEST

START_TEST(test_bilinear_hand)
{
    /* 3x2 image:  10  20  30
     *            110 120 130 */
    static const uint8_t px[6] = {10, 20, 30, 110, 120, 130};
    fm_image im = {px, 3, 2, 3, 1};
    int32_t xy[] = {
        0, 0,            /* pixel (0,0) -> 10 */
        2 * 256, 1 * 256, /* (2,1) -> 130 */
        128, 0,          /* (0.5, 0): top = (10*128 + 20*128 + 128) >> 8 = 15 */
        0, 128,          /* (0, 0.5): (10*128 + 110*128 + 128) >> 8 = 60 */
        128, 128,        /* top 15, bot = (110*128+120*128+128)>>8 = 115; (15+115)/2 = 65 */
        64, 192,         /* fx = 64: top = (10*192+20*64+128)>>8 = 13, bot = (110*192+120*64+128)>>8 = 113;
                            out = (13*64 + 113*192 + 128) >> 8 = 88 */
        -5000, -5000,    /* clamped to (0,0) -> 10 */
        99999, 99999,    /* clamped to (2,1) -> 130 */
        2 * 256, 128,    /* x at the last column: x1 = x0 (no read past the row), (30+130)/2 = 80 */
    };
    uint8_t out[9];
    fm__sample_bilinear_c(&im, xy, 9, out);
    static const uint8_t want[9] = {10, 130, 15, 60, 65, 88, 10, 130, 80};
    for (int i = 0; i < 9; i++)
        ck_assert_msg(out[i] == want[i], "point %d: got %d want %d", i, out[i], want[i]);
}
END_TEST

START_TEST(test_bilinear_step_stride)
{
    /* The same 3x2 image as YUYV-like packing (pixel_step 2, padding in the
     * odd bytes) with a row stride of 8 (2 padding bytes). */
    static const uint8_t px[16] = {10, 255, 20, 255, 30, 255, 0, 0,
                                   110, 255, 120, 255, 130, 255, 0, 0};
    fm_image im = {px, 3, 2, 8, 2};
    ck_assert_int_eq(fm_image_check(&im), FM_OK);
    int32_t xy[] = {128, 128, 64, 192, 2 * 256, 128, 99999, 99999};
    uint8_t out[4];
    fm__sample_bilinear_c(&im, xy, 4, out);
    static const uint8_t want[4] = {65, 88, 80, 130};
    for (int i = 0; i < 4; i++)
        ck_assert_msg(out[i] == want[i], "point %d: got %d want %d", i, out[i], want[i]);
    /* 1x1 image: every point gives the single pixel */
    static const uint8_t one = 77;
    fm_image im1 = {&one, 1, 1, 1, 1};
    int32_t xy1[] = {300, -7, 0, 0};
    fm__sample_bilinear_c(&im1, xy1, 2, out);
    ck_assert_int_eq(out[0], 77);
    ck_assert_int_eq(out[1], 77);
}
END_TEST

START_TEST(test_hist_hand)
{
    /* n = 4, values {5, 5, 9, 200}: r = 2*less + eq = 2, 2, 5, 7.
     * M = (255*2^24 + 4) / 8 = 534773760; out = (r*M + 2^23) >> 24
     * = round(255 r / 8) = 64, 64, 159, 223. */
    static const uint8_t in[4] = {9, 5, 200, 5};
    uint8_t out[5];
    fm__hist_normalize_c(in, 4, out);
    ck_assert_int_eq(out[0], 159);
    ck_assert_int_eq(out[1], 64);
    ck_assert_int_eq(out[2], 223);
    ck_assert_int_eq(out[3], 64);
    /* n = 1: r = 1, 255/2 = 127.5 -> 128 */
    fm__hist_normalize_c(in, 1, out);
    ck_assert_int_eq(out[0], 128);
    /* all equal: mid-rank n/2 -> 128 */
    static const uint8_t flat[5] = {3, 3, 3, 3, 3};
    fm__hist_normalize_c(flat, 5, out);
    for (int i = 0; i < 5; i++)
        ck_assert_int_eq(out[i], 128);
}
END_TEST

START_TEST(test_hist_invariance)
{
    /* Any strictly increasing map of the intensities gives the same output. */
    uint8_t in[300], mapped[300], a[300], b[300];
    unsigned s = 12345;
    for (int i = 0; i < 300; i++) {
        s = s * 1103515245u + 12345u;
        in[i] = (uint8_t)((s >> 16) % 120);
        /* gain 2, offset 7: strictly increasing on 0..119 */
        mapped[i] = (uint8_t)(in[i] * 2 + 7);
    }
    fm__hist_normalize_c(in, 300, a);
    fm__hist_normalize_c(mapped, 300, b);
    ck_assert_mem_eq(a, b, 300);
    /* outputs span the range and keep the order */
    int lo = 255, hi = 0;
    for (int i = 0; i < 300; i++) {
        lo = a[i] < lo ? a[i] : lo;
        hi = a[i] > hi ? a[i] : hi;
        for (int j = 0; j < 300; j += 37)
            if (in[i] < in[j])
                ck_assert(a[i] <= a[j]);
    }
    ck_assert(lo < 10 && hi > 245);
}
END_TEST

/* The log table is the formula of sample.c (recomputed in double precision:
 * no entry is near a rounding boundary), runs 0..255 without decreasing, works
 * in place, and a gain common to two bright pixels barely changes their
 * difference, where the raw difference scales with the gain. */
START_TEST(test_log_table)
{
    uint8_t in[256], out[256];
    for (int v = 0; v < 256; v++)
        in[v] = (uint8_t)v;
    fm__log_normalize_c(in, 256, out);
    for (int v = 0; v < 256; v++) {
        double want = floor(255.0 * log((v + 16.0) / 16.0) / log(271.0 / 16.0) + 0.5);
        ck_assert_msg(out[v] == (int)want, "lut[%d] = %d, formula %g", v, out[v], want);
        if (v > 0)
            ck_assert(out[v] >= out[v - 1]);
    }
    ck_assert_int_eq(out[0], 0);
    ck_assert_int_eq(out[255], 255);
    fm__log_normalize_c(in, 256, in); /* in place */
    ck_assert_mem_eq(in, out, 256);
    fm__log_normalize_c(in, 0, in); /* n = 0: nothing */
    ck_assert_mem_eq(in, out, 256);
    /* pairs (a, b) of bright pixels under gain 0.6: the log difference moves
     * by at most 6 levels; the raw difference by 0.4 x |a - b| */
    int worst = 0;
    for (int a = 120; a < 256; a += 7)
        for (int b = 120; b < 256; b += 11) {
            int ga = (int)(0.6 * a + 0.5), gb = (int)(0.6 * b + 0.5);
            int d0 = out[a] - out[b], d1 = out[ga] - out[gb];
            int e = d1 > d0 ? d1 - d0 : d0 - d1;
            worst = e > worst ? e : worst;
        }
    ck_assert_msg(worst <= 6, "log difference moved by %d levels under gain 0.6", worst);
}
END_TEST

/* The standardized log: a hand case, the flat vector, and the invariances:
 * gain 0.5 on bright pixels and a gamma move outputs by a few levels only. */
START_TEST(test_log_standardize)
{
    /* lut: 0 -> 0, 84 -> 165 (255 ln(100/16)/ln(271/16) = 164.6), 255 -> 255;
     * n = 3: S = 420, n L - S = -420, 75, 345; D = 840;
     * 48 * 3 * (-420) / 840 = -72, 48 * 3 * 75 / 840 = 12.86, 48 * 3 * 345 / 840 = 59.14 */
    static const uint8_t hand[3] = {0, 84, 255};
    uint8_t in[300], g[300], a[300], b[300];
    fm__log_normalize_c(hand, 3, a);
    ck_assert_int_eq(a[1], 165);
    fm__log_standardize_c(hand, 3, a);
    ck_assert_int_eq(a[0], 56);
    ck_assert_int_eq(a[1], 141);
    ck_assert_int_eq(a[2], 187);
    static const uint8_t flat[4] = {9, 9, 9, 9};
    fm__log_standardize_c(flat, 4, a);
    for (int i = 0; i < 4; i++)
        ck_assert_int_eq(a[i], 128);
    unsigned s = 777;
    for (int i = 0; i < 300; i++) {
        s = s * 1103515245u + 12345u;
        in[i] = (uint8_t)(100 + (s >> 16) % 156);
    }
    for (int pass = 0; pass < 2; pass++) {
        for (int i = 0; i < 300; i++)
            g[i] = (uint8_t)(pass == 0 ? (int)(0.5 * in[i] + 0.5)
                                       : (int)(255.0 * pow(in[i] / 255.0, 1.25) + 0.5));
        fm__log_standardize_c(in, 300, a);
        fm__log_standardize_c(g, 300, b);
        double e = 0, r = 0;
        for (int i = 0; i < 300; i++) {
            e += fabs((double)a[i] - b[i]);
            r += fabs((double)in[i] - g[i]);
        }
        ck_assert_msg(e / 300 < 4.0 && e < 0.25 * r, "pass %d: outputs moved %.2f levels (raw %.2f)",
                      pass, e / 300, r / 300);
    }
}
END_TEST

static Suite *sample_suite(void)
{
    Suite *s = suite_create("rt_sample");
    TCase *tc = tcase_create("sample");
    tcase_add_test(tc, test_to_fixed);
    tcase_add_test(tc, test_bilinear_hand);
    tcase_add_test(tc, test_bilinear_step_stride);
    tcase_add_test(tc, test_hist_hand);
    tcase_add_test(tc, test_hist_invariance);
    tcase_add_test(tc, test_log_table);
    tcase_add_test(tc, test_log_standardize);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(sample_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed == 0 ? EXIT_SUCCESS : EXIT_FAILURE;
}
