/*
 * face.c - the in-memory face model: init/free and evaluation of the linear
 * model  X = neutral + sum_i w_id[i] id_basis[i] + sum_j w_ex[j] expr_basis[j].
 *
 * The bilinear core tensor (core_*), when present, is data for the trainer's
 * fit; it is not applied here (it is another parametrisation of the identity
 * and expression space, not an additive term).
 */
#include "face.h"

#include <stdlib.h>
#include <string.h>

void fmf_face_init(fmf_face *face)
{
    if (face)
        memset(face, 0, sizeof *face);
}

void fmf_face_free(fmf_face *face)
{
    if (!face)
        return;
    free(face->neutral);
    free(face->id_basis);
    free(face->id_sigma);
    free(face->expr_names);
    free(face->expr_basis);
    free(face->core);
    free(face->core_u_exp);
    free(face->landmarks);
    free(face->tris);
    free(face->tri_uv);
    free(face->vert_rgb);
    free(face->texture);
    fmf_face_init(face);
}

/* out += w * basis, over n floats. */
static void axpy(float *out, const float *basis, float w, size_t n)
{
    for (size_t i = 0; i < n; i++)
        out[i] += w * basis[i];
}

/* Position of vertex v for the weights (either may be NULL = all zero), with
 * the same float operations in the same order as fmf_face_eval, so a vertex
 * landmark equals the evaluated mesh bit for bit. */
static void vertex_point(const fmf_face *face, int32_t v, const float *w_id, const float *w_ex,
                         float out[3])
{
    size_t stride = (size_t)face->n_verts * 3, o = (size_t)v * 3;
    memcpy(out, face->neutral + o, 3 * sizeof *out);
    if (w_id && face->id_basis)
        for (int32_t i = 0; i < face->n_id; i++)
            if (w_id[i] != 0.0f)
                axpy(out, face->id_basis + (size_t)i * stride + o, w_id[i], 3);
    if (w_ex && face->expr_basis)
        for (int32_t j = 0; j < face->n_expr; j++)
            if (w_ex[j] != 0.0f)
                axpy(out, face->expr_basis + (size_t)j * stride + o, w_ex[j], 3);
}

void fmf_face_landmark_point(const fmf_face *face, int k, const float *w_id, const float *w_ex,
                             float out[3])
{
    out[0] = out[1] = out[2] = 0.0f;
    if (!face || k < 0 || k >= face->n_landmarks || !face->neutral || !face->landmarks)
        return;
    const fmf_landmark *lm = &face->landmarks[k];
    if (lm->w[0] == 1.0f && lm->w[1] == 0.0f && lm->w[2] == 0.0f) {
        vertex_point(face, lm->v[0], w_id, w_ex, out);
        return;
    }
    for (int t = 0; t < 3; t++) {
        float p[3];
        if (lm->w[t] == 0.0f)
            continue;
        vertex_point(face, lm->v[t], w_id, w_ex, p);
        axpy(out, p, lm->w[t], 3);
    }
}

void fmf_face_eval(const fmf_face *face, const float *w_id, const float *w_ex, float *out)
{
    if (!face || !face->neutral || face->n_verts <= 0)
        return;
    size_t n = (size_t)face->n_verts * 3;
    memcpy(out, face->neutral, n * sizeof *out);
    if (w_id && face->id_basis)
        for (int32_t i = 0; i < face->n_id; i++)
            if (w_id[i] != 0.0f)
                axpy(out, face->id_basis + (size_t)i * n, w_id[i], n);
    if (w_ex && face->expr_basis)
        for (int32_t j = 0; j < face->n_expr; j++)
            if (w_ex[j] != 0.0f)
                axpy(out, face->expr_basis + (size_t)j * n, w_ex[j], n);
}

int fmf_face_find_expr(const fmf_face *face, const char *name)
{
    if (!face || !name || !face->expr_names)
        return -1;
    for (int32_t j = 0; j < face->n_expr; j++)
        if (strncmp(face->expr_names[j], name, FMF_NAME_MAX) == 0)
            return (int)j;
    return -1;
}
