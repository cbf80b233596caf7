/*
 * import_ict.c - `fmface import ict DIR`: the ICT FaceKit OBJ layout.
 *
 *   generic_neutral_mesh.obj   neutral mesh: v, vt, f (quads and triangles)
 *   identity000.obj ...        identity modes, absolute positions (v only)
 *   expression_names.txt       expression names in model order
 *   <name>.obj                 one per expression, absolute positions
 *   landmarks68.txt            "ibug_index vertex" lines, iBUG 68 order
 *
 * Identity modes are unit-variance PCA modes (sigma 1). Shapes are stored as
 * deltas from the neutral.
 */
#include "face_import.h"
#include "face_io.h"

#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#define ICT_NEUTRAL "generic_neutral_mesh.obj"

fm_status fmf_import_ict(const char *dir, const fmf_import_opts *opts, fmf_face *out, char *err,
                         size_t err_size)
{
    fmf_face f;
    fmf_obj obj;
    fm_status st;
    float scale = fmf__scale(opts);
    char *path = NULL, *neutral_path = fmf__join(dir, ICT_NEUTRAL);
    fmf_face_init(&f);
    fmf_face_init(out);
    if (!neutral_path)
        goto nomem;
    fmf__log(opts, "reading %s", neutral_path);
    st = fmf_obj_read(neutral_path, &obj, err, err_size);
    if (st != FM_OK)
        goto fail;
    if (obj.n_tris == 0) {
        fmf_obj_free(&obj);
        fmf_errf(err, err_size, "%s: the neutral mesh has no faces", neutral_path);
        st = FM_E_PARSE;
        goto fail;
    }
    st = fmf__face_from_obj(&f, &obj, scale, err, err_size);
    if (st != FM_OK)
        goto fail;
    size_t n3 = (size_t)f.n_verts * 3;

    /* Identity modes: identity000.obj upward, as many as exist. */
    int32_t n_id = 0;
    for (;;) {
        char name[32];
        snprintf(name, sizeof name, "identity%03d.obj", (int)n_id);
        free(path);
        path = fmf__join(dir, name);
        if (!path)
            goto nomem;
        if (access(path, F_OK) != 0)
            break;
        if (n_id == FMF_MAX_MODES) {
            fmf_errf(err, err_size, "%s: more than %d identity modes", dir, FMF_MAX_MODES);
            st = FM_E_MODEL_LIMIT;
            goto fail;
        }
        n_id++;
    }
    if (n_id > 0) {
        f.id_basis = malloc((size_t)n_id * n3 * sizeof(float));
        f.id_sigma = malloc((size_t)n_id * sizeof(float));
        if (!f.id_basis || !f.id_sigma)
            goto nomem;
        f.n_id = n_id;
        for (int32_t i = 0; i < n_id; i++) {
            char name[32];
            snprintf(name, sizeof name, "identity%03d.obj", (int)i);
            free(path);
            path = fmf__join(dir, name);
            if (!path)
                goto nomem;
            st = fmf__load_delta(path, f.neutral, f.n_verts, scale, neutral_path, f.id_basis + (size_t)i * n3,
                                 err, err_size);
            if (st != FM_OK)
                goto fail;
            f.id_sigma[i] = 1.0f;
        }
        fmf__log(opts, "%s: %ld identity modes", dir, (long)n_id);
    }

    /* Expressions, in the order of expression_names.txt. */
    free(path);
    path = fmf__join(dir, "expression_names.txt");
    if (!path)
        goto nomem;
    st = fmf_read_names(path, &f.expr_names, &f.n_expr, err, err_size);
    if (st != FM_OK)
        goto fail;
    f.expr_basis = malloc((size_t)f.n_expr * n3 * sizeof(float));
    if (!f.expr_basis)
        goto nomem;
    for (int32_t j = 0; j < f.n_expr; j++) {
        char name[FMF_NAME_MAX + 4];
        snprintf(name, sizeof name, "%s.obj", f.expr_names[j]);
        free(path);
        path = fmf__join(dir, name);
        if (!path)
            goto nomem;
        st = fmf__load_delta(path, f.neutral, f.n_verts, scale, neutral_path, f.expr_basis + (size_t)j * n3,
                             err, err_size);
        if (st != FM_OK)
            goto fail;
    }
    fmf__log(opts, "%s: %ld expressions", dir, (long)f.n_expr);

    /* The layout's own landmarks, unless --landmarks replaces them. */
    const char *sil = NULL;
    if (!opts || !opts->landmarks) {
        free(path);
        path = fmf__join(dir, "landmarks68.txt");
        if (!path)
            goto nomem;
        st = fmf_landmark_map_read(path, f.n_verts, &f.landmarks, &f.n_landmarks, NULL, err, err_size);
        if (st != FM_OK)
            goto fail;
        f.ibug68 = f.n_landmarks == 68; /* ICT's own landmarks68.txt is in iBUG order */
        /* iBUG 0-16 is the jaw line, a contour that slides on the silhouette. */
        sil = f.n_landmarks >= 17 ? "0-16" : NULL;
    }
    st = fmf__import_finish(&f, opts, sil, dir, err, err_size);
    if (st != FM_OK)
        goto fail;
    free(path);
    free(neutral_path);
    *out = f;
    return FM_OK;
nomem:
    fmf_errf(err, err_size, "%s: out of memory", dir);
    st = FM_E_NOMEM;
fail:
    free(path);
    free(neutral_path);
    fmf_face_free(&f);
    return st;
}
