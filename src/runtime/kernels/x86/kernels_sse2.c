/*
 * kernels_sse2.c - SSE2 variants (built with -msse2, called only after the
 * dispatcher's CPU probe). Byte-identical to the scalar specification.
 *
 * Sampling: the neighbours of each point are a gather (scalar loads: for
 * 1-byte pixels one 16-bit load per row, straight into a vector lane);
 * SSE2 does the separable bilinear arithmetic of 8 points at once in 16-bit
 * lanes (every intermediate of the spec fits in 16 bits). SSSE3's pmaddubsw
 * does not pay here: the weights 256 - fx reach 256, outside its signed
 * 8-bit operand, and 7-bit weights would change the specification.
 */
#include <emmintrin.h>
#include <stdint.h>
#include <string.h>

#include "../kernels.h"
#include "bilinear.h"
#include "nearest.h"

/* clamp of 4 int32 to [0, max] (0 <= max < 2^24: fm_image_check allows
 * sides up to 32767, so max < 2^23) through floats: minps and
 * maxps are single operations where SSE2 has no 32-bit integer min / max.
 * Exact: inside [0, max] every int32 is a float; outside, the conversion
 * is monotonic (any rounding mode), so it stays outside and the clamp
 * gives 0 or max, both floats. */
static inline __m128i clamp_to_float(__m128i v, __m128 max)
{
    const __m128 f = _mm_min_ps(_mm_max_ps(_mm_cvtepi32_ps(v), _mm_setzero_ps()), max);
    return _mm_cvttps_epi32(f);
}

/* 4 int32 lanes a * b (both >= 0, the product below 2^31): SSE2's pmuludq
 * on the even lanes, and again on the odd ones shifted down. */
static inline __m128i mul_lo4(__m128i a, __m128i b)
{
    const __m128i even = _mm_mul_epu32(a, b);
    const __m128i odd = _mm_mul_epu32(_mm_srli_epi64(a, 32), _mm_srli_epi64(b, 32));
    return _mm_unpacklo_epi32(_mm_shuffle_epi32(even, _MM_SHUFFLE(0, 0, 2, 0)),
                              _mm_shuffle_epi32(odd, _MM_SHUFFLE(0, 0, 2, 0)));
}

/* 1-byte pixels: the pair loads and the last column / row rule of the
 * AVX2 sampler (kernels_avx2.c): x0 = min(x >> 8, W - 2), the fraction
 * x - (x0 << 8) (256 at the last column), likewise y; the clamps, the
 * integer parts and the byte offsets y0 stride + x0 of 4 points per
 * register (fm__pairs_ok: the offsets fit int32, the sides are >= 2).
 * narrow (a constant of each call): stride < 2^15, so y0 stride is one
 * pmaddwd (y0 < 2^15 and stride in the low 16 bits of their lanes, zeros
 * above: the products of the high halves are 0), not mul_lo4's six. */
static inline __attribute__((always_inline)) void sample_pairs(const fm_image *img,
                                                               const int32_t *xy, int n,
                                                               uint8_t *out, const int narrow)
{
    const uint8_t *data = img->data;
    const ptrdiff_t stride = img->stride;
    const __m128 xmax = _mm_set1_ps((float)((img->width - 1) << FM_SAMPLE_FRAC_BITS));
    const __m128 ymax = _mm_set1_ps((float)((img->height - 1) << FM_SAMPLE_FRAC_BITS));
    const __m128i x0max = _mm_set1_epi32(img->width - 2), y0max = _mm_set1_epi32(img->height - 2);
    const __m128i vstride = _mm_set1_epi32((int32_t)stride);
    int32_t o[8] __attribute__((aligned(16)));
    int i = 0;
    for (; i + 8 <= n; i += 8) {
        __m128i fx[2], fy[2];
        for (int h = 0; h < 2; h++) {
            /* x0 y0 x1 y1 x2 y2 x3 y3 -> x0..x3 and y0..y3 */
            const __m128 a = _mm_castsi128_ps(_mm_loadu_si128((const __m128i *)(const void *)(xy + 2 * i + 8 * h)));
            const __m128 b = _mm_castsi128_ps(_mm_loadu_si128((const __m128i *)(const void *)(xy + 2 * i + 8 * h + 4)));
            const __m128i xv = clamp_to_float(_mm_castps_si128(_mm_shuffle_ps(a, b, _MM_SHUFFLE(2, 0, 2, 0))), xmax);
            const __m128i yv = clamp_to_float(_mm_castps_si128(_mm_shuffle_ps(a, b, _MM_SHUFFLE(3, 1, 3, 1))), ymax);
            __m128i x0 = _mm_srai_epi32(xv, FM_SAMPLE_FRAC_BITS), y0 = _mm_srai_epi32(yv, FM_SAMPLE_FRAC_BITS);
            /* min(x0, W - 2): x0 <= W - 1, one less where it is above (the mask is -1) */
            x0 = _mm_add_epi32(x0, _mm_cmpgt_epi32(x0, x0max));
            y0 = _mm_add_epi32(y0, _mm_cmpgt_epi32(y0, y0max));
            fx[h] = _mm_sub_epi32(xv, _mm_slli_epi32(x0, FM_SAMPLE_FRAC_BITS));
            fy[h] = _mm_sub_epi32(yv, _mm_slli_epi32(y0, FM_SAMPLE_FRAC_BITS));
            const __m128i row = narrow ? _mm_madd_epi16(y0, vstride) : mul_lo4(y0, vstride);
            _mm_store_si128((__m128i *)(void *)(o + 4 * h), _mm_add_epi32(row, x0));
        }
        __m128i top, bot;
        fm__load_pairs8(data, o, stride, &top, &bot);
        /* the fractions are 0 .. 256: packs keeps them */
        fm__bilinear8_pairs(top, bot, _mm_packs_epi32(fx[0], fx[1]), _mm_packs_epi32(fy[0], fy[1]), out + i);
    }
    if (i < n)
        fm__sample_bilinear_c(img, xy + 2 * i, n - i, out + i);
}

void fm__sample_bilinear_sse2(const fm_image *img, const int32_t *xy, int n, uint8_t *out)
{
    if (fm__pairs_ok(img)) {
        if (img->stride < 32768)
            sample_pairs(img, xy, n, out, 1);
        else
            sample_pairs(img, xy, n, out, 0);
        return;
    }
    /* any pixel step: the gather of kernels.h, the pixels paired as the
     * 16-bit loads of sample_pairs give them */
    int i = 0;
    for (; i + 8 <= n; i += 8) {
        uint16_t a[8], b[8], c[8], d[8], wx[8], wy[8];
        fm__gather8(img, xy + 2 * i, a, b, c, d, wx, wy);
#define FM_LOAD(v) _mm_loadu_si128((const __m128i *)(const void *)(v))
        const __m128i top = _mm_or_si128(FM_LOAD(a), _mm_slli_epi16(FM_LOAD(b), 8));
        const __m128i bot = _mm_or_si128(FM_LOAD(c), _mm_slli_epi16(FM_LOAD(d), 8));
        fm__bilinear8_pairs(top, bot, FM_LOAD(wx), FM_LOAD(wy), out + i);
#undef FM_LOAD
    }
    if (i < n)
        fm__sample_bilinear_c(img, xy + 2 * i, n - i, out + i);
}

static __m128i clamp_epi32(__m128i v, __m128i lo, __m128i hi)
{
    __m128i m = _mm_cmplt_epi32(v, lo);
    v = _mm_or_si128(_mm_and_si128(m, lo), _mm_andnot_si128(m, v));
    m = _mm_cmpgt_epi32(v, hi);
    return _mm_or_si128(_mm_and_si128(m, hi), _mm_andnot_si128(m, v));
}

/* acc[d .. d+7] += (rl, rh), clamped when the block is below n_clamp. */
static inline void add_block(int32_t *acc, int d, __m128i rl, __m128i rh, int n_clamp, const int32_t *lo,
                      const int32_t *hi)
{
    __m128i a0 = _mm_add_epi32(_mm_loadu_si128((const __m128i *)(const void *)(acc + d)), rl);
    __m128i a1 = _mm_add_epi32(_mm_loadu_si128((const __m128i *)(const void *)(acc + d + 4)), rh);
    if (d + 8 <= n_clamp) {
        a0 = clamp_epi32(a0, _mm_loadu_si128((const __m128i *)(const void *)(lo + d)),
                         _mm_loadu_si128((const __m128i *)(const void *)(hi + d)));
        a1 = clamp_epi32(a1, _mm_loadu_si128((const __m128i *)(const void *)(lo + d + 4)),
                         _mm_loadu_si128((const __m128i *)(const void *)(hi + d + 4)));
    }
    _mm_storeu_si128((__m128i *)(void *)(acc + d), a0);
    _mm_storeu_si128((__m128i *)(void *)(acc + d + 4), a1);
}

/* 8 int16 -> two 4 x int32, sign-extended */
#define FM_WIDEN_LO(r) _mm_srai_epi32(_mm_unpacklo_epi16(r, r), 16)
#define FM_WIDEN_HI(r) _mm_srai_epi32(_mm_unpackhi_epi16(r, r), 16)

void fm__accumulate_sse2(int32_t *acc, const int16_t *row, int dim_pad, int n_clamp,
                         const int32_t *lo, const int32_t *hi)
{
    int d = 0;
    for (; d + 8 <= dim_pad; d += 8) {
        __m128i r = _mm_load_si128((const __m128i *)(const void *)(row + d));
        add_block(acc, d, FM_WIDEN_LO(r), FM_WIDEN_HI(r), n_clamp, lo, hi);
    }
    fm__accumulate_tail(acc, NULL, row, 0, d, dim_pad, n_clamp, lo, hi);
}

/* 8 int8 at p -> int16, shifted left by sh */
static inline __m128i row8_epi16(const int8_t *p, __m128i sh)
{
    __m128i b = _mm_loadl_epi64((const __m128i *)(const void *)p);
    return _mm_sll_epi16(_mm_srai_epi16(_mm_unpacklo_epi8(b, b), 8), sh);
}

/* The compare-and-select fern sums (rows8_clamp.h), also the fallback of
 * the shifted-bound ones below. */
#define FM_RC_NAME fm__accumulate_rows8_sse2
#define FM_RC_CLAMP(a, l, h) clamp_epi32(a, l, h)
#define FM_RC_ROW8(p, sh, r)                                                                      \
    do {                                                                                          \
        const __m128i q_ = row8_epi16(p, sh);                                                     \
        (r)[0] = FM_WIDEN_LO(q_);                                                                 \
        (r)[1] = FM_WIDEN_HI(q_);                                                                 \
    } while (0)
#include "rows8_clamp.h"

/* a[j] += c * d[4 j .. 4 j + 3] for j < nb: one term of a pass */
static inline __attribute__((always_inline)) void blend_term(__m128 *a, const float *d, float c,
                                                             const int nb)
{
    const __m128 cv = _mm_set1_ps(c);
    FM__UNROLL16
    for (int j = 0; j < nb; j++)
        a[j] = _mm_add_ps(a[j], _mm_mul_ps(cv, _mm_load_ps(d + 4 * j)));
}

/* Elements i .. i + 4 nb - 1 of the blend in nb registers (nb a constant
 * of each call: the loops over j unroll into nb add chains that overlap);
 * the terms inner, in order, two per iteration (half the loop's count,
 * compare and branch). */
static inline __attribute__((always_inline)) void blend_run(float *out, const float *b0,
                                                            const float *deltas, int stride,
                                                            const int *idx, const float *coef,
                                                            int n_nz, int i, const int nb)
{
    __m128 a[16];
    FM__UNROLL16
    for (int j = 0; j < nb; j++)
        a[j] = _mm_load_ps(b0 + i + 4 * j);
    int k = 0;
    for (; k + 2 <= n_nz; k += 2) {
        blend_term(a, deltas + (size_t)idx[k] * (size_t)stride + i, coef[k], nb);
        blend_term(a, deltas + (size_t)idx[k + 1] * (size_t)stride + i, coef[k + 1], nb);
    }
    if (k < n_nz)
        blend_term(a, deltas + (size_t)idx[k] * (size_t)stride + i, coef[k], nb);
    FM__UNROLL16
    for (int j = 0; j < nb; j++)
        _mm_store_ps(out + i + 4 * j, a[j]);
}

/* The most sums a pass keeps in registers, with the coefficient and a
 * product beside them: 13 of the 16 XMM registers of x86-64, 6 of i386's 8. */
#if defined(__x86_64__)
enum { BLEND_MAX = 13 };
#else
enum { BLEND_MAX = 6 };
#endif

void fm__blend_sse2(float *out, const float *b0, const float *deltas, int stride, const int *idx,
                    const float *coef, int n_nz, int n)
{
    /* The n / 4 registers in as few passes over the terms as the registers
     * allow, of sizes as even as they can be (each pass costs the terms'
     * index, coefficient broadcast and loop per term: Talking Face's 51 go
     * as 13 13 13 12, not 8 8 8 8 8 8 3) */
    int left = n / 4, i = 0;
    for (int passes = (left + BLEND_MAX - 1) / BLEND_MAX; passes > 0; passes--) {
        const int nb = (left + passes - 1) / passes;
#define FM_PASS(c)                                                                                    case c: blend_run(out, b0, deltas, stride, idx, coef, n_nz, i, c); break
        switch (nb) {
#if defined(__x86_64__)
        FM_PASS(13); FM_PASS(12); FM_PASS(11); FM_PASS(10); FM_PASS(9); FM_PASS(8); FM_PASS(7);
#endif
        FM_PASS(6); FM_PASS(5); FM_PASS(4); FM_PASS(3); FM_PASS(2); FM_PASS(1);
        default: break;
        }
#undef FM_PASS
        i += 4 * nb;
        left -= nb;
    }
}

float fm__sqdist_sse2(const float *a, const float *b, int n)
{
    __m128 s = _mm_setzero_ps();
    for (int i = 0; i < n; i += 4) {
        __m128 e = _mm_sub_ps(_mm_load_ps(a + i), _mm_load_ps(b + i));
        s = _mm_add_ps(s, _mm_mul_ps(e, e));
    }
    float l[4];
    _mm_storeu_ps(l, s);
    return (l[0] + l[1]) + (l[2] + l[3]);
}

/* Two rows at a time: the first 16 elements of rows r and r + 1 (two
 * independent add chains), then each row in order through the check and the
 * rest (fm__nearest_finish; row r + 1 sees row r's insertion). */
int fm__nearest_sse2(const float *a, const float *rows, int stride, int n, int n_rows, int L,
                     int *idx, float *dist)
{
    int cnt = 0, r = 0;
    for (; n >= 16 && r + 2 <= n_rows; r += 2) {
        const float *b = rows + (size_t)r * (size_t)stride, *c = b + stride;
        const __m128 sb = fm__sqdist16(a, b, 0, _mm_setzero_ps());
        const __m128 sc = fm__sqdist16(a, c, 0, _mm_setzero_ps());
        fm__nearest_finish(a, b, 16, n, sb, r, L, &cnt, idx, dist);
        fm__nearest_finish(a, c, 16, n, sc, r + 1, L, &cnt, idx, dist);
    }
    for (; r < n_rows; r++)
        fm__nearest_finish(a, rows + (size_t)r * (size_t)stride, 0, n, _mm_setzero_ps(), r, L, &cnt,
                           idx, dist);
    return cnt;
}

/* The samples of 8 tests in 16-bit lanes: lane j is v[idx[2 j]], loaded
 * with the byte after it (pinsrw straight from memory, no byte load and
 * move per sample), that byte then masked off. */
static inline __m128i gather_tests8(const uint8_t *v, const uint16_t *idx)
{
    __m128i r = _mm_setzero_si128();
    uint16_t w;
#define FM_LANE(j)                                                                                    do {                                                                                                  memcpy(&w, v + idx[2 * (j)], 2);                                                                  r = _mm_insert_epi16(r, w, j);                                                                } while (0)
    FM_LANE(0);
    FM_LANE(1);
    FM_LANE(2);
    FM_LANE(3);
    FM_LANE(4);
    FM_LANE(5);
    FM_LANE(6);
    FM_LANE(7);
#undef FM_LANE
    return _mm_and_si128(r, _mm_set1_epi16(255));
}

/* The bits of 8 tests from t (flat order, fern-major): v[a] - v[b] > th in
 * 16-bit lanes (the differences are -255 .. 255), a byte of their masks. */
static inline unsigned tests8(const uint8_t *v, const uint16_t *pairs, const int16_t *th)
{
    const __m128i d = _mm_sub_epi16(gather_tests8(v, pairs), gather_tests8(v, pairs + 1));
    const __m128i gt = _mm_cmpgt_epi16(d, _mm_loadu_si128((const __m128i *)(const void *)th));
    return (unsigned)_mm_movemask_epi8(_mm_packs_epi16(gt, gt)) & 255u;
}

void fm__fern_bins_sse2(const uint8_t *v, const uint16_t *pairs, const int16_t *th, int n, int depth,
                        uint16_t *bin)
{
    fm__fern_bins_chunks(v, pairs, th, n, depth, bin, tests8);
}

/* fm__to_fixed of 4 floats, exactly as fm__to_fixed_inline (sample.h),
 * with hi = 2^30 in every lane; a lane of hi = -2^30 gives -2^30 whatever
 * v (the projection's points behind the camera, whose -1e9 gives that).
 * t = 256 v first goes to [-2^30, hi]: maxps gives its second operand when
 * one is NaN, so NaN goes to -2^30 as in the spec, and so do t <= -2^30;
 * t >= 2^30 goes to 2^30. Then floor(t + 0.5) where |t| < 2^23 and t itself
 * beyond (an integer there, where adding 0.5 would round to even): the
 * 0.5 is masked off, and the floor of an integer is itself. The floor is
 * the truncation, one less where it went up (negative non-integers). Eleven
 * operations, where the spec's four cases as selects took 22. */
static inline __m128i to_fixed4(__m128 v, __m128 hi)
{
    const __m128 t = _mm_mul_ps(v, _mm_set1_ps(256.0f));
    const __m128 c = _mm_min_ps(_mm_max_ps(t, _mm_set1_ps(-1073741824.0f)), hi);
    const __m128 absmask = _mm_castsi128_ps(_mm_set1_epi32(0x7fffffff));
    const __m128 small = _mm_cmplt_ps(_mm_and_ps(c, absmask), _mm_set1_ps(8388608.0f));
    const __m128 h = _mm_add_ps(c, _mm_and_ps(small, _mm_set1_ps(0.5f)));
    const __m128i i = _mm_cvttps_epi32(h);
    return _mm_add_epi32(i, _mm_castps_si128(_mm_cmpgt_ps(_mm_cvtepi32_ps(i), h)));
}

/* Points p .. p + 3 of the projection (fm__project_sse2; c its constants).
 * last (a constant of each call): the block ends the array, so the last
 * point's offset triple is read as 8 + 4 bytes (the fourth lane 0, never
 * used), not 16 past off[3 n - 1]. */
static inline __attribute__((always_inline)) void project_block4(const __m128 *c, const float *lm3,
                                                                 const uint16_t *lm,
                                                                 const float *off, int p,
                                                                 int32_t *xy, const int last)
{
    const __m128 sign = _mm_castsi128_ps(_mm_set1_epi32((int)0x80000000u));
    /* the gather: each point's xyz one 16-byte load, its offset's
     * another, added as in the spec (q = s + o; the fourth lanes are
     * never used), then transposed in registers */
    const float *o3 = off + 3 * p + 9;
    /* movq (an 8-byte load with no alignment: o3 is only float-aligned,
     * which _mm_load_sd's double would not be) and the third float */
    const __m128 off3 = last ? _mm_movelh_ps(_mm_castsi128_ps(_mm_loadl_epi64((const __m128i *)(const void *)o3)),
                                             _mm_load_ss(o3 + 2))
                             : _mm_loadu_ps(o3);
    __m128 q0 = _mm_add_ps(_mm_loadu_ps(lm3 + 3 * (size_t)lm[p]), _mm_loadu_ps(off + 3 * p));
    __m128 q1 = _mm_add_ps(_mm_loadu_ps(lm3 + 3 * (size_t)lm[p + 1]), _mm_loadu_ps(off + 3 * p + 3));
    __m128 q2 = _mm_add_ps(_mm_loadu_ps(lm3 + 3 * (size_t)lm[p + 2]), _mm_loadu_ps(off + 3 * p + 6));
    __m128 q3 = _mm_add_ps(_mm_loadu_ps(lm3 + 3 * (size_t)lm[p + 3]), off3);
    _MM_TRANSPOSE4_PS(q0, q1, q2, q3);
    (void)q3;
#define FM_ROW(r)                                                                                 \
    _mm_add_ps(_mm_add_ps(_mm_add_ps(_mm_mul_ps(c[3 * (r)], q0), _mm_mul_ps(c[3 * (r) + 1], q1)),    \
                          _mm_mul_ps(c[3 * (r) + 2], q2)),                                        \
               c[9 + (r)])
    const __m128 X = FM_ROW(0);
    const __m128 Y = FM_ROW(1);
    const __m128 Z = FM_ROW(2);
#undef FM_ROW
    /* behind the camera (not Z < -1e-6) the spec's u = v = -1e9 give
     * -2^30: there hi is -2^30 (2^30 with the sign bit), and u, v
     * whatever the division gave */
    const __m128 front = _mm_cmplt_ps(Z, _mm_set1_ps(-1e-6f));
    const __m128 hi = _mm_or_ps(_mm_andnot_ps(front, sign), _mm_set1_ps(1073741824.0f));
    const __m128 inv = _mm_div_ps(c[12], _mm_xor_ps(Z, sign));
    const __m128 u = _mm_add_ps(c[13], _mm_mul_ps(X, inv));
    const __m128 v = _mm_sub_ps(c[14], _mm_mul_ps(Y, inv));
    const __m128i iu = to_fixed4(u, hi), iv = to_fixed4(v, hi);
    _mm_storeu_si128((__m128i *)(void *)(xy + 2 * p), _mm_unpacklo_epi32(iu, iv));
    _mm_storeu_si128((__m128i *)(void *)(xy + 2 * p + 4), _mm_unpackhi_epi32(iu, iv));
}

void fm__project_sse2(const fm__proj *pr, const float *lm3, const uint16_t *lm, const float *off,
                      int n, int32_t *xy)
{
    const float *R = pr->R, *T = pr->T;
    /* the camera's constants broadcast once, not per block (an SSE2
     * broadcast is a load and a shuffle; these are then memory operands) */
    __m128 c[15];
    for (int j = 0; j < 9; j++)
        c[j] = _mm_set1_ps(R[j]);
    for (int j = 0; j < 3; j++)
        c[9 + j] = _mm_set1_ps(T[j]);
    c[12] = _mm_set1_ps(pr->focal);
    c[13] = _mm_set1_ps(pr->cx);
    c[14] = _mm_set1_ps(pr->cy);
    int p = 0;
    for (; p + 4 < n; p += 4)
        project_block4(c, lm3, lm, off, p, xy, 0);
    if (p + 4 == n) { /* the last four (Talking Face's 300 points), not the spec */
        project_block4(c, lm3, lm, off, p, xy, 1);
        p += 4;
    }
    if (p < n)
        fm__project_c(pr, lm3, lm + p, off + 3 * p, n - p, xy + 2 * p);
}

/* The shifted-bound fern sums (rows8_offset.h) with SSE2 widening: two
 * unpacks with zero put each byte at the top of its 32-bit lane. */
#define FM_ROWS8_WIDEN(p, sh, r)                                                                  \
    do {                                                                                          \
        const __m128i z_ = _mm_setzero_si128();                                                   \
        const __m128i b_ = _mm_loadu_si128((const __m128i *)(const void *)(p));                   \
        const __m128i l_ = _mm_unpacklo_epi8(z_, b_), h_ = _mm_unpackhi_epi8(z_, b_);             \
        (r)[0] = _mm_sra_epi32(_mm_unpacklo_epi16(z_, l_), sh);                                   \
        (r)[1] = _mm_sra_epi32(_mm_unpackhi_epi16(z_, l_), sh);                                   \
        (r)[2] = _mm_sra_epi32(_mm_unpacklo_epi16(z_, h_), sh);                                   \
        (r)[3] = _mm_sra_epi32(_mm_unpackhi_epi16(z_, h_), sh);                                   \
    } while (0)
#define FM_ROWS8_WIDEN8(p, sh, r)                                                                 \
    do {                                                                                          \
        const __m128i z_ = _mm_setzero_si128();                                                   \
        const __m128i l_ = _mm_unpacklo_epi8(z_, _mm_loadl_epi64((const __m128i *)(const void *)(p))); \
        (r)[0] = _mm_sra_epi32(_mm_unpacklo_epi16(z_, l_), sh);                                   \
        (r)[1] = _mm_sra_epi32(_mm_unpackhi_epi16(z_, l_), sh);                                   \
    } while (0)
#define FM_ROWS8_NAME fm__accumulate_rows8_shift_sse2
#include "rows8_offset.h"

/* Histogram normalization (spec: fm__hist_normalize_c): the two 16-bit
 * histograms of kernels.h, the running count and the table 4 lanes at a
 * time as in the AVX2 variant (r = 2 c - hist[v] from the inclusive prefix
 * c); SSE2 has no 32-bit low multiply, so r * m mod 2^32 comes from two
 * pmuludq (lanes 0, 2 and 1, 3). */
void fm__hist_normalize_sse2(const uint8_t *in, int n, uint8_t *out)
{
    uint16_t h[2][256] __attribute__((aligned(16)));
    uint8_t lut[256];
    fm__hist_count2(in, n, h);
    const uint32_t un = (uint32_t)n;
    const uint32_t mm = (255u * (1u << 24) + un) / (2u * un);
    if (n <= 32767) {
        /* 8 entries per register in 16-bit lanes: the counts c <= n and
         * r = 2 c - hist <= 2 n - 1 fit, and with m = mh 2^16 + ml,
         * (r m + 2^23) >> 24 = (r mh + 128 + ((r ml) >> 16)) >> 8 (the
         * low 16 bits of r m + 2^23 only carry through r ml; r mh and the
         * sum are below 2^16 since the entry is below 256): pmullw,
         * pmulhuw, two adds and a shift per 8 entries */
        const __m128i mh = _mm_set1_epi16((int16_t)(mm >> 16)), ml = _mm_set1_epi16((int16_t)(mm & 0xffffu));
        const __m128i r128 = _mm_set1_epi16(128);
        __m128i carry = _mm_setzero_si128(); /* the count so far, every lane */
        for (int v = 0; v < 256; v += 16) {
            __m128i q[2];
            for (int j = 0; j < 2; j++) {
                const __m128i hv = _mm_add_epi16(_mm_load_si128((const __m128i *)(const void *)(h[0] + v + 8 * j)),
                                                 _mm_load_si128((const __m128i *)(const void *)(h[1] + v + 8 * j)));
                __m128i c = _mm_add_epi16(hv, _mm_slli_si128(hv, 2));
                c = _mm_add_epi16(c, _mm_slli_si128(c, 4));
                c = _mm_add_epi16(_mm_add_epi16(c, _mm_slli_si128(c, 8)), carry);
                carry = _mm_unpackhi_epi64(_mm_shufflehi_epi16(c, _MM_SHUFFLE(3, 3, 3, 3)),
                                           _mm_shufflehi_epi16(c, _MM_SHUFFLE(3, 3, 3, 3)));
                const __m128i r = _mm_sub_epi16(_mm_add_epi16(c, c), hv);
                const __m128i sum = _mm_add_epi16(_mm_add_epi16(_mm_mullo_epi16(r, mh), r128),
                                                  _mm_mulhi_epu16(r, ml));
                q[j] = _mm_srli_epi16(sum, 8);
            }
            _mm_storeu_si128((__m128i *)(void *)(lut + v), _mm_packus_epi16(q[0], q[1]));
        }
        for (int i = 0; i < n; i++)
            out[i] = lut[in[i]];
        return;
    }
    const __m128i m = _mm_set1_epi32((int32_t)mm);
    const __m128i round = _mm_set1_epi32(1 << 23), z = _mm_setzero_si128();
    const __m128i even = _mm_set_epi32(0, -1, 0, -1);
    __m128i carry = z;
    for (int v = 0; v < 256; v += 8) {
        const __m128i c16 = _mm_add_epi16(_mm_load_si128((const __m128i *)(const void *)(h[0] + v)),
                                          _mm_load_si128((const __m128i *)(const void *)(h[1] + v)));
        __m128i q[2];
        for (int j = 0; j < 2; j++) {
            const __m128i hv = j ? _mm_unpackhi_epi16(c16, z) : _mm_unpacklo_epi16(c16, z);
            __m128i c = _mm_add_epi32(hv, _mm_slli_si128(hv, 4));
            c = _mm_add_epi32(_mm_add_epi32(c, _mm_slli_si128(c, 8)), carry);
            carry = _mm_shuffle_epi32(c, _MM_SHUFFLE(3, 3, 3, 3));
            const __m128i r = _mm_sub_epi32(_mm_add_epi32(c, c), hv);
            const __m128i p02 = _mm_mul_epu32(r, m);
            const __m128i p13 = _mm_mul_epu32(_mm_srli_epi64(r, 32), m);
            const __m128i rm = _mm_or_si128(_mm_and_si128(p02, even), _mm_slli_epi64(p13, 32));
            q[j] = _mm_srli_epi32(_mm_add_epi32(rm, round), 24);
        }
        /* every entry < 256: packs keep them */
        const __m128i q16 = _mm_packs_epi32(q[0], q[1]);
        _mm_storel_epi64((__m128i *)(void *)(lut + v), _mm_packus_epi16(q16, q16));
    }
    for (int i = 0; i < n; i++)
        out[i] = lut[in[i]];
}

/* ceilf / floorf of 4 floats without SSE4.1's roundps: below 2^23 in
 * magnitude the truncation, one up (ceil) or down (floor) where it fell on
 * the wrong side; at and above 2^23 (and for NaN, infinities) every float is
 * its own ceil and floor. The truncation of -0.5 is -0.0 as ceilf gives. */
static inline __m128 round4(__m128 q, int up)
{
    const __m128 absmask = _mm_castsi128_ps(_mm_set1_epi32(0x7fffffff));
    const __m128 small = _mm_cmplt_ps(_mm_and_ps(q, absmask), _mm_set1_ps(8388608.0f));
    __m128 t = _mm_cvtepi32_ps(_mm_cvttps_epi32(q));
    /* keep the sign of q (truncating -0.5 gives +0 from the integer) */
    t = _mm_or_ps(t, _mm_and_ps(q, _mm_castsi128_ps(_mm_set1_epi32((int)0x80000000u))));
    const __m128 one = _mm_set1_ps(1.0f);
    t = up ? _mm_add_ps(t, _mm_and_ps(_mm_cmplt_ps(t, q), one))
           : _mm_sub_ps(t, _mm_and_ps(_mm_cmpgt_ps(t, q), one));
    return _mm_or_ps(_mm_and_ps(small, t), _mm_andnot_ps(small, q));
}

/* The bound of the spec (kernels.h): NaN 0, above 2^30 2^30, below -2^30
 * -2^30, else the truncation (of an integral float). */
static inline __m128i bound4(__m128 q)
{
    __m128i i = _mm_cvttps_epi32(q);
    const __m128i top = _mm_castps_si128(_mm_cmpgt_ps(q, _mm_set1_ps(1073741824.0f)));
    const __m128i bottom = _mm_castps_si128(_mm_cmplt_ps(q, _mm_set1_ps(-1073741824.0f)));
    i = _mm_or_si128(_mm_and_si128(top, _mm_set1_epi32(1 << 30)), _mm_andnot_si128(top, i));
    i = _mm_or_si128(_mm_and_si128(bottom, _mm_set1_epi32(-(1 << 30))), _mm_andnot_si128(bottom, i));
    return _mm_andnot_si128(_mm_castps_si128(_mm_cmpunord_ps(q, q)), i);
}

/* The clamp bounds (spec: fm__bounds_c), 4 dimensions at a time: the same
 * IEEE negation, subtraction and division, then round4 and bound4. */
void fm__bounds_sse2(const float *x, const float *unit, int n, int32_t *lo, int32_t *hi)
{
    const __m128 sign = _mm_castsi128_ps(_mm_set1_epi32((int)0x80000000u)), one = _mm_set1_ps(1.0f);
    int d = 0;
    for (; d + 4 <= n; d += 4) {
        const __m128 xv = _mm_loadu_ps(x + d), uv = _mm_loadu_ps(unit + d);
        const __m128i l = bound4(round4(_mm_div_ps(_mm_xor_ps(xv, sign), uv), 1));
        __m128i h = bound4(round4(_mm_div_ps(_mm_sub_ps(one, xv), uv), 0));
        const __m128i below = _mm_cmplt_epi32(h, l); /* hi = lo when hi < lo */
        h = _mm_or_si128(_mm_and_si128(below, l), _mm_andnot_si128(below, h));
        _mm_storeu_si128((__m128i *)(void *)(lo + d), l);
        _mm_storeu_si128((__m128i *)(void *)(hi + d), h);
    }
    if (d < n)
        fm__bounds_c(x + d, unit + d, n - d, lo + d, hi + d);
}

/* Landmarks through the motion and the camera (spec: fm__lmproj_c, the
 * float operations of geometry.c in its order), 4 at a time as the AVX2
 * variant's 8: each landmark's xyz one 16-byte load (k + 4 < n: the fourth
 * float is the next landmark's), transposed in registers. */
void fm__lmproj_sse2(const fm__rigid *r, const fm__camera *cam, const float *lm3, int n, float *xy)
{
    const __m128 w = _mm_set1_ps(r->rot[0]), vx = _mm_set1_ps(r->rot[1]);
    const __m128 vy = _mm_set1_ps(r->rot[2]), vz = _mm_set1_ps(r->rot[3]);
    const __m128 two = _mm_set1_ps(2.0f), sign = _mm_castsi128_ps(_mm_set1_epi32((int)0x80000000u));
    const __m128 nan = _mm_castsi128_ps(_mm_set1_epi32(0x7fc00000));
    int k = 0;
    for (; k + 4 < n; k += 4) {
        __m128 px = _mm_loadu_ps(lm3 + 3 * k), py = _mm_loadu_ps(lm3 + 3 * k + 3);
        __m128 pz = _mm_loadu_ps(lm3 + 3 * k + 6), p3 = _mm_loadu_ps(lm3 + 3 * k + 9);
        _MM_TRANSPOSE4_PS(px, py, pz, p3);
        (void)p3;
#define FM_CROSS(a, b, c, d) _mm_sub_ps(_mm_mul_ps(a, b), _mm_mul_ps(c, d))
        const __m128 cx = FM_CROSS(vy, pz, vz, py), cy = FM_CROSS(vz, px, vx, pz);
        const __m128 cz = FM_CROSS(vx, py, vy, px);
        const __m128 ccx = FM_CROSS(vy, cz, vz, cy), ccy = FM_CROSS(vz, cx, vx, cz);
        const __m128 ccz = FM_CROSS(vx, cy, vy, cx);
#undef FM_CROSS
#define FM_ROT(p, c, cc, t) \
    _mm_add_ps(_mm_add_ps(p, _mm_mul_ps(two, _mm_add_ps(_mm_mul_ps(w, c), cc))), _mm_set1_ps(t))
        const __m128 X = FM_ROT(px, cx, ccx, r->trans[0]), Y = FM_ROT(py, cy, ccy, r->trans[1]);
        const __m128 Z = FM_ROT(pz, cz, ccz, r->trans[2]);
#undef FM_ROT
        const __m128 front = _mm_cmplt_ps(Z, _mm_set1_ps(-1e-6f));
        const __m128 s = _mm_div_ps(_mm_set1_ps(cam->focal), _mm_xor_ps(Z, sign));
        const __m128 u0 = _mm_add_ps(_mm_set1_ps(cam->cx), _mm_mul_ps(s, X));
        const __m128 v0 = _mm_sub_ps(_mm_set1_ps(cam->cy), _mm_mul_ps(s, Y));
        const __m128 u = _mm_or_ps(_mm_and_ps(front, u0), _mm_andnot_ps(front, nan));
        const __m128 v = _mm_or_ps(_mm_and_ps(front, v0), _mm_andnot_ps(front, nan));
        _mm_storeu_ps(xy + 2 * k, _mm_unpacklo_ps(u, v));
        _mm_storeu_ps(xy + 2 * k + 4, _mm_unpackhi_ps(u, v));
    }
    if (k < n)
        fm__lmproj_c(r, cam, lm3 + 3 * k, n - k, xy + 2 * k);
}
