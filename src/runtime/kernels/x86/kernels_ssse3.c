/*
 * kernels_ssse3.c - SSSE3 variants (built with -mssse3; chosen after the
 * CPUID probe, also as the cap FM_KERNELS_SSSE3: the level of Atom Bonnell
 * and Silvermont-class CPUs without SSE4.1). Byte-identical to the scalar
 * specification (kernels_c.c).
 *
 * The fern sums: rows8_offset.h in lanes of 2^16 units. Its blocks of 16
 * lanes below n_clamp widen by pmaddubsw: its unsigned operand a weight
 * 2^lshift on one byte of each 16-bit pair, its signed one the row, so the
 * high 16 bits of each 32-bit lane hold row[d] << lshift and the low 16
 * bits 0, an exact integer times 2^16, converted as it is (a copy of the
 * weight and one pmaddubsw per four lanes, where pshufb to the top byte
 * needs a copy of the row, the shuffle and a shift). The weights reach the
 * high pair bytes 4 j + 2, 4 j + 3 of a load: the row loaded at p and
 * p - 2 gives bytes 4 j .. 4 j + 3, four registers of transposed lanes
 * (FM_ROWS8_WIDEN_T; it reads the 2 bytes before a row). The block
 * straddling n_clamp and the last 8 lanes of a dim_pad = 16 m + 8 go by
 * pshufb (each byte to the top of its lane, then one arithmetic shift by
 * 8 - lshift), in their order.
 */
#include <tmmintrin.h>

#include "../kernels.h"

/* pmaddubsw's weights for lshift s: 2^s (as an unsigned byte: 128 for 7)
 * at byte 4 j + 2 ([s][0]) or 4 j + 3 ([s][1]) of every lane j, 0 else */
#define FM_W_(s, b)                                                                               \
    {0, 0, (b) ? 0 : 1u << (s), (b) ? 1u << (s) : 0, 0, 0, (b) ? 0 : 1u << (s), (b) ? 1u << (s) : 0, \
     0, 0, (b) ? 0 : 1u << (s), (b) ? 1u << (s) : 0, 0, 0, (b) ? 0 : 1u << (s), (b) ? 1u << (s) : 0}
#define FM_W2_(s) {FM_W_(s, 0), FM_W_(s, 1)}
static const uint8_t fm__rows8_w[8][2][16] __attribute__((aligned(16))) = {
    FM_W2_(0), FM_W2_(1), FM_W2_(2), FM_W2_(3), FM_W2_(4), FM_W2_(5), FM_W2_(6), FM_W2_(7)};
#undef FM_W2_
#undef FM_W_

#define FM_ROWS8_UNIT_BITS 16
/* r[i] lane j = p[4 j + i] << s, times 2^16: bytes 4 j + 2 and 4 j + 3 of
 * the loads at p - 2 (p[4 j], p[4 j + 1]) and p (p[4 j + 2], p[4 j + 3]) */
#define FM_ROWS8_WIDEN_T(p, s, r)                                                                 \
    do {                                                                                          \
        const __m128i *w_ = (const __m128i *)(const void *)fm__rows8_w[s];                        \
        const __m128i b_ = _mm_loadu_si128((const __m128i *)(const void *)((p) - 2));             \
        (r)[0] = _mm_maddubs_epi16(_mm_load_si128(w_), b_);                                       \
        (r)[1] = _mm_maddubs_epi16(_mm_load_si128(w_ + 1), b_);                                   \
        const __m128i a_ = _mm_loadu_si128((const __m128i *)(const void *)(p));                   \
        (r)[2] = _mm_maddubs_epi16(_mm_load_si128(w_), a_);                                       \
        (r)[3] = _mm_maddubs_epi16(_mm_load_si128(w_ + 1), a_);                                   \
    } while (0)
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
