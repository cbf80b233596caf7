/*
 * relight.h - relighting augmentation of the setup shots (docs/training.md,
 * "Relighting"). The fit knows every shot's 3D mesh, pose and the camera, so
 * a setup image can be re-shaded under a light it was not taken in: the
 * fitted mesh's normals are rasterized per pixel, the original shading is
 * estimated from the image (first-order spherical harmonics over the face,
 * constant albedo, inside the landmarks when the mesh has them, without the
 * mesh's own cast shadows along the fitted light), and the image is
 * multiplied by the ratio
 * shading(new light) / shading(estimated original light). The new lights are
 * random directional lights (hard side light, light from below or behind,
 * dim faces) with cast shadows of the fitted mesh, face and background gains,
 * a gamma and sensor noise, so that one captured lighting trains a
 * multi-lighting model.
 *
 * Float, heap-allocated, trainer side only. Deterministic: the output depends
 * only on the input and the seed, not on the thread count.
 */
#ifndef FM_TRAINER_RELIGHT_H
#define FM_TRAINER_RELIGHT_H

#include <stddef.h>
#include <stdint.h>

#include "fm.h"

/* The user's mesh as the fit leaves it (fmt_fit_result B0 / deltas) and its
 * triangles (fmf_face tris, counter-clockwise seen from outside). */
typedef struct fmt_relight_mesh {
    int n_verts, n_tris, n_expr;
    const float *B0;     /* n_verts * 3, cm */
    const float *deltas; /* n_expr blocks of n_verts * 3 */
    const int32_t *tris; /* n_tris * 3 vertex indices */
    /* Optional (n_landmarks 0: none): the landmarks' blendshapes in the layout
     * of B0 / deltas (fmt_fit_result lm_b0 / lm_deltas). With them the
     * original shading of a shot is fitted on the face inside the convex hull
     * of its projected landmarks only (docs/training.md, "Relighting"). */
    int n_landmarks;
    const float *lm_b0;     /* n_landmarks * 3, cm */
    const float *lm_deltas; /* n_expr blocks of n_landmarks * 3 */
} fmt_relight_mesh;

/* One new lighting. Directions are camera coordinates towards the light
 * (+X image right, +Y up, +Z towards the camera). */
typedef struct fmt_light {
    float dir[3];    /* unit */
    float ambient;   /* ambient share of the new shading, [0, 1] */
    float face_gain; /* mean brightness of the face relative to the original */
    float bg_gain;   /* the background (everything off the mesh) times this */
    float gamma;     /* out = 255 (in / 255)^gamma after the gains */
    float noise;     /* Gaussian sensor noise, gray levels */
    int shadows;     /* 1: cast shadows of the mesh along dir */
    /* Falloff k >= 0 (0: none): the whole image also times
     * exp(k (p - c) . l / w), p a pixel, c the centre and w the width of the
     * projected mesh, l = (dir x, -dir y) the light's direction in the image
     * (not normalized: a light near the camera axis falls off little), the
     * exponent clamped to +-ln 8. A lamp near the head, an area light or a
     * window lights the side towards it more, smoothly across face, hair and
     * background alike, which the directional shading does not model
     * (docs/training.md, "Light falloff"). */
    float falloff;
} fmt_light;

/* A random light of the augmentation's distribution, from (seed, index);
 * falloff 0 (fmt_relight_shots_near draws it). */
void fmt_light_random(uint64_t seed, uint64_t index, fmt_light *L);

/* Copies near a light seen in the user's room (fmtrain --room-video): the
 * direction uniform in a cap of this many degrees around it, the ambient
 * times a log-uniform factor in [LO, HI]. Chosen on fmsynth's development
 * videos with the true light (docs/training.md, "Copies near the room's
 * light"). */
#define FMT_NEAR_CAP_DEG 20.0f
#define FMT_NEAR_AMBIENT_LO 0.7f
#define FMT_NEAR_AMBIENT_HI 1.4f

/* fmt_light_random(seed, index) with the direction and the ambient drawn
 * near centre's instead (FMT_NEAR_*); the gains, gamma and noise stay the
 * random draw's. */
void fmt_light_near(uint64_t seed, uint64_t index, const fmt_light *centre, fmt_light *L);

/*
 * The light of a shot as the relighting reads it: the first-order fit of its
 * face pixels' gray levels, c0 + c . n over the fitted mesh's normals inside
 * its landmarks' hull (as fmt_relight_image fits the original shading), read
 * as a gain times (a + (1 - a) max(0, n . l)): est->dir = c / |c|, ambient
 * a = c0 / (c0 + |c|) clamped to [0.02, 0.95]; gains and gamma 1, shadows 1.
 * x: the shot's motion; focal in px. Returns FM_OK, FM_E_ARG, FM_E_NOMEM or
 * FM_E_NUMERIC (too few face pixels, or no shading to read).
 */
fm_status fmt_relight_estimate(const fmt_relight_mesh *mesh, const fm_image *src, const float *x, float focal,
                               fmt_light *est);

/*
 * n_light relit copies of every shot: out receives n_light * n_shots * w * h
 * bytes (a malloc'd buffer the caller frees), copy k of shot i at
 * out + (k * n_shots + i) * w * h with stride w, under light
 * fmt_light_random(seed, k * n_shots + i). images: n_shots gray w x h images;
 * x: n_shots motions (model.h layout, n_expr = mesh->n_expr); focal in px.
 * threads >= 1 (the result does not depend on it). Returns FM_OK, FM_E_ARG
 * (bad counts, sizes or triangle indices) or FM_E_NOMEM (*out NULL).
 */
fm_status fmt_relight_shots(const fmt_relight_mesh *mesh, int n_shots, const fm_image *images,
                            const float *x, float focal, int n_light, uint64_t seed, int threads,
                            uint8_t **out);

/* The same, with the first n_near_copies copies of every shot (0..n_light)
 * under lights near the n_near lights of near (copy k of shot i: near
 * light (k * n_shots + i) mod n_near, fmt_light_near), and every copy's
 * falloff uniform in [0, max_falloff] (a stream of its own: 0 changes no
 * other draw). n_near_copies 0 and max_falloff 0 is fmt_relight_shots. */
fm_status fmt_relight_shots_near(const fmt_relight_mesh *mesh, int n_shots, const fm_image *images,
                                 const float *x, float focal, int n_light, const fmt_light *near, int n_near,
                                 int n_near_copies, float max_falloff, uint64_t seed, int threads, uint8_t **out);

/*
 * One shot under one light (what fmt_relight_shots does per copy): dst is
 * src's size with stride src->width. Returns FM_OK, FM_E_ARG or FM_E_NOMEM.
 * *face_px, when not NULL, receives the number of pixels the mesh covers.
 */
fm_status fmt_relight_image(const fmt_relight_mesh *mesh, const fm_image *src, const float *x,
                            float focal, const fmt_light *L, uint64_t noise_seed, uint8_t *dst,
                            int *face_px);

/* ---- shared with reexpress.c (not a stable API) ---- */

/* 1 when mesh (counts, arrays, triangle indices) and src (a valid gray
 * image with pixel_step 1) can be rendered with focal > 0, else 0. */
int fmt__mesh_image_ok(const fmt_relight_mesh *mesh, const fm_image *src, float focal);
/* The mesh under motion x (model.h layout, n_expr = mesh->n_expr) in camera
 * space: P (n_verts * 3, cm), xy (n_verts * 2, pixels of a W x H image with
 * focal px; -1e9 behind the camera) and key (n_verts, -Z: depth). */
void fmt__pose_mesh(const fmt_relight_mesh *mesh, const float *x, float focal, int W, int H, float *P,
                    float *xy, float *key);
/* 1 when the camera-space triangle (a, b, c) faces the camera (its outward
 * normal, counter-clockwise corners, points towards the origin) and lies in
 * front of it; fn receives the unnormalized normal (b - a) x (c - a). */
int fmt__front_facing(const float *a, const float *b, const float *c, float fn[3]);
/* Rasterize the triangles whose corners are at xy (n * 2, pixels with their
 * centres at integers) with key (n, smaller wins) into W x H: zbuf (W * H,
 * set to INFINITY by the caller) keeps the winning key; tid (may be NULL) the
 * winning triangle and bary (may be NULL) the barycentrics of its corners 1
 * and 2 per pixel. keep[t] == 0 skips triangle t (keep may be NULL). */
void fmt__raster(const float *xy, const float *key, const int32_t *tris, int n_tris,
                 const uint8_t *keep, int W, int H, float *zbuf, int32_t *tid, float *bary);
/* Run fn(ctx, item) for item 0 .. n_items - 1 on up to threads threads (a
 * fixed interleaved partition: the result does not depend on the thread
 * count when the items are independent). Returns FM_OK or the status of a
 * failed item (the items after it in its part are not run). */
fm_status fmt__parallel(int n_items, int threads, fm_status (*fn)(void *ctx, int item), void *ctx);

#endif /* FM_TRAINER_RELIGHT_H */
