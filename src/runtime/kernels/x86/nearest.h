/*
 * nearest.h - the parts of the SSE2 and AVX2 nearest-shape searches that
 * work on one row in 4 lanes (SSE2 intrinsics; the spec and the early leave
 * are in kernels.h). Internal.
 */
#ifndef FM_X86_NEAREST_H
#define FM_X86_NEAREST_H

#include <emmintrin.h>

#include "../kernels.h"

/* (l0 + l1) + (l2 + l3) of the lanes of s (a + b == b + a exactly) */
static inline float fm__sum4(__m128 s)
{
    const __m128 t = _mm_add_ps(s, _mm_shuffle_ps(s, s, _MM_SHUFFLE(2, 3, 0, 1)));
    return _mm_cvtss_f32(_mm_add_ss(t, _mm_movehl_ps(t, t)));
}

/* Lanes s += (a - b)^2 of the 16 elements from i; unrolled (GCC -O2
 * kept the four steps a loop: its counter, compare and branch per step
 * were a third of the search's instructions). */
static inline __m128 fm__sqdist16(const float *a, const float *b, int i, __m128 s)
{
    FM__UNROLL8
    for (int j = i; j < i + 16; j += 4) {
        const __m128 e = _mm_sub_ps(_mm_load_ps(a + j), _mm_load_ps(b + j));
        s = _mm_add_ps(s, _mm_mul_ps(e, e));
    }
    return s;
}

/* Row r from element i on (its lanes so far in s): the early leave every
 * 16 elements, the rest of the distance, the insertion. */
static inline void fm__nearest_finish(const float *a, const float *b, int i, int n, __m128 s, int r,
                                      int L, int *cnt, int *idx, float *dist)
{
    while (i < n) {
        if (*cnt == L && !(fm__sum4(s) < dist[L - 1]))
            return;
        if (n - i >= 16) {
            s = fm__sqdist16(a, b, i, s);
            i += 16;
            continue;
        }
        for (; i < n; i += 4) {
            const __m128 e = _mm_sub_ps(_mm_load_ps(a + i), _mm_load_ps(b + i));
            s = _mm_add_ps(s, _mm_mul_ps(e, e));
        }
    }
    fm__nearest_insert(fm__sum4(s), r, L, cnt, idx, dist);
}

#endif /* FM_X86_NEAREST_H */
