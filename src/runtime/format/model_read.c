/*
 * model_read.c - validate model.bin (docs/model-format.md) and build the
 * native model in caller memory. One parser serves both fm_model_measure
 * (count only) and fm_model_init (count and write): every byte is read
 * through a bounds-checked cursor, little-endian (format/byteorder.h); every
 * count, index and float is checked once here so the tracker needs no checks.
 * One function per section of the file, in file order; each checks its own
 * counts, and its byte count before it touches its arrays.
 */
#include <math.h>
#include <string.h>

#include "../geometry.h"
#include "../sample.h"
#include "byteorder.h"
#include "model_format.h"
#include "model_internal.h"

typedef struct {
    const uint8_t *p;
    size_t n, pos;
    int bad; /* an overrun after the size checks: inconsistent counts */
} cursor;

/* Takes k bytes, or on an overrun marks the cursor bad and gives NULL (the
 * value then reads as 0; every section checks bad before trusting it). */
static const uint8_t *take(cursor *c, size_t k)
{
    if (c->n - c->pos < k) {
        c->bad = 1;
        c->pos = c->n;
        return NULL;
    }
    c->pos += k;
    return c->p + c->pos - k;
}
static unsigned rd_u8(cursor *c)
{
    const uint8_t *q = take(c, 1);
    return q ? q[0] : 0u;
}
static unsigned rd_u16(cursor *c)
{
    const uint8_t *q = take(c, 2);
    return q ? fm__get_le16(q) : 0u;
}
static uint32_t rd_u32(cursor *c)
{
    const uint8_t *q = take(c, 4);
    return q ? fm__get_le32(q) : 0u;
}
static float rd_f32(cursor *c)
{
    return fm__bits_f32(rd_u32(c));
}
/* Two's complement of a stored 16-bit value. */
static int16_t as_s16(unsigned u)
{
    return (int16_t)(u >= 32768u ? (int)u - 65536 : (int)u);
}

/* Bump allocator on the caller's memory; with base == NULL it only counts. */
typedef struct {
    uint8_t *base;
    size_t used;
} arena;

static void *arena_take(arena *a, size_t bytes)
{
    a->used = (a->used + 15u) & ~(size_t)15u;
    void *r = a->base ? a->base + a->used : NULL;
    a->used += bytes;
    return r;
}

static int finite_f(float f)
{
    return f == f && f - f == 0.0f;
}

/* Reads n floats into dst (may be NULL); returns 0 if one is not finite. */
static int rd_floats(cursor *c, float *dst, size_t n)
{
    int ok = 1;
    for (size_t i = 0; i < n; i++) {
        float f = rd_f32(c);
        ok &= finite_f(f);
        if (dst)
            dst[i] = f;
    }
    return ok;
}

/* Reads np sample points (u16 landmark index < nl, 3 f32 offsets) into lm
 * and off (both NULL when measuring); 0 on a bad index or float. */
static int rd_points(cursor *c, int np, int nl, uint16_t *lm, float *off)
{
    for (int p = 0; p < np; p++) {
        unsigned k = rd_u16(c);
        if ((int)k >= nl)
            return 0;
        if (lm)
            lm[p] = (uint16_t)k;
        if (!rd_floats(c, off ? off + 3 * p : NULL, 3))
            return 0;
    }
    return 1;
}

/* Reads the depth tests of fern k (pair a, pair b < np, int16 threshold)
 * into pairs and th (NULL when measuring); 0 on a bad pair index. Shared by
 * the regression stages and the verifier, which store tests alike. */
static int rd_tests(cursor *c, int depth, int np, size_t k, uint16_t *pairs, int16_t *th)
{
    for (int j = 0; j < depth; j++) {
        unsigned pa = rd_u16(c), pb = rd_u16(c), tv = rd_u16(c);
        if ((int)pa >= np || (int)pb >= np)
            return 0;
        size_t o = k * (size_t)depth + (size_t)j;
        if (pairs) {
            pairs[2 * o] = (uint16_t)pa;
            pairs[2 * o + 1] = (uint16_t)pb;
            th[o] = as_s16(tv);
        }
    }
    return 1;
}

/* canon[i]: the first setup shot whose values x[off .. off + n) equal shot
 * i's within tol (max abs difference). */
static void canonical_shots(const float *x, int n_shots, int dim, int off, int n, float tol,
                            int *canon)
{
    for (int i = 0; i < n_shots; i++) {
        canon[i] = i;
        for (int j = 0; j < i && canon[i] == i; j++) {
            if (canon[j] != j)
                continue;
            float mx = 0;
            for (int k = 0; k < n; k++) {
                float d = fabsf(x[(size_t)i * (size_t)dim + (size_t)(off + k)] -
                                x[(size_t)j * (size_t)dim + (size_t)(off + k)]);
                mx = d > mx ? d : mx;
            }
            if (mx <= tol)
                canon[i] = j;
        }
    }
}

static void blend_one(const float *b0, const float *deltas, int n_expr, int nl, int k,
                      const float *coef, float out[3])
{
    for (int c = 0; c < 3; c++) {
        float v = b0[3 * k + c];
        for (int e = 0; e < n_expr; e++)
            v += coef[e] * deltas[((size_t)e * (size_t)nl + (size_t)k) * 3 + (size_t)c];
        out[c] = v;
    }
}

/* One parse in progress: the input, the arena, the header's counts, and
 * the model being built (m == NULL: measure only, no array pointers). */
typedef struct {
    cursor c;
    arena a;
    size_t body; /* bytes before the CRC */
    uint32_t file_size;
    unsigned flags;
    int n_expr, nl, n_setup, n_init, depth, n_stages, bin_bits, hist_norm, image_w, image_h;
    float focal;
    int dim, dim_pad, nbins;
    size_t nl3;
    int max_points, max_ferns;
    fm_model *m;
    /* Arrays the precomputation reads back and rewrites (NULL when measuring). */
    float *b0, *deltas, *setup_x;
    uint16_t *pairs;
} reader;

/* Magic, version, file size and CRC, before any count is trusted. */
static fm_status check_envelope(const uint8_t *data, size_t size, int check_crc, uint32_t *file_size)
{
    if (size < 4)
        return FM_E_MODEL_TRUNCATED;
    if (memcmp(data, FM_MODEL_MAGIC, 4) != 0)
        return FM_E_MODEL_MAGIC;
    if (size < 6)
        return FM_E_MODEL_TRUNCATED;
    if (fm__get_le16(data + 4) != FM_MODEL_FORMAT_VERSION)
        return FM_E_MODEL_VERSION;
    if (size < FM_MODEL_HEADER_BYTES + FM_MODEL_CRC_BYTES)
        return FM_E_MODEL_TRUNCATED;
    uint32_t fs = fm__get_le32(data + 8);
    if (fs > size)
        return FM_E_MODEL_TRUNCATED;
    if (fs < FM_MODEL_HEADER_BYTES + FM_MODEL_CRC_BYTES)
        return FM_E_MODEL_CORRUPT;
    size_t body = fs - FM_MODEL_CRC_BYTES;
    if (check_crc && fm__crc32(0, data, body) != fm__get_le32(data + body))
        return FM_E_MODEL_CHECKSUM;
    *file_size = fs;
    return FM_OK;
}

/* The header's counts (bytes 6..31; the envelope was checked). */
static fm_status read_header(reader *r)
{
    cursor *c = &r->c;
    r->flags = rd_u16(c);
    (void)rd_u32(c); /* the file size, checked by check_envelope */
    r->n_expr = (int)rd_u16(c);
    r->nl = (int)rd_u16(c);
    r->n_setup = (int)rd_u16(c);
    r->n_init = (int)rd_u16(c);
    r->depth = (int)rd_u8(c);
    r->n_stages = (int)rd_u8(c);
    r->bin_bits = (int)rd_u8(c);
    r->hist_norm = (int)rd_u8(c);
    r->image_w = (int)rd_u16(c);
    r->image_h = (int)rd_u16(c);
    r->focal = rd_f32(c);
    if ((r->flags & ~FM_MODEL_FLAGS_KNOWN) || ((r->flags & FM_MODEL_FLAG_IBUG68) && r->nl != 68))
        return FM_E_MODEL_CORRUPT;
    if (r->n_expr > FM_MAX_EXPR || r->nl > FM_MAX_LANDMARKS || r->n_setup > FM_MAX_SETUP ||
        r->n_stages > FM_MAX_STAGES || r->depth > FM_MAX_FERN_DEPTH)
        return FM_E_MODEL_LIMIT;
    if (r->nl < 1 || r->n_setup < 1 || r->n_init < 1 || r->depth < 1 ||
        (r->bin_bits != 8 && r->bin_bits != 16) || r->hist_norm > FM_APPEARANCE_LOGZ || r->image_w < 1 ||
        r->image_h < 1 || !finite_f(r->focal) || !(r->focal > 0))
        return FM_E_MODEL_CORRUPT;
    r->dim = r->n_expr + 7;
    r->dim_pad = (r->dim + 7) & ~7;
    r->nbins = 1 << r->depth;
    r->nl3 = (size_t)r->nl * 3;
    return FM_OK;
}

/* Expression names (each NUL-terminated in its 32 bytes), the blendshapes
 * B0 and deltas, the setup shots' motion (non-degenerate quaternions,
 * normalized here) and the initial shape pairs (indices < n_setup). */
static fm_status read_user(reader *r)
{
    cursor *c = &r->c;
    const int n_expr = r->n_expr, dim = r->dim;
    char (*names)[32] = arena_take(&r->a, (size_t)n_expr * 32);
    for (int e = 0; e < n_expr; e++) {
        int has_nul = 0;
        for (int i = 0; i < 32; i++) {
            unsigned ch = rd_u8(c);
            has_nul |= ch == 0;
            if (names)
                names[e][i] = (char)ch;
        }
        if (!has_nul)
            return FM_E_MODEL_CORRUPT;
    }
    r->b0 = arena_take(&r->a, r->nl3 * sizeof(float));
    r->deltas = arena_take(&r->a, r->nl3 * (size_t)n_expr * sizeof(float));
    r->setup_x = arena_take(&r->a, (size_t)r->n_setup * (size_t)dim * sizeof(float));
    if (!rd_floats(c, r->b0, r->nl3) || !rd_floats(c, r->deltas, r->nl3 * (size_t)n_expr))
        return FM_E_MODEL_CORRUPT;
    for (int s = 0; s < r->n_setup; s++) {
        float x[FM_MAX_EXPR + 7];
        if (!rd_floats(c, x, (size_t)dim))
            return FM_E_MODEL_CORRUPT;
        float *q = x + n_expr;
        float norm2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
        if (!(norm2 > 1e-6f))
            return FM_E_MODEL_CORRUPT;
        fm__quat_normalize(q);
        if (r->setup_x)
            memcpy(r->setup_x + (size_t)s * (size_t)dim, x, (size_t)dim * sizeof(float));
    }
    r->pairs = arena_take(&r->a, (size_t)r->n_init * 2 * sizeof(uint16_t));
    for (int i = 0; i < 2 * r->n_init; i++) {
        unsigned v = rd_u16(c);
        if ((int)v >= r->n_setup)
            return FM_E_MODEL_CORRUPT;
        if (r->pairs)
            r->pairs[i] = (uint16_t)v;
    }
    if (c->bad)
        return FM_E_MODEL_CORRUPT;
    if (r->m) {
        r->m->names = (const char(*)[32])names;
        r->m->b0 = r->b0;
        r->m->deltas = r->deltas;
        r->m->setup_x = r->setup_x;
        r->m->init_pairs = r->pairs;
    }
    return FM_OK;
}

/* The ferns of one stage (their byte count was checked by read_stage):
 * tests, the shift of 8-bit bins (<= 7) and the bin rows of width stored
 * entries (dim, or the stage's rank), padded to s->row_len with zeros.
 * fp == NULL when measuring. */
static fm_status read_ferns(reader *r, fm__stage *s, int width, uint16_t *fp, int16_t *th,
                            int8_t *bins8, uint8_t *lshift, int16_t *bins16)
{
    cursor *c = &r->c;
    const int row_len = s->row_len, nbins = r->nbins, bits = r->bin_bits;
    const int build = fp != NULL;
    for (int k = 0; k < s->n_ferns; k++) {
        if (!rd_tests(c, r->depth, s->n_points, (size_t)k, fp, th))
            return FM_E_MODEL_CORRUPT;
        unsigned shift = rd_u8(c), res = rd_u8(c);
        if (res != 0 || (bits == 8 && shift > 7) || (bits == 16 && shift != 0))
            return FM_E_MODEL_CORRUPT;
        if (build && lshift)
            lshift[k] = (uint8_t)(7u - shift);
        for (int i = 0; i < nbins; i++) {
            size_t o = ((size_t)k * (size_t)nbins + (size_t)i) * (size_t)row_len;
            for (int d = 0; d < row_len; d++) {
                int v = 0;
                if (d < width && bits == 8) {
                    unsigned u = rd_u8(c);
                    v = u >= 128u ? (int)u - 256 : (int)u;
                } else if (d < width) {
                    v = as_s16(rd_u16(c));
                }
                if (build && bins8)
                    bins8[o + (size_t)d] = (int8_t)v;
                else if (build)
                    bins16[o + (size_t)d] = (int16_t)v;
            }
        }
    }
    return c->bad ? FM_E_MODEL_CORRUPT : FM_OK;
}

/* n scales (finite, > 0) into unit (row_len entries, NULL when measuring)
 * as the value of one native step: scale / 128 for 8-bit bins (the native
 * value is q << (7 - shift)), scale for 16-bit; padding 0. */
static int rd_units(reader *r, int n, int row_len, float *unit)
{
    for (int d = 0; d < row_len; d++) {
        float sc = d < n ? rd_f32(&r->c) : 1.0f;
        if (!finite_f(sc) || !(sc > 0))
            return 0;
        if (unit)
            unit[d] = d < n ? (r->bin_bits == 8 ? sc / 128.0f : sc) : 0.0f;
    }
    return 1;
}

/* A basis stage's rank r (0: none, the stage is stored as without the
 * flag; else 1..dim, then a reserved u16 0) and its r components of dim
 * finite floats, into basis (r rows of dim_pad, padding 0; NULL when
 * measuring). */
static fm_status read_basis(reader *r, int *rank, float *basis)
{
    cursor *c = &r->c;
    unsigned rk = rd_u16(c), res = rd_u16(c);
    if (c->bad || res != 0 || (int)rk > r->dim)
        return FM_E_MODEL_CORRUPT;
    *rank = (int)rk;
    for (int j = 0; j < (int)rk; j++) {
        float *row = basis ? basis + (size_t)j * (size_t)r->dim_pad : NULL;
        if (!rd_floats(c, row, (size_t)r->dim))
            return FM_E_MODEL_CORRUPT;
        for (int d = r->dim; row && d < r->dim_pad; d++)
            row[d] = 0.0f;
    }
    return FM_OK;
}

/* One regression stage: point and fern counts (within the runtime's
 * limits, and the stage's bytes present), its sample points (landmark
 * indices < n_landmarks), in a file with the basis flag the stage's rank
 * and basis, the per-dimension (or per-coefficient) bin scales (finite,
 * > 0), then its ferns. s == NULL when measuring. */
static fm_status read_stage(reader *r, fm__stage *s)
{
    cursor *c = &r->c;
    const int dim = r->dim, dim_pad = r->dim_pad, bits = r->bin_bits;
    const int has_basis = (r->flags & FM_MODEL_FLAG_BASIS) != 0;
    int np = (int)rd_u16(c), nf = (int)rd_u16(c);
    if (c->bad)
        return FM_E_MODEL_CORRUPT;
    if (np > FM_MAX_POINTS || nf > FM_MAX_FERNS)
        return FM_E_MODEL_LIMIT;
    if (np < 2)
        return FM_E_MODEL_CORRUPT;
    /* the points and (with the flag) the rank field come first */
    if ((size_t)np * 14 + (has_basis ? 4u : 0u) > r->body - c->pos)
        return FM_E_MODEL_CORRUPT;
    r->max_points = np > r->max_points ? np : r->max_points;
    r->max_ferns = nf > r->max_ferns ? nf : r->max_ferns;
    uint16_t *plm = arena_take(&r->a, (size_t)np * sizeof(uint16_t));
    float *poff = arena_take(&r->a, (size_t)np * 3 * sizeof(float));
    if (!rd_points(c, np, r->nl, plm, poff))
        return FM_E_MODEL_CORRUPT;
    int rank = 0;
    float *basis = NULL;
    if (has_basis) {
        /* the rank (checked against the bytes left before the basis is read) */
        size_t rk = fm__get_le16(c->p + c->pos);
        if (rk > (size_t)dim || rk * (size_t)dim * 4 > r->body - c->pos - 4)
            return FM_E_MODEL_CORRUPT;
        basis = arena_take(&r->a, rk * (size_t)dim_pad * sizeof(float));
        fm_status st = read_basis(r, &rank, basis);
        if (st != FM_OK)
            return st;
    }
    const int width = rank ? rank : dim, row_len = rank ? (rank + 7) & ~7 : dim_pad;
    size_t need = (size_t)width * 4 + (size_t)nf * fm__model_fern_bytes(r->depth, width, bits);
    if (need > r->body - c->pos)
        return FM_E_MODEL_CORRUPT;
    float *unit = arena_take(&r->a, (size_t)row_len * sizeof(float));
    if (!rd_units(r, width, row_len, unit))
        return FM_E_MODEL_CORRUPT;
    float *basis_n = rank ? arena_take(&r->a, (size_t)rank * (size_t)dim_pad * sizeof(float)) : NULL;
    for (size_t i = 0; basis_n && i < (size_t)rank * (size_t)dim_pad; i++)
        basis_n[i] = basis[i] * unit[i / (size_t)dim_pad];
    uint16_t *fp = arena_take(&r->a, (size_t)nf * (size_t)r->depth * 2 * sizeof(uint16_t));
    int16_t *th = arena_take(&r->a, (size_t)nf * (size_t)r->depth * sizeof(int16_t));
    const size_t n_vals = (size_t)nf * (size_t)r->nbins * (size_t)row_len;
    /* the bins right after the thresholds: the SSSE3 row kernel reads the
     * 2 bytes before a stage's first row (kernels.h) */
    int8_t *bins8 = bits == 8 ? arena_take(&r->a, n_vals) : NULL;
    uint8_t *lshift = bits == 8 ? arena_take(&r->a, (size_t)nf) : NULL;
    int16_t *bins16 = bits == 16 ? arena_take(&r->a, n_vals * sizeof(int16_t)) : NULL;
    fm__stage tmp = {np, nf, plm, poff, rank, row_len, unit, basis, basis_n,
                     fp, th, bins8, lshift, bins16};
    fm_status st = read_ferns(r, &tmp, width, fp, th, bins8, lshift, bins16);
    if (st == FM_OK && s)
        *s = tmp;
    return st;
}

/* All n_stages stages, in order. */
static fm_status read_stages(reader *r)
{
    fm__stage *stages = arena_take(&r->a, (size_t)r->n_stages * sizeof(fm__stage));
    for (int t = 0; t < r->n_stages; t++) {
        fm_status st = read_stage(r, stages ? &stages[t] : NULL);
        if (st != FM_OK)
            return st;
    }
    if (r->c.bad)
        return FM_E_MODEL_CORRUPT;
    if (r->m)
        r->m->stages = stages;
    return FM_OK;
}

/* The optional contour section (flag FM_MODEL_FLAG_CONTOUR): counts and
 * rule, landmark indices (< n_landmarks, strictly increasing), the yaw map
 * and the candidates' blendshapes, all finite. */
static fm_status read_contour(reader *r)
{
    cursor *c = &r->c;
    int n_contour = (int)rd_u16(c), n_cand = (int)rd_u16(c), rule = (int)rd_u16(c);
    unsigned res = rd_u16(c);
    if (c->bad || n_contour < 1 || n_contour > r->nl || n_cand < 1 || n_cand > FM_MODEL_MAX_CAND ||
        (rule != FM_CONTOUR_OUTERMOST && rule != FM_CONTOUR_YAW_MAP) || res != 0)
        return FM_E_MODEL_CORRUPT;
    const size_t nc3 = (size_t)n_contour * (size_t)n_cand * 3, n_expr = (size_t)r->n_expr;
    if ((size_t)n_contour * 10 + nc3 * 4 * (1 + n_expr) > r->body - c->pos)
        return FM_E_MODEL_CORRUPT;
    uint16_t *lm = arena_take(&r->a, (size_t)n_contour * sizeof(uint16_t));
    int8_t *side = arena_take(&r->a, (size_t)n_contour);
    unsigned prev = 0;
    for (int i = 0; i < n_contour; i++) {
        unsigned k = rd_u16(c);
        if ((int)k >= r->nl || (i > 0 && k <= prev))
            return FM_E_MODEL_CORRUPT;
        prev = k;
        if (lm)
            lm[i] = (uint16_t)k;
    }
    float *map = arena_take(&r->a, (size_t)n_contour * 2 * sizeof(float));
    if (!rd_floats(c, map, (size_t)n_contour * 2))
        return FM_E_MODEL_CORRUPT;
    float *cb0 = arena_take(&r->a, nc3 * sizeof(float));
    float *cdeltas = arena_take(&r->a, nc3 * n_expr * sizeof(float));
    if (!rd_floats(c, cb0, nc3) || !rd_floats(c, cdeltas, nc3 * n_expr))
        return FM_E_MODEL_CORRUPT;
    fm_model *m = r->m;
    if (m) {
        /* Which side of the face each contour landmark lies on: the sign of
         * its rest x against the landmarks' mean x. */
        float cx = 0;
        for (int k = 0; k < r->nl; k++)
            cx += r->b0[3 * k];
        cx /= (float)r->nl;
        for (int i = 0; i < n_contour; i++)
            side[i] = (int8_t)(r->b0[3 * lm[i]] >= cx ? 1 : -1);
        m->n_contour = n_contour;
        m->n_cand = n_cand;
        m->contour_lm = lm;
        m->contour_side = side;
        m->contour_rule = rule;
        m->contour_map = map;
        m->cand_b0 = cb0;
        m->cand_deltas = cdeltas;
    }
    return FM_OK;
}

/* The optional verifier section (flag FM_MODEL_FLAG_VERIFY): counts within
 * the runtime's limits, a finite positive score unit, its sample points,
 * then its ferns (tests and 2^depth int16 scores each). */
static fm_status read_verifier(reader *r)
{
    cursor *c = &r->c;
    int np = (int)rd_u16(c), depth = (int)rd_u8(c);
    unsigned r1 = rd_u8(c);
    int nf = (int)rd_u16(c);
    unsigned r2 = rd_u16(c);
    float unit = rd_f32(c);
    int32_t thr = (int32_t)rd_u32(c);
    if (c->bad || r1 != 0 || r2 != 0 || np < 2 || depth < 1 || nf < 1 || !finite_f(unit) || !(unit > 0))
        return FM_E_MODEL_CORRUPT;
    if (np > FM_MAX_POINTS || nf > FM_MAX_FERNS || depth > FM_MAX_FERN_DEPTH)
        return FM_E_MODEL_LIMIT;
    const size_t nb = (size_t)1 << depth;
    if ((size_t)np * 14 + (size_t)nf * ((size_t)depth * 6 + 2 * nb) > r->body - c->pos)
        return FM_E_MODEL_CORRUPT;
    uint16_t *lm = arena_take(&r->a, (size_t)np * sizeof(uint16_t));
    float *off = arena_take(&r->a, (size_t)np * 3 * sizeof(float));
    if (!rd_points(c, np, r->nl, lm, off))
        return FM_E_MODEL_CORRUPT;
    uint16_t *pairs = arena_take(&r->a, (size_t)nf * (size_t)depth * 2 * sizeof(uint16_t));
    int16_t *th = arena_take(&r->a, (size_t)nf * (size_t)depth * sizeof(int16_t));
    int16_t *score = arena_take(&r->a, (size_t)nf * nb * sizeof(int16_t));
    for (int k = 0; k < nf; k++) {
        if (!rd_tests(c, depth, np, (size_t)k, pairs, th))
            return FM_E_MODEL_CORRUPT;
        for (size_t i = 0; i < nb; i++) {
            unsigned u = rd_u16(c);
            if (score)
                score[(size_t)k * nb + i] = as_s16(u);
        }
    }
    r->max_points = np > r->max_points ? np : r->max_points;
    fm_model *m = r->m;
    if (m) {
        m->verify_points.n_points = np;
        m->verify_points.point_lm = lm;
        m->verify_points.point_off = off;
        m->verify_depth = depth;
        m->verify_ferns = nf;
        m->verify_pairs = pairs;
        m->verify_thresh = th;
        m->verify_score = score;
        m->verify_unit = unit;
        m->verify_threshold = thr;
    }
    return FM_OK;
}

/* The optional 2D landmark refinement section (flag FM_MODEL_FLAG_REFINE2D):
 * a stage count (1..FM_MODEL_MAX_REFINE2D), a fern depth (1..8) and 2
 * reserved zero bytes, then that many stage records of the regression's
 * form (read_stage, with all its checks) whose bins have 2 n_landmarks
 * dimensions and whose ferns have the section's depth. */
static fm_status read_refine2d(reader *r)
{
    cursor *c = &r->c;
    int n = (int)rd_u8(c), depth = (int)rd_u8(c);
    unsigned res = rd_u16(c);
    if (c->bad || res != 0 || n < 1 || depth < 1)
        return FM_E_MODEL_CORRUPT;
    if (n > FM_MODEL_MAX_REFINE2D || depth > FM_MAX_FERN_DEPTH)
        return FM_E_MODEL_LIMIT;
    fm__stage *stages = arena_take(&r->a, (size_t)n * sizeof(fm__stage));
    /* read_stage reads with the reader's dimensions: the section's, then back */
    const int dim = r->dim, dim_pad = r->dim_pad, rdepth = r->depth, nbins = r->nbins;
    r->dim = 2 * r->nl;
    r->dim_pad = (r->dim + 7) & ~7;
    r->depth = depth;
    r->nbins = 1 << depth;
    const int rdim = r->dim, rdim_pad = r->dim_pad;
    fm_status st = FM_OK;
    for (int t = 0; t < n && st == FM_OK; t++) {
        fm__stage one; /* its counts, also when measuring (arrays NULL then) */
        st = read_stage(r, &one);
        if (st == FM_OK && one.n_ferns < 1)
            st = FM_E_MODEL_CORRUPT;
        if (st == FM_OK && one.rank > FM_MODEL_MAX_REFINE2D_RANK)
            st = FM_E_MODEL_LIMIT;
        if (st == FM_OK && stages)
            stages[t] = one;
    }
    r->dim = dim;
    r->dim_pad = dim_pad;
    r->depth = rdepth;
    r->nbins = nbins;
    if (st != FM_OK)
        return st;
    fm_model *m = r->m;
    if (m) {
        m->n_refine2d = n;
        m->refine2d_depth = depth;
        m->refine2d_dim = rdim;
        m->refine2d_dim_pad = rdim_pad;
        m->refine2d = stages;
    }
    return FM_OK;
}

/* Merge initial shapes that are the same shape: setup shots with equal
 * expressions (the neutral head rotations, say) or equal rotations name
 * their first such shot, then repeated pairs go. Otherwise the L nearest
 * shapes can be L copies of one and their median no median. Rewrites
 * r->pairs and r->n_init; canon and seen are scratch. */
static void merge_initial_shapes(reader *r, int *canon, uint8_t *seen)
{
    const int n_setup = r->n_setup;
    canonical_shots(r->setup_x, n_setup, r->dim, 0, r->n_expr, 1e-4f, canon);
    canonical_shots(r->setup_x, n_setup, r->dim, r->n_expr, 4, 1e-6f, canon + n_setup);
    memset(seen, 0, ((size_t)n_setup * (size_t)n_setup + 7u) / 8u);
    uint16_t *pairs = r->pairs;
    int kept = 0;
    for (int i = 0; i < r->n_init; i++) {
        int e = canon[pairs[2 * i]], q = canon[n_setup + pairs[2 * i + 1]];
        size_t bit = (size_t)e * (size_t)n_setup + (size_t)q;
        if (seen[bit >> 3] & (1u << (bit & 7u)))
            continue;
        seen[bit >> 3] = (uint8_t)(seen[bit >> 3] | (1u << (bit & 7u)));
        pairs[2 * kept] = (uint16_t)e;
        pairs[2 * kept + 1] = (uint16_t)q;
        kept++;
    }
    r->n_init = kept;
}

/* Precomputed shapes for Algorithm 2: the blendshapes padded for SIMD,
 * RC(x_s) of every setup shot over all landmarks, and RC of every initial
 * shape over the search subset. Counts the memory when measuring. */
static void precompute_shapes(reader *r)
{
    const int n_expr = r->n_expr, nl = r->nl, n_setup = r->n_setup, dim = r->dim;
    const size_t nl3 = r->nl3;
    int n_search = nl < FM__SEARCH_LANDMARKS ? nl : FM__SEARCH_LANDMARKS;
    const size_t nl3p = (nl3 + 3u) & ~(size_t)3u;
    const size_t sstride = ((size_t)n_search * 3u + 3u) & ~(size_t)3u;
    float *b0_pad = arena_take(&r->a, nl3p * sizeof(float));
    float *deltas_pad = arena_take(&r->a, nl3p * (size_t)n_expr * sizeof(float));
    float *setup_rc = arena_take(&r->a, (size_t)n_setup * nl3p * sizeof(float));
    float *init_rc = arena_take(&r->a, (size_t)r->n_init * sstride * sizeof(float));
    int *canon = arena_take(&r->a, 2 * (size_t)n_setup * sizeof(int));
    uint8_t *seen = arena_take(&r->a, ((size_t)n_setup * (size_t)n_setup + 7u) / 8u);
    fm_model *m = r->m;
    if (!m)
        return;
    merge_initial_shapes(r, canon, seen);
    const float *b0 = r->b0, *deltas = r->deltas;
    memset(b0_pad, 0, nl3p * sizeof(float));
    memcpy(b0_pad, b0, nl3 * sizeof(float));
    memset(deltas_pad, 0, nl3p * (size_t)n_expr * sizeof(float));
    for (int e = 0; e < n_expr; e++)
        memcpy(deltas_pad + (size_t)e * nl3p, deltas + (size_t)e * nl3, nl3 * sizeof(float));
    memset(setup_rc, 0, (size_t)n_setup * nl3p * sizeof(float));
    for (int s = 0; s < n_setup; s++) {
        const float *x = r->setup_x + (size_t)s * (size_t)dim;
        fm__reconstruct_rotated(b0, deltas, n_expr, nl, x, x + n_expr, setup_rc + (size_t)s * nl3p);
    }
    for (int i = 0; i < n_search; i++)
        m->search_lm[i] = i * nl / n_search;
    memset(init_rc, 0, (size_t)r->n_init * sstride * sizeof(float));
    for (int i = 0; i < r->n_init; i++) {
        const float *xe = r->setup_x + (size_t)r->pairs[2 * i] * (size_t)dim;
        const float *xr = r->setup_x + (size_t)r->pairs[2 * i + 1] * (size_t)dim;
        for (int j = 0; j < n_search; j++) {
            float pt[3];
            blend_one(b0, deltas, n_expr, nl, m->search_lm[j], xe, pt);
            fm__quat_rotate(xr + n_expr, pt, init_rc + (size_t)i * sstride + (size_t)j * 3);
        }
    }
    m->nl3_pad = (int)nl3p;
    m->b0_pad = b0_pad;
    m->deltas_pad = deltas_pad;
    m->setup_rc = setup_rc;
    m->n_search = n_search;
    m->search_stride = (int)sstride;
    m->init_rc = init_rc;
}

/* The header's counts into the model (after every section was read). */
static void store_counts(const reader *r, fm_model *m)
{
    m->n_expr = r->n_expr;
    m->dim = r->dim;
    m->dim_pad = r->dim_pad;
    m->n_landmarks = r->nl;
    m->n_setup = r->n_setup;
    m->n_init = r->n_init;
    m->depth = r->depth;
    m->n_stages = r->n_stages;
    m->bin_bits = r->bin_bits;
    m->hist_norm = r->hist_norm;
    m->image_w = r->image_w;
    m->image_h = r->image_h;
    m->focal = r->focal;
    m->max_points = r->max_points;
    m->max_ferns = r->max_ferns;
    m->file_bytes = r->file_size;
    m->ibug68 = (r->flags & FM_MODEL_FLAG_IBUG68) != 0;
}

/* The whole parse, section by section. base == NULL: measure only. */
static fm_status parse(const uint8_t *data, size_t size, uint8_t *base, size_t *needed,
                       fm_model **out, int check_crc)
{
    reader r;
    memset(&r, 0, sizeof r);
    fm_status st = check_envelope(data, size, check_crc, &r.file_size);
    if (st != FM_OK)
        return st;
    r.body = r.file_size - FM_MODEL_CRC_BYTES;
    r.c.p = data;
    r.c.n = r.body;
    r.c.pos = 6;
    r.a.base = base;
    if ((st = read_header(&r)) != FM_OK)
        return st;
    r.m = arena_take(&r.a, sizeof *r.m);
    if (r.m)
        memset(r.m, 0, sizeof *r.m);
    if ((st = read_user(&r)) != FM_OK || (st = read_stages(&r)) != FM_OK)
        return st;
    if ((r.flags & FM_MODEL_FLAG_CONTOUR) && (st = read_contour(&r)) != FM_OK)
        return st;
    if ((r.flags & FM_MODEL_FLAG_VERIFY) && (st = read_verifier(&r)) != FM_OK)
        return st;
    if ((r.flags & FM_MODEL_FLAG_REFINE2D) && (st = read_refine2d(&r)) != FM_OK)
        return st;
    if (r.c.bad || r.c.pos != r.body)
        return FM_E_MODEL_CORRUPT;
    precompute_shapes(&r);
    *needed = r.a.used + 16; /* slack for aligning an arbitrary mem */
    if (r.m) {
        store_counts(&r, r.m);
        r.m->mem_bytes = *needed;
    }
    if (out)
        *out = r.m;
    return FM_OK;
}

fm_status fm_model_measure(const void *data, size_t size, size_t *needed)
{
    if (!data || !needed)
        return FM_E_ARG;
    return parse(data, size, NULL, needed, NULL, 1);
}

fm_status fm_model_init(void *mem, size_t mem_size, const void *data, size_t size, fm_model **model)
{
    if (!model)
        return FM_E_ARG;
    *model = NULL;
    if (!mem || !data)
        return FM_E_ARG;
    size_t need;
    fm_status st = parse(data, size, NULL, &need, NULL, 1);
    if (st != FM_OK)
        return st;
    if (mem_size < need)
        return FM_E_SMALL_BUFFER;
    uint8_t *base = (uint8_t *)mem;
    base += (16u - ((uintptr_t)base & 15u)) & 15u;
    fm_model *m = NULL;
    /* the same bytes again, now writing (the CRC was checked just above) */
    st = parse(data, size, base, &need, &m, 0);
    if (st != FM_OK)
        return st;
    *model = m;
    return FM_OK;
}

fm_status fm_model_info_get(const fm_model *m, fm_model_info *info)
{
    if (!m || !info)
        return FM_E_ARG;
    memset(info, 0, sizeof *info);
    info->n_expr = m->n_expr;
    info->n_landmarks = m->n_landmarks;
    info->n_setup = m->n_setup;
    info->n_init = m->n_init;
    info->n_stages = m->n_stages;
    info->n_points = m->n_stages ? m->stages[0].n_points : 0;
    info->n_ferns = m->n_stages ? m->stages[0].n_ferns : 0;
    info->fern_depth = m->depth;
    info->bin_bits = m->bin_bits;
    info->hist_norm = m->hist_norm;
    info->image_width = m->image_w;
    info->image_height = m->image_h;
    info->focal = m->focal;
    info->file_bytes = m->file_bytes;
    info->memory_bytes = m->mem_bytes;
    info->n_contour = m->n_contour;
    info->n_verify_ferns = m->verify_ferns;
    info->n_refine2d = m->n_refine2d;
    return FM_OK;
}

const char *fm_model_expr_name(const fm_model *m, int i)
{
    if (!m || i < 0 || i >= m->n_expr)
        return NULL;
    return m->names[i];
}

fm_landmark_layout fm_model_landmark_layout(const fm_model *m)
{
    return m && m->ibug68 ? FM_LAYOUT_IBUG68 : FM_LAYOUT_UNKNOWN;
}
