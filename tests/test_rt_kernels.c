/* Check suite: every dispatched kernel equals the scalar specification byte
 * for byte on random inputs (runtime only; also run under qemu-aarch64 for
 * the NEON kernels). */
#include <check.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fm.h"
#include "runtime/kernels/kernels.h"
#include "runtime/sample.h"

static unsigned rng = 99;
static unsigned rnd(void)
{
    rng = rng * 1103515245u + 12345u;
    return (rng >> 8) & 0xffffffu;
}

START_TEST(test_dispatch_names)
{
    fm__kernels k;
    fm__kernels_init(&k, 1);
    ck_assert_str_eq(k.sample_name, "c");
    ck_assert_str_eq(k.accumulate_name, "c");
    ck_assert(k.sample == fm__sample_bilinear_c);
    fm__kernels_init(&k, 0);
    if (!fm__kernels_simd_built()) { /* make FM_NO_SIMD=1 */
        ck_assert_str_eq(k.sample_name, "c");
        ck_assert_str_eq(k.accumulate_name, "c");
        return;
    }
#if defined(__x86_64__)
    ck_assert_str_eq(k.accumulate_name, "sse2");
    ck_assert_str_eq(k.sample_name, fm__kernels_max_level() >= 4 ? "avx2" : "sse2");
    fm__kernels_init_level(&k, 1);
    ck_assert_str_eq(k.sample_name, "sse2");
    ck_assert_str_eq(k.project_name, "sse2");
    ck_assert_str_eq(k.bins_name, "sse2");
#elif defined(__aarch64__)
    /* every kernel has a NEON variant, dispatched (the tests below then
     * compare it with the spec); by name: an FM_NO_SIMD=1 build has no NEON
     * symbol to refer to */
    ck_assert_str_eq(k.sample_name, "neon");
    ck_assert_str_eq(k.accumulate_name, "neon");
    ck_assert_str_eq(k.rows8_name, "neon");
    ck_assert_str_eq(k.project_name, "neon");
    ck_assert_str_eq(k.blend_name, "neon");
    ck_assert_str_eq(k.sqdist_name, "neon");
    ck_assert_str_eq(k.nearest_name, "neon");
    ck_assert_str_eq(k.bounds_name, "neon");
    ck_assert_str_eq(k.lmproj_name, "neon");
    ck_assert_str_eq(k.hist_name, "neon");
    ck_assert_str_eq(k.bins_name, "neon");
#endif
}
END_TEST

START_TEST(test_sample_equal)
{
    for (int level = 1; level <= fm__kernels_max_level(); level++) {
    fm__kernels k;
    fm__kernels_init_level(&k, level);
    static uint8_t buf[4 * 32769];
    for (size_t i = 0; i < sizeof buf; i++)
        buf[i] = (uint8_t)rnd();
    for (int trial = 0; trial < 600; trial++) {
        fm_image im;
        im.width = 1 + (int)(rnd() % 60);
        im.height = 1 + (int)(rnd() % 60);
        im.pixel_step = 1 + (int)(rnd() % 3);
        im.stride = (ptrdiff_t)((im.width - 1) * im.pixel_step + 1 + (int)(rnd() % 5));
        if (trial % 10 == 9) { /* a stride of 2^15 or more: the SSE2 pairs' 32-bit product */
            im.height = 3 + (int)(rnd() % 2);
            im.pixel_step = 1;
            im.stride = 32766 + (ptrdiff_t)(rnd() % 4);
        }
        /* the last pixel is the last byte of the buffer (SANITIZE=1 sees a
         * read past it) */
        im.data = buf + sizeof buf - ((size_t)im.stride * (size_t)(im.height - 1) +
                                      (size_t)(im.width - 1) * (size_t)im.pixel_step + 1);
        ck_assert_int_eq(fm_image_check(&im), FM_OK);
        int n = (int)(rnd() % 41);
        int32_t xy[2 * 40];
        for (int i = 0; i < 2 * n; i++) {
            int lim = ((i & 1) ? im.height : im.width) * 256;
            unsigned r = rnd() % 8;
            if (r == 0)
                xy[i] = -(int32_t)(rnd() % 100000); /* off the top / left */
            else if (r == 1)
                xy[i] = lim + (int32_t)(rnd() % 100000); /* off the bottom / right */
            else if (r == 2)
                xy[i] = (rnd() & 1) ? (1 << 30) : -(1 << 30);
            else if (r == 3) /* the last column / row and just before it */
                xy[i] = lim - 256 - (int32_t)(rnd() % 3) * (int32_t)(rnd() % 200);
            else
                xy[i] = (int32_t)(rnd() % (unsigned)lim);
        }
        uint8_t a[40], b[40];
        memset(a, 0xAA, sizeof a);
        memset(b, 0x55, sizeof b);
        fm__sample_bilinear_c(&im, xy, n, a);
        k.sample(&im, xy, n, b);
        ck_assert_msg(memcmp(a, b, (size_t)n) == 0, "trial %d: %s differs from c", trial, k.sample_name);
    }
    }
}
END_TEST

START_TEST(test_accumulate_equal)
{
    fm__kernels k;
    fm__kernels_init(&k, 0);
    for (int trial = 0; trial < 500; trial++) {
        int dim_pad = 8 * (1 + (int)(rnd() % 9));
        int n_clamp = (int)(rnd() % (unsigned)(dim_pad + 1));
        int16_t row[72] __attribute__((aligned(16)));
        int32_t a[72], b[72], lo[72], hi[72];
        for (int d = 0; d < dim_pad; d++) {
            row[d] = (int16_t)((int)(rnd() & 0xffff) - 32768);
            a[d] = b[d] = (int32_t)(rnd() % 2000000) - 1000000;
            lo[d] = (int32_t)(rnd() % 100000) - 200000;
            hi[d] = lo[d] + (int32_t)(rnd() % 400000);
            if (rnd() % 10 == 0)
                hi[d] = lo[d] - 5; /* degenerate bounds: both give hi */
        }
        fm__accumulate_c(a, row, dim_pad, n_clamp, lo, hi);
        k.accumulate(b, row, dim_pad, n_clamp, lo, hi);
        ck_assert_msg(memcmp(a, b, (size_t)dim_pad * sizeof(int32_t)) == 0,
                      "trial %d (dim_pad %d, n_clamp %d): %s differs", trial, dim_pad, n_clamp,
                      k.accumulate_name);
    }
}
END_TEST

START_TEST(test_rows8_equal)
{
    for (int level = 1; level <= fm__kernels_max_level(); level++) {
    fm__kernels k;
    fm__kernels_init_level(&k, level);
    static int8_t pool[64 * 80];
    for (size_t i = 0; i < sizeof pool; i++)
        pool[i] = (int8_t)((int)(rnd() & 0xff) - 128);
    for (int trial = 0; trial < 600; trial++) {
        int dim_pad = 8 * (1 + (int)(rnd() % 9));
        int n_clamp = (int)(rnd() % (unsigned)(dim_pad + 1));
        /* mostly a few rows; every 50th trial past 1023 rows, where
         * rows8_offset.h sums the shifts (and falls back when the reach
         * passes 2^24: shifts mostly 7 on odd ones, 0 on even ones) */
        int n_rows = trial % 50 == 49 ? 1024 + (int)(rnd() % 200) : (int)(rnd() % 64);
        static const int8_t *rows[1224];
        static uint8_t sh[1224];
        for (int r = 0; r < n_rows; r++) {
            /* any alignment, the 2 bytes before a row readable (the SSSE3
             * loads, fm__accumulate_rows8_fn); now and then a row at
             * either end of the pool */
            rows[r] = pool + 2 + rnd() % (sizeof pool - 82);
            if (rnd() % 20 == 0)
                rows[r] = rnd() & 1 ? pool + 2 : pool + sizeof pool - 72;
            sh[r] = (uint8_t)(rnd() % 8);
            if (n_rows >= 1024)
                sh[r] = (uint8_t)(rnd() % 16 ? 7u * (unsigned)(trial / 50 % 2) : rnd() % 8);
        }
        int32_t a[72], b[72], lo[72], hi[72];
        /* the tracker's case (every other trial): acc inside its bounds, at
         * distances from none to past what the rows can reach (so the
         * shifted-bound kernels of rows8_offset.h take each of their cases,
         * and fall back past 2^24), sometimes acc on a bound or lo == hi */
        const int inside = trial & 1;
        for (int d = 0; d < dim_pad; d++) {
            a[d] = b[d] = (int32_t)(rnd() % 200000) - 100000;
            lo[d] = (int32_t)(rnd() % 100000) - 120000;
            hi[d] = lo[d] + (int32_t)(rnd() % 200000);
            if (rnd() % 10 == 0)
                hi[d] = lo[d] - 5; /* degenerate bounds: both give hi */
            if (inside) {
                static const int32_t span[4] = {0, 3000, 300000, 20000000};
                const int32_t dl = (int32_t)(rnd() % (unsigned)(span[rnd() % 4] + 1));
                const int32_t dh = (int32_t)(rnd() % (unsigned)(span[rnd() % 4] + 1));
                a[d] = b[d] = (int32_t)(rnd() % 2000000) - 1000000;
                lo[d] = a[d] - dl;
                hi[d] = a[d] + dh;
            }
        }
        fm__accumulate_rows8_c(a, rows, sh, n_rows, dim_pad, n_clamp, lo, hi);
        k.accumulate_rows8(b, rows, sh, n_rows, dim_pad, n_clamp, lo, hi);
        ck_assert_msg(memcmp(a, b, (size_t)dim_pad * sizeof(int32_t)) == 0,
                      "trial %d (dim_pad %d, n_clamp %d, rows %d): %s differs", trial, dim_pad,
                      n_clamp, n_rows, k.rows8_name);
    }
    }
}
END_TEST

/* A basis stage's update (track.c basis_update): the K ferns' coefficient
 * rows (rank entries padded to a multiple of 8) summed by accumulate_rows8
 * without a clamp (n_clamp 0), converted to float, then expanded by the
 * blend kernel over dim_pad floats (out = x + sum_j basis[j] c[j], in
 * order). Every level gives the scalar bytes. */
START_TEST(test_basis_stage_equal)
{
    static int8_t pool[8 * 1024];
    static float basis[72 * 72] __attribute__((aligned(16)));
    for (size_t i = 0; i < sizeof pool; i++)
        pool[i] = (int8_t)((int)(rnd() & 0xff) - 128);
    for (int level = 1; level <= fm__kernels_max_level(); level++) {
        fm__kernels k;
        fm__kernels_init_level(&k, level);
        for (int trial = 0; trial < 300; trial++) {
            const int dim = 1 + (int)(rnd() % 71), dim_pad = (dim + 7) & ~7;
            const int rank = 1 + (int)(rnd() % (unsigned)dim), row_len = (rank + 7) & ~7;
            /* the paper's 200 ferns mostly; now and then past 1023 rows */
            const int n_rows = trial % 40 == 39 ? 1024 + (int)(rnd() % 100) : (int)(rnd() % 260);
            static const int8_t *rows[1124];
            static uint8_t sh[1124];
            for (int r = 0; r < n_rows; r++) {
                rows[r] = pool + 2 + rnd() % (sizeof pool - 2 - 72);
                sh[r] = (uint8_t)(rnd() % 8);
            }
            for (int j = 0; j < rank; j++)
                for (int d = 0; d < dim_pad; d++)
                    basis[(size_t)j * dim_pad + d] =
                        d < dim ? ((float)(int)(rnd() % 20001) - 10000.0f) * 1e-9f : 0.0f;
            float x[72] __attribute__((aligned(16)));
            for (int d = 0; d < dim_pad; d++)
                x[d] = d < dim ? ((float)(int)(rnd() % 2001) - 1000.0f) * 1e-3f : 0.0f;
            int32_t acc[2][72], unused[72] = {0};
            float out[2][72] __attribute__((aligned(16)));
            int idx[72];
            for (int v = 0; v < 2; v++) { /* 0: the spec, 1: the level's kernels */
                float coef[72];
                memset(acc[v], 0, sizeof acc[v]);
                if (v == 0)
                    fm__accumulate_rows8_c(acc[v], rows, sh, n_rows, row_len, 0, unused, unused);
                else
                    k.accumulate_rows8(acc[v], rows, sh, n_rows, row_len, 0, unused, unused);
                for (int j = 0; j < rank; j++) {
                    idx[j] = j;
                    coef[j] = (float)acc[v][j];
                }
                (v == 0 ? fm__blend_c : k.blend)(out[v], x, basis, dim_pad, idx, coef, rank, dim_pad);
            }
            ck_assert_msg(memcmp(acc[0], acc[1], (size_t)row_len * sizeof(int32_t)) == 0,
                          "trial %d (rank %d, rows %d): %s sums differ", trial, rank, n_rows,
                          k.rows8_name);
            ck_assert_msg(memcmp(out[0], out[1], (size_t)dim_pad * sizeof(float)) == 0,
                          "trial %d (dim %d, rank %d): %s expansion differs", trial, dim, rank,
                          k.blend_name);
        }
    }
}
END_TEST

START_TEST(test_fern_bins_equal)
{
    static uint8_t vbuf[1025];
    static uint16_t pairs[2 * 8 * 70];
    static int16_t th[8 * 70];
    for (int level = 1; level <= fm__kernels_max_level(); level++) {
        fm__kernels k;
        fm__kernels_init_level(&k, level);
        for (int trial = 0; trial < 400; trial++) {
            const int np = 2 + (int)(rnd() % 1023), depth = 1 + (int)(rnd() % 8);
            const int n = (int)(rnd() % 70);
            /* the byte after the largest index is the buffer's last
             * (SANITIZE=1 sees a read past it) */
            uint8_t *v = vbuf + sizeof vbuf - 1 - np;
            for (int i = 0; i <= np; i++)
                v[i] = (uint8_t)rnd();
            for (int i = 0; i < n * depth; i++) {
                pairs[2 * i] = (uint16_t)(rnd() % (unsigned)np);
                pairs[2 * i + 1] = (uint16_t)(rnd() % (unsigned)np);
                if (rnd() % 8 == 0)
                    pairs[2 * i] = (uint16_t)(np - 1);
                const unsigned r = rnd() % 10;
                th[i] = (int16_t)(r == 0 ? 32767 : r == 1 ? -32768 : (int)(rnd() % 521) - 260);
                if (r == 2) /* at the difference itself */
                    th[i] = (int16_t)((int)v[pairs[2 * i]] - (int)v[pairs[2 * i + 1]]);
            }
            uint16_t a[70], b[70];
            memset(a, 0xAA, sizeof a);
            memset(b, 0x55, sizeof b);
            fm__fern_bins_c(v, pairs, th, n, depth, a);
            k.fern_bins(v, pairs, th, n, depth, b);
            ck_assert_msg(memcmp(a, b, (size_t)n * sizeof a[0]) == 0,
                          "trial %d (n %d, depth %d): bins=%s differs", trial, n, depth, k.bins_name);
        }
    }
}
END_TEST

START_TEST(test_hist_equal)
{
    static uint8_t in[65535], a[65535], b[65535];
    for (int level = 1; level <= fm__kernels_max_level(); level++) {
        fm__kernels k;
        fm__kernels_init_level(&k, level);
        for (int trial = 0; trial < 400; trial++) {
            /* mostly small n, some up to the limit 65535 (a 16-bit count) */
            int n = trial % 40 == 0 ? 65535 - (int)(rnd() % 3) * (int)(rnd() % 30000)
                                    : 1 + (int)(rnd() % 400);
            if (trial % 40 == 10 || trial % 40 == 30) /* the SSE2 16-bit table's limit */
                n = 32765 + (int)(rnd() % 5);
            int range = 1 + (int)(rnd() % 256), base = (int)(rnd() % (unsigned)(257 - range));
            for (int i = 0; i < n; i++)
                in[i] = (uint8_t)(base + (int)(rnd() % (unsigned)range));
            if (trial % 40 == 20 || trial % 40 == 30) /* one value: a count of n */
                memset(in, 255, (size_t)n);
            fm__hist_normalize_c(in, n, a);
            k.hist(in, n, b);
            ck_assert_msg(memcmp(a, b, (size_t)n) == 0, "trial %d (n %d): hist=%s differs", trial, n,
                          k.hist_name);
        }
    }
}
END_TEST

START_TEST(test_float_kernels_equal)
{
    for (int level = 1; level <= fm__kernels_max_level(); level++) {
    fm__kernels k;
    fm__kernels_init_level(&k, level);
    float a[256] __attribute__((aligned(16))), b[256] __attribute__((aligned(16)));
    float o1[256] __attribute__((aligned(16))), o2[256] __attribute__((aligned(16)));
    for (int trial = 0; trial < 300; trial++) {
        int n = 4 * (int)(rnd() % 64);
        for (int i = 0; i < n; i++) {
            a[i] = ((float)rnd() / 16777216.0f - 0.5f) * 100.0f;
            b[i] = ((float)rnd() / 16777216.0f - 0.5f) * 100.0f;
            o1[i] = o2[i] = ((float)rnd() / 16777216.0f - 0.5f) * 10.0f;
        }
        /* blend: 0..5 terms from a pool of 6 rows of stride 256 */
        static float pool[6 * 256] __attribute__((aligned(16)));
        for (int i = 0; i < 6 * 256; i++)
            pool[i] = ((float)rnd() / 16777216.0f - 0.5f) * 4.0f;
        int idx[5];
        float coef[5];
        int nz = (int)(rnd() % 6);
        for (int j = 0; j < nz; j++) {
            idx[j] = (int)(rnd() % 6);
            coef[j] = ((float)rnd() / 16777216.0f - 0.5f) * 3.0f;
        }
        fm__blend_c(o1, a, pool, 256, idx, coef, nz, n);
        k.blend(o2, a, pool, 256, idx, coef, nz, n);
        ck_assert_mem_eq(o1, o2, (size_t)n * sizeof(float));
        float d1 = fm__sqdist_c(a, b, n), d2 = k.sqdist(a, b, n);
        ck_assert_mem_eq(&d1, &d2, sizeof d1);
    }
    }
}
END_TEST

static float frand(float lo, float hi)
{
    return lo + (hi - lo) * (float)rnd() / 16777216.0f;
}

START_TEST(test_project_equal)
{
    for (int level = 1; level <= fm__kernels_max_level(); level++) {
        fm__kernels k;
        fm__kernels_init_level(&k, level);
        float lm3[3 * 40 + 1]; /* the SIMD variants read one float past a triple */
        float off[3 * 64];
        uint16_t lm[64];
        for (int trial = 0; trial < 300; trial++) {
            fm__proj pr;
            for (int i = 0; i < 9; i++)
                pr.R[i] = frand(-1, 1);
            pr.T[0] = frand(-20, 20);
            pr.T[1] = frand(-20, 20);
            pr.T[2] = frand(-80, 5); /* some points behind the camera */
            pr.focal = frand(100, 2000);
            pr.cx = frand(0, 640);
            pr.cy = frand(0, 480);
            for (int i = 0; i < 3 * 40 + 1; i++)
                lm3[i] = frand(-10, 10);
            if (trial % 7 == 0)
                lm3[rnd() % 120] = NAN;
            if (trial % 11 == 0)
                lm3[rnd() % 120] = 1e30f; /* saturation */
            int n = (int)(rnd() % 65);
            /* the offsets end where the array ends (SANITIZE=1 sees a read past) */
            float *o = off + 3 * (64 - n);
            for (int p = 0; p < n; p++) {
                lm[p] = (uint16_t)(rnd() % 40);
                for (int c = 0; c < 3; c++)
                    o[3 * p + c] = frand(-2, 2);
            }
            int32_t a[128], b[128];
            fm__project_c(&pr, lm3, lm, o, n, a);
            k.project(&pr, lm3, lm, o, n, b);
            ck_assert_msg(memcmp(a, b, (size_t)(2 * n) * sizeof(int32_t)) == 0,
                          "trial %d (n %d): %s differs from c", trial, n, k.project_name);
        }
    }
}
END_TEST

/* The L nearest rows, as the tracker searched before the kernel: the whole
 * distance of every row, then the insertion. */
static int nearest_ref(const float *a, const float *rows, int stride, int n, int n_rows, int L,
                       int *idx, float *dist)
{
    int cnt = 0;
    for (int i = 0; i < n_rows; i++) {
        float d = fm__sqdist_c(a, rows + (size_t)i * (size_t)stride, n);
        if (cnt == L && !(d < dist[L - 1]))
            continue;
        int j = cnt < L ? cnt++ : L - 1;
        while (j > 0 && dist[j - 1] > d) {
            dist[j] = dist[j - 1];
            idx[j] = idx[j - 1];
            j--;
        }
        dist[j] = d;
        idx[j] = i;
    }
    return cnt;
}

START_TEST(test_nearest_equal)
{
    static float rows[300 * 72] __attribute__((aligned(16)));
    float a[68] __attribute__((aligned(16)));
    for (int level = 0; level <= fm__kernels_max_level(); level++) {
        fm__kernels k;
        fm__kernels_init_level(&k, level);
        for (int trial = 0; trial < 200; trial++) {
            const int n = 4 * (1 + (int)(rnd() % 17)), stride = n + 4 * (int)(rnd() % 2);
            const int n_rows = (int)(rnd() % 300), L = 1 + (int)(rnd() % 15);
            /* rows near a in their first elements and far in the rest
             * (the early leave must not skip those), copies (ties), a NaN */
            for (int i = 0; i < n; i++)
                a[i] = frand(-5, 5);
            const float *prev = NULL;
            for (int r = 0; r < n_rows; r++) {
                float *b = rows + (size_t)r * (size_t)stride;
                const int kind = (int)(rnd() % 4);
                if (kind == 0 && prev) {
                    for (int i = 0; i < n; i++)
                        b[i] = prev[i];
                    prev = b;
                    continue;
                }
                prev = b;
                for (int i = 0; i < n; i++)
                    b[i] = a[i] + (kind == 1 && i >= 16 ? frand(-8, 8) : frand(-1, 1) * (float)(kind + 1));
                if (rnd() % 50 == 0)
                    b[rnd() % (unsigned)n] = NAN;
            }
            int i1[16], i2[16];
            float d1[16], d2[16];
            int c1 = nearest_ref(a, rows, stride, n, n_rows, L, i1, d1);
            int c2 = k.nearest(a, rows, stride, n, n_rows, L, i2, d2);
            ck_assert_int_eq(c1, c2);
            ck_assert_msg(memcmp(i1, i2, (size_t)c1 * sizeof(int)) == 0 &&
                              memcmp(d1, d2, (size_t)c1 * sizeof(float)) == 0,
                          "trial %d (n %d, rows %d, L %d): nearest=%s differs", trial, n, n_rows, L,
                          k.nearest_name);
        }
    }
}
END_TEST

START_TEST(test_bounds_equal)
{
    for (int level = 1; level <= fm__kernels_max_level(); level++) {
        fm__kernels k;
        fm__kernels_init_level(&k, level);
        for (int trial = 0; trial < 300; trial++) {
            const int n = (int)(rnd() % 70);
            float x[70], unit[70];
            for (int d = 0; d < n; d++) {
                x[d] = frand(-0.5f, 1.5f);
                unit[d] = frand(1e-6f, 1e-2f);
                const unsigned r = rnd() % 16;
                if (r == 0)
                    unit[d] = frand(1e-12f, 1e-9f); /* past 2^30 */
                else if (r == 1)
                    unit[d] = 0.0f; /* +-inf, or NaN for x = 0 */
                else if (r == 2)
                    x[d] = (rnd() & 1) ? 0.0f : 1.0f;
                else if (r == 3)
                    x[d] = NAN;
                else if (r == 4)
                    unit[d] = -unit[d];
                else if (r == 5) /* quotients on an integer */
                    x[d] = (float)(int)(rnd() % 100) * unit[d];
            }
            int32_t l1[70], h1[70], l2[70], h2[70];
            fm__bounds_c(x, unit, n, l1, h1);
            k.bounds(x, unit, n, l2, h2);
            ck_assert_msg(memcmp(l1, l2, (size_t)n * sizeof(int32_t)) == 0 &&
                              memcmp(h1, h2, (size_t)n * sizeof(int32_t)) == 0,
                          "trial %d (n %d): bounds=%s differs", trial, n, k.bounds_name);
        }
    }
}
END_TEST

START_TEST(test_lmproj_equal)
{
    float lm3[3 * 80], a[160], b[160];
    for (int level = 1; level <= fm__kernels_max_level(); level++) {
        fm__kernels k;
        fm__kernels_init_level(&k, level);
        for (int trial = 0; trial < 300; trial++) {
            fm__rigid r;
            for (int i = 0; i < 4; i++)
                r.rot[i] = frand(-1, 1);
            if (trial % 2)
                fm__quat_normalize(r.rot);
            r.trans[0] = frand(-20, 20);
            r.trans[1] = frand(-20, 20);
            r.trans[2] = frand(-80, 5); /* some landmarks behind the camera */
            fm__camera cam;
            fm__camera_init(&cam, frand(100, 2000), 640, 480);
            const int n = 1 + (int)(rnd() % 80);
            /* the landmarks end where the array ends (SANITIZE=1 sees a read past) */
            float *p = lm3 + 3 * (80 - n);
            for (int i = 0; i < 3 * n; i++)
                p[i] = frand(-10, 10);
            if (trial % 7 == 0)
                p[rnd() % (unsigned)(3 * n)] = NAN;
            if (trial % 11 == 0)
                p[rnd() % (unsigned)(3 * n)] = 1e30f;
            fm__lmproj_c(&r, &cam, p, n, a);
            k.lmproj(&r, &cam, p, n, b);
            ck_assert_msg(memcmp(a, b, (size_t)(2 * n) * sizeof(float)) == 0,
                          "trial %d (n %d): lmproj=%s differs", trial, n, k.lmproj_name);
        }
    }
}
END_TEST

/* Points i = 0 .. n-1 at lm3[3 i] (lm[i] = i, offsets 0; the float read
 * past the last triple set to 0): k's projection against the spec's,
 * coordinate by coordinate. */
static void project_identity_equal(const fm__kernels *k, const fm__proj *pr, float *lm3, int n)
{
    float off[3 * 64];
    uint16_t lm[64];
    for (int i = 0; i < n; i++)
        lm[i] = (uint16_t)i;
    lm3[3 * n] = 0.0f;
    for (int i = 0; i < 3 * n; i++)
        off[i] = 0.0f;
    int32_t a[128], b[128];
    fm__project_c(pr, lm3, lm, off, n, a);
    k->project(pr, lm3, lm, off, n, b);
    for (int i = 0; i < 2 * n; i++)
        ck_assert_msg(a[i] == b[i], "n %d: project=%s, coordinate %d: %d, spec %d (x or y %.9g)", n,
                      k->project_name, i, b[i], a[i], (double)lm3[3 * (i / 2) + i % 2]);
}

/* Depths at the camera's threshold Z < -1e-6 (and just either side of it),
 * signed zeros, denormals, infinities and NaN, through the identity motion
 * (Z is the landmark's z exactly): the projection and the landmark
 * projection at every level against the spec. */
START_TEST(test_camera_edge_equal)
{
    const float zs[] = {-1e-6f, nextafterf(-1e-6f, -1.0f), nextafterf(-1e-6f, 0.0f), -0.0f, 0.0f,
                        1e-6f, -1e-30f, -1e-40f, -1.17549435e-38f, -1e30f, -INFINITY, NAN, -1.0f,
                        -60.0f, INFINITY, 1e-40f};
    const int nz = (int)(sizeof zs / sizeof zs[0]);
    float lm3[3 * 64 + 1];
    for (int level = 1; level <= fm__kernels_max_level(); level++) {
        fm__kernels k;
        fm__kernels_init_level(&k, level);
        for (int trial = 0; trial < 40; trial++) {
            const int n = 1 + (int)(rnd() % 64);
            for (int i = 0; i < n; i++) {
                const float xy_big = (rnd() % 8 == 0) ? 1e30f : 10.0f;
                lm3[3 * i] = frand(-1, 1) * xy_big;
                lm3[3 * i + 1] = (rnd() % 8 == 0) ? 1e-40f : frand(-10, 10);
                lm3[3 * i + 2] = zs[(i + trial) % nz];
            }
            fm__proj pr = {{1, 0, 0, 0, 1, 0, 0, 0, 1}, {0, 0, 0}, frand(100, 2000), 320, 240};
            project_identity_equal(&k, &pr, lm3, n);
            fm__rigid r = {{1, 0, 0, 0}, {0, 0, 0}};
            fm__camera cam;
            fm__camera_init(&cam, pr.focal, 640, 480);
            float u[128], v[128];
            fm__lmproj_c(&r, &cam, lm3, n, u);
            k.lmproj(&r, &cam, lm3, n, v);
            ck_assert_msg(memcmp(u, v, (size_t)(2 * n) * sizeof(float)) == 0,
                          "trial %d (n %d): lmproj=%s differs", trial, n, k.lmproj_name);
        }
    }
}
END_TEST

/* The fixed-point rounding of the projection at its edges: with R = I,
 * T = 0, focal 1, cx = cy = 0 and Z = -1, u = X and v = -Y exactly, so
 * the points put chosen floats straight into fm__to_fixed: the ends of
 * the round-half-up range (|256 u| near 2^23, where the spec stops adding
 * 0.5: odd integers there would round to even), sums 256 u + 0.5 that
 * round up to an integer, halves, the saturation at +-2^30, signed zeros,
 * denormals, infinities and NaN. */
START_TEST(test_project_fixed_edges)
{
    const float e23 = 8388608.0f / 256.0f, e30 = 1073741824.0f / 256.0f;
    const float t[] = {
        e23, -e23, nextafterf(e23, 0.0f), nextafterf(-e23, 0.0f), nextafterf(e23, 1e9f),
        nextafterf(-e23, -1e9f), (8388608.0f + 1.0f) / 256.0f, -(8388608.0f + 1.0f) / 256.0f,
        (8388608.0f + 3.0f) / 256.0f, -(8388608.0f + 3.0f) / 256.0f, 16777215.0f / 256.0f,
        -16777215.0f / 256.0f, (4194304.0f + 0.5f) / 256.0f, -(4194304.0f + 0.5f) / 256.0f,
        (0.5f - 1.0f / 1073741824.0f) / 256.0f, -(0.5f - 1.0f / 1073741824.0f) / 256.0f,
        0.5f / 256.0f, -0.5f / 256.0f, 1.5f / 256.0f, -1.5f / 256.0f, -2.5f / 256.0f,
        e30, -e30, nextafterf(e30, 0.0f), nextafterf(-e30, 0.0f), nextafterf(e30, 1e30f),
        nextafterf(-e30, -1e30f), 0.0f, -0.0f, 1e-40f, -1e-40f, INFINITY, -INFINITY, NAN,
        1e30f, -1e30f, 320.25f, -7.99609375f};
    const int nt = (int)(sizeof t / sizeof t[0]);
    float lm3[3 * 64 + 1];
    for (int level = 1; level <= fm__kernels_max_level(); level++) {
        fm__kernels k;
        fm__kernels_init_level(&k, level);
        for (int trial = 0; trial < 64; trial++) {
            const int n = 1 + trial;
            for (int i = 0; i < n; i++) {
                lm3[3 * i] = t[(i + trial) % nt];
                lm3[3 * i + 1] = -t[(3 * i + trial + 1) % nt];
                lm3[3 * i + 2] = i % 13 == 5 ? 1.0f : -1.0f; /* a few behind the camera */
            }
            fm__proj pr = {{1, 0, 0, 0, 1, 0, 0, 0, 1}, {0, 0, 0}, 1.0f, 0.0f, 0.0f};
            project_identity_equal(&k, &pr, lm3, n);
        }
        /* the spec itself at a few of them */
        ck_assert_int_eq(fm__to_fixed_inline((8388608.0f + 1.0f) / 256.0f), 8388609);
        ck_assert_int_eq(fm__to_fixed_inline((0.5f - 1.0f / 1073741824.0f) / 256.0f), 1);
        ck_assert_int_eq(fm__to_fixed_inline(-2.5f / 256.0f), -2);
        ck_assert_int_eq(fm__to_fixed_inline(NAN), -(1 << 30));
    }
}
END_TEST

static Suite *kernels_suite(void)
{
    Suite *s = suite_create("rt_kernels");
    TCase *tc = tcase_create("kernels");
    tcase_add_test(tc, test_dispatch_names);
    tcase_add_test(tc, test_sample_equal);
    tcase_add_test(tc, test_accumulate_equal);
    tcase_add_test(tc, test_rows8_equal);
    tcase_add_test(tc, test_basis_stage_equal);
    tcase_add_test(tc, test_hist_equal);
    tcase_add_test(tc, test_fern_bins_equal);
    tcase_add_test(tc, test_float_kernels_equal);
    tcase_add_test(tc, test_project_equal);
    tcase_add_test(tc, test_nearest_equal);
    tcase_add_test(tc, test_bounds_equal);
    tcase_add_test(tc, test_lmproj_equal);
    tcase_add_test(tc, test_camera_edge_equal);
    tcase_add_test(tc, test_project_fixed_edges);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(kernels_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed == 0 ? EXIT_SUCCESS : EXIT_FAILURE;
}
