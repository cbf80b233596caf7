/*
 * render.h - offscreen OSMesa rendering of an fmf_face (libfmrender.a), used
 * by fmsynth to make setup images and test videos with exact ground truth.
 *
 * The projection matches the project camera of fm.h exactly: focal f in
 * pixels, principal point ((W-1)/2, (H-1)/2), (0,0) the centre of the
 * top-left pixel, OpenGL camera looking down -Z. A surface point p (camera
 * coordinates) appears at the pixel fm__project() gives for p; the symmetric
 * frustum that does this is derived in render.c (fmr__frustum).
 *
 * Output images are packed RGB, 3 bytes per pixel, row 0 at the top.
 * Rendering is deterministic: the same inputs and seed give the same bytes.
 *
 * Threads: one renderer per thread at a time (an OSMesa context is bound to
 * the calling thread while it renders). Never create a renderer in a Check
 * runner's parent process before srunner_run_all (forked tests then hang).
 */
#ifndef FM_RENDER_H
#define FM_RENDER_H

#include <stddef.h>
#include <stdint.h>

#include "face/face.h"
#include "fm.h"

#define FMR_MAX_LIGHTS 3
#define FMR_NAME_MAX 32

/* --- seeded PRNG (deterministic across platforms) ------------------------ */

typedef struct fmr_rng {
    uint64_t s;
} fmr_rng;

void fmr_rng_seed(fmr_rng *r, uint64_t seed);
uint64_t fmr_rng_u64(fmr_rng *r);
/* Uniform in [0, 1). */
double fmr_rng_uniform(fmr_rng *r);
/* Standard normal (Box-Muller, no cached second value, so the stream is a
 * pure function of the number of calls). */
double fmr_rng_normal(fmr_rng *r);

/* --- lighting and camera presets ----------------------------------------- */

typedef struct fmr_light {
    float dir[3]; /* unit direction TOWARDS the light, camera coordinates */
    float rgb[3]; /* colour times intensity (1 = full white) */
} fmr_light;

typedef struct fmr_lighting {
    char name[FMR_NAME_MAX];
    float ambient[3];  /* ambient colour times intensity */
    int n_lights;      /* 0..FMR_MAX_LIGHTS */
    fmr_light lights[FMR_MAX_LIGHTS];
    float specular;    /* strength of a Blinn-Phong highlight of the key light (0 = none) */
    int shadows;       /* 1: cast shadows of light 0 on the face (self-shadowing) */
    float bg_level;    /* brightness of the background before the camera (1 = as drawn) */
    /* The camera, applied in software after readback, in this order:
     * v = 255 * (gain * wb[c] * v/255)^(1/gamma) + N(0, noise_sigma), clamped. */
    float gain;
    float wb[3];       /* white-balance multipliers, R G B */
    float gamma;       /* 1 = linear */
    float noise_sigma; /* sensor noise, in 8-bit levels */
    float blur_sigma;  /* Gaussian blur of the image in pixels (0 = none), like a soft lens */
} fmr_lighting;

/* The preset names, NULL-terminated: "office", "outdoor", "dim", "side",
 * "backlight", "warm_dim", "sun_harsh". The first three are the paper's
 * setup environments (Fig. 3); the others are for unseen-lighting tests
 * (Table 4). */
extern const char *const fmr_lighting_names[];
/* Fill *out with the named preset; FM_OK or FM_E_ARG for an unknown name. */
fm_status fmr_lighting_preset(const char *name, fmr_lighting *out);

/* --- backgrounds --------------------------------------------------------- */

typedef enum fmr_background_kind {
    FMR_BG_PLAIN = 0,     /* one smooth colour gradient */
    FMR_BG_TEXTURED = 1,  /* a wallpaper-like noise texture */
    FMR_BG_CLUTTERED = 2  /* many random shapes: boxes, discs, stripes, "shelves" */
} fmr_background_kind;

/* Parse "plain" / "textured" / "cluttered"; -1 when unknown. */
int fmr_background_parse(const char *name);

/* --- the renderer -------------------------------------------------------- */

typedef struct fmr_renderer fmr_renderer;

/* What to draw: the face at weights w_id (n_id floats, NULL = zeros) and w_ex
 * (n_expr floats, NULL = zeros), posed by p_cam = R(rot) p_model + trans. */
typedef struct fmr_view {
    float focal; /* pixels */
    const float *w_id;
    const float *w_ex;
    float rot[4];   /* w, x, y, z */
    float trans[3]; /* cm; z < 0 in front of the camera */
} fmr_view;

/* A renderer of width x height images (1..4096 each). The face is borrowed
 * (must outlive the renderer) and must have a triangle mesh (n_tris > 0).
 * Colours come from the texture if the face has one (modulated by vertex
 * colours if it also has them), else from vert_rgb, else a skin tone.
 * Returns FM_OK, FM_E_ARG, FM_E_UNSUPPORTED (no mesh) or FM_E_NOMEM / FM_E_IO
 * (OSMesa failure), with a message in err. */
fm_status fmr_create(fmr_renderer **out, const fmf_face *face, int width, int height, char *err,
                     size_t err_size);
void fmr_destroy(fmr_renderer *r);

/* Choose the background drawn behind the face (default: plain, seed 0). */
fm_status fmr_set_background(fmr_renderer *r, fmr_background_kind kind, uint32_t seed);

/* Render one frame into rgb (width * height * 3 bytes): background, lit face,
 * then the camera effects of the lighting (noise from noise_seed). */
fm_status fmr_render(fmr_renderer *r, const fmr_view *view, const fmr_lighting *light,
                     uint32_t noise_seed, uint8_t *rgb);

/* The key-colour pass: black background, the face in black (it occludes), and
 * one unlit camera-facing square of size_px pixels per landmark, centred on
 * the landmark surface point, painted in fmr_key_colour(k). No camera effects.
 * Landmarks hidden behind the face are not painted; paint (NULL = all) selects
 * the landmarks to draw (paint[k] != 0), so close ones can go in separate
 * passes. A square of width n + 0.5 px covers pixels whose centroid is within
 * 0.25 px of its centre on each axis. */
fm_status fmr_render_keys(fmr_renderer *r, const fmr_view *view, float size_px,
                          const uint8_t *paint, uint8_t *rgb);
/* The unique colour of landmark k (0 <= k < 4096) in the key pass; never black. */
void fmr_key_colour(int k, uint8_t rgb[3]);

/* Ground truth: the landmarks of the view projected with fm__project
 * (n_landmarks * 2 floats, x then y, image coordinates). Points behind the
 * camera get NaN. The projection is written whether or not the landmark is
 * visible (a landmark may be self-occluded at large yaw). Returns the number
 * of landmarks in front of the camera. Needs no OpenGL. */
int fmr_project_landmarks(const fmf_face *face, const fmr_view *view, int width, int height,
                          float *uv);

/* Ground truth of the silhouette landmarks as a labeller clicks them, on the
 * outline of the face: each landmark flagged silhouette whose uv (from
 * fmr_project_landmarks) is finite moves along the image ray from the face
 * centre (the projection of the mean landmark point) through it to the
 * outermost crossing of the occluding contour: the mesh edges between a
 * triangle facing the camera and one facing away, of which only edges whose
 * two vertices lie within radius_cm of the landmark's posed surface point
 * count (so an ear is not taken for the jaw). A landmark whose ray crosses no
 * such edge keeps its point; the others are not touched. Returns the number
 * of landmarks moved, -1 on a bad argument or out of memory. Needs no
 * OpenGL. */
int fmr_project_contour(const fmf_face *face, const fmr_view *view, int width, int height, float radius_cm,
                        float *uv);
/* Which landmarks the last fmr_render() of this view shows (not after
 * fmr_render_keys, whose squares are in the depth buffer): vis[k] = 1 when landmark k projects inside the image and no surface
 * lies in front of it (a depth-buffer test at its pixel, 3x3 neighbourhood,
 * 0.3 cm tolerance), else 0. Call it right after rendering the same view.
 * n_landmarks bytes. */
fm_status fmr_visibility(fmr_renderer *r, const fmr_view *view, uint8_t *vis);

/* BT.601 luma of packed RGB (n pixels) into gray (n bytes). */
void fmr_rgb_to_gray(const uint8_t *rgb, size_t n, uint8_t *gray);

/* The camera effects alone, in place on packed RGB (exposed for tests). */
void fmr_camera_effects(uint8_t *rgb, int width, int height, const fmr_lighting *light,
                        uint32_t noise_seed);

#endif /* FM_RENDER_H */
