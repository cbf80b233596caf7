/*
 * kernels_sse41.c - SSE4.1 variant of the fern accumulation (built with
 * -msse4.1, chosen after the CPUID probe): pmovsxbd widens 4 int8 straight
 * to int32 and pminsd/pmaxsd clamp, about half the instructions of SSE2.
 * Same results as the scalar specification (kernels_c.c).
 */
#include <smmintrin.h>
#include <stdint.h>
#include <string.h>

#include "kernels/kernels.h"

static inline __m128i load4_i8(const int8_t *p)
{
    int32_t v;
    memcpy(&v, p, 4);
    return _mm_cvtepi8_epi32(_mm_cvtsi32_si128(v));
}

void fm__accumulate_rows8_sse41(int32_t *acc, const int8_t *const *rows, const uint8_t *lshift,
                                int n_rows, int dim_pad, int n_clamp, const int32_t *lo,
                                const int32_t *hi)
{
    for (int d = 0; d + 8 <= dim_pad; d += 8) {
        __m128i a0 = _mm_loadu_si128((const __m128i *)(const void *)(acc + d));
        __m128i a1 = _mm_loadu_si128((const __m128i *)(const void *)(acc + d + 4));
        if (d < n_clamp) {
            int32_t l8[8], h8[8];
            fm__bounds8(d, n_clamp, lo, hi, l8, h8);
            const __m128i l0 = _mm_loadu_si128((const __m128i *)(const void *)l8);
            const __m128i l1 = _mm_loadu_si128((const __m128i *)(const void *)(l8 + 4));
            const __m128i h0 = _mm_loadu_si128((const __m128i *)(const void *)h8);
            const __m128i h1 = _mm_loadu_si128((const __m128i *)(const void *)(h8 + 4));
            for (int k = 0; k < n_rows; k++) {
                const __m128i sh = _mm_cvtsi32_si128(lshift[k]);
                __m128i r0 = _mm_sll_epi32(load4_i8(rows[k] + d), sh);
                __m128i r1 = _mm_sll_epi32(load4_i8(rows[k] + d + 4), sh);
                a0 = _mm_min_epi32(_mm_max_epi32(_mm_add_epi32(a0, r0), l0), h0);
                a1 = _mm_min_epi32(_mm_max_epi32(_mm_add_epi32(a1, r1), l1), h1);
            }
        } else {
            for (int k = 0; k < n_rows; k++) {
                const __m128i sh = _mm_cvtsi32_si128(lshift[k]);
                a0 = _mm_add_epi32(a0, _mm_sll_epi32(load4_i8(rows[k] + d), sh));
                a1 = _mm_add_epi32(a1, _mm_sll_epi32(load4_i8(rows[k] + d + 4), sh));
            }
        }
        _mm_storeu_si128((__m128i *)(void *)(acc + d), a0);
        _mm_storeu_si128((__m128i *)(void *)(acc + d + 4), a1);
    }
}
