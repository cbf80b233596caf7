/*
 * train_cmd.h - fmtrain part 2: the regressor options and the training run
 * (src/trainer/train.h) on the setup fit made by main.c.
 */
#ifndef FMTRAIN_TRAIN_CMD_H
#define FMTRAIN_TRAIN_CMD_H

#include <stdio.h>

#include "face/face.h"
#include "io/image.h"
#include "io/outfile.h"
#include "io/setup.h"
#include "trainer/fit.h"
#include "trainer/model.h"

/* The regressor options for --help. */
void fmtrain_train_usage(FILE *fp);

/* If argv[*i] is a regressor option, consume it (and its value, advancing
 * *i) and return 1; return 0 if it is not one; print an error and return -1
 * on a bad value. */
int fmtrain_train_option(int argc, char **argv, int *i);

/* The regressor options together: 0 after a message when they contradict
 * each other (--room-video without --room-track or without --relight). */
int fmtrain_train_options_ok(void);

/* The --threads count (default 2): the fit's per-shot loops run on as many
 * threads as the regressor and the verifier (none of them depends on it). */
int fmtrain_train_threads(void);

/* Train on the fitted setup and write model.bin to out (opened by the caller
 * before the fit, outfile.h), committed on success and discarded on error
 * (out is consumed either way). Returns the exit code (0 on success); errors
 * are printed naming the file. */
/* fmtrain --add-refine2d: model_path's model (trained on setup, no 2D
 * refinement yet) with a 2D refinement trained on setup's shots, written to
 * out (committed, or discarded on error). 0, or 1 after a message. */
int fmtrain_add_refine2d(const char *model_path, const fmio_setup *setup, const fmio_image *images,
                         fmio_out *out, int verbose);

int fmtrain_train_run(const char *setup_dir, fmio_out *out, const fmio_setup *setup,
                      const fmio_image *images, int width, int height, const fmf_face *face,
                      const fmt_fit_result *fit, int verbose);

/* The bins of m in a per-stage basis as --bin-rank / --bin-energy say
 * (nothing with --bin-rank off), the ranks printed when verbose. */
fm_status fmtrain_factor_bins(fmt_model *m, int verbose);

/* fmtrain --rebasis IN OUT: IN's ferns unchanged, their bins factored as
 * --bin-rank / --bin-energy say (rank 20 without --bin-rank), written to
 * OUT at IN's bin depth. Returns
 * the exit code; errors are printed naming the file. */
int fmtrain_rebasis(const char *in_path, const char *out_path, int verbose);

#endif /* FMTRAIN_TRAIN_CMD_H */
