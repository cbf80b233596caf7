/*
 * landmark_map.c - the text landmark map (`--landmarks MAP`) and the
 * silhouette flag list (`--silhouette SPEC`).
 */
#include "face_import.h"
#include "face_io.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

/* Parse up to max numbers of one line (integers first, then floats are
 * parsed by the caller from the same tokens). Tokens end at blanks. */
static int split_tokens(char *ln, char **tok, int max)
{
    int n = 0;
    char *p = ln;
    for (;;) {
        while (*p == ' ' || *p == '\t' || *p == '\r')
            p++;
        if (!*p || *p == '#')
            break;
        if (n == max)
            return max + 1;
        tok[n++] = p;
        while (*p && *p != ' ' && *p != '\t' && *p != '\r' && *p != '#')
            p++;
        if (*p == '#') {
            *p = 0;
            break;
        }
        if (*p)
            *p++ = 0;
    }
    return n;
}

static int parse_index(const char *s, long *out)
{
    char *end;
    errno = 0;
    long v = strtol(s, &end, 10);
    if (end == s || *end || errno)
        return 0;
    *out = v;
    return 1;
}

fm_status fmf_landmark_map_read(const char *path, int32_t n_verts, fmf_landmark **out, int32_t *n_out,
                                int32_t *ibug68, char *err, size_t err_size)
{
    char *text;
    size_t len;
    *out = NULL;
    *n_out = 0;
    if (ibug68)
        *ibug68 = 0;
    fm_status st = fmf_read_text(path, &text, &len, err, err_size);
    if (st != FM_OK)
        return st;
    fmf_landmark *lm = calloc(FMF_MAX_LANDMARKS, sizeof *lm);
    uint8_t *seen = calloc(FMF_MAX_LANDMARKS, 1);
    long *seen_line = calloc(FMF_MAX_LANDMARKS, sizeof *seen_line);
    if (!lm || !seen || !seen_line) {
        fmf_errf(err, err_size, "%s: out of memory", path);
        st = FM_E_NOMEM;
        goto done;
    }
    long line = 0, max_index = -1, count = 0, sil_line = 0, layout_line = 0;
    const char *sil = NULL; /* the map's "silhouette SPEC" line, if any */
    char *p = text;
    if (memchr(text, '\0', len)) {
        fmf_errf(err, err_size, "%s: NUL byte in a text file", path);
        st = FM_E_PARSE;
        goto done;
    }
    while (*p) {
        char *ln = p, *tok[8];
        line++;
        while (*p && *p != '\n')
            p++;
        if (*p)
            *p++ = 0;
        int n = split_tokens(ln, tok, 7);
        if (n == 0)
            continue;
        if (strcmp(tok[0], "silhouette") == 0) {
            /* the map marks its contour landmarks (the jaw line) itself */
            if (n != 2 || sil) {
                fmf_errf(err, err_size, "%s:%ld: %s", path, line,
                         sil ? "a second 'silhouette' line" : "expected 'silhouette SPEC', e.g. 'silhouette 0-14'");
                st = FM_E_PARSE;
                goto done;
            }
            sil = tok[1];
            sil_line = line;
            continue;
        }
        if (strcmp(tok[0], "layout") == 0) {
            /* the map says its points are iBUG's (viewers may join them) */
            if (n != 2 || strcmp(tok[1], "ibug68") != 0 || layout_line) {
                fmf_errf(err, err_size, "%s:%ld: %s", path, line,
                         layout_line ? "a second 'layout' line" : "expected 'layout ibug68'");
                st = FM_E_PARSE;
                goto done;
            }
            layout_line = line;
            continue;
        }
        if (n != 2 && n != 7) {
            fmf_errf(err, err_size, "%s:%ld: expected 'index vertex' or 'index v0 v1 v2 w0 w1 w2' (%d fields)",
                     path, line, n);
            st = FM_E_PARSE;
            goto done;
        }
        long k, v[3];
        if (!parse_index(tok[0], &k) || k < 0 || k >= FMF_MAX_LANDMARKS) {
            fmf_errf(err, err_size, "%s:%ld: bad landmark index '%s'", path, line, tok[0]);
            st = FM_E_PARSE;
            goto done;
        }
        if (seen[k]) {
            fmf_errf(err, err_size, "%s:%ld: landmark %ld already given on line %ld", path, line, k,
                     seen_line[k]);
            st = FM_E_PARSE;
            goto done;
        }
        int nv = n == 2 ? 1 : 3;
        for (int t = 0; t < nv; t++)
            if (!parse_index(tok[1 + t], &v[t]) || v[t] < 0 || v[t] >= n_verts) {
                fmf_errf(err, err_size, "%s:%ld: vertex index '%s' is not in [0, %ld)", path, line, tok[1 + t],
                         (long)n_verts);
                st = FM_E_PARSE;
                goto done;
            }
        fmf_landmark *m = &lm[k];
        if (n == 2) {
            m->v[0] = m->v[1] = m->v[2] = (int32_t)v[0];
            m->w[0] = 1.0f;
            m->w[1] = m->w[2] = 0.0f;
        } else {
            float sum = 0.0f;
            for (int t = 0; t < 3; t++) {
                char *end;
                float w = strtof(tok[4 + t], &end);
                if (end == tok[4 + t] || *end || !isfinite(w)) {
                    fmf_errf(err, err_size, "%s:%ld: bad barycentric weight '%s'", path, line, tok[4 + t]);
                    st = FM_E_PARSE;
                    goto done;
                }
                m->v[t] = (int32_t)v[t];
                m->w[t] = w;
                sum += w;
            }
            if (fabsf(sum - 1.0f) > FMF_BARY_SUM_TOL) {
                fmf_errf(err, err_size, "%s:%ld: barycentric weights sum to %g, not 1", path, line, (double)sum);
                st = FM_E_PARSE;
                goto done;
            }
        }
        seen[k] = 1;
        seen_line[k] = line;
        count++;
        if (k > max_index)
            max_index = k;
    }
    if (count == 0) {
        fmf_errf(err, err_size, "%s: no landmarks", path);
        st = FM_E_PARSE;
        goto done;
    }
    for (long k = 0; k <= max_index; k++)
        if (!seen[k]) {
            fmf_errf(err, err_size, "%s: landmark %ld is missing (indices must be 0..%ld, each once)", path, k,
                     max_index);
            st = FM_E_PARSE;
            goto done;
        }
    if (layout_line && count != 68) {
        fmf_errf(err, err_size, "%s:%ld: 'layout ibug68', but the map has %ld landmarks", path, layout_line,
                 count);
        st = FM_E_PARSE;
        goto done;
    }
    fmf_landmark *shrunk = realloc(lm, (size_t)count * sizeof *lm);
    if (shrunk)
        lm = shrunk;
    if (sil) {
        fmf_face tmp;
        memset(&tmp, 0, sizeof tmp);
        tmp.landmarks = lm;
        tmp.n_landmarks = (int32_t)count;
        char why[256];
        if (fmf_set_silhouette(&tmp, sil, why, sizeof why) != FM_OK) {
            fmf_errf(err, err_size, "%s:%ld: %s", path, sil_line, why);
            st = FM_E_PARSE;
            goto done;
        }
    }
    *out = lm;
    *n_out = (int32_t)count;
    if (ibug68)
        *ibug68 = layout_line != 0;
    lm = NULL;
done:
    free(lm);
    free(seen);
    free(seen_line);
    free(text);
    return st;
}

fm_status fmf_set_silhouette(fmf_face *face, const char *spec, char *err, size_t err_size)
{
    const char *p = spec;
    if (!spec || !*spec) {
        fmf_errf(err, err_size, "--silhouette: empty list");
        return FM_E_ARG;
    }
    for (int32_t k = 0; k < face->n_landmarks; k++)
        face->landmarks[k].silhouette = 0;
    if (strcmp(spec, "none") == 0)
        return FM_OK;
    uint8_t *flag = calloc((size_t)face->n_landmarks + 1, 1);
    if (!flag) {
        fmf_errf(err, err_size, "--silhouette: out of memory");
        return FM_E_NOMEM;
    }
    while (*p) {
        char *end;
        long a = strtol(p, &end, 10), b;
        if (end == p || a < 0)
            goto bad;
        b = a;
        p = end;
        if (*p == '-') {
            const char *q = p + 1;
            b = strtol(q, &end, 10);
            if (end == q || b < a)
                goto bad;
            p = end;
        }
        if (b >= face->n_landmarks) {
            fmf_errf(err, err_size, "--silhouette %s: landmark %ld does not exist (the model has %ld)", spec, b,
                     (long)face->n_landmarks);
            free(flag);
            return FM_E_ARG;
        }
        for (long k = a; k <= b; k++)
            flag[k] = 1;
        if (*p == ',')
            p++;
        else if (*p)
            goto bad;
    }
    for (int32_t k = 0; k < face->n_landmarks; k++)
        face->landmarks[k].silhouette = flag[k];
    free(flag);
    return FM_OK;
bad:
    free(flag);
    fmf_errf(err, err_size, "--silhouette '%s': expected a list like 0-14 or 0-16,27", spec);
    return FM_E_ARG;
}
