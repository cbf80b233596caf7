/*
 * rows8_clamp.h - the stage-wide fern sums (fm__accumulate_rows8_fn) with
 * 32-bit integer lanes and a clamp per row, for x86 kernel files. Internal.
 *
 * Dimensions outer with the accumulators in registers: 16 at a time (four
 * add-clamp chains that overlap), then 8; lanes at or past n_clamp get
 * bounds that never bind (fm__bounds8). The same integer operations as the
 * spec, so the same result.
 *
 * Included once per kernel file, which first defines FM_RC_NAME (the
 * function), FM_RC_CLAMP(a, l, h) (min(max(a, l), h) of 4 int32) and
 * FM_RC_ROW8(p, sh, r) (8 int8 at p as 2 x 4 int32 in r[0..1], each
 * p[j] << lshift with sh = _mm_cvtsi32_si128(lshift)).
 */
#include <emmintrin.h>
#include <stdint.h>

#include "../kernels.h"

/* Lanes d .. d + 4 nb - 1 through all rows, nb = 4 or 2 a constant of each
 * call (the loops over j unroll into nb chains in registers). */
static inline __attribute__((always_inline)) void fm__rows8_clamp_group(
    int32_t *acc, const int8_t *const *rows, const uint8_t *lshift, int n_rows, int d, int n_clamp,
    const int32_t *lo, const int32_t *hi, const int nb)
{
    int32_t l8[16], h8[16];
    __m128i a[4], l[4], h[4];
    for (int e = 0; e < nb; e += 2)
        fm__bounds8(d + 4 * e, n_clamp, lo, hi, l8 + 4 * e, h8 + 4 * e);
    FM__UNROLL8
    for (int j = 0; j < nb; j++) {
        a[j] = _mm_loadu_si128((const __m128i *)(const void *)(acc + d + 4 * j));
        l[j] = _mm_loadu_si128((const __m128i *)(const void *)(l8 + 4 * j));
        h[j] = _mm_loadu_si128((const __m128i *)(const void *)(h8 + 4 * j));
    }
    for (int k = 0; k < n_rows; k++) {
        const __m128i sh = _mm_cvtsi32_si128(lshift[k]);
        __m128i r[4];
        FM_RC_ROW8(rows[k] + d, sh, r);
        if (nb == 4)
            FM_RC_ROW8(rows[k] + d + 8, sh, r + 2);
        FM__UNROLL8
        for (int j = 0; j < nb; j++)
            a[j] = FM_RC_CLAMP(_mm_add_epi32(a[j], r[j]), l[j], h[j]);
    }
    FM__UNROLL8
    for (int j = 0; j < nb; j++)
        _mm_storeu_si128((__m128i *)(void *)(acc + d + 4 * j), a[j]);
}

void FM_RC_NAME(int32_t *acc, const int8_t *const *rows, const uint8_t *lshift, int n_rows,
                int dim_pad, int n_clamp, const int32_t *lo, const int32_t *hi)
{
    int d = 0;
    for (; d + 16 <= dim_pad; d += 16)
        fm__rows8_clamp_group(acc, rows, lshift, n_rows, d, n_clamp, lo, hi, 4);
    for (; d + 8 <= dim_pad; d += 8)
        fm__rows8_clamp_group(acc, rows, lshift, n_rows, d, n_clamp, lo, hi, 2);
}
