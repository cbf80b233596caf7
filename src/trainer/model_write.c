/*
 * model_write.c - serialize the trained regressor (fmt_model) as model.bin,
 * the format of docs/model-format.md, quantizing the fern bin outputs.
 *
 * Quantization (per stage, per motion dimension d, per fern k):
 *   scale[d] = max over the stage's ferns and bins of |bin[d]| / qmax
 *   8-bit:  shift s_k = the largest s in 0..7 with max_d |bin[d]| / scale[d] * 2^s <= qmax,
 *           q = round(bin[d] / scale[d] * 2^s_k), value = q * scale[d] * 2^-s_k
 *   16-bit: s_k = 0, q = round(bin[d] / scale[d]), value = q * scale[d]
 * with qmax = 127 or 32767. The per-fern shift keeps the late, small ferns
 * of a stage at full 8-bit precision. A stage with a basis (fmt_stage.rank
 * > 0, fmt_model_factor_bins) quantizes its ferns' r coefficients the same
 * way (d then runs over the r components), after the factorization, and
 * stores the basis as floats.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model.h"
#include "runtime/format/byteorder.h"
#include "runtime/format/model_format.h"

typedef struct {
    uint8_t *p;
    size_t n, cap;
} wbuf;

static void put_u8(wbuf *b, unsigned v)
{
    b->p[b->n++] = (uint8_t)v;
}
/* The buffer is sized for the whole file up front (check_model and the
 * size computation), so the writers only advance. */
static void put_u16(wbuf *b, unsigned v)
{
    fm__put_le16(b->p + b->n, (uint16_t)v);
    b->n += 2;
}
static void put_u32(wbuf *b, uint32_t v)
{
    fm__put_le32(b->p + b->n, v);
    b->n += 4;
}
static void put_f32(wbuf *b, float f) { put_u32(b, fm__f32_bits(f)); }

static int finite_all(const float *a, size_t n)
{
    for (size_t i = 0; i < n; i++)
        if (!isfinite(a[i]))
            return 0;
    return 1;
}

/* n stages of depth-feature ferns over dim outputs, as the reader checks
 * them (min_ferns: the least ferns a stage may have). */
static int stages_ok(const fmt_stage *stages, int n, int min_ferns, int n_landmarks, int depth, int dim,
                     int allow_rank)
{
    for (int t = 0; t < n; t++) {
        const fmt_stage *s = &stages[t];
        if (s->n_points < 2 || s->n_points > FM_MAX_POINTS || s->n_ferns < min_ferns ||
            s->n_ferns > FM_MAX_FERNS || !s->point_landmark || !s->point_offset ||
            (s->n_ferns > 0 && !s->ferns))
            return 0;
        if (!finite_all(s->point_offset, (size_t)s->n_points * 3))
            return 0;
        for (int p = 0; p < s->n_points; p++)
            if (s->point_landmark[p] < 0 || s->point_landmark[p] >= n_landmarks)
                return 0;
        if (s->rank < 0 || s->rank > dim || (s->rank > 0 && (!allow_rank || !s->basis)) ||
            (s->rank > 0 && !finite_all(s->basis, (size_t)s->rank * (size_t)dim)))
            return 0;
        for (int k = 0; k < s->n_ferns; k++) {
            const fmt_fern *f = &s->ferns[k];
            if (!f->bins || !finite_all(f->bins, ((size_t)1 << depth) * (size_t)dim))
                return 0;
            if (s->rank > 0 && (!f->coef || !finite_all(f->coef, ((size_t)1 << depth) * (size_t)s->rank)))
                return 0;
            for (int j = 0; j < depth; j++)
                if (f->pair_a[j] >= s->n_points || f->pair_b[j] >= s->n_points)
                    return 0;
        }
    }
    return 1;
}

/* Sanity of the in-memory model; the writer never emits a file the reader rejects. */
static fm_status check_model(const fmt_model *m)
{
    if (!m || m->n_expr < 0 || m->n_expr > FM_MAX_EXPR || m->n_landmarks < 1 ||
        m->n_landmarks > FM_MAX_LANDMARKS || m->n_setup < 1 || m->n_setup > FM_MAX_SETUP ||
        m->n_stages < 0 || m->n_stages > FM_MAX_STAGES || m->fern_depth < 1 ||
        m->fern_depth > FM_MAX_FERN_DEPTH || m->image_w < 1 || m->image_w > 65535 ||
        m->image_h < 1 || m->image_h > 65535 || !(m->focal > 0) || !isfinite(m->focal))
        return FM_E_ARG;
    int dim = fmt_dim(m->n_expr);
    size_t nl3 = (size_t)m->n_landmarks * 3;
    if (!m->b0 || (m->n_expr > 0 && (!m->deltas || !m->expr_names)) || !m->setup_x)
        return FM_E_ARG;
    if (!finite_all(m->b0, nl3) || !finite_all(m->deltas, nl3 * (size_t)m->n_expr) ||
        !finite_all(m->setup_x, (size_t)m->n_setup * (size_t)dim))
        return FM_E_ARG;
    if (m->n_aug < 0 || (m->n_aug > 0 && (!m->aug_expr_src || !m->aug_rot_src)))
        return FM_E_ARG;
    for (int i = 0; i < m->n_aug; i++)
        if (m->aug_expr_src[i] >= m->n_setup || m->aug_rot_src[i] >= m->n_setup)
            return FM_E_ARG;
    if (m->n_contour < 0 || m->n_contour > m->n_landmarks)
        return FM_E_ARG;
    if (m->n_contour > 0) {
        if (m->n_cand < 1 || m->n_cand > FM_MODEL_MAX_CAND || !m->contour_landmark ||
            (m->contour_rule != FM_CONTOUR_OUTERMOST && m->contour_rule != FM_CONTOUR_YAW_MAP) ||
            (m->contour_map && !finite_all(m->contour_map, 2 * (size_t)m->n_contour)) ||
            !m->cand_b0 || (m->n_expr > 0 && !m->cand_deltas))
            return FM_E_ARG;
        for (int c = 0; c < m->n_contour; c++)
            if (m->contour_landmark[c] < 0 || m->contour_landmark[c] >= m->n_landmarks ||
                (c > 0 && m->contour_landmark[c] <= m->contour_landmark[c - 1]))
                return FM_E_ARG;
        size_t nc3 = (size_t)m->n_contour * (size_t)m->n_cand * 3;
        if (!finite_all(m->cand_b0, nc3) || !finite_all(m->cand_deltas, nc3 * (size_t)m->n_expr))
            return FM_E_ARG;
    }
    const fmt_verifier *vf = &m->verify;
    if (vf->n_ferns < 0 || vf->n_ferns > FM_MAX_FERNS)
        return FM_E_ARG;
    if (vf->n_ferns > 0) {
        if (vf->n_points < 2 || vf->n_points > FM_MAX_POINTS || vf->depth < 1 ||
            vf->depth > FM_MAX_FERN_DEPTH || !vf->point_landmark || !vf->point_offset ||
            !vf->pair || !vf->thresh || !vf->score || !(vf->unit > 0) || !isfinite(vf->unit) ||
            !finite_all(vf->point_offset, (size_t)vf->n_points * 3))
            return FM_E_ARG;
        for (int p = 0; p < vf->n_points; p++)
            if (vf->point_landmark[p] < 0 || vf->point_landmark[p] >= m->n_landmarks)
                return FM_E_ARG;
        for (size_t i = 0; i < (size_t)vf->n_ferns * (size_t)vf->depth * 2; i++)
            if (vf->pair[i] >= vf->n_points)
                return FM_E_ARG;
    }
    if (m->n_stages > 0 && !m->stages)
        return FM_E_ARG;
    if (!stages_ok(m->stages, m->n_stages, 0, m->n_landmarks, m->fern_depth, dim, 1))
        return FM_E_ARG;
    if (m->n_refine2d < 0 || m->n_refine2d > FM_MODEL_MAX_REFINE2D ||
        (m->n_refine2d > 0 && (!m->refine2d || m->refine2d_depth < 1 ||
                               m->refine2d_depth > FM_MAX_FERN_DEPTH)))
        return FM_E_ARG;
    if (!stages_ok(m->refine2d, m->n_refine2d, 1, m->n_landmarks, m->refine2d_depth,
                   2 * m->n_landmarks, 1))
        return FM_E_ARG;
    for (int t = 0; t < m->n_refine2d; t++)
        if (m->refine2d[t].rank > FM_MODEL_MAX_REFINE2D_RANK)
            return FM_E_ARG;
    return FM_OK;
}

/* The distinct (expression source, rotation source) pairs in (expr, rot)
 * order. The augmented translations are not stored: in Algorithm 2 the
 * translation of x_l = M_b x_l* is exactly T' whatever T_l* was
 * (docs/model-format.md), so pairs differing only in translation coincide.
 * (Pairs naming different shots with equal values are merged at load.) */
static fm_status init_pairs(const fmt_model *m, uint16_t **pairs, int *n_pairs)
{
    size_t ns = (size_t)m->n_setup;
    uint8_t *seen = calloc(ns * ns, 1);
    if (!seen)
        return FM_E_NOMEM;
    if (m->n_aug == 0)
        for (size_t i = 0; i < ns; i++)
            seen[i * ns + i] = 1;
    for (int i = 0; i < m->n_aug; i++)
        seen[(size_t)m->aug_expr_src[i] * ns + m->aug_rot_src[i]] = 1;
    size_t cnt = 0;
    for (size_t i = 0; i < ns * ns; i++)
        cnt += seen[i];
    if (cnt > FM_MAX_INIT) {
        free(seen);
        return FM_E_MODEL_LIMIT;
    }
    uint16_t *pr = malloc(cnt * 2 * sizeof *pr + 1);
    if (!pr) {
        free(seen);
        return FM_E_NOMEM;
    }
    size_t j = 0;
    for (size_t i = 0; i < ns * ns; i++)
        if (seen[i]) {
            pr[2 * j] = (uint16_t)(i / ns);
            pr[2 * j + 1] = (uint16_t)(i % ns);
            j++;
        }
    free(seen);
    *pairs = pr;
    *n_pairs = (int)cnt;
    return FM_OK;
}

/* A stage's scales and fern records: width values per bin, the fern's
 * coefficients in a stage with a basis, else its bins (the quantization of
 * the file comment). scale: width floats of scratch. */
static void put_bins(wbuf *b, const fmt_stage *s, int depth, int width, int bin_bits, float *scale)
{
    const int nbins = 1 << depth;
    const float qmax = bin_bits == 8 ? 127.0f : 32767.0f;
    for (int d = 0; d < width; d++) {
        float mx = 0;
        for (int k = 0; k < s->n_ferns; k++) {
            const float *v = s->rank > 0 ? s->ferns[k].coef : s->ferns[k].bins;
            for (int i = 0; i < nbins; i++) {
                float a = fabsf(v[(size_t)i * (size_t)width + (size_t)d]);
                mx = a > mx ? a : mx;
            }
        }
        /* A floor keeps the runtime's integer clamp bounds (1 / unit) in range. */
        scale[d] = mx / qmax > 1e-7f ? mx / qmax : 1e-7f;
        put_f32(b, scale[d]);
    }
    for (int k = 0; k < s->n_ferns; k++) {
        const fmt_fern *f = &s->ferns[k];
        const float *v = s->rank > 0 ? f->coef : f->bins;
        for (int j = 0; j < depth; j++) {
            put_u16(b, f->pair_a[j]);
            put_u16(b, f->pair_b[j]);
            put_u16(b, (unsigned)(uint16_t)f->thresh[j]);
        }
        int shift = 0;
        if (bin_bits == 8) {
            float r = 0;
            for (int i = 0; i < nbins * width; i++) {
                float a = fabsf(v[i]) / scale[i % width];
                r = a > r ? a : r;
            }
            while (shift < 7 && r * (float)(2 << shift) <= qmax)
                shift++;
        }
        put_u8(b, (unsigned)shift);
        put_u8(b, 0); /* reserved */
        float mul = (float)(1 << shift);
        for (int i = 0; i < nbins * width; i++) {
            float q = roundf(v[i] / scale[i % width] * mul);
            q = q > qmax ? qmax : (q < -qmax ? -qmax : q);
            int qi = (int)q;
            if (bin_bits == 8)
                put_u8(b, (unsigned)(uint8_t)(int8_t)qi);
            else
                put_u16(b, (unsigned)(uint16_t)(int16_t)qi);
        }
    }
}

/* Bytes of n stage records (docs/model-format.md); has_basis: the file's
 * flag, with which every record carries a rank field. */
static size_t stages_bytes(const fmt_stage *stages, int n, int depth, int dim, int bin_bits, int has_basis)
{
    size_t size = 0;
    for (int t = 0; t < n; t++) {
        const fmt_stage *s = &stages[t];
        const int width = s->rank > 0 ? s->rank : dim;
        size += 4 + (size_t)s->n_points * 14 + (size_t)width * 4 +
                (size_t)s->n_ferns * fm__model_fern_bytes(depth, width, bin_bits);
        if (has_basis)
            size += 4 + (size_t)s->rank * (size_t)dim * 4;
    }
    return size;
}

/* One stage record: points, with the basis flag the rank and basis, then
 * the scales and ferns (put_bins). scale: dim floats of scratch. */
static void put_stage(wbuf *b, const fmt_stage *s, int depth, int dim, int bin_bits, int has_basis, float *scale)
{
    put_u16(b, (unsigned)s->n_points);
    put_u16(b, (unsigned)s->n_ferns);
    for (int p = 0; p < s->n_points; p++) {
        put_u16(b, (unsigned)s->point_landmark[p]);
        for (int c = 0; c < 3; c++)
            put_f32(b, s->point_offset[3 * p + c]);
    }
    if (has_basis) {
        put_u16(b, (unsigned)s->rank);
        put_u16(b, 0); /* reserved */
        for (size_t i = 0; i < (size_t)s->rank * (size_t)dim; i++)
            put_f32(b, s->basis[i]);
    }
    put_bins(b, s, depth, s->rank > 0 ? s->rank : dim, bin_bits, scale);
}

/* The 2D landmark refinement section of m (n_refine2d >= 1): its counts,
 * then its stage records of 2 n_landmarks outputs. */
static void put_refine2d(wbuf *b, const fmt_model *m, int bin_bits, int has_basis, float *scale)
{
    put_u8(b, (unsigned)m->n_refine2d);
    put_u8(b, (unsigned)m->refine2d_depth);
    put_u16(b, 0); /* reserved */
    for (int t = 0; t < m->n_refine2d; t++)
        put_stage(b, &m->refine2d[t], m->refine2d_depth, 2 * m->n_landmarks, bin_bits, has_basis, scale);
}

fm_status fmt_model_serialize_ex(const fmt_model *m, int bin_bits, uint8_t **out, size_t *out_size)
{
    if (!out || !out_size || (bin_bits != 8 && bin_bits != 16))
        return FM_E_ARG;
    *out = NULL;
    *out_size = 0;
    fm_status st = check_model(m);
    if (st != FM_OK)
        return st;
    uint16_t *pairs = NULL;
    int n_pairs = 0;
    if ((st = init_pairs(m, &pairs, &n_pairs)) != FM_OK)
        return st;

    const int dim = fmt_dim(m->n_expr), depth = m->fern_depth;
    const size_t nl3 = (size_t)m->n_landmarks * 3;
    size_t size = FM_MODEL_HEADER_BYTES + (size_t)m->n_expr * FM_MODEL_NAME_BYTES +
                  nl3 * 4 * (1 + (size_t)m->n_expr) + (size_t)m->n_setup * (size_t)dim * 4 +
                  (size_t)n_pairs * 4;
    int has_basis = 0;
    for (int t = 0; t < m->n_stages; t++)
        has_basis |= m->stages[t].rank > 0;
    for (int t = 0; t < m->n_refine2d; t++)
        has_basis |= m->refine2d[t].rank > 0;
    size += stages_bytes(m->stages, m->n_stages, depth, dim, bin_bits, has_basis);
    const int rdim = 2 * m->n_landmarks;
    if (m->n_refine2d > 0)
        size += 4 + stages_bytes(m->refine2d, m->n_refine2d, m->refine2d_depth, rdim, bin_bits, has_basis);
    const size_t nc3 = (size_t)m->n_contour * (size_t)m->n_cand * 3;
    if (m->n_contour > 0)
        size += 8 + (size_t)m->n_contour * 10 + nc3 * 4 * (1 + (size_t)m->n_expr);
    const fmt_verifier *vf = &m->verify;
    if (vf->n_ferns > 0)
        size += 16 + (size_t)vf->n_points * 14 +
                (size_t)vf->n_ferns * ((size_t)vf->depth * 6 + ((size_t)2 << vf->depth));
    size += FM_MODEL_CRC_BYTES;
    if (size > 0xffffffffu) {
        free(pairs);
        return FM_E_MODEL_LIMIT;
    }
    wbuf b = {malloc(size), 0, size};
    float *scale = malloc((size_t)(dim > rdim ? dim : rdim) * sizeof *scale); /* rank <= dim */
    if (!b.p || !scale) {
        free(b.p);
        free(scale);
        free(pairs);
        return FM_E_NOMEM;
    }

    /* header */
    memcpy(b.p, FM_MODEL_MAGIC, 4);
    b.n = 4;
    put_u16(&b, FM_MODEL_FORMAT_VERSION);
    put_u16(&b, (m->n_contour > 0 ? FM_MODEL_FLAG_CONTOUR : 0u) |
                    (vf->n_ferns > 0 ? FM_MODEL_FLAG_VERIFY : 0u) |
                    (m->ibug68 && m->n_landmarks == 68 ? FM_MODEL_FLAG_IBUG68 : 0u) |
                    (m->n_refine2d > 0 ? FM_MODEL_FLAG_REFINE2D : 0u) |
                    (has_basis ? FM_MODEL_FLAG_BASIS : 0u)); /* flags */
    put_u32(&b, (uint32_t)size);
    put_u16(&b, (unsigned)m->n_expr);
    put_u16(&b, (unsigned)m->n_landmarks);
    put_u16(&b, (unsigned)m->n_setup);
    put_u16(&b, (unsigned)n_pairs);
    put_u8(&b, (unsigned)depth);
    put_u8(&b, (unsigned)m->n_stages);
    put_u8(&b, (unsigned)bin_bits);
    put_u8(&b, (uint8_t)m->hist_norm);
    put_u16(&b, (unsigned)m->image_w);
    put_u16(&b, (unsigned)m->image_h);
    put_f32(&b, m->focal);

    for (int e = 0; e < m->n_expr; e++) {
        char name[FM_MODEL_NAME_BYTES];
        memset(name, 0, sizeof name);
        size_t len = strnlen(m->expr_names[e], FMT_NAME_MAX);
        if (len > FM_MODEL_NAME_BYTES - 1)
            len = FM_MODEL_NAME_BYTES - 1;
        memcpy(name, m->expr_names[e], len);
        memcpy(b.p + b.n, name, sizeof name);
        b.n += sizeof name;
    }
    for (size_t i = 0; i < nl3; i++)
        put_f32(&b, m->b0[i]);
    for (size_t i = 0; i < nl3 * (size_t)m->n_expr; i++)
        put_f32(&b, m->deltas[i]);
    for (size_t i = 0; i < (size_t)m->n_setup * (size_t)dim; i++)
        put_f32(&b, m->setup_x[i]);
    for (int i = 0; i < 2 * n_pairs; i++)
        put_u16(&b, pairs[i]);

    for (int t = 0; t < m->n_stages; t++)
        put_stage(&b, &m->stages[t], depth, dim, bin_bits, has_basis, scale);
    if (m->n_contour > 0) { /* the optional contour section */
        put_u16(&b, (unsigned)m->n_contour);
        put_u16(&b, (unsigned)m->n_cand);
        put_u16(&b, (unsigned)m->contour_rule);
        put_u16(&b, 0); /* reserved */
        for (int c = 0; c < m->n_contour; c++)
            put_u16(&b, (unsigned)m->contour_landmark[c]);
        for (int i = 0; i < 2 * m->n_contour; i++)
            put_f32(&b, m->contour_map ? m->contour_map[i] : 0.0f);
        for (size_t i = 0; i < nc3; i++)
            put_f32(&b, m->cand_b0[i]);
        for (size_t i = 0; i < nc3 * (size_t)m->n_expr; i++)
            put_f32(&b, m->cand_deltas[i]);
    }
    if (vf->n_ferns > 0) { /* the optional verifier section */
        put_u16(&b, (unsigned)vf->n_points);
        put_u8(&b, (unsigned)vf->depth);
        put_u8(&b, 0); /* reserved */
        put_u16(&b, (unsigned)vf->n_ferns);
        put_u16(&b, 0); /* reserved */
        put_f32(&b, vf->unit);
        put_u32(&b, (uint32_t)vf->threshold);
        for (int p = 0; p < vf->n_points; p++) {
            put_u16(&b, (unsigned)vf->point_landmark[p]);
            for (int c = 0; c < 3; c++)
                put_f32(&b, vf->point_offset[3 * p + c]);
        }
        const int nbv = 1 << vf->depth;
        for (int k = 0; k < vf->n_ferns; k++) {
            for (int j = 0; j < vf->depth; j++) {
                size_t o = (size_t)k * (size_t)vf->depth + (size_t)j;
                put_u16(&b, vf->pair[2 * o]);
                put_u16(&b, vf->pair[2 * o + 1]);
                put_u16(&b, (unsigned)(uint16_t)vf->thresh[o]);
            }
            for (int i = 0; i < nbv; i++)
                put_u16(&b, (unsigned)(uint16_t)vf->score[(size_t)k * (size_t)nbv + (size_t)i]);
        }
    }
    if (m->n_refine2d > 0) /* the optional 2D landmark refinement section */
        put_refine2d(&b, m, bin_bits, has_basis, scale);
    put_u32(&b, fm__crc32(0, b.p, b.n));
    free(scale);
    free(pairs);
    if (b.n != size) { /* cannot happen: sizes computed above */
        free(b.p);
        return FM_E_ARG;
    }
    *out = b.p;
    *out_size = b.n;
    return FM_OK;
}

fm_status fmt_model_serialize(const fmt_model *m, uint8_t **out, size_t *out_size)
{
    return fmt_model_serialize_ex(m, 8, out, out_size);
}

fm_status fmt_model_write(const fmt_model *m, const char *path, char *err, size_t err_size)
{
    uint8_t *buf = NULL;
    size_t n = 0;
    if (err && err_size)
        err[0] = 0;
    fm_status st = fmt_model_serialize(m, &buf, &n);
    if (st != FM_OK) {
        if (err && err_size)
            snprintf(err, err_size, "%s: cannot serialize the model: %s", path ? path : "(null)",
                     fm_strerror(st));
        return st;
    }
    FILE *f = path ? fopen(path, "wb") : NULL;
    if (!f) {
        if (err && err_size)
            snprintf(err, err_size, "%s: cannot open for writing", path ? path : "(null)");
        free(buf);
        return FM_E_IO;
    }
    size_t w = fwrite(buf, 1, n, f);
    int bad = w != n;
    bad |= fclose(f) != 0;
    free(buf);
    if (bad) {
        if (err && err_size)
            snprintf(err, err_size, "%s: write failed (disk full?)", path);
        remove(path);
        return FM_E_IO;
    }
    return FM_OK;
}
