/*
 * synth.h - the parts of fmsynth (internal to the tool): the setup protocol
 * (60 predefined shots), the video motion generator, and small helpers.
 *
 * Motion vectors use the layout of the whole project (src/trainer/model.h):
 * dim = n_expr + 7: expr[0..n_expr-1], quat w,x,y,z, trans x,y,z (cm).
 */
#ifndef FMSYNTH_SYNTH_H
#define FMSYNTH_SYNTH_H

#include <stddef.h>
#include <stdint.h>

#include "face/face.h"
#include "io/image.h"
#include "io/protocol.h"
#include "render/render.h"

#define SYN_SETUP_SHOTS FMIO_PROTOCOL_SHOTS

/* --background mixed (fmsynth setup's default): every setup shot on its own
 * background, so no fern feature that reads the background correlates with
 * the regression target (docs/fmsynth.md, "Backgrounds"). */
#define SYN_BG_MIXED 3

/* The background of setup row `row` under --background mixed: the kinds
 * plain, textured, cluttered in turn (from an offset drawn from the seed),
 * each with its own background seed in [2^31, 2^32), so never the seed of a
 * video rendered with a --seed below 2^31. */
fmr_background_kind syn_mixed_background(uint64_t seed, int row, uint32_t *bg_seed);

/* One predefined setup shot: the shared protocol's (tools/io/protocol.h). */
typedef fmio_protocol_shot syn_shot_def;
/* R = Ry(yaw) Rx(pitch) Rz(roll), degrees -> unit quaternion (w, x, y, z). */
void syn_ypr_to_quat(float yaw, float pitch, float roll, float q[4]);

/* Identity weights: zero, or random N(0, sigma_i) clamped to 2.5 sigma. */
void syn_identity(const fmf_face *face, int random, uint64_t seed, float *w_id);

/* --- video motion ------------------------------------------------------- */

typedef enum {
    SYN_MOTION_TALK = 0,
    SYN_MOTION_FREE = 1,
    SYN_MOTION_EXTREME = 2,
    SYN_MOTION_SWEEP = 3 /* talk, but the yaw sweeps 0, +25, 0, -25, 0 degrees once over the video */
} syn_motion_kind;
/* "talk" / "free" / "extreme" / "sweep", or -1. */
int syn_motion_parse(const char *name);

/* n_frames motion vectors (n_frames * (n_expr + 7) floats) at fps, for a
 * width x height camera of focal f: smooth co-articulated head motion and
 * expressions from sums of smooth random curves, speech-like jaw and lip
 * cycles, blinks, smiles, brow raises and frowns (see docs/fmsynth.md).
 * Deterministic for a seed. */
void syn_video_motion(const fmf_face *face, syn_motion_kind kind, uint64_t seed, int n_frames,
                      double fps, int width, int height, float focal, float *x);

/* --- gallery ------------------------------------------------------------ */

/* `fmsynth gallery`: write the four contact sheets of gallery.c into dir
 * (which must exist), 640x480 renders of focal focal_per_width * 640.
 * Returns 1 on success, 0 after printing the error. */
int syn_gallery(const fmf_face *face, const char *dir, float focal_per_width, uint64_t seed);

/* --- image files saved by worker threads ------------------------------- */

typedef struct syn_saver syn_saver;
/* n_threads <= 0: one per online CPU (at most 8). NULL on failure. */
syn_saver *syn_saver_new(int n_threads);
/* Queue a copy of im to be saved as path (format from the extension, as
 * fmio_image_save). Blocks while every slot is busy. Returns the first error
 * of an earlier save, if any. */
fm_status syn_saver_put(syn_saver *s, const char *path, const fmio_image *im, char *err,
                        size_t err_size);
/* Wait for every queued save, free the saver, return the first error. */
fm_status syn_saver_finish(syn_saver *s, char *err, size_t err_size);

#endif /* FMSYNTH_SYNTH_H */
