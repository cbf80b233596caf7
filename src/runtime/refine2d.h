/*
 * refine2d.h - the geometry of the 2D landmark refinement (model.bin's
 * optional refine2d section, docs/model-format.md; docs/runtime.md, "2D
 * landmark refinement"), shared bit for bit by the runtime (track.c) and the
 * trainer (src/trainer/refine2d.c), which calls these very functions.
 *
 * The 3D regression ends at a motion whose projected landmarks can only be
 * shapes of the user's blendshapes; a real face departs from them (the
 * model's floor). The refinement moves each 2D landmark by a boosted-fern
 * regression on pixels sampled around the landmarks themselves. Its
 * coordinates follow the face: offsets and outputs are in a frame of the
 * motion's scale (pixels per cm at the head's depth, s = focal / -T_z) and
 * image-plane roll (the projected head x axis e1, and e2 = e1 turned by +90
 * degrees in image coordinates), so one regression serves every head size
 * and in-plane rotation.
 *
 * Internal to libfm. Float per-frame geometry, like geometry.h; the pixels
 * are read with the integer sampler (sample.h).
 */
#ifndef FM_REFINE2D_H
#define FM_REFINE2D_H

#include <stdint.h>

typedef struct fm__refine2d_frame {
    float s;        /* pixels per cm at the head's depth */
    float e1x, e1y; /* unit image direction of the head's x axis */
    float R[9];     /* the head rotation (row-major, model -> camera) */
} fm__refine2d_frame;

/* The frame of a motion with unit quaternion rot (w, x, y, z) and translation
 * trans (cm, camera coordinates) seen by a camera of focal px. Returns 1, or
 * 0 (frame untouched) when the head is not in front of the camera (T_z >=
 * -1 cm), the scale is not finite, or the head's x axis points along the
 * view (no image direction): then there is nothing to refine. */
int fm__refine2d_frame_init(fm__refine2d_frame *fr, const float rot[4], const float trans[3],
                            float focal);

/* The fixed-point sample coordinates (sample.h) of n points: point i is the
 * 2D landmark lm[2 k], lm[2 k + 1] (k = point_lm[i]) moved by the image
 * projection of the head-frame offset off[3 i .. 3 i + 2] (cm): in pixels
 * (s (R o)_x, -s (R o)_y), in that order of operations. xy: 2 n values. */
void fm__refine2d_points(const fm__refine2d_frame *fr, const float *lm, const uint16_t *point_lm,
                         const float *off, int n, int32_t *xy);

/* Moves landmark k of lm (n landmarks, 2 n floats) by the frame vector
 * (du, dv) = (d[2 k], d[2 k + 1]) (cm): lm += s (du e1 + dv e2). */
void fm__refine2d_move(const fm__refine2d_frame *fr, const float *d, int n, float *lm);

/* The inverse, for training targets: the frame vector d (2 n) of the pixel
 * displacements r (2 n): d = (r . e1, r . e2) / s. NaN stays NaN. */
void fm__refine2d_to_frame(const fm__refine2d_frame *fr, const float *r, int n, float *d);

#endif /* FM_REFINE2D_H */
