/* Check suite: io/number.h's fmio_format_g9 against the C library's own
 * snprintf("%.9g") on (a) pseudo-random float bit patterns of every
 * exponent and of the fast path's, (b) every float near each decision point
 * (10^j for j = -4..9, where the decimal exponent changes, and 2^j, where
 * the binary one does), (c) exact ties (10 significant digits ending in 5)
 * rounded half to even both ways, (d) the values a tracking CSV holds, and
 * the special values. A mismatch prints the float's bits and both strings.
 * FM_G9_EXHAUSTIVE=1 also compares every float of the fast path's range
 * (2^-15 <= v < 2^31, the binades around 1e-4 <= v < 1e9: 386 M floats). */
#include <check.h>
#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "check_main.h"
#include "io/number.h"

static float from_bits(uint32_t b)
{
    float v;
    memcpy(&v, &b, sizeof v);
    return v;
}

static uint32_t to_bits(float v)
{
    uint32_t b;
    memcpy(&b, &v, sizeof b);
    return b;
}

/* One float compared: the strings and the lengths. */
static void check_bits(uint32_t b)
{
    char got[FMIO_G9_SIZE + 8], want[64];
    float v = from_bits(b);
    memset(got, 'X', sizeof got);
    int n_got = fmio_format_g9(got, v);
    int n_want = snprintf(want, sizeof want, "%.9g", (double)v);
    if (n_got != n_want || strcmp(got, want) != 0 || got[FMIO_G9_SIZE] != 'X')
        ck_abort_msg("float bits 0x%08x: fmio_format_g9 \"%.*s\" (length %d), snprintf \"%s\" "
                     "(length %d)",
                     (unsigned)b, FMIO_G9_SIZE, got, n_got, want, n_want);
}

static void check_float(float v)
{
    check_bits(to_bits(v));
}

/* Every float from b - radius to b + radius (bit patterns, both signs). */
static void check_around(uint32_t b, uint32_t radius)
{
    for (uint32_t i = b - radius; i != b + radius + 1; i++) {
        check_bits(i);
        check_bits(i | 0x80000000u);
    }
}

/* xorshift64*: a fixed, platform-independent sequence. */
static uint32_t rnd(uint64_t *s)
{
    *s ^= *s >> 12;
    *s ^= *s << 25;
    *s ^= *s >> 27;
    return (uint32_t)((*s * 2685821657736338717ull) >> 32);
}

START_TEST(test_g9_random_bits)
{
    uint64_t s = 0x9e3779b97f4a7c15ull;
    /* (a) any pattern: NaNs, infinities, subnormals, huge and tiny values
     * take snprintf's path, and their sign and zero handling is checked. */
    for (int i = 0; i < 500000; i++)
        check_bits(rnd(&s));
    /* the fast path's exponents (2^-15 .. 2^31) with any sign and significand */
    for (int i = 0; i < 1500000; i++) {
        uint32_t r = rnd(&s);
        uint32_t e = 112u + (rnd(&s) % 47u);
        check_bits((r & 0x807fffffu) | (e << 23));
    }
}
END_TEST

START_TEST(test_g9_decision_points)
{
    /* d = floor(log10 |v|) changes at 10^j: every float within 2^13 ulps
     * (a relative 1e-3) of each, so also those whose 9 digits round up to
     * the next power (none does in this range: a float's spacing, 6e-8
     * relative, is coarser than a 9-digit half unit, 5e-10, and 10^j for
     * j >= 0 is a float). 1e-4 and 1e9 are the fast path's own bounds. */
    for (int j = -5; j <= 10; j++)
        check_around(to_bits((float)pow(10.0, j)), 1u << 13);
    /* the binary exponent (the estimate of d, the shift) changes at 2^j */
    for (int j = -16; j <= 32; j++)
        check_around((uint32_t)(127 + j) << 23, 1u << 10);
    /* the largest and smallest of everything */
    check_around(to_bits(FLT_MAX) - 1024, 1024);
    check_around(to_bits(FLT_MIN), 1024);
    check_around(0, 1024); /* zeros and the smallest subnormals */
    check_around(0x7f800000u, 1024); /* the largest floats, the infinities, NaNs */
}
END_TEST

START_TEST(test_g9_ties)
{
    /* k 2^-s with k odd is exactly k 5^s 10^-s: its significant digits are
     * those of k 5^s, which ends in 5 and has no trailing zero. With 10 of
     * them, the 9-digit rounding is an exact tie; half to even rounds it
     * down when the 9th digit is even, up when it is odd. Floats have k < 2^24:
     * s = 3..13 give ties in [1e-4, 1e9). */
    uint64_t s_rng = 12345;
    int n_ties = 0, n_up = 0;
    for (int s = 1; s <= 30; s++) {
        uint64_t p5 = 1;
        for (int i = 0; i < s; i++)
            p5 *= 5;
        if (p5 > 10000000000ull)
            break;
        uint64_t k_lo = (1000000000ull + p5 - 1) / p5, k_hi = (10000000000ull - 1) / p5;
        if (k_hi >= (1u << 24))
            k_hi = (1u << 24) - 1;
        if (k_lo > k_hi)
            continue;
        for (int i = 0; i < 20000; i++) {
            /* both ends of the range, then pseudo-random k */
            uint64_t k = i == 0 ? k_lo : i == 1 ? k_hi : k_lo + rnd(&s_rng) % (k_hi - k_lo + 1);
            k |= 1;
            if (k > k_hi)
                k -= 2;
            if (k < k_lo)
                continue;
            float v = ldexpf((float)k, -s); /* exact: k < 2^24 */
            ck_assert(v == ldexp((double)k, -s));
            check_float(v);
            check_float(-v);
            n_ties++;
            n_up += (int)(((k * p5) / 10) % 2); /* the 9th digit odd: rounded up */
        }
    }
    ck_assert_msg(n_ties > 100000 && n_up > n_ties / 4 && n_up < 3 * n_ties / 4,
                  "%d ties, %d rounded up", n_ties, n_up);
    /* e.g. 1/8192 = 0.0001220703125 */
    char buf[FMIO_G9_SIZE];
    ck_assert_int_eq(fmio_format_g9(buf, 1.0f / 8192), 14);
    ck_assert_str_eq(buf, "0.000122070312");
}
END_TEST

/* Uniform pseudo-random floats in [lo, hi), computed in float as the tools do. */
static void check_uniform(uint64_t *s, float lo, float hi, int n)
{
    for (int i = 0; i < n; i++) {
        float u = (float)(rnd(s) >> 8) * (1.0f / 16777216.0f);
        check_float(lo + (hi - lo) * u);
    }
}

START_TEST(test_g9_csv_values)
{
    uint64_t s = 777;
    check_uniform(&s, 0.0f, 2000.0f, 100000);  /* landmark pixels */
    check_uniform(&s, 0.0f, 1.0f, 100000);     /* expression coefficients, confidence */
    check_uniform(&s, -1.0f, 1.0f, 100000);    /* quaternion components */
    check_uniform(&s, -200.0f, 200.0f, 100000); /* translations in cm */
    check_uniform(&s, -180.0f, 180.0f, 100000); /* head angles in degrees */
    /* pixels on a fixed-point grid (the runtime's 1/64 px), fractions of a frame rate */
    for (int i = 0; i < 2000 * 64; i++)
        check_float((float)i / 64.0f);
    for (int i = 0; i < 100000; i++)
        check_float((float)i / 30.0f);
    const float special[] = {0.0f,     -0.0f,     1.0f,         -1.0f,           0.5f,
                             0.1f,     1e-4f,     1e9f,         1e8f,            99999.5f,
                             1e-5f,    FLT_MIN,   FLT_MAX,      from_bits(1),    NAN,
                             -NAN,     INFINITY,  -INFINITY,    123456789.0f,    0.000123456789f};
    for (size_t i = 0; i < sizeof special / sizeof special[0]; i++)
        check_float(special[i]);
    char buf[FMIO_G9_SIZE];
    ck_assert_int_eq(fmio_format_g9(buf, -0.0f), 2);
    ck_assert_str_eq(buf, "-0");
    ck_assert_int_eq(fmio_format_g9(buf, 320.5f), 5);
    ck_assert_str_eq(buf, "320.5");
    ck_assert_int_eq(fmio_format_g9(buf, 0.1f), 11);
    ck_assert_str_eq(buf, "0.100000001");
    ck_assert_int_eq(fmio_format_g9(buf, -FLT_MIN), 15);
    ck_assert_str_eq(buf, "-1.17549435e-38");
}
END_TEST

START_TEST(test_g9_exhaustive)
{
    const char *on = getenv("FM_G9_EXHAUSTIVE");
    if (!on || strcmp(on, "1") != 0)
        return;
    /* 2^-15 <= |v| < 2^31, positive (the sign is a prefix, checked above) */
    for (uint32_t b = 112u << 23; b < 158u << 23; b++)
        check_bits(b);
}
END_TEST

static Suite *number_suite(void)
{
    Suite *s = suite_create("io_number");
    TCase *tc = tcase_create("format_g9");
    const char *ex = getenv("FM_G9_EXHAUSTIVE");
    if (ex && strcmp(ex, "1") == 0)
        tcase_set_timeout(tc, 7200); /* minutes of snprintf (2.5 min on the CI's machine) */
    tcase_add_test(tc, test_g9_random_bits);
    tcase_add_test(tc, test_g9_decision_points);
    tcase_add_test(tc, test_g9_ties);
    tcase_add_test(tc, test_g9_csv_values);
    tcase_add_test(tc, test_g9_exhaustive);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    return check_run_suite(number_suite());
}
