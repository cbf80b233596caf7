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

#include "kernels/kernels.h"

/* Where a lane's offset comes from (acc = off + y). */
enum { FM__OFF_ACC = 0, FM__OFF_LO = 1, FM__OFF_HI = 2 };

/* The lanes in the shifted form: y[d], the float bounds l[d], h[d] and
 * the offset's source from[d] for d < dim_pad. 0 when some reachable y
 * could leave the exact float integers (see above). */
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
        y[d] = (float)y0;
        l[d] = lb == -exact ? -INFINITY : (float)lb;
        h[d] = hb == exact ? INFINITY : (float)hb;
    }
    return 1;
}

#define FM_ROWS8_STEP(yv, rv, lv, hv) yv = _mm_min_ps(_mm_max_ps(_mm_add_ps(yv, _mm_cvtepi32_ps(rv)), lv), hv)

/* 16 lanes d .. d+15 through all rows. */
static inline void fm__rows8_group16(float *y, const float *l, const float *h,
                                     const int8_t *const *rows, const uint8_t *lshift, int n_rows,
                                     int d)
{
    __m128 y0 = _mm_load_ps(y + d), y1 = _mm_load_ps(y + d + 4);
    __m128 y2 = _mm_load_ps(y + d + 8), y3 = _mm_load_ps(y + d + 12);
    const __m128 l0 = _mm_load_ps(l + d), l1 = _mm_load_ps(l + d + 4);
    const __m128 l2 = _mm_load_ps(l + d + 8), l3 = _mm_load_ps(l + d + 12);
    const __m128 h0 = _mm_load_ps(h + d), h1 = _mm_load_ps(h + d + 4);
    const __m128 h2 = _mm_load_ps(h + d + 8), h3 = _mm_load_ps(h + d + 12);
    for (int k = 0; k < n_rows; k++) {
        __m128i r[4];
        FM_ROWS8_WIDEN(rows[k] + d, _mm_cvtsi32_si128(24 - lshift[k]), r);
        FM_ROWS8_STEP(y0, r[0], l0, h0);
        FM_ROWS8_STEP(y1, r[1], l1, h1);
        FM_ROWS8_STEP(y2, r[2], l2, h2);
        FM_ROWS8_STEP(y3, r[3], l3, h3);
    }
    _mm_store_ps(y + d, y0);
    _mm_store_ps(y + d + 4, y1);
    _mm_store_ps(y + d + 8, y2);
    _mm_store_ps(y + d + 12, y3);
}

/* The last 8 lanes (dim_pad = 16 m + 8). */
static inline void fm__rows8_group8(float *y, const float *l, const float *h,
                                    const int8_t *const *rows, const uint8_t *lshift, int n_rows,
                                    int d)
{
    __m128 y0 = _mm_load_ps(y + d), y1 = _mm_load_ps(y + d + 4);
    const __m128 l0 = _mm_load_ps(l + d), l1 = _mm_load_ps(l + d + 4);
    const __m128 h0 = _mm_load_ps(h + d), h1 = _mm_load_ps(h + d + 4);
    for (int k = 0; k < n_rows; k++) {
        __m128i r[2];
        FM_ROWS8_WIDEN8(rows[k] + d, _mm_cvtsi32_si128(24 - lshift[k]), r);
        FM_ROWS8_STEP(y0, r[0], l0, h0);
        FM_ROWS8_STEP(y1, r[1], l1, h1);
    }
    _mm_store_ps(y + d, y0);
    _mm_store_ps(y + d + 4, y1);
}
#undef FM_ROWS8_STEP

void FM_ROWS8_NAME(int32_t *acc, const int8_t *const *rows, const uint8_t *lshift, int n_rows,
                   int dim_pad, int n_clamp, const int32_t *lo, const int32_t *hi)
{
    enum { N = FM_MAX_EXPR + 8 }; /* the tracker's dim_pad at most */
    float y[N] __attribute__((aligned(16))), l[N] __attribute__((aligned(16)));
    float h[N] __attribute__((aligned(16)));
    uint8_t from[N];
    if (dim_pad > N || !fm__rows8_offset_setup(acc, lshift, n_rows, dim_pad, n_clamp, lo, hi, y, l, h, from)) {
        fm__accumulate_rows8_sse2(acc, rows, lshift, n_rows, dim_pad, n_clamp, lo, hi);
        return;
    }
    int d = 0;
    for (; d + 16 <= dim_pad; d += 16)
        fm__rows8_group16(y, l, h, rows, lshift, n_rows, d);
    if (d < dim_pad)
        fm__rows8_group8(y, l, h, rows, lshift, n_rows, d);
    /* y is an integral float below 2^24: the truncation is exact */
    for (d = 0; d < dim_pad; d++) {
        const int32_t off = from[d] == FM__OFF_LO ? lo[d] : (from[d] == FM__OFF_HI ? hi[d] : acc[d]);
        acc[d] = (int32_t)((uint32_t)off + (uint32_t)(int32_t)y[d]);
    }
}
