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
