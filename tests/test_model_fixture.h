/* test_model_fixture.h - a small synthetic fmt_model for the model and
 * tracker suites (test_model*.c): a flat 3D "face" of n_landmarks points
 * 60 cm in front of the camera, random sample points and ferns. */
#ifndef TEST_MODEL_FIXTURE_H
#define TEST_MODEL_FIXTURE_H

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <math.h>

#include "runtime/geometry.h"
#include "trainer/model.h"

static unsigned fx_rng = 1;
static inline float fx_rand(void) /* uniform [0, 1) */
{
    fx_rng = fx_rng * 1664525u + 1013904223u;
    return (float)(fx_rng >> 8) / 16777216.0f;
}

typedef struct {
    int n_expr, n_landmarks, n_setup, n_stages, n_points, n_ferns, depth;
    float bin_amp; /* bins uniform in +-bin_amp (translation/expr units) */
} fx_params;

static inline void fx_default(fx_params *p)
{
    p->n_expr = 3;
    p->n_landmarks = 12;
    p->n_setup = 4;
    p->n_stages = 2;
    p->n_points = 24;
    p->n_ferns = 6;
    p->depth = 3;
    p->bin_amp = 0.05f;
}

static inline void fx_build(fmt_model *m, const fx_params *p, unsigned seed)
{
    fx_rng = seed;
    fmt_model_init(m);
    int ne = p->n_expr, nl = p->n_landmarks, dim = fmt_dim(ne);
    m->n_expr = ne;
    m->n_landmarks = nl;
    m->focal = 600.0f;
    m->image_w = 320;
    m->image_h = 240;
    m->expr_names = calloc((size_t)ne + 1, sizeof *m->expr_names);
    for (int e = 0; e < ne; e++)
        snprintf(m->expr_names[e], FMT_NAME_MAX, "expr_%d", e);
    m->b0 = calloc((size_t)nl * 3, sizeof(float));
    m->deltas = calloc((size_t)nl * 3 * (size_t)ne + 1, sizeof(float));
    for (int k = 0; k < nl; k++) { /* a ring of points, radius 6 cm, z bulge */
        float a = 6.2831853f * (float)k / (float)nl;
        m->b0[3 * k] = 6.0f * cosf(a);
        m->b0[3 * k + 1] = 7.0f * sinf(a);
        m->b0[3 * k + 2] = 2.0f * fx_rand();
    }
    for (int i = 0; i < nl * 3 * ne; i++)
        m->deltas[i] = (fx_rand() - 0.5f) * 1.0f;
    m->n_setup = p->n_setup;
    m->setup_x = calloc((size_t)p->n_setup * (size_t)dim, sizeof(float));
    for (int s = 0; s < p->n_setup; s++) {
        float *x = m->setup_x + (size_t)s * (size_t)dim;
        for (int e = 0; e < ne; e++)
            x[e] = fx_rand();
        float ax[3] = {fx_rand() - 0.5f, fx_rand() - 0.5f, fx_rand() - 0.5f};
        fm__quat_from_axis_angle(ax, 0.3f * fx_rand(), x + ne);
        x[ne + 4] = 2.0f * (fx_rand() - 0.5f);
        x[ne + 5] = 2.0f * (fx_rand() - 0.5f);
        x[ne + 6] = -60.0f + 4.0f * (fx_rand() - 0.5f);
    }
    /* augmentation pairs of §2.2 (with repeats: the writer dedupes) */
    int na = p->n_setup * p->n_setup * 2;
    m->n_aug = na;
    m->aug_expr_src = calloc((size_t)na, sizeof(uint16_t));
    m->aug_rot_src = calloc((size_t)na, sizeof(uint16_t));
    m->aug_trans = calloc((size_t)na * 3, sizeof(float));
    for (int i = 0; i < na; i++) {
        m->aug_expr_src[i] = (uint16_t)((i / 2) / p->n_setup);
        m->aug_rot_src[i] = (uint16_t)((i / 2) % p->n_setup);
    }
    m->fern_depth = p->depth;
    m->n_stages = p->n_stages;
    m->hist_norm = 1;
    m->stages = calloc((size_t)p->n_stages, sizeof(fmt_stage));
    for (int t = 0; t < p->n_stages; t++) {
        fmt_stage *s = &m->stages[t];
        s->n_points = p->n_points;
        s->point_landmark = calloc((size_t)p->n_points, sizeof(int32_t));
        s->point_offset = calloc((size_t)p->n_points * 3, sizeof(float));
        for (int q = 0; q < p->n_points; q++) {
            s->point_landmark[q] = (int32_t)(fx_rand() * (float)nl) % nl;
            for (int c = 0; c < 3; c++)
                s->point_offset[3 * q + c] = (fx_rand() - 0.5f) * 2.0f;
        }
        s->n_ferns = p->n_ferns;
        s->ferns = calloc((size_t)p->n_ferns, sizeof(fmt_fern));
        for (int k = 0; k < p->n_ferns; k++) {
            fmt_fern *f = &s->ferns[k];
            for (int j = 0; j < p->depth; j++) {
                f->pair_a[j] = (uint16_t)((int)(fx_rand() * (float)p->n_points) % p->n_points);
                f->pair_b[j] = (uint16_t)((int)(fx_rand() * (float)p->n_points) % p->n_points);
                f->thresh[j] = (int16_t)((fx_rand() - 0.5f) * 60.0f);
            }
            size_t nb = ((size_t)1 << p->depth) * (size_t)dim;
            f->bins = calloc(nb, sizeof(float));
            /* later ferns smaller, as boosting gives */
            float amp = p->bin_amp / (1.0f + (float)k);
            for (size_t i = 0; i < nb; i++) {
                int d = (int)(i % (size_t)dim);
                float a = d >= ne && d < ne + 4 ? amp * 0.05f : amp; /* quaternion: small */
                f->bins[i] = (fx_rand() - 0.5f) * 2.0f * a;
            }
        }
    }
}

/* The tracking test model: 4 expressions, 16 landmarks, 5 setup shots,
 * T = 3 stages of 20 depth-4 ferns on 60 points. */
static inline void fx_tracking_model(fmt_model *m, unsigned seed)
{
    fx_params p;
    fx_default(&p);
    p.n_expr = 4;
    p.n_landmarks = 16;
    p.n_setup = 5;
    p.n_stages = 3;
    p.n_points = 60;
    p.n_ferns = 20;
    p.depth = 4;
    p.bin_amp = 0.1f;
    fx_build(m, &p, seed);
}

/* Smooth random blobs (a sum of six sinusoids around gray 128) shifted by
 * (dx, dy) pixels into a w x h image with the given stride: a texture the
 * fixture's random ferns respond to, and that moves when shifted. */
static inline void fx_texture(uint8_t *img, int w, int h, int stride, unsigned seed, float dx, float dy)
{
    fx_rng = seed;
    float a[6], b[6], c[6];
    for (int i = 0; i < 6; i++) {
        a[i] = 0.01f + 0.08f * fx_rand();
        b[i] = 0.01f + 0.08f * fx_rand();
        c[i] = 6.28f * fx_rand();
    }
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++) {
            float v = 128;
            for (int i = 0; i < 6; i++)
                v += 20.0f * sinf(a[i] * ((float)x - dx) + b[i] * ((float)y - dy) + c[i]);
            img[(size_t)y * (size_t)stride + (size_t)x] = (uint8_t)(v < 0 ? 0 : (v > 255 ? 255 : v));
        }
}

/* A hand model: one setup shot, 1-feature ferns whose threshold -300 is below
 * every feature (bin 1 always), T = 2 stages of 3 ferns. */
static inline void fx_hand_model(fmt_model *m)
{
    fx_params p;
    fx_default(&p);
    p.n_expr = 2;
    p.n_landmarks = 8;
    p.n_setup = 1;
    p.n_stages = 2;
    p.n_points = 4;
    p.n_ferns = 3;
    p.depth = 1;
    fx_build(m, &p, 21);
    float *x = m->setup_x;
    x[0] = 0.2f;
    x[1] = 0.5f;
    x[2] = 1;
    x[3] = x[4] = x[5] = 0;
    x[6] = 0;
    x[7] = 0;
    x[8] = -60;
    const int dim = 9;
    for (int t = 0; t < 2; t++)
        for (int k = 0; k < 3; k++) {
            fmt_fern *f = &m->stages[t].ferns[k];
            f->thresh[0] = -300;
            float *b1 = f->bins + dim;
            for (int d = 0; d < dim; d++)
                b1[d] = 0;
            b1[0] = 0.1f;
            b1[1] = k < 2 ? 0.4f : -0.3f; /* 0.5 -> 0.9 -> 1 (clamped) -> 0.7 */
            b1[6] = 0.2f;                /* translation x */
            for (int d = 0; d < dim; d++)
                f->bins[d] = -b1[d];      /* bin 0: never taken */
        }
}

/* fixtures/runtime/hand-model.bin is fx_hand_model serialized with 8-bit
 * bins (checked by test_model.c; FM_UPDATE_FIXTURES=1 rewrites it), so the
 * runtime-only suite test_rt_track.c can run it on any target. */
#define FX_HAND_MODEL_PATH "fixtures/runtime/hand-model.bin"

#endif /* TEST_MODEL_FIXTURE_H */
