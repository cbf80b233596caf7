/*
 * pts.h - ibug .pts landmark files:
 *     version: 1
 *     n_points: N
 *     {
 *     x y          (N lines, pixels, image coordinates of fm.h)
 *     }
 * Strict: any other line (except blank lines and trailing whitespace) is an
 * error naming file:line. Note that ibug's own files are 1-based (pixel
 * centres at 1); libfm reads and writes the numbers as they are, in fm.h's
 * convention ((0,0) = centre of the top-left pixel).
 */
#ifndef FMIO_PTS_H
#define FMIO_PTS_H

#include <stddef.h>

#include "fm.h"

#define FMIO_PTS_MAX 100000 /* largest n_points accepted */

/* Read a .pts file. expected_n > 0 requires n_points == expected_n
 * (FM_E_PARSE otherwise, naming both counts); expected_n <= 0 accepts any.
 * ensures: on FM_OK *xy is a malloc'd array of 2 * *n floats (x0, y0, x1, ...)
 * that the caller frees; on error *xy = NULL, *n = 0.
 * Errors: FM_E_IO, FM_E_PARSE (message "file:line: problem"), FM_E_NOMEM. */
fm_status fmio_pts_read(const char *path, int expected_n, float **xy, int *n, char *err,
                        size_t err_size);
/* Write n points (xy holds 2n floats) with full float precision (%.9g). */
fm_status fmio_pts_write(const char *path, const float *xy, int n, char *err, size_t err_size);

#endif /* FMIO_PTS_H */
