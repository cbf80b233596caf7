/*
 * sample.h - appearance sampling (paper Eq. 6) and histogram normalization
 * (§3): the pixel hot path, shared bit for bit by the runtime and the trainer
 * (the trainer calls these very functions, so training features and run-time
 * features are identical).
 *
 * Internal to libfm. The scalar functions (_c) are the specification; SIMD
 * variants chosen by the dispatcher must give identical bytes.
 */
#ifndef FM_SAMPLE_H
#define FM_SAMPLE_H

#include <stdint.h>

#include "fm.h"

/* Sample coordinates are fixed point with FM_SAMPLE_FRAC_BITS fractional bits. */
#define FM_SAMPLE_FRAC_BITS 8

/* The fixed-point coordinate of a float pixel coordinate: round to nearest,
 * saturated to +-(1 << 30). NaN maps to the most negative value (off-image). */
int32_t fm__to_fixed(float v);

/* The same, inline for the tracker's projection loop (identical results). */
static inline int32_t fm__to_fixed_inline(float v)
{
    if (v != v)
        return -(1 << 30);
    /* floor(v * 256 + 0.5), round half up. v * 256 is exact in float; adding
     * 0.5 is exact while |t| < 2^23, and beyond that t is already an integer. */
    float t = v * (float)(1 << FM_SAMPLE_FRAC_BITS);
    if (t >= 1073741824.0f)
        return 1 << 30;
    if (t <= -1073741824.0f)
        return -(1 << 30);
    if (t >= 8388608.0f || t <= -8388608.0f)
        return (int32_t)t;
    float h = t + 0.5f;
    int32_t i = (int32_t)h; /* toward zero */
    return (float)i > h ? i - 1 : i;
}

/* Bilinear samples of the luma plane at n points (xy: 2n fixed-point
 * coordinates, x then y); points outside the image are clamped to the border
 * pixel. out: n bytes. Requires fm_image_check(img) == FM_OK. */
void fm__sample_bilinear_c(const fm_image *img, const int32_t *xy, int n, uint8_t *out);

/* Histogram normalization of n samples (n >= 1): each value is replaced by
 * its mid-rank CDF scaled to 0..255, so any strictly increasing change of the
 * image intensities (gain, offset, gamma) gives the same output.
 * Requires 1 <= n <= 65535; in and out may not alias. The exact integer
 * formula is documented in sample.c. */
void fm__hist_normalize_c(const uint8_t *in, int n, uint8_t *out);

/* The appearance modes of model.bin's hist_norm byte: what the fern features
 * compare. RAW: the bilinear samples; RANK: fm__hist_normalize_c over the
 * stage's samples (paper §3); LOG: fm__log_normalize_c, each sample on its
 * own; LOGZ: fm__log_standardize_c over the stage's samples. */
enum { FM_APPEARANCE_RAW = 0, FM_APPEARANCE_RANK = 1, FM_APPEARANCE_LOG = 2, FM_APPEARANCE_LOGZ = 3 };

/* Log-intensity features: each of the n samples (n >= 0) replaced by a fixed
 * 256-entry table of its logarithm scaled to 0..255 (the formula in
 * sample.c), so the difference of two outputs is a scaled log ratio and does
 * not change with a gain common to both pixels. in and out may alias. Scalar
 * only: a table lookup per sample is a few hundred nanoseconds a frame. */
void fm__log_normalize_c(const uint8_t *in, int n, uint8_t *out);

/* The log samples of fm__log_normalize_c standardized over the n samples
 * (1 <= n <= 65535): their mean to 128 and their mean absolute deviation to
 * 48 levels, clamped to 0..255 (the exact integer formula in sample.c). A
 * global gain and (nearly) a gamma then change nothing; a pair difference is
 * still a scaled log ratio. in and out may not alias. */
void fm__log_standardize_c(const uint8_t *in, int n, uint8_t *out);

#endif /* FM_SAMPLE_H */
