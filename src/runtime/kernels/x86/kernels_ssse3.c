/*
 * kernels_ssse3.c - SSSE3 variants (built with -mssse3; chosen after the
 * CPUID probe, also as the cap FM_KERNELS_SSSE3: the level of Atom Bonnell
 * and Silvermont-class CPUs without SSE4.1). Byte-identical to the scalar
 * specification (kernels_c.c).
 *
 * The fern sums: rows8_offset.h with pshufb widening each byte straight to
 * the top of its 32-bit lane (one shuffle and one arithmetic shift per four
 * lanes, against two unpacks and a shift in SSE2).
 */
#include <tmmintrin.h>

#include "../kernels.h"

/* byte 4 i + j of the 16 to the top byte of lane j of register i */
#define FM_TOP(i)                                                                                 \
    _mm_setr_epi8(-128, -128, -128, 4 * (i), -128, -128, -128, 4 * (i) + 1, -128, -128, -128,     \
                  4 * (i) + 2, -128, -128, -128, 4 * (i) + 3)
#define FM_ROWS8_WIDEN(p, sh, r)                                                                  \
    do {                                                                                          \
        const __m128i b_ = _mm_loadu_si128((const __m128i *)(const void *)(p));                   \
        (r)[0] = _mm_sra_epi32(_mm_shuffle_epi8(b_, FM_TOP(0)), sh);                              \
        (r)[1] = _mm_sra_epi32(_mm_shuffle_epi8(b_, FM_TOP(1)), sh);                              \
        (r)[2] = _mm_sra_epi32(_mm_shuffle_epi8(b_, FM_TOP(2)), sh);                              \
        (r)[3] = _mm_sra_epi32(_mm_shuffle_epi8(b_, FM_TOP(3)), sh);                              \
    } while (0)
#define FM_ROWS8_WIDEN8(p, sh, r)                                                                 \
    do {                                                                                          \
        const __m128i b_ = _mm_loadl_epi64((const __m128i *)(const void *)(p));                   \
        (r)[0] = _mm_sra_epi32(_mm_shuffle_epi8(b_, FM_TOP(0)), sh);                              \
        (r)[1] = _mm_sra_epi32(_mm_shuffle_epi8(b_, FM_TOP(1)), sh);                              \
    } while (0)
#define FM_ROWS8_NAME fm__accumulate_rows8_ssse3
#include "rows8_offset.h"
