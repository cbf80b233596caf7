/*
 * verify.h - the user-specific face verifier of fmtrain (docs/training.md,
 * "Face verifier"): boosted ferns that tell the user's face at a motion from
 * what a tracker can lock onto instead (the face shifted or mis-scaled,
 * background, noise and gradients). Trained from the setup shots after the
 * regressor, stored in model.bin as an optional section (flag bit 1) and run
 * by the tracker on every result (docs/runtime.md).
 */
#ifndef FM_TRAINER_VERIFY_H
#define FM_TRAINER_VERIFY_H

#include <stddef.h>
#include <stdint.h>

#include "fm.h"
#include "model.h"
#include "train.h"

typedef struct fmt_verify_params {
    int n_points;      /* sample points (default 200) */
    int n_ferns;       /* boosted ferns (default 128) */
    int depth;         /* features per fern (default 3) */
    int candidates;    /* random (pair, threshold) candidates per feature (default 128) */
    int n_pos;         /* perturbed positives per shot besides the fitted motion (default 15) */
    int n_neg;         /* negatives per shot (default 48) */
    int n_regressed;   /* regressed starts per shot (default 24), each a positive or a
                          negative by where the model's cascade ends (verify.c) */
    float reject_rate; /* threshold: this quantile of the held-out scores of the fitted and
                          regressed positives (default 0.01) */
    int folds;         /* shot folds for the held-out scores (default 4, >= 2) */
    float crop_share;  /* share of a shot's samples that see a frame border cut through
                          the face (fmt_train_params crop_share; default
                          FMT_CROP_SHARE_DEFAULT), so that a face leaving the frame in
                          part is still a face */
    uint64_t seed;     /* default 1 */
    int threads;       /* worker threads, >= 1 (default 2; the verifier does not depend on it) */
    int verbose;       /* 1: the held-out figures on stderr */
} fmt_verify_params;

void fmt_verify_params_default(fmt_verify_params *p);

/* Held-out figures (every shot scored by the fold model not trained on it),
 * at the threshold chosen on them. Negative kinds: 0 shifted by 0.12-1 face
 * sizes, 1 scaled 0.5-0.83x or 1.2-2x, 2 elsewhere in the shot, 3 a noise /
 * gradient / blurred-noise image, 4 regressed from a bad start to more than
 * 10 % of the face size away. */
typedef struct fmt_verify_report {
    int n_pos, n_neg;
    float threshold;       /* score units */
    float false_reject;    /* fraction of held-out positives below the threshold */
    float false_reject_tracked; /* the same of the unperturbed ones (fitted, regressed), on
                                   which the threshold is the reject_rate quantile */
    float false_accept;    /* fraction of held-out negatives at or above it */
    float false_accept_kind[5];
    float auc;             /* area under the held-out ROC */
} fmt_verify_report;

/*
 * Trains m->verify from the setup shots in (the images and the fitted
 * motions) for the model m that fmt_train filled (its landmarks, camera and
 * hist_norm). p NULL: defaults; rep may be NULL. Any earlier verifier of m is
 * replaced. Deterministic for a seed. FM_OK, FM_E_ARG or FM_E_NOMEM (message
 * in err; m->verify then left empty).
 */
fm_status fmt_verify_train(const fmt_train_input *in, const fmt_verify_params *p, fmt_model *m,
                           fmt_verify_report *rep, char *err, size_t err_size);

/* The verifier's margin (score minus threshold, score units; >= 0: a face)
 * of motion x on img (the training image size), computed as the runtime
 * does: the same samples, integer score sums. 0 when m has no verifier. */
float fmt_verify_margin(const fmt_model *m, const fm_image *img, const float *x);

#endif /* FM_TRAINER_VERIFY_H */
