/*
 * number.h - strict number parsing, the one implementation for libfmio's
 * readers (CSV, .pts, setup files) and the tools' command-line options;
 * and the exact fast "%.9g" of a float that the motion CSV and fmtrack's
 * JSONL write (the 9 digits read back to the same float).
 */
#ifndef FMIO_NUMBER_H
#define FMIO_NUMBER_H

/* The whole of s (spaces and tabs around it allowed) must be one number:
 * a finite double / a finite float / a decimal integer in [lo, hi]. Return 1
 * and set *out on success; 0 (and *out untouched) for an empty string,
 * trailing text, NaN, an infinity or an out-of-range value. */
int fmio_parse_double(const char *s, double *out);
int fmio_parse_float(const char *s, float *out);
int fmio_parse_long(const char *s, long lo, long hi, long *out);

/* Exactly n finite floats separated by the character sep (e.g. "x,y,w,h"
 * for n = 4, sep ','), each as fmio_parse_float. Return 1 on success; 0
 * for fewer or more fields or a bad one (out[] may then be partly written). */
int fmio_parse_floats(const char *s, int n, float *out, char sep);

/* A command-line option's number: fmio_parse_double and lo <= value <= hi.
 * On failure prints "TOOL: OPT needs a number in [LO, HI], got 'S'" on
 * stderr and returns 0; 1 and *out set on success. */
int fmio_parse_option(const char *tool, const char *opt, const char *s, double lo, double hi,
                      double *out);

/* The bytes fmio_format_g9 may write, its NUL included: the longest "%.9g"
 * of a float is 15 characters ("-1.17549435e-38"). */
#define FMIO_G9_SIZE 16

/* Requires buf to hold FMIO_G9_SIZE bytes. Writes v as
 * snprintf(buf, FMIO_G9_SIZE, "%.9g", (double)v) does with glibc in the
 * default rounding mode (round half to even), byte for byte, NUL-terminated;
 * returns the length (without the NUL). Zeros and finite values with
 * 1e-4 <= |v| < 1e9 (nearly every number of a tracking CSV) are formatted
 * here, in integer arithmetic; the others (NaN, infinities, tiny, huge) by
 * snprintf itself. tests/test_io_number.c compares the two. */
int fmio_format_g9(char *buf, float v);

#endif /* FMIO_NUMBER_H */
