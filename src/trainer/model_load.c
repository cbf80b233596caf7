/*
 * model_load.c - a model.bin back into the trainer's fmt_model, through the
 * runtime's own parser (fm_model_init: every check of docs/model-format.md),
 * so an existing model can be re-written (fmtrain --rebasis: the same ferns,
 * their bins factored in a basis). The bins come back as the values the
 * runtime uses (q << lshift times unit), so writing them again at the same
 * bit depth gives the same scales and codes up to float rounding. The
 * initial shape pairs come back merged (as fm_model_init merges them), which
 * leaves the tracking unchanged. Training statistics are not in the file.
 */
#include <stdlib.h>
#include <string.h>

#include "model.h"
#include "runtime/format/model_internal.h"

static void *dup_mem(const void *p, size_t n)
{
    void *q = malloc(n ? n : 1);
    if (q && n)
        memcpy(q, p, n);
    return q;
}

static int32_t *dup_u16_as_i32(const uint16_t *p, size_t n)
{
    int32_t *q = malloc((n ? n : 1) * sizeof *q);
    for (size_t i = 0; q && i < n; i++)
        q[i] = p[i];
    return q;
}

/* One stage's points, tests and bins (and basis and coefficients when the
 * stage has one). 0 when out of memory. */
static int load_stage(const fm_model *fm, const fm__stage *s, fmt_stage *st)
{
    const int dim = fm->dim, depth = fm->depth, nb = 1 << depth;
    st->n_points = s->n_points;
    st->point_landmark = dup_u16_as_i32(s->point_lm, (size_t)s->n_points);
    st->point_offset = dup_mem(s->point_off, (size_t)s->n_points * 3 * sizeof(float));
    st->n_ferns = s->n_ferns;
    st->ferns = calloc((size_t)(s->n_ferns ? s->n_ferns : 1), sizeof *st->ferns);
    if (!st->point_landmark || !st->point_offset || !st->ferns)
        return 0;
    if (s->rank > 0) {
        st->basis = malloc((size_t)s->rank * (size_t)dim * sizeof *st->basis);
        if (!st->basis)
            return 0;
        for (int j = 0; j < s->rank; j++)
            memcpy(st->basis + (size_t)j * dim, s->basis + (size_t)j * (size_t)fm->dim_pad,
                   (size_t)dim * sizeof(float));
        st->rank = s->rank;
    }
    const int width = s->rank > 0 ? s->rank : dim;
    for (int k = 0; k < s->n_ferns; k++) {
        fmt_fern *f = &st->ferns[k];
        for (int j = 0; j < depth; j++) {
            size_t o = (size_t)k * (size_t)depth + (size_t)j;
            f->pair_a[j] = s->pairs[2 * o];
            f->pair_b[j] = s->pairs[2 * o + 1];
            f->thresh[j] = s->thresh[o];
        }
        f->bins = malloc((size_t)nb * (size_t)dim * sizeof *f->bins);
        float *vals = s->rank > 0 ? malloc((size_t)nb * (size_t)width * sizeof *vals) : f->bins;
        if (!f->bins || !vals) {
            if (vals != f->bins)
                free(vals);
            return 0;
        }
        for (int i = 0; i < nb; i++)
            for (int d = 0; d < width; d++) {
                size_t o = ((size_t)k * (size_t)nb + (size_t)i) * (size_t)s->row_len + (size_t)d;
                vals[(size_t)i * width + d] = (float)fm__stage_bin_value(s, (size_t)k, o) * s->unit[d];
            }
        if (s->rank > 0) { /* the bins as the expansion of the coefficients */
            f->coef = vals;
            for (int i = 0; i < nb; i++)
                for (int d = 0; d < dim; d++) {
                    float v = 0;
                    for (int j = 0; j < s->rank; j++)
                        v += vals[(size_t)i * width + j] * st->basis[(size_t)j * dim + d];
                    f->bins[(size_t)i * dim + d] = v;
                }
        }
    }
    return 1;
}

/* The optional contour and verifier sections. 0 when out of memory. */
static int load_sections(const fm_model *fm, fmt_model *m)
{
    if (fm->n_contour > 0) {
        const size_t nc3 = (size_t)fm->n_contour * (size_t)fm->n_cand * 3;
        m->n_contour = fm->n_contour;
        m->n_cand = fm->n_cand;
        m->contour_rule = fm->contour_rule;
        m->contour_landmark = dup_u16_as_i32(fm->contour_lm, (size_t)fm->n_contour);
        m->contour_map = dup_mem(fm->contour_map, (size_t)fm->n_contour * 2 * sizeof(float));
        m->cand_b0 = dup_mem(fm->cand_b0, nc3 * sizeof(float));
        m->cand_deltas = dup_mem(fm->cand_deltas, nc3 * (size_t)fm->n_expr * sizeof(float));
        if (!m->contour_landmark || !m->contour_map || !m->cand_b0 || !m->cand_deltas)
            return 0;
    }
    if (fm->verify_ferns > 0) {
        fmt_verifier *v = &m->verify;
        const fm__stage *vp = &fm->verify_points;
        const size_t nt = (size_t)fm->verify_ferns * (size_t)fm->verify_depth;
        v->n_points = vp->n_points;
        v->point_landmark = dup_u16_as_i32(vp->point_lm, (size_t)vp->n_points);
        v->point_offset = dup_mem(vp->point_off, (size_t)vp->n_points * 3 * sizeof(float));
        v->depth = fm->verify_depth;
        v->n_ferns = fm->verify_ferns;
        v->pair = dup_mem(fm->verify_pairs, nt * 2 * sizeof(uint16_t));
        v->thresh = dup_mem(fm->verify_thresh, nt * sizeof(int16_t));
        v->score = dup_mem(fm->verify_score,
                           ((size_t)fm->verify_ferns << fm->verify_depth) * sizeof(int16_t));
        v->unit = fm->verify_unit;
        v->threshold = fm->verify_threshold;
        if (!v->point_landmark || !v->point_offset || !v->pair || !v->thresh || !v->score)
            return 0;
    }
    return 1;
}

/* Everything but the stages and the optional sections. 0 when out of memory. */
static int load_user(const fm_model *fm, fmt_model *m)
{
    const size_t nl3 = (size_t)fm->n_landmarks * 3;
    m->n_expr = fm->n_expr;
    m->n_landmarks = fm->n_landmarks;
    m->focal = fm->focal;
    m->image_w = fm->image_w;
    m->image_h = fm->image_h;
    m->hist_norm = fm->hist_norm;
    m->ibug68 = fm->ibug68;
    m->fern_depth = fm->depth;
    m->expr_names = dup_mem(fm->names, (size_t)fm->n_expr * FMT_NAME_MAX);
    m->b0 = dup_mem(fm->b0, nl3 * sizeof(float));
    m->deltas = dup_mem(fm->deltas, nl3 * (size_t)fm->n_expr * sizeof(float));
    m->n_setup = fm->n_setup;
    m->setup_x = dup_mem(fm->setup_x, (size_t)fm->n_setup * (size_t)fm->dim * sizeof(float));
    m->n_aug = fm->n_init;
    m->aug_expr_src = malloc((size_t)fm->n_init * sizeof *m->aug_expr_src);
    m->aug_rot_src = malloc((size_t)fm->n_init * sizeof *m->aug_rot_src);
    if (!m->expr_names || !m->b0 || !m->deltas || !m->setup_x || !m->aug_expr_src || !m->aug_rot_src)
        return 0;
    for (int i = 0; i < fm->n_init; i++) {
        m->aug_expr_src[i] = fm->init_pairs[2 * i];
        m->aug_rot_src[i] = fm->init_pairs[2 * i + 1];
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
    void *mem = malloc(need);
    if (!mem)
        return FM_E_NOMEM;
    fm_model *fm = NULL;
    if ((st = fm_model_init(mem, need, data, size, &fm)) != FM_OK) {
        free(mem);
        return st;
    }
    int ok = load_user(fm, m);
    m->n_stages = fm->n_stages;
    m->stages = calloc((size_t)(fm->n_stages ? fm->n_stages : 1), sizeof *m->stages);
    ok = ok && m->stages;
    for (int t = 0; ok && t < fm->n_stages; t++)
        ok = load_stage(fm, &fm->stages[t], &m->stages[t]);
    ok = ok && load_sections(fm, m);
    free(mem);
    if (!ok) {
        fmt_model_free(m);
        return FM_E_NOMEM;
    }
    return FM_OK;
}
