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

/* rows8_clamp.h with pmovsxbd widening and pminsd / pmaxsd clamps */
#define FM_RC_NAME fm__accumulate_rows8_sse41
#define FM_RC_CLAMP(a, l, h) clamp4(a, l, h)
#define FM_RC_ROW8(p, sh, r)                                                                      \
    do {                                                                                          \
        (r)[0] = _mm_sll_epi32(load4_i8(p), sh);                                                  \
        (r)[1] = _mm_sll_epi32(load4_i8((p) + 4), sh);                                            \
    } while (0)
#include "rows8_clamp.h"
