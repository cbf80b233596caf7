/*
 * model.h - the trained regressor as the trainer holds it in memory, before
 * it is quantized and written as model.bin (docs/model-format.md). This is the
 * contract between the regressor trainer (regress.c, which fills it) and the
 * model writer (model_write.c, which serializes it for the runtime).
 *
 * Motion vector layout everywhere: dim = n_expr + 7 floats,
 *   x[0 .. n_expr-1]          expression coefficients in [0, 1]
 *   x[n_expr .. n_expr+3]     rotation quaternion w, x, y, z
 *   x[n_expr+4 .. n_expr+6]   translation x, y, z (cm, camera coordinates)
 * Conventions of fm.h (OpenGL camera, principal point at the image centre).
 */
#ifndef FM_TRAINER_MODEL_H
#define FM_TRAINER_MODEL_H

#include <stddef.h>
#include <stdint.h>

#include "fm.h"

#define FMT_NAME_MAX 32
#define FMT_MAX_FERN_DEPTH 8

static inline int fmt_dim(int n_expr) { return n_expr + 7; }

/* One fern: F pixel-pair features over the stage's appearance vector V (P
 * histogram-normalized 8-bit samples). Bit f of the bin index is
 * (V[pair_a[f]] - V[pair_b[f]] > thresh[f]); bit 0 is feature 0. */
typedef struct fmt_fern {
    uint16_t pair_a[FMT_MAX_FERN_DEPTH];
    uint16_t pair_b[FMT_MAX_FERN_DEPTH];
    int16_t thresh[FMT_MAX_FERN_DEPTH]; /* integer: features are integer differences */
    float *bins;                         /* (1 << depth) * dim motion deltas (Eq. 7) */
    float *coef;  /* in a stage with a basis: (1 << depth) * rank coefficients, bins their
                     expansion (fmt_model_factor_bins); else NULL */
} fmt_fern;

/* One first-level stage: P index-offset sample points (Eq. 5-6) and K ferns. */
typedef struct fmt_stage {
    int32_t n_points;
    int32_t *point_landmark; /* n_points landmark indices k_p */
    float *point_offset;     /* n_points * 3: d_p, cm, at the rest pose */
    int32_t n_ferns;
    fmt_fern *ferns;
    /* Optional basis of the bin outputs (docs/model-format.md, flag bit 4):
     * rank 0: none (bins are written as they are); rank r: basis holds r
     * components of dim values each (component-major), every fern's coef
     * its bins' coordinates, and the stage's update is the expansion of the
     * K ferns' coefficient sum (clamped once, at the end of the stage). */
    int32_t rank;
    float *basis;
} fmt_stage;

/* A user-specific face verifier: boosted ferns over vpoints index-offset
 * samples (the same Eq. 5-6 points as a stage, histogram-normalized when the
 * model is), each fern of depth features V[a] - V[b] > thresh; its bin
 * scores sum to the verifier score, and a result whose score is below
 * threshold is no face. Scores in units of `unit` (real AdaBoost half
 * log-odds per step); the runtime sums them as integers. */
typedef struct fmt_verifier {
    int32_t n_points;
    int32_t *point_landmark; /* n_points landmark indices */
    float *point_offset;     /* n_points * 3, cm at the rest pose */
    int32_t depth;           /* features per fern, 1..FMT_MAX_FERN_DEPTH */
    int32_t n_ferns;         /* 0: no verifier */
    uint16_t *pair;          /* n_ferns * depth * 2: a, b (< n_points) */
    int16_t *thresh;         /* n_ferns * depth */
    int16_t *score;          /* n_ferns << depth bin scores, in steps of unit */
    float unit;              /* the value of one score step (> 0) */
    int32_t threshold;       /* accept when the sum of the selected bin scores >= threshold */
} fmt_verifier;

typedef struct fmt_model {
    int32_t n_expr;
    char (*expr_names)[FMT_NAME_MAX];
    int32_t n_landmarks;

    /* Camera: focal in pixels for training images of image_w x image_h. At run
     * time a frame of another size scales the focal by its width ratio. */
    float focal;
    int32_t image_w, image_h;

    /* The user's blendshapes at the landmark points (Eq. 5, 8):
     * b0: n_landmarks * 3; deltas: n_expr blocks of n_landmarks * 3. */
    float *b0;
    float *deltas;

    /* The fitted setup motion vectors x_i^s (n_setup * dim), for the most
     * similar setup shape in Algorithm 2. */
    int32_t n_setup;
    float *setup_x;

    /* The augmented initial guesses x_ij^c of §2.2 as the runtime needs them:
     * expression from setup shot aug_expr_src, rotation from setup shot
     * aug_rot_src, and translation aug_trans (n_aug * 3). */
    int32_t n_aug;
    uint16_t *aug_expr_src;
    uint16_t *aug_rot_src;
    float *aug_trans;

    /* The regressor. */
    int32_t fern_depth; /* F */
    int32_t n_stages;   /* T */
    fmt_stage *stages;
    int32_t hist_norm;  /* appearance mode, FM_APPEARANCE_* of runtime/sample.h */
    int32_t ibug68;     /* 1: the 68 landmarks are iBUG's (header flag bit 2; needs n_landmarks 68) */

    /* Optional silhouette (contour) landmarks (docs/model-format.md, flag
     * bit 0): for each of n_contour landmarks contour_landmark[c] (strictly
     * increasing, < n_landmarks), n_cand candidate surface points along the
     * horizontal line of the face through it, as the user's blendshapes at
     * those points: cand_b0 (n_contour * n_cand * 3, candidate-major within a
     * landmark) and cand_deltas (n_expr blocks of n_contour * n_cand * 3). The
     * runtime reports, per contour landmark, the candidate on the silhouette
     * for the current pose. n_contour == 0: none (the fixed points only).
     * contour_rule FM_CONTOUR_OUTERMOST: the candidate projected outermost;
     * FM_CONTOUR_YAW_MAP: the fractional candidate index
     * contour_map[2c] + contour_map[2c + 1] * yaw (radians, the azimuth of the
     * camera seen from the head, docs/runtime.md), clamped, the two nearest
     * candidates interpolated. contour_map: n_contour * 2 (0 for OUTERMOST). */
    int32_t n_contour;
    int32_t n_cand;
    int32_t contour_rule;
    int32_t *contour_landmark;
    float *contour_map;
    float *cand_b0;
    float *cand_deltas;

    /* Optional face verifier (docs/model-format.md, flag bit 1; verify.h):
     * n_ferns == 0: none. */
    fmt_verifier verify;

    /* Optional 2D landmark refinement (docs/model-format.md, flag bit 3;
     * refine2d.h): n_refine2d stages whose points are anchored on 2D
     * landmarks (offsets in the head frame, cm) and whose ferns, of
     * refine2d_depth features, output 2 * n_landmarks frame displacements
     * (cm; runtime/refine2d.h). n_refine2d == 0: none. */
    int32_t n_refine2d;
    int32_t refine2d_depth;
    fmt_stage *refine2d;

    /* Training statistics kept for reporting (not needed by the runtime). */
    float translation_sigma;
} fmt_model;

/* All zero. */
void fmt_model_init(fmt_model *m);
/* Free n stages (their points, ferns and bins) and the array. NULL is fine. */
void fmt_stages_free(fmt_stage *stages, int n);
/* Free every array and reset. Safe on a zeroed model. */
void fmt_model_free(fmt_model *m);

/* The bins of every stage in a per-stage basis of the landmark metric
 * (src/trainer/basis.c, docs/training.md "Bin basis"): rank > 0 keeps that
 * many components, rank 0 the fewest that keep the fraction energy (0 <
 * energy <= 1) of each stage's bin outputs (landmark metric); a stage that
 * would keep dim or more stays as it is (rank 0). Each factored fern's bins
 * are replaced by their expansion. kept (n_stages, may be NULL) gets each
 * stage's kept energy fraction. FM_E_ARG (also on a model factored
 * already), FM_E_NOMEM or FM_OK. */
fm_status fmt_model_factor_bins(fmt_model *m, int rank, double energy, double *kept);
/* The same for the 2D refinement's stages (their moves in landmark pixels,
 * the Euclidean metric), rank capped at FM_MODEL_MAX_REFINE2D_RANK; kept
 * (may be NULL) gets n_refine2d kept-energy shares. A stage whose basis
 * would not save bytes (a few ferns: the basis rows outweigh the bins) stays
 * plain. FM_E_ARG when a stage is factored already or an energy rule needs
 * more than the cap. */
fm_status fmt_model_factor_refine2d(fmt_model *m, int rank, double energy, double *kept);

/* A model.bin (data, size bytes) back into m (fmt_model_init'ed here; free
 * it with fmt_model_free), checked by the runtime's parser: its status on a
 * bad file, FM_E_NOMEM, or FM_OK. Bins are the runtime's values (q scale
 * 2^-shift); a stage with a basis comes back with it, its coefficients and
 * their expansion. */
fm_status fmt_model_load(const void *data, size_t size, fmt_model *m);

/* Write model.bin (quantizing the bins); FM_OK or an error with a one-line
 * message naming the file in err. */
fm_status fmt_model_write(const fmt_model *m, const char *path, char *err, size_t err_size);
/* Serialize into a malloc'd buffer (*out, *out_size); the caller frees it.
 * Bins are quantized to 8 bits (per-dimension scale and per-fern shift). */
fm_status fmt_model_serialize(const fmt_model *m, uint8_t **out, size_t *out_size);
/* The same with bin_bits 8 or 16 (int16 with per-dimension scales). */
fm_status fmt_model_serialize_ex(const fmt_model *m, int bin_bits, uint8_t **out, size_t *out_size);

#endif /* FM_TRAINER_MODEL_H */
