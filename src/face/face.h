/*
 * face.h - the face model of libfm's offline side (fmface, fmsynth, fmtrain):
 * a generic or user-specific morphable face with named expression blendshapes
 * and a landmark map. Float, heap-allocated; never used by the runtime.
 *
 *   X(w_id, w_ex) = neutral + sum_i w_id[i] * id_basis[i] + sum_j w_ex[j] * expr_basis[j]
 *
 * (all bases are deltas from the neutral, n_verts xyz triples each). A
 * FaceWarehouse-style bilinear core tensor may be held instead of, or besides,
 * the linear identity basis (see core_* below).
 *
 * Axes: +Y up, +Z out of the face, +X the subject's left; centimetres.
 * Names ending _L / _R are the subject's own side.
 */
#ifndef FM_FACE_H
#define FM_FACE_H

#include <stddef.h>
#include <stdio.h>
#include <stdint.h>

#include "fm.h"

#define FMF_NAME_MAX 32 /* bytes of an expression name, with the NUL */

/* One 2D landmark as a surface point: w0*V[v0] + w1*V[v1] + w2*V[v2].
 * A plain vertex landmark has v = {k, k, k}, w = {1, 0, 0}. */
typedef struct fmf_landmark {
    int32_t v[3];
    float w[3];
    uint8_t silhouette; /* 1: a contour point that slides on the silhouette (jaw line) */
} fmf_landmark;

typedef struct fmf_face {
    int32_t n_verts;
    float *neutral; /* n_verts * 3 */

    int32_t n_id;     /* linear identity modes (0 if none) */
    float *id_basis;  /* n_id * n_verts * 3 deltas */
    float *id_sigma;  /* n_id: prior standard deviation of each weight (1 for unit-variance PCA) */

    int32_t n_expr;
    char (*expr_names)[FMF_NAME_MAX]; /* n_expr names, NUL-terminated */
    float *expr_basis;                /* n_expr * n_verts * 3 deltas */

    /* Optional bilinear core tensor C (FaceWarehouse): vertex x identity x
     * expression, stored as core[((v3 * core_n_id) + i) * core_n_expr + e]
     * with v3 in [0, 3 * n_verts). core_u_exp (core_n_expr x n_expr, row-major)
     * maps the model's named expressions to tensor expression weights
     * (paper Eq. 3's truncated U_exp); NULL when core_n_id == 0. */
    int32_t core_n_id, core_n_expr;
    float *core;
    float *core_u_exp;

    int32_t n_landmarks;
    fmf_landmark *landmarks;
    int32_t ibug68; /* 1: the landmarks are the 68 iBUG points in iBUG order (header flag bit 0,
                       written only when n_landmarks is 68) */

    /* Optional mesh for rendering (n_tris == 0: none). */
    int32_t n_tris;
    int32_t *tris;   /* n_tris * 3 vertex indices, counter-clockwise seen from outside */
    float *tri_uv;   /* NULL or n_tris * 6: (u, v) per corner, OBJ convention (v up) */
    uint8_t *vert_rgb; /* NULL or n_verts * 3: per-vertex albedo */

    /* Optional texture, row 0 at the top, tex_channels 1 (gray) or 3 (RGB). */
    int32_t tex_w, tex_h, tex_channels;
    uint8_t *texture;
} fmf_face;

/* All fields zero: an empty model. */
void fmf_face_init(fmf_face *face);
/* Free every array and reset to empty. Safe on an empty or NULL face. */
void fmf_face_free(fmf_face *face);

/* Position of landmark k for the given weights (NULL = all zero), xyz in out. */
void fmf_face_landmark_point(const fmf_face *face, int k, const float *w_id, const float *w_ex,
                             float out[3]);

/* The whole mesh for the given weights (NULL = all zero): n_verts * 3 floats. */
void fmf_face_eval(const fmf_face *face, const float *w_id, const float *w_ex, float *out);

/* Index of the named expression, or -1. */
int fmf_face_find_expr(const fmf_face *face, const char *name);

/*
 * The face-model file (".fmf"), documented byte for byte in
 * docs/face-model-format.md. Both return FM_OK or an error code, and on error
 * write a one-line message naming the file and the problem into err
 * (err_size bytes, may be 0). fmf_face_read leaves *face empty on error.
 */
fm_status fmf_face_write(const fmf_face *face, const char *path, char *err, size_t err_size);
/* The same file to an open stream (the tools write it through
 * tools/io/outfile.h); name is for messages. FM_OK, FM_E_ARG (a face that
 * fails fmf_face_check), FM_E_IO (a write error). */
fm_status fmf_face_write_stream(const fmf_face *face, FILE *f, const char *name, char *err,
                                size_t err_size);
fm_status fmf_face_read(fmf_face *face, const char *path, char *err, size_t err_size);

#endif /* FM_FACE_H */
