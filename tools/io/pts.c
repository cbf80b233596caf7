/* pts.c - ibug .pts landmark files, read strictly and written exactly. */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "io_internal.h"
#include "outfile.h"
#include "pts.h"

/* "key: value" with optional spaces; returns the value or NULL. */
static char *after_key(char *line, const char *key)
{
    size_t n = strlen(key);
    line = fmio__trim(line);
    if (strncmp(line, key, n) != 0)
        return NULL;
    line += n;
    while (*line == ' ' || *line == '\t')
        line++;
    if (*line != ':')
        return NULL;
    return line + 1;
}

/* 1 when s is a number that is NaN, infinite or beyond float (strtod's
 * "nan", "inf", "1e999"): said so rather than "expected 'x y'". */
static int not_finite(const char *s)
{
    char *e;
    double v = strtod(s, &e);
    return e != s && *fmio__trim(e) == '\0' && !(v > -3.0e38 && v < 3.0e38);
}

static fm_status pts_parse(const char *path, char *text, int expected_n, float **xy_out,
                           int *n_out, char *err, size_t err_size)
{
    char *cur = text, *line;
    int ln = 0;
#define BAD(...) (fmio__err(FM_E_PARSE, err, err_size, __VA_ARGS__))
    line = fmio__next_line(&cur);
    ln++;
    char *v = line ? after_key(line, "version") : NULL;
    long ver;
    if (!v || !fmio_parse_long(v, 1, 1, &ver))
        return BAD("%s:%d: expected 'version: 1'", path, ln);
    line = fmio__next_line(&cur);
    ln++;
    v = line ? after_key(line, "n_points") : NULL;
    long n;
    if (!v || !fmio_parse_long(v, 1, FMIO_PTS_MAX, &n))
        return BAD("%s:%d: expected 'n_points: N' with 1 <= N <= %d", path, ln, FMIO_PTS_MAX);
    if (expected_n > 0 && n != expected_n)
        return BAD("%s:%d: n_points is %ld, expected %d", path, ln, n, expected_n);
    line = fmio__next_line(&cur);
    ln++;
    if (!line || strcmp(fmio__trim(line), "{") != 0)
        return BAD("%s:%d: expected '{'", path, ln);
    float *xy = fmio__alloc2((size_t)n, 2 * sizeof *xy);
    if (!xy)
        return fmio__err(FM_E_NOMEM, err, err_size, "%s: out of memory", path);
    for (long i = 0; i < n; i++) {
        line = fmio__next_line(&cur);
        ln++;
        if (!line) {
            free(xy);
            return BAD("%s:%d: file ends after %ld of %ld points", path, ln, i, n);
        }
        char *t = fmio__trim(line);
        char *sp = t;
        while (*sp && *sp != ' ' && *sp != '\t')
            sp++;
        int ok = *sp != '\0';
        char *ys = NULL; /* the y field */
        if (ok) {
            *sp = '\0';
            ys = sp + 1;
            ok = fmio_parse_float(t, &xy[2 * i]) && fmio_parse_float(ys, &xy[2 * i + 1]);
        }
        if (!ok) {
            free(xy);
            if (strcmp(t, "}") == 0)
                return BAD("%s:%d: '}' after %ld of %ld points", path, ln, i, n);
            if (not_finite(t) || (ys && not_finite(ys)))
                return BAD("%s:%d: point %ld of %ld is not a finite number", path, ln, i + 1, n);
            return BAD("%s:%d: expected 'x y' (point %ld of %ld)", path, ln, i + 1, n);
        }
    }
    line = fmio__next_line(&cur);
    ln++;
    if (!line || strcmp(fmio__trim(line), "}") != 0) {
        free(xy);
        return BAD("%s:%d: expected '}' after %ld points", path, ln, n);
    }
    while ((line = fmio__next_line(&cur)) != NULL) {
        ln++;
        if (*fmio__trim(line) != '\0') {
            free(xy);
            return BAD("%s:%d: unexpected text after '}'", path, ln);
        }
    }
#undef BAD
    *xy_out = xy;
    *n_out = (int)n;
    return FM_OK;
}

fm_status fmio_pts_read(const char *path, int expected_n, float **xy, int *n, char *err,
                        size_t err_size)
{
    *xy = NULL;
    *n = 0;
    uint8_t *buf;
    char *text;
    fm_status st = fmio__read_text(path, (size_t)16 << 20, &buf, &text, err, err_size);
    if (st)
        return st;
    st = pts_parse(path, text, expected_n, xy, n, err, err_size);
    free(buf);
    return st;
}

fm_status fmio_pts_write(const char *path, const float *xy, int n, char *err, size_t err_size)
{
    if (!xy || n < 1 || n > FMIO_PTS_MAX)
        return fmio__err(FM_E_ARG, err, err_size, "%s: bad point count %d", path, n);
    fmio_out *o;
    fm_status st = fmio_out_open(path, 0, &o, err, err_size);
    if (st)
        return st;
    FILE *f = fmio_out_file(o);
    fprintf(f, "version: 1\nn_points: %d\n{\n", n);
    for (int i = 0; i < n; i++)
        fprintf(f, "%.9g %.9g\n", (double)xy[2 * i], (double)xy[2 * i + 1]);
    fprintf(f, "}\n");
    return fmio_out_commit(o, err, err_size);
}
