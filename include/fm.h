/*
 * fm.h - libfm, real-time facial motion tracking (Weng, Cao, Hou & Zhou 2013).
 *
 * The one public header of the runtime library libfm.a. The runtime is C99 and
 * depends on libc and libm only. It never allocates: every object lives in
 * memory the caller provides (ask for the size, then init in place), and
 * fm_track() does no I/O.
 *
 * Conventions used by every function below:
 *  - Image coordinates are pixels, x to the right and y down, with (0, 0) at
 *    the centre of the top-left pixel. The principal point is the image centre
 *    ((width - 1) / 2, (height - 1) / 2) (paper Eq. 2).
 *  - Camera coordinates follow OpenGL: +X right, +Y up, the camera looks down
 *    -Z. A point (X, Y, Z) with Z < 0 projects to
 *        u = cx + f * X / -Z,   v = cy - f * Y / -Z.
 *  - Face-model coordinates: +Y up, +Z out of the face (the way it looks), +X
 *    the subject's left; centimetres. The identity rotation therefore shows
 *    the face frontally to the camera, and a face 60 cm away has T = (0,0,-60).
 *  - Quaternions are (w, x, y, z), unit norm, active rotation model->camera:
 *        p_camera = R(q) * p_model + T.
 *  - Functions return fm_status; FM_OK is 0 and every error is positive.
 */
#ifndef FM_H
#define FM_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define FM_VERSION_MAJOR 0
#define FM_VERSION_MINOR 1
#define FM_VERSION_PATCH 0
#define FM_VERSION_NUMBER \
    (FM_VERSION_MAJOR * 10000 + FM_VERSION_MINOR * 100 + FM_VERSION_PATCH)

/* Limits of the runtime. A model needing more is rejected at load. */
#define FM_MAX_EXPR 64       /* expression coefficients in a motion vector */
#define FM_MAX_LANDMARKS 128 /* 2D landmarks in a model */

/* The version string of the linked library, e.g. "0.1.0". */
const char *fm_version(void);
/* FM_VERSION_NUMBER of the linked library; compare with the header's. */
unsigned fm_version_number(void);

/*
 * Error codes. The numeric values are stable across versions: they may be
 * stored, logged and compared. New codes only ever get new numbers.
 * X(name, value, message)
 */
#define FM_STATUS_LIST(X)                                                     \
    X(FM_OK, 0, "success")                                                    \
    X(FM_E_ARG, 1, "invalid argument")                                        \
    X(FM_E_SMALL_BUFFER, 2, "caller-provided buffer is too small")            \
    X(FM_E_VERSION, 3, "header and library versions differ")                  \
    X(FM_E_UNSUPPORTED, 4, "unsupported feature or format")                   \
    X(FM_E_MODEL_MAGIC, 10, "not a libfm model (bad magic)")                  \
    X(FM_E_MODEL_VERSION, 11, "unsupported model format version")             \
    X(FM_E_MODEL_TRUNCATED, 12, "model data is truncated")                    \
    X(FM_E_MODEL_CHECKSUM, 13, "model checksum mismatch (corrupt data)")      \
    X(FM_E_MODEL_CORRUPT, 14, "model field out of range (corrupt data)")      \
    X(FM_E_MODEL_LIMIT, 15, "model exceeds a runtime limit")                  \
    X(FM_E_IMAGE, 20, "invalid image (size, stride or pixel step)")           \
    X(FM_E_NOT_STARTED, 21, "tracker has no face yet: start it first")        \
    X(FM_E_LOST, 22, "face lost")                                             \
    X(FM_E_IO, 30, "input/output error")                                      \
    X(FM_E_PARSE, 31, "malformed input file")                                 \
    X(FM_E_NOMEM, 32, "out of memory")                                        \
    X(FM_E_NUMERIC, 33, "numerical failure (no convergence or singular)")

typedef enum {
#define FM_STATUS_ENUM_(name, value, msg) name = value,
    FM_STATUS_LIST(FM_STATUS_ENUM_)
#undef FM_STATUS_ENUM_
    FM_STATUS_END_
} fm_status;

/* A static English message for a status code; "unknown error" otherwise. */
const char *fm_strerror(int status);
/* The enumerator's name, e.g. "FM_E_MODEL_MAGIC"; "FM_E_UNKNOWN" otherwise. */
const char *fm_status_name(int status);

/*
 * An 8-bit luma plane, borrowed from the caller (never copied or freed).
 * Pixel (x, y) is data[y * stride + x * pixel_step].
 *  - I420 / NV12 / gray: the Y plane, pixel_step 1.
 *  - YUYV (YUY2): the packed buffer itself, pixel_step 2 (Y is byte 0 of 2);
 *    UYVY: data + 1, pixel_step 2.
 * Requires width, height >= 1, pixel_step >= 1 and
 * stride >= (width - 1) * pixel_step + 1.
 */
typedef struct fm_image {
    const uint8_t *data;
    int width;
    int height;
    ptrdiff_t stride;   /* bytes from one row to the next */
    int pixel_step;     /* bytes from one pixel to the next */
} fm_image;

/*
 * The motion vector x = (a, R, T) of the paper (§2.1): n_expr expression
 * coefficients in [0, 1] named as in the model, the head rotation as a unit
 * quaternion and the translation in centimetres (camera coordinates).
 */
typedef struct fm_motion {
    int n_expr;
    float expr[FM_MAX_EXPR];
    float rot[4];   /* w, x, y, z */
    float trans[3]; /* x, y, z; z < 0 in front of the camera */
} fm_motion;

/* Check an image description; FM_OK or FM_E_IMAGE. */
fm_status fm_image_check(const fm_image *image);

#ifdef __cplusplus
}
#endif

#endif /* FM_H */
