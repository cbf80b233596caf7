/* io_internal.h - helpers shared inside libfmio (not for tools). */
#ifndef FMIO_INTERNAL_H
#define FMIO_INTERNAL_H

#include <stddef.h>
#include <stdint.h>

#include "file.h" /* fmio_read_file */
#include "fm.h"
#include "number.h" /* fmio_parse_double, ... */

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
/* Trim spaces and tabs at both ends, in place. */
char *fmio__trim(char *s);

#endif /* FMIO_INTERNAL_H */
