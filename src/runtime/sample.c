/*
 * sample.c - the scalar specification of appearance sampling (paper Eq. 6)
 * and histogram normalization (§3). The trainer calls these very functions,
 * so training and run-time features are bit-identical; SIMD kernels in
 * kernels/ must reproduce them byte for byte.
 */
#include "sample.h"

#define FM_FIX_ONE (1 << FM_SAMPLE_FRAC_BITS)
#define FM_FIX_MASK (FM_FIX_ONE - 1)
#define FM_FIX_LIMIT (1 << 30)

int32_t fm__to_fixed(float v)
{
    return fm__to_fixed_inline(v);
}

/*
 * Separable bilinear interpolation with one rounding per pass, so every
 * intermediate fits in 16 bits (the SIMD kernels use 16-bit lanes):
 *   x clamped to [0, (W-1)*256], y to [0, (H-1)*256];
 *   x0 = x >> 8, fx = x & 255, x1 = min(x0 + 1, W - 1)  (likewise y);
 *   top = (I(x0,y0) * (256 - fx) + I(x1,y0) * fx + 128) >> 8
 *   bot = (I(x0,y1) * (256 - fx) + I(x1,y1) * fx + 128) >> 8
 *   out = (top * (256 - fy) + bot * fy + 128) >> 8
 * Every sum is at most 255 * 256 + 128 < 65536 and the result is 0..255.
 */
void fm__sample_bilinear_c(const fm_image *img, const int32_t *xy, int n, uint8_t *out)
{
    const uint8_t *data = img->data;
    const int32_t xmax = (int32_t)(img->width - 1) << FM_SAMPLE_FRAC_BITS;
    const int32_t ymax = (int32_t)(img->height - 1) << FM_SAMPLE_FRAC_BITS;
    const ptrdiff_t step = img->pixel_step, stride = img->stride;
    for (int i = 0; i < n; i++) {
        int32_t x = xy[2 * i], y = xy[2 * i + 1];
        x = x < 0 ? 0 : (x > xmax ? xmax : x);
        y = y < 0 ? 0 : (y > ymax ? ymax : y);
        int32_t x0 = x >> FM_SAMPLE_FRAC_BITS, y0 = y >> FM_SAMPLE_FRAC_BITS;
        uint32_t fx = (uint32_t)(x & FM_FIX_MASK), fy = (uint32_t)(y & FM_FIX_MASK);
        ptrdiff_t dx = x0 < img->width - 1 ? step : 0;
        ptrdiff_t dy = y0 < img->height - 1 ? stride : 0;
        const uint8_t *p = data + (ptrdiff_t)y0 * stride + (ptrdiff_t)x0 * step;
        uint32_t top = ((uint32_t)p[0] * (FM_FIX_ONE - fx) + (uint32_t)p[dx] * fx + 128u) >> 8;
        uint32_t bot = ((uint32_t)p[dy] * (FM_FIX_ONE - fx) + (uint32_t)p[dy + dx] * fx + 128u) >> 8;
        out[i] = (uint8_t)((top * (FM_FIX_ONE - fy) + bot * fy + 128u) >> 8);
    }
}

/*
 * Mid-rank CDF: for a sample of value v, with `less` samples below v and
 * `eq` samples equal to v (itself included),
 *   r   = 2 * less + eq                     (twice the mid-rank, 1 .. 2n-1)
 *   M   = (255 * 2^24 + n) / (2 * n)        (integer division: round(255 * 2^24 / 2n))
 *   out = (r * M + 2^23) >> 24              (~ round(255 * r / 2n))
 * in 32-bit unsigned arithmetic (r * M + 2^23 <= 255 * 2^24 + n + 2^23 < 2^32
 * for n <= 65535). Ranks are unchanged by any strictly increasing map of the
 * intensities, hence the invariance. Requires 1 <= n <= 65535.
 */
void fm__hist_normalize_c(const uint8_t *in, int n, uint8_t *out)
{
    uint32_t hist[256];
    uint8_t lut[256];
    for (int v = 0; v < 256; v++)
        hist[v] = 0;
    for (int i = 0; i < n; i++)
        hist[in[i]]++;
    const uint32_t un = (uint32_t)n;
    const uint32_t m = (255u * (1u << 24) + un) / (2u * un);
    uint32_t less = 0;
    for (int v = 0; v < 256; v++) {
        uint32_t r = 2u * less + hist[v];
        lut[v] = (uint8_t)((r * m + (1u << 23)) >> 24);
        less += hist[v];
    }
    for (int i = 0; i < n; i++)
        out[i] = lut[in[i]];
}
