/*
 * reexpress.h - expression augmentation beyond the setup's range
 * (docs/training.md, "Re-expressed copies"). A setup rarely shows the user's
 * widest mouth or strongest smile, and a regressor trained only on what it
 * saw cannot reach further: every bin output is a mean of training
 * residuals. The fit knows each shot's 3D mesh, so a shot can be re-posed
 * with a stronger version of its own expression and the image warped to
 * match: each pixel of the re-expressed mesh takes the colour of the same
 * surface point in the original image; pixels off the mesh follow a smooth
 * extension of that motion; where the mouth opens wider than in the shot,
 * the new gap is filled with the shot's darkest face tone (the inside of a
 * mouth). The warped image and its motion are one more training pair with an
 * exactly known target.
 *
 * The stronger expression of shot i is the mesh nearest to
 * m + g (e_i - m) with coefficients in [0, 1], m the mean expression of the
 * setup and g >= 1 a random gain: what the user showed, further from their
 * average face, in the same direction.
 *
 * Float, heap-allocated, trainer side only. Deterministic: the output depends
 * only on the input and the seed, not on the thread count.
 */
#ifndef FM_TRAINER_REEXPRESS_H
#define FM_TRAINER_REEXPRESS_H

#include <stddef.h>
#include <stdint.h>

#include "fm.h"
#include "relight.h"

/* G (n_expr x n_expr) = D' D for the mesh's expression deltas D (3 n_verts x
 * n_expr): how much two blendshapes move the mesh together. */
void fmt_reexpress_gram(const fmt_relight_mesh *mesh, double *G);

/* The re-expressed motion of shot i: x_out = x_i with its coefficients
 * replaced by e' in [0, 1] closest to t = mean + gain (e_i - mean) in the
 * mesh's metric G (fmt_reexpress_gram; NULL: plain clamping of t); mean over
 * the n_shots shots of x (model.h layout, n_expr coefficients). */
void fmt_reexpress_motion(int n_expr, int n_shots, const float *x, int i, float gain, const double *G,
                          float *x_out);

/*
 * One warped image: src posed with motion x_src (the shot's fit) warped to the
 * same mesh under x_new (the same pose, another expression). dst is src's
 * size with stride src->width. Returns FM_OK, FM_E_ARG or FM_E_NOMEM.
 * *moved_px, when not NULL, receives the largest displacement of a mesh
 * pixel (px).
 */
fm_status fmt_reexpress_image(const fmt_relight_mesh *mesh, const fm_image *src, const float *x_src,
                              const float *x_new, float focal, uint8_t *dst, float *moved_px);

/*
 * n_copies re-expressed copies of every shot: *out_px receives
 * n_copies * n_shots * w * h bytes and *out_x n_copies * n_shots motions
 * (malloc'd, the caller frees both), copy k of shot i at index
 * k * n_shots + i, its gain uniform in [gain_lo, gain_hi] from (seed, index).
 * Returns FM_OK, FM_E_ARG (bad counts, sizes, gains or triangle indices) or
 * FM_E_NOMEM (both outputs NULL on error).
 */
fm_status fmt_reexpress_shots(const fmt_relight_mesh *mesh, int n_shots, const fm_image *images,
                              const float *x, float focal, int n_copies, float gain_lo, float gain_hi,
                              uint64_t seed, int threads, uint8_t **out_px, float **out_x);

#endif /* FM_TRAINER_REEXPRESS_H */
