/*
 * regress_noise.c - the training-time pixel noise of regress.c
 * (fmt_train_params.pixel_noise), fast and still exactly the bytes of
 *     v[p] = clamp(lround(v[p] + sigma * fmt__rng_normal(r)), 0, 255).
 *
 * The Box-Muller draws (a log and a cosine per pixel, 316 M of them for the
 * Talking Face setup) were a fifth of the training's CPU time. Here each
 * block of draws is first evaluated by a vectorizable polynomial version of
 * the same formula, accurate to about 1e-14 (test_train checks 3e-14 over a
 * million draws); only the rounding of v + sigma * n is needed, and it is
 * the same as the exact one's unless v + sigma * n lies within 1e-10 (1 +
 * sigma) of a half-integer. Those pixels (a few in a billion) take the exact formula
 * (fmt__rng_normal_of, the function fmt__rng_normal itself uses, compiled
 * in regress_rng.c without this file's flags). So the model does not change.
 *
 * The Makefile compiles this file with -fno-math-errno -fno-trapping-math
 * (no errno check after the square root, selects without branches: what the
 * vectorizer needs; neither changes an IEEE result, and the approximation
 * only decides roundings it can prove anyway). No -ffast-math.
 */
#include <math.h>
#include <string.h>

#include "train.h"

#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC optimize("O3")
#endif
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__linux__)
#define NOISE_CLONES __attribute__((target_clones("avx2", "default")))
#else
#define NOISE_CLONES
#endif

#define NOISE_BLK 64
/* The approximation is within 1e-13 of the exact normal (|n| <= 8.6), so
 * v + sigma * n within 1e-13 (1 + sigma) gray levels with the rounding of
 * the sum: a margin of 1e-10 (1 + sigma) is safe by a factor of 1000. */
#define NEAR_HALF 1e-10

typedef union bits64 {
    uint64_t u;
    double d;
} bits64;

/* (double)i for i < 2^52, without a conversion instruction SSE2 lacks:
 * the bits of 2^52 + i, minus 2^52. */
static inline double small_u64_to_double(uint64_t i)
{
    const bits64 b = {i | 0x4330000000000000ULL};
    return b.d - 4503599627370496.0;
}

/* out[k] ~ fmt__rng_normal_of(a[k], b[k]) = sqrt(-2 ln u) cos(2 pi v) with
 * u = 1 - (a >> 11) 2^-53 and v = (b >> 11) 2^-53: ln u from the exponent
 * and the mantissa m in [sqrt(1/2), sqrt(2)) as 2 atanh((m - 1) / (m + 1))
 * (series to z^8: error < 2e-14), the cosine on v reduced to the nearest
 * quarter turn (exact integer steps) and Taylor series on [-pi/4, pi/4]
 * (errors < 1e-15). No branches, so the loop vectorizes. */
NOISE_CLONES static void normal_approx(const uint64_t *restrict a, const uint64_t *restrict b, int m,
                                       double *restrict out)
{
    for (int k = 0; k < m; k++) {
        const uint64_t ia = a[k] >> 11, ib = b[k] >> 11;
        const double U = (2.0 * small_u64_to_double(ia >> 1) + small_u64_to_double(ia & 1)) *
                         (1.0 / 9007199254740992.0);
        bits64 u;
        u.d = 1.0 - U; /* exact, in (0, 1] */
        double e = small_u64_to_double(u.u >> 52) - 1023.0;
        const bits64 mb = {(u.u & 0x000fffffffffffffULL) | 0x3ff0000000000000ULL};
        const double half = mb.d > 1.4142135623730951 ? 0.5 : 1.0;
        e += half == 0.5 ? 1.0 : 0.0;
        const double mm = mb.d * half;
        const double s = (mm - 1.0) / (mm + 1.0), z = s * s;
        const double series =
            1.0 + z * (1.0 / 3 + z * (1.0 / 5 + z * (1.0 / 7 + z * (1.0 / 9 + z * (1.0 / 11 + z * (1.0 / 13 +
                  z * (1.0 / 15 + z * (1.0 / 17))))))));
        const double L = e * 0.6931471805599453 + 2.0 * s * series;
        const double R = sqrt(-2.0 * L);
        /* v = q / 4 + r, q the nearest quarter (0..4), |r| <= 1/8 */
        const uint64_t q = (ib + (1ULL << 50)) >> 51, ri = ib + (1ULL << 50) - (q << 51);
        const double r = (small_u64_to_double(ri) - 1125899906842624.0) * (1.0 / 9007199254740992.0);
        const double f = 6.283185307179586 * r, f2 = f * f;
        const double c =
            1.0 + f2 * (-1.0 / 2 + f2 * (1.0 / 24 + f2 * (-1.0 / 720 + f2 * (1.0 / 40320 +
                  f2 * (-1.0 / 3628800 + f2 * (1.0 / 479001600 + f2 * (-1.0 / 87178291200.0 +
                  f2 * (1.0 / 20922789888000.0))))))));
        const double sn =
            f * (1.0 + f2 * (-1.0 / 6 + f2 * (1.0 / 120 + f2 * (-1.0 / 5040 + f2 * (1.0 / 362880 +
                 f2 * (-1.0 / 39916800 + f2 * (1.0 / 6227020800.0 + f2 * (-1.0 / 1307674368000.0))))))));
        /* cos(2 pi v) = cos(f + q pi / 2): c, -sn, -c, sn */
        const double kq = small_u64_to_double(q & 3);
        const double cs = kq == 1.0 || kq == 3.0 ? sn : c;
        out[k] = R * (kq == 1.0 || kq == 2.0 ? -cs : cs);
    }
}

double fmt__noise_normal_approx(uint64_t a, uint64_t b)
{
    double n;
    normal_approx(&a, &b, 1, &n);
    return n;
}

void fmt__noise_add(fmt__rng *r, double sigma, uint8_t *v, int n)
{
    uint64_t a[NOISE_BLK], b[NOISE_BLK];
    double nn[NOISE_BLK];
    const double near = NEAR_HALF * (1.0 + sigma);
    for (int p0 = 0; p0 < n; p0 += NOISE_BLK) {
        const int m = n - p0 < NOISE_BLK ? n - p0 : NOISE_BLK;
        for (int k = 0; k < m; k++) { /* the draws in fmt__rng_normal's order */
            a[k] = fmt__rng_u64(r);
            b[k] = fmt__rng_u64(r);
        }
        normal_approx(a, b, m, nn);
        for (int k = 0; k < m; k++) {
            uint8_t *px = v + p0 + k;
            const double x = *px + sigma * nn[k];
            if (x < 0.5 - near) {
                *px = 0;
            } else if (x >= 255.5 + near) {
                *px = 255;
            } else {
                const int t = (int)x; /* x > 0: the floor */
                const double frac = x - (double)t;
                if (fabs(frac - 0.5) < near) /* too close to call: the exact formula */
                    *px = fmt__round_gray(*px + sigma * fmt__rng_normal_of(a[k], b[k]));
                else
                    *px = (uint8_t)(t + (frac > 0.5));
            }
        }
    }
}
