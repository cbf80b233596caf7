/*
 * face_import.h - reading other face-model layouts into an fmf_face:
 * a strict Wavefront OBJ reader, the text landmark map, and the importers
 * behind `fmface import` (ICT FaceKit, a directory of OBJ blendshapes,
 * FaceWarehouse shape.bs with an optional bilinear core tensor).
 *
 * Every function returns FM_OK or an fm_status and, on error, writes a
 * one-line message into err naming the file (and the line, for text files):
 * "path:line: problem". Outputs are left empty on error.
 */
#ifndef FM_FACE_IMPORT_H
#define FM_FACE_IMPORT_H

#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

#include "face.h"

/* ---- OBJ ------------------------------------------------------------------ */

/* What an OBJ file holds. Faces are triangulated on reading: a polygon of k
 * corners (k >= 3) becomes the fan (0,1,2), (0,2,3), ... (a quad gives two
 * triangles). Indices are 0-based after reading. */
typedef struct fmf_obj {
    int32_t n_v;
    float *v;          /* n_v * 3 positions */
    uint8_t *v_rgb;    /* NULL, or n_v * 3 colours when every v line has "x y z r g b" (0..1) */
    int32_t n_vt;
    float *vt;         /* n_vt * 2 (u, v) */
    int32_t n_vn;      /* normals are counted and index-checked, not kept */
    int32_t n_faces;   /* f lines */
    int32_t n_tris;
    int32_t *tri_v;    /* n_tris * 3 vertex indices */
    int32_t *tri_vt;   /* n_tris * 3 texture-coordinate indices, -1 where a corner has none */
    int32_t n_tri_vt_missing; /* corners without a vt */
    char mtllib[256];  /* the first mtllib name, or "" */
} fmf_obj;

/* Read path strictly: every line must be empty, a # comment, or one of
 * v (3, 4 or 6 numbers), vt (2 or 3), vn (3), f (>= 3 corners written v,
 * v/vt, v//vn or v/vt/vn; 1-based or negative = relative indices, checked
 * against the elements read so far), mtllib, usemtl, o, g, s, l, p.
 * Anything else, a missing or extra number, a non-finite number or an index
 * out of range is FM_E_PARSE with "path:line: ...". */
fm_status fmf_obj_read(const char *path, fmf_obj *obj, char *err, size_t err_size);
/* The same, for a shape that must have exactly expect_v vertices (> 0): a
 * different count is FM_E_PARSE at the line where it shows (the first extra
 * v line, or the end of the file), naming ref (e.g. the neutral's path). */
fm_status fmf_obj_read_shape(const char *path, int32_t expect_v, const char *ref, fmf_obj *obj, char *err,
                             size_t err_size);
void fmf_obj_free(fmf_obj *obj);

/* ---- landmark map ---------------------------------------------------------- */

/* A text landmark map: '#' starts a comment; each other non-blank line is
 * "index vertex" or "index v0 v1 v2 w0 w1 w2" (the point w0 V[v0] + w1 V[v1]
 * + w2 V[v2]). Indices are 0-based, each of 0..n-1 exactly once (any order);
 * vertex indices must be < n_verts, weights finite and summing to 1 (within
 * FMF_BARY_SUM_TOL). One optional line "silhouette SPEC" (SPEC as for
 * fmf_set_silhouette, e.g. "silhouette 0-14") flags the map's contour
 * landmarks, so a model imported with the map slides its jaw line without
 * --silhouette; without it the flags are left 0. One optional line
 * "layout ibug68" says the map's 68 points are iBUG's in iBUG order:
 * *ibug68 (may be NULL) gets 1 then, else 0. *out is malloc'd. */
fm_status fmf_landmark_map_read(const char *path, int32_t n_verts, fmf_landmark **out, int32_t *n_out,
                                int32_t *ibug68, char *err, size_t err_size);

/* Set the silhouette flags of face's landmarks from spec: "none", or a
 * comma-separated list of indices and inclusive ranges, e.g. "0-14" or
 * "0-16,27". Flags not named are cleared. FM_E_ARG on a bad spec or an index
 * >= n_landmarks. */
fm_status fmf_set_silhouette(fmf_face *face, const char *spec, char *err, size_t err_size);

/* ---- importers ------------------------------------------------------------- */

typedef struct fmf_import_opts {
    const char *landmarks;  /* --landmarks MAP: replaces the layout's own landmarks */
    const char *silhouette; /* --silhouette SPEC; NULL: the map's own line, else the importer's default */
    float scale;            /* multiply every position and delta (0 means 1) */
    const char *neutral;    /* import obj: the neutral's file name in DIR (NULL: the one *neutral*.obj) */
    const char *core;       /* import facewarehouse: --core FILE */
    const char *core_order; /* --core-order, e.g. "id,expr,vert" (the default) */
    const char *names;      /* import facewarehouse: --names FILE */
    FILE *log;              /* progress and notes (NULL: silent) */
} fmf_import_opts;

/* ICT FaceKit layout in dir: generic_neutral_mesh.obj (mesh, UVs),
 * identity000.obj, identity001.obj, ... (as many as exist, absolute
 * positions), expression_names.txt with one <name>.obj each (absolute),
 * landmarks68.txt (iBUG 68; silhouette default 0-16). */
fm_status fmf_import_ict(const char *dir, const fmf_import_opts *opts, fmf_face *out, char *err,
                         size_t err_size);

/* A neutral OBJ plus one absolute-position OBJ per blendshape: names from
 * blendshape_names.txt when present, else every other *.obj with the
 * neutral's vertex count (sorted by name). The texture named by map_Kd in
 * the neutral's .mtl is loaded (PNG) when present. */
fm_status fmf_import_obj(const char *dir, const fmf_import_opts *opts, fmf_face *out, char *err,
                         size_t err_size);

/* FaceWarehouse per-user blendshapes (shape.bs) and optional core tensor;
 * see docs/face-model-format.md for the byte layouts and orderings. */
fm_status fmf_import_facewarehouse(const char *file, const fmf_import_opts *opts, fmf_face *out,
                                   char *err, size_t err_size);

/* ---- shared by the importers ---------------------------------------------- */

/* Read a whole file into a NUL-terminated malloc'd buffer. */
fm_status fmf_read_text(const char *path, char **text, size_t *len, char *err, size_t err_size);

/* Read a names file: one name per line, blank lines and # comments skipped,
 * surrounding blanks trimmed; each name 1..FMF_NAME_MAX-1 printable bytes
 * without spaces, unique. *names is malloc'd, *n_names its count. */
fm_status fmf_read_names(const char *path, char (**names)[FMF_NAME_MAX], int32_t *n_names, char *err,
                         size_t err_size);

/* ---- internal to the importers (fmf__ names) -------------------------------- */

/* Progress and notes to opts->log (when set), one line each. */
void fmf__log(const fmf_import_opts *opts, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;
/* The scale factor of opts (1 when opts is NULL or scale is 0). */
float fmf__scale(const fmf_import_opts *opts);
/* Text line iterator: returns the next line of *p with surrounding blanks
 * (and a CR) trimmed, its end in *end (not NUL-terminated), and advances *p
 * past the newline. Returns NULL at the end of the text. */
char *fmf__next_line(char **p, char **end);
/* dir + "/" + name, malloc'd (NULL when out of memory). */
char *fmf__join(const char *dir, const char *name);
/* Read the absolute-position shape OBJ at path and store scale * (shape -
 * neutral) in dst (n_verts * 3); the vertex count must equal n_verts. The
 * neutral is already scaled; neutral_path names it in the message. */
fm_status fmf__load_delta(const char *path, const float *neutral, int32_t n_verts, float scale,
                          const char *neutral_path, float *dst, char *err, size_t err_size);
/* Take the neutral positions (scaled), triangles, per-corner UVs (when every
 * corner has one) and vertex colours of obj into face. obj keeps nothing. */
fm_status fmf__face_from_obj(fmf_face *face, fmf_obj *obj, float scale, char *err, size_t err_size);
/* Last step of every importer: landmarks from opts->landmarks (replacing
 * face's own), silhouette flags (opts->silhouette, else default_silhouette
 * when the landmarks are the layout's own, else none), then fmf_face_check. */
fm_status fmf__import_finish(fmf_face *face, const fmf_import_opts *opts, const char *default_silhouette,
                             const char *what, char *err, size_t err_size);

#endif /* FM_FACE_IMPORT_H */
