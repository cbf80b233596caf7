/*
 * refine2d.h - the 2D landmark refinement of fmtrain (docs/training.md, "2D
 * landmark refinement"): boosted ferns that move each projected landmark of
 * the 3D tracker's result toward where the setup's labels put it, from
 * pixels sampled around the landmarks (runtime/refine2d.h has the frame).
 *
 * The user's blendshapes cannot shape every face exactly: on a real face the
 * fit of the setup's own labels leaves a residual of a pixel or more (the
 * jaw line most), and the 3D regression can do no better than that floor.
 * The refinement is trained on what the tracker actually reports: the model
 * being built (already serialized, loaded by the runtime) tracks every setup
 * shot from perturbed starts, and the regression learns the step from those
 * results to the shot's labels. The motion is not changed, only the reported
 * 2D landmarks. Stored in model.bin as an optional section (flag bit 3).
 */
#ifndef FM_TRAINER_REFINE2D_H
#define FM_TRAINER_REFINE2D_H

#include <stddef.h>
#include <stdint.h>

#include "fm.h"
#include "model.h"

/* The most stages (model.bin's limit, FM_MODEL_MAX_REFINE2D). */
#define FMT_REFINE2D_MAX_STAGES 8

typedef struct fmt_refine2d_params {
    int n_stages;        /* stages, each re-sampling at the moved landmarks (default 3) */
    int n_points;        /* sample points per stage (default 200) */
    int n_ferns;         /* ferns per stage (default 100) */
    int depth;           /* features per fern (default 4) */
    float beta;          /* shrinkage of Eq. 7, in samples (default 20) */
    float learning_rate; /* every bin output times this (default 0.5) */
    float radius;        /* point offsets uniform in a ball of radius * face size (default 0.04) */
    int per_shot;        /* training samples per setup shot (default 80) */
    float noise_px;      /* half the samples: the tracked motion moved by Gaussian noise of
                            this many pixels (translation; default 1.5) */
    float noise_expr;    /* ... and its coefficients by this (default 0.05) */
    float pixel_noise;   /* Gaussian noise (gray levels) on the training samples after
                            normalization, against memorizing the shots (default 0) */
    float crop_share;    /* share of the samples on a shot cut by a frame border through
                            the face (fmt_train_params crop_share; default 0) */
    int threads;         /* trackers run in parallel for the samples (default 2) */
    uint64_t seed;       /* default 1 */
    int verbose;         /* 1: progress and figures on stderr */
} fmt_refine2d_params;

void fmt_refine2d_params_default(fmt_refine2d_params *p);

typedef struct fmt_refine2d_input {
    int n_shots;            /* = the model's n_setup */
    const fm_image *images; /* the setup shots */
    const float *labels;    /* n_shots * 2 n_landmarks: each shot's landmarks, px (NaN: missing) */
    int n_relit;            /* optional copies of the shots under other light (0: none) */
    const fm_image *relit;  /* n_relit * n_shots: copy k of shot i at k * n_shots + i */
    const uint8_t *model;   /* the model so far, serialized (fmt_model_serialize_ex) */
    size_t model_size;
} fmt_refine2d_input;

typedef struct fmt_refine2d_report {
    int n_samples;       /* training samples (shots tracked from perturbed starts) */
    float err_start_px;  /* their mean landmark error against the labels as tracked */
    float err_px[FMT_REFINE2D_MAX_STAGES]; /* after each stage (training samples) */
    double seconds;
} fmt_refine2d_report;

/*
 * Trains m->refine2d for the model m (which fmt_train and the optional
 * sections filled, and whose serialization is in->model). p NULL: defaults;
 * rep may be NULL. Any earlier refinement of m is replaced. Deterministic for
 * a seed and thread count independent. FM_OK, FM_E_ARG or FM_E_NOMEM (message
 * in err; m->refine2d then left empty).
 */
fm_status fmt_refine2d_train(const fmt_refine2d_input *in, const fmt_refine2d_params *p,
                             fmt_model *m, fmt_refine2d_report *rep, char *err, size_t err_size);

#endif /* FM_TRAINER_REFINE2D_H */
