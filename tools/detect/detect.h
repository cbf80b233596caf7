/*
 * detect.h - generic face detection and 68 iBUG landmarks for the offline
 * tools (fmsetup label, fmtrack's automatic start), behind a plain C
 * interface. The implementation is dlib's (detect_dlib.cpp: the HOG face
 * detector and a shape predictor in dlib's format, by default Debian's
 * libdlib-data /usr/share/dlib/shape_predictor_68_face_landmarks.dat, whose
 * iBUG 300-W training data allows no commercial use). It is built only when
 * `pkg-config dlib-1` finds dlib; otherwise detect_none.c answers every call
 * with FM_E_UNSUPPORTED and a message saying so, so that the tools build and
 * run (with hand labels, --init-pts, --init-box) without it.
 *
 * Never part of the runtime (libfm stays C99, libc and libm).
 */
#ifndef FMD_DETECT_H
#define FMD_DETECT_H

#include <stddef.h>

#include "fm.h"

#ifdef __cplusplus
extern "C" {
#endif

#define FMD_N_POINTS 68 /* the iBUG 68-point layout the predictor places */

/* fmd_find's upsample_below of the tools: frames up to this size (longest
 * side) are searched at twice their size too; a 320x240 frame's face is
 * about dlib's 80 px window. */
#define FMD_UPSAMPLE_BELOW 800

/* Debian's 68-point predictor (libdlib-data). */
#define FMD_DEFAULT_PREDICTOR "/usr/share/dlib/shape_predictor_68_face_landmarks.dat"

typedef struct fmd_detector fmd_detector;

/* One face: the detector's box and the predictor's points in it. */
typedef struct fmd_face {
    float box[4];                 /* x, y (top-left), w, h in pixels */
    float score;                  /* the detector's score (higher: surer) */
    float pts[2 * FMD_N_POINTS];  /* iBUG order, fm.h pixel convention */
} fmd_face;

/* 1 when this build has a detector (dlib), 0 when every call below fails. */
int fmd_available(void);

/* Load the detector and the shape predictor (predictor: a dlib .dat file of
 * 68 points; NULL: FMD_DEFAULT_PREDICTOR). ensures: FM_OK and *out (free with
 * fmd_close), or *out NULL and an error: FM_E_UNSUPPORTED (built without
 * dlib), FM_E_IO (the file is missing or not a predictor), FM_E_PARSE (a
 * predictor of another point count), FM_E_NOMEM; the message names the file. */
fm_status fmd_open(const char *predictor, fmd_detector **out, char *err, size_t err_size);
void fmd_close(fmd_detector *d);

/* How many predictions fmd_find averages into its points (every one on
 * the same detected face), for less label noise: boxes 1..FMD_MAX_BOXES
 * predictions from the detector's box and from boxes around it (scaled by
 * 0.95 and 1.05, shifted by 4 % of its size left, right, up, down, scaled by
 * 0.9 and 1.1, in this order), each also on the mirrored image when mirror
 * is 1 (its points unflipped and renumbered by iBUG's left-right map).
 * Default: mirror 0, boxes 1 (the predictor's own points). ensures: FM_OK,
 * or FM_E_ARG (NULL, or out of range) / FM_E_UNSUPPORTED (no dlib). */
#define FMD_MAX_BOXES 9
fm_status fmd_set_refine(fmd_detector *d, int mirror, int boxes);

/* The most confident face in a gray image (any fm_image: stride and
 * pixel_step as in fm.h), down to a score of -0.5 (dlib's usual threshold
 * is 0; strongly turned heads score between). The detector first runs on
 * the image as it is; when it finds no face of score >= 0 there and
 * max(width, height) <= upsample_below, once more on the image upsampled 2x
 * (dlib's HOG window is 80 px: small frames need it; 0 never upsamples),
 * and the better of the two is kept. ensures: FM_OK with *found 1 and *face filled, or
 * *found 0 (no face); FM_E_ARG / FM_E_IMAGE for bad arguments, FM_E_NOMEM. */
fm_status fmd_find(fmd_detector *d, const fm_image *image, int upsample_below, fmd_face *face,
                   int *found, char *err, size_t err_size);

#ifdef __cplusplus
}
#endif

#endif /* FMD_DETECT_H */
