/* Check suite: model.bin writer (src/trainer/model_write.c) and the runtime
 * reader (src/runtime/format/model_read.c): round trip, quantization bounds,
 * truncation, corruption, bad magic/version, out-of-range indices. */
#include <check.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fm.h"
#include "runtime/format/byteorder.h"
#include "runtime/format/model_format.h"
#include "runtime/format/model_internal.h"
#include "test_model_fixture.h"
#include "test_model_load.h"
#include "trainer/model.h"

static void serialize(const fmt_model *m, int bits, uint8_t **buf, size_t *n)
{
    ck_assert_int_eq(fmt_model_serialize_ex(m, bits, buf, n), FM_OK);
}

static void check_round_trip(int bits)
{
    fmt_model fm;
    fx_params p;
    fx_default(&p);
    fx_build(&fm, &p, 7);
    uint8_t *buf;
    size_t n;
    serialize(&fm, bits, &buf, &n);
    fm_model *m;
    ck_assert_int_eq(load(buf, n, &m), FM_OK);
    fm_model_info info;
    ck_assert_int_eq(fm_model_info_get(m, &info), FM_OK);
    ck_assert_int_eq(info.n_expr, p.n_expr);
    ck_assert_int_eq(info.n_landmarks, p.n_landmarks);
    ck_assert_int_eq(info.n_setup, p.n_setup);
    ck_assert_int_eq(info.n_init, p.n_setup * p.n_setup); /* deduplicated pairs */
    ck_assert_int_eq(info.n_stages, p.n_stages);
    ck_assert_int_eq(info.n_points, p.n_points);
    ck_assert_int_eq(info.n_ferns, p.n_ferns);
    ck_assert_int_eq(info.fern_depth, p.depth);
    ck_assert_int_eq(info.bin_bits, bits);
    ck_assert_int_eq(info.hist_norm, 1);
    ck_assert_int_eq(info.image_width, 320);
    ck_assert_int_eq(info.image_height, 240);
    ck_assert_float_eq(info.focal, 600.0f);
    ck_assert_uint_eq(info.file_bytes, n);
    ck_assert_str_eq(fm_model_expr_name(m, 2), "expr_2");
    ck_assert_ptr_null(fm_model_expr_name(m, 3));
    int nl3 = p.n_landmarks * 3, dim = fmt_dim(p.n_expr);
    for (int i = 0; i < nl3; i++)
        ck_assert_float_eq(m->b0[i], fm.b0[i]);
    for (int i = 0; i < nl3 * p.n_expr; i++)
        ck_assert_float_eq(m->deltas[i], fm.deltas[i]);
    for (int i = 0; i < p.n_setup * dim; i++)
        ck_assert_float_eq_tol(m->setup_x[i], fm.setup_x[i], 1e-6f);
    for (int t = 0; t < p.n_stages; t++) {
        const fm__stage *s = &m->stages[t];
        const fmt_stage *fs = &fm.stages[t];
        for (int q = 0; q < p.n_points; q++) {
            ck_assert_int_eq(s->point_lm[q], fs->point_landmark[q]);
            for (int c = 0; c < 3; c++)
                ck_assert_float_eq(s->point_off[3 * q + c], fs->point_offset[3 * q + c]);
        }
        /* scale[d] = max |bin[d]| / qmax; the error of every bin is at most
         * half a quantization step, and the step of fern k is
         * scale * 2^-shift <= its own max / 64 (8-bit) */
        float qmax = bits == 8 ? 127.0f : 32767.0f;
        for (int k = 0; k < p.n_ferns; k++) {
            const fmt_fern *f = &fs->ferns[k];
            for (int j = 0; j < p.depth; j++) {
                ck_assert_int_eq(s->pairs[2 * (k * p.depth + j)], f->pair_a[j]);
                ck_assert_int_eq(s->pairs[2 * (k * p.depth + j) + 1], f->pair_b[j]);
                ck_assert_int_eq(s->thresh[k * p.depth + j], f->thresh[j]);
            }
            for (int b = 0; b < (1 << p.depth); b++)
                for (int d = 0; d < dim; d++) {
                    float mx = 0;
                    for (int kk = 0; kk < p.n_ferns; kk++)
                        for (int bb = 0; bb < (1 << p.depth); bb++) {
                            float v = fabsf(fs->ferns[kk].bins[bb * dim + d]);
                            mx = v > mx ? v : mx;
                        }
                    float step = mx / qmax;
                    size_t o = ((size_t)k * (1u << p.depth) + (size_t)b) * (size_t)m->dim_pad + (size_t)d;
                    float got = (float)fm__stage_bin_value(s, (size_t)k, o) * s->unit[d];
                    float want = f->bins[b * dim + d];
                    ck_assert_msg(fabsf(got - want) <= 0.5f * step + 1e-7f,
                                  "stage %d fern %d bin %d dim %d: %g vs %g (step %g)", t, k, b, d,
                                  (double)got, (double)want, (double)step);
                }
        }
        for (int d = m->dim; d < m->dim_pad; d++) /* padding is zero */
            ck_assert_int_eq(fm__stage_bin_value(s, 0, (size_t)d), 0);
        ck_assert((bits == 8) == (s->bins8 != NULL));
    }
    /* the same model gives the same bytes */
    uint8_t *buf2;
    size_t n2;
    serialize(&fm, bits, &buf2, &n2);
    ck_assert_uint_eq(n, n2);
    ck_assert_mem_eq(buf, buf2, n);
    free(buf2);
    free(buf);
    fmt_model_free(&fm);
}

START_TEST(test_round_trip_8)
{
    check_round_trip(8);
}
END_TEST

START_TEST(test_round_trip_16)
{
    check_round_trip(16);
}
END_TEST

START_TEST(test_model_measure_init_contract)
{
    fmt_model fm;
    fx_params p;
    fx_default(&p);
    fx_build(&fm, &p, 3);
    uint8_t *buf;
    size_t n;
    serialize(&fm, 8, &buf, &n);
    size_t need = 0;
    ck_assert_int_eq(fm_model_measure(buf, n, &need), FM_OK);
    ck_assert(need > 0);
    /* an unaligned buffer of exactly `need` bytes works; one byte less does not */
    uint8_t *mem = malloc(need + 1);
    fm_model *m = (fm_model *)1;
    ck_assert_int_eq(fm_model_init(mem + 1, need - 1, buf, n, &m), FM_E_SMALL_BUFFER);
    ck_assert_ptr_null(m);
    ck_assert_int_eq(fm_model_init(mem + 1, need, buf, n, &m), FM_OK);
    ck_assert_ptr_nonnull(m);
    /* data may be freed after init: the model keeps no pointer into it */
    memset(buf, 0, n);
    free(buf);
    ck_assert_str_eq(fm_model_expr_name(m, 0), "expr_0");
    ck_assert_int_eq(fm_model_measure(NULL, 10, &need), FM_E_ARG);
    ck_assert_int_eq(fm_model_init(mem, need, NULL, 10, &m), FM_E_ARG);
    /* a buffer longer than the file is accepted (trailing bytes ignored) */
    fmt_model_free(&fm);
    free(mem);
}
END_TEST

/* A small 8-bit model; rank > 0: its bins in a basis of that rank. */
static uint8_t *small_model_rank(size_t *n, int rank)
{
    fmt_model fm;
    fx_params p;
    fx_default(&p);
    p.n_points = 8;
    p.n_ferns = 2;
    p.depth = 2;
    p.n_landmarks = 6;
    p.n_setup = 2;
    fx_build(&fm, &p, 11);
    if (rank > 0)
        ck_assert_int_eq(fmt_model_factor_bins(&fm, rank, 1.0, NULL), FM_OK);
    uint8_t *buf;
    serialize(&fm, 8, &buf, n);
    fmt_model_free(&fm);
    return buf;
}

static uint8_t *small_model(size_t *n)
{
    return small_model_rank(n, 0);
}

START_TEST(test_truncation)
{
    size_t n;
    uint8_t *buf = small_model_rank(&n, _i);
    fm_model *m;
    ck_assert_int_eq(load(buf, n, &m), FM_OK);
    for (size_t len = 0; len < n; len++) {
        uint8_t *cut = malloc(len ? len : 1);
        memcpy(cut, buf, len);
        size_t need;
        fm_status st = fm_model_measure(cut, len, &need);
        ck_assert_msg(st == FM_E_MODEL_TRUNCATED, "length %zu of %zu: %s", len, n, fm_status_name(st));
        free(cut);
    }
    free(buf);
}
END_TEST

START_TEST(test_flipped_bytes)
{
    size_t n;
    uint8_t *buf = small_model(&n);
    for (size_t i = 0; i < n; i++) {
        for (int bit = 0; bit < 8; bit += 3) {
            buf[i] ^= (uint8_t)(1u << bit);
            size_t need;
            fm_status st = fm_model_measure(buf, n, &need);
            ck_assert_msg(st != FM_OK, "byte %zu bit %d accepted", i, bit);
            if (i >= FM_MODEL_HEADER_BYTES)
                ck_assert_msg(st == FM_E_MODEL_CHECKSUM, "byte %zu: %s", i, fm_status_name(st));
            buf[i] ^= (uint8_t)(1u << bit);
        }
    }
    free(buf);
}
END_TEST

static void put16(uint8_t *p, unsigned v)
{
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
}

/* The iBUG 68 layout flag: written for a 68-landmark model that asks for
 * it, reported by fm_model_landmark_layout, absent otherwise, and rejected
 * on a model of another landmark count. */
START_TEST(test_landmark_layout)
{
    fmt_model fm;
    fx_params p;
    fx_default(&p);
    p.n_landmarks = 68;
    fx_build(&fm, &p, 5);
    uint8_t *buf;
    size_t n;
    fm_model *m;
    serialize(&fm, 8, &buf, &n);
    ck_assert_int_eq(load(buf, n, &m), FM_OK);
    ck_assert_int_eq(fm_model_landmark_layout(m), FM_LAYOUT_UNKNOWN);
    free(buf);
    fm.ibug68 = 1;
    serialize(&fm, 8, &buf, &n);
    ck_assert_uint_eq(buf[6] & FM_MODEL_FLAG_IBUG68, FM_MODEL_FLAG_IBUG68);
    ck_assert_int_eq(load(buf, n, &m), FM_OK);
    ck_assert_int_eq(fm_model_landmark_layout(m), FM_LAYOUT_IBUG68);
    ck_assert_int_eq(fm_model_landmark_layout(NULL), FM_LAYOUT_UNKNOWN);
    free(buf);
    fmt_model_free(&fm);
    /* 12 landmarks: the writer leaves the flag out, the reader refuses it */
    fx_default(&p);
    fx_build(&fm, &p, 5);
    fm.ibug68 = 1;
    serialize(&fm, 8, &buf, &n);
    ck_assert_uint_eq(buf[6] & FM_MODEL_FLAG_IBUG68, 0);
    buf[6] = (uint8_t)(buf[6] | FM_MODEL_FLAG_IBUG68);
    fix_crc(buf, n);
    size_t need;
    ck_assert_int_eq(fm_model_measure(buf, n, &need), FM_E_MODEL_CORRUPT);
    free(buf);
    fmt_model_free(&fm);
}
END_TEST

START_TEST(test_bad_header)
{
    size_t n, need;
    uint8_t *buf = small_model(&n);
    buf[0] = 'X';
    ck_assert_int_eq(fm_model_measure(buf, n, &need), FM_E_MODEL_MAGIC);
    buf[0] = 'F';
    put16(buf + 4, 2); /* version 2 */
    ck_assert_int_eq(fm_model_measure(buf, n, &need), FM_E_MODEL_VERSION);
    put16(buf + 4, FM_MODEL_FORMAT_VERSION);
    put16(buf + 6, 1); /* flags: a contour section that is not there */
    fix_crc(buf, n);
    ck_assert_int_eq(fm_model_measure(buf, n, &need), FM_E_MODEL_CORRUPT);
    put16(buf + 6, 0);
    buf[20] = 9; /* depth 9 > FM_MAX_FERN_DEPTH */
    fix_crc(buf, n);
    ck_assert_int_eq(fm_model_measure(buf, n, &need), FM_E_MODEL_LIMIT);
    buf[20] = 2;
    buf[22] = 12; /* bin_bits */
    fix_crc(buf, n);
    ck_assert_int_eq(fm_model_measure(buf, n, &need), FM_E_MODEL_CORRUPT);
    buf[22] = 8;
    buf[23] = 4; /* hist_norm: no appearance mode 4 */
    fix_crc(buf, n);
    ck_assert_int_eq(fm_model_measure(buf, n, &need), FM_E_MODEL_CORRUPT);
    buf[23] = 3; /* the standardized log mode loads */
    fix_crc(buf, n);
    ck_assert_int_eq(fm_model_measure(buf, n, &need), FM_OK);
    buf[23] = 1;
    buf[12] = 200; /* n_expr > FM_MAX_EXPR */
    fix_crc(buf, n);
    ck_assert_int_eq(fm_model_measure(buf, n, &need), FM_E_MODEL_LIMIT);
    buf[12] = 2; /* n_expr 3 -> 2: sections no longer add up */
    fix_crc(buf, n);
    ck_assert_int_eq(fm_model_measure(buf, n, &need), FM_E_MODEL_CORRUPT);
    buf[12] = 3;
    fix_crc(buf, n);
    ck_assert_int_eq(fm_model_measure(buf, n, &need), FM_OK);
    free(buf);
}
END_TEST

/* Offsets in the small model (n_expr 3, nl 6, n_setup 2, 4 pairs, P 8, K 2, F 2). */
START_TEST(test_bad_indices)
{
    size_t n, need;
    uint8_t *buf = small_model(&n);
    const size_t ne = 3, nl = 6, ns = 2, dim = 10;
    size_t off_pairs = FM_MODEL_HEADER_BYTES + ne * 32 + nl * 3 * 4 * (1 + ne) + ns * dim * 4;
    size_t off_stage = off_pairs + 4 * 4;
    size_t off_points = off_stage + 4;
    size_t off_ferns = off_points + 8 * 14 + dim * 4;
    uint8_t *b = malloc(n);

    memcpy(b, buf, n);
    put16(b + off_pairs + 2, 2); /* rotation source 2 >= n_setup */
    fix_crc(b, n);
    ck_assert_int_eq(fm_model_measure(b, n, &need), FM_E_MODEL_CORRUPT);

    memcpy(b, buf, n);
    put16(b + off_points + 14 * 3, 6); /* landmark index 6 >= n_landmarks */
    fix_crc(b, n);
    ck_assert_int_eq(fm_model_measure(b, n, &need), FM_E_MODEL_CORRUPT);

    memcpy(b, buf, n);
    put16(b + off_ferns + 2, 8); /* pair index 8 >= P */
    fix_crc(b, n);
    ck_assert_int_eq(fm_model_measure(b, n, &need), FM_E_MODEL_CORRUPT);

    memcpy(b, buf, n);
    b[off_ferns + 12] = 8; /* shift 8 > 7 */
    fix_crc(b, n);
    ck_assert_int_eq(fm_model_measure(b, n, &need), FM_E_MODEL_CORRUPT);

    memcpy(b, buf, n);
    b[off_points + 5] = 0xff; /* an offset float -> NaN */
    b[off_points + 4] = 0xff;
    fix_crc(b, n);
    ck_assert_int_eq(fm_model_measure(b, n, &need), FM_E_MODEL_CORRUPT);

    memcpy(b, buf, n);
    put16(b + off_stage, 1); /* n_points 1 < 2 */
    fix_crc(b, n);
    ck_assert_int_eq(fm_model_measure(b, n, &need), FM_E_MODEL_CORRUPT);

    memcpy(b, buf, n);
    put16(b + off_stage + 2, 60000); /* n_ferns > FM_MAX_FERNS */
    fix_crc(b, n);
    ck_assert_int_eq(fm_model_measure(b, n, &need), FM_E_MODEL_LIMIT);

    memcpy(b, buf, n);
    put16(b + off_stage + 2, 3); /* one fern more than present */
    fix_crc(b, n);
    ck_assert_int_eq(fm_model_measure(b, n, &need), FM_E_MODEL_CORRUPT);

    memcpy(b, buf, n); /* the untouched copy is fine: the offsets above are right */
    ck_assert_int_eq(fm_model_measure(b, n, &need), FM_OK);
    free(b);
    free(buf);
}
END_TEST

/* Mutations with a recomputed CRC (so the parser itself is exercised):
 * every result is FM_OK or an error, never a crash or an out-of-bounds read
 * (run under SANITIZE=1); a model that loads also starts and tracks a frame
 * with a documented status (the frame and the box are valid, so only the
 * model's numbers can fail them: FM_E_NUMERIC or FM_E_LOST, never FM_E_ARG
 * or FM_E_IMAGE), a result state that agrees with it, and finite numbers
 * when it says tracked. */
START_TEST(test_mutations_recrc)
{
    size_t n;
    uint8_t *buf = small_model_rank(&n, 2 * _i); /* _i 1: the bins in a basis of rank 2 */
    uint8_t *b = malloc(n);
    unsigned s = 4242;
    int ok = 0, bad = 0, tracked = 0;
    static uint8_t img[64 * 48];
    for (size_t i = 0; i < sizeof img; i++)
        img[i] = (uint8_t)(i * 37u);
    fm_image im = {img, 64, 48, 64, 1};
    for (int iter = 0; iter < 3000; iter++) {
        memcpy(b, buf, n);
        int k = 1 + iter % 4;
        for (int j = 0; j < k; j++) {
            s = s * 1103515245u + 12345u;
            size_t at = FM_MODEL_HEADER_BYTES - 20 + (s >> 8) % (n - FM_MODEL_HEADER_BYTES + 16);
            s = s * 1103515245u + 12345u;
            b[at] = (uint8_t)(s >> 16);
        }
        fix_crc(b, n);
        fm_model *m;
        fm_status st = load(b, n, &m);
        if (st != FM_OK) {
            bad++;
            continue;
        }
        ok++;
        size_t need;
        fm_tracker_config cfg;
        fm_tracker_config_default(&cfg);
        cfg.start_passes = 1;
        ck_assert_int_eq(fm_tracker_size(m, &cfg, &need), FM_OK);
        void *tm = malloc(need);
        fm_tracker *t;
        ck_assert_int_eq(fm_tracker_init(tm, need, m, &cfg, FM_VERSION_NUMBER, &t), FM_OK);
        fm_status st_start = fm_tracker_start_box(t, &im, 10, 10, 40, 30);
        ck_assert_msg(st_start == FM_OK || st_start == FM_E_LOST || st_start == FM_E_NUMERIC,
                      "iteration %d: start_box gave %s", iter, fm_status_name(st_start));
        fm_result r;
        fm_status st_track = fm_track(t, &im, &r);
        ck_assert_msg(st_track == FM_OK || st_track == FM_E_LOST || st_track == FM_E_NOT_STARTED,
                      "iteration %d: fm_track gave %s", iter, fm_status_name(st_track));
        /* A failed start never leaves a tracked face behind. */
        ck_assert(st_start == FM_OK || st_track != FM_OK);
        ck_assert_int_eq(r.state, st_track == FM_OK     ? FM_STATE_TRACKED
                                  : st_track == FM_E_LOST ? FM_STATE_LOST
                                                          : FM_STATE_NONE);
        if (st_track == FM_OK) {
            tracked++;
            /* A tracked result is finite everywhere: about 2% of these
             * models (all their floats finite, so the reader accepts them)
             * project non-finite landmarks, which the tracker reports lost. */
            for (int q = 0; q < 2 * r.n_landmarks; q++)
                ck_assert_msg(isfinite(r.landmarks[q]), "iteration %d: landmark %d not finite", iter, q / 2);
            for (int c = 0; c < 3; c++)
                ck_assert(isfinite(r.motion.trans[c]));
            for (int c = 0; c < 4; c++)
                ck_assert(isfinite(r.motion.rot[c]));
            for (int c = 0; c < r.motion.n_expr; c++)
                ck_assert(isfinite(r.motion.expr[c]));
        }
        free(tm);
    }
    /* Most single-byte changes hit bins or points and leave a usable model:
     * the tracking path above must have run, not only the loader. */
    ck_assert(ok > 0 && bad > 0 && tracked > 0);
    free(b);
    free(buf);
}
END_TEST

/* A model whose bins are in a per-stage basis (flag bit 4): the basis is
 * stored exactly, each coefficient within half a quantization step (its
 * own per-component scale), the native expansion basis_n = basis * unit,
 * rows padded to a multiple of 8; fmt_model_load gives the runtime's values
 * back. A rank of dim leaves the model as it was, byte for byte. */
START_TEST(test_basis_round_trip)
{
    for (int bits = 8; bits <= 16; bits += 8)
        for (int rank = 1; rank <= 10; rank += 3) { /* dim is 10 */
            fmt_model fm;
            fx_params p;
            fx_default(&p);
            fx_build(&fm, &p, 5);
            const int dim = fmt_dim(p.n_expr), nb = 1 << p.depth;
            uint8_t *plain;
            size_t n_plain;
            serialize(&fm, bits, &plain, &n_plain);
            double kept[2];
            ck_assert_int_eq(fmt_model_factor_bins(&fm, rank, 1.0, kept), FM_OK);
            uint8_t *buf;
            size_t n;
            serialize(&fm, bits, &buf, &n);
            if (rank == dim) {
                ck_assert_uint_eq(n, n_plain);
                ck_assert_mem_eq(buf, plain, n);
                /* loaded and written again: the same file */
                fmt_model again;
                uint8_t *buf2;
                size_t n2;
                ck_assert_int_eq(fmt_model_load(plain, n_plain, &again), FM_OK);
                serialize(&again, bits, &buf2, &n2);
                ck_assert_uint_eq(n2, n_plain);
                ck_assert_mem_eq(buf2, plain, n2);
                free(buf2);
                fmt_model_free(&again);
                free(plain);
                free(buf);
                fmt_model_free(&fm);
                continue;
            }
            free(plain);
            ck_assert_int_eq(fmt_model_factor_bins(&fm, rank, 1.0, kept), FM_E_ARG); /* twice */
            ck_assert_uint_eq(buf[6] & FM_MODEL_FLAG_BASIS, FM_MODEL_FLAG_BASIS);
            fm_model *m;
            ck_assert_int_eq(load(buf, n, &m), FM_OK);
            const float qmax = bits == 8 ? 127.0f : 32767.0f;
            for (int t = 0; t < p.n_stages; t++) {
                const fm__stage *s = &m->stages[t];
                const fmt_stage *fs = &fm.stages[t];
                ck_assert(kept[t] > 0 && kept[t] <= 1.0 + 1e-9);
                ck_assert_int_eq(s->rank, rank);
                ck_assert_int_eq(fs->rank, rank);
                ck_assert_int_eq(s->row_len, (rank + 7) & ~7);
                for (int j = 0; j < rank; j++)
                    for (int d = 0; d < m->dim_pad; d++) {
                        float want = d < dim ? fs->basis[j * dim + d] : 0.0f;
                        ck_assert_float_eq(s->basis[j * m->dim_pad + d], want);
                        ck_assert_float_eq(s->basis_n[j * m->dim_pad + d], want * s->unit[j]);
                    }
                for (int j = 0; j < rank; j++) {
                    float mx = 0;
                    for (int k = 0; k < p.n_ferns; k++)
                        for (int b = 0; b < nb; b++)
                            mx = fmaxf(mx, fabsf(fs->ferns[k].coef[b * rank + j]));
                    for (int k = 0; k < p.n_ferns; k++)
                        for (int b = 0; b < nb; b++) {
                            size_t o = ((size_t)k * nb + (size_t)b) * (size_t)s->row_len;
                            float got = (float)fm__stage_bin_value(s, (size_t)k, o + (size_t)j) * s->unit[j];
                            ck_assert_msg(fabsf(got - fs->ferns[k].coef[b * rank + j]) <=
                                              0.5f * mx / qmax + 1e-7f,
                                          "stage %d fern %d bin %d coefficient %d", t, k, b, j);
                            for (int d = rank; d < s->row_len; d++) /* padding */
                                ck_assert_int_eq(fm__stage_bin_value(s, (size_t)k, o + (size_t)d), 0);
                        }
                }
            }
            fmt_model back;
            ck_assert_int_eq(fmt_model_load(buf, n, &back), FM_OK);
            for (int t = 0; t < p.n_stages; t++) {
                const fm__stage *s = &m->stages[t];
                ck_assert_int_eq(back.stages[t].rank, rank);
                for (int k = 0; k < p.n_ferns; k++)
                    for (int b = 0; b < nb; b++)
                        for (int j = 0; j < rank; j++) {
                            size_t o = ((size_t)k * nb + (size_t)b) * (size_t)s->row_len + (size_t)j;
                            ck_assert_float_eq(back.stages[t].ferns[k].coef[b * rank + j],
                                               (float)fm__stage_bin_value(s, (size_t)k, o) * s->unit[j]);
                        }
            }
            fmt_model_free(&back);
            free(buf);
            fmt_model_free(&fm);
        }
}
END_TEST

/* A basis stage's rank field: a rank above dim, a reserved field not 0, or
 * the flag on a file without the field are FM_E_MODEL_CORRUPT. */
START_TEST(test_basis_bad)
{
    size_t n;
    uint8_t *buf = small_model_rank(&n, 2);
    /* stage 0's rank field: after the header, names, b0, deltas, setup
     * vectors, initial pairs, then P, K and P points */
    fm_model *m;
    ck_assert_int_eq(load(buf, n, &m), FM_OK);
    const size_t at = FM_MODEL_HEADER_BYTES + (size_t)m->n_expr * 32 +
                      (size_t)m->n_landmarks * 12 * (1 + (size_t)m->n_expr) +
                      (size_t)m->n_setup * (size_t)m->dim * 4 + (size_t)fm__get_le16(buf + 18) * 4 +
                      4 + (size_t)m->stages[0].n_points * 14;
    ck_assert_uint_eq(fm__get_le16(buf + at), 2);
    uint8_t *b = malloc(n);
    const unsigned bad_rank[] = {(unsigned)m->dim + 1, 65535};
    for (int i = 0; i < 2; i++) {
        memcpy(b, buf, n);
        put16(b + at, bad_rank[i]);
        fix_crc(b, n);
        ck_assert_int_eq(load(b, n, &m), FM_E_MODEL_CORRUPT);
    }
    memcpy(b, buf, n);
    put16(b + at + 2, 1); /* reserved */
    fix_crc(b, n);
    ck_assert_int_eq(load(b, n, &m), FM_E_MODEL_CORRUPT);
    free(b);
    free(buf);
    buf = small_model_rank(&n, 0);
    buf[6] = (uint8_t)(buf[6] | FM_MODEL_FLAG_BASIS);
    fix_crc(buf, n);
    ck_assert_int_eq(load(buf, n, &m), FM_E_MODEL_CORRUPT);
    free(buf);
}
END_TEST

START_TEST(test_writer_rejects)
{
    fmt_model fm;
    fx_params p;
    fx_default(&p);
    fx_build(&fm, &p, 5);
    uint8_t *buf = NULL;
    size_t n = 0;
    fm.stages[0].point_landmark[0] = p.n_landmarks; /* out of range */
    ck_assert_int_eq(fmt_model_serialize(&fm, &buf, &n), FM_E_ARG);
    ck_assert_ptr_null(buf);
    fm.stages[0].point_landmark[0] = 0;
    fm.stages[1].ferns[0].bins[0] = NAN;
    ck_assert_int_eq(fmt_model_serialize(&fm, &buf, &n), FM_E_ARG);
    fm.stages[1].ferns[0].bins[0] = 0;
    ck_assert_int_eq(fmt_model_serialize_ex(&fm, 4, &buf, &n), FM_E_ARG);
    char err[256];
    ck_assert_int_eq(fmt_model_write(&fm, "/nonexistent-dir/model.bin", err, sizeof err), FM_E_IO);
    ck_assert(strstr(err, "/nonexistent-dir/model.bin") != NULL);
    fmt_model_free(&fm);
    fmt_model_free(&fm); /* safe twice */
}
END_TEST

START_TEST(test_write_file)
{
    fmt_model fm;
    fx_params p;
    fx_default(&p);
    fx_build(&fm, &p, 9);
    const char *tmp = getenv("FM_TMP");
    char path[512];
    snprintf(path, sizeof path, "%s/test_model.bin", tmp ? tmp : "/tmp");
    char err[256];
    ck_assert_int_eq(fmt_model_write(&fm, path, err, sizeof err), FM_OK);
    FILE *f = fopen(path, "rb");
    ck_assert_ptr_nonnull(f);
    uint8_t data[65536];
    size_t n = fread(data, 1, sizeof data, f);
    fclose(f);
    uint8_t *buf;
    size_t n2;
    serialize(&fm, 8, &buf, &n2);
    ck_assert_uint_eq(n, n2);
    ck_assert_mem_eq(data, buf, n);
    free(buf);
    remove(path);
    fmt_model_free(&fm);
}
END_TEST

START_TEST(test_crc_known)
{
    ck_assert_uint_eq(fm__crc32(0, (const uint8_t *)"123456789", 9), 0xCBF43926u);
    /* incremental */
    uint32_t c = fm__crc32(0, (const uint8_t *)"1234", 4);
    ck_assert_uint_eq(fm__crc32(c, (const uint8_t *)"56789", 5), 0xCBF43926u);
}
END_TEST

/* The committed fixture of the runtime-only suites is the hand model's bytes. */
START_TEST(test_hand_fixture_current)
{
    fmt_model fm;
    fx_hand_model(&fm);
    uint8_t *buf;
    size_t n;
    serialize(&fm, 8, &buf, &n);
    fmt_model_free(&fm);
    const char *upd = getenv("FM_UPDATE_FIXTURES");
    if (upd && !strcmp(upd, "1")) {
        FILE *w = fopen(FX_HAND_MODEL_PATH, "wb");
        ck_assert_ptr_nonnull(w);
        ck_assert_uint_eq(fwrite(buf, 1, n, w), n);
        fclose(w);
    }
    FILE *f = fopen(FX_HAND_MODEL_PATH, "rb");
    ck_assert_msg(f != NULL, "%s missing (run from the repo root)", FX_HAND_MODEL_PATH);
    uint8_t data[16384];
    size_t got = fread(data, 1, sizeof data, f);
    fclose(f);
    ck_assert_uint_eq(got, n);
    ck_assert_msg(memcmp(data, buf, n) == 0,
                  "%s is stale: FM_UPDATE_FIXTURES=1 rewrites it", FX_HAND_MODEL_PATH);
    free(buf);
}
END_TEST

static Suite *model_suite(void)
{
    Suite *s = suite_create("model");
    TCase *tc = tcase_create("model");
    tcase_add_test(tc, test_crc_known);
    tcase_add_test(tc, test_round_trip_8);
    tcase_add_test(tc, test_round_trip_16);
    tcase_add_test(tc, test_landmark_layout);
    tcase_add_test(tc, test_model_measure_init_contract);
    tcase_add_loop_test(tc, test_truncation, 0, 4); /* 0: plain bins; 1-3: a basis of that rank */
    tcase_add_test(tc, test_flipped_bytes);
    tcase_add_test(tc, test_bad_header);
    tcase_add_test(tc, test_bad_indices);
    tcase_add_loop_test(tc, test_mutations_recrc, 0, 2);
    tcase_add_test(tc, test_basis_round_trip);
    tcase_add_test(tc, test_basis_bad);
    tcase_add_test(tc, test_writer_rejects);
    tcase_add_test(tc, test_write_file);
    tcase_add_test(tc, test_hand_fixture_current);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(model_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    free(g_mem);
    return failed == 0 ? EXIT_SUCCESS : EXIT_FAILURE;
}
