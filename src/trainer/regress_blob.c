/*
 * regress_blob.c - "blob faces": synthetic images with exact ground truth for
 * the trainer's tests and benchmark (before, or without, the OSMesa renders).
 * A blob face is a set of 3D landmarks on a face-sized dome with smooth
 * random expression blendshapes; its image for a motion x is the projected
 * landmarks splatted as soft Gaussian dots of different intensities (size
 * proportional to focal / depth) over a broad face-shaped glow, on a
 * textured background. The appearance therefore depends on every part of x.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "runtime/geometry.h"
#include "train.h"

static uint32_t blob_lcg(uint32_t *s)
{
    *s = *s * 1664525u + 1013904223u;
    return *s >> 8;
}

static float blob_rand(uint32_t *s, float lo, float hi)
{
    return lo + (hi - lo) * (float)(blob_lcg(s) & 0xffff) / 65535.0f;
}

void fmt__blob_face_free(fmt__blob_face *f)
{
    free(f->b0);
    free(f->deltas);
    free(f->amp);
    memset(f, 0, sizeof *f);
}

fm_status fmt__blob_face_make(fmt__blob_face *f, int n_landmarks, int n_expr, uint32_t seed)
{
    memset(f, 0, sizeof *f);
    if (n_landmarks < 4 || n_landmarks > FM_MAX_LANDMARKS || n_expr < 0 || n_expr > FM_MAX_EXPR)
        return FM_E_ARG;
    const int L = n_landmarks;
    f->n_landmarks = L;
    f->n_expr = n_expr;
    f->b0 = malloc((size_t)L * 3 * sizeof *f->b0);
    f->deltas = calloc((size_t)(n_expr > 0 ? n_expr : 1) * L * 3, sizeof *f->deltas);
    f->amp = malloc((size_t)L * sizeof *f->amp);
    if (!f->b0 || !f->deltas || !f->amp) {
        fmt__blob_face_free(f);
        return FM_E_NOMEM;
    }
    uint32_t s = seed * 2654435761u + 12345u;
    /* Landmarks on two rings (contour and inner features), jittered, on a
     * dome of 4 cm; about 13 x 14 cm. */
    for (int k = 0; k < L; k++) {
        float a = 6.2831853f * (float)k / (float)L, r = k % 2 ? 6.0f : 3.5f;
        float x = r * cosf(a) * 1.05f + blob_rand(&s, -0.6f, 0.6f);
        float y = r * sinf(a) * 1.15f + blob_rand(&s, -0.6f, 0.6f);
        f->b0[3 * k] = x;
        f->b0[3 * k + 1] = y;
        f->b0[3 * k + 2] = 4.0f * (1.0f - (x * x + y * y) / 60.0f);
        f->amp[k] = (k % 3 == 0 ? -90.0f : 110.0f) * blob_rand(&s, 0.7f, 1.0f);
    }
    /* Expression e moves the landmarks near a random centre by up to ~1.5 cm
     * in a random in-plane direction, with a Gaussian falloff. */
    for (int e = 0; e < n_expr; e++) {
        const int c = (int)(blob_lcg(&s) % (uint32_t)L);
        const float dir = blob_rand(&s, 0.0f, 6.2831853f), mag = blob_rand(&s, 0.8f, 1.5f);
        const float rad = blob_rand(&s, 2.0f, 4.0f);
        for (int k = 0; k < L; k++) {
            float dx = f->b0[3 * k] - f->b0[3 * c], dy = f->b0[3 * k + 1] - f->b0[3 * c + 1];
            float g = mag * expf(-(dx * dx + dy * dy) / (2.0f * rad * rad));
            float *d = f->deltas + ((size_t)e * L + k) * 3;
            d[0] = g * cosf(dir);
            d[1] = g * sinf(dir);
            d[2] = 0.0f;
        }
    }
    return FM_OK;
}

int fmt__blob_landmarks(const fmt__blob_face *f, const float *x, float focal, int w, int h,
                        float *uv)
{
    const int L = f->n_landmarks, ne = f->n_expr;
    float pts[3 * FM_MAX_LANDMARKS];
    fm__blend_points(f->b0, f->deltas, ne, L, x, pts);
    fm__camera cam;
    fm__camera_init(&cam, focal, w, h);
    fm__rigid rg;
    memcpy(rg.rot, x + ne, sizeof rg.rot);
    memcpy(rg.trans, x + ne + 4, sizeof rg.trans);
    int ok = 1;
    for (int k = 0; k < L; k++) {
        float c[3];
        fm__rigid_apply(&rg, pts + 3 * k, c);
        if (!fm__project(&cam, c, uv + 2 * k)) {
            uv[2 * k] = uv[2 * k + 1] = -1e4f;
            ok = 0;
        }
    }
    return ok;
}

void fmt__blob_render(const fmt__blob_face *f, const float *x, float focal, int w, int h,
                      float gain, float offset, uint8_t *img)
{
    const int L = f->n_landmarks, ne = f->n_expr;
    float uv[2 * FM_MAX_LANDMARKS];
    fmt__blob_landmarks(f, x, focal, w, h, uv);
    float cx = 0, cy = 0;
    for (int k = 0; k < L; k++) {
        cx += uv[2 * k] / (float)L;
        cy += uv[2 * k + 1] / (float)L;
    }
    const float depth = x[ne + 6] < -1.0f ? -x[ne + 6] : 1.0f;
    const float sig = 0.9f * focal / depth, big = 7.0f * focal / depth;
    const float sx = 0.31f * 160.0f / (float)w, sy = 0.23f * 160.0f / (float)w;
    float *acc = malloc((size_t)w * h * sizeof *acc);
    if (!acc) {
        memset(img, 0, (size_t)w * h);
        return;
    }
    for (int v = 0; v < h; v++)
        for (int u = 0; u < w; u++) {
            float dx = (float)u - cx, dy = (float)v - cy;
            acc[(size_t)v * w + u] = 70.0f + 18.0f * sinf(sx * (float)u) * cosf(sy * (float)v) +
                                     45.0f * expf(-(dx * dx + dy * dy) / (2.0f * big * big));
        }
    const int rad = (int)ceilf(4.0f * sig);
    for (int k = 0; k < L; k++) {
        const int u0 = (int)floorf(uv[2 * k]), v0 = (int)floorf(uv[2 * k + 1]);
        for (int v = v0 - rad; v <= v0 + rad + 1; v++)
            for (int u = u0 - rad; u <= u0 + rad + 1; u++) {
                if (u < 0 || v < 0 || u >= w || v >= h)
                    continue;
                float ex = (float)u - uv[2 * k], ey = (float)v - uv[2 * k + 1];
                acc[(size_t)v * w + u] += f->amp[k] * expf(-(ex * ex + ey * ey) / (2 * sig * sig));
            }
    }
    for (size_t i = 0; i < (size_t)w * h; i++) {
        float val = gain * acc[i] + offset;
        img[i] = (uint8_t)(val < 0 ? 0 : (val > 255 ? 255 : val + 0.5f));
    }
    free(acc);
}
