/*
 * image.h - owned 8-bit images for the tools (libfmio.a): load JPEG, PNG and
 * PGM/PPM (format found by magic bytes, never by extension), save PNG, PGM/PPM
 * and JPEG, and wrap a gray image as the runtime's borrowed fm_image.
 *
 * Every function returns an fm_status (fm.h) and, on error, writes a message
 * naming the file into err (err_size bytes, always NUL-terminated; err may be
 * NULL when err_size is 0). No global state; libjpeg's error_exit never leaves
 * this module (each decoder keeps its own error manager and jmp_buf).
 */
#ifndef FMIO_IMAGE_H
#define FMIO_IMAGE_H

#include <stddef.h>
#include <stdint.h>

#include "fm.h"

/* Largest accepted width or height, and pixel count, of any decoded image or
 * video frame: larger headers are rejected as corrupt (FM_E_PARSE). */
#define FMIO_MAX_DIM 16384
#define FMIO_MAX_PIXELS ((size_t)1 << 27)

/* An owned image: width * height pixels of channels bytes (1 = gray,
 * 3 = RGB), rows tightly packed (row stride = width * channels), data from
 * malloc. A zeroed struct is the empty image. */
typedef struct fmio_image {
    int width;
    int height;
    int channels; /* 1 or 3 */
    uint8_t *data;
} fmio_image;

/* Allocate width x height x channels (1 or 3), contents undefined.
 * FM_E_ARG for bad sizes (including > FMIO_MAX_DIM), FM_E_NOMEM. */
fm_status fmio_image_alloc(fmio_image *im, int width, int height, int channels, char *err,
                           size_t err_size);
/* Free the pixels and zero the struct. NULL and empty images are fine. */
void fmio_image_free(fmio_image *im);

/* want_channels for the loaders: 0 keeps the file's own (gray stays 1,
 * anything in colour becomes 3), 1 converts to gray, 3 to RGB. Alpha is
 * dropped; palette and 16-bit PNGs are converted. */
#define FMIO_NATIVE 0
#define FMIO_GRAY 1
#define FMIO_RGB 3

/* Load an image file (JPEG, PNG, PGM P5 or PPM P6 with maxval 255).
 * ensures: on FM_OK *out is a new image the caller frees; on error *out is
 * empty. Errors: FM_E_IO (cannot open/read), FM_E_PARSE (corrupt or truncated
 * data), FM_E_UNSUPPORTED (unknown magic, maxval != 255), FM_E_NOMEM. */
fm_status fmio_image_load(const char *path, int want_channels, fmio_image *out, char *err,
                          size_t err_size);
/* The same from memory; name is used in messages only (may be NULL). */
fm_status fmio_image_decode(const uint8_t *buf, size_t len, int want_channels, const char *name,
                            fmio_image *out, char *err, size_t err_size);
/* Decode one JPEG from memory into *out, reusing out->data when out is an
 * image of exactly the decoded size and channel count (otherwise it is freed
 * and reallocated). For video: no allocation per frame. out must be empty or
 * a valid image. Gray output decodes straight to JCS_GRAYSCALE. On error
 * out is freed (empty). Corrupt-data warnings of libjpeg (e.g. premature
 * end of data) are errors here, except "extraneous bytes before marker". */
fm_status fmio_jpeg_decode(const uint8_t *buf, size_t len, int want_channels, const char *name,
                           fmio_image *out, char *err, size_t err_size);

/* A gray decode of part of a frame, for video whose next frame's pixels of
 * interest are known (the tracker's footprint plus a margin).
 * requires: crop = x0, y0, x1, y1 (inclusive pixel box, any values: it is
 * clamped to the frame); out empty or a valid image.
 * ensures on FM_OK: when out already was a 1-channel image of this JPEG's
 * size and the clamped box is neither empty nor the whole frame, only the
 * box is decoded, widened to whole iMCU columns (16 pixels in 4:2:0) by
 * libjpeg-turbo's jpeg_crop_scanline, rows skipped with
 * jpeg_skip_scanlines; the pixels outside keep what out held (an earlier
 * frame), but for the last row's within the box's columns, decoded too (the
 * damage check below). Else the whole frame is decoded (out reallocated as
 * fmio_jpeg_decode does). got = the box holding this frame's pixels, the
 * whole frame when not cropped. Every pixel inside got equals the full
 * decode's (Y's blocks do not depend on each other; tests/test_io_video.c).
 * The entropy-coded data of the whole frame is still read, so a damaged
 * frame fails as fmio_jpeg_decode fails on it. Errors as fmio_jpeg_decode
 * (out freed). */
fm_status fmio_jpeg_decode_crop(const uint8_t *buf, size_t len, const int crop[4],
                                const char *name, fmio_image *out, int got[4], char *err,
                                size_t err_size);

/* Save. PNG and PGM/PPM keep the channels (PGM for 1 channel, PPM for 3);
 * quality 1..100 for JPEG. fmio_image_save picks the format from the
 * extension (.png, .pgm, .ppm, .pnm, .jpg, .jpeg; case-insensitive) with
 * JPEG quality 90, FM_E_ARG for another extension. */
fm_status fmio_image_save_png(const char *path, const fmio_image *im, char *err, size_t err_size);
fm_status fmio_image_save_pnm(const char *path, const fmio_image *im, char *err, size_t err_size);
fm_status fmio_image_save_jpeg(const char *path, const fmio_image *im, int quality, char *err,
                               size_t err_size);
fm_status fmio_image_save(const char *path, const fmio_image *im, char *err, size_t err_size);
/* Encode a JPEG into a malloc'd buffer (*buf, *len; caller frees). */
fm_status fmio_jpeg_encode(const fmio_image *im, int quality, uint8_t **buf, size_t *len,
                           char *err, size_t err_size);

/* Gray <-> RGB. Gray = (77 R + 150 G + 29 B + 128) >> 8 (BT.601 luma).
 * requires: out is empty (zeroed) or a valid image, and out != in.
 * ensures: out is freed first, then gets a new image. */
fm_status fmio_image_convert(const fmio_image *in, int channels, fmio_image *out, char *err,
                             size_t err_size);

/* Wrap a gray image as the runtime's borrowed fm_image (stride = width,
 * pixel_step 1). FM_E_IMAGE unless im is a non-empty 1-channel image. */
fm_status fmio_image_as_fm(const fmio_image *im, fm_image *out);

#endif /* FMIO_IMAGE_H */
