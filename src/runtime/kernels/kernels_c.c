/* kernels_c.c - scalar reference kernels and the per-instance dispatcher. */
#include <math.h>

#include "kernels.h"

void fm__accumulate_c(int32_t *acc, const int16_t *row, int dim_pad, int n_clamp,
                      const int32_t *lo, const int32_t *hi)
{
    for (int d = 0; d < dim_pad; d++)
        acc[d] += row[d];
    for (int d = 0; d < n_clamp; d++) {
        int32_t v = acc[d];
        v = v < lo[d] ? lo[d] : v;
        acc[d] = v > hi[d] ? hi[d] : v;
    }
}

void fm__accumulate_rows8_c(int32_t *acc, const int8_t *const *rows, const uint8_t *lshift,
                            int n_rows, int dim_pad, int n_clamp, const int32_t *lo,
                            const int32_t *hi)
{
    for (int k = 0; k < n_rows; k++) {
        const int8_t *row = rows[k];
        for (int d = 0; d < dim_pad; d++)
            acc[d] += (int32_t)row[d] * (1 << lshift[k]);
        for (int d = 0; d < n_clamp; d++) {
            int32_t v = acc[d];
            v = v < lo[d] ? lo[d] : v;
            acc[d] = v > hi[d] ? hi[d] : v;
        }
    }
}

void fm__blend_c(float *out, const float *b0, const float *deltas, int stride, const int *idx,
                 const float *coef, int n_nz, int n)
{
    for (int i = 0; i < n; i++)
        out[i] = b0[i];
    for (int k = 0; k < n_nz; k++) {
        const float *d = deltas + (size_t)idx[k] * (size_t)stride;
        const float c = coef[k];
        for (int i = 0; i < n; i++) {
            float p = c * d[i];
            out[i] += p;
        }
    }
}

void fm__project_c(const fm__proj *pr, const float *lm3, const uint16_t *lm, const float *off,
                   int n, int32_t *xy)
{
    const float *R = pr->R, *T = pr->T;
    for (int p = 0; p < n; p++) {
        const float *s = lm3 + 3 * lm[p];
        const float *o = off + 3 * p;
        float q0 = s[0] + o[0], q1 = s[1] + o[1], q2 = s[2] + o[2];
        float X = R[0] * q0 + R[1] * q1 + R[2] * q2 + T[0];
        float Y = R[3] * q0 + R[4] * q1 + R[5] * q2 + T[1];
        float Z = R[6] * q0 + R[7] * q1 + R[8] * q2 + T[2];
        float u = -1e9f, v = -1e9f;
        if (Z < -1e-6f) {
            float inv = pr->focal / -Z;
            u = pr->cx + X * inv;
            v = pr->cy - Y * inv;
        }
        xy[2 * p] = fm__to_fixed_inline(u);
        xy[2 * p + 1] = fm__to_fixed_inline(v);
    }
}

float fm__sqdist_c(const float *a, const float *b, int n)
{
    float s[4] = {0, 0, 0, 0};
    for (int i = 0; i < n; i += 4)
        for (int j = 0; j < 4; j++) {
            float e = a[i + j] - b[i + j];
            float e2 = e * e;
            s[j] += e2;
        }
    return (s[0] + s[1]) + (s[2] + s[3]);
}

static int32_t clamp_bound(float v)
{
    if (v != v)
        return 0;
    if (v > 1073741824.0f)
        return 1073741824;
    if (v < -1073741824.0f)
        return -1073741824;
    return (int32_t)v;
}

void fm__bounds_c(const float *x, const float *unit, int n, int32_t *lo, int32_t *hi)
{
    for (int d = 0; d < n; d++) {
        lo[d] = clamp_bound(ceilf(-x[d] / unit[d]));
        hi[d] = clamp_bound(floorf((1.0f - x[d]) / unit[d]));
        if (hi[d] < lo[d])
            hi[d] = lo[d];
    }
}

void fm__lmproj_c(const fm__rigid *r, const fm__camera *cam, const float *lm3, int n, float *xy)
{
    for (int k = 0; k < n; k++) {
        float p[3], uv[2];
        fm__rigid_apply(r, lm3 + 3 * k, p);
        if (fm__project(cam, p, uv)) {
            xy[2 * k] = uv[0];
            xy[2 * k + 1] = uv[1];
        } else {
            xy[2 * k] = xy[2 * k + 1] = NAN;
        }
    }
}

void fm__fern_bins_c(const uint8_t *v, const uint16_t *pairs, const int16_t *th, int n, int depth,
                     uint16_t *bin)
{
    for (int k = 0; k < n; k++) {
        const uint16_t *p = pairs + (size_t)k * (size_t)depth * 2;
        const int16_t *t = th + (size_t)k * (size_t)depth;
        int b = 0;
        for (int f = 0; f < depth; f++) {
            int diff = (int)v[p[2 * f]] - (int)v[p[2 * f + 1]];
            b |= (diff > t[f]) << f;
        }
        bin[k] = (uint16_t)b;
    }
}

/* The search with the early leave of kernels.h: four lanes, one check per
 * 16 elements (a cache line of the row). */
int fm__nearest_c(const float *a, const float *rows, int stride, int n, int n_rows, int L, int *idx,
                  float *dist)
{
    int cnt = 0;
    for (int r = 0; r < n_rows; r++) {
        const float *b = rows + (size_t)r * (size_t)stride;
        float s[4] = {0, 0, 0, 0};
        int i = 0, left = 0;
        while (i < n) {
            const int end = n - i > 16 ? i + 16 : n;
            for (; i < end; i += 4)
                for (int j = 0; j < 4; j++) {
                    float e = a[i + j] - b[i + j];
                    float e2 = e * e;
                    s[j] += e2;
                }
            if (i < n && cnt == L && !((s[0] + s[1]) + (s[2] + s[3]) < dist[L - 1])) {
                left = 1;
                break;
            }
        }
        if (!left)
            fm__nearest_insert((s[0] + s[1]) + (s[2] + s[3]), r, L, &cnt, idx, dist);
    }
    return cnt;
}

#if !defined(FM_NO_SIMD) && (defined(__x86_64__) || defined(__i386__))
#define FM_HAVE_X86 1
#if defined(__GNUC__)
#include <cpuid.h>
#endif
/* CPUID leaf 1, EDX bit 26: SSE2 (always there on x86-64). */
static int cpu_has_sse2(void)
{
#if defined(__x86_64__)
    return 1;
#elif defined(__GNUC__)
    unsigned a, b, c, d;
    if (!__get_cpuid(1, &a, &b, &c, &d))
        return 0;
    return (d >> 26) & 1u;
#else
    return 0;
#endif
}
/* CPUID leaf 1, ECX bit: 9 SSSE3 (Atom Bonnell has it, not SSE4.1), 19 SSE4.1. */
static int cpu_has_ecx1(unsigned bit)
{
#if defined(__GNUC__)
    unsigned a, b, c, d;
    if (!__get_cpuid(1, &a, &b, &c, &d))
        return 0;
    return (c >> bit) & 1u;
#else
    (void)bit;
    return 0;
#endif
}

/* AVX2: CPUID leaf 7 EBX bit 5, and the OS saves the YMM state (leaf 1 ECX
 * bit 27 OSXSAVE, XCR0 bits 1 and 2). */
static int cpu_has_avx2(void)
{
#if defined(__GNUC__)
    unsigned a, b, c, d;
    if (!__get_cpuid(1, &a, &b, &c, &d) || !((c >> 27) & 1u))
        return 0;
    unsigned lo, hi;
    __asm__ volatile("xgetbv" : "=a"(lo), "=d"(hi) : "c"(0));
    (void)hi;
    if ((lo & 6u) != 6u)
        return 0;
    if (!__get_cpuid_count(7, 0, &a, &b, &c, &d))
        return 0;
    return (b >> 5) & 1u;
#else
    return 0;
#endif
}
#endif

#if !defined(FM_NO_SIMD) && defined(__aarch64__)
#define FM_HAVE_NEON 1 /* Advanced SIMD is mandatory on AArch64 */
#endif

int fm__kernels_max_level(void)
{
#if defined(FM_HAVE_X86)
    if (!cpu_has_sse2())
        return 0;
    if (!cpu_has_ecx1(9))
        return 1;
    if (!cpu_has_ecx1(19))
        return 2;
    return cpu_has_avx2() ? 4 : 3;
#elif defined(FM_HAVE_NEON)
    return 1;
#else
    return 0;
#endif
}

void fm__kernels_init_level(fm__kernels *k, int level)
{
    k->sample = fm__sample_bilinear_c;
    k->hist = fm__hist_normalize_c;
    k->accumulate = fm__accumulate_c;
    k->accumulate_rows8 = fm__accumulate_rows8_c;
    k->blend = fm__blend_c;
    k->sqdist = fm__sqdist_c;
    k->project = fm__project_c;
    k->nearest = fm__nearest_c;
    k->bounds = fm__bounds_c;
    k->lmproj = fm__lmproj_c;
    k->fern_bins = fm__fern_bins_c;
    k->project_name = k->nearest_name = k->bounds_name = k->lmproj_name = k->bins_name = "c";
    k->sample_name = k->hist_name = k->accumulate_name = k->rows8_name = "c";
    k->blend_name = k->sqdist_name = "c";
    if (level > fm__kernels_max_level())
        level = fm__kernels_max_level();
#if defined(FM_HAVE_X86)
    if (level >= 1) {
        k->sample = fm__sample_bilinear_sse2;
        k->accumulate = fm__accumulate_sse2;
        k->accumulate_rows8 = fm__accumulate_rows8_sse2;
        k->blend = fm__blend_sse2;
        k->sqdist = fm__sqdist_sse2;
        k->project = fm__project_sse2;
        k->nearest = fm__nearest_sse2;
        k->accumulate_rows8 = fm__accumulate_rows8_shift_sse2;
        k->hist = fm__hist_normalize_sse2;
        k->bounds = fm__bounds_sse2;
        k->lmproj = fm__lmproj_sse2;
        k->fern_bins = fm__fern_bins_sse2; /* every x86 level (AVX2 gathers were slower, docs/runtime.md) */
        k->project_name = k->nearest_name = k->hist_name = k->bounds_name = k->lmproj_name = "sse2";
        k->bins_name = "sse2";
        k->sample_name = k->accumulate_name = k->rows8_name = "sse2";
        k->blend_name = k->sqdist_name = "sse2";
    }
    if (level >= 2) {
        k->accumulate_rows8 = fm__accumulate_rows8_ssse3;
        k->rows8_name = "ssse3";
    }
    if (level >= 3) {
        k->accumulate_rows8 = fm__accumulate_rows8_sse41;
        k->rows8_name = "sse4.1";
    }
    if (level >= 4) {
        k->accumulate_rows8 = fm__accumulate_rows8_avx2;
        k->blend = fm__blend_avx2;
        k->project = fm__project_avx2;
        k->sample = fm__sample_bilinear_avx2;
        k->nearest = fm__nearest_avx2;
        k->hist = fm__hist_normalize_avx2;
        k->bounds = fm__bounds_avx2;
        k->lmproj = fm__lmproj_avx2;
        k->rows8_name = k->blend_name = k->project_name = k->sample_name = "avx2";
        k->nearest_name = k->hist_name = k->bounds_name = k->lmproj_name = "avx2";
    }
#elif defined(FM_HAVE_NEON)
    if (level >= 1) {
        k->sample = fm__sample_bilinear_neon;
        k->accumulate = fm__accumulate_neon;
        k->accumulate_rows8 = fm__accumulate_rows8_neon;
        k->blend = fm__blend_neon;
        k->sqdist = fm__sqdist_neon;
        k->project = fm__project_neon;
        k->nearest = fm__nearest_neon;
        k->bounds = fm__bounds_neon;
        k->lmproj = fm__lmproj_neon;
        k->hist = fm__hist_normalize_neon;
        k->fern_bins = fm__fern_bins_neon;
        k->project_name = k->nearest_name = k->bounds_name = k->lmproj_name = k->bins_name = "neon";
        k->hist_name = "neon";
        k->sample_name = k->accumulate_name = k->rows8_name = "neon";
        k->blend_name = k->sqdist_name = "neon";
    }
#endif
}

/* The architecture's ladder: public fm_kernels level -> internal level
 * (kernels.h), -1 for a level of another architecture. The ladder depends
 * on the target, not on FM_NO_SIMD (a scalar-only x86 build still accepts
 * an x86 cap and runs scalar). */
int fm__kernels_level_of(int level)
{
    if (level == FM_KERNELS_BEST)
        return fm__kernels_max_level();
    if (level == FM_KERNELS_SCALAR)
        return 0;
#if defined(__x86_64__) || defined(__i386__)
    if (level >= FM_KERNELS_SSE2 && level <= FM_KERNELS_AVX2)
        return level - FM_KERNELS_SSE2 + 1;
#elif defined(__aarch64__) || defined(__arm__)
    if (level == FM_KERNELS_NEON)
        return 1;
#endif
    return -1;
}

int fm__kernels_public_level(int internal)
{
    if (internal <= 0)
        return FM_KERNELS_SCALAR;
#if defined(__x86_64__) || defined(__i386__)
    return FM_KERNELS_SSE2 + internal - 1;
#else
    return FM_KERNELS_NEON;
#endif
}

void fm__kernels_init(fm__kernels *k, int force_scalar)
{
    fm__kernels_init_level(k, force_scalar ? 0 : fm__kernels_max_level());
}

int fm__kernels_simd_built(void)
{
#if defined(FM_HAVE_X86) || defined(FM_HAVE_NEON)
    return 1;
#else
    return 0;
#endif
}

/* ---- the public level API (fm.h) ---- */

static const char *const level_names[] = {"best", "scalar", "sse2", "ssse3", "sse4.1", "avx2", "neon"};

const char *fm_kernels_name(int level)
{
    return level >= 0 && level <= FM_KERNELS_NEON ? level_names[level] : NULL;
}

/* ASCII case-insensitive equality (the C locale's tolower would be I/O-free
 * too, but locale-dependent). */
static int name_eq(const char *a, const char *b)
{
    for (;; a++, b++) {
        char ca = *a >= 'A' && *a <= 'Z' ? (char)(*a - 'A' + 'a') : *a;
        if (ca != *b)
            return 0;
        if (!ca)
            return 1;
    }
}

fm_status fm_kernels_parse(const char *name, int *level)
{
    if (!name || !level)
        return FM_E_ARG;
    for (int i = 0; i <= FM_KERNELS_NEON; i++)
        if (name_eq(name, level_names[i])) {
            *level = i;
            return FM_OK;
        }
    if (name_eq(name, "sse41")) {
        *level = FM_KERNELS_SSE41;
        return FM_OK;
    }
    return FM_E_ARG;
}

int fm_kernels_best(void)
{
    return fm__kernels_public_level(fm__kernels_max_level());
}
