/* io_internal.h - helpers shared inside libfmio (not for tools). */
#ifndef FMIO_INTERNAL_H
#define FMIO_INTERNAL_H

#include <stddef.h>
#include <stdint.h>

#include "file.h" /* fmio_read_file */
#include "fm.h"

#if defined(__GNUC__)
#define FMIO__PRINTF(a, b) __attribute__((format(printf, a, b)))
#else
#define FMIO__PRINTF(a, b)
#endif

/* snprintf into err (if err_size > 0) and return st. */
fm_status fmio__err(fm_status st, char *err, size_t err_size, const char *fmt, ...)
    FMIO__PRINTF(4, 5);
/* malloc(a * b) with overflow check; NULL on overflow or failure. */
void *fmio__alloc2(size_t a, size_t b);
/* strdup; NULL on failure. */
char *fmio__strdup(const char *s);
/* dir + "/" + name (name returned as-is when absolute). malloc'd. */
char *fmio__join(const char *dir, const char *name);
/* Case-insensitive "does name end with ext" (ext with the dot). */
int fmio__has_ext(const char *name, const char *ext);

/* Lines of a NUL-terminated text buffer, split in place: returns the next
 * line with its CR/LF removed (NUL-terminated) and advances *cursor; NULL
 * at the end. */
char *fmio__next_line(char **cursor);
/* Read a text file for parsing: as fmio_read_file, plus FM_E_PARSE when it
 * holds NUL bytes; a UTF-8 BOM is skipped (*text points past it). */
fm_status fmio__read_text(const char *path, size_t max, uint8_t **buf, char **text, char *err,
                          size_t err_size);
/* Strict number parsing: the whole of s (surrounding spaces allowed) must be
 * a finite number / an int in [lo, hi]. Return 1 on success. */
int fmio__parse_float(const char *s, float *out);
int fmio__parse_double(const char *s, double *out);
int fmio__parse_long(const char *s, long lo, long hi, long *out);
/* Trim spaces and tabs at both ends, in place. */
char *fmio__trim(char *s);

#endif /* FMIO_INTERNAL_H */
