/*
 * video.h - frame sources and video writers for the tools.
 *
 * One frame-source API over every input fmtrack accepts:
 *   "-"                  stdin: Y4M or MJPEG (found by the first bytes)
 *   FILE.y4m             YUV4MPEG2 (C420jpeg, C420, C420paldv, C420mpeg2,
 *                        C422, C444, Cmono; progressive or not)
 *   FILE (JPEG data)     MJPEG: concatenated JPEG frames (any extension;
 *                        a single .jpg is a one-frame MJPEG source)
 *   FILE (PNG/PGM/PPM)   a single image, one frame
 *   DIR                  an image folder: *.jpg, *.jpeg, *.png, *.pgm, *.ppm
 *                        (case-insensitive), sorted by name (strcmp)
 *   /dev/videoN, any character device, or "v4l2:PATH"   a V4L2 camera
 *   "yuyv:WxH:FILE"      raw YUYV frames (a camera's buffers recorded; FILE
 *                        "-": stdin), converted as a YUYV camera's
 * The kind of a file is found by its magic bytes, not its extension.
 *
 * Frames come out as 8-bit gray (the Y plane for Y4M / YUYV, decoded
 * straight to gray for JPEG), or RGB when asked for. Results of next():
 *   FM_OK       a frame in *frame (pixels owned by the source, valid until
 *               the next call or close), or frame->eof = 1 at the end
 *   FM_E_PARSE  a corrupt frame (bad JPEG in MJPEG or from a camera, an
 *               unreadable file in a folder): frame->index is its index;
 *               the source stays usable, call next() again to skip it.
 *               A truncated Y4M frame or a bad FRAME line also gives
 *               FM_E_PARSE, after which the stream ends (eof: Y4M cannot
 *               resynchronise)
 *   FM_E_IO     a fatal error (read error, camera unplugged: "device
 *               disconnected"); further calls return FM_E_IO again
 * Frame indices count every frame in input order, skipped ones included.
 */
#ifndef FMIO_VIDEO_H
#define FMIO_VIDEO_H

#include <stddef.h>
#include <stdio.h>

#include "fm.h"
#include "image.h"

/* Largest single JPEG frame accepted in an MJPEG stream. */
#define FMIO_MJPEG_MAX_FRAME ((size_t)64 << 20)

typedef struct fmio_source_opts {
    int want_channels; /* FMIO_GRAY (0 means gray too) or FMIO_RGB */
    int width, height; /* camera: requested size (0 = driver default) */
    double fps;        /* camera: requested rate; MJPEG/folder: the timestamp
                          rate (0 = 30); Y4M uses its header's F */
    int want_colour;   /* 1: also an RGB copy of every frame in fmio_frame.colour
                          (Y4M, MJPEG, images, MJPEG cameras; raw camera formats
                          leave it empty); image stays as want_channels says,
                          byte for byte the same as without it */
    int luma_in_place; /* 1: the caller reads frame.luma only (tracking, no view):
                          a YUYV camera's (or yuyv: file's) Y bytes are then read
                          where the driver put them (pixel_step 2, no copy) and
                          image stays empty */
} fmio_source_opts;

typedef enum {
    FMIO_SOURCE_Y4M = 1,
    FMIO_SOURCE_MJPEG = 2,
    FMIO_SOURCE_FOLDER = 3,
    FMIO_SOURCE_IMAGE = 4,
    FMIO_SOURCE_V4L2 = 5,
    FMIO_SOURCE_YUYV = 6
} fmio_source_kind;

typedef struct fmio_frame {
    fmio_image image; /* borrowed from the source: do not free */
    long index;       /* 0-based, input order */
    double time_s;    /* index / fps for files; capture time (from the
                         first frame) for cameras */
    int eof;          /* 1: no more frames (image is empty) */
    fmio_image colour; /* with opts.want_colour: the frame in RGB, borrowed
                          like image; empty (data NULL) when the source has none */
    fm_image luma;     /* the frame as the runtime reads it: image (gray) wrapped, or
                          with opts.luma_in_place a YUYV camera's buffer (valid until
                          the next call); data NULL for RGB output */
    int valid[4];      /* x0, y0, x1, y1 (inclusive): the pixels of image that are
                          this frame's; the whole frame unless fmio_source_set_crop
                          cropped its decode (outside: an earlier frame's pixels) */
} fmio_frame;

typedef struct fmio_source fmio_source;

/* Open spec (see above). opts may be NULL (gray, defaults).
 * Errors: FM_E_IO (missing file or device: the message says which, with
 * strerror; busy device), FM_E_PARSE (bad Y4M header), FM_E_UNSUPPORTED
 * (unknown file kind, not a capture device, no usable pixel format),
 * FM_E_NOMEM. */
fm_status fmio_source_open(const char *spec, const fmio_source_opts *opts, fmio_source **out,
                           char *err, size_t err_size);
/* The V4L2 camera path directly (spec "v4l2:PATH" does the same). */
fm_status fmio_v4l2_open(const char *device, const fmio_source_opts *opts, fmio_source **out,
                         char *err, size_t err_size);
fm_status fmio_source_next(fmio_source *src, fmio_frame *frame, char *err, size_t err_size);
void fmio_source_close(fmio_source *src);

/* Decode only part of the next frames (tracking, which reads only the
 * face: fm_tracker_footprint). box = x0, y0, x1, y1, inclusive (clamped to
 * the frame, widened to the codec's blocks: fmio_jpeg_decode_crop); NULL:
 * whole frames again. Only JPEG frames (MJPEG files and streams, MJPEG
 * cameras) with gray output and no colour copy crop; the first frame, a
 * frame of a new size and every other source decode whole. Each frame's
 * valid box says what it holds. src may be NULL. */
void fmio_source_set_crop(fmio_source *src, const int box[4]);
/* Decode the frame the last fmio_source_next returned again, whole (a crop
 * turned out too small): *frame is refreshed, valid the whole frame.
 * FM_OK; FM_E_ARG when there is no such frame to decode (the last call gave
 * no JPEG frame: other sources' frames are whole already); errors of the
 * decode as next() gives them. */
fm_status fmio_source_refill(fmio_source *src, fmio_frame *frame, char *err, size_t err_size);

fmio_source_kind fmio_source_get_kind(const fmio_source *src);
/* Frame rate: Y4M header, camera's granted rate, else opts->fps or 30. */
double fmio_source_fps(const fmio_source *src);
/* Frame size when known before the first frame (Y4M, camera), else 0. */
void fmio_source_size(const fmio_source *src, int *width, int *height);
/* A short description for logs, e.g. "y4m 640x480 30 fps C420jpeg" or
 * "v4l2 /dev/video0 MJPG 640x480 30 fps". */
const char *fmio_source_describe(const fmio_source *src);

/* Find the next complete JPEG (SOI .. EOI) in buf[0..len): markers are
 * parsed by their lengths, entropy-coded data is scanned byte by byte
 * (0xFF00 stuffing and RSTn pass, any other marker ends the scan).
 * Returns 1 with *start and *end (end one past EOI) when found, 0 when buf
 * holds no complete frame yet (more data needed), -1 when the bytes at
 * *start are not a JPEG: *end is then where to resume scanning. Never reads
 * outside buf. Exposed for tests. */
int fmio_mjpeg_find_frame(const uint8_t *buf, size_t len, size_t *start, size_t *end);

/* --- writers ---------------------------------------------------------- */

/* Both write to a temporary next to path that replaces it at the close
 * (outfile.h: a directory or a device is refused; an existing file stays as
 * it was until then, and after a discard). */

/* Y4M writer: colour 0 writes Cmono (gray input; RGB input is converted
 * to luma), colour 1 writes C420jpeg (RGB converted with BT.601 full range,
 * chroma averaged over 2x2; gray input gets neutral chroma). path "-" is
 * stdout. fps as a rational fps_num / fps_den. */
typedef struct fmio_y4m_writer fmio_y4m_writer;
fm_status fmio_y4m_writer_open(const char *path, int width, int height, int fps_num,
                               int fps_den, int colour, fmio_y4m_writer **out, char *err,
                               size_t err_size);
/* The frame must be width x height; FM_E_ARG otherwise. */
fm_status fmio_y4m_writer_frame(fmio_y4m_writer *w, const fmio_image *im, char *err,
                                size_t err_size);
/* Flush and close (stdout is flushed, not closed), renaming the file into
 * place. w may be NULL. */
fm_status fmio_y4m_writer_close(fmio_y4m_writer *w, char *err, size_t err_size);
/* Close and remove the temporary: path stays as it was. w may be NULL. */
void fmio_y4m_writer_discard(fmio_y4m_writer *w);

/* MJPEG writer: each frame appended as one JPEG at the given quality. */
typedef struct fmio_mjpeg_writer fmio_mjpeg_writer;
fm_status fmio_mjpeg_writer_open(const char *path, int quality, fmio_mjpeg_writer **out,
                                 char *err, size_t err_size);
fm_status fmio_mjpeg_writer_frame(fmio_mjpeg_writer *w, const fmio_image *im, char *err,
                                  size_t err_size);
fm_status fmio_mjpeg_writer_close(fmio_mjpeg_writer *w, char *err, size_t err_size);

/* Colour conversion used by the Y4M paths (BT.601 full range, JPEG/JFIF). */
void fmio_rgb_to_ycc(uint8_t r, uint8_t g, uint8_t b, uint8_t *y, uint8_t *cb, uint8_t *cr);
void fmio_ycc_to_rgb(uint8_t y, uint8_t cb, uint8_t cr, uint8_t *r, uint8_t *g, uint8_t *b);

#endif /* FMIO_VIDEO_H */
