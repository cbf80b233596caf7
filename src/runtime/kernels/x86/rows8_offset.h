/*
 * rows8_offset.h - the stage-wide fern sums (fm__accumulate_rows8_fn) for
 * x86 levels without pmaxsd / pminsd (SSE2, SSSE3). Internal.
 *
 * Without SSE4.1 a signed 32-bit clamp min(max(v, lo), hi) is a compare
 * and a three-operation select per side: eight operations per four lanes
 * and fern, most of the stage. Floats have a one-operation min and max, and
 * float sums of integers are exact below 2^24 in magnitude; so each lane
 * runs as acc = acc0 + y with acc0 its value on entry and y a float holding
 * a small integer, from 0:
 *  - R+ = 127 sum 2^lshift and R- = 128 sum 2^lshift bound how far the
 *    stage's rows can move a lane up and down: y stays in [-R-, R+] (a
 *    clamp to bounds around acc0 only pulls it back towards 0). Any larger
 *    R does as well (below it is only what can be reached and what must be
 *    exact); up to 1023 rows the kernel takes every lshift as 7 (R- = 2^14
 *    n_rows < 2^24) instead of summing the shifts;
 *  - a lower bound the lane cannot reach (acc0 - lo >= R-) never binds,
 *    nor an upper one (hi - acc0 >= R+): such a bound becomes -inf / +inf
 *    (a clamp that cannot bind is the identity); one it can reach is
 *    lo - acc0 or hi - acc0, below R- or R+ in magnitude;
 *  - lanes at and past n_clamp are unclamped.
 * When R- < 2^24 and every clamped acc0 is inside its bounds (always for
 * the tracker's stages: acc starts at 0 inside its bounds, a few hundred
 * ferns) every y the stage can reach, every bound and every float
 * operation is exact, and the result is the spec's. Any other input goes
 * to fm__accumulate_rows8_sse2, the compare-and-select kernel.
 *
 * Included once per kernel file, which first defines FM_ROWS8_NAME (the
 * function) and FM_ROWS8_WIDEN(p, sh, r) (16 int8 at p, as 4 x 4 int32 in
 * r[0..3], each row[d] << lshift in units of 2^-FM_ROWS8_UNIT_BITS (0
 * unless defined) with sh = _mm_cvtsi32_si128(24 - lshift -
 * FM_ROWS8_UNIT_BITS): the byte put at the top of its lane, then shifted
 * down arithmetically) and FM_ROWS8_WIDEN8 (the same for 8 bytes into
 * r[0..1]). A file may also define FM_ROWS8_WIDEN_T(p, s, r) (s = lshift):
 * the same 16 values transposed, r[i] lane j = p[4 j + i]. The blocks of
 * 16 lanes that do not straddle n_clamp then use it (their bounds stored
 * in that order, their sums transposed back at the end); a straddling
 * block keeps the natural order, where its registers past n_clamp skip
 * their max and min. In units of 2^16 every float stays exact: the values
 * are the integers above times 2^16, below 2^24 of those units.
 */
#ifndef FM_ROWS8_UNIT_BITS
#define FM_ROWS8_UNIT_BITS 0
#endif
#if defined(FM_ROWS8_WIDEN_T)
#define FM_ROWS8_TRANSPOSED 1
#else
#define FM_ROWS8_TRANSPOSED 0
#endif

/* Whether the block of 16 lanes from b runs transposed: a file with
 * FM_ROWS8_WIDEN_T, a block that does not straddle n_clamp. */
static inline int fm__rows8_t(int b, int n_clamp)
{
    return FM_ROWS8_TRANSPOSED && !(b < n_clamp && n_clamp < b + 16);
}
#include <emmintrin.h>
#include <math.h>
#include <stdint.h>

#include "../kernels.h"

/* The float bounds of the negated lanes z = -y (see FM_ROWS8_STEP):
 * l[d] = -(y's upper bound), h[d] = -(y's lower bound) for d < dim_pad
 * (16-byte aligned). 0 when some reachable y could leave the exact float
 * integers or a clamped acc is outside its bounds (see above). Reads lo
 * and hi below n_clamp only. */
static inline int fm__rows8_offset_setup(const int32_t *acc, const uint8_t *lshift, int n_rows,
                                         int dim_pad, int n_clamp, const int32_t *lo,
                                         const int32_t *hi, float *l, float *h)
{
    int64_t pow = 128 * (int64_t)n_rows; /* every lshift 7 (at most, fm__accumulate_rows8_fn) */
    if (n_rows >= 1024) {
        pow = 0;
        for (int k = 0; k < n_rows; k++)
            pow += (int64_t)1 << lshift[k];
    }
    const int64_t rplus = 127 * pow, rminus = 128 * pow;
    if (rminus >= (int64_t)1 << 24)
        return 0;
    /* 4 clamped lanes at a time in 32-bit lanes (the scalar loop below is
     * its spec): outside its bounds when lo > acc or acc > hi; then
     * dl = acc - lo and dh = hi - acc are exact as uint32 (0 .. 2^32 - 1),
     * compared with rminus, rplus (< 2^24) unsigned (both sides' sign bit
     * flipped, then a signed compare); below them they are exact floats */
    const __m128i sign = _mm_set1_epi32(INT32_MIN);
    const __m128i rm = _mm_xor_si128(_mm_set1_epi32((int32_t)rminus), sign);
    const __m128i rp = _mm_xor_si128(_mm_set1_epi32((int32_t)rplus), sign);
    const __m128 inf = _mm_set1_ps(INFINITY), fsign = _mm_castsi128_ps(sign);
    __m128i out = _mm_setzero_si128();
    int d = 0;
    for (; d + 4 <= n_clamp && d + 4 <= dim_pad; d += 4) {
        const __m128i a = _mm_loadu_si128((const __m128i *)(const void *)(acc + d));
        const __m128i lv = _mm_loadu_si128((const __m128i *)(const void *)(lo + d));
        const __m128i hv = _mm_loadu_si128((const __m128i *)(const void *)(hi + d));
        out = _mm_or_si128(out, _mm_or_si128(_mm_cmpgt_epi32(lv, a), _mm_cmpgt_epi32(a, hv)));
        const __m128i dl = _mm_sub_epi32(a, lv), dh = _mm_sub_epi32(hv, a);
        const __m128 nearl = _mm_castsi128_ps(_mm_cmpgt_epi32(rm, _mm_xor_si128(dl, sign)));
        const __m128 nearh = _mm_castsi128_ps(_mm_cmpgt_epi32(rp, _mm_xor_si128(dh, sign)));
        /* y <= dh: z >= -dh; y >= -dl: z <= dl; else -inf, +inf */
        const __m128 zl = _mm_xor_ps(_mm_or_ps(_mm_and_ps(nearh, _mm_cvtepi32_ps(dh)),
                                               _mm_andnot_ps(nearh, inf)),
                                     fsign);
        const __m128 zh = _mm_or_ps(_mm_and_ps(nearl, _mm_cvtepi32_ps(dl)), _mm_andnot_ps(nearl, inf));
#if FM_ROWS8_UNIT_BITS
        _mm_store_ps(l + d, _mm_mul_ps(zl, _mm_set1_ps((float)(1 << FM_ROWS8_UNIT_BITS))));
        _mm_store_ps(h + d, _mm_mul_ps(zh, _mm_set1_ps((float)(1 << FM_ROWS8_UNIT_BITS))));
#else
        _mm_store_ps(l + d, zl);
        _mm_store_ps(h + d, zh);
#endif
    }
    if (_mm_movemask_epi8(out))
        return 0;
    for (; d < dim_pad; d++) {
        float zl = -INFINITY, zh = INFINITY;
        if (d < n_clamp) {
            const int64_t dl = (int64_t)acc[d] - lo[d], dh = (int64_t)hi[d] - acc[d];
            if (dl < 0 || dh < 0)
                return 0;
            if (dh < rplus) /* y <= dh: z >= -dh */
                zl = -(float)dh;
            if (dl < rminus) /* y >= -dl: z <= dl */
                zh = (float)dl;
        }
        l[d] = zl * (float)(1 << FM_ROWS8_UNIT_BITS); /* exact: a power of two */
        h[d] = zh * (float)(1 << FM_ROWS8_UNIT_BITS);
    }
#if FM_ROWS8_TRANSPOSED
    for (int b = 0; b + 16 <= dim_pad; b += 16) {
        if (!fm__rows8_t(b, n_clamp))
            continue;
        float *arr[2] = {l + b, h + b};
        for (int a = 0; a < 2; a++) {
            __m128 t0 = _mm_load_ps(arr[a]), t1 = _mm_load_ps(arr[a] + 4);
            __m128 t2 = _mm_load_ps(arr[a] + 8), t3 = _mm_load_ps(arr[a] + 12);
            _MM_TRANSPOSE4_PS(t0, t1, t2, t3);
            _mm_store_ps(arr[a], t0);
            _mm_store_ps(arr[a] + 4, t1);
            _mm_store_ps(arr[a] + 8, t2);
            _mm_store_ps(arr[a] + 12, t3);
        }
    }
#endif
    return 1;
}

/* z -= row (z = -y: the subtraction, unlike an addition, leaves its result
 * in z's own register, where GCC otherwise computes in the row's and copies
 * back every row), then the clamp to [l, h], the bounds straight from
 * memory (a maxps / minps operand: no register holds them, so more lanes
 * fit the 16 (x86-64) or 8 (i386) XMM registers). */
#define FM_ROWS8_STEP(yv, rv, j, nc)                                                              \
    do {                                                                                          \
        yv = _mm_sub_ps(yv, _mm_cvtepi32_ps(rv));                                                 \
        if ((j) < (nc)) {                                                                         \
            yv = _mm_max_ps(yv, _mm_load_ps(l + d + 4 * (j)));                                    \
            yv = _mm_min_ps(yv, _mm_load_ps(h + d + 4 * (j)));                                    \
        }                                                                                         \
    } while (0)

/* The widening's shift count 24 - lshift of each shift 0 .. 7, as psrad
 * takes it (the low 64 bits of a register or a 16-byte operand): one load
 * (or a memory operand) per row, not a subtraction and a move. */
#define FM_ROWS8_SH_(s) {24 - (s) - FM_ROWS8_UNIT_BITS, 0}
static const int64_t fm__rows8_sh[8][2] __attribute__((aligned(16))) = {
    FM_ROWS8_SH_(0), FM_ROWS8_SH_(1), FM_ROWS8_SH_(2), FM_ROWS8_SH_(3),
    FM_ROWS8_SH_(4), FM_ROWS8_SH_(5), FM_ROWS8_SH_(6), FM_ROWS8_SH_(7)};
#undef FM_ROWS8_SH_

/* 16 lanes of row k at p into r: transposed when t (a constant) */
#if FM_ROWS8_TRANSPOSED
#define FM_ROWS8_W16(p, t, r)                                                                     \
    do {                                                                                          \
        if (t)                                                                                    \
            FM_ROWS8_WIDEN_T(p, lshift[k], r);                                                    \
        else                                                                                      \
            FM_ROWS8_WIDEN(p, sh, r);                                                             \
    } while (0)
#else
#define FM_ROWS8_W16(p, t, r) FM_ROWS8_WIDEN(p, sh, r)
#endif

/* 4 nb lanes d .. d + 4 nb - 1 through all rows, nb = 8, 4 or 2 a constant
 * of each call (the loops over j unroll into nb chains in registers), z
 * from 0; the registers from nc on (a constant too) hold only lanes at or
 * past n_clamp, whose bounds are infinite: no max and min; then acc -= z (an integral float below 2^24: the truncation is
 * exact; the subtraction wraps as uint32 would, for unclamped lanes). 32
 * lanes only on x86-64, whose 16 XMM registers hold the eight sums and the
 * widening's temporaries: each row's loads and shift count then serve twice
 * the lanes. */
static inline __attribute__((always_inline)) void fm__rows8_group(
    int32_t *acc, const float *l, const float *h, const int8_t *const *rows, const uint8_t *lshift,
    int n_rows, int d, const int nb, const int nc, const int t0, const int t1)
{
    (void)t0;
    (void)t1;
    __m128 z[8];
    FM__UNROLL8
    for (int j = 0; j < nb; j++)
        z[j] = _mm_setzero_ps();
    /* two rows per iteration (the loop's count, compare and branch once
     * per two rows) with the pmaddubsw widening; SSE2's unpacks need more
     * temporaries, and two rows of them made that loop longer */
#if FM_ROWS8_TRANSPOSED
    FM__UNROLL2
#endif
    for (int k = 0; k < n_rows; k++) {
        __m128i r[8];
        const __m128i sh = _mm_load_si128((const __m128i *)(const void *)fm__rows8_sh[lshift[k]]);
        if (nb >= 4)
            FM_ROWS8_W16(rows[k] + d, t0, r);
        else
            FM_ROWS8_WIDEN8(rows[k] + d, sh, r);
        /* the first 16 lanes' steps before the second 16 are widened: four
         * temporaries live at a time, not eight (no sum leaves its register) */
        FM__UNROLL8
        for (int j = 0; j < (nb < 4 ? nb : 4); j++)
            FM_ROWS8_STEP(z[j], r[j], j, nc);
        if (nb == 8) {
            FM_ROWS8_W16(rows[k] + d + 16, t1, r + 4);
            FM__UNROLL8
            for (int j = 4; j < 8; j++)
                FM_ROWS8_STEP(z[j], r[j], j, nc);
        }
    }
    __m128i t[8];
    FM__UNROLL8
    for (int j = 0; j < nb; j++) {
#if FM_ROWS8_UNIT_BITS
        z[j] = _mm_mul_ps(z[j], _mm_set1_ps(1.0f / (float)(1 << FM_ROWS8_UNIT_BITS)));
#endif
        t[j] = _mm_cvttps_epi32(z[j]);
    }
#if FM_ROWS8_TRANSPOSED
    /* transposed blocks back: register i lane j is lane 4 j + i */
    FM__UNROLL8
    for (int b = 0; b < nb / 4; b++) {
        if (!(b ? t1 : t0))
            continue;
        __m128i *q = t + 4 * b;
        const __m128i u0 = _mm_unpacklo_epi32(q[0], q[1]), u1 = _mm_unpackhi_epi32(q[0], q[1]);
        const __m128i u2 = _mm_unpacklo_epi32(q[2], q[3]), u3 = _mm_unpackhi_epi32(q[2], q[3]);
        q[0] = _mm_unpacklo_epi64(u0, u2);
        q[1] = _mm_unpackhi_epi64(u0, u2);
        q[2] = _mm_unpacklo_epi64(u1, u3);
        q[3] = _mm_unpackhi_epi64(u1, u3);
    }
#endif
    FM__UNROLL8
    for (int j = 0; j < nb; j++) {
        __m128i *a = (__m128i *)(void *)(acc + d + 4 * j);
        _mm_storeu_si128(a, _mm_sub_epi32(_mm_loadu_si128(a), t[j]));
    }
}
#undef FM_ROWS8_STEP
#undef FM_ROWS8_W16

/* The shifted-bound sums; 0 (acc untouched) when the shift would not be
 * exact. Not inlined into FM_ROWS8_NAME, so that its arrays are off the
 * stack when the fallback runs (FM_STACK_BYTES). */
#if defined(__GNUC__)
__attribute__((noinline))
#endif
static int fm__rows8_offset_run(int32_t *acc, const int8_t *const *rows, const uint8_t *lshift,
                                int n_rows, int dim_pad, int n_clamp, const int32_t *lo,
                                const int32_t *hi)
{
    enum { N = FM_MAX_EXPR + 8 }; /* the tracker's dim_pad at most */
    float l[N] __attribute__((aligned(16))), h[N] __attribute__((aligned(16)));
    if (dim_pad > N || !fm__rows8_offset_setup(acc, lshift, n_rows, dim_pad, n_clamp, lo, hi, l, h))
        return 0;
    int d = 0;
#define FM_G(nb, nc, t0, t1) fm__rows8_group(acc, l, h, rows, lshift, n_rows, d, nb, nc, t0, t1)
#if defined(__x86_64__)
    for (; d + 32 <= dim_pad; d += 32) {
        const int c = n_clamp - d;
        if (FM_ROWS8_TRANSPOSED) {
            /* both blocks clamped, or the second straddling n_clamp (its
             * registers past it skip their clamps: Talking Face's 53
             * expressions and 7 pose dimensions, lanes 56..63 of the
             * second group: nc = 6), or the second unclamped, or the
             * first straddling (rare: every register clamped, infinite
             * bounds past n_clamp) */
            const int nc = 4 + (c - 16 + 3) / 4;
            if (c >= 32 || c <= 0)
                FM_G(8, 8, 1, 1);
            else if (c > 16 && nc == 5)
                FM_G(8, 5, 1, 0);
            else if (c > 16 && nc == 6)
                FM_G(8, 6, 1, 0);
            else if (c > 16 && nc == 7)
                FM_G(8, 7, 1, 0);
            else if (c > 16)
                FM_G(8, 8, 1, 0);
            else if (c == 16)
                FM_G(8, 4, 1, 1);
            else
                FM_G(8, 8, 0, 1);
            continue;
        }
        /* the registers that hold a lane below n_clamp; a group that ends
         * one to three registers past it skips their clamps (Talking Face's
         * 53 expressions and 7 pose dimensions: lanes 56..63, nc = 6) */
        const int nc = (c + 3) / 4;
        if (nc == 7)
            FM_G(8, 7, 0, 0);
        else if (nc == 6)
            FM_G(8, 6, 0, 0);
        else if (nc == 5)
            FM_G(8, 5, 0, 0);
        else
            FM_G(8, 8, 0, 0);
    }
#endif
    for (; d + 16 <= dim_pad; d += 16) {
        if (fm__rows8_t(d, n_clamp))
            FM_G(4, 4, 1, 0);
        else
            FM_G(4, 4, 0, 0);
    }
    if (d < dim_pad) /* the last 8 lanes (dim_pad = 16 m + 8) */
        FM_G(2, 2, 0, 0);
#undef FM_G
    return 1;
}

void FM_ROWS8_NAME(int32_t *acc, const int8_t *const *rows, const uint8_t *lshift, int n_rows,
                   int dim_pad, int n_clamp, const int32_t *lo, const int32_t *hi)
{
    if (!fm__rows8_offset_run(acc, rows, lshift, n_rows, dim_pad, n_clamp, lo, hi))
        fm__accumulate_rows8_sse2(acc, rows, lshift, n_rows, dim_pad, n_clamp, lo, hi);
}
