/* number.c - strict number parsing (number.h). */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "number.h"

static const char *skip_blanks(const char *s)
{
    while (*s == ' ' || *s == '\t')
        s++;
    return s;
}

/* strtod/strtol read s up to e: the whole string, blanks after it allowed
 * (an empty string reads nothing). */
static int whole(const char *s, const char *e)
{
    return e != s && *skip_blanks(e) == '\0';
}

int fmio_parse_double(const char *s, double *out)
{
    char *e;
    s = skip_blanks(s);
    errno = 0;
    double v = strtod(s, &e);
    if (!whole(s, e) || errno == ERANGE || !(v == v) || v > 1e300 || v < -1e300)
        return 0;
    *out = v;
    return 1;
}

int fmio_parse_float(const char *s, float *out)
{
    double v;
    if (!fmio_parse_double(s, &v) || v > 3.0e38 || v < -3.0e38)
        return 0;
    *out = (float)v;
    return 1;
}

int fmio_parse_long(const char *s, long lo, long hi, long *out)
{
    char *e;
    s = skip_blanks(s);
    errno = 0;
    long v = strtol(s, &e, 10);
    if (!whole(s, e) || errno == ERANGE || v < lo || v > hi)
        return 0;
    *out = v;
    return 1;
}

int fmio_parse_floats(const char *s, int n, float *out, char sep)
{
    /* Each field is copied out and parsed whole, so that the list's rules
     * are exactly the single number's (no partial strtod prefix). */
    char field[64];
    for (int i = 0; i < n; i++) {
        const char *e = strchr(s, sep);
        if (i == n - 1)
            e = s + strlen(s);
        else if (!e)
            return 0;
        size_t len = (size_t)(e - s);
        if (len >= sizeof field)
            return 0;
        memcpy(field, s, len);
        field[len] = '\0';
        if (!fmio_parse_float(field, &out[i]))
            return 0;
        s = e + 1;
    }
    return 1;
}

int fmio_parse_option(const char *tool, const char *opt, const char *s, double lo, double hi,
                      double *out)
{
    double v;
    if (!fmio_parse_double(s, &v) || !(v >= lo && v <= hi)) {
        fprintf(stderr, "%s: %s needs a number in [%g, %g], got '%s'\n", tool, opt, lo, hi, s);
        return 0;
    }
    *out = v;
    return 1;
}
