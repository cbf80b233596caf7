/*
 * file.h - reading a whole file, the one implementation for libfmio and the
 * tools (fmtrack and fmbench load model.bin with it).
 */
#ifndef FMIO_FILE_H
#define FMIO_FILE_H

#include <stddef.h>
#include <stdint.h>

#include "fm.h"

/* Reads the whole file at path into a malloc'd buffer *buf (a NUL appended,
 * not counted in *len; the caller frees it). max: the largest size accepted.
 * FM_OK; FM_E_IO (cannot open, a directory, read error), FM_E_NOMEM, or FM_E_PARSE
 * (larger than max), with the path in err. *buf is NULL on error. */
fm_status fmio_read_file(const char *path, size_t max, uint8_t **buf, size_t *len, char *err,
                         size_t err_size);

#endif /* FMIO_FILE_H */
