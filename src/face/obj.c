/*
 * obj.c - a strict, fast Wavefront OBJ reader (the subset face models use).
 *
 * The file is read whole into memory and parsed in place with strtof/strtol,
 * one line at a time; numbers never run across a line end. Every malformed
 * line is an error "path:line: problem": a model silently missing vertices
 * would fit wrong landmarks much later, far from the cause.
 */
#include "face_import.h"
#include "face_io.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

/* A growable array of elem-sized items. */
typedef struct vec {
    void *a;
    size_t n, cap, elem;
} vec;

static int vec_grow(vec *v, size_t extra)
{
    if (v->n + extra <= v->cap)
        return 1;
    size_t cap = v->cap ? v->cap : 1024;
    while (cap < v->n + extra)
        cap *= 2;
    void *a = realloc(v->a, cap * v->elem);
    if (!a)
        return 0;
    v->a = a;
    v->cap = cap;
    return 1;
}

typedef struct parser {
    const char *path;
    long line;
    char *err;
    size_t err_size;
} parser;

static fm_status perr(const parser *ps, const char *msg, const char *tok)
{
    if (tok) {
        /* Quote at most a short, single-line piece of the offending text. */
        char q[24];
        size_t i = 0;
        while (i < sizeof q - 1 && tok[i] && tok[i] != '\n' && tok[i] != '\r')
            q[i] = tok[i], i++;
        q[i] = 0;
        fmf_errf(ps->err, ps->err_size, "%s:%ld: %s near '%s'", ps->path, ps->line, msg, q);
    } else {
        fmf_errf(ps->err, ps->err_size, "%s:%ld: %s", ps->path, ps->line, msg);
    }
    return FM_E_PARSE;
}

static int is_blank(char c) { return c == ' ' || c == '\t'; }
static int is_eol(char c) { return c == '\n' || c == '\r' || c == '\0'; }

/* Skip blanks; 1 if a token follows on this line. */
static int more(const char **p)
{
    while (is_blank(**p))
        (*p)++;
    return !is_eol(**p);
}

/* Parse up to max floats of this line into out; the count found, or -1 on a
 * malformed or non-finite number (*bad points at it). */
static int parse_floats(const char **p, float *out, int max, const char **bad)
{
    int n = 0;
    while (more(p)) {
        char *end;
        if (n == max) {
            *bad = *p;
            return -2;
        }
        errno = 0;
        float f = strtof(*p, &end);
        if (end == *p || !(is_blank(*end) || is_eol(*end)) || !isfinite(f)) {
            *bad = *p;
            return -1;
        }
        out[n++] = f;
        *p = end;
    }
    return n;
}

/* Resolve an OBJ index (1-based, or negative = relative to count). */
static int resolve(long idx, int32_t count, int32_t *out)
{
    if (idx > 0 && idx <= count) {
        *out = (int32_t)(idx - 1);
        return 1;
    }
    if (idx < 0 && -idx <= count) {
        *out = (int32_t)(count + idx);
        return 1;
    }
    return 0;
}

/* An index may start here (strtol would skip blanks, even a newline). */
static int index_start(const char *q) { return (*q >= '0' && *q <= '9') || *q == '-' || *q == '+'; }

/* Parse one face corner "v", "v/vt", "v//vn" or "v/vt/vn". */
static fm_status parse_corner(const parser *ps, const char **p, const fmf_obj *o, int32_t *vi, int32_t *ti)
{
    const char *s = *p;
    char *end;
    long a = strtol(s, &end, 10);
    if (end == s)
        return perr(ps, "bad face corner", s);
    if (!resolve(a, o->n_v, vi))
        return perr(ps, "vertex index out of range", s);
    *ti = -1;
    if (*end == '/') {
        const char *q = end + 1;
        if (*q != '/') {
            long b = index_start(q) ? strtol(q, &end, 10) : 0;
            if (!index_start(q) || end == q)
                return perr(ps, "bad texture index in face corner", s);
            if (!resolve(b, o->n_vt, ti))
                return perr(ps, "texture coordinate index out of range", s);
        } else {
            end = (char *)q;
        }
        if (*end == '/') {
            int32_t ni;
            q = end + 1;
            long c = index_start(q) ? strtol(q, &end, 10) : 0;
            if (!index_start(q) || end == q)
                return perr(ps, "bad normal index in face corner", s);
            if (!resolve(c, o->n_vn, &ni))
                return perr(ps, "normal index out of range", s);
        }
    }
    if (!(is_blank(*end) || is_eol(*end)))
        return perr(ps, "bad face corner", s);
    *p = end;
    return FM_OK;
}

static int keyword(const char *p, const char *kw, size_t n)
{
    return strncmp(p, kw, n) == 0 && (is_blank(p[n]) || is_eol(p[n]));
}

void fmf_obj_free(fmf_obj *obj)
{
    if (!obj)
        return;
    free(obj->v);
    free(obj->v_rgb);
    free(obj->vt);
    free(obj->tri_v);
    free(obj->tri_vt);
    memset(obj, 0, sizeof *obj);
}

fm_status fmf_obj_read(const char *path, fmf_obj *obj, char *err, size_t err_size)
{
    return fmf_obj_read_shape(path, 0, NULL, obj, err, err_size);
}

fm_status fmf_obj_read_shape(const char *path, int32_t expect_v, const char *ref, fmf_obj *obj, char *err,
                             size_t err_size)
{
    char *text = NULL;
    size_t len = 0;
    memset(obj, 0, sizeof *obj);
    fm_status st = fmf_read_text(path, &text, &len, err, err_size);
    if (st != FM_OK)
        return st;
    parser ps = {path, 0, err, err_size};
    vec v = {NULL, 0, 0, 3 * sizeof(float)}, rgb = {NULL, 0, 0, 3};
    vec vt = {NULL, 0, 0, 2 * sizeof(float)};
    vec tv = {NULL, 0, 0, 3 * sizeof(int32_t)}, tt = {NULL, 0, 0, 3 * sizeof(int32_t)};
    int32_t *corner_v = NULL, *corner_t = NULL;
    size_t corner_cap = 0;
    long n_rgb_lines = 0;
    const char *p = text, *bad = NULL;
    if (memchr(text, '\0', len)) {
        st = perr(&ps, "NUL byte in a text file", NULL);
        goto fail;
    }
    while (*p) {
        ps.line++;
        const char *ln = p;
        while (is_blank(*p))
            p++;
        if (*p == '#' || is_eol(*p)) {
            /* comment or blank */
        } else if (keyword(p, "v", 1)) {
            float f[6];
            p += 1;
            int n = parse_floats(&p, f, 6, &bad);
            if (n < 0 || (n != 3 && n != 4 && n != 6)) {
                st = perr(&ps, n == -1 ? "bad number in v line" : "a v line needs x y z (or x y z w, or x y z r g b)",
                          n == -1 ? bad : ln);
                goto fail;
            }
            if (expect_v > 0 && v.n == (size_t)expect_v) {
                fmf_errf(err, err_size, "%s:%ld: vertex %ld, but %s has %ld (inconsistent vertex count)", path,
                         ps.line, (long)v.n + 1, ref ? ref : "the neutral", (long)expect_v);
                st = FM_E_PARSE;
                goto fail;
            }
            if (v.n >= FMF_MAX_VERTS) {
                st = perr(&ps, "too many vertices", NULL);
                goto fail;
            }
            if (!vec_grow(&v, 1) || !vec_grow(&rgb, 1))
                goto nomem;
            memcpy((float *)v.a + 3 * v.n++, f, 3 * sizeof(float));
            uint8_t *c = (uint8_t *)rgb.a + 3 * rgb.n++;
            for (int k = 0; k < 3; k++) {
                float x = n == 6 ? f[3 + k] : 0.0f;
                x = x < 0.0f ? 0.0f : x > 1.0f ? 1.0f : x;
                c[k] = (uint8_t)lrintf(x * 255.0f);
            }
            n_rgb_lines += n == 6;
        } else if (keyword(p, "vt", 2)) {
            float f[3];
            p += 2;
            int n = parse_floats(&p, f, 3, &bad);
            if (n != 2 && n != 3) {
                st = perr(&ps, n == -1 ? "bad number in vt line" : "a vt line needs u v (or u v w)",
                          n == -1 ? bad : ln);
                goto fail;
            }
            if (vt.n >= FMF_MAX_TRIS) {
                st = perr(&ps, "too many texture coordinates", NULL);
                goto fail;
            }
            if (!vec_grow(&vt, 1))
                goto nomem;
            memcpy((float *)vt.a + 2 * vt.n++, f, 2 * sizeof(float));
        } else if (keyword(p, "vn", 2)) {
            float f[3];
            p += 2;
            int n = parse_floats(&p, f, 3, &bad);
            if (n != 3) {
                st = perr(&ps, n == -1 ? "bad number in vn line" : "a vn line needs 3 numbers",
                          n == -1 ? bad : ln);
                goto fail;
            }
            if (obj->n_vn >= FMF_MAX_TRIS) {
                st = perr(&ps, "too many normals", NULL);
                goto fail;
            }
            obj->n_vn++;
        } else if (keyword(p, "f", 1)) {
            size_t k = 0;
            p += 1;
            obj->n_v = (int32_t)v.n;
            obj->n_vt = (int32_t)vt.n;
            while (more(&p)) {
                if (k == corner_cap) {
                    size_t cap = corner_cap ? 2 * corner_cap : 16;
                    int32_t *a = realloc(corner_v, cap * sizeof *a);
                    if (!a)
                        goto nomem;
                    corner_v = a;
                    a = realloc(corner_t, cap * sizeof *a);
                    if (!a)
                        goto nomem;
                    corner_t = a;
                    corner_cap = cap;
                }
                st = parse_corner(&ps, &p, obj, &corner_v[k], &corner_t[k]);
                if (st != FM_OK)
                    goto fail;
                k++;
            }
            if (k < 3) {
                st = perr(&ps, "a face needs at least 3 corners", ln);
                goto fail;
            }
            if (tv.n + (k - 2) > FMF_MAX_TRIS) {
                st = perr(&ps, "too many triangles", NULL);
                goto fail;
            }
            if (!vec_grow(&tv, k - 2) || !vec_grow(&tt, k - 2))
                goto nomem;
            for (size_t i = 1; i + 1 < k; i++) {
                int32_t *a = (int32_t *)tv.a + 3 * tv.n++, *b = (int32_t *)tt.a + 3 * tt.n++;
                size_t c[3] = {0, i, i + 1};
                for (int j = 0; j < 3; j++) {
                    a[j] = corner_v[c[j]];
                    b[j] = corner_t[c[j]];
                    obj->n_tri_vt_missing += b[j] < 0;
                }
            }
            obj->n_faces++;
        } else if (keyword(p, "mtllib", 6)) {
            p += 6;
            if (!more(&p)) {
                st = perr(&ps, "mtllib needs a file name", ln);
                goto fail;
            }
            if (!obj->mtllib[0]) {
                size_t n = 0;
                while (!is_eol(p[n]))
                    n++;
                while (n > 0 && is_blank(p[n - 1]))
                    n--;
                if (n >= sizeof obj->mtllib) {
                    st = perr(&ps, "mtllib name too long", NULL);
                    goto fail;
                }
                memcpy(obj->mtllib, p, n);
                obj->mtllib[n] = 0;
            }
        } else if (keyword(p, "usemtl", 6) || keyword(p, "o", 1) || keyword(p, "g", 1) ||
                   keyword(p, "s", 1) || keyword(p, "l", 1) || keyword(p, "p", 1)) {
            /* grouping, smoothing, materials, points and lines: not needed */
        } else {
            st = perr(&ps, "unknown or malformed statement", p);
            goto fail;
        }
        while (!is_eol(*p))
            p++;
        if (*p == '\r')
            p++;
        if (*p == '\n')
            p++;
    }
    if (expect_v > 0 && v.n != (size_t)expect_v) {
        fmf_errf(err, err_size, "%s:%ld: the file ends after %ld vertices, but %s has %ld (inconsistent vertex count)",
                 path, ps.line, (long)v.n, ref ? ref : "the neutral", (long)expect_v);
        st = FM_E_PARSE;
        goto fail;
    }
    free(text);
    free(corner_v);
    free(corner_t);
    obj->n_v = (int32_t)v.n;
    obj->v = v.a;
    if (n_rgb_lines > 0 && (size_t)n_rgb_lines == v.n)
        obj->v_rgb = rgb.a;
    else
        free(rgb.a);
    obj->n_vt = (int32_t)vt.n;
    obj->vt = vt.a;
    obj->n_tris = (int32_t)tv.n;
    obj->tri_v = tv.a;
    obj->tri_vt = tt.a;
    return FM_OK;
nomem:
    fmf_errf(err, err_size, "%s:%ld: out of memory", path, ps.line);
    st = FM_E_NOMEM;
fail:
    free(text);
    free(corner_v);
    free(corner_t);
    free(v.a);
    free(rgb.a);
    free(vt.a);
    free(tv.a);
    free(tt.a);
    memset(obj, 0, sizeof *obj);
    return st;
}
