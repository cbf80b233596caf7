/* util.c - small helpers shared inside libfmio. */
#include <errno.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>

#include "io_internal.h"

fm_status fmio__err(fm_status st, char *err, size_t err_size, const char *fmt, ...)
{
    if (err && err_size > 0) {
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(err, err_size, fmt, ap);
        va_end(ap);
    }
    return st;
}

void *fmio__alloc2(size_t a, size_t b)
{
    if (b != 0 && a > SIZE_MAX / b)
        return NULL;
    size_t n = a * b;
    return malloc(n ? n : 1);
}

char *fmio__strdup(const char *s)
{
    size_t n = strlen(s) + 1;
    char *d = malloc(n);
    if (d)
        memcpy(d, s, n);
    return d;
}

char *fmio__join(const char *dir, const char *name)
{
    if (name[0] == '/' || dir == NULL || dir[0] == '\0')
        return fmio__strdup(name);
    size_t a = strlen(dir), b = strlen(name);
    int slash = dir[a - 1] != '/';
    char *s = malloc(a + (size_t)slash + b + 1);
    if (!s)
        return NULL;
    memcpy(s, dir, a);
    if (slash)
        s[a] = '/';
    memcpy(s + a + slash, name, b + 1);
    return s;
}

int fmio__has_ext(const char *name, const char *ext)
{
    size_t a = strlen(name), b = strlen(ext);
    return a > b && strcasecmp(name + a - b, ext) == 0;
}

fm_status fmio_read_file(const char *path, size_t max, uint8_t **buf, size_t *len, char *err,
                         size_t err_size)
{
    *buf = NULL;
    *len = 0;
    FILE *f = fopen(path, "rb");
    if (!f)
        return fmio__err(FM_E_IO, err, err_size, "%s: cannot open: %s", path, strerror(errno));
    struct stat sb;
    if (fstat(fileno(f), &sb) == 0 && S_ISDIR(sb.st_mode)) {
        fclose(f);
        return fmio__err(FM_E_IO, err, err_size, "%s: is a directory, not a file", path);
    }
    size_t cap = 1 << 16, n = 0;
    uint8_t *b = malloc(cap + 1);
    if (!b) {
        fclose(f);
        return fmio__err(FM_E_NOMEM, err, err_size, "%s: out of memory", path);
    }
    for (;;) {
        if (n == cap) {
            if (cap >= max) {
                free(b);
                fclose(f);
                return fmio__err(FM_E_PARSE, err, err_size, "%s: file larger than %zu bytes",
                                 path, max);
            }
            size_t ncap = cap * 2 > max ? max : cap * 2;
            uint8_t *nb = realloc(b, ncap + 1);
            if (!nb) {
                free(b);
                fclose(f);
                return fmio__err(FM_E_NOMEM, err, err_size, "%s: out of memory", path);
            }
            b = nb;
            cap = ncap;
        }
        size_t got = fread(b + n, 1, cap - n, f);
        n += got;
        if (got == 0)
            break;
    }
    int bad = ferror(f);
    fclose(f);
    if (bad) {
        free(b);
        return fmio__err(FM_E_IO, err, err_size, "%s: read error", path);
    }
    b[n] = 0;
    *buf = b;
    *len = n;
    return FM_OK;
}

char *fmio__next_line(char **cursor)
{
    char *s = *cursor;
    if (!s || !*s)
        return NULL;
    char *e = s;
    while (*e && *e != '\n')
        e++;
    char *next = *e ? e + 1 : e;
    if (e > s && e[-1] == '\r')
        e--;
    *e = '\0';
    *cursor = next;
    return s;
}

fm_status fmio__read_text(const char *path, size_t max, uint8_t **buf, char **text, char *err,
                          size_t err_size)
{
    size_t len;
    *text = NULL;
    fm_status st = fmio_read_file(path, max, buf, &len, err, err_size);
    if (st)
        return st;
    if (strlen((const char *)*buf) != len) {
        free(*buf);
        *buf = NULL;
        return fmio__err(FM_E_PARSE, err, err_size, "%s: binary data (NUL byte) in a text file",
                         path);
    }
    *text = (char *)*buf;
    if (len >= 3 && (*buf)[0] == 0xEF && (*buf)[1] == 0xBB && (*buf)[2] == 0xBF)
        *text += 3;
    return FM_OK;
}

char *fmio__trim(char *s)
{
    while (*s == ' ' || *s == '\t')
        s++;
    size_t n = strlen(s);
    while (n > 0 && (s[n - 1] == ' ' || s[n - 1] == '\t' || s[n - 1] == '\r'))
        s[--n] = '\0';
    return s;
}

