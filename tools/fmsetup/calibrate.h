/*
 * calibrate.h - the detector-to-face-model calibration of fmsetup (issue 14).
 *
 * The 68-point predictor places its points where its training annotators
 * put them, which is not where the face model defines its landmarks: on the
 * procedural head the predictor's points sit 1-7 px from the model's own
 * landmark points, mostly the same way in every shot. The fit's per-user
 * landmark offsets absorb such a constant difference, so a model trained on
 * raw predictor labels tracks the predictor's point definitions, not the
 * model's. The calibration is that difference, learned on renders of the
 * face model itself (random identities, poses, expressions, lightings,
 * and half the views near the setup protocol's shots, which are what the
 * labels are placed on: never the user's images) and removed from the
 * labels.
 *
 * It is expressed in a face-normalized frame, so that it carries over to
 * any face size, position and in-plane rotation: every predicted shape D
 * (the predictor's points mapped to the model's layout, n points) is
 * aligned by a similarity A (rotation and scale about its centroid c) to a
 * reference shape M (centred, unit RMS radius), d = A (D - c); the offset
 * to the truth in that frame, e = A (T - D), is modelled as linear in the
 * first P principal components z of the normalized shapes,
 *     e = coef_0 + sum_j z_j coef_j + sum_{i<=j<Q} z_i z_j coef_ij,
 *     z_j = comp_j . (d - M),
 * so that it may change with the head's yaw, pitch and mouth opening, which
 * the shape itself shows (the products: a jaw point's offset is not linear
 * in the yaw). P (0 = a constant offset) and then Q <= P are chosen on
 * renders held out of the fit. Applied: T = D + A^-1 e.
 *
 * The text file (fmc_write, fmc_read):
 *     fmsetup-calibration 1
 *     landmarks N
 *     components P
 *     quadratic Q
 *     refine MIRROR BOXES      (fmd_set_refine's: the points must be made alike)
 *     # comments, anywhere
 *     K MX MY  C1X C1Y .. CPX CPY  O0X O0Y .. OFX OFY     (N lines, K = 0..N-1)
 * (M, comp_1..P and the F = 1 + P + Q (Q + 1) / 2 coefficients at landmark
 * K, in the normalized frame; the products in the order (0,0), (0,1) ..
 * (0,Q-1), (1,1) ..).
 */
#ifndef FMSETUP_CALIBRATE_H
#define FMSETUP_CALIBRATE_H

#include <stddef.h>

#include "detect/detect.h"
#include "face/face.h"
#include "fm.h"
#include "render/render.h"

#define FMC_MAX_COMPONENTS 32
#define FMC_MAX_QUAD 6 /* products of the first components */
#define FMC_MAX_FEATURES (1 + FMC_MAX_COMPONENTS + FMC_MAX_QUAD * (FMC_MAX_QUAD + 1) / 2)
#define FMC_MAX_LIGHTINGS 8

typedef struct fmc_calibration {
    int n;      /* landmarks */
    int n_comp; /* P, 0..FMC_MAX_COMPONENTS */
    int n_quad; /* Q <= P: the products z_i z_j (i <= j < Q) are features too */
    double *mean; /* 2n: M */
    double *comp; /* P x 2n: orthonormal principal directions */
    double *coef; /* F x 2n, F = 1 + P + Q (Q + 1) / 2: coef_0, the components', the products' */
    int mirror, boxes; /* the predictor's averaging it was learned with (fmd_set_refine) */
    double held_px;    /* fmc_learn: the held-out mean point error (not in the file) */
} fmc_calibration;

void fmc_init(fmc_calibration *c);
void fmc_free(fmc_calibration *c);

/* Learn the calibration from m samples: det and truth are m x 2n floats
 * (sample i's point k at [2 (i n + k)]), m >= 8. max_comp bounds P; the
 * fewest components whose mean error on every fourth sample (held out, the
 * model fit on the others) is within 1 % of the lowest is kept and refitted
 * on all samples. ensures: FM_OK and
 * *out filled (free with fmc_free); *held_px (if not NULL) the held-out
 * mean point error in pixels for P = 0..max_comp (max_comp + 1 values) and
 * *raw_px the mean error of the uncorrected points; or FM_E_ARG /
 * FM_E_NOMEM with a message. */
fm_status fmc_learn(const float *det, const float *truth, int m, int n, int max_comp,
                    fmc_calibration *out, double *held_px, double *raw_px, char *err,
                    size_t err_size);

/* The calibrated landmarks of one predicted shape det (2n floats) into out
 * (2n floats, may be det). ensures: FM_OK, or FM_E_ARG for NULL arguments
 * or a degenerate shape (all points at one place, non-finite): out is then
 * a copy of det. */
fm_status fmc_apply(const fmc_calibration *c, const float *det, float *out);

/* The text file above. fmc_read: expect_n landmarks (the face model's);
 * FM_OK, or FM_E_IO (cannot open), FM_E_PARSE (not a calibration file, a
 * bad or missing line, a non-finite number, another landmark count) with a
 * message naming FILE:LINE; *c is then empty. fmc_write writes a temporary
 * renamed over path when complete (tools/io/outfile.h): FM_OK, or
 * fmio_out_open's and fmio_out_commit's errors (FM_E_ARG: a directory or a
 * device; FM_E_IO: no such folder, a write error) with "PATH: problem", an
 * old file kept. */
fm_status fmc_read(const char *path, int expect_n, fmc_calibration *c, char *err,
                   size_t err_size);
fm_status fmc_write(const char *path, const fmc_calibration *c, const char *comment, char *err,
                    size_t err_size);

/* --- the renders the calibration is learned on ---------------------------- */

typedef struct fmc_render_opts {
    int width, height; /* image size (the user's setup images') */
    float focal;       /* pixels; <= 0: 0.95 * width, as fmsynth */
    float distance;    /* cm from the camera, as fmsynth setup's --distance */
    int n_renders;
    unsigned long long seed;
    int n_lightings; /* 1..FMC_MAX_LIGHTINGS: each view under one of them, at random */
    float protocol_share; /* 0..1: this share of the views imitate the setup protocol's
                             shots (protocol.h) instead of random poses and expressions */
    fmr_lighting lightings[FMC_MAX_LIGHTINGS];
} fmc_render_opts;

/* The map from the predictor's iBUG points to the model's landmarks. */
typedef struct fmc_map {
    int n;                                         /* model landmarks */
    int a[FM_MAX_LANDMARKS], b[FM_MAX_LANDMARKS]; /* iBUG a, or the midpoint of a and b (b >= 0) */
} fmc_map;

/* The model landmarks of the predictor's points through map. */
void fmc_map_apply(const fmc_map *m, const float *ibug, float *out);

/* Render o->n_renders views of face (identity weights N(0, id_sigma)
 * clamped at 2.5 sigma, yaw +-35, pitch +-20, roll +-15 degrees, none, one,
 * two or three random expressions at 0.3-1; or, for a share
 * o->protocol_share of them, one of the setup protocol's shots at 0.6-1 of
 * its expression and within 6 degrees of its head angles; one of o's
 * lightings, a plain, textured or cluttered background), find the face
 * with det and keep the views where it is found near the truth (the mean
 * point error under a third of the face's size). det_out and truth_out:
 * room for n_renders x 2 map->n floats; the truth of silhouette landmarks is
 * on the face's outline (fmr_project_contour, as fmsynth --contour-truth).
 * ensures: FM_OK and *n_kept, or an error with a message. Progress on
 * stderr unless quiet. */
fm_status fmc_render_samples(const fmf_face *face, const fmc_map *map, fmd_detector *det,
                             const fmc_render_opts *o, int quiet, float *det_out,
                             float *truth_out, int *n_kept, char *err, size_t err_size);

#endif /* FMSETUP_CALIBRATE_H */
