/*
 * kernels_avx2.c - AVX2 variants (built with -mavx2 and no -mfma, so the
 * compiler cannot fuse a multiply and an add; chosen after the CPUID + XGETBV
 * probe). Same results as the scalar specification (kernels_c.c, sample.c).
 * Desktop x86 only; the low-power targets use SSE2/SSE4.1 or NEON.
 */
#include <immintrin.h>
#include <math.h>
#include <stdint.h>

#include "../kernels.h"
#include "bilinear.h"
#include "nearest.h"

static inline __m256i row8(const int8_t *p, __m128i sh)
{
    return _mm256_sll_epi32(_mm256_cvtepi8_epi32(_mm_loadl_epi64((const __m128i *)(const void *)p)), sh);
}

static inline __m256i clamp8(__m256i a, __m256i l, __m256i h)
{
    return _mm256_min_epi32(_mm256_max_epi32(a, l), h);
}

static inline __m256i load8(const int32_t *p)
{
    return _mm256_loadu_si256((const __m256i *)(const void *)p);
}

static inline void store8(int32_t *p, __m256i v)
{
    _mm256_storeu_si256((__m256i *)(void *)p, v);
}

/* The stage-wide fern sums: 8 int32 lanes, vpmovsxbd straight from 8 bytes,
 * vpmaxsd/vpminsd clamps (lanes past n_clamp get bounds that never bind).
 * Dimensions outer, accumulators in registers; four blocks of 8 dimensions
 * go through the rows together, so the four add-max-min chains overlap
 * instead of one chain's latency setting the pace. */
void fm__accumulate_rows8_avx2(int32_t *acc, const int8_t *const *rows, const uint8_t *lshift,
                               int n_rows, int dim_pad, int n_clamp, const int32_t *lo,
                               const int32_t *hi)
{
    int32_t l8[8], h8[8];
    int d = 0;
    for (; d + 32 <= dim_pad; d += 32) {
        __m256i a0 = load8(acc + d), a1 = load8(acc + d + 8);
        __m256i a2 = load8(acc + d + 16), a3 = load8(acc + d + 24);
        fm__bounds8(d, n_clamp, lo, hi, l8, h8);
        const __m256i l0 = load8(l8), h0 = load8(h8);
        fm__bounds8(d + 8, n_clamp, lo, hi, l8, h8);
        const __m256i l1 = load8(l8), h1 = load8(h8);
        fm__bounds8(d + 16, n_clamp, lo, hi, l8, h8);
        const __m256i l2 = load8(l8), h2 = load8(h8);
        fm__bounds8(d + 24, n_clamp, lo, hi, l8, h8);
        const __m256i l3 = load8(l8), h3 = load8(h8);
        for (int k = 0; k < n_rows; k++) {
            const int8_t *r = rows[k] + d;
            const __m128i sh = _mm_cvtsi32_si128(lshift[k]);
            a0 = clamp8(_mm256_add_epi32(a0, row8(r, sh)), l0, h0);
            a1 = clamp8(_mm256_add_epi32(a1, row8(r + 8, sh)), l1, h1);
            a2 = clamp8(_mm256_add_epi32(a2, row8(r + 16, sh)), l2, h2);
            a3 = clamp8(_mm256_add_epi32(a3, row8(r + 24, sh)), l3, h3);
        }
        store8(acc + d, a0);
        store8(acc + d + 8, a1);
        store8(acc + d + 16, a2);
        store8(acc + d + 24, a3);
    }
    for (; d + 8 <= dim_pad; d += 8) {
        __m256i a = load8(acc + d);
        fm__bounds8(d, n_clamp, lo, hi, l8, h8);
        const __m256i l = load8(l8), h = load8(h8);
        for (int k = 0; k < n_rows; k++)
            a = clamp8(_mm256_add_epi32(a, row8(rows[k] + d, _mm_cvtsi32_si128(lshift[k]))), l, h);
        store8(acc + d, a);
    }
}

/* Eq. 5, the blend: elements outer, 48 at a time in six registers (six add
 * chains that overlap), then the rest in one pass; the terms inner, in order, a multiply
 * then an add each (no FMA in this file): per element the operations of
 * fm__blend_c. */
void fm__blend_avx2(float *out, const float *b0, const float *deltas, int stride, const int *idx,
                    const float *coef, int n_nz, int n)
{
    int i = 0;
    for (; i + 48 <= n; i += 48) {
        __m256 a0 = _mm256_loadu_ps(b0 + i), a1 = _mm256_loadu_ps(b0 + i + 8);
        __m256 a2 = _mm256_loadu_ps(b0 + i + 16), a3 = _mm256_loadu_ps(b0 + i + 24);
        __m256 a4 = _mm256_loadu_ps(b0 + i + 32), a5 = _mm256_loadu_ps(b0 + i + 40);
        for (int k = 0; k < n_nz; k++) {
            const float *d = deltas + (size_t)idx[k] * (size_t)stride + i;
            const __m256 c = _mm256_set1_ps(coef[k]);
            a0 = _mm256_add_ps(a0, _mm256_mul_ps(c, _mm256_loadu_ps(d)));
            a1 = _mm256_add_ps(a1, _mm256_mul_ps(c, _mm256_loadu_ps(d + 8)));
            a2 = _mm256_add_ps(a2, _mm256_mul_ps(c, _mm256_loadu_ps(d + 16)));
            a3 = _mm256_add_ps(a3, _mm256_mul_ps(c, _mm256_loadu_ps(d + 24)));
            a4 = _mm256_add_ps(a4, _mm256_mul_ps(c, _mm256_loadu_ps(d + 32)));
            a5 = _mm256_add_ps(a5, _mm256_mul_ps(c, _mm256_loadu_ps(d + 40)));
        }
        _mm256_storeu_ps(out + i, a0);
        _mm256_storeu_ps(out + i + 8, a1);
        _mm256_storeu_ps(out + i + 16, a2);
        _mm256_storeu_ps(out + i + 24, a3);
        _mm256_storeu_ps(out + i + 32, a4);
        _mm256_storeu_ps(out + i + 40, a5);
    }
    /* the rest (under 48): 16 at a time in two chains, then the last 12, 8
     * or 4 in one pass over the terms (an 8-wide and a 4-wide chain side by
     * side) */
    for (; i + 16 <= n; i += 16) {
        __m256 a0 = _mm256_loadu_ps(b0 + i), a1 = _mm256_loadu_ps(b0 + i + 8);
        for (int k = 0; k < n_nz; k++) {
            const float *d = deltas + (size_t)idx[k] * (size_t)stride + i;
            const __m256 c = _mm256_set1_ps(coef[k]);
            a0 = _mm256_add_ps(a0, _mm256_mul_ps(c, _mm256_loadu_ps(d)));
            a1 = _mm256_add_ps(a1, _mm256_mul_ps(c, _mm256_loadu_ps(d + 8)));
        }
        _mm256_storeu_ps(out + i, a0);
        _mm256_storeu_ps(out + i + 8, a1);
    }
    if (i < n) {
        const int has8 = n - i >= 8, j4 = has8 ? 8 : 0, has4 = n - i - j4 == 4;
        __m256 a0 = has8 ? _mm256_loadu_ps(b0 + i) : _mm256_setzero_ps();
        __m128 a1 = has4 ? _mm_load_ps(b0 + i + j4) : _mm_setzero_ps();
        for (int k = 0; k < n_nz; k++) {
            const float *d = deltas + (size_t)idx[k] * (size_t)stride + i;
            const __m256 c = _mm256_set1_ps(coef[k]);
            if (has8)
                a0 = _mm256_add_ps(a0, _mm256_mul_ps(c, _mm256_loadu_ps(d)));
            if (has4)
                a1 = _mm_add_ps(a1, _mm_mul_ps(_mm256_castps256_ps128(c), _mm_load_ps(d + j4)));
        }
        if (has8)
            _mm256_storeu_ps(out + i, a0);
        if (has4)
            _mm_store_ps(out + i + j4, a1);
    }
}

/* fm__to_fixed of 8 floats, exactly as fm__to_fixed_inline (sample.h). */
static inline __m256i to_fixed8(__m256 v)
{
    const __m256 t = _mm256_mul_ps(v, _mm256_set1_ps(256.0f));
    const __m256 h = _mm256_add_ps(t, _mm256_set1_ps(0.5f));
    __m256i i = _mm256_cvttps_epi32(h);
    /* floor: one less where the truncation went up (negative h) */
    i = _mm256_add_epi32(i, _mm256_castps_si256(_mm256_cmp_ps(_mm256_cvtepi32_ps(i), h, _CMP_GT_OQ)));
    const __m256 absmask = _mm256_castsi256_ps(_mm256_set1_epi32(0x7fffffff));
    const __m256 big = _mm256_cmp_ps(_mm256_and_ps(t, absmask), _mm256_set1_ps(8388608.0f), _CMP_GE_OQ);
    __m256i r = _mm256_blendv_epi8(i, _mm256_cvttps_epi32(t), _mm256_castps_si256(big));
    const __m256 hi = _mm256_cmp_ps(t, _mm256_set1_ps(1073741824.0f), _CMP_GE_OQ);
    const __m256 lo = _mm256_or_ps(_mm256_cmp_ps(t, _mm256_set1_ps(-1073741824.0f), _CMP_LE_OQ),
                                   _mm256_cmp_ps(v, v, _CMP_UNORD_Q));
    r = _mm256_blendv_epi8(r, _mm256_set1_epi32(1 << 30), _mm256_castps_si256(hi));
    return _mm256_blendv_epi8(r, _mm256_set1_epi32(-(1 << 30)), _mm256_castps_si256(lo));
}

/* q = s + o of one point as a vector (x, y, z, and a fourth lane that is
 * never used): 16-byte loads of the landmark triple and of the offset
 * triple (see fm__project_fn for what may be read). */
static inline __m128 point_q(const float *lm3, const uint16_t *lm, const float *off, int p)
{
    return _mm_add_ps(_mm_loadu_ps(lm3 + 3 * lm[p]), _mm_loadu_ps(off + 3 * p));
}

/* Eq. 6 for 8 points at a time: the xyz of each point loaded as one vector,
 * the offsets added (the spec's q = s + o), a 4 x 4 transpose in each
 * 128-bit half, then the spec's float operations in its order in 8 lanes. */
void fm__project_avx2(const fm__proj *pr, const float *lm3, const uint16_t *lm, const float *off,
                      int n, int32_t *xy)
{
    const float *R = pr->R, *T = pr->T;
    const __m256 sign = _mm256_castsi256_ps(_mm256_set1_epi32((int)0x80000000u));
    int p = 0;
    /* p + 8 < n: the offset of the last point of the block is not the last
     * of the array, so its 16-byte load stays inside */
    for (; p + 8 < n; p += 8) {
        const __m256 Q0 = _mm256_set_m128(point_q(lm3, lm, off, p + 4), point_q(lm3, lm, off, p));
        const __m256 Q1 = _mm256_set_m128(point_q(lm3, lm, off, p + 5), point_q(lm3, lm, off, p + 1));
        const __m256 Q2 = _mm256_set_m128(point_q(lm3, lm, off, p + 6), point_q(lm3, lm, off, p + 2));
        const __m256 Q3 = _mm256_set_m128(point_q(lm3, lm, off, p + 7), point_q(lm3, lm, off, p + 3));
        const __m256 t0 = _mm256_unpacklo_ps(Q0, Q1), t1 = _mm256_unpacklo_ps(Q2, Q3);
        const __m256 t2 = _mm256_unpackhi_ps(Q0, Q1), t3 = _mm256_unpackhi_ps(Q2, Q3);
        const __m256 q0 = _mm256_shuffle_ps(t0, t1, _MM_SHUFFLE(1, 0, 1, 0));
        const __m256 q1 = _mm256_shuffle_ps(t0, t1, _MM_SHUFFLE(3, 2, 3, 2));
        const __m256 q2 = _mm256_shuffle_ps(t2, t3, _MM_SHUFFLE(1, 0, 1, 0));
#define FM_ROW(r0, r1, r2, tt)                                                                   \
    _mm256_add_ps(_mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(_mm256_set1_ps(r0), q0),             \
                                              _mm256_mul_ps(_mm256_set1_ps(r1), q1)),            \
                                _mm256_mul_ps(_mm256_set1_ps(r2), q2)),                          \
                  _mm256_set1_ps(tt))
        const __m256 X = FM_ROW(R[0], R[1], R[2], T[0]);
        const __m256 Y = FM_ROW(R[3], R[4], R[5], T[1]);
        const __m256 Z = FM_ROW(R[6], R[7], R[8], T[2]);
#undef FM_ROW
        const __m256 front = _mm256_cmp_ps(Z, _mm256_set1_ps(-1e-6f), _CMP_LT_OQ);
        const __m256 inv = _mm256_div_ps(_mm256_set1_ps(pr->focal), _mm256_xor_ps(Z, sign));
        const __m256 off_img = _mm256_set1_ps(-1e9f);
        __m256 u = _mm256_add_ps(_mm256_set1_ps(pr->cx), _mm256_mul_ps(X, inv));
        __m256 v = _mm256_sub_ps(_mm256_set1_ps(pr->cy), _mm256_mul_ps(Y, inv));
        u = _mm256_blendv_ps(off_img, u, front);
        v = _mm256_blendv_ps(off_img, v, front);
        const __m256i iu = to_fixed8(u), iv = to_fixed8(v);
        const __m256i lo = _mm256_unpacklo_epi32(iu, iv), hi = _mm256_unpackhi_epi32(iu, iv);
        _mm256_storeu_si256((__m256i *)(void *)(xy + 2 * p), _mm256_permute2x128_si256(lo, hi, 0x20));
        _mm256_storeu_si256((__m256i *)(void *)(xy + 2 * p + 8), _mm256_permute2x128_si256(lo, hi, 0x31));
    }
    if (p < n)
        fm__project_sse2(pr, lm3, lm + p, off + 3 * p, n - p, xy + 2 * p);
}

/* The bilinear sampler (spec: sample.c) for 1-byte pixels, 8 points at a
 * time: the clamps, the integer and fractional parts and the byte offsets in
 * 8 lanes, then two 16-bit loads per point (the two pixels of the top row,
 * the two of the bottom row) straight into vector lanes, and the spec's
 * 16-bit arithmetic. At the last column the spec has x0 = W - 1, fx = 0 and
 * reads pixel x0 twice; here x0 = W - 2 and fx = 256 (the weight of the
 * right pixel), which gives the same byte: (I(W-2) * 0 + I(W-1) * 256 + 128)
 * >> 8 = I(W-1), every sum still below 65536; likewise the last row. Other
 * images (pixel_step > 1, a side of 1, byte offsets past int32) go to the
 * SSE2 sampler. */
void fm__sample_bilinear_avx2(const fm_image *img, const int32_t *xy, int n, uint8_t *out)
{
    const int W = img->width, H = img->height;
    const ptrdiff_t stride = img->stride;
    if (!fm__pairs_ok(img)) {
        fm__sample_bilinear_sse2(img, xy, n, out);
        return;
    }
    const uint8_t *data = img->data;
    const __m256i zero = _mm256_setzero_si256();
    const __m256i xmax = _mm256_set1_epi32((W - 1) << FM_SAMPLE_FRAC_BITS);
    const __m256i ymax = _mm256_set1_epi32((H - 1) << FM_SAMPLE_FRAC_BITS);
    const __m256i x0max = _mm256_set1_epi32(W - 2), y0max = _mm256_set1_epi32(H - 2);
    const __m256i vstride = _mm256_set1_epi32((int32_t)stride);
    int32_t o[8] __attribute__((aligned(32)));
    int i = 0;
    for (; i + 8 <= n; i += 8) {
        /* x0 y0 x1 y1 ... -> x0..x7 and y0..y7 */
        const __m256i a = _mm256_shuffle_epi32(load8(xy + 2 * i), _MM_SHUFFLE(3, 1, 2, 0));
        const __m256i b = _mm256_shuffle_epi32(load8(xy + 2 * i + 8), _MM_SHUFFLE(3, 1, 2, 0));
        __m256i x = _mm256_permute4x64_epi64(_mm256_unpacklo_epi64(a, b), _MM_SHUFFLE(3, 1, 2, 0));
        __m256i y = _mm256_permute4x64_epi64(_mm256_unpackhi_epi64(a, b), _MM_SHUFFLE(3, 1, 2, 0));
        x = _mm256_min_epi32(_mm256_max_epi32(x, zero), xmax);
        y = _mm256_min_epi32(_mm256_max_epi32(y, zero), ymax);
        const __m256i x0 = _mm256_min_epi32(_mm256_srai_epi32(x, FM_SAMPLE_FRAC_BITS), x0max);
        const __m256i y0 = _mm256_min_epi32(_mm256_srai_epi32(y, FM_SAMPLE_FRAC_BITS), y0max);
        const __m256i fx = _mm256_sub_epi32(x, _mm256_slli_epi32(x0, FM_SAMPLE_FRAC_BITS));
        const __m256i fy = _mm256_sub_epi32(y, _mm256_slli_epi32(y0, FM_SAMPLE_FRAC_BITS));
        _mm256_store_si256((__m256i *)(void *)o, _mm256_add_epi32(_mm256_mullo_epi32(y0, vstride), x0));
        __m128i top, bot;
        fm__load_pairs8(data, o, stride, &top, &bot);
        const __m128i wx = _mm_packs_epi32(_mm256_castsi256_si128(fx), _mm256_extracti128_si256(fx, 1));
        const __m128i wy = _mm_packs_epi32(_mm256_castsi256_si128(fy), _mm256_extracti128_si256(fy, 1));
        fm__bilinear8_pairs(top, bot, wx, wy, out + i);
    }
    if (i < n)
        fm__sample_bilinear_c(img, xy + 2 * i, n - i, out + i);
}

/* Two rows at a time: the first 16 elements of rows r and r + 1 in the two
 * halves of the registers (their lane sums kept apart), then each row in
 * order through the check and the rest (row r + 1 sees row r's insert). */
int fm__nearest_avx2(const float *a, const float *rows, int stride, int n, int n_rows, int L,
                     int *idx, float *dist)
{
    if (n < 16)
        return fm__nearest_sse2(a, rows, stride, n, n_rows, L, idx, dist);
    const __m256 a0 = _mm256_broadcast_ps((const __m128 *)(const void *)a);
    const __m256 a1 = _mm256_broadcast_ps((const __m128 *)(const void *)(a + 4));
    const __m256 a2 = _mm256_broadcast_ps((const __m128 *)(const void *)(a + 8));
    const __m256 a3 = _mm256_broadcast_ps((const __m128 *)(const void *)(a + 12));
    int cnt = 0, r = 0;
    for (; r + 2 <= n_rows; r += 2) {
        const float *b = rows + (size_t)r * (size_t)stride, *c = b + stride;
#define FM_TWO(i) _mm256_insertf128_ps(_mm256_castps128_ps256(_mm_load_ps(b + (i))), _mm_load_ps(c + (i)), 1)
        __m256 e = _mm256_sub_ps(a0, FM_TWO(0));
        __m256 s = _mm256_mul_ps(e, e); /* = 0 + e * e: a square is never -0 */
        e = _mm256_sub_ps(a1, FM_TWO(4));
        s = _mm256_add_ps(s, _mm256_mul_ps(e, e));
        e = _mm256_sub_ps(a2, FM_TWO(8));
        s = _mm256_add_ps(s, _mm256_mul_ps(e, e));
        e = _mm256_sub_ps(a3, FM_TWO(12));
        s = _mm256_add_ps(s, _mm256_mul_ps(e, e));
#undef FM_TWO
        fm__nearest_finish(a, b, 16, n, _mm256_castps256_ps128(s), r, L, &cnt, idx, dist);
        fm__nearest_finish(a, c, 16, n, _mm256_extractf128_ps(s, 1), r + 1, L, &cnt, idx, dist);
    }
    if (r < n_rows) {
        const float *b = rows + (size_t)r * (size_t)stride;
        fm__nearest_finish(a, b, 0, n, _mm_setzero_ps(), r, L, &cnt, idx, dist);
    }
    return cnt;
}

/* Histogram normalization (spec: fm__hist_normalize_c): the counts in two
 * 16-bit histograms (n <= 65535, alternate samples, so a run of equal values
 * does not wait on its own increments), the running count and the table in 8
 * lanes: with the inclusive prefix c = less + hist[v], r = 2 c - hist[v] is
 * the spec's 2 less + hist[v], and (r M + 2^23) >> 24 the same 32-bit
 * unsigned arithmetic. */
void fm__hist_normalize_avx2(const uint8_t *in, int n, uint8_t *out)
{
    uint16_t h[2][256] __attribute__((aligned(32)));
    uint8_t lut[256]; /* bytes, not the lanes' uint32: 768 bytes less stack */
    fm__hist_count2(in, n, h);
    const uint32_t un = (uint32_t)n;
    const __m256i m = _mm256_set1_epi32((int32_t)((255u * (1u << 24) + un) / (2u * un)));
    const __m256i round = _mm256_set1_epi32(1 << 23), last = _mm256_set1_epi32(7);
    __m256i carry = _mm256_setzero_si256();
    for (int v = 0; v < 256; v += 8) {
        const __m128i c16 = _mm_add_epi16(_mm_load_si128((const __m128i *)(const void *)(h[0] + v)),
                                          _mm_load_si128((const __m128i *)(const void *)(h[1] + v)));
        const __m256i hv = _mm256_cvtepu16_epi32(c16);
        /* inclusive prefix of the 8 lanes: within each half, then the low
         * half's total onto the high half */
        __m256i c = _mm256_add_epi32(hv, _mm256_slli_si256(hv, 4));
        c = _mm256_add_epi32(c, _mm256_slli_si256(c, 8));
        c = _mm256_add_epi32(c, _mm256_permute2x128_si256(_mm256_shuffle_epi32(c, 0xff), c, 0x08));
        c = _mm256_add_epi32(c, carry);
        carry = _mm256_permutevar8x32_epi32(c, last);
        const __m256i r = _mm256_sub_epi32(_mm256_add_epi32(c, c), hv);
        const __m256i q = _mm256_srli_epi32(_mm256_add_epi32(_mm256_mullo_epi32(r, m), round), 24);
        /* every entry < 256: the packs keep them */
        const __m128i q16 = _mm_packs_epi32(_mm256_castsi256_si128(q), _mm256_extracti128_si256(q, 1));
        _mm_storel_epi64((__m128i *)(void *)(lut + v), _mm_packus_epi16(q16, q16));
    }
    for (int i = 0; i < n; i++)
        out[i] = lut[in[i]];
}

/* The clamp bounds (spec: fm__bounds_c), 8 dimensions at a time: the same
 * IEEE negation, subtraction and division, vroundps for ceilf / floorf (the
 * same integral float), then the bound of the spec by masks. */
void fm__bounds_avx2(const float *x, const float *unit, int n, int32_t *lo, int32_t *hi)
{
    const __m256 sign = _mm256_castsi256_ps(_mm256_set1_epi32((int)0x80000000u));
    const __m256 one = _mm256_set1_ps(1.0f), top = _mm256_set1_ps(1073741824.0f);
    const __m256 bottom = _mm256_set1_ps(-1073741824.0f);
    int d = 0;
    for (; d + 8 <= n; d += 8) {
        const __m256 xv = _mm256_loadu_ps(x + d), uv = _mm256_loadu_ps(unit + d);
        __m256i b[2];
        const __m256 q[2] = {_mm256_ceil_ps(_mm256_div_ps(_mm256_xor_ps(xv, sign), uv)),
                             _mm256_floor_ps(_mm256_div_ps(_mm256_sub_ps(one, xv), uv))};
        for (int j = 0; j < 2; j++) {
            __m256i i = _mm256_cvttps_epi32(q[j]);
            i = _mm256_blendv_epi8(i, _mm256_set1_epi32(1 << 30),
                                   _mm256_castps_si256(_mm256_cmp_ps(q[j], top, _CMP_GT_OQ)));
            i = _mm256_blendv_epi8(i, _mm256_set1_epi32(-(1 << 30)),
                                   _mm256_castps_si256(_mm256_cmp_ps(q[j], bottom, _CMP_LT_OQ)));
            b[j] = _mm256_andnot_si256(_mm256_castps_si256(_mm256_cmp_ps(q[j], q[j], _CMP_UNORD_Q)), i);
        }
        store8(lo + d, b[0]);
        store8(hi + d, _mm256_max_epi32(b[1], b[0]));
    }
    if (d < n)
        fm__bounds_c(x + d, unit + d, n - d, lo + d, hi + d);
}

/* Landmarks through the motion and the camera (spec: fm__lmproj_c, the
 * formulas of fm__quat_rotate, fm__rigid_apply and fm__project), 8 at a
 * time: each landmark's xyz one 16-byte load (k + 8 < n: the fourth float is
 * the next landmark's), transposed in registers, then geometry.c's float
 * operations in its order in 8 lanes. */
void fm__lmproj_avx2(const fm__rigid *r, const fm__camera *cam, const float *lm3, int n, float *xy)
{
    const __m256 w = _mm256_set1_ps(r->rot[0]), vx = _mm256_set1_ps(r->rot[1]);
    const __m256 vy = _mm256_set1_ps(r->rot[2]), vz = _mm256_set1_ps(r->rot[3]);
    const __m256 two = _mm256_set1_ps(2.0f), sign = _mm256_castsi256_ps(_mm256_set1_epi32((int)0x80000000u));
    const __m256 nan = _mm256_set1_ps(NAN);
    int k = 0;
    for (; k + 8 < n; k += 8) {
#define FM_LM(j) _mm_loadu_ps(lm3 + 3 * (k + (j)))
        const __m256 Q0 = _mm256_set_m128(FM_LM(4), FM_LM(0)), Q1 = _mm256_set_m128(FM_LM(5), FM_LM(1));
        const __m256 Q2 = _mm256_set_m128(FM_LM(6), FM_LM(2)), Q3 = _mm256_set_m128(FM_LM(7), FM_LM(3));
#undef FM_LM
        const __m256 t0 = _mm256_unpacklo_ps(Q0, Q1), t1 = _mm256_unpacklo_ps(Q2, Q3);
        const __m256 t2 = _mm256_unpackhi_ps(Q0, Q1), t3 = _mm256_unpackhi_ps(Q2, Q3);
        const __m256 px = _mm256_shuffle_ps(t0, t1, _MM_SHUFFLE(1, 0, 1, 0));
        const __m256 py = _mm256_shuffle_ps(t0, t1, _MM_SHUFFLE(3, 2, 3, 2));
        const __m256 pz = _mm256_shuffle_ps(t2, t3, _MM_SHUFFLE(1, 0, 1, 0));
#define FM_CROSS(a, b, c, d) _mm256_sub_ps(_mm256_mul_ps(a, b), _mm256_mul_ps(c, d))
        const __m256 cx = FM_CROSS(vy, pz, vz, py), cy = FM_CROSS(vz, px, vx, pz);
        const __m256 cz = FM_CROSS(vx, py, vy, px);
        const __m256 ccx = FM_CROSS(vy, cz, vz, cy), ccy = FM_CROSS(vz, cx, vx, cz);
        const __m256 ccz = FM_CROSS(vx, cy, vy, cx);
#undef FM_CROSS
#define FM_ROT(p, c, cc, t)                                                                       \
    _mm256_add_ps(_mm256_add_ps(p, _mm256_mul_ps(two, _mm256_add_ps(_mm256_mul_ps(w, c), cc))),  \
                  _mm256_set1_ps(t))
        const __m256 X = FM_ROT(px, cx, ccx, r->trans[0]), Y = FM_ROT(py, cy, ccy, r->trans[1]);
        const __m256 Z = FM_ROT(pz, cz, ccz, r->trans[2]);
#undef FM_ROT
        const __m256 front = _mm256_cmp_ps(Z, _mm256_set1_ps(-1e-6f), _CMP_LT_OQ);
        const __m256 s = _mm256_div_ps(_mm256_set1_ps(cam->focal), _mm256_xor_ps(Z, sign));
        const __m256 u = _mm256_blendv_ps(nan, _mm256_add_ps(_mm256_set1_ps(cam->cx), _mm256_mul_ps(s, X)), front);
        const __m256 v = _mm256_blendv_ps(nan, _mm256_sub_ps(_mm256_set1_ps(cam->cy), _mm256_mul_ps(s, Y)), front);
        const __m256 lo = _mm256_unpacklo_ps(u, v), hi = _mm256_unpackhi_ps(u, v);
        _mm256_storeu_ps(xy + 2 * k, _mm256_permute2f128_ps(lo, hi, 0x20));
        _mm256_storeu_ps(xy + 2 * k + 8, _mm256_permute2f128_ps(lo, hi, 0x31));
    }
    if (k < n)
        fm__lmproj_c(r, cam, lm3 + 3 * k, n - k, xy + 2 * k);
}
