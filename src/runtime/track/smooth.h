/*
 * smooth.h - the tracker's temporal filter (fm_tracker_config.smooth): an
 * adaptive low-pass on the motion vector, after the One-Euro filter of
 * Casiez, Roussel & Vogel (CHI 2012), with every speed measured in pixels of
 * landmark motion per frame so that one strength fits every parameter,
 * model and face distance (docs/runtime.md, "Temporal filter").
 *
 * Internal to libfm. Plain scalar float on about 60 numbers per frame: the
 * same floats whatever kernels the tracker uses.
 */
#ifndef FM_SMOOTH_H
#define FM_SMOOTH_H

#include "fm.h"

#define FM__SMOOTH_DIM (FM_MAX_EXPR + 8)

/* The speed, in px/frame, at which the time constant has halved; it bounds
 * the lag at any speed to strength * V0 pixels. Chosen on the
 * cross-validated Talking Face benchmark (docs/runtime.md). */
#ifndef FM__SMOOTH_V0
#define FM__SMOOTH_V0 0.1f
#endif
/* The weight of a new step in the averaged speed (the One-Euro filter's
 * derivative low-pass): the noise of single steps must not open the filter,
 * and a real motion must open it within a frame or two. */
#ifndef FM__SMOOTH_DW
#define FM__SMOOTH_DW 0.7f
#endif

typedef struct fm__smooth {
    /* model constants, from fm__smooth_init */
    float expr_cm[FM_MAX_EXPR]; /* RMS image-plane (x, y) landmark motion per unit coefficient, cm */
    float rot_cm;               /* RMS landmark distance to the model origin, cm (per radian) */
    float size_cm;              /* RMS (x, y) landmark distance to their centroid, cm */
    /* state */
    int have;                   /* 0: empty, the next frame passes unfiltered and starts it */
    float x[FM__SMOOTH_DIM];    /* the filtered motion, tracker layout (a, q, T) */
    float v[FM__SMOOTH_DIM];    /* filtered speeds, px/frame: n_expr coefficients, the
                                   rotation vector (3), the translation (3) */
    /* the 2D refinement's landmark moves (frame units, refine2d.h), filtered
     * the same way: their own state, restarted with the motion's */
    int have2d;
    float x2d[2 * FM_MAX_LANDMARKS];
    float v2d[2 * FM_MAX_LANDMARKS];
} fm__smooth;

/* Precomputes the pixel scales from the model's neutral landmarks b0
 * (n_landmarks * 3) and deltas (n_expr blocks of n_landmarks * 3); empty state. */
void fm__smooth_init(fm__smooth *s, const float *b0, const float *deltas, int n_expr, int n_landmarks);

/* Empties the state: the next frame is the first of a new stream. */
void fm__smooth_reset(fm__smooth *s);

/* Filters the motion raw (n_expr coefficients in [0, 1], a unit quaternion
 * with w >= 0, a translation with z < 0) of one frame into out (the same
 * layout; may not alias raw). strength is the time constant at rest in
 * frames (> 0); focal the camera's focal length at the frame size, pixels.
 * The coefficients stay in [0, 1] and the quaternion unit with w >= 0.
 * Returns the mean weight given to raw over the filtered parameters (1: out
 * is raw, as on the first frame after a reset). */
float fm__smooth_apply(fm__smooth *s, float strength, float focal, int n_expr, const float *raw,
                       float *out);

/* Filters the 2D refinement's moves raw (n values, frame units; px: pixels
 * per unit, the frame's scale s) of one frame into out (may alias raw), each
 * value as a coefficient is: an adaptive low-pass with time constant
 * strength at rest. The first frame after a reset passes unfiltered. */
void fm__smooth_moves(fm__smooth *s, float strength, float px, int n, const float *raw, float *out);

#endif /* FM_SMOOTH_H */
