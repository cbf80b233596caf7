/*
 * import_common.c - text helpers shared by the importers: whole-file reading
 * and name lists.
 */
#include "face_import.h"
#include "face_io.h"

#include <errno.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

fm_status fmf_read_text(const char *path, char **text, size_t *len, char *err, size_t err_size)
{
    *text = NULL;
    *len = 0;
    FILE *f = fopen(path, "rb");
    if (!f) {
        fmf_errf(err, err_size, "%s: cannot open: %s", path, strerror(errno));
        return FM_E_IO;
    }
    struct stat sb;
    if (fstat(fileno(f), &sb) != 0 || !S_ISREG(sb.st_mode)) {
        fclose(f);
        fmf_errf(err, err_size, "%s: not a regular file", path);
        return FM_E_IO;
    }
    size_t n = (size_t)sb.st_size;
    char *buf = malloc(n + 1);
    if (!buf) {
        fclose(f);
        fmf_errf(err, err_size, "%s: out of memory", path);
        return FM_E_NOMEM;
    }
    size_t got = fread(buf, 1, n, f);
    int bad = ferror(f);
    fclose(f);
    if (bad || got != n) {
        free(buf);
        fmf_errf(err, err_size, "%s: read error", path);
        return FM_E_IO;
    }
    buf[n] = 0;
    *text = buf;
    *len = n;
    return FM_OK;
}

char *fmf__next_line(char **p, char **end)
{
    char *ln = *p, *e;
    if (!*ln)
        return NULL;
    while (**p && **p != '\n')
        (*p)++;
    e = *p;
    if (**p)
        (*p)++;
    while (ln < e && (*ln == ' ' || *ln == '\t'))
        ln++;
    while (e > ln && (e[-1] == ' ' || e[-1] == '\t' || e[-1] == '\r'))
        e--;
    *end = e;
    return ln;
}

fm_status fmf_read_names(const char *path, char (**names)[FMF_NAME_MAX], int32_t *n_names, char *err,
                         size_t err_size)
{
    char *text;
    size_t len;
    *names = NULL;
    *n_names = 0;
    fm_status st = fmf_read_text(path, &text, &len, err, err_size);
    if (st != FM_OK)
        return st;
    char(*out)[FMF_NAME_MAX] = NULL;
    int32_t n = 0, cap = 0;
    long line = 0;
    char *p = text;
    char *ln, *e;
    while ((ln = fmf__next_line(&p, &e)) != NULL) {
        line++;
        if (ln == e || *ln == '#')
            continue;
        size_t l = (size_t)(e - ln);
        for (size_t i = 0; i < l; i++)
            if ((unsigned char)ln[i] <= 0x20 || (unsigned char)ln[i] >= 0x7F) {
                fmf_errf(err, err_size, "%s:%ld: a name may not contain spaces or non-printable bytes", path,
                         line);
                st = FM_E_PARSE;
                goto fail;
            }
        if (l >= FMF_NAME_MAX) {
            fmf_errf(err, err_size, "%s:%ld: name longer than %d bytes", path, line, FMF_NAME_MAX - 1);
            st = FM_E_PARSE;
            goto fail;
        }
        for (int32_t k = 0; k < n; k++)
            if (strlen(out[k]) == l && memcmp(out[k], ln, l) == 0) {
                fmf_errf(err, err_size, "%s:%ld: name '%s' appears twice", path, line, out[k]);
                st = FM_E_PARSE;
                goto fail;
            }
        if (n == FMF_MAX_MODES) {
            fmf_errf(err, err_size, "%s:%ld: more than %d names", path, line, FMF_MAX_MODES);
            st = FM_E_MODEL_LIMIT;
            goto fail;
        }
        if (n == cap) {
            int32_t nc = cap ? 2 * cap : 64;
            void *a = realloc(out, (size_t)nc * FMF_NAME_MAX);
            if (!a) {
                fmf_errf(err, err_size, "%s: out of memory", path);
                st = FM_E_NOMEM;
                goto fail;
            }
            out = a;
            cap = nc;
        }
        memset(out[n], 0, FMF_NAME_MAX);
        memcpy(out[n], ln, l);
        n++;
    }
    if (n == 0) {
        fmf_errf(err, err_size, "%s: no names", path);
        st = FM_E_PARSE;
        goto fail;
    }
    free(text);
    *names = out;
    *n_names = n;
    return FM_OK;
fail:
    free(text);
    free(out);
    return st;
}

char *fmf__join(const char *dir, const char *name)
{
    size_t a = strlen(dir), b = strlen(name);
    char *s = malloc(a + b + 2);
    if (!s)
        return NULL;
    memcpy(s, dir, a);
    s[a] = '/';
    memcpy(s + a + 1, name, b + 1);
    return s;
}

fm_status fmf__load_delta(const char *path, const float *neutral, int32_t n_verts, float scale,
                          const char *neutral_path, float *dst, char *err, size_t err_size)
{
    fmf_obj o;
    fm_status st = fmf_obj_read_shape(path, n_verts, neutral_path, &o, err, err_size);
    if (st != FM_OK)
        return st;
    for (size_t i = 0; i < (size_t)n_verts * 3; i++)
        dst[i] = scale * o.v[i] - neutral[i];
    fmf_obj_free(&o);
    return FM_OK;
}

fm_status fmf__face_from_obj(fmf_face *face, fmf_obj *obj, float scale, char *err, size_t err_size)
{
    (void)err;
    (void)err_size;
    face->n_verts = obj->n_v;
    face->neutral = obj->v;
    obj->v = NULL;
    for (size_t i = 0; i < (size_t)face->n_verts * 3; i++)
        face->neutral[i] *= scale;
    face->vert_rgb = obj->v_rgb;
    obj->v_rgb = NULL;
    if (obj->n_tris > 0) {
        face->n_tris = obj->n_tris;
        face->tris = obj->tri_v;
        obj->tri_v = NULL;
        if (obj->n_vt > 0 && obj->n_tri_vt_missing == 0) {
            face->tri_uv = malloc((size_t)obj->n_tris * 6 * sizeof(float));
            if (!face->tri_uv) {
                fmf_errf(err, err_size, "out of memory");
                return FM_E_NOMEM;
            }
            for (size_t c = 0; c < (size_t)obj->n_tris * 3; c++) {
                const float *uv = obj->vt + 2 * (size_t)obj->tri_vt[c];
                face->tri_uv[2 * c] = uv[0];
                face->tri_uv[2 * c + 1] = uv[1];
            }
        }
    }
    fmf_obj_free(obj);
    return FM_OK;
}

fm_status fmf__import_finish(fmf_face *face, const fmf_import_opts *opts, const char *default_silhouette,
                             const char *what, char *err, size_t err_size)
{
    fm_status st;
    const char *sil = opts ? opts->silhouette : NULL;
    if (opts && opts->landmarks) {
        fmf_landmark *lm;
        int32_t n;
        st = fmf_landmark_map_read(opts->landmarks, face->n_verts, &lm, &n, &face->ibug68, err, err_size);
        if (st != FM_OK)
            return st;
        free(face->landmarks);
        face->landmarks = lm;
        face->n_landmarks = n; /* with the map's own silhouette line, if it has one */
    } else if (!sil) {
        sil = default_silhouette;
    }
    if (sil && face->n_landmarks > 0) {
        st = fmf_set_silhouette(face, sil, err, err_size);
        if (st != FM_OK)
            return st;
    } else if (sil && strcmp(sil, "none") != 0) {
        fmf_errf(err, err_size, "--silhouette %s: the model has no landmarks", sil);
        return FM_E_ARG;
    }
    return fmf_face_check(face, what, err, err_size);
}

void fmf__log(const fmf_import_opts *opts, const char *fmt, ...)
{
    va_list ap;
    if (!opts || !opts->log)
        return;
    va_start(ap, fmt);
    vfprintf(opts->log, fmt, ap);
    va_end(ap);
    fputc('\n', opts->log);
    fflush(opts->log);
}

float fmf__scale(const fmf_import_opts *opts)
{
    return opts && opts->scale != 0.0f ? opts->scale : 1.0f;
}
