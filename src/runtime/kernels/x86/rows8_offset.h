/*
 * rows8_offset.h - the stage-wide fern sums (fm__accumulate_rows8_fn) for
 * x86 levels without pmaxsd / pminsd (SSE2, SSSE3). Internal.
 *
 * Without SSE4.1 a signed 32-bit clamp min(max(v, lo), hi) is a compare
 * and a three-operation select per side: eight operations per four lanes
 * and fern, most of the stage. Floats have a one-operation min and max, and
 * float sums of integers are exact below 2^24 in magnitude; so each lane
 * runs as acc = off + y with y a float holding a small integer:
 *  - R+ = 127 sum 2^lshift and R- = 128 sum 2^lshift bound how far the
 *    stage's rows can move a lane up and down;
 *  - a lower bound the lane cannot reach from acc (acc - lo >= R-) never
 *    binds, nor an upper one (hi - acc >= R+): such a bound becomes
 *    -inf / +inf (a clamp that cannot bind is the identity);
 *  - off is lo when the lower bound can bind (y = acc - lo, clamped to
 *    [0, hi - lo]), else hi when the upper one can (y = acc - hi in
 *    [-inf, 0]), else acc itself (y from 0, no clamp);
 *  - lanes at and past n_clamp are unclamped.
 * Every y the stage can reach is then an integer below 2^24 in magnitude
 * when the checks of the setup pass (always for the tracker's stages: acc
 * starts at 0 inside its bounds, a few hundred ferns); then every float
 * operation is exact and the result is the spec's. Any other input goes to
 * fm__accumulate_rows8_sse2, the compare-and-select kernel.
 *
 * Included once per kernel file, which first defines FM_ROWS8_NAME (the
 * function) and FM_ROWS8_WIDEN(p, sh, r) (16 int8 at p, as 4 x 4 int32 in
 * r[0..3], each row[d] << lshift with sh = _mm_cvtsi32_si128(24 - lshift):
 * the byte put at the top of its lane, then shifted down arithmetically)
 * and FM_ROWS8_WIDEN8 (the same for 8 bytes into r[0..1]).
 */
#include <emmintrin.h>
#include <math.h>
#include <stdint.h>

#include "../kernels.h"

/* Where a lane's offset comes from (acc = off + y). */
enum { FM__OFF_ACC = 0, FM__OFF_LO = 1, FM__OFF_HI = 2 };

/* The lanes in the shifted form, negated: z[d] = -y and the float bounds
 * l[d] = -(y's upper), h[d] = -(y's lower) in y[], l[], h[], and the
 * offset's source from[d] for d < dim_pad. 0 when some reachable y could
 * leave the exact float integers (see above). */
static inline int fm__rows8_offset_setup(const int32_t *acc, const uint8_t *lshift, int n_rows,
                                         int dim_pad, int n_clamp, const int32_t *lo,
                                         const int32_t *hi, float *y, float *l, float *h,
                                         uint8_t *from)
{
    const int64_t exact = (int64_t)1 << 24;
    int64_t pow = 0;
    for (int k = 0; k < n_rows; k++)
        pow += (int64_t)1 << (lshift[k] & 7);
    const int64_t rplus = 127 * pow, rminus = 128 * pow;
    if (rplus >= exact || rminus >= exact)
        return 0;
    for (int d = 0; d < dim_pad; d++) {
        int64_t y0 = 0, lb = -exact, hb = exact;
        from[d] = FM__OFF_ACC;
        if (d < n_clamp) {
            const int64_t a = acc[d], dl = a - lo[d], dh = (int64_t)hi[d] - a;
            if (dl < 0 || dh < 0)
                return 0;
            if (dl < rminus) { /* from lo: y in [0, hi - lo] (or unbounded above) */
                from[d] = FM__OFF_LO;
                y0 = dl;
                lb = 0;
                if (dh < rplus) {
                    hb = dl + dh;
                    if (hb >= exact)
                        return 0;
                } else if (y0 + rplus >= exact) {
                    return 0;
                }
            } else if (dh < rplus) { /* from hi: y in [.., 0] */
                from[d] = FM__OFF_HI;
                y0 = -dh;
                hb = 0;
                if (y0 - rminus <= -exact)
                    return 0;
            }
        }
        /* negated (z = -y, bounds [-h, -l]): see FM_ROWS8_STEP */
        y[d] = -(float)y0;
        l[d] = hb == exact ? -INFINITY : -(float)hb;
        h[d] = lb == -exact ? INFINITY : -(float)lb;
    }
    return 1;
}

/* z -= row (z = -y: the subtraction, unlike an addition, leaves its result
 * in z's own register, where GCC otherwise computes in the row's and copies
 * back every row), then the clamp to [l, h], the bounds straight from
 * memory (a maxps / minps operand: no register holds them, so more lanes
 * fit the 16 (x86-64) or 8 (i386) XMM registers). */
#define FM_ROWS8_STEP(yv, rv, j)                                                                  \
    do {                                                                                          \
        yv = _mm_sub_ps(yv, _mm_cvtepi32_ps(rv));                                                 \
        yv = _mm_max_ps(yv, _mm_load_ps(l + d + 4 * (j)));                                        \
        yv = _mm_min_ps(yv, _mm_load_ps(h + d + 4 * (j)));                                        \
    } while (0)

/* 4 nb lanes d .. d + 4 nb - 1 through all rows, nb = 8, 4 or 2 a constant
 * of each call (the loops over j unroll into nb chains in registers). 32
 * lanes only on x86-64, whose 16 XMM registers hold the eight sums and the
 * widening's temporaries: each row's loads and shift count then serve twice
 * the lanes. */
static inline __attribute__((always_inline)) void fm__rows8_group(
    float *y, const float *l, const float *h, const int8_t *const *rows, const uint8_t *lshift,
    int n_rows, int d, const int nb)
{
    __m128 z[8];
    FM__UNROLL8
    for (int j = 0; j < nb; j++)
        z[j] = _mm_load_ps(y + d + 4 * j);
    for (int k = 0; k < n_rows; k++) {
        __m128i r[8];
        const __m128i sh = _mm_cvtsi32_si128(24 - lshift[k]);
        if (nb >= 4)
            FM_ROWS8_WIDEN(rows[k] + d, sh, r);
        else
            FM_ROWS8_WIDEN8(rows[k] + d, sh, r);
        if (nb == 8)
            FM_ROWS8_WIDEN(rows[k] + d + 16, sh, r + 4);
        FM__UNROLL8
        for (int j = 0; j < nb; j++)
            FM_ROWS8_STEP(z[j], r[j], j);
    }
    FM__UNROLL8
    for (int j = 0; j < nb; j++)
        _mm_store_ps(y + d + 4 * j, z[j]);
}
#undef FM_ROWS8_STEP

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
    float y[N] __attribute__((aligned(16))), l[N] __attribute__((aligned(16)));
    float h[N] __attribute__((aligned(16)));
    uint8_t from[N];
    if (dim_pad > N || !fm__rows8_offset_setup(acc, lshift, n_rows, dim_pad, n_clamp, lo, hi, y, l, h, from))
        return 0;
    int d = 0;
#if defined(__x86_64__)
    for (; d + 32 <= dim_pad; d += 32)
        fm__rows8_group(y, l, h, rows, lshift, n_rows, d, 8);
#endif
    for (; d + 16 <= dim_pad; d += 16)
        fm__rows8_group(y, l, h, rows, lshift, n_rows, d, 4);
    if (d < dim_pad) /* the last 8 lanes (dim_pad = 16 m + 8) */
        fm__rows8_group(y, l, h, rows, lshift, n_rows, d, 2);
    /* -y is an integral float below 2^24: the truncation is exact */
    for (d = 0; d < dim_pad; d++) {
        const int32_t off = from[d] == FM__OFF_LO ? lo[d] : (from[d] == FM__OFF_HI ? hi[d] : acc[d]);
        acc[d] = (int32_t)((uint32_t)off - (uint32_t)(int32_t)y[d]);
    }
    return 1;
}

void FM_ROWS8_NAME(int32_t *acc, const int8_t *const *rows, const uint8_t *lshift, int n_rows,
                   int dim_pad, int n_clamp, const int32_t *lo, const int32_t *hi)
{
    if (!fm__rows8_offset_run(acc, rows, lshift, n_rows, dim_pad, n_clamp, lo, hi))
        fm__accumulate_rows8_sse2(acc, rows, lshift, n_rows, dim_pad, n_clamp, lo, hi);
}
