/*
 * model_load.c - a model.bin back into the trainer's fmt_model, so an
 * existing model can be re-written (fmtrain --rebasis: the same ferns, their
 * bins factored in a basis). The runtime's parser checks the file first
 * (fm_model_measure: every rule of docs/model-format.md), so the walk below
 * over the byte table needs no checks of its own. Bins come back as the
 * values the runtime uses (q scale 2^-shift), a basis stage with its basis,
 * coefficients and their expansion. Training statistics are not in the file.
 */
#include <stdlib.h>
#include <string.h>

#include "model.h"
#include "runtime/format/byteorder.h"
#include "runtime/format/model_format.h"

typedef struct {
    const uint8_t *p;
    size_t pos;
} rd;

static unsigned u8(rd *r)
{
    return r->p[r->pos++];
}
static unsigned u16(rd *r)
{
    r->pos += 2;
    return fm__get_le16(r->p + r->pos - 2);
}
static uint32_t u32(rd *r)
{
    r->pos += 4;
    return fm__get_le32(r->p + r->pos - 4);
}
static float f32(rd *r)
{
    return fm__bits_f32(u32(r));
}
static int16_t s16(rd *r)
{
    unsigned u = u16(r);
    return (int16_t)(u >= 32768u ? (int)u - 65536 : (int)u);
}

/* n floats into a new array (NULL when out of memory). */
static float *floats(rd *r, size_t n)
{
    float *a = malloc((n ? n : 1) * sizeof *a);
    for (size_t i = 0; a && i < n; i++)
        a[i] = f32(r);
    return a;
}

/* np points (u16 landmark, 3 f32) into new arrays; 0 when out of memory. */
static int points(rd *r, int np, int32_t **lm, float **off)
{
    *lm = malloc((size_t)(np ? np : 1) * sizeof **lm);
    *off = malloc((size_t)(np ? np : 1) * 3 * sizeof **off);
    for (int i = 0; *lm && *off && i < np; i++) {
        (*lm)[i] = (int32_t)u16(r);
        for (int c = 0; c < 3; c++)
            (*off)[3 * i + c] = f32(r);
    }
    return *lm && *off;
}

/* One stage record; 0 when out of memory. */
static int load_stage(rd *r, int dim, int depth, int bits, int has_basis, fmt_stage *st)
{
    const int nb = 1 << depth;
    st->n_points = (int32_t)u16(r);
    st->n_ferns = (int32_t)u16(r);
    st->ferns = calloc((size_t)(st->n_ferns ? st->n_ferns : 1), sizeof *st->ferns);
    if (!st->ferns || !points(r, st->n_points, &st->point_landmark, &st->point_offset))
        return 0;
    if (has_basis) {
        st->rank = (int32_t)u16(r);
        (void)u16(r); /* reserved */
        if (st->rank > 0 && !(st->basis = floats(r, (size_t)st->rank * (size_t)dim)))
            return 0;
    }
    const int width = st->rank > 0 ? st->rank : dim;
    float scale[2 * FM_MAX_LANDMARKS > FM_MAX_EXPR + 7 ? 2 * FM_MAX_LANDMARKS : FM_MAX_EXPR + 7];
    for (int d = 0; d < width; d++)
        scale[d] = f32(r);
    for (int k = 0; k < st->n_ferns; k++) {
        fmt_fern *f = &st->ferns[k];
        for (int j = 0; j < depth; j++) {
            f->pair_a[j] = (uint16_t)u16(r);
            f->pair_b[j] = (uint16_t)u16(r);
            f->thresh[j] = s16(r);
        }
        const float step = 1.0f / (float)(1 << u8(r)); /* 2^-shift */
        (void)u8(r);
        f->bins = malloc((size_t)nb * (size_t)dim * sizeof *f->bins);
        float *v = st->rank > 0 ? malloc((size_t)nb * (size_t)width * sizeof *v) : f->bins;
        if (!f->bins || !v) {
            if (v != f->bins)
                free(v);
            return 0;
        }
        for (int i = 0; i < nb * width; i++) {
            int q = bits == 8 ? (int)(int8_t)u8(r) : (int)s16(r);
            v[i] = (float)q * scale[i % width] * step;
        }
        if (st->rank > 0) { /* the bins as the expansion of the coefficients */
            f->coef = v;
            for (int i = 0; i < nb; i++)
                for (int d = 0; d < dim; d++) {
                    float s = 0;
                    for (int j = 0; j < st->rank; j++)
                        s += v[(size_t)i * width + j] * st->basis[(size_t)j * dim + d];
                    f->bins[(size_t)i * dim + d] = s;
                }
        }
    }
    return 1;
}

/* The optional contour and verifier sections; 0 when out of memory. */
static int load_sections(rd *r, unsigned flags, fmt_model *m)
{
    if (flags & FM_MODEL_FLAG_CONTOUR) {
        m->n_contour = (int32_t)u16(r);
        m->n_cand = (int32_t)u16(r);
        m->contour_rule = (int32_t)u16(r);
        (void)u16(r);
        const size_t nc3 = (size_t)m->n_contour * (size_t)m->n_cand * 3;
        m->contour_landmark = malloc((size_t)m->n_contour * sizeof *m->contour_landmark);
        if (!m->contour_landmark)
            return 0;
        for (int c = 0; c < m->n_contour; c++)
            m->contour_landmark[c] = (int32_t)u16(r);
        if (!(m->contour_map = floats(r, 2 * (size_t)m->n_contour)) ||
            !(m->cand_b0 = floats(r, nc3)) || !(m->cand_deltas = floats(r, nc3 * (size_t)m->n_expr)))
            return 0;
    }
    if (flags & FM_MODEL_FLAG_VERIFY) {
        fmt_verifier *v = &m->verify;
        v->n_points = (int32_t)u16(r);
        v->depth = (int32_t)u8(r);
        (void)u8(r);
        v->n_ferns = (int32_t)u16(r);
        (void)u16(r);
        v->unit = f32(r);
        v->threshold = (int32_t)u32(r);
        if (!points(r, v->n_points, &v->point_landmark, &v->point_offset))
            return 0;
        const size_t nt = (size_t)v->n_ferns * (size_t)v->depth, nb = (size_t)1 << v->depth;
        v->pair = malloc(nt * 2 * sizeof *v->pair);
        v->thresh = malloc(nt * sizeof *v->thresh);
        v->score = malloc((size_t)v->n_ferns * nb * sizeof *v->score);
        if (!v->pair || !v->thresh || !v->score)
            return 0;
        for (int k = 0; k < v->n_ferns; k++) {
            for (int j = 0; j < v->depth; j++) {
                size_t o = (size_t)k * (size_t)v->depth + (size_t)j;
                v->pair[2 * o] = (uint16_t)u16(r);
                v->pair[2 * o + 1] = (uint16_t)u16(r);
                v->thresh[o] = s16(r);
            }
            for (size_t i = 0; i < nb; i++)
                v->score[(size_t)k * nb + i] = s16(r);
        }
    }
    return 1;
}

/* The header, names, blendshapes, setup vectors and initial pairs; 0 when
 * out of memory. */
static int load_user(rd *r, fmt_model *m, unsigned *flags, int *bits)
{
    r->pos = 6;
    *flags = u16(r);
    (void)u32(r); /* file size */
    m->n_expr = (int32_t)u16(r);
    m->n_landmarks = (int32_t)u16(r);
    m->n_setup = (int32_t)u16(r);
    m->n_aug = (int32_t)u16(r);
    m->fern_depth = (int32_t)u8(r);
    m->n_stages = (int32_t)u8(r);
    *bits = (int)u8(r);
    m->hist_norm = (int32_t)u8(r);
    m->image_w = (int32_t)u16(r);
    m->image_h = (int32_t)u16(r);
    m->focal = f32(r);
    m->ibug68 = (*flags & FM_MODEL_FLAG_IBUG68) != 0;
    const size_t nl3 = (size_t)m->n_landmarks * 3, dim = (size_t)fmt_dim(m->n_expr);
    m->expr_names = malloc((size_t)(m->n_expr ? m->n_expr : 1) * FMT_NAME_MAX);
    if (!m->expr_names)
        return 0;
    memcpy(m->expr_names, r->p + r->pos, (size_t)m->n_expr * FM_MODEL_NAME_BYTES);
    r->pos += (size_t)m->n_expr * FM_MODEL_NAME_BYTES;
    if (!(m->b0 = floats(r, nl3)) || !(m->deltas = floats(r, nl3 * (size_t)m->n_expr)) ||
        !(m->setup_x = floats(r, (size_t)m->n_setup * dim)))
        return 0;
    m->aug_expr_src = malloc((size_t)m->n_aug * sizeof *m->aug_expr_src);
    m->aug_rot_src = malloc((size_t)m->n_aug * sizeof *m->aug_rot_src);
    if (!m->aug_expr_src || !m->aug_rot_src)
        return 0;
    for (int i = 0; i < m->n_aug; i++) {
        m->aug_expr_src[i] = (uint16_t)u16(r);
        m->aug_rot_src[i] = (uint16_t)u16(r);
    }
    return 1;
}

fm_status fmt_model_load(const void *data, size_t size, fmt_model *m)
{
    if (!data || !m)
        return FM_E_ARG;
    fmt_model_init(m);
    size_t need = 0;
    fm_status st = fm_model_measure(data, size, &need);
    if (st != FM_OK)
        return st;
    rd r = {data, 0};
    unsigned flags = 0;
    int bits = 8;
    int ok = load_user(&r, m, &flags, &bits);
    if (ok)
        ok = (m->stages = calloc((size_t)(m->n_stages ? m->n_stages : 1), sizeof *m->stages)) != NULL;
    for (int t = 0; ok && t < m->n_stages; t++)
        ok = load_stage(&r, fmt_dim(m->n_expr), m->fern_depth, bits, (flags & FM_MODEL_FLAG_BASIS) != 0,
                        &m->stages[t]);
    ok = ok && load_sections(&r, flags, m);
    if (ok && (flags & FM_MODEL_FLAG_REFINE2D)) { /* the 2D refinement, after the verifier */
        m->n_refine2d = (int32_t)u8(&r);
        m->refine2d_depth = (int32_t)u8(&r);
        (void)u16(&r);
        ok = (m->refine2d = calloc((size_t)m->n_refine2d, sizeof *m->refine2d)) != NULL;
        for (int t = 0; ok && t < m->n_refine2d; t++)
            ok = load_stage(&r, 2 * m->n_landmarks, m->refine2d_depth, bits, (flags & FM_MODEL_FLAG_BASIS) != 0,
                            &m->refine2d[t]);
    }
    if (!ok) {
        fmt_model_free(m);
        return FM_E_NOMEM;
    }
    return FM_OK;
}
