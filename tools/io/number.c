/* number.c - strict number parsing and the exact "%.9g" of a float (number.h). */
#include <errno.h>
#include <stdint.h>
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

/* --- "%.9g" of a float ----------------------------------------------------------
 *
 * printf rounds the exact binary value of its double (here an exact float) to
 * 9 significant digits, round half to even, then chooses the fixed form when
 * the decimal exponent X of the ROUNDED value is in [-4, 9). With v = m 2^e
 * (m the 24-bit significand) and d = floor(log10 |v|), the 9 digits are the
 * integer N = m 10^(8-d) 2^e rounded, exact in 64 bits: m < 2^24 and
 * 10^(8-d) <= 10^12 for d >= -4, and 2^24 10^12 < 2^64. */

/* The doubles 10^-4 .. 10^9, k_p10[j + 4] = 10^j: a float compares with them
 * as with the true powers (no float lies between 10^j and its double, which
 * is within 2^-53 of it; tests/test_io_number.c reads every float near each). */
static const double k_p10[14] = {1e-4, 1e-3, 1e-2, 1e-1, 1e0, 1e1, 1e2,
                                 1e3,  1e4,  1e5,  1e6,  1e7, 1e8, 1e9};
static const uint64_t k_p10_int[13] = {1ull,
                                       10ull,
                                       100ull,
                                       1000ull,
                                       10000ull,
                                       100000ull,
                                       1000000ull,
                                       10000000ull,
                                       100000000ull,
                                       1000000000ull,
                                       10000000000ull,
                                       100000000000ull,
                                       1000000000000ull};

/* "00" .. "99": two digits per division. */
static const char k_digit_pairs[201] = "0001020304050607080910111213141516171819"
                                      "2021222324252627282930313233343536373839"
                                      "4041424344454647484950515253545556575859"
                                      "6061626364656667686970717273747576777879"
                                      "8081828384858687888990919293949596979899";

/* What the fast path does not cover: printf itself. */
static int format_g9_printf(char *buf, float v)
{
    return snprintf(buf, FMIO_G9_SIZE, "%.9g", (double)v);
}

int fmio_format_g9(char *buf, float v)
{
    uint32_t bits;
    memcpy(&bits, &v, sizeof bits);
    uint32_t mag = bits & 0x7fffffffu;
    if (mag == 0) { /* "%.9g" of -0 is "-0" */
        char *p = buf;
        if (bits >> 31)
            *p++ = '-';
        *p++ = '0';
        *p = '\0';
        return (int)(p - buf);
    }
    /* |v| < 2^-14 (subnormals too) and |v| >= 2^30 (NaN, infinities too) fail this. */
    int e2 = (int)(mag >> 23) - 127; /* 2^e2 <= |v| < 2^(e2 + 1) */
    if (e2 < -14 || e2 > 29)
        return format_g9_printf(buf, v);
    double a = (double)v < 0 ? -(double)v : (double)v;
    if (a < 1e-4 || a >= 1e9)
        return format_g9_printf(buf, v);
    /* d is floor(e2 log10 2) or one more (1233 / 4096 is log10 2 to 5e-6,
     * exact enough for |e2| < 30); the division floors for negative e2. */
    int l2 = e2 * 1233;
    int d = l2 >= 0 ? l2 / 4096 : -((-l2 + 4095) / 4096);
    if (a >= k_p10[d + 5])
        d++;
    uint64_t m = (mag & 0x7fffffu) | 0x800000u;
    int e = e2 - 23; /* |v| = m 2^e */
    uint64_t x = m * k_p10_int[8 - d];
    uint64_t n;
    if (e >= 0) {
        n = x << e; /* |v| >= 2^23: an integer, nothing to round */
    } else {
        int s = -e; /* at most 37 */
        uint64_t rem = x & ((1ull << s) - 1), half = 1ull << (s - 1);
        n = x >> s;
        if (rem > half || (rem == half && (n & 1)))
            n++;
    }
    if (n >= 1000000000ull) { /* rounded up to 10^(d+1): X = d + 1 */
        n /= 10;
        d++;
        if (d > 8) /* 10^9 has the exponent form */
            return format_g9_printf(buf, v);
    }
    /* The 9 digits two at a time; dig[9..16] pad the fixed-size copy below. */
    char dig[17] = {0};
    uint32_t q = (uint32_t)n;
    for (int i = 7; i > 0; i -= 2) {
        memcpy(dig + i, k_digit_pairs + 2 * (q % 100), 2);
        q /= 100;
    }
    dig[0] = (char)('0' + q);
    /* %g drops the fraction's trailing zeros, and the point with them. */
    int nd = 9, n_int = d >= 0 ? d + 1 : 0;
    while (nd > n_int && nd > 1 && dig[nd - 1] == '0')
        nd--;
    /* Built in tmp with fixed-size copies (no call per number), then the
     * FMIO_G9_SIZE bytes copied out: 19 bytes at most are written in tmp. */
    char tmp[24];
    char *t = tmp;
    if (bits >> 31)
        *t++ = '-';
    if (d >= 0) {
        memcpy(t, dig, 9);
        memcpy(t + n_int + 1, dig + n_int, 8); /* the fraction, after the point */
        t[n_int] = '.';
        t += nd > n_int ? nd + 1 : n_int;
    } else {
        memcpy(t, "0.000", 5); /* "0." and -d - 1 zeros */
        t += 1 - d;
        memcpy(t, dig, 9);
        t += nd;
    }
    *t = '\0';
    memcpy(buf, tmp, FMIO_G9_SIZE);
    return (int)(t - tmp);
}
