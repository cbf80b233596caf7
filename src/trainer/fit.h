/*
 * fit.h - user-specific blendshapes, focal length and setup motion from the
 * setup images' 2D landmarks (paper §2.1, Eq. 1-4). Documented in
 * docs/fitting.md.
 *
 * Eq. 1 is minimized by alternation, as Cao et al. do:
 *   (a) per shot, the rigid pose (Gauss-Newton / Levenberg-Marquardt on
 *       rotation + translation, the rotation as a unit quaternion updated by
 *       an axis-angle increment), with sliding silhouette landmarks;
 *   (b) the identity weights, shared by all shots: linear least squares of the
 *       linearized projections with the Tikhonov prior id_prior * sum
 *       (w / id_sigma)^2 (LAPACK dposv_);
 *   (c) per shot, the expression weights in [0, 1]: bounded least squares
 *       (projected Gauss-Newton solved by coordinate descent) with the
 *       regularizer expr_prior * ||a - a*||^2 when the shot's prior is known,
 *       else expr_ridge * ||a - a_bar||^2 with a_bar the mean of the unknown
 *       shots' expressions (updated after each pass; or 0);
 *   (d) the focal length by golden-section search on the profile energy
 *       (poses re-solved for each candidate focal),
 * repeated until the relative decrease of the energy is below rel_tol or
 * max_iter is reached; then a joint Levenberg-Marquardt polish of all the
 * unknowns at once (per-shot blocks eliminated by the Schur complement), which
 * follows the focal / depth / identity valley the alternation crawls along.
 * Then Eq. 4 per shot with the final blendshapes: joint pose + bounded
 * expressions.
 *
 * Works on plain arrays (no setup-directory or file I/O here).
 */
#ifndef FM_TRAINER_FIT_H
#define FM_TRAINER_FIT_H

#include <stddef.h>
#include <stdio.h>

#include "face/face.h"
#include "fm.h"

/* One setup shot: its landmarks and what expression it was asked to show. */
typedef struct fmt_fit_shot {
    const float *landmarks; /* n_landmarks * 2: (u, v) pixels, fm.h convention */
    int prior_known;        /* 1: the shot's expression is known (a* below); 0: '-' (none) */
    const float *expr_prior; /* n_expr weights a* in [0, 1]; NULL with prior_known = neutral (all 0) */
} fmt_fit_shot;

typedef struct fmt_fit_params {
    int max_iter;       /* outer alternations (default 20) */
    double rel_tol;     /* stop when (E_prev - E) / E_prev < rel_tol (default 1e-4) */
    int joint_iter;     /* then joint LM iterations on all unknowns (default 60; 0 = none) */
    double id_prior;    /* px^2 per unit of ((w_id - w_bar) / id_sigma)^2 (default 4; w_bar 0 for a
                           linear basis, the neutral's weights for a core tensor) */
    double expr_prior;  /* px^2 per unit of (a - a*)^2 for known shots (default 50) */
    double expr_ridge;  /* px^2 per unit of (a - centre)^2 for unknown shots (default 80) */
    int expr_ridge_to_mean; /* 1 (default): the centre is the mean expression of the unknown
                               shots, which stays free (a user-wide offset costs nothing);
                               0: neutral */
    double lm_offset_prior; /* > 0: also fit a 3D offset of the user's neutral at every
                               non-silhouette landmark, px^2 per cm^2 of offset (default 200;
                               0: off; docs/fitting.md) */
    int fit_focal;      /* 1: search the focal (default), 0: keep the initial/known one */
    int focal_scan;     /* fit_focal: start from the best of this many focals spread over
                           0.6 .. 3 x max(W, H) (and the given one), each fitted for
                           scan_iter alternations at a fixed focal (default 5; <= 1: none) */
    int scan_iter;      /* default 6 */
    float focal_min, focal_max; /* search range in px; 0 = 0.4 and 4 x max(W, H) */
    int silhouette;     /* 1: silhouette landmarks slide on the contour (default); 0: fixed */
    float sil_radius;   /* cm: candidates within this distance of the landmark (default 2.5) */
    int threads;        /* threads for the per-shot loops; 0 = one per CPU, at most 8
                           (the result does not depend on it) */
    int verbose;        /* 1: progress on stderr */
} fmt_fit_params;

/* The defaults above. */
void fmt_fit_params_default(fmt_fit_params *p);

typedef struct fmt_fit_result {
    int n_shots, n_landmarks, n_expr, n_id, n_verts;
    float focal;     /* px */
    float *w_id;     /* n_id identity weights (linear basis, or the core tensor's) */
    float *x;        /* n_shots * (n_expr + 7) motion vectors, layout of model.h */
    float *point_res; /* n_shots * n_landmarks: |projection - landmark| in px */
    float *shot_res; /* n_shots: mean of point_res over the shot's landmarks, px */
    float *point_mean; /* n_landmarks: mean of point_res over the shots, px */
    float mean_res;  /* mean of point_res over everything, px */
    /* The surface points used for each shot's landmarks (silhouette landmarks
     * slide, others are the model's): n_shots * n_landmarks. */
    fmf_landmark *shot_lm;
    /* Eq. 3, the user's blendshapes: the whole mesh (n_verts * 3 and n_expr
     * blocks of n_verts * 3 deltas) and at the model's landmark points
     * (n_landmarks * 3 and n_expr blocks of n_landmarks * 3), the latter ready
     * for fmt_model.b0 / fmt_model.deltas. */
    float *B0, *deltas;
    float *lm_b0, *lm_deltas;
    /* n_landmarks * 3: the landmark offsets included in lm_b0 (0 for silhouette
     * landmarks and with lm_offset_prior 0), cm in model coordinates */
    float *lm_offset;
    int iterations;  /* outer alternations done */
    double energy;   /* final Eq. 1 energy: sum of squared residuals + priors, px^2 */
} fmt_fit_result;

void fmt_fit_result_init(fmt_fit_result *r);
void fmt_fit_result_free(fmt_fit_result *r);

/*
 * Fit. Requires face with n_landmarks >= 6, n_shots >= 1, width, height >= 2;
 * shots[i].landmarks of face->n_landmarks points each. focal > 0 is the
 * initial focal (and the answer if p->fit_focal == 0); focal <= 0 starts at
 * max(width, height). p may be NULL (defaults). *out must be initialized
 * (fmt_fit_result_init); it is freed and refilled. A model with a core tensor
 * and no linear identity basis is fitted bilinearly (n_id = core_n_id;
 * docs/fitting.md). Returns FM_OK, FM_E_ARG or FM_E_NOMEM, with a message in
 * err.
 */
fm_status fmt_fit(const fmf_face *face, int n_shots, const fmt_fit_shot *shots, int width,
                  int height, float focal, const fmt_fit_params *p, fmt_fit_result *out, char *err,
                  size_t err_size);

/*
 * Eq. 4 alone for one image: the motion vector x (n_expr + 7) minimizing the
 * landmark error with the given blendshapes at landmark points (b0, deltas as
 * in fmt_model) and focal, starting from x (used as given when its quaternion
 * is non-zero, else from a frontal guess). prior: NULL or a* (weight
 * expr_prior). Returns the mean residual in px (or -1 on bad arguments).
 */
float fmt_fit_motion(const float *b0, const float *deltas, int n_expr, int n_points,
                     const float *landmarks, int width, int height, float focal,
                     const float *prior, double expr_prior, float *x);

/*
 * The text dump of `fmtrain --fit-only` (format in docs/fitting.md). names:
 * n_shots shot names (NULL: "shot<i>"). Returns FM_OK or FM_E_IO with a
 * message naming the file.
 */
fm_status fmt_fit_write_text(const fmt_fit_result *r, const fmf_face *face,
                             const char *const *names, const char *path, char *err,
                             size_t err_size);
/* The same text to an open stream (fmtrain writes it through tools/io's
 * outfile.h). FM_OK, FM_E_ARG, or FM_E_IO on a write error. */
fm_status fmt_fit_write_stream(const fmt_fit_result *r, const fmf_face *face,
                               const char *const *names, FILE *fp);

/*
 * Shots whose labels look wrong: shot_res > factor * median(shot_res) and
 * > min_px. Writes their indices into out (capacity n_shots) and returns the
 * count.
 */
int fmt_fit_outliers(const fmt_fit_result *r, float factor, float min_px, int *out);

#endif /* FM_TRAINER_FIT_H */
