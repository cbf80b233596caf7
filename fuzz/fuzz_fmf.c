/*
 * fuzz_fmf.c - the face-model file (.fmf, docs/face-model-format.md) through
 * fmf_face_read, and a face it accepts through evaluation and a write and
 * read round trip.
 *
 * Like fuzz_model.c, the harness writes the input's size into the header
 * (bytes 16..23) and recomputes the trailing CRC-32, so that mutations reach
 * the chunk parser. Checked: documented statuses only, a message naming the
 * file, an empty face on error; an accepted face evaluates to finite
 * vertices, and what fmf_face_write makes of it reads back with the same
 * counts.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "face/face.h"
#include "fuzz.h"

#define HEADER 24 /* magic 8, version 4, flags 4, file size 8 */

static void check_empty(const fmf_face *f)
{
    if (f->n_verts || f->neutral || f->n_id || f->id_basis || f->n_expr || f->expr_names ||
        f->n_landmarks || f->landmarks || f->n_tris || f->tris || f->texture || f->core)
        fuzz_fail("fmf_face_read: the face is not empty after an error");
}

static void check_face(const fmf_face *f)
{
    float *v = malloc((size_t)f->n_verts * 3 * sizeof *v);
    if (!v)
        return; /* a model near the limits: nothing to check it with */
    fmf_face_eval(f, NULL, NULL, v);
    for (size_t i = 0; i < (size_t)f->n_verts * 3; i++)
        if (!isfinite(v[i]))
            fuzz_fail("vertex coordinate %zu of an accepted face is not finite", i);
    free(v);
    for (int k = 0; k < f->n_landmarks; k++) {
        float p[3];
        fmf_face_landmark_point(f, k, NULL, NULL, p);
    }
    for (int e = 0; e < f->n_expr; e++)
        if (fmf_face_find_expr(f, f->expr_names[e]) != e)
            fuzz_fail("expression %d (%s) is not found by its name", e, f->expr_names[e]);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    uint8_t *b = fuzz_fixed_copy(data, size, 16, 8, HEADER + 4);
    char path[1024], again[1024], err[1024];
    fuzz_write("in.fmf", b, size, path, sizeof path);
    free(b);
    fmf_face f;
    fm_status st = fmf_face_read(&f, path, err, sizeof err);
    fuzz_note("fmf_face_read: %s %s", fm_status_name(st), st ? err : "");
    if (st != FM_OK) {
        if (!(st >= FM_E_MODEL_MAGIC && st <= FM_E_MODEL_LIMIT) && st != FM_E_UNSUPPORTED &&
            st != FM_E_NOMEM)
            fuzz_fail("fmf_face_read: %s (%s)", fm_status_name(st), err);
        fuzz_check_err(err, path);
        check_empty(&f);
        fmf_face_free(&f);
        return 0;
    }
    check_face(&f);
    fuzz_path(again, sizeof again, "again.fmf");
    st = fmf_face_write(&f, again, err, sizeof err);
    if (st != FM_OK)
        fuzz_fail("fmf_face_write of an accepted face: %s (%s)", fm_status_name(st), err);
    fmf_face g;
    st = fmf_face_read(&g, again, err, sizeof err);
    if (st != FM_OK)
        fuzz_fail("the rewritten face does not read back: %s (%s)", fm_status_name(st), err);
    if (g.n_verts != f.n_verts || g.n_id != f.n_id || g.n_expr != f.n_expr ||
        g.n_landmarks != f.n_landmarks || g.n_tris != f.n_tris || g.core_n_id != f.core_n_id ||
        g.tex_w != f.tex_w || g.ibug68 != f.ibug68 ||
        memcmp(g.neutral, f.neutral, (size_t)f.n_verts * 3 * sizeof *f.neutral) != 0)
        fuzz_fail("the rewritten face differs from the one read");
    fmf_face_free(&g);
    fmf_face_free(&f);
    fuzz_clear();
    return 0;
}
