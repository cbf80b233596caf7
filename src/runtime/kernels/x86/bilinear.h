/*
 * bilinear.h - the 16-bit arithmetic of the SIMD bilinear samplers (SSE2
 * intrinsics; included by the SSE2 and AVX2 kernel files). Internal.
 */
#ifndef FM_X86_BILINEAR_H
#define FM_X86_BILINEAR_H

#include <emmintrin.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "fm.h"

/* The spec of sample.c for 8 points from their pixel pairs: top holds
 * I(x0, y0) in the low and I(x0 + 1, y0) in the high byte of each 16-bit
 * lane (a little-endian 16-bit load), bot likewise row y0 + 1; wx, wy the
 * fractions (0 .. 256). Writes 8 bytes. */
static inline void fm__bilinear8_pairs(__m128i top, __m128i bot, __m128i wx, __m128i wy, uint8_t *out)
{
    const __m128i one = _mm_set1_epi16(256), half = _mm_set1_epi16(128), lo8 = _mm_set1_epi16(255);
    const __m128i va = _mm_and_si128(top, lo8), vb = _mm_srli_epi16(top, 8);
    const __m128i vc = _mm_and_si128(bot, lo8), vd = _mm_srli_epi16(bot, 8);
    const __m128i gx = _mm_sub_epi16(one, wx), gy = _mm_sub_epi16(one, wy);
    __m128i t = _mm_add_epi16(_mm_add_epi16(_mm_mullo_epi16(va, gx), _mm_mullo_epi16(vb, wx)), half);
    __m128i u = _mm_add_epi16(_mm_add_epi16(_mm_mullo_epi16(vc, gx), _mm_mullo_epi16(vd, wx)), half);
    t = _mm_srli_epi16(t, 8);
    u = _mm_srli_epi16(u, 8);
    __m128i r = _mm_add_epi16(_mm_add_epi16(_mm_mullo_epi16(t, gy), _mm_mullo_epi16(u, wy)), half);
    r = _mm_srli_epi16(r, 8);
    _mm_storel_epi64((__m128i *)(void *)out, _mm_packus_epi16(r, r));
}

/* The pixel pairs of 8 points at byte offsets o[j] (top row) and
 * o[j] + stride (bottom row) of data, into the 16-bit lanes j of *top, *bot. */
static inline void fm__load_pairs8(const uint8_t *data, const int32_t o[8], ptrdiff_t stride,
                                   __m128i *top, __m128i *bot)
{
    __m128i t = _mm_setzero_si128(), b = _mm_setzero_si128();
#define FM_PAIR(j)                                                                                \
    do {                                                                                          \
        uint16_t t_, b_;                                                                          \
        memcpy(&t_, data + o[j], 2);                                                              \
        memcpy(&b_, data + o[j] + stride, 2);                                                     \
        t = _mm_insert_epi16(t, t_, j);                                                           \
        b = _mm_insert_epi16(b, b_, j);                                                           \
    } while (0)
    FM_PAIR(0);
    FM_PAIR(1);
    FM_PAIR(2);
    FM_PAIR(3);
    FM_PAIR(4);
    FM_PAIR(5);
    FM_PAIR(6);
    FM_PAIR(7);
#undef FM_PAIR
    *top = t;
    *bot = b;
}

/* Whether the pair samplers take img: 1-byte pixels, both sides at least 2
 * (the last column / row trick of kernels_avx2.c), byte offsets in int32. */
static inline int fm__pairs_ok(const fm_image *img)
{
    return img->pixel_step == 1 && img->width >= 2 && img->height >= 2 &&
           (ptrdiff_t)(img->height - 1) * img->stride + img->width <= INT32_MAX;
}

#endif /* FM_X86_BILINEAR_H */
