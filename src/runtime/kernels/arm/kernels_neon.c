/*
 * kernels_neon.c - NEON variants (AArch64, where Advanced SIMD is baseline).
 * Byte-identical to the scalar specification; see x86/kernels_sse2.c for the
 * approach (gather in scalar, 16-bit-lane bilinear arithmetic for 8 points).
 */
#include <arm_neon.h>
#include <math.h>
#include <stdint.h>

#include "../kernels.h"

void fm__sample_bilinear_neon(const fm_image *img, const int32_t *xy, int n, uint8_t *out)
{
    const uint16x8_t one = vdupq_n_u16(256);
    int i = 0;
    for (; i + 8 <= n; i += 8) {
        uint16_t a[8], b[8], c[8], d[8], wx[8], wy[8];
        fm__gather8(img, xy + 2 * i, a, b, c, d, wx, wy);
        uint16x8_t fx = vld1q_u16(wx), fy = vld1q_u16(wy);
        uint16x8_t gx = vsubq_u16(one, fx), gy = vsubq_u16(one, fy);
        uint16x8_t top = vmlaq_u16(vmulq_u16(vld1q_u16(a), gx), vld1q_u16(b), fx);
        uint16x8_t bot = vmlaq_u16(vmulq_u16(vld1q_u16(c), gx), vld1q_u16(d), fx);
        top = vrshrq_n_u16(top, 8); /* (v + 128) >> 8, no overflow: v <= 65280 */
        bot = vrshrq_n_u16(bot, 8);
        uint16x8_t r = vrshrq_n_u16(vmlaq_u16(vmulq_u16(top, gy), bot, fy), 8);
        vst1_u8(out + i, vmovn_u16(r));
    }
    if (i < n)
        fm__sample_bilinear_c(img, xy + 2 * i, n - i, out + i);
}

/* acc[d .. d+7] += r (widened), clamped when the block is below n_clamp. */
static inline void add_block(int32_t *acc, int d, int16x8_t r, int n_clamp, const int32_t *lo,
                      const int32_t *hi)
{
    int32x4_t a0 = vaddw_s16(vld1q_s32(acc + d), vget_low_s16(r));
    int32x4_t a1 = vaddw_s16(vld1q_s32(acc + d + 4), vget_high_s16(r));
    if (d + 8 <= n_clamp) {
        a0 = vminq_s32(vmaxq_s32(a0, vld1q_s32(lo + d)), vld1q_s32(hi + d));
        a1 = vminq_s32(vmaxq_s32(a1, vld1q_s32(lo + d + 4)), vld1q_s32(hi + d + 4));
    }
    vst1q_s32(acc + d, a0);
    vst1q_s32(acc + d + 4, a1);
}

void fm__accumulate_neon(int32_t *acc, const int16_t *row, int dim_pad, int n_clamp,
                         const int32_t *lo, const int32_t *hi)
{
    int d = 0;
    for (; d + 8 <= dim_pad; d += 8)
        add_block(acc, d, vld1q_s16(row + d), n_clamp, lo, hi);
    fm__accumulate_tail(acc, NULL, row, 0, d, dim_pad, n_clamp, lo, hi);
}

void fm__accumulate_rows8_neon(int32_t *acc, const int8_t *const *rows, const uint8_t *lshift,
                               int n_rows, int dim_pad, int n_clamp, const int32_t *lo,
                               const int32_t *hi)
{
    for (int d = 0; d + 8 <= dim_pad; d += 8) {
        int32x4_t a0 = vld1q_s32(acc + d), a1 = vld1q_s32(acc + d + 4);
        int32_t l8[8], h8[8];
        fm__bounds8(d, n_clamp, lo, hi, l8, h8);
        const int32x4_t l0 = vld1q_s32(l8), l1 = vld1q_s32(l8 + 4);
        const int32x4_t h0 = vld1q_s32(h8), h1 = vld1q_s32(h8 + 4);
        for (int k = 0; k < n_rows; k++) {
            int16x8_t r = vshlq_s16(vmovl_s8(vld1_s8(rows[k] + d)), vdupq_n_s16((int16_t)lshift[k]));
            a0 = vminq_s32(vmaxq_s32(vaddw_s16(a0, vget_low_s16(r)), l0), h0);
            a1 = vminq_s32(vmaxq_s32(vaddw_s16(a1, vget_high_s16(r)), l1), h1);
        }
        vst1q_s32(acc + d, a0);
        vst1q_s32(acc + d + 4, a1);
    }
}

void fm__blend_neon(float *out, const float *b0, const float *deltas, int stride, const int *idx,
                    const float *coef, int n_nz, int n)
{
    /* vmulq then vaddq: never fused */
    int i = 0;
    for (; i + 16 <= n; i += 16) {
        float32x4_t a0 = vld1q_f32(b0 + i), a1 = vld1q_f32(b0 + i + 4);
        float32x4_t a2 = vld1q_f32(b0 + i + 8), a3 = vld1q_f32(b0 + i + 12);
        for (int k = 0; k < n_nz; k++) {
            const float *d = deltas + (size_t)idx[k] * (size_t)stride + i;
            const float c = coef[k];
            a0 = vaddq_f32(a0, vmulq_n_f32(vld1q_f32(d), c));
            a1 = vaddq_f32(a1, vmulq_n_f32(vld1q_f32(d + 4), c));
            a2 = vaddq_f32(a2, vmulq_n_f32(vld1q_f32(d + 8), c));
            a3 = vaddq_f32(a3, vmulq_n_f32(vld1q_f32(d + 12), c));
        }
        vst1q_f32(out + i, a0);
        vst1q_f32(out + i + 4, a1);
        vst1q_f32(out + i + 8, a2);
        vst1q_f32(out + i + 12, a3);
    }
    for (; i < n; i += 4) {
        float32x4_t a0 = vld1q_f32(b0 + i);
        for (int k = 0; k < n_nz; k++)
            a0 = vaddq_f32(a0, vmulq_n_f32(vld1q_f32(deltas + (size_t)idx[k] * (size_t)stride + i), coef[k]));
        vst1q_f32(out + i, a0);
    }
}

float fm__sqdist_neon(const float *a, const float *b, int n)
{
    float32x4_t s = vdupq_n_f32(0);
    for (int i = 0; i < n; i += 4) {
        float32x4_t e = vsubq_f32(vld1q_f32(a + i), vld1q_f32(b + i));
        s = vaddq_f32(s, vmulq_f32(e, e));
    }
    float l[4];
    vst1q_f32(l, s);
    return (l[0] + l[1]) + (l[2] + l[3]);
}

/* fm__to_fixed of 4 floats, exactly as fm__to_fixed_inline (sample.h). */
static inline int32x4_t to_fixed4(float32x4_t v)
{
    const float32x4_t t = vmulq_f32(v, vdupq_n_f32(256.0f));
    const float32x4_t h = vaddq_f32(t, vdupq_n_f32(0.5f));
    int32x4_t i = vcvtq_s32_f32(h); /* toward zero */
    i = vaddq_s32(i, vreinterpretq_s32_u32(vcgtq_f32(vcvtq_f32_s32(i), h)));
    const uint32x4_t big = vcgeq_f32(vabsq_f32(t), vdupq_n_f32(8388608.0f));
    int32x4_t r = vbslq_s32(big, vcvtq_s32_f32(t), i);
    r = vbslq_s32(vcgeq_f32(t, vdupq_n_f32(1073741824.0f)), vdupq_n_s32(1 << 30), r);
    const uint32x4_t lo = vorrq_u32(vcleq_f32(t, vdupq_n_f32(-1073741824.0f)),
                                    vmvnq_u32(vceqq_f32(v, v)));
    return vbslq_s32(lo, vdupq_n_s32(-(1 << 30)), r);
}

static inline float32x4_t set4(float a, float b, float c, float d)
{
    float32x4_t v = vdupq_n_f32(a);
    v = vsetq_lane_f32(b, v, 1);
    v = vsetq_lane_f32(c, v, 2);
    return vsetq_lane_f32(d, v, 3);
}

void fm__project_neon(const fm__proj *pr, const float *lm3, const uint16_t *lm, const float *off,
                      int n, int32_t *xy)
{
    const float *R = pr->R, *T = pr->T;
    int p = 0;
    for (; p + 4 <= n; p += 4) {
        /* the gather, transposed in registers (offsets added as in the spec) */
        const float *s0 = lm3 + 3 * lm[p], *s1 = lm3 + 3 * lm[p + 1];
        const float *s2 = lm3 + 3 * lm[p + 2], *s3 = lm3 + 3 * lm[p + 3];
        const float *o = off + 3 * p;
        const float32x4_t q0 = vaddq_f32(set4(s0[0], s1[0], s2[0], s3[0]), set4(o[0], o[3], o[6], o[9]));
        const float32x4_t q1 = vaddq_f32(set4(s0[1], s1[1], s2[1], s3[1]), set4(o[1], o[4], o[7], o[10]));
        const float32x4_t q2 = vaddq_f32(set4(s0[2], s1[2], s2[2], s3[2]), set4(o[2], o[5], o[8], o[11]));
        /* multiplies and adds kept apart (vmulq, vaddq): never fused */
#define FM_ROW(r0, r1, r2, tt)                                                                      \
    vaddq_f32(vaddq_f32(vaddq_f32(vmulq_n_f32(q0, r0), vmulq_n_f32(q1, r1)), vmulq_n_f32(q2, r2)), \
              vdupq_n_f32(tt))
        const float32x4_t X = FM_ROW(R[0], R[1], R[2], T[0]);
        const float32x4_t Y = FM_ROW(R[3], R[4], R[5], T[1]);
        const float32x4_t Z = FM_ROW(R[6], R[7], R[8], T[2]);
#undef FM_ROW
        const uint32x4_t front = vcltq_f32(Z, vdupq_n_f32(-1e-6f));
        const float32x4_t inv = vdivq_f32(vdupq_n_f32(pr->focal), vnegq_f32(Z));
        const float32x4_t off_img = vdupq_n_f32(-1e9f);
        float32x4_t u = vaddq_f32(vdupq_n_f32(pr->cx), vmulq_f32(X, inv));
        float32x4_t v = vsubq_f32(vdupq_n_f32(pr->cy), vmulq_f32(Y, inv));
        u = vbslq_f32(front, u, off_img);
        v = vbslq_f32(front, v, off_img);
        int32x4x2_t uv = {{to_fixed4(u), to_fixed4(v)}};
        vst2q_s32(xy + 2 * p, uv);
    }
    if (p < n)
        fm__project_c(pr, lm3, lm + p, off + 3 * p, n - p, xy + 2 * p);
}

/* (l0 + l1) + (l2 + l3) of the lanes of s: the pairwise add gives
 * l0 + l1 and l2 + l3, the scalar pairwise add their sum. */
static inline float sum4(float32x4_t s)
{
    return vpadds_f32(vget_low_f32(vpaddq_f32(s, s)));
}

/* Lanes s += (a - b)^2 of the 16 elements from i. */
static inline float32x4_t sqdist16(const float *a, const float *b, int i, float32x4_t s)
{
    for (int j = i; j < i + 16; j += 4) {
        const float32x4_t e = vsubq_f32(vld1q_f32(a + j), vld1q_f32(b + j));
        s = vaddq_f32(s, vmulq_f32(e, e));
    }
    return s;
}

/* Row r from element i on (its lanes so far in s): the early leave every 16
 * elements (kernels.h), the rest of the distance, the insertion. */
static inline void nearest_finish(const float *a, const float *b, int i, int n, float32x4_t s, int r,
                                  int L, int *cnt, int *idx, float *dist)
{
    while (i < n) {
        if (*cnt == L && !(sum4(s) < dist[L - 1]))
            return;
        if (n - i >= 16) {
            s = sqdist16(a, b, i, s);
            i += 16;
            continue;
        }
        for (; i < n; i += 4) {
            const float32x4_t e = vsubq_f32(vld1q_f32(a + i), vld1q_f32(b + i));
            s = vaddq_f32(s, vmulq_f32(e, e));
        }
    }
    fm__nearest_insert(sum4(s), r, L, cnt, idx, dist);
}

/* The search of kernels.h four rows at a time: their first 16 elements as
 * four independent add chains (no list is needed for them), then each row's
 * check, rest and insertion in row order (row r + 1 sees row r's insertion). */
int fm__nearest_neon(const float *a, const float *rows, int stride, int n, int n_rows, int L,
                     int *idx, float *dist)
{
    const float32x4_t z = vdupq_n_f32(0);
    int cnt = 0, r = 0;
    for (; n >= 16 && r + 4 <= n_rows; r += 4) {
        const float *b0 = rows + (size_t)r * (size_t)stride, *b1 = b0 + stride;
        const float *b2 = b1 + stride, *b3 = b2 + stride;
        const float32x4_t s0 = sqdist16(a, b0, 0, z), s1 = sqdist16(a, b1, 0, z);
        const float32x4_t s2 = sqdist16(a, b2, 0, z), s3 = sqdist16(a, b3, 0, z);
        nearest_finish(a, b0, 16, n, s0, r, L, &cnt, idx, dist);
        nearest_finish(a, b1, 16, n, s1, r + 1, L, &cnt, idx, dist);
        nearest_finish(a, b2, 16, n, s2, r + 2, L, &cnt, idx, dist);
        nearest_finish(a, b3, 16, n, s3, r + 3, L, &cnt, idx, dist);
    }
    for (; r < n_rows; r++)
        nearest_finish(a, rows + (size_t)r * (size_t)stride, 0, n, z, r, L, &cnt, idx, dist);
    return cnt;
}

/* bound() of kernels.h for 4 integral floats: clamped to +-2^30 (exact
 * floats), converted (exact), NaN to 0 (FCVTZS gives 0 for NaN too; the mask
 * says so explicitly). */
static inline int32x4_t bound4(float32x4_t q)
{
    const float32x4_t lim = vdupq_n_f32(1073741824.0f);
    const int32x4_t v = vcvtq_s32_f32(vminq_f32(vmaxq_f32(q, vnegq_f32(lim)), lim));
    return vandq_s32(v, vreinterpretq_s32_u32(vceqq_f32(q, q)));
}

/* fm__bounds_c, 4 dimensions at a time: FDIV, FRINTP (ceil) and FRINTM
 * (floor) give the IEEE results of the scalar division, ceilf and floorf. */
void fm__bounds_neon(const float *x, const float *unit, int n, int32_t *lo, int32_t *hi)
{
    const float32x4_t one = vdupq_n_f32(1.0f);
    int d = 0;
    for (; d + 4 <= n; d += 4) {
        const float32x4_t xv = vld1q_f32(x + d), u = vld1q_f32(unit + d);
        const int32x4_t l = bound4(vrndpq_f32(vdivq_f32(vnegq_f32(xv), u)));
        const int32x4_t h = bound4(vrndmq_f32(vdivq_f32(vsubq_f32(one, xv), u)));
        vst1q_s32(lo + d, l);
        vst1q_s32(hi + d, vmaxq_s32(h, l));
    }
    if (d < n)
        fm__bounds_c(x + d, unit + d, n - d, lo + d, hi + d);
}

/* fm__lmproj_c, 4 landmarks at a time: one de-interleaving load of their 12
 * floats (nothing read past the last landmark), geometry.c's quaternion
 * rotation, translation and projection with the operands in its order
 * (multiplies and adds apart: never fused), one interleaving store. */
void fm__lmproj_neon(const fm__rigid *r, const fm__camera *cam, const float *lm3, int n, float *xy)
{
    const float32x4_t w = vdupq_n_f32(r->rot[0]), vx = vdupq_n_f32(r->rot[1]);
    const float32x4_t vy = vdupq_n_f32(r->rot[2]), vz = vdupq_n_f32(r->rot[3]);
    const float32x4_t two = vdupq_n_f32(2.0f), nan = vdupq_n_f32(NAN);
    int k = 0;
    for (; k + 4 <= n; k += 4) {
        const float32x4x3_t p = vld3q_f32(lm3 + 3 * k);
        const float32x4_t px = p.val[0], py = p.val[1], pz = p.val[2];
        /* every operand in the order of fm__quat_rotate (the NaN it returns) */
#define FM_CROSS(a, b, c, d) vsubq_f32(vmulq_f32(a, b), vmulq_f32(c, d))
        const float32x4_t cx = FM_CROSS(vy, pz, vz, py), cy = FM_CROSS(vz, px, vx, pz);
        const float32x4_t cz = FM_CROSS(vx, py, vy, px);
        const float32x4_t ccx = FM_CROSS(vy, cz, vz, cy), ccy = FM_CROSS(vz, cx, vx, cz);
        const float32x4_t ccz = FM_CROSS(vx, cy, vy, cx);
#undef FM_CROSS
#define FM_ROT(q, c, cc, t) \
    vaddq_f32(vaddq_f32(q, vmulq_f32(two, vaddq_f32(vmulq_f32(w, c), cc))), vdupq_n_f32(t))
        const float32x4_t X = FM_ROT(px, cx, ccx, r->trans[0]);
        const float32x4_t Y = FM_ROT(py, cy, ccy, r->trans[1]);
        const float32x4_t Z = FM_ROT(pz, cz, ccz, r->trans[2]);
#undef FM_ROT
        const uint32x4_t front = vcltq_f32(Z, vdupq_n_f32(-1e-6f));
        const float32x4_t s = vdivq_f32(vdupq_n_f32(cam->focal), vnegq_f32(Z));
        float32x4x2_t uv;
        uv.val[0] = vbslq_f32(front, vaddq_f32(vdupq_n_f32(cam->cx), vmulq_f32(s, X)), nan);
        uv.val[1] = vbslq_f32(front, vsubq_f32(vdupq_n_f32(cam->cy), vmulq_f32(s, Y)), nan);
        vst2q_f32(xy + 2 * k, uv);
    }
    if (k < n)
        fm__lmproj_c(r, cam, lm3 + 3 * k, n - k, xy + 2 * k);
}

/* fm__hist_normalize_c: the two 16-bit histograms of fm__hist_count2, the
 * table in 8-lane blocks (inclusive count c, r = 2 c - hist = 2 less +
 * hist, the spec's 32-bit multiply, round and shift), then the lookup of 16
 * pixels at a time from the 256-byte table in four 64-byte TBL / TBX steps
 * (an index past a part's 64 bytes leaves the lane as it was). */
void fm__hist_normalize_neon(const uint8_t *in, int n, uint8_t *out)
{
    uint16_t h[2][256];
    uint8_t lut[256];
    const uint16x8_t zero16 = vdupq_n_u16(0);
    fm__hist_count2(in, n, h);
    const uint32_t un = (uint32_t)n;
    const uint32_t m = (255u * (1u << 24) + un) / (2u * un);
    const uint32x4_t round = vdupq_n_u32(1u << 23);
    uint16x8_t carry = zero16;
    for (int v = 0; v < 256; v += 8) {
        const uint16x8_t hv = vaddq_u16(vld1q_u16(h[0] + v), vld1q_u16(h[1] + v));
        /* inclusive prefix of the 8 lanes (c <= n fits 16 bits) */
        uint16x8_t c = vaddq_u16(hv, vextq_u16(zero16, hv, 7));
        c = vaddq_u16(c, vextq_u16(zero16, c, 6));
        c = vaddq_u16(c, vextq_u16(zero16, c, 4));
        c = vaddq_u16(c, carry);
        carry = vdupq_laneq_u16(c, 7);
        const uint32x4_t r0 = vsubq_u32(vshll_n_u16(vget_low_u16(c), 1), vmovl_u16(vget_low_u16(hv)));
        const uint32x4_t r1 = vsubq_u32(vshll_high_n_u16(c, 1), vmovl_high_u16(hv));
        const uint32x4_t q0 = vshrq_n_u32(vaddq_u32(vmulq_n_u32(r0, m), round), 24);
        const uint32x4_t q1 = vshrq_n_u32(vaddq_u32(vmulq_n_u32(r1, m), round), 24);
        vst1_u8(lut + v, vmovn_u16(vcombine_u16(vmovn_u32(q0), vmovn_u32(q1))));
    }
    uint8x16x4_t t[4];
    for (int p = 0; p < 4; p++)
        for (int j = 0; j < 4; j++)
            t[p].val[j] = vld1q_u8(lut + 64 * p + 16 * j);
    const uint8x16_t step = vdupq_n_u8(64);
    int i = 0;
    for (; i + 16 <= n; i += 16) {
        uint8x16_t x = vld1q_u8(in + i);
        uint8x16_t o = vqtbl4q_u8(t[0], x);
        x = vsubq_u8(x, step);
        o = vqtbx4q_u8(o, t[1], x);
        x = vsubq_u8(x, step);
        o = vqtbx4q_u8(o, t[2], x);
        x = vsubq_u8(x, step);
        o = vqtbx4q_u8(o, t[3], x);
        vst1q_u8(out + i, o);
    }
    for (; i < n; i++)
        out[i] = lut[in[i]];
}

/* The samples of 8 tests in 16-bit lanes: lane j is v[idx[2 j]] (one byte
 * load into the low byte of the lane; the high bytes stay 0). */
static inline int16x8_t gather_tests8(const uint8_t *v, const uint16_t *idx)
{
    uint8x16_t r = vdupq_n_u8(0);
    r = vld1q_lane_u8(v + idx[0], r, 0);
    r = vld1q_lane_u8(v + idx[2], r, 2);
    r = vld1q_lane_u8(v + idx[4], r, 4);
    r = vld1q_lane_u8(v + idx[6], r, 6);
    r = vld1q_lane_u8(v + idx[8], r, 8);
    r = vld1q_lane_u8(v + idx[10], r, 10);
    r = vld1q_lane_u8(v + idx[12], r, 12);
    r = vld1q_lane_u8(v + idx[14], r, 14);
    return vreinterpretq_s16_u8(r);
}

/* The bits of 8 tests (flat order): v[a] - v[b] > th in 16-bit lanes, the
 * masks weighted 1, 2, .., 128 and summed across the lanes. */
static inline unsigned tests8(const uint8_t *v, const uint16_t *pairs, const int16_t *th)
{
    static const uint16_t w[8] = {1, 2, 4, 8, 16, 32, 64, 128};
    const int16x8_t d = vsubq_s16(gather_tests8(v, pairs), gather_tests8(v, pairs + 1));
    return vaddvq_u16(vandq_u16(vcgtq_s16(d, vld1q_s16(th)), vld1q_u16(w)));
}

void fm__fern_bins_neon(const uint8_t *v, const uint16_t *pairs, const int16_t *th, int n, int depth,
                        uint16_t *bin)
{
    fm__fern_bins_chunks(v, pairs, th, n, depth, bin, tests8);
}
