/*
 * import_facewarehouse.c - `fmface import facewarehouse FILE`: FaceWarehouse
 * per-user blendshapes (shape.bs) and, optionally, a bilinear core tensor.
 *
 * shape.bs, little-endian:
 *   int32 n_shapes (46), int32 n_verts (11510), int32 n_faces (header only),
 *   then (n_shapes + 1) * n_verts * 3 float32: B_0 (neutral), B_1 .. B_n,
 *   each n_verts xyz triples of absolute positions.
 *
 * Core tensor (--core), little-endian:
 *   int32 d0, d1, d2, then d0 * d1 * d2 (* 3 when the vertex dimension is
 *   given as a vertex count) float32, row-major: d0 slowest, d2 fastest.
 *   --core-order names the three dimensions in file order (default
 *   "id,expr,vert"). The vertex dimension is the coordinate index
 *   3 * vertex + axis; the header may give it as n_verts or 3 * n_verts.
 *   The expression dimension must be n_shapes + 1: tensor expression e is
 *   blendshape B_e (U_exp untruncated), so core_u_exp maps named expression j
 *   (B_{j+1}) to the unit vector e_{j+1}.
 * Details and examples: docs/face-model-format.md.
 */
#include "face_import.h"
#include "face_io.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

static uint32_t get32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}
static float get_f32(const uint8_t *p)
{
    uint32_t u = get32(p);
    float f;
    memcpy(&f, &u, 4);
    return f;
}
static int32_t get_i32(const uint8_t *p)
{
    uint32_t u = get32(p);
    return u <= 0x7FFFFFFFu ? (int32_t)u : -1 - (int32_t)(0xFFFFFFFFu - u);
}

enum { DIM_ID, DIM_EXPR, DIM_VERT };

/* "id,expr,vert" in any order -> which[k] = the role of file dimension k. */
static int parse_order(const char *s, int which[3])
{
    static const char *const names[3] = {"id", "expr", "vert"};
    int used[3] = {0, 0, 0};
    for (int k = 0; k < 3; k++) {
        int r;
        for (r = 0; r < 3; r++) {
            size_t l = strlen(names[r]);
            if (strncmp(s, names[r], l) == 0 && (s[l] == ',' || (s[l] == 0 && k == 2))) {
                s += l + (s[l] == ',');
                break;
            }
        }
        if (r == 3 || used[r])
            return 0;
        used[r] = 1;
        which[k] = r;
    }
    return *s == 0;
}

static fm_status read_core(const char *path, const char *order, fmf_face *f, int32_t n_blend, float scale,
                           char *err, size_t err_size)
{
    int which[3];
    if (!parse_order(order ? order : "id,expr,vert", which)) {
        fmf_errf(err, err_size, "--core-order '%s': expected a permutation of id,expr,vert", order);
        return FM_E_ARG;
    }
    FILE *fp = fopen(path, "rb");
    if (!fp) {
        fmf_errf(err, err_size, "%s: cannot open: %s", path, strerror(errno));
        return FM_E_IO;
    }
    fm_status st = FM_OK;
    uint8_t h[12];
    struct stat sb;
    float *core = NULL;
    uint8_t *buf = NULL;
    if (fstat(fileno(fp), &sb) != 0 || fread(h, 1, 12, fp) != 12) {
        fmf_errf(err, err_size, "%s: truncated: no 12-byte dimension header", path);
        st = FM_E_PARSE;
        goto done;
    }
    int32_t d[3], dim_of[3];
    for (int k = 0; k < 3; k++) {
        d[k] = get_i32(h + 4 * k);
        dim_of[which[k]] = k;
    }
    int32_t nv = f->n_verts, n3 = 3 * nv;
    int32_t cid = d[dim_of[DIM_ID]], cex = d[dim_of[DIM_EXPR]], cv = d[dim_of[DIM_VERT]];
    if (cid < 1 || cid > FMF_MAX_MODES || cex < 1 || cex > FMF_MAX_MODES) {
        fmf_errf(err, err_size, "%s: core dimensions %ld x %ld x %ld (order %s): identity or expression "
                 "dimension out of range [1, %d]", path, (long)d[0], (long)d[1], (long)d[2],
                 order ? order : "id,expr,vert", FMF_MAX_MODES);
        st = FM_E_PARSE;
        goto done;
    }
    if (cv != nv && cv != n3) {
        fmf_errf(err, err_size, "%s: core vertex dimension %ld matches neither %ld vertices nor %ld coordinates "
                 "of the blendshapes (check --core-order)", path, (long)cv, (long)nv, (long)n3);
        st = FM_E_PARSE;
        goto done;
    }
    if (cex != n_blend) {
        fmf_errf(err, err_size, "%s: core expression dimension %ld, but the blendshape file has %ld blendshapes "
                 "with the neutral (check --core-order)", path, (long)cex, (long)n_blend);
        st = FM_E_UNSUPPORTED;
        goto done;
    }
    uint64_t count = (uint64_t)cid * (uint64_t)cex * (uint64_t)n3;
    if ((uint64_t)sb.st_size != 12 + 4 * count) {
        fmf_errf(err, err_size, "%s: %llu bytes, but dimensions %ld x %ld x %ld need %llu", path,
                 (unsigned long long)sb.st_size, (long)d[0], (long)d[1], (long)d[2],
                 (unsigned long long)(12 + 4 * count));
        st = (uint64_t)sb.st_size < 12 + 4 * count ? FM_E_MODEL_TRUNCATED : FM_E_PARSE;
        goto done;
    }
    core = malloc((size_t)count * sizeof(float));
    f->core_u_exp = calloc((size_t)cex * (size_t)f->n_expr + 1, sizeof(float));
    buf = malloc(1 << 16);
    if (!core || !f->core_u_exp || !buf) {
        fmf_errf(err, err_size, "%s: out of memory (%llu floats)", path, (unsigned long long)count);
        st = FM_E_NOMEM;
        goto done;
    }
    /* Extents in file order, with the vertex dimension as coordinates. */
    uint64_t ext[3];
    for (int k = 0; k < 3; k++)
        ext[k] = which[k] == DIM_ID ? (uint64_t)cid : which[k] == DIM_EXPR ? (uint64_t)cex : (uint64_t)n3;
    uint64_t idx[3] = {0, 0, 0}, done_n = 0;
    while (done_n < count) {
        size_t k = (size_t)(count - done_n < (1 << 14) ? count - done_n : (1 << 14));
        if (fread(buf, 4, k, fp) != k) {
            fmf_errf(err, err_size, "%s: read error", path);
            st = FM_E_IO;
            goto done;
        }
        for (size_t i = 0; i < k; i++) {
            uint64_t role[3];
            for (int t = 0; t < 3; t++)
                role[which[t]] = idx[t];
            float x = get_f32(buf + 4 * i);
            if (!isfinite(x)) {
                fmf_errf(err, err_size, "%s: value %llu is not finite", path, (unsigned long long)(done_n + i));
                st = FM_E_PARSE;
                goto done;
            }
            core[(role[DIM_VERT] * (uint64_t)cid + role[DIM_ID]) * (uint64_t)cex + role[DIM_EXPR]] = scale * x;
            for (int t = 2; t >= 0; t--) {
                if (++idx[t] < ext[t])
                    break;
                idx[t] = 0;
            }
        }
        done_n += k;
    }
    for (int32_t j = 0; j < f->n_expr; j++)
        f->core_u_exp[(size_t)(j + 1) * (size_t)f->n_expr + (size_t)j] = 1.0f;
    f->core = core;
    core = NULL;
    f->core_n_id = cid;
    f->core_n_expr = cex;
done:
    free(core);
    free(buf);
    fclose(fp);
    return st;
}

fm_status fmf_import_facewarehouse(const char *file, const fmf_import_opts *opts, fmf_face *out,
                                   char *err, size_t err_size)
{
    fmf_face f;
    char *data = NULL;
    size_t len = 0;
    float scale = fmf__scale(opts);
    fmf_face_init(&f);
    fmf_face_init(out);
    fm_status st = fmf_read_text(file, &data, &len, err, err_size);
    if (st != FM_OK)
        return st;
    const uint8_t *p = (const uint8_t *)data;
    if (len < 12) {
        fmf_errf(err, err_size, "%s: truncated: %zu bytes, no 12-byte header", file, len);
        st = FM_E_MODEL_TRUNCATED;
        goto fail;
    }
    int32_t n_shapes = get_i32(p), nv = get_i32(p + 4), n_faces = get_i32(p + 8);
    if (n_shapes < 1 || n_shapes >= FMF_MAX_MODES || nv < 1 || nv > FMF_MAX_VERTS || n_faces < 0) {
        fmf_errf(err, err_size, "%s: header n_shapes %ld, n_verts %ld, n_faces %ld out of range", file,
                 (long)n_shapes, (long)nv, (long)n_faces);
        st = FM_E_PARSE;
        goto fail;
    }
    size_t n3 = (size_t)nv * 3;
    uint64_t want = 12 + (uint64_t)(n_shapes + 1) * n3 * 4;
    if ((uint64_t)len != want) {
        fmf_errf(err, err_size, "%s: %zu bytes, but %ld shapes of %ld vertices need %llu%s", file, len,
                 (long)n_shapes + 1, (long)nv, (unsigned long long)want,
                 (uint64_t)len < want ? " (truncated)" : " (trailing bytes)");
        st = (uint64_t)len < want ? FM_E_MODEL_TRUNCATED : FM_E_PARSE;
        goto fail;
    }
    f.n_verts = nv;
    f.neutral = malloc(n3 * sizeof(float));
    f.expr_basis = malloc((size_t)n_shapes * n3 * sizeof(float));
    if (!f.neutral || !f.expr_basis)
        goto nomem;
    p += 12;
    for (size_t i = 0; i < n3; i++)
        f.neutral[i] = scale * get_f32(p + 4 * i);
    for (size_t i = 0; i < (size_t)n_shapes * n3; i++) {
        float x = scale * get_f32(p + 4 * (n3 + i));
        f.expr_basis[i] = x - f.neutral[i % n3];
    }
    if (opts && opts->names) {
        st = fmf_read_names(opts->names, &f.expr_names, &f.n_expr, err, err_size);
        if (st != FM_OK)
            goto fail;
        if (f.n_expr != n_shapes) {
            fmf_errf(err, err_size, "%s: %ld names, but %s has %ld expression blendshapes", opts->names,
                     (long)f.n_expr, file, (long)n_shapes);
            st = FM_E_PARSE;
            goto fail;
        }
    } else {
        if (!(f.expr_names = calloc((size_t)n_shapes, FMF_NAME_MAX)))
            goto nomem;
        for (int32_t j = 0; j < n_shapes; j++)
            snprintf(f.expr_names[j], FMF_NAME_MAX, "fw_expr_%02d", (int)j + 1);
    }
    f.n_expr = n_shapes;
    /* Non-finite values are caught by fmf_face_check in the finish step. */
    free(data);
    data = NULL;
    fmf__log(opts, "%s: %ld vertices, %ld expression blendshapes", file, (long)nv, (long)n_shapes);
    if (opts && opts->core) {
        st = read_core(opts->core, opts->core_order, &f, n_shapes + 1, scale, err, err_size);
        if (st != FM_OK)
            goto fail;
        fmf__log(opts, "%s: core tensor %ld identities x %ld expressions", opts->core, (long)f.core_n_id,
                 (long)f.core_n_expr);
    }
    st = fmf__import_finish(&f, opts, NULL, file, err, err_size);
    if (st != FM_OK)
        goto fail;
    *out = f;
    return FM_OK;
nomem:
    fmf_errf(err, err_size, "%s: out of memory", file);
    st = FM_E_NOMEM;
fail:
    free(data);
    fmf_face_free(&f);
    return st;
}
