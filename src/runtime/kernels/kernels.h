/*
 * kernels.h - the pixel and fern hot-path kernels and their dispatch table.
 * The scalar kernels (_c) are the specification (sample.c, kernels_c.c);
 * SIMD variants (x86/ *_sse2.c, arm/ *_neon.c) must give identical bytes.
 * A table is filled once per tracker (defaults, then overrides after a CPU
 * probe); there is no global state. Internal to libfm.
 */
#ifndef FM_KERNELS_H
#define FM_KERNELS_H

#include <stddef.h>
#include <stdint.h>

#include "../geometry.h"
#include "../sample.h"
#include "fm.h"

/* acc[d] += row[d] for d < dim_pad (a multiple of 8; row 16-byte aligned),
 * then acc[d] = min(max(acc[d], lo[d]), hi[d]) for d < n_clamp (the
 * expression coefficients, clamped at every fern update). */
typedef void (*fm__accumulate_fn)(int32_t *acc, const int16_t *row, int dim_pad, int n_clamp,
                                  const int32_t *lo, const int32_t *hi);
/* A whole stage of 8-bit rows: for k = 0 .. n_rows-1 in order,
 *   acc[d] += rows[k][d] << lshift[k] for d < dim_pad, then the clamp of
 *   d < n_clamp to [lo[d], hi[d]] (the update of fern k); lshift[k] <= 7
 *   (the model's, fm__stage).
 * Every dimension is independent, so the variants may run dimensions in the
 * outer loop (keeping acc in registers); the result is the same. Rows need
 * no alignment; the SSSE3 variant reads the 2 bytes before each row
 * (kernels_ssse3.c), which must be readable: in the tracker a row follows
 * another row or, a stage's first, the stage's thresholds in the model's
 * arena (each array 16-byte aligned after a non-empty one). */
typedef void (*fm__accumulate_rows8_fn)(int32_t *acc, const int8_t *const *rows,
                                        const uint8_t *lshift, int n_rows, int dim_pad,
                                        int n_clamp, const int32_t *lo, const int32_t *hi);
typedef void (*fm__sample_fn)(const fm_image *img, const int32_t *xy, int n, uint8_t *out);
typedef void (*fm__hist_fn)(const uint8_t *in, int n, uint8_t *out);
/* Eq. 5, the blend: out[i] = b0[i], then for k = 0 .. n_nz-1 in order
 * out[i] += coef[k] * deltas[idx[k] * stride + i], for i < n (n and stride
 * multiples of 4, arrays 16-byte aligned): a multiply then an add per term,
 * never fused, so every variant gives the same floats as fm__blend_points
 * (which skips zero coefficients the same way). */
typedef void (*fm__blend_fn)(float *out, const float *b0, const float *deltas, int stride,
                             const int *idx, const float *coef, int n_nz, int n);
/* Squared distance of a and b (n a multiple of 4, 16-byte aligned) summed in
 * four lanes: lane j sums elements j, j + 4, ...; the result is
 * (lane0 + lane1) + (lane2 + lane3). The order is part of the spec. */
typedef float (*fm__sqdist_fn)(const float *a, const float *b, int n);
/* The L nearest rows to a: for i = 0 .. n_rows-1 in order, with
 * d = fm__sqdist_c(a, rows + i * stride, n) (n a multiple of 4, a and the
 * rows 16-byte aligned), fm__nearest_insert(d, i, ...) into the sorted list
 * idx, dist (at most L entries); returns the entry count. A row may be left
 * after a part of it when the list is full and the part's distance (the
 * same lanes, combined the same way) is not below dist[L - 1]: the lane sums
 * only grow (adding e * e >= 0 never lowers a float), so the whole distance
 * would not be below it either and insert would skip it. */
/* The integer clamp bounds of the expression sums (docs/runtime.md, Algorithm
 * 2): for d < n,
 *   lo[d] = bound(ceilf(-x[d] / unit[d])), hi[d] = bound(floorf((1 - x[d]) / unit[d])),
 *   hi[d] = lo[d] when hi[d] < lo[d],
 * with bound(v) = 0 for NaN, 2^30 above 2^30, -2^30 below -2^30, else (int32_t)v. */
typedef void (*fm__bounds_fn)(const float *x, const float *unit, int n, int32_t *lo, int32_t *hi);
typedef int (*fm__nearest_fn)(const float *a, const float *rows, int stride, int n, int n_rows,
                              int L, int *idx, float *dist);

/* The bin index of each of n ferns (Algorithm 2, the fern evaluation):
 * for k < n, with t = k depth + f,
 *   bin[k] = sum over f < depth of (v[pairs[2 t]] - v[pairs[2 t + 1]] > th[t]) << f
 * (depth 1 .. 8, FM_MAX_FERN_DEPTH). The SIMD variants read each sample
 * with the byte after it (16-bit loads): v must have one readable byte past
 * its largest index (the tracker's sample arrays do). */
typedef void (*fm__fern_bins_fn)(const uint8_t *v, const uint16_t *pairs, const int16_t *th, int n,
                                 int depth, uint16_t *bin);

/* Eq. 6 for n points: p = R (lm3[3 lm[i]] + off[3 i]) + T, in that order of
 * float operations (X = R0 q0 + R1 q1 + R2 q2 + T0, left to right), then
 * u = cx + X * (f / -Z), v = cy - Y * (f / -Z) when Z < -1e-6, else
 * u = v = -1e9, and xy = fm__to_fixed(u), fm__to_fixed(v). The trainer's
 * fmt_appearance computes the same floats. The SIMD variants may read the
 * float after each landmark triple they use (lm3[3 lm[i] + 3]: the
 * tracker's landmark arrays are padded) and never read past off[3 n - 1]. */
typedef struct fm__proj {
    float R[9], T[3];
    float focal, cx, cy;
} fm__proj;
typedef void (*fm__project_fn)(const fm__proj *pr, const float *lm3, const uint16_t *lm,
                               const float *off, int n, int32_t *xy);

/* Landmarks through a rigid motion and the camera: for k < n, fm__rigid_apply
 * of lm3[3k..3k+2], then fm__project: xy[2k], xy[2k+1] = uv, or NaN, NaN when
 * behind the camera (the float operations of geometry.c, in its order). */
typedef void (*fm__lmproj_fn)(const fm__rigid *r, const fm__camera *cam, const float *lm3, int n,
                              float *xy);

typedef struct fm__kernels {
    fm__sample_fn sample;
    fm__hist_fn hist;
    fm__accumulate_fn accumulate;
    fm__accumulate_rows8_fn accumulate_rows8;
    fm__blend_fn blend;
    fm__sqdist_fn sqdist;
    fm__project_fn project;
    fm__nearest_fn nearest;
    fm__bounds_fn bounds;
    fm__lmproj_fn lmproj;
    fm__fern_bins_fn fern_bins;
    const char *project_name, *nearest_name, *bounds_name, *lmproj_name, *bins_name;
    const char *sample_name, *hist_name, *accumulate_name, *rows8_name, *blend_name, *sqdist_name;
} fm__kernels;

/* Fill k: scalar defaults, then the best variants this CPU runs unless
 * force_scalar (or a build with FM_NO_SIMD). */
void fm__kernels_init(fm__kernels *k, int force_scalar);
/* The kernel levels: 0 scalar, 1 the baseline SIMD of the target (SSE2,
 * NEON), on x86 2 SSSE3, 3 SSE4.1, 4 AVX2. max_level is the best this CPU and
 * build run; init_level fills k with the scalar defaults, then the variants
 * of a level (capped at max_level; level <= 0: scalar). */
int fm__kernels_max_level(void);
void fm__kernels_init_level(fm__kernels *k, int level);
/* The internal level of a public fm_kernels value (FM_KERNELS_BEST: max
 * level), or -1 for another architecture's level; and back (the public
 * level of an internal one, on this target). */
int fm__kernels_level_of(int level);
int fm__kernels_public_level(int internal);
/* 1 when this build contains SIMD kernels for its target (not FM_NO_SIMD). */
int fm__kernels_simd_built(void);

void fm__accumulate_c(int32_t *acc, const int16_t *row, int dim_pad, int n_clamp,
                      const int32_t *lo, const int32_t *hi);
void fm__accumulate_rows8_c(int32_t *acc, const int8_t *const *rows, const uint8_t *lshift,
                            int n_rows, int dim_pad, int n_clamp, const int32_t *lo,
                            const int32_t *hi);
void fm__blend_c(float *out, const float *b0, const float *deltas, int stride, const int *idx,
                 const float *coef, int n_nz, int n);
void fm__project_c(const fm__proj *pr, const float *lm3, const uint16_t *lm, const float *off,
                   int n, int32_t *xy);
void fm__project_sse2(const fm__proj *pr, const float *lm3, const uint16_t *lm, const float *off,
                      int n, int32_t *xy);
void fm__project_avx2(const fm__proj *pr, const float *lm3, const uint16_t *lm, const float *off,
                      int n, int32_t *xy);
void fm__project_neon(const fm__proj *pr, const float *lm3, const uint16_t *lm, const float *off,
                      int n, int32_t *xy);
float fm__sqdist_c(const float *a, const float *b, int n);
int fm__nearest_c(const float *a, const float *rows, int stride, int n, int n_rows, int L, int *idx,
                  float *dist);
void fm__bounds_c(const float *x, const float *unit, int n, int32_t *lo, int32_t *hi);
void fm__lmproj_c(const fm__rigid *r, const fm__camera *cam, const float *lm3, int n, float *xy);
void fm__fern_bins_c(const uint8_t *v, const uint16_t *pairs, const int16_t *th, int n, int depth,
                     uint16_t *bin);
void fm__fern_bins_sse2(const uint8_t *v, const uint16_t *pairs, const int16_t *th, int n, int depth,
                        uint16_t *bin);
void fm__fern_bins_neon(const uint8_t *v, const uint16_t *pairs, const int16_t *th, int n, int depth,
                        uint16_t *bin);
void fm__lmproj_avx2(const fm__rigid *r, const fm__camera *cam, const float *lm3, int n, float *xy);
void fm__bounds_avx2(const float *x, const float *unit, int n, int32_t *lo, int32_t *hi);
void fm__bounds_sse2(const float *x, const float *unit, int n, int32_t *lo, int32_t *hi);
void fm__lmproj_sse2(const fm__rigid *r, const fm__camera *cam, const float *lm3, int n, float *xy);
void fm__hist_normalize_sse2(const uint8_t *in, int n, uint8_t *out);

/* Before a loop with a small constant trip count whose iterations must
 * become separate registers (the SIMD variants' accumulator arrays): GCC -O2
 * unrolls it completely only when told. */
#if defined(__GNUC__) && !defined(__clang__)
#define FM__UNROLL2 _Pragma("GCC unroll 2")
#define FM__UNROLL8 _Pragma("GCC unroll 8")
#define FM__UNROLL16 _Pragma("GCC unroll 16")
#else
#define FM__UNROLL2
#define FM__UNROLL8
#define FM__UNROLL16
#endif

/* The chunk loop of the SIMD fern_bins variants: eight ferns at a time,
 * whose 8 depth tests are depth groups of 8 in the flat order of pairs and
 * th; tests8(v, p, t) gives the bits of the 8 tests at p, t (bit j: test
 * j). Bit i of a chunk's mask is then test i, feature i % depth of fern
 * i / depth, so each bin is depth bits of it. The last n % 8 ferns go to
 * the spec. Inlined with its tests8 (a constant of each caller). */
#if defined(__GNUC__)
__attribute__((always_inline))
#endif
static inline void fm__fern_bins_chunks(const uint8_t *v, const uint16_t *pairs, const int16_t *th,
                                        int n, int depth, uint16_t *bin,
                                        unsigned (*tests8)(const uint8_t *, const uint16_t *,
                                                           const int16_t *))
{
    const uint64_t mask = ((uint64_t)1 << depth) - 1;
    int k = 0;
    for (; k + 8 <= n; k += 8) {
        const uint16_t *p = pairs + (size_t)k * (size_t)depth * 2;
        const int16_t *t = th + (size_t)k * (size_t)depth;
        uint64_t bits = 0;
        for (int j = 0; j < depth; j++)
            bits |= (uint64_t)tests8(v, p + 16 * j, t + 8 * j) << (8 * j);
        for (int i = 0; i < 8; i++)
            bin[k + i] = (uint16_t)((bits >> (depth * i)) & mask);
    }
    if (k < n)
        fm__fern_bins_c(v, pairs + (size_t)k * (size_t)depth * 2, th + (size_t)k * (size_t)depth,
                        n - k, depth, bin + k);
}

/* Insertion of distance d of row i into the sorted list idx, dist of *cnt
 * entries (at most L): nothing when the list is full and !(d < dist[L - 1]);
 * else d goes after the entries <= d, the last one dropping out when full. */
static inline void fm__nearest_insert(float d, int i, int L, int *cnt, int *idx, float *dist)
{
    if (*cnt == L && !(d < dist[L - 1]))
        return;
    int j = *cnt < L ? (*cnt)++ : L - 1;
    while (j > 0 && dist[j - 1] > d) {
        dist[j] = dist[j - 1];
        idx[j] = idx[j - 1];
        j--;
    }
    dist[j] = d;
    idx[j] = i;
}

/* The gather of the SIMD samplers (the part SIMD cannot do): the four
 * neighbours and the fractions of 8 points, exactly as the scalar spec
 * computes them (sample.c). */
static inline void fm__gather8(const fm_image *img, const int32_t *xy, uint16_t a[8], uint16_t b[8],
                               uint16_t c[8], uint16_t d[8], uint16_t wx[8], uint16_t wy[8])
{
    const int32_t xmax = (int32_t)(img->width - 1) << FM_SAMPLE_FRAC_BITS;
    const int32_t ymax = (int32_t)(img->height - 1) << FM_SAMPLE_FRAC_BITS;
    const ptrdiff_t step = img->pixel_step, stride = img->stride;
    for (int j = 0; j < 8; j++) {
        int32_t x = xy[2 * j], y = xy[2 * j + 1];
        x = x < 0 ? 0 : (x > xmax ? xmax : x);
        y = y < 0 ? 0 : (y > ymax ? ymax : y);
        int32_t x0 = x >> FM_SAMPLE_FRAC_BITS, y0 = y >> FM_SAMPLE_FRAC_BITS;
        ptrdiff_t dx = x0 < img->width - 1 ? step : 0;
        ptrdiff_t dy = y0 < img->height - 1 ? stride : 0;
        const uint8_t *p = img->data + (ptrdiff_t)y0 * stride + (ptrdiff_t)x0 * step;
        a[j] = p[0];
        b[j] = p[dx];
        c[j] = p[dy];
        d[j] = p[dy + dx];
        wx[j] = (uint16_t)(x & 255);
        wy[j] = (uint16_t)(y & 255);
    }
}

/* The scalar ends of the SIMD accumulators: the elements past the last full
 * block of 8 (tail, from d0), and the clamp of the block straddling n_clamp. */
static inline void fm__accumulate_tail(int32_t *acc, const int8_t *row8, const int16_t *row16,
                                       int lshift, int d0, int dim_pad, int n_clamp,
                                       const int32_t *lo, const int32_t *hi)
{
    for (int d = d0; d < dim_pad; d++)
        acc[d] += row8 ? (int32_t)row8[d] * (1 << lshift) : (int32_t)row16[d];
    for (int e = n_clamp & ~7; e < n_clamp; e++) {
        int32_t v = acc[e];
        v = v < lo[e] ? lo[e] : v;
        acc[e] = v > hi[e] ? hi[e] : v;
    }
}

/* The bounds of dimensions d .. d+7 for a rows8 variant: lo/hi below
 * n_clamp, bounds that never bind at and past it. */
static inline void fm__bounds8(int d, int n_clamp, const int32_t *lo, const int32_t *hi,
                               int32_t l8[8], int32_t h8[8])
{
    for (int j = 0; j < 8; j++) {
        l8[j] = d + j < n_clamp ? lo[d + j] : INT32_MIN;
        h8[j] = d + j < n_clamp ? hi[d + j] : INT32_MAX;
    }
}

/* The two 16-bit histograms of the SIMD hist variants: h[0] counts in[0],
 * in[2], ..., h[1] in[1], in[3], ... (alternate samples, so a run of equal
 * values does not wait on its own increments; each count <= n <= 65535, and
 * so is h[0][v] + h[1][v]). */
static inline void fm__hist_count2(const uint8_t *in, int n, uint16_t h[2][256])
{
    for (int v = 0; v < 256; v++)
        h[0][v] = h[1][v] = 0;
    int i = 0;
    for (; i + 2 <= n; i += 2) {
        h[0][in[i]]++;
        h[1][in[i + 1]]++;
    }
    if (i < n)
        h[0][in[i]]++;
}

/* SIMD variants; declared always, defined only where built. */
void fm__sample_bilinear_sse2(const fm_image *img, const int32_t *xy, int n, uint8_t *out);
void fm__hist_normalize_avx2(const uint8_t *in, int n, uint8_t *out);
void fm__sample_bilinear_avx2(const fm_image *img, const int32_t *xy, int n, uint8_t *out);
void fm__accumulate_sse2(int32_t *acc, const int16_t *row, int dim_pad, int n_clamp,
                         const int32_t *lo, const int32_t *hi);
void fm__accumulate_rows8_sse2(int32_t *acc, const int8_t *const *rows, const uint8_t *lshift,
                               int n_rows, int dim_pad, int n_clamp, const int32_t *lo,
                               const int32_t *hi);
/* The shifted-bound variants of rows8_offset.h (SSE2, SSSE3); inputs they
 * cannot shift exactly go to fm__accumulate_rows8_sse2. */
void fm__accumulate_rows8_shift_sse2(int32_t *acc, const int8_t *const *rows, const uint8_t *lshift,
                                     int n_rows, int dim_pad, int n_clamp, const int32_t *lo,
                                     const int32_t *hi);
void fm__accumulate_rows8_ssse3(int32_t *acc, const int8_t *const *rows, const uint8_t *lshift,
                                int n_rows, int dim_pad, int n_clamp, const int32_t *lo,
                                const int32_t *hi);
void fm__accumulate_rows8_sse41(int32_t *acc, const int8_t *const *rows, const uint8_t *lshift,
                                int n_rows, int dim_pad, int n_clamp, const int32_t *lo,
                                const int32_t *hi);
void fm__accumulate_rows8_avx2(int32_t *acc, const int8_t *const *rows, const uint8_t *lshift,
                               int n_rows, int dim_pad, int n_clamp, const int32_t *lo,
                               const int32_t *hi);
void fm__accumulate_rows8_neon(int32_t *acc, const int8_t *const *rows, const uint8_t *lshift,
                               int n_rows, int dim_pad, int n_clamp, const int32_t *lo,
                               const int32_t *hi);
void fm__blend_sse2(float *out, const float *b0, const float *deltas, int stride, const int *idx,
                    const float *coef, int n_nz, int n);
float fm__sqdist_sse2(const float *a, const float *b, int n);
void fm__blend_avx2(float *out, const float *b0, const float *deltas, int stride, const int *idx,
                    const float *coef, int n_nz, int n);
int fm__nearest_avx2(const float *a, const float *rows, int stride, int n, int n_rows, int L,
                     int *idx, float *dist);
int fm__nearest_sse2(const float *a, const float *rows, int stride, int n, int n_rows, int L,
                     int *idx, float *dist);
void fm__blend_neon(float *out, const float *b0, const float *deltas, int stride, const int *idx,
                    const float *coef, int n_nz, int n);
float fm__sqdist_neon(const float *a, const float *b, int n);
void fm__sample_bilinear_neon(const fm_image *img, const int32_t *xy, int n, uint8_t *out);
void fm__accumulate_neon(int32_t *acc, const int16_t *row, int dim_pad, int n_clamp,
                         const int32_t *lo, const int32_t *hi);
int fm__nearest_neon(const float *a, const float *rows, int stride, int n, int n_rows, int L,
                     int *idx, float *dist);
void fm__hist_normalize_neon(const uint8_t *in, int n, uint8_t *out);
void fm__bounds_neon(const float *x, const float *unit, int n, int32_t *lo, int32_t *hi);
void fm__lmproj_neon(const fm__rigid *r, const fm__camera *cam, const float *lm3, int n, float *xy);

#endif /* FM_KERNELS_H */
