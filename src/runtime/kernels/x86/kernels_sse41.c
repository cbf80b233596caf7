/*
 * kernels_sse41.c - SSE4.1 variant of the fern accumulation (built with
 * -msse4.1, chosen after the CPUID probe): pmovsxbd widens 4 int8 straight
 * to int32 and pminsd/pmaxsd clamp, about half the instructions of SSE2.
 * Same results as the scalar specification (kernels_c.c).
 */
#include <smmintrin.h>
#include <stdint.h>
#include <string.h>

#include "../kernels.h"

static inline __m128i load4_i8(const int8_t *p)
{
    int32_t v;
    memcpy(&v, p, 4);
    return _mm_cvtepi8_epi32(_mm_cvtsi32_si128(v));
}

static inline __m128i clamp4(__m128i a, __m128i l, __m128i h)
{
    return _mm_min_epi32(_mm_max_epi32(a, l), h);
}

static inline __m128i load4(const int32_t *p)
{
    return _mm_loadu_si128((const __m128i *)(const void *)p);
}

/* Dimensions outer, 16 at a time (four add-max-min chains that overlap),
 * then 8; lanes past n_clamp get bounds that never bind. */
void fm__accumulate_rows8_sse41(int32_t *acc, const int8_t *const *rows, const uint8_t *lshift,
                                int n_rows, int dim_pad, int n_clamp, const int32_t *lo,
                                const int32_t *hi)
{
    int32_t l8[16], h8[16];
    int d = 0;
    for (; d + 16 <= dim_pad; d += 16) {
        __m128i a0 = load4(acc + d), a1 = load4(acc + d + 4);
        __m128i a2 = load4(acc + d + 8), a3 = load4(acc + d + 12);
        fm__bounds8(d, n_clamp, lo, hi, l8, h8);
        fm__bounds8(d + 8, n_clamp, lo, hi, l8 + 8, h8 + 8);
        const __m128i l0 = load4(l8), l1 = load4(l8 + 4), l2 = load4(l8 + 8), l3 = load4(l8 + 12);
        const __m128i h0 = load4(h8), h1 = load4(h8 + 4), h2 = load4(h8 + 8), h3 = load4(h8 + 12);
        for (int k = 0; k < n_rows; k++) {
            const int8_t *r = rows[k] + d;
            const __m128i sh = _mm_cvtsi32_si128(lshift[k]);
            a0 = clamp4(_mm_add_epi32(a0, _mm_sll_epi32(load4_i8(r), sh)), l0, h0);
            a1 = clamp4(_mm_add_epi32(a1, _mm_sll_epi32(load4_i8(r + 4), sh)), l1, h1);
            a2 = clamp4(_mm_add_epi32(a2, _mm_sll_epi32(load4_i8(r + 8), sh)), l2, h2);
            a3 = clamp4(_mm_add_epi32(a3, _mm_sll_epi32(load4_i8(r + 12), sh)), l3, h3);
        }
        _mm_storeu_si128((__m128i *)(void *)(acc + d), a0);
        _mm_storeu_si128((__m128i *)(void *)(acc + d + 4), a1);
        _mm_storeu_si128((__m128i *)(void *)(acc + d + 8), a2);
        _mm_storeu_si128((__m128i *)(void *)(acc + d + 12), a3);
    }
    for (; d + 8 <= dim_pad; d += 8) {
        __m128i a0 = load4(acc + d), a1 = load4(acc + d + 4);
        fm__bounds8(d, n_clamp, lo, hi, l8, h8);
        const __m128i l0 = load4(l8), l1 = load4(l8 + 4), h0 = load4(h8), h1 = load4(h8 + 4);
        for (int k = 0; k < n_rows; k++) {
            const __m128i sh = _mm_cvtsi32_si128(lshift[k]);
            a0 = clamp4(_mm_add_epi32(a0, _mm_sll_epi32(load4_i8(rows[k] + d), sh)), l0, h0);
            a1 = clamp4(_mm_add_epi32(a1, _mm_sll_epi32(load4_i8(rows[k] + d + 4), sh)), l1, h1);
        }
        _mm_storeu_si128((__m128i *)(void *)(acc + d), a0);
        _mm_storeu_si128((__m128i *)(void *)(acc + d + 4), a1);
    }
}
