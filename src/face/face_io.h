/*
 * face_io.h - helpers of the face-model file (fmf_io.c) that the importers,
 * fmface and the tests share. The file format itself is in
 * docs/face-model-format.md.
 */
#ifndef FM_FACE_IO_H
#define FM_FACE_IO_H

#include <stddef.h>
#include <stdint.h>

#include "face.h"

/* Format version written by fmf_face_write; a reader accepts this major
 * version and any minor version (minors only add optional chunks). */
#define FMF_VERSION_MAJOR 1
#define FMF_VERSION_MINOR 0

/* Limits enforced by the reader, the writer and the importers. */
#define FMF_MAX_VERTS (1 << 24)
#define FMF_MAX_MODES 4096     /* identity modes, expressions, core tensor dims */
#define FMF_MAX_LANDMARKS 65536
#define FMF_MAX_TRIS (1 << 26)
#define FMF_MAX_TEX_SIDE 16384

/* Tolerance on the sum of a landmark's barycentric weights (must be 1). */
#define FMF_BARY_SUM_TOL 0.01f

/* Check that *face is a consistent model: counts within the limits above and
 * coherent with the arrays present, every index in range, every float finite,
 * barycentric weights summing to 1, expression names non-empty, printable,
 * without spaces and unique, texture channels 1 or 3. Returns FM_OK or
 * FM_E_MODEL_CORRUPT / FM_E_MODEL_LIMIT with "what: problem" in err, where
 * what names the file (or the model being built). */
fm_status fmf_face_check(const fmf_face *face, const char *what, char *err, size_t err_size);

/* snprintf into err when err_size > 0 (a NULL err with err_size 0 is fine). */
void fmf_errf(char *err, size_t err_size, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;

#endif /* FM_FACE_IO_H */
