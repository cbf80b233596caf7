/*
 * model_format.h - constants of model.bin shared by the runtime reader
 * (format/model_read.c) and the trainer's writer (src/trainer/model_write.c).
 * The byte table is docs/model-format.md. Internal to libfm.
 */
#ifndef FM_MODEL_FORMAT_H
#define FM_MODEL_FORMAT_H

#include <stddef.h>
#include <stdint.h>

#define FM_MODEL_MAGIC "FMMB"     /* bytes 0..3 */
#define FM_MODEL_FORMAT_VERSION 1 /* bytes 4..5, little-endian */
#define FM_MODEL_HEADER_BYTES 32
#define FM_MODEL_NAME_BYTES 32    /* one expression name, NUL-padded */
#define FM_MODEL_CRC_BYTES 4
/* Header bytes 6..7: flags (formerly reserved, 0 in files without optional
 * sections). Unknown bits are rejected. */
#define FM_MODEL_FLAG_CONTOUR 1u  /* a contour section follows the stages */
#define FM_MODEL_FLAG_VERIFY 2u   /* a verifier section follows (after the contour section) */
#define FM_MODEL_FLAG_IBUG68 4u   /* the 68 landmarks are iBUG's, in iBUG order (no section) */
#define FM_MODEL_FLAG_REFINE2D 8u /* a 2D landmark refinement section follows (after the verifier) */
#define FM_MODEL_FLAG_BASIS 16u   /* stage records carry a rank: bins as coefficients in a basis */
#define FM_MODEL_FLAGS_KNOWN 31u
#define FM_MODEL_MAX_REFINE2D 8   /* stages of the 2D landmark refinement */
#define FM_MODEL_MAX_REFINE2D_RANK 64 /* a refinement stage's basis rank (the tracker's coefficient sums) */
#define FM_MODEL_MAX_CAND 32      /* candidates per contour landmark */
#define FM_CONTOUR_OUTERMOST 0    /* contour rule: the candidate projected outermost */
#define FM_CONTOUR_YAW_MAP 1      /* contour rule: candidate index linear in the view yaw */

/* Bytes of one fern record (pairs, thresholds, shift, bins). */
static inline size_t fm__model_fern_bytes(int depth, int dim, int bin_bits)
{
    return (size_t)depth * 6u + 2u + ((size_t)1 << depth) * (size_t)dim * (size_t)(bin_bits / 8);
}

/* CRC-32 (IEEE 802.3, reflected polynomial 0xEDB88320, as zlib's crc32):
 * pass crc = 0 to start, or a previous result to continue. */
uint32_t fm__crc32(uint32_t crc, const uint8_t *data, size_t n);

#endif /* FM_MODEL_FORMAT_H */
