/* source_internal.h - the frame-source object shared by video.c (files)
 * and v4l2.c (cameras). Internal to libfmio. */
#ifndef FMIO_SOURCE_INTERNAL_H
#define FMIO_SOURCE_INTERNAL_H

#include <stdint.h>
#include <stdio.h>

#include "video.h"

typedef struct fmio__v4l2 fmio__v4l2;

struct fmio_source {
    fmio_source_kind kind;
    int want;       /* 1 or 3 */
    int want_colour; /* also fill colour (opts.want_colour) */
    double fps;     /* for timestamps */
    char name[512]; /* the spec, for messages */
    char desc[768];
    int width, height; /* when known in advance */
    long index;        /* index of the next frame */
    int ended;         /* no more frames: return eof */
    int fatal;         /* a fatal error happened: FM_E_IO again */
    fmio_image frame;  /* what next() hands out */
    fmio_image colour; /* its RGB copy, with want_colour */
    int valid[4];      /* the box of frame holding the last frame's pixels */
    int want_luma;     /* opts.luma_in_place */
    int luma_in_place; /* the last frame is in luma, not in frame */
    fm_image luma;     /* then: the camera's buffer, read in place */
    int crop_on;       /* fmio_source_set_crop: decode JPEG frames in crop only */
    int crop[4];
    const uint8_t *jpeg; /* the last JPEG frame's bytes (valid until the next
                            call), for fmio_source_refill; NULL: none */
    size_t jpeg_len;
    char jpeg_name[600];

    /* buffered byte stream (Y4M, MJPEG, stdin) */
    FILE *f;
    int own_f;
    uint8_t *buf;
    size_t buf_len, buf_pos, buf_cap;
    int in_eof;

    /* Y4M */
    int chroma_w, chroma_h, n_chroma; /* chroma plane size and count (0 mono) */
    int alpha;                        /* C444alpha: one more full plane */
    int limited;                      /* XCOLORRANGE=LIMITED */
    uint8_t *planes;                  /* scratch for chroma (and RGB output) */

    /* folder */
    char **files;
    int n_files;

    fmio__v4l2 *cam;
};

/* video.c: the JPEG frame data[0..used) into src->frame (and src->colour
 * with want_colour), cropped when src->crop_on allows it; src->valid gets
 * the box decoded; the bytes are kept for fmio_source_refill. */
fm_status fmio__jpeg_frame(fmio_source *src, const uint8_t *data, size_t used, const char *name,
                           char *err, size_t err_size);

/* frame->luma (the gray image, or the camera's buffer in place) and
 * frame->valid (src->valid, or the whole frame when that is empty) */
void fmio__frame_finish(const fmio_source *src, fmio_frame *frame);

/* v4l2.c */
fm_status fmio__v4l2_next(fmio_source *src, fmio_frame *frame, char *err, size_t err_size);
void fmio__v4l2_close(fmio_source *src);
/* One captured buffer (V4L2 fourcc pixfmt: MJPG, JPEG, YUYV, YU12 or GREY)
 * into src->frame, src->width x src->height for the raw formats. Split out
 * of next() so that it can be tested without a camera. */
fm_status fmio__v4l2_convert(fmio_source *src, uint32_t pixfmt, int bytesperline,
                             const uint8_t *data, size_t used, long index, char *err,
                             size_t err_size);

#endif /* FMIO_SOURCE_INTERNAL_H */
