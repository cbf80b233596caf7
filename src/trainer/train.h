/*
 * train.h - the regressor trainer of fmtrain (paper §2.2, §2.3, §3):
 * training-set construction by augmentation and the two-level boosted fern
 * regressor of Algorithm 1, filling an fmt_model (model.h) for the writer.
 * Documented in docs/training.md.
 *
 * Works on plain arrays: no setup-directory or file I/O here. Deterministic:
 * the same input, parameters and seed give the same model byte for byte,
 * whatever the thread count.
 */
#ifndef FM_TRAINER_TRAIN_H
#define FM_TRAINER_TRAIN_H

#include <stddef.h>
#include <stdint.h>

#include "fm.h"
#include "model.h"

#define FMT_TRAIN_MAX_STAGES 32
#define FMT_CROP_SHARE_DEFAULT 0.0f

/* What the trainer learns from: the setup shots and the setup fit. */
typedef struct fmt_train_input {
    int n_shots;                /* >= 2 */
    const fm_image *images;     /* n_shots gray images, all image_w x image_h */
    const float *setup_x;       /* n_shots * (n_expr + 7) fitted motions x_i^s (model.h layout) */
    const int *lighting;        /* n_shots lighting tags (any ints), NULL = all one tag */
    int n_expr;                 /* 0 .. FM_MAX_EXPR */
    int n_landmarks;            /* 1 .. FM_MAX_LANDMARKS */
    const float *b0;            /* n_landmarks * 3: neutral landmark points, cm */
    const float *deltas;        /* n_expr blocks of n_landmarks * 3 */
    const char (*expr_names)[FMT_NAME_MAX]; /* n_expr names, NULL = "expr<j>" */
    float focal;                /* px, for image_w x image_h */
    int image_w, image_h;
    /* Optional relit copies of the shots (relight.h): n_relit * n_shots images
     * of image_w x image_h, relit[k * n_shots + i] = shot i under light k, same
     * fitted motion. A share relight_share of the samples (fmt_train_params)
     * trains on a random copy of its shot instead of the shot itself. */
    int n_relit;                /* 0: none */
    const fm_image *relit;
    /* Optional re-expressed copies (reexpress.h): n_reexpr * n_shots images,
     * reexpr[k * n_shots + i] = shot i warped to the motion
     * reexpr_x[(k * n_shots + i) * (n_expr + 7)] (the shot's pose, a stronger
     * expression). A share reexpr_share of the samples not trained on a relit
     * copy trains on a random re-expressed copy of its shot, with that
     * copy's motion as the target. n_relit + n_reexpr <= 255. */
    int n_reexpr;               /* 0: none */
    const fm_image *reexpr;
    const float *reexpr_x;
} fmt_train_input;

/* Called after every fern (and at the end of every stage with fern ==
 * n_ferns). elapsed and eta in seconds. */
typedef void (*fmt_train_progress_fn)(void *user, int stage, int n_stages, int fern, int n_ferns,
                                      double elapsed, double eta);

enum { FMT_OFFSETS_BALL = 0, FMT_OFFSETS_HULL = 1 };

enum { FMT_SELECT_MOTION = 0, FMT_SELECT_LANDMARKS = 1 };

typedef struct fmt_train_params {
    int n_stages;    /* T, first-level stages (default 7) */
    int n_points;    /* P, sample points per stage (default 300, at most 65535) */
    int n_ferns;     /* K, ferns per stage (default 200) */
    int fern_depth;  /* F, features per fern (default 5, at most FMT_MAX_FERN_DEPTH) */
    float beta;      /* shrinkage of Eq. 7 (default 150) */
    /* every bin output of Eq. 7 multiplied by this, in (0, 1] (default 0.5; 1 is
     * the paper: below 1 each fern corrects less and the next ones more, as the
     * learning rate of gradient boosting does; docs/training.md) */
    float learning_rate;
    /* > 0: Gaussian noise of this many gray levels (standard deviation) added
     * to every training appearance vector after histogram normalization, a
     * regularizer against memorizing the few setup images (default 10; 0: the
     * paper; docs/training.md) */
    float pixel_noise;

    /* §2.2 augmentation counts per image (defaults 27, 32, 10). aug_grid is
     * the number of jittered grid translations, rounded down to a cube
     * (27 = 3x3x3, 8 = 2x2x2, 1 = the fitted translation only). */
    int aug_grid;
    int aug_rot;     /* random translations per other image's rotation */
    int aug_expr;    /* random translations per other image's expression */

    /* Translation ranges, as fractions of the face size s (the largest
     * extent of the neutral landmarks b0, ~14 cm for an adult): the grid
     * spans +-grid_xy * s in x and y and +-grid_z * s in z, each node jittered
     * by up to a quarter step; random translations are uniform in the same
     * box. Defaults 0.1 (+-1.4 cm) and 0.3 (+-4.2 cm). */
    float grid_xy, grid_z;
    /* Sample-point offsets d_p: uniform in a ball of radius offset_radius * s
     * around the landmark, at the rest pose (default 0.1, ~1.4 cm). */
    float offset_radius;
    /* FMT_OFFSETS_BALL: the whole ball; FMT_OFFSETS_HULL: only the points whose
     * (x, y) at the rest pose is inside the convex hull of the neutral
     * landmarks (docs/training.md, "Backgrounds"). */
    int offsets;

    /* With relit copies in the input: the probability that a sample trains on
     * one of its shot's relit copies (drawn uniformly) rather than on the shot
     * itself, in [0, 1] (default 0.75; docs/training.md, "Relighting"). */
    float relight_share;
    /* With re-expressed copies in the input: the probability that a sample
     * not on a relit copy trains on one of its shot's re-expressed copies
     * (drawn uniformly), in [0, 1] (default 0.3; docs/training.md,
     * "Re-expressed copies"). */
    float reexpr_share;
    /* The probability that a sample sees its image cut by a frame border
     * through the face, in [0, 1] (default FMT_CROP_SHARE_DEFAULT): one or
     * two sides of the image moved inwards to a random line 0-45 % of the
     * way across the shot's projected landmarks, the sampler clamping to the
     * new border as it does at the camera's own (docs/training.md, "Faces at
     * the frame border"). A face that leaves the frame in part then still
     * regresses from what is inside. */
    float crop_share;

    /* The appearance features (runtime/sample.h): FM_APPEARANCE_RAW (0),
     * FM_APPEARANCE_RANK (1: histogram normalization, §3, the default) or
     * FM_APPEARANCE_LOG (2: log intensities, docs/training.md). */
    int hist_norm;
    /* Close pairs: a fern feature may only pair two sample points at most
     * pair_dist x the face size apart on the mean face (the rest shape plus
     * the points' offsets), so that a smooth light field changes both alike.
     * 0: any pair (the paper; default). */
    float pair_dist;
    /* How Algorithm 1's random directions are drawn for choosing fern features:
     * FMT_SELECT_MOTION: Gaussian in the motion space scaled as in Table 1 (the
     * paper); FMT_SELECT_LANDMARKS: Gaussian in the space of the 2D landmark
     * displacements the motion change causes (through the mean Jacobian of the
     * projected landmarks over the setup shots), so features are chosen for what
     * moves the landmarks in the image (docs/training.md). */
    int select;
    int threads;     /* worker threads, >= 1 (default 2) */
    /* 1: sample the training appearance vectors with the runtime's scalar
     * kernels (the spec) instead of the best SIMD ones this CPU runs; both
     * give the same bytes, so the model does not depend on it (tests check
     * that). Default 0. */
    int scalar_kernels;
    uint64_t seed;   /* default 1 */
    int verbose;     /* 1: progress and summary on stderr (default 0) */
    fmt_train_progress_fn progress; /* NULL = none */
    void *progress_user;
} fmt_train_params;

/* The defaults above. */
void fmt_train_params_default(fmt_train_params *p);

/* What training did. err_*[0] is before the first stage, [t] after stage t. */
typedef struct fmt_train_summary {
    int n_samples;        /* N training tuples after augmentation */
    int n_light_tags;     /* distinct lighting tags */
    int n_stages;
    double seconds;       /* wall time of fmt_train */
    long peak_rss_kb;     /* getrusage ru_maxrss at the end */
    /* Mean landmark error in px between the projections of x^c and x over
     * (a fixed subset of at most 16384) samples. */
    float err_px[FMT_TRAIN_MAX_STAGES + 1];
    /* RMS over samples of |scale(x - x^c)| with the Table 1 scaling. */
    float err_dx[FMT_TRAIN_MAX_STAGES + 1];
} fmt_train_summary;

/*
 * Train. Requires valid input (checked: FM_E_ARG with a message in err
 * otherwise) and p (NULL = defaults). *out must be zeroed (fmt_model_init);
 * on success it owns every array (fmt_model_free releases them), on error it
 * is left zeroed. sum may be NULL. Returns FM_OK, FM_E_ARG or FM_E_NOMEM.
 */
fm_status fmt_train(const fmt_train_input *in, const fmt_train_params *p, fmt_model *out,
                    fmt_train_summary *sum, char *err, size_t err_size);

/*
 * The appearance vector of Eq. 6 exactly as training builds it (and as the
 * runtime's project_points does): blend the landmarks with x's coefficients
 * (fm__blend_points), p = R (s_k + d) + T with R = fm__quat_to_mat(q),
 * u = cx + X * (f / -Z), v = cy - Y * (f / -Z) (u = v = -1e9 when Z >= -1e-6),
 * fm__to_fixed, fm__sample_bilinear_c, then fm__hist_normalize_c or
 * fm__log_normalize_c as m->hist_norm says. work: n_landmarks * 3 floats; xy:
 * 2 * n_points int32; raw, out: n_points bytes (raw used only with the rank
 * mode, may be NULL otherwise).
 */
void fmt_appearance(const fmt_model *m, const fmt_stage *st, const fm_image *img, const float *x,
                    float *work, int32_t *xy, uint8_t *raw, uint8_t *out);

/* fmt_appearance on a window of the image (fmt__crop_view): img is the
 * window, off the offset its sample coordinates are moved by. */
void fmt__appearance_off(const fmt_model *m, const fmt_stage *st, const fm_image *img, const int32_t off[2],
                         const float *x, float *work, int32_t *xy, uint8_t *raw, uint8_t *out);

/* The model's landmarks projected for motion x (uv: 2 * n_landmarks pixels at
 * the training image size; NaN behind the camera). work: n_landmarks * 3. */
void fmt_project_landmarks(const fmt_model *m, const float *x, float *work, float *uv);
/* jac (2 n_landmarks x dim, row-major) = d(projected landmark px) / d(x_d)
 * at motion x0, by central differences (coefficients 0.02, quaternion 0.002
 * renormalized, translation 0.05 cm); a landmark that does not project
 * gives 0. Returns 0 when out of memory. */
int fmt__landmark_jacobian_at(const fmt_model *m, const float *x0, double *jac);

/*
 * The float reference cascade (the inner loop of Algorithm 2 for one initial
 * guess): x (n_expr + 7, updated in place) passes every stage and fern of m
 * with float bin outputs; coefficients are clamped to [0, 1] after every
 * fern and the quaternion renormalized after every stage, as in training. Returns FM_OK,
 * FM_E_ARG or FM_E_NOMEM.
 */
fm_status fmt_regress_apply(const fmt_model *m, const fm_image *img, float *x);

/* ---- internals shared by the trainer's files (not a stable API) ---- */

/* A splitmix64 stream. Every random decision draws from a stream named by
 * (seed, purpose, index), never from a stream shared across threads. */
typedef struct fmt__rng {
    uint64_t s;
} fmt__rng;
void fmt__rng_seed(fmt__rng *r, uint64_t seed, uint64_t purpose, uint64_t index);
uint64_t fmt__rng_u64(fmt__rng *r);
double fmt__rng_uniform(fmt__rng *r); /* [0, 1) */
double fmt__rng_normal(fmt__rng *r);  /* N(0, 1) */
/* The normal fmt__rng_normal draws from its next two outputs a, b (Box-Muller). */
double fmt__rng_normal_of(uint64_t a, uint64_t b);
/* lround(x) clamped to [0, 255]: below 0.5 lround gives at most 0, from
 * 255.5 at least 256; in between truncation is the floor and x minus it is
 * exact, so a fraction >= 0.5 rounds up (half away from zero, as lround). */
uint8_t fmt__round_gray(double x);
/* The pixel noise of training (regress_noise.c): for p < n in order,
 * v[p] = fmt__round_gray(v[p] + sigma * fmt__rng_normal(r)), exactly, for
 * finite sigma >= 0; fast (a vectorized approximation decides every rounding
 * it can prove, the exact formula the rest). */
void fmt__noise_add(fmt__rng *r, double sigma, uint8_t *v, int n);
/* The approximation of fmt__rng_normal_of that fmt__noise_add uses (tests). */
double fmt__noise_normal_approx(uint64_t a, uint64_t b);
int fmt__rng_int(fmt__rng *r, int n); /* [0, n), n >= 1 */


/* The training tuples of §2.2: sample j trains on image shot[j] toward
 * setup_x[shot[j]] from the initial guess (expression of setup shot
 * expr_src[j], rotation of rot_src[j], translation trans[j]). */
typedef struct fmt__train_set {
    int n;
    uint16_t *shot;
    uint16_t *expr_src;
    uint16_t *rot_src;
    float *trans; /* n * 3, cm, the full translation T_i^s + Delta_ij */
    /* n: 0 = the shot's own image, 1 .. n_relit = its relit copy k - 1,
     * n_relit + 1 .. n_relit + n_reexpr = its re-expressed copy
     * k - 1 - n_relit (whose motion is the target) */
    uint8_t *light;
    int n_relit;    /* of the input, as the set was built */
    /* NULL, or n * 4: the window x0, y0, x1, y1 (pixels, x1 and y1
     * exclusive) of the image sample j sees, the rest cut off
     * (fmt_train_params crop_share); the whole image when x0 = y0 = 0,
     * x1 = image_w, y1 = image_h */
    int16_t *crop;
} fmt__train_set;

/* Build the augmented set (per image: grid, then the other rotations, then
 * the other expressions). FM_OK or FM_E_NOMEM / FM_E_ARG (set left empty). */
fm_status fmt__augment(const fmt_train_input *in, const fmt_train_params *p, fmt__train_set *out);
void fmt__train_set_free(fmt__train_set *s);
/* The image sample j of s trains on. */
const fm_image *fmt__train_set_image(const fmt_train_input *in, const fmt__train_set *s, int j);
/* The part of sample j's image it sees (fmt__train_set crop): *view is
 * fmt__train_set_image cut to the window, and a point at fixed-point
 * coordinates (x, y) of the whole image is at (x - off[0], y - off[1]) in
 * the view, so the sampler clamps to the window's border as it does to the
 * camera's. */
void fmt__train_set_view(const fmt_train_input *in, const fmt__train_set *s, int j, fm_image *view,
                         int32_t off[2]);
/* The convex hull of n points (x, y pairs, sorted in place) by the monotone
 * chain: its corners into hull (room for 2 n points), each turn from one to
 * the next positive; the corner count, 0 for fewer than 3. */
int fmt__convex_hull(float *pts, int n, float *hull);
/* 1 when (x, y) is inside fmt__convex_hull's hull of n corners or on its
 * boundary. */
int fmt__inside_hull(const float *hull, int n, float x, float y);
/* The bounding box (x0, y0, x1, y1) of the finite ones of n 2D points uv
 * (x, y pairs); returns how many there are (0: box left as it was). */
int fmt__box_of_points(const float *uv, int n, float box[4]);
/* Every shot's landmark box at its fitted motion (fmt__box_of_points of the
 * projected landmarks; the whole image for a shot none of them projects
 * in): n_shots * 4 floats, malloc'd (the caller frees), NULL out of memory. */
float *fmt__shot_boxes(const fmt_train_input *in);
/* A frame-border window for a face in box on a W x H image (W, H >= 2) into
 * c (x0, y0, x1, y1; x1, y1 exclusive): with probability share one side, or
 * two adjacent ones, cut at a line 0-45 % of the way across the box; else
 * the whole image. Always the same number of draws from r. */
void fmt__draw_crop(fmt__rng *r, double share, const float box[4], int W, int H, int16_t c[4]);
/* img cut to the window c (inside img): *view, and off, the fixed-point
 * offset to subtract from whole-image sample coordinates. */
void fmt__crop_view(const fm_image *img, const int16_t c[4], fm_image *view, int32_t off[2]);
/* Fixed-point sample coordinates xy (n points) of the whole image into the
 * window's: minus off. */
void fmt__to_window(int32_t *xy, int n, const int32_t off[2]);
/* The target row of sample j in a table of (1 + n_reexpr) * n_shots motions:
 * rows 0 .. n_shots - 1 the setup motions, then the re-expressed copies'
 * motions in the input's order. */
int fmt__train_set_target(const fmt_train_input *in, const fmt__train_set *s, int j);
/* Fill x (dim floats) with the initial guess of sample j. */
void fmt__train_set_init_x(const fmt__train_set *s, const float *setup_x, int n_expr, int j,
                           float *x);

/* x += d, then clamp the coefficients to [0, 1]: the per-fern update of
 * training and of the reference cascade alike (and of the runtime). The
 * quaternion is renormalized (fm__quat_normalize) at the end of each stage. */
void fmt__apply_delta(float *x, const float *d, int n_expr);
/* n bilinear samples at xy (fixed point) in appearance mode (runtime/sample.h
 * FM_APPEARANCE_*) into out, as the runtime's stages read them; raw: n bytes
 * of scratch for the modes that need it. */
void fmt__sample_normalized(const fm_image *img, const int32_t *xy, int n, int mode, uint8_t *raw,
                            uint8_t *out);

/* Blob faces (regress_blob.c): synthetic test images with exact ground
 * truth, for the trainer's tests and benchmark. */
typedef struct fmt__blob_face {
    int n_landmarks, n_expr;
    float *b0;     /* n_landmarks * 3 */
    float *deltas; /* n_expr * n_landmarks * 3 */
    float *amp;    /* n_landmarks dot intensities */
} fmt__blob_face;
/* A deterministic blob face for the seed. FM_OK, FM_E_ARG or FM_E_NOMEM. */
fm_status fmt__blob_face_make(fmt__blob_face *f, int n_landmarks, int n_expr, uint32_t seed);
void fmt__blob_face_free(fmt__blob_face *f);
/* The projected landmarks (uv: 2 * n_landmarks) at motion x; returns 0 if a
 * point is behind the camera (its uv is then -1e4). */
int fmt__blob_landmarks(const fmt__blob_face *f, const float *x, float focal, int w, int h,
                        float *uv);
/* The w x h gray image (stride w) of the face at motion x; the intensities
 * are mapped by gain * v + offset (a lighting change). */
void fmt__blob_render(const fmt__blob_face *f, const float *x, float focal, int w, int h,
                      float gain, float offset, uint8_t *img);

#endif /* FM_TRAINER_TRAIN_H */
