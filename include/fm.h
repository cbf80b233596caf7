/*
 * fm.h - libfm, real-time facial motion tracking (Weng, Cao, Hou & Zhou 2013).
 *
 * The one public header of the runtime library libfm.a. The runtime is C99 and
 * depends on libc and libm only. It never allocates: every object lives in
 * memory the caller provides (ask for the size, then init in place), and
 * fm_track() does no I/O.
 *
 * Conventions used by every function below:
 *  - Image coordinates are pixels, x to the right and y down, with (0, 0) at
 *    the centre of the top-left pixel. The principal point is the image centre
 *    ((width - 1) / 2, (height - 1) / 2) (paper Eq. 2).
 *  - Camera coordinates follow OpenGL: +X right, +Y up, the camera looks down
 *    -Z. A point (X, Y, Z) with Z < 0 projects to
 *        u = cx + f * X / -Z,   v = cy - f * Y / -Z.
 *  - Face-model coordinates: +Y up, +Z out of the face (the way it looks), +X
 *    the subject's left; centimetres. The identity rotation therefore shows
 *    the face frontally to the camera, and a face 60 cm away has T = (0,0,-60).
 *  - Quaternions are (w, x, y, z), unit norm, active rotation model->camera:
 *        p_camera = R(q) * p_model + T.
 *  - Functions return fm_status; FM_OK is 0 and every error is positive.
 */
#ifndef FM_H
#define FM_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define FM_VERSION_MAJOR 0
#define FM_VERSION_MINOR 4
#define FM_VERSION_PATCH 0
#define FM_VERSION_NUMBER \
    (FM_VERSION_MAJOR * 10000 + FM_VERSION_MINOR * 100 + FM_VERSION_PATCH)

/* Limits of the runtime. A model needing more is rejected at load. */
#define FM_MAX_EXPR 64       /* expression coefficients in a motion vector */
#define FM_MAX_LANDMARKS 128 /* 2D landmarks in a model */
#define FM_MAX_STAGES 16     /* first-level stages T */
#define FM_MAX_POINTS 1024   /* sample points P per stage */
#define FM_MAX_FERNS 4096    /* ferns K per stage */
#define FM_MAX_FERN_DEPTH 8  /* features F per fern */
#define FM_MAX_SETUP 4096    /* setup motion vectors */
#define FM_MAX_INIT 65535    /* augmented initial (expression, rotation) pairs */
#define FM_MAX_L 32          /* initializations regressed per frame */

/* The most stack any function of this header uses, calls included (x86-64,
 * GCC -O2; checked by tests/test_stack.c from GCC's call graphs of the
 * build, docs/runtime.md "Stack"): libfm's own frames on the worst call chain
 * plus FM_STACK_LIBC_BYTES for the libc / libm functions it calls (memcpy,
 * memset, atan2f, sqrtf, ...). Scratch lives in the tracker's memory. */
#define FM_STACK_BYTES 4096
#define FM_STACK_LIBC_BYTES 512

/* The version string of the linked library, e.g. "0.1.0". */
const char *fm_version(void);
/* FM_VERSION_NUMBER of the linked library; compare with the header's. */
unsigned fm_version_number(void);

/*
 * Error codes. The numeric values are stable across versions: they may be
 * stored, logged and compared. New codes only ever get new numbers.
 * X(name, value, message)
 */
#define FM_STATUS_LIST(X)                                                     \
    X(FM_OK, 0, "success")                                                    \
    X(FM_E_ARG, 1, "invalid argument")                                        \
    X(FM_E_SMALL_BUFFER, 2, "caller-provided buffer is too small")            \
    X(FM_E_VERSION, 3, "header and library versions differ")                  \
    X(FM_E_UNSUPPORTED, 4, "unsupported feature or format")                   \
    X(FM_E_MODEL_MAGIC, 10, "not a libfm model (bad magic)")                  \
    X(FM_E_MODEL_VERSION, 11, "unsupported model format version")             \
    X(FM_E_MODEL_TRUNCATED, 12, "model data is truncated")                    \
    X(FM_E_MODEL_CHECKSUM, 13, "model checksum mismatch (corrupt data)")      \
    X(FM_E_MODEL_CORRUPT, 14, "model field out of range (corrupt data)")      \
    X(FM_E_MODEL_LIMIT, 15, "model exceeds a runtime limit")                  \
    X(FM_E_IMAGE, 20, "invalid image (size, stride or pixel step)")           \
    X(FM_E_NOT_STARTED, 21, "tracker has no face yet: start it first")        \
    X(FM_E_LOST, 22, "face lost")                                             \
    X(FM_E_IO, 30, "input/output error")                                      \
    X(FM_E_PARSE, 31, "malformed input file")                                 \
    X(FM_E_NOMEM, 32, "out of memory")                                        \
    X(FM_E_NUMERIC, 33, "numerical failure (no convergence or singular)")

typedef enum {
#define FM_STATUS_ENUM_(name, value, msg) name = value,
    FM_STATUS_LIST(FM_STATUS_ENUM_)
#undef FM_STATUS_ENUM_
    FM_STATUS_END_
} fm_status;

/* A static English message for a status code; "unknown error" otherwise. */
const char *fm_strerror(int status);
/* The enumerator's name, e.g. "FM_E_MODEL_MAGIC"; "FM_E_UNKNOWN" otherwise. */
const char *fm_status_name(int status);

/*
 * An 8-bit luma plane, borrowed from the caller (never copied or freed).
 * Pixel (x, y) is data[y * stride + x * pixel_step].
 *  - I420 / NV12 / gray: the Y plane, pixel_step 1.
 *  - YUYV (YUY2): the packed buffer itself, pixel_step 2 (Y is byte 0 of 2);
 *    UYVY: data + 1, pixel_step 2.
 * Requires width, height >= 1, pixel_step >= 1 and
 * stride >= (width - 1) * pixel_step + 1.
 */
typedef struct fm_image {
    const uint8_t *data;
    int width;
    int height;
    ptrdiff_t stride;   /* bytes from one row to the next */
    int pixel_step;     /* bytes from one pixel to the next */
} fm_image;

/*
 * The motion vector x = (a, R, T) of the paper (§2.1): n_expr expression
 * coefficients in [0, 1] named as in the model, the head rotation as a unit
 * quaternion and the translation in centimetres (camera coordinates).
 */
typedef struct fm_motion {
    int n_expr;
    float expr[FM_MAX_EXPR];
    float rot[4];   /* w, x, y, z */
    float trans[3]; /* x, y, z; z < 0 in front of the camera */
} fm_motion;

/* Check an image description; FM_OK or FM_E_IMAGE. */
fm_status fm_image_check(const fm_image *image);

/* ------------------------------------------------------------------------
 * Model (model.bin, docs/model-format.md)
 *
 * The caller owns the memory: measure, then init in place.
 *   size_t need; fm_model_measure(data, size, &need);
 *   void *mem = ...need bytes...;  fm_model *m;
 *   fm_model_init(mem, need, data, size, &m);
 * fm_model_init copies and converts everything it needs into mem, so data
 * may be freed right after. mem needs no particular alignment (the model
 * aligns its arrays inside mem; the slack is counted in `need`). A model is
 * read-only after init: any number of trackers (and threads) may share it.
 * There is nothing to free: the model is released with its memory.
 * ------------------------------------------------------------------------ */
typedef struct fm_model fm_model;

/* Validates model.bin completely (magic, version, reserved fields, every
 * size, index and range, the CRC-32) and gives the bytes fm_model_init needs.
 * Requires data readable for size bytes (size may be anything; nothing past
 * data + size is read). Returns FM_OK, FM_E_ARG, or FM_E_MODEL_* /
 * FM_E_MODEL_LIMIT describing the first problem found. */
fm_status fm_model_measure(const void *data, size_t size, size_t *needed);

/* Validates as fm_model_measure, then builds the model in mem. On success
 * *model points into mem. Returns FM_E_SMALL_BUFFER when mem_size is less
 * than the measured size; on any error *model is NULL and mem is unspecified. */
fm_status fm_model_init(void *mem, size_t mem_size, const void *data, size_t size,
                        fm_model **model);

typedef struct fm_model_info {
    int n_expr;          /* expression coefficients (motion dim = n_expr + 7) */
    int n_landmarks;     /* 2D landmarks reported per frame */
    int n_setup;         /* setup motion vectors */
    int n_init;          /* distinct augmented initial shapes searched by Algorithm 2 */
    int n_stages;        /* T */
    int n_points;        /* P (of the first stage) */
    int n_ferns;         /* K (of the first stage) */
    int fern_depth;      /* F */
    int bin_bits;        /* 8 or 16: bin-output quantization in the file */
    int hist_norm;       /* appearance features: 0 raw samples, 1 histogram-normalized
                          * (rank), 2 log intensities, 3 log intensities standardized
                          * (fmtrain --appearance) */
    int image_width;     /* training image size */
    int image_height;
    float focal;         /* focal length in pixels at the training size */
    size_t file_bytes;   /* size of model.bin */
    size_t memory_bytes; /* what fm_model_measure asked for */
    int n_contour;       /* silhouette (contour) landmarks that slide with the pose; 0: none */
    int n_verify_ferns;  /* ferns of the face verifier (docs/runtime.md); 0: the model has none */
    int n_refine2d;      /* stages of the 2D landmark refinement (docs/runtime.md); 0: none */
} fm_model_info;

/* Fills *info. Requires an initialized model. */
fm_status fm_model_info_get(const fm_model *model, fm_model_info *info);
/* The name of expression i (0 <= i < n_expr), NUL-terminated; NULL if out of range. */
const char *fm_model_expr_name(const fm_model *model, int i);

/* What the model's landmarks are, as far as model.bin says (header flag
 * bit 2, written by fmtrain when the face model declares its layout). */
typedef enum fm_landmark_layout {
    FM_LAYOUT_UNKNOWN = 0, /* not declared: another layout (e.g. Talking Face's), or an older file */
    FM_LAYOUT_IBUG68 = 1   /* the 68 iBUG (300-W) points in iBUG order */
} fm_landmark_layout;
/* The layout of the model's landmarks; FM_LAYOUT_UNKNOWN for NULL. Lets a
 * viewer join the points (the iBUG contours) only when it knows the order. */
fm_landmark_layout fm_model_landmark_layout(const fm_model *model);

/* Projects the model's landmarks for motion into a width x height frame
 * (focal scaled by width / training width): xy gets 2 * n_landmarks floats
 * (x, y pairs); cap is the capacity of xy in floats. Landmarks behind the
 * camera get NaN. FM_OK, FM_E_ARG or FM_E_SMALL_BUFFER. */
fm_status fm_model_project(const fm_model *model, const fm_motion *motion, int width, int height,
                           float *xy, int cap);
/* The contour landmarks of a model with a contour section (fm_model_info.n_contour
 * > 0) are, in fm_model_project and fm_result.landmarks, the candidate surface
 * point on the silhouette for the pose (docs/runtime.md). This gives the
 * model's fixed landmark surface points instead (what the regressor's sample
 * points are anchored on); the same arguments and returns. */
fm_status fm_model_project_fixed(const fm_model *model, const fm_motion *motion, int width,
                                 int height, float *xy, int cap);

/* ------------------------------------------------------------------------
 * Tracker (paper §2.4, Algorithm 2)
 *
 * Lives in caller memory like the model (fm_tracker_size, then
 * fm_tracker_init); keeps a pointer to the model, which must outlive it.
 * One tracker per video stream; a tracker is not thread-safe, distinct
 * trackers are. No function below allocates or does I/O.
 * ------------------------------------------------------------------------ */
typedef struct fm_tracker fm_tracker;

typedef struct fm_tracker_config {
    int n_init;            /* L, initial shapes regressed per frame, 1..FM_MAX_L (default 5) */
    int force_scalar;      /* 1: scalar kernels only (default 0: best SIMD of this CPU) */
    int float_reference;   /* 1: fern outputs and their sums in float instead of int16/int32
                              (reference for tests; same sampling; default 0) */
    float lost_spread_px;  /* lost when the L results' landmark spread exceeds this, in
                              pixels at the frame size (default 12) */
    float lost_outside;    /* lost when more than this fraction of the landmarks is off
                              the frame (default 0.5) */
    int start_passes;      /* regression passes run by fm_tracker_start_* on the start
                              frame (default 2) */
    float lost_contrast;   /* lost when the first stage's samples at the result have a
                              standard deviation below this, in gray levels: a flat region
                              is no face (default 3; 0 disables) */
    float smooth;          /* temporal filter of the reported motion, 0..1000: its time
                              constant at rest, in frames (0: off, the raw regression result;
                              default FM_SMOOTH_DEFAULT). Adaptive: each parameter's time
                              constant falls with its speed (in pixels of landmark motion), so
                              a steady motion lags at most smooth * 0.1 px (docs/runtime.md,
                              "Temporal filter"). It restarts on every start call, fm_reset
                              and loss; the next frame always regresses from the unfiltered
                              motion, so the filter changes what is reported, not tracking. */
    float refine_px;       /* when a frame's result moved more than this many pixels across
                              the image from the previous one (a fast motion, which one pass
                              follows only part of the way), fm_track runs the regression once
                              more from it and the second pass decides (default 10; 0: never;
                              on TV-rate video of a talking head it rarely fires) */
    int verify;            /* 1: a result the model's face verifier rejects is lost (default
                              1; 0: off; nothing for a model without a verifier) */
    float verify_bias;     /* lost when the verifier margin (fm_result.verify) is below this
                              (default -3, below the trainer's threshold 0: docs/runtime.md;
                              higher is stricter) */
    float verify_confidence; /* the verifier decides in every start pass, and between starts
                              only on frames whose confidence is below this (default 0.5; 1:
                              every frame; 0: starts only). The user's face with an expression
                              or a light the setup never showed can score below the bias while
                              the regression is sure of it (Talking Face: frames with the mouth
                              open wider than in any setup shot) */
    int start_hypotheses;  /* boxes fm_tracker_start_box tries when the model has a verifier,
                              1..FM_START_HYPOTHESES (default 27; 1: the box only) */
    int max_kernels;       /* fm_kernels: the best kernel level the tracker may use (default
                              FM_KERNELS_BEST: the best this CPU and build run). A cap, not a
                              demand: a CPU without the level runs its best level below it, so
                              FM_KERNELS_SSSE3 on a desktop runs what an Atom (Bonnell) would.
                              A level of another architecture (FM_KERNELS_NEON on x86) gives
                              FM_E_UNSUPPORTED. force_scalar = 1 still means scalar. Every
                              level gives the same results bit for bit. */
    int refine2d;          /* 1: fm_result.landmarks are moved by the model's 2D landmark
                              refinement, a regression on pixels around each landmark that
                              corrects what the user's blendshapes cannot shape (default 1;
                              0: the projection of the motion; nothing for a model without
                              that section). The motion, and so tracking, does not change. */
    float refine2d_smooth; /* temporal filter of the refinement's landmark moves, 0..1000: its
                              time constant at rest in frames, adaptive as cfg.smooth's (0:
                              off; default FM_REFINE2D_SMOOTH_DEFAULT). It restarts with the
                              motion's filter. */
    int footprint;         /* 1: keep the box of the pixels each call reads, for
                              fm_tracker_footprint (default 0: about 6 % more instructions in
                              fm_track when on, bench/bench_fmtrack.c) */
    float lost_jump;       /* J: fm_track's result is lost when the head moved more than J face
                              sizes (the largest extent of the model's neutral landmarks, about
                              14 cm) across the view from the previous frame's result, or more
                              than J / 2 of its distance in depth (default FM_LOST_JUMP_DEFAULT;
                              0: off); so is a start from landmarks or a motion whose passes
                              moved that far from it. No head moves so far between two frames,
                              and the regression, trained on moves of a tenth of that, cannot
                              follow one that does: a result that jumped has left the face for
                              something else, however sure of it the L results are. */
} fm_tracker_config;

/* cfg.lost_jump's default: half a face size (7 cm), ten times the fastest
 * head move of fmsynth's free-motion videos at 30 fps (docs/runtime.md). */
#define FM_LOST_JUMP_DEFAULT 0.5f

/* The kernel levels of fm_tracker_config.max_kernels, in the order of their
 * architecture's ladder (x86: scalar < SSE2 < SSSE3 < SSE4.1 < AVX2; ARM:
 * scalar < NEON). The values are stable. */
typedef enum fm_kernels {
    FM_KERNELS_BEST = 0,   /* no cap */
    FM_KERNELS_SCALAR = 1, /* the scalar specification (any target) */
    FM_KERNELS_SSE2 = 2,   /* x86 */
    FM_KERNELS_SSSE3 = 3,  /* x86: Atom Bonnell / Silvermont class without SSE4.1 */
    FM_KERNELS_SSE41 = 4,  /* x86 */
    FM_KERNELS_AVX2 = 5,   /* x86 (desktop) */
    FM_KERNELS_NEON = 6    /* AArch64 */
} fm_kernels;

/* The name of a level: "best", "scalar", "sse2", "ssse3", "sse4.1", "avx2",
 * "neon"; NULL for another value. */
const char *fm_kernels_name(int level);
/* The level named name (the names of fm_kernels_name, ASCII case ignored;
 * "sse41" for "sse4.1" too) into *level: FM_OK, or FM_E_ARG for NULL or an
 * unknown name (*level untouched). For a tool's option or environment
 * variable (the library reads no environment: fmtrack and fmbench read
 * FM_KERNELS, docs/runtime.md). */
fm_status fm_kernels_parse(const char *name, int *level);
/* The best level this CPU and build run (FM_KERNELS_SCALAR in a build with
 * FM_NO_SIMD or on a target without SIMD kernels). Probes the CPU (CPUID) on
 * every call; no state. */
int fm_kernels_best(void);

/* The default of fm_tracker_config.smooth. */
#define FM_SMOOTH_DEFAULT 2.0f

/* The default of fm_tracker_config.refine2d_smooth. */
#define FM_REFINE2D_SMOOTH_DEFAULT 32.0f

/* The most start boxes fm_tracker_start_box tries (cfg.start_hypotheses). */
#define FM_START_HYPOTHESES 27

/* The defaults above. */
void fm_tracker_config_default(fm_tracker_config *cfg);

/* Bytes for a tracker of model with cfg (NULL: defaults). FM_OK, FM_E_ARG. */
fm_status fm_tracker_size(const fm_model *model, const fm_tracker_config *cfg, size_t *needed);

/* Builds a tracker in mem (no alignment needed). version must be
 * FM_VERSION_NUMBER (FM_E_VERSION otherwise: header and library differ).
 * The kernels are chosen here, once (CPU probe, capped by cfg->max_kernels;
 * scalar with cfg->force_scalar or a build with FM_NO_SIMD). FM_E_UNSUPPORTED
 * when cfg->max_kernels is a level of another architecture. The tracker
 * starts with no face (FM_E_NOT_STARTED from fm_track until a start call). */
fm_status fm_tracker_init(void *mem, size_t mem_size, const fm_model *model,
                          const fm_tracker_config *cfg, unsigned version, fm_tracker **tracker);

/* Start (first frame, or after loss) from n 2D landmarks of this frame, in
 * the model's landmark order (n == n_landmarks; NaN marks a missing one, at
 * least 6 needed): fits the rigid pose at neutral expression, then runs
 * cfg.start_passes regression passes on image. FM_OK, FM_E_ARG, FM_E_IMAGE,
 * FM_E_NUMERIC (pose fit failed) or FM_E_LOST. */
fm_status fm_tracker_start_landmarks(fm_tracker *tracker, const fm_image *image, const float *xy,
                                     int n);
/* Start from a face box (x, y top-left, w x h, pixels; the box spans the face
 * from brow to chin and ear to ear roughly as the landmarks do): places a
 * frontal neutral face at the box's depth, then runs the regression passes.
 * With a model that has a face verifier (and cfg.verify), a rough box is
 * enough: it tries cfg.start_hypotheses boxes around the given one (sizes 1,
 * 0.7 and 1.4 times the box, each at its centre and shifted by 0.22 of the
 * size in x, y or both: at most FM_START_HYPOTHESES), each with the
 * regression passes, keeps the one the verifier scores highest and runs the
 * passes again from it, the verifier then deciding: cost (start_hypotheses +
 * 1) x start_passes regressions (56 by default: 33 ms mean at 720x576 on the
 * loaded 2-core EPYC of docs/runtime.md, against 1 ms for one box).
 * FM_OK, FM_E_ARG, FM_E_IMAGE, FM_E_NUMERIC or FM_E_LOST (no face). */
fm_status fm_tracker_start_box(fm_tracker *tracker, const fm_image *image, float x, float y,
                               float w, float h);

/* Automatic acquisition, with no input but the frame (experimental with a
 * model that has no face verifier: it can lock onto a wrong place): regresses
 * from a coarse grid of face boxes (square, 20, 32, 44 and 56 % of the frame
 * width, in steps of a third of the box) and keeps the one the face verifier
 * scores highest (a model without one: whose L results agree best, the
 * smallest spread). It costs about (boxes) x (start_passes + 1) regressions:
 * some 240 boxes at 640x480, a few hundred ms. FM_OK, FM_E_ARG, FM_E_IMAGE,
 * FM_E_NUMERIC (a box's motion was not finite) or FM_E_LOST (no box tracked). */
fm_status fm_tracker_start_search(fm_tracker *tracker, const fm_image *image);

/* Start from a known motion (e.g. the last result of an earlier session, or
 * a motion from another tracker), then run the regression passes on image.
 * motion->n_expr must equal the model's; the quaternion is normalized, the
 * coefficients clamped to [0, 1]. FM_OK, FM_E_ARG, FM_E_IMAGE or FM_E_LOST. */
fm_status fm_tracker_start_motion(fm_tracker *tracker, const fm_image *image,
                                  const fm_motion *motion);

typedef enum { FM_STATE_NONE = 0, FM_STATE_TRACKED = 1, FM_STATE_LOST = 2 } fm_track_state;

typedef struct fm_result {
    fm_track_state state;
    float confidence;  /* 0..1, from the spread of the L results (1: all agree) */
    float spread_px;   /* RMS landmark distance of the L results to their median, pixels */
    float contrast;    /* standard deviation of the first stage's samples at the result */
    fm_motion motion;  /* the median motion (quaternion renormalized), temporally
                          filtered when cfg.smooth > 0 */
    int n_landmarks;
    float landmarks[2 * FM_MAX_LANDMARKS]; /* x, y: the model's landmarks projected for motion
                                              (contour landmarks on the silhouette, as
                                              fm_model_project), then moved by the model's
                                              2D refinement when it has one and
                                              cfg.refine2d (fm_model_project(motion) gives
                                              the unrefined points) */
    unsigned long frame; /* frames tracked since init or reset */
    fm_motion raw_motion; /* the unfiltered median motion of this frame; equal to motion
                             when cfg.smooth is 0 and on the first frame after a start */
    float smooth_weight;  /* the weight the filter gave this frame's raw_motion, averaged
                             over the filtered parameters (the coefficients, the rotation,
                             the three translations): 1 means motion == raw_motion; near
                             1 / (1 + smooth) at rest */
    float verify;      /* the face verifier's margin at the result (score minus the model's
                          threshold, half log-odds; below cfg.verify_bias: lost);
                          0 when the model has no verifier */
} fm_result;

/* Tracks one frame (Algorithm 2) from the previous (unfiltered) result. With
 * cfg.smooth > 0, result->motion and result->landmarks are temporally
 * filtered and result->raw_motion is the frame's own regression result; a
 * lost frame is reported unfiltered. A frame of another
 * size than training scales the focal by the width ratio. Returns FM_OK
 * (state TRACKED), FM_E_LOST (state LOST: the face left the frame, the
 * regression diverged or the face verifier rejects the result; start again),
 * FM_E_NOT_STARTED or FM_E_IMAGE. The verifier (when the model has one) runs
 * on every result (about 0.01-0.02 ms). result
 * may be NULL. Never allocates, no I/O. */
fm_status fm_track(fm_tracker *tracker, const fm_image *image, fm_result *result);

/* The pixels the last call read (cfg.footprint = 1): the smallest box
 * x0 = box[0] <= x <= box[2] = x1, y0 = box[1] <= y <= box[3] = y1 (inclusive,
 * inside that call's frame) holding every pixel whose value the last
 * fm_track or fm_tracker_start_* call used (for every kernel level: the
 * scalar sampler's pixels, sample.c). Its result would have been the same
 * bit for bit on any frame that agrees with that one inside the box. So a
 * caller that decodes only part of a frame (tools/io's cropped JPEG decode)
 * can check, after the call, that the box lies inside what it decoded, and
 * otherwise undo the call (below) and track the whole frame; and the box
 * plus the face's motion predicts what the next frame will read.
 * requires: tracker from fm_tracker_init; box holds 4 ints.
 * FM_OK; FM_E_ARG (NULL); FM_E_UNSUPPORTED (cfg.footprint is 0);
 * FM_E_NOT_STARTED when the last call read no pixel (none since init or
 * fm_reset, fm_track without a face, or a call that failed before sampling):
 * box untouched.
 *
 * Undo: a tracker's whole state is the first fm_tracker_size bytes of the
 * mem given to fm_tracker_init, with pointers only into itself and to the
 * model. Copying those bytes aside and back to the same address restores it
 * exactly as it was (a copy at another address is not a tracker). */
fm_status fm_tracker_footprint(const fm_tracker *tracker, int box[4]);

/* Forget the face (back to FM_STATE_NONE); the frame count restarts. */
fm_status fm_reset(fm_tracker *tracker);

/* The active kernels, e.g. "project=sse2 sample=sse2 hist=c ferns8=sse4.1
 * ferns16=sse2 blend=sse2 sqdist=sse2", plus " (float reference)" when set
 * (storage inside the tracker). */
const char *fm_tracker_kernels(const fm_tracker *tracker);
/* The level the tracker runs (fm_kernels, never FM_KERNELS_BEST: the level
 * chosen at init from the CPU, cfg.max_kernels and cfg.force_scalar); 0 for NULL. */
int fm_tracker_kernel_level(const fm_tracker *tracker);

#ifdef __cplusplus
}
#endif

#endif /* FM_H */
