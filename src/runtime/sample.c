/*
 * sample.c - the scalar specification of appearance sampling (paper Eq. 6)
 * and the appearance normalizations: histogram normalization (§3) and the
 * log table (docs/training.md, "Log-intensity features"). The trainer calls these very functions,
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

/*
 * The log table: lut[v] = round(255 * ln((v + 16) / 16) / ln(271 / 16)),
 * 0..255, non-decreasing (computed in double precision once; no entry
 * lies within 0.003 of a rounding boundary, tests/test_rt_sample.c recomputes
 * it). A pair difference lut[a] - lut[b] is then about 90 ln((a + 16) /
 * (b + 16)): a gain common to both pixels cancels (exactly for bright pixels,
 * less as the offset 16 matters in the dark), which is what a smooth light
 * field does to two nearby samples. The offset keeps sensor noise in dark
 * pixels from being blown up (the slope is 5.6 levels per gray level at 0,
 * 0.33 at 255). A literal table, not libm, so every platform agrees.
 */
static const uint8_t fm__log_lut[256] = {
      0,   5,  11,  15,  20,  25,  29,  33,  37,  40,  44,  47,  50,  54,  57,  60,
     62,  65,  68,  71,  73,  76,  78,  80,  83,  85,  87,  89,  91,  93,  95,  97,
     99, 101, 103, 104, 106, 108, 110, 111, 113, 114, 116, 118, 119, 121, 122, 124,
    125, 126, 128, 129, 130, 132, 133, 134, 136, 137, 138, 139, 140, 142, 143, 144,
    145, 146, 147, 148, 149, 151, 152, 153, 154, 155, 156, 157, 158, 159, 160, 161,
    161, 162, 163, 164, 165, 166, 167, 168, 169, 170, 170, 171, 172, 173, 174, 175,
    175, 176, 177, 178, 179, 179, 180, 181, 182, 182, 183, 184, 185, 185, 186, 187,
    187, 188, 189, 189, 190, 191, 192, 192, 193, 194, 194, 195, 195, 196, 197, 197,
    198, 199, 199, 200, 200, 201, 202, 202, 203, 203, 204, 205, 205, 206, 206, 207,
    208, 208, 209, 209, 210, 210, 211, 211, 212, 212, 213, 214, 214, 215, 215, 216,
    216, 217, 217, 218, 218, 219, 219, 220, 220, 221, 221, 222, 222, 223, 223, 223,
    224, 224, 225, 225, 226, 226, 227, 227, 228, 228, 229, 229, 229, 230, 230, 231,
    231, 232, 232, 232, 233, 233, 234, 234, 235, 235, 235, 236, 236, 237, 237, 237,
    238, 238, 239, 239, 239, 240, 240, 241, 241, 241, 242, 242, 243, 243, 243, 244,
    244, 244, 245, 245, 246, 246, 246, 247, 247, 247, 248, 248, 248, 249, 249, 250,
    250, 250, 251, 251, 251, 252, 252, 252, 253, 253, 253, 254, 254, 254, 255, 255,
};

void fm__log_normalize_c(const uint8_t *in, int n, uint8_t *out)
{
    for (int i = 0; i < n; i++)
        out[i] = fm__log_lut[in[i]];
}

/*
 * The log samples standardized over the vector: with L_i = lut[in_i],
 * S = sum L_i and D = sum |n L_i - S| (n^2 times the mean absolute deviation
 * of the L_i),
 *   out_i = clamp(128 + round(48 n (n L_i - S) / D), 0, 255)   (128 if D = 0)
 * rounding half away from zero, in 64-bit integers (|48 n (n L_i - S)| <
 * 48 * 65535^2 * 255 < 2^46). The mean goes (a global gain, in the log), and
 * the spread is scaled to a mean absolute deviation of 48 levels: a gamma,
 * which multiplies the logs, goes too (up to the table's offset 16), and the
 * fern thresholds see the spread of the rank mode (uniform 0..255: 64).
 */
void fm__log_standardize_c(const uint8_t *in, int n, uint8_t *out)
{
    int64_t s = 0, d = 0;
    for (int i = 0; i < n; i++)
        s += fm__log_lut[in[i]];
    for (int i = 0; i < n; i++) {
        int64_t e = (int64_t)n * fm__log_lut[in[i]] - s;
        d += e < 0 ? -e : e;
    }
    for (int i = 0; i < n; i++) {
        int64_t v = 128;
        if (d > 0) {
            int64_t num = 48 * (int64_t)n * ((int64_t)n * fm__log_lut[in[i]] - s);
            int64_t q = num >= 0 ? (num + d / 2) / d : -((-num + d / 2) / d);
            v = 128 + q;
        }
        out[i] = (uint8_t)(v < 0 ? 0 : v > 255 ? 255 : v);
    }
}
