/*
 * kernels_avx2.c - AVX2 variant of the stage-wide 8-bit fern accumulation
 * (built with -mavx2, chosen after the CPUID + XGETBV probe): 8 int32 lanes,
 * vpmovsxbd straight from 8 bytes, vpminsd/vpmaxsd clamps. Same results as
 * the scalar specification (kernels_c.c). Desktop x86 only; the low-power
 * targets use SSE2/SSE4.1 or NEON.
 */
#include <immintrin.h>
#include <stdint.h>

#include "kernels/kernels.h"

void fm__accumulate_rows8_avx2(int32_t *acc, const int8_t *const *rows, const uint8_t *lshift,
                               int n_rows, int dim_pad, int n_clamp, const int32_t *lo,
                               const int32_t *hi)
{
    for (int d = 0; d + 8 <= dim_pad; d += 8) {
        __m256i a = _mm256_loadu_si256((const __m256i *)(const void *)(acc + d));
        if (d < n_clamp) {
            int32_t l8[8], h8[8];
            fm__bounds8(d, n_clamp, lo, hi, l8, h8);
            const __m256i l = _mm256_loadu_si256((const __m256i *)(const void *)l8);
            const __m256i h = _mm256_loadu_si256((const __m256i *)(const void *)h8);
            for (int k = 0; k < n_rows; k++) {
                __m256i r = _mm256_cvtepi8_epi32(_mm_loadl_epi64((const __m128i *)(const void *)(rows[k] + d)));
                r = _mm256_sll_epi32(r, _mm_cvtsi32_si128(lshift[k]));
                a = _mm256_min_epi32(_mm256_max_epi32(_mm256_add_epi32(a, r), l), h);
            }
        } else {
            for (int k = 0; k < n_rows; k++) {
                __m256i r = _mm256_cvtepi8_epi32(_mm_loadl_epi64((const __m128i *)(const void *)(rows[k] + d)));
                a = _mm256_add_epi32(a, _mm256_sll_epi32(r, _mm_cvtsi32_si128(lshift[k])));
            }
        }
        _mm256_storeu_si256((__m256i *)(void *)(acc + d), a);
    }
}
