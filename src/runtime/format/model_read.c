/*
 * model_read.c - validate model.bin (docs/model-format.md) and build the
 * native model in caller memory. One parser serves both fm_model_measure
 * (count only) and fm_model_init (count and write): every byte is read
 * through a bounds-checked cursor, little-endian, byte by byte; every count,
 * index and float is checked once here so the tracker needs no checks.
 */
#include <math.h>
#include <string.h>

#include "format/model_format.h"
#include "format/model_internal.h"
#include "geometry.h"

typedef struct {
    const uint8_t *p;
    size_t n, pos;
    int bad; /* an overrun after the size checks: inconsistent counts */
} cursor;

static unsigned rd_u8(cursor *c)
{
    if (c->pos >= c->n) {
        c->bad = 1;
        return 0;
    }
    return c->p[c->pos++];
}
static unsigned rd_u16(cursor *c)
{
    unsigned lo = rd_u8(c);
    return lo | (rd_u8(c) << 8);
}
static uint32_t rd_u32(cursor *c)
{
    uint32_t lo = rd_u16(c);
    return lo | ((uint32_t)rd_u16(c) << 16);
}
static float rd_f32(cursor *c)
{
    uint32_t u = rd_u32(c);
    float f;
    memcpy(&f, &u, 4);
    return f;
}
static uint32_t peek_u32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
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

/* The whole parse. base == NULL: measure only. */
static fm_status parse(const uint8_t *data, size_t size, uint8_t *base, size_t *needed,
                       fm_model **out, int check_crc)
{
    if (size < 4)
        return FM_E_MODEL_TRUNCATED;
    if (memcmp(data, FM_MODEL_MAGIC, 4) != 0)
        return FM_E_MODEL_MAGIC;
    if (size < 6)
        return FM_E_MODEL_TRUNCATED;
    if ((data[4] | (data[5] << 8)) != FM_MODEL_FORMAT_VERSION)
        return FM_E_MODEL_VERSION;
    if (size < FM_MODEL_HEADER_BYTES + FM_MODEL_CRC_BYTES)
        return FM_E_MODEL_TRUNCATED;
    uint32_t file_size = peek_u32(data + 8);
    if (file_size > size)
        return FM_E_MODEL_TRUNCATED;
    if (file_size < FM_MODEL_HEADER_BYTES + FM_MODEL_CRC_BYTES)
        return FM_E_MODEL_CORRUPT;
    size_t body = file_size - FM_MODEL_CRC_BYTES;
    if (check_crc && fm__crc32(0, data, body) != peek_u32(data + body))
        return FM_E_MODEL_CHECKSUM;

    cursor c = {data, body, 6, 0};
    unsigned reserved = rd_u16(&c);
    (void)rd_u32(&c);
    int n_expr = (int)rd_u16(&c), nl = (int)rd_u16(&c), n_setup = (int)rd_u16(&c);
    int n_init = (int)rd_u16(&c);
    int depth = (int)rd_u8(&c), n_stages = (int)rd_u8(&c), bin_bits = (int)rd_u8(&c);
    int hist_norm = (int)rd_u8(&c);
    int image_w = (int)rd_u16(&c), image_h = (int)rd_u16(&c);
    float focal = rd_f32(&c);
    if (reserved & ~FM_MODEL_FLAGS_KNOWN) /* flags: unknown bits */
        return FM_E_MODEL_CORRUPT;
    if (n_expr > FM_MAX_EXPR || nl > FM_MAX_LANDMARKS || n_setup > FM_MAX_SETUP ||
        n_stages > FM_MAX_STAGES || depth > FM_MAX_FERN_DEPTH)
        return FM_E_MODEL_LIMIT;
    if (nl < 1 || n_setup < 1 || n_init < 1 || depth < 1 || (bin_bits != 8 && bin_bits != 16) ||
        hist_norm > 1 || image_w < 1 || image_h < 1 || !finite_f(focal) || !(focal > 0))
        return FM_E_MODEL_CORRUPT;

    const int dim = n_expr + 7, dim_pad = (dim + 7) & ~7, nbins = 1 << depth;
    const size_t nl3 = (size_t)nl * 3;
    arena a = {base, 0};
    fm_model *m = arena_take(&a, sizeof *m);
    if (m)
        memset(m, 0, sizeof *m);

    char (*names)[32] = arena_take(&a, (size_t)n_expr * 32);
    for (int e = 0; e < n_expr; e++) {
        int has_nul = 0;
        for (int i = 0; i < 32; i++) {
            unsigned ch = rd_u8(&c);
            has_nul |= ch == 0;
            if (names)
                names[e][i] = (char)ch;
        }
        if (!has_nul)
            return FM_E_MODEL_CORRUPT;
    }
    float *b0 = arena_take(&a, nl3 * sizeof(float));
    float *deltas = arena_take(&a, nl3 * (size_t)n_expr * sizeof(float));
    float *setup_x = arena_take(&a, (size_t)n_setup * (size_t)dim * sizeof(float));
    if (!rd_floats(&c, b0, nl3) || !rd_floats(&c, deltas, nl3 * (size_t)n_expr))
        return c.bad ? FM_E_MODEL_CORRUPT : FM_E_MODEL_CORRUPT;
    for (int s = 0; s < n_setup; s++) {
        float x[FM_MAX_EXPR + 7];
        if (!rd_floats(&c, x, (size_t)dim))
            return FM_E_MODEL_CORRUPT;
        float *q = x + n_expr;
        float norm2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
        if (!(norm2 > 1e-6f))
            return FM_E_MODEL_CORRUPT;
        fm__quat_normalize(q);
        if (setup_x)
            memcpy(setup_x + (size_t)s * (size_t)dim, x, (size_t)dim * sizeof(float));
    }
    uint16_t *pairs = arena_take(&a, (size_t)n_init * 2 * sizeof(uint16_t));
    for (int i = 0; i < 2 * n_init; i++) {
        unsigned v = rd_u16(&c);
        if ((int)v >= n_setup)
            return FM_E_MODEL_CORRUPT;
        if (pairs)
            pairs[i] = (uint16_t)v;
    }
    if (c.bad)
        return FM_E_MODEL_CORRUPT;

    fm__stage *stages = arena_take(&a, (size_t)n_stages * sizeof(fm__stage));
    int max_points = 0, max_ferns = 0;
    for (int t = 0; t < n_stages; t++) {
        int np = (int)rd_u16(&c), nf = (int)rd_u16(&c);
        if (c.bad)
            return FM_E_MODEL_CORRUPT;
        if (np > FM_MAX_POINTS || nf > FM_MAX_FERNS)
            return FM_E_MODEL_LIMIT;
        if (np < 2)
            return FM_E_MODEL_CORRUPT;
        /* Check the stage's byte count before touching its arrays. */
        size_t need = (size_t)np * 14 + (size_t)dim * 4 +
                      (size_t)nf * fm__model_fern_bytes(depth, dim, bin_bits);
        if (need > body - c.pos)
            return FM_E_MODEL_CORRUPT;
        max_points = np > max_points ? np : max_points;
        max_ferns = nf > max_ferns ? nf : max_ferns;
        uint16_t *plm = arena_take(&a, (size_t)np * sizeof(uint16_t));
        float *poff = arena_take(&a, (size_t)np * 3 * sizeof(float));
        if (!rd_points(&c, np, nl, plm, poff))
            return FM_E_MODEL_CORRUPT;
        float *unit = arena_take(&a, (size_t)dim_pad * sizeof(float));
        for (int d = 0; d < dim_pad; d++) {
            float sc = d < dim ? rd_f32(&c) : 1.0f;
            if (!finite_f(sc) || !(sc > 0))
                return FM_E_MODEL_CORRUPT;
            if (unit)
                unit[d] = d < dim ? (bin_bits == 8 ? sc / 128.0f : sc) : 0.0f;
        }
        uint16_t *fp = arena_take(&a, (size_t)nf * (size_t)depth * 2 * sizeof(uint16_t));
        int16_t *th = arena_take(&a, (size_t)nf * (size_t)depth * sizeof(int16_t));
        const size_t n_vals = (size_t)nf * (size_t)nbins * (size_t)dim_pad;
        int8_t *bins8 = bin_bits == 8 ? arena_take(&a, n_vals) : NULL;
        uint8_t *lshift = bin_bits == 8 ? arena_take(&a, (size_t)nf) : NULL;
        int16_t *bins16 = bin_bits == 16 ? arena_take(&a, n_vals * sizeof(int16_t)) : NULL;
        const int build = fp != NULL;
        for (int k = 0; k < nf; k++) {
            for (int j = 0; j < depth; j++) {
                unsigned pa = rd_u16(&c), pb = rd_u16(&c), tv = rd_u16(&c);
                if ((int)pa >= np || (int)pb >= np)
                    return FM_E_MODEL_CORRUPT;
                size_t o = (size_t)k * (size_t)depth + (size_t)j;
                if (fp) {
                    fp[2 * o] = (uint16_t)pa;
                    fp[2 * o + 1] = (uint16_t)pb;
                    th[o] = (int16_t)(tv >= 32768u ? (int)tv - 65536 : (int)tv);
                }
            }
            unsigned shift = rd_u8(&c), res = rd_u8(&c);
            if (res != 0 || (bin_bits == 8 && shift > 7) || (bin_bits == 16 && shift != 0))
                return FM_E_MODEL_CORRUPT;
            if (build && lshift)
                lshift[k] = (uint8_t)(7u - shift);
            for (int i = 0; i < nbins; i++) {
                size_t o = ((size_t)k * (size_t)nbins + (size_t)i) * (size_t)dim_pad;
                for (int d = 0; d < dim_pad; d++) {
                    int v = 0;
                    if (d < dim && bin_bits == 8) {
                        unsigned u = rd_u8(&c);
                        v = u >= 128u ? (int)u - 256 : (int)u;
                    } else if (d < dim) {
                        unsigned u = rd_u16(&c);
                        v = u >= 32768u ? (int)u - 65536 : (int)u;
                    }
                    if (build && bins8)
                        bins8[o + (size_t)d] = (int8_t)v;
                    else if (build)
                        bins16[o + (size_t)d] = (int16_t)v;
                }
            }
        }
        if (c.bad)
            return FM_E_MODEL_CORRUPT;
        if (stages) {
            fm__stage *s = &stages[t];
            s->n_points = np;
            s->n_ferns = nf;
            s->point_lm = plm;
            s->point_off = poff;
            s->unit = unit;
            s->pairs = fp;
            s->thresh = th;
            s->bins8 = bins8;
            s->lshift = lshift;
            s->bins16 = bins16;
        }
    }
    if (c.bad)
        return FM_E_MODEL_CORRUPT;
    /* The optional contour section. */
    int n_contour = 0, n_cand = 0;
    unsigned prev_lm = 0;
    int rule = 0;
    float *contour_map = NULL;
    uint16_t *contour_lm = NULL;
    int8_t *contour_side = NULL;
    float *cand_b0 = NULL, *cand_deltas = NULL;
    if (reserved & FM_MODEL_FLAG_CONTOUR) {
        n_contour = (int)rd_u16(&c);
        n_cand = (int)rd_u16(&c);
        rule = (int)rd_u16(&c);
        unsigned res2 = rd_u16(&c);
        if (c.bad || n_contour < 1 || n_contour > nl || n_cand < 1 || n_cand > FM_MODEL_MAX_CAND ||
            (rule != FM_CONTOUR_OUTERMOST && rule != FM_CONTOUR_YAW_MAP) || res2 != 0)
            return FM_E_MODEL_CORRUPT;
        const size_t nc3 = (size_t)n_contour * (size_t)n_cand * 3;
        if ((size_t)n_contour * 10 + nc3 * 4 * (1 + (size_t)n_expr) > body - c.pos)
            return FM_E_MODEL_CORRUPT;
        contour_lm = arena_take(&a, (size_t)n_contour * sizeof(uint16_t));
        contour_side = arena_take(&a, (size_t)n_contour);
        for (int i = 0; i < n_contour; i++) {
            unsigned k = rd_u16(&c);
            if ((int)k >= nl || (i > 0 && k <= prev_lm))
                return FM_E_MODEL_CORRUPT;
            prev_lm = k;
            if (contour_lm)
                contour_lm[i] = (uint16_t)k;
        }
        contour_map = arena_take(&a, (size_t)n_contour * 2 * sizeof(float));
        if (!rd_floats(&c, contour_map, (size_t)n_contour * 2))
            return FM_E_MODEL_CORRUPT;
        cand_b0 = arena_take(&a, nc3 * sizeof(float));
        cand_deltas = arena_take(&a, nc3 * (size_t)n_expr * sizeof(float));
        if (!rd_floats(&c, cand_b0, nc3) || !rd_floats(&c, cand_deltas, nc3 * (size_t)n_expr))
            return FM_E_MODEL_CORRUPT;
    }
    /* The optional verifier section. */
    int v_np = 0, v_depth = 0, v_nf = 0;
    int32_t v_thr = 0;
    float v_unit = 0;
    uint16_t *v_lm = NULL, *v_pairs = NULL;
    float *v_off = NULL;
    int16_t *v_th = NULL, *v_score = NULL;
    if (reserved & FM_MODEL_FLAG_VERIFY) {
        v_np = (int)rd_u16(&c);
        v_depth = (int)rd_u8(&c);
        unsigned r1 = rd_u8(&c);
        v_nf = (int)rd_u16(&c);
        unsigned r2 = rd_u16(&c);
        v_unit = rd_f32(&c);
        v_thr = (int32_t)rd_u32(&c);
        if (c.bad || r1 != 0 || r2 != 0 || v_np < 2 || v_depth < 1 || v_nf < 1 ||
            !finite_f(v_unit) || !(v_unit > 0))
            return FM_E_MODEL_CORRUPT;
        if (v_np > FM_MAX_POINTS || v_nf > FM_MAX_FERNS || v_depth > FM_MAX_FERN_DEPTH)
            return FM_E_MODEL_LIMIT;
        const size_t vnb = (size_t)1 << v_depth;
        if ((size_t)v_np * 14 + (size_t)v_nf * ((size_t)v_depth * 6 + 2 * vnb) > body - c.pos)
            return FM_E_MODEL_CORRUPT;
        v_lm = arena_take(&a, (size_t)v_np * sizeof(uint16_t));
        v_off = arena_take(&a, (size_t)v_np * 3 * sizeof(float));
        if (!rd_points(&c, v_np, nl, v_lm, v_off))
            return FM_E_MODEL_CORRUPT;
        v_pairs = arena_take(&a, (size_t)v_nf * (size_t)v_depth * 2 * sizeof(uint16_t));
        v_th = arena_take(&a, (size_t)v_nf * (size_t)v_depth * sizeof(int16_t));
        v_score = arena_take(&a, (size_t)v_nf * vnb * sizeof(int16_t));
        for (int k = 0; k < v_nf; k++) {
            for (int j = 0; j < v_depth; j++) {
                unsigned pa = rd_u16(&c), pb = rd_u16(&c), tv = rd_u16(&c);
                if ((int)pa >= v_np || (int)pb >= v_np)
                    return FM_E_MODEL_CORRUPT;
                size_t o = (size_t)k * (size_t)v_depth + (size_t)j;
                if (v_pairs) {
                    v_pairs[2 * o] = (uint16_t)pa;
                    v_pairs[2 * o + 1] = (uint16_t)pb;
                    v_th[o] = (int16_t)(tv >= 32768u ? (int)tv - 65536 : (int)tv);
                }
            }
            for (size_t i = 0; i < vnb; i++) {
                unsigned u = rd_u16(&c);
                if (v_score)
                    v_score[(size_t)k * vnb + i] = (int16_t)(u >= 32768u ? (int)u - 65536 : (int)u);
            }
        }
        max_points = v_np > max_points ? v_np : max_points;
    }
    if (c.bad || c.pos != body)
        return FM_E_MODEL_CORRUPT;

    /* Precomputed shapes for Algorithm 2: RC(x_s) of every setup shot over all
     * landmarks, and RC of every initial shape over the search subset. */
    int n_search = nl < FM__SEARCH_LANDMARKS ? nl : FM__SEARCH_LANDMARKS;
    const size_t nl3p = (nl3 + 3u) & ~(size_t)3u;
    const size_t sstride = ((size_t)n_search * 3u + 3u) & ~(size_t)3u;
    float *b0_pad = arena_take(&a, nl3p * sizeof(float));
    float *deltas_pad = arena_take(&a, nl3p * (size_t)n_expr * sizeof(float));
    float *setup_rc = arena_take(&a, (size_t)n_setup * nl3p * sizeof(float));
    float *init_rc = arena_take(&a, (size_t)n_init * sstride * sizeof(float));
    int *canon = arena_take(&a, 2 * (size_t)n_setup * sizeof(int));
    uint8_t *seen = arena_take(&a, ((size_t)n_setup * (size_t)n_setup + 7u) / 8u);
    if (m) {
        /* Merge initial shapes that are the same shape: setup shots with equal
         * expressions (the neutral head rotations, say) or equal rotations
         * name their first such shot, then repeated pairs go. Otherwise the L
         * nearest shapes can be L copies of one and their median no median. */
        canonical_shots(setup_x, n_setup, dim, 0, n_expr, 1e-4f, canon);
        canonical_shots(setup_x, n_setup, dim, n_expr, 4, 1e-6f, canon + n_setup);
        memset(seen, 0, ((size_t)n_setup * (size_t)n_setup + 7u) / 8u);
        int kept = 0;
        for (int i = 0; i < n_init; i++) {
            int e = canon[pairs[2 * i]], r = canon[n_setup + pairs[2 * i + 1]];
            size_t bit = (size_t)e * (size_t)n_setup + (size_t)r;
            if (seen[bit >> 3] & (1u << (bit & 7u)))
                continue;
            seen[bit >> 3] = (uint8_t)(seen[bit >> 3] | (1u << (bit & 7u)));
            pairs[2 * kept] = (uint16_t)e;
            pairs[2 * kept + 1] = (uint16_t)r;
            kept++;
        }
        n_init = kept;
        memset(b0_pad, 0, nl3p * sizeof(float));
        memcpy(b0_pad, b0, nl3 * sizeof(float));
        memset(deltas_pad, 0, nl3p * (size_t)n_expr * sizeof(float));
        for (int e = 0; e < n_expr; e++)
            memcpy(deltas_pad + (size_t)e * nl3p, deltas + (size_t)e * nl3, nl3 * sizeof(float));
        memset(setup_rc, 0, (size_t)n_setup * nl3p * sizeof(float));
        for (int s = 0; s < n_setup; s++) {
            const float *x = setup_x + (size_t)s * (size_t)dim;
            fm__reconstruct_rotated(b0, deltas, n_expr, nl, x, x + n_expr, setup_rc + (size_t)s * nl3p);
        }
        for (int i = 0; i < n_search; i++)
            m->search_lm[i] = i * nl / n_search;
        memset(init_rc, 0, (size_t)n_init * sstride * sizeof(float));
        for (int i = 0; i < n_init; i++) {
            const float *xe = setup_x + (size_t)pairs[2 * i] * (size_t)dim;
            const float *xr = setup_x + (size_t)pairs[2 * i + 1] * (size_t)dim;
            for (int j = 0; j < n_search; j++) {
                float pt[3];
                blend_one(b0, deltas, n_expr, nl, m->search_lm[j], xe, pt);
                fm__quat_rotate(xr + n_expr, pt, init_rc + (size_t)i * sstride + (size_t)j * 3);
            }
        }
        m->nl3_pad = (int)nl3p;
        m->b0_pad = b0_pad;
        m->deltas_pad = deltas_pad;
        m->search_stride = (int)sstride;
        m->n_expr = n_expr;
        m->dim = dim;
        m->dim_pad = dim_pad;
        m->n_landmarks = nl;
        m->n_setup = n_setup;
        m->n_init = n_init;
        m->depth = depth;
        m->n_stages = n_stages;
        m->bin_bits = bin_bits;
        m->hist_norm = hist_norm;
        m->image_w = image_w;
        m->image_h = image_h;
        m->focal = focal;
        m->max_points = max_points;
        m->max_ferns = max_ferns;
        m->file_bytes = file_size;
        m->names = (const char(*)[32])names;
        m->b0 = b0;
        m->deltas = deltas;
        m->setup_x = setup_x;
        m->setup_rc = setup_rc;
        m->init_pairs = pairs;
        m->n_search = n_search;
        m->init_rc = init_rc;
        m->stages = stages;
        m->n_contour = n_contour;
        m->n_cand = n_cand;
        m->contour_lm = contour_lm;
        m->contour_side = contour_side;
        m->contour_rule = rule;
        m->contour_map = contour_map;
        m->cand_b0 = cand_b0;
        m->cand_deltas = cand_deltas;
        m->verify_points.n_points = v_np;
        m->verify_points.point_lm = v_lm;
        m->verify_points.point_off = v_off;
        m->verify_depth = v_depth;
        m->verify_ferns = v_nf;
        m->verify_pairs = v_pairs;
        m->verify_thresh = v_th;
        m->verify_score = v_score;
        m->verify_unit = v_unit;
        m->verify_threshold = v_thr;
        if (n_contour > 0) {
            float cx = 0;
            for (int k = 0; k < nl; k++)
                cx += b0[3 * k];
            cx /= (float)nl;
            for (int i = 0; i < n_contour; i++)
                contour_side[i] = (int8_t)(b0[3 * contour_lm[i]] >= cx ? 1 : -1);
        }
    }
    *needed = a.used + 16; /* slack for aligning an arbitrary mem */
    if (m)
        m->mem_bytes = *needed;
    if (out)
        *out = m;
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
    return FM_OK;
}

const char *fm_model_expr_name(const fm_model *m, int i)
{
    if (!m || i < 0 || i >= m->n_expr)
        return NULL;
    return m->names[i];
}
