/*
 * render_util.c - the parts of the renderer that need no OpenGL: the seeded
 * PRNG, the lighting presets, procedural backgrounds, the software camera
 * (gain, white balance, gamma, sensor noise, blur) and ground-truth
 * projection of the landmarks.
 */
#include <math.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>

#include "render.h"
#include "render_internal.h"
#include "runtime/geometry.h"

/* --- PRNG: splitmix64 ------------------------------------------------------ */

void fmr_rng_seed(fmr_rng *r, uint64_t seed) { r->s = seed * 0x9E3779B97F4A7C15ull + 0x632BE59BD9B4E019ull; }

uint64_t fmr_rng_u64(fmr_rng *r)
{
    uint64_t z = (r->s += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

double fmr_rng_uniform(fmr_rng *r) { return (double)(fmr_rng_u64(r) >> 11) * (1.0 / 9007199254740992.0); }

double fmr_rng_normal(fmr_rng *r)
{
    double u1 = fmr_rng_uniform(r), u2 = fmr_rng_uniform(r);
    if (u1 < 1e-300)
        u1 = 1e-300;
    return sqrt(-2.0 * log(u1)) * cos(6.283185307179586 * u2);
}

/* --- lighting presets -------------------------------------------------------- */

const char *const fmr_lighting_names[] = {"office", "outdoor",   "dim",       "side",
                                          "backlight", "warm_dim", "sun_harsh", NULL};

static void set_light(fmr_light *l, float x, float y, float z, float r, float g, float b)
{
    float n = sqrtf(x * x + y * y + z * z);
    l->dir[0] = x / n;
    l->dir[1] = y / n;
    l->dir[2] = z / n;
    l->rgb[0] = r;
    l->rgb[1] = g;
    l->rgb[2] = b;
}

static void set_rgb(float *v, float r, float g, float b)
{
    v[0] = r;
    v[1] = g;
    v[2] = b;
}

/* Directions are in camera coordinates, towards the light: +X the image
 * right (the subject's left), +Y up, +Z towards the camera. */
fm_status fmr_lighting_preset(const char *name, fmr_lighting *o)
{
    if (!name || !o)
        return FM_E_ARG;
    memset(o, 0, sizeof *o);
    o->gain = 1.0f;
    set_rgb(o->wb, 1, 1, 1);
    o->gamma = 1.0f;
    o->bg_level = 1.0f;
    if (strcmp(name, "office") == 0) {
        /* Ceiling panels and a window: soft key from the upper left, weak fill. */
        set_rgb(o->ambient, 0.34f, 0.34f, 0.33f);
        o->n_lights = 2;
        set_light(&o->lights[0], -0.35f, 0.55f, 0.75f, 0.62f, 0.60f, 0.56f);
        set_light(&o->lights[1], 0.6f, 0.1f, 0.8f, 0.16f, 0.17f, 0.20f);
        o->specular = 0.12f;
        o->shadows = 1;
        o->noise_sigma = 2.0f;
    } else if (strcmp(name, "outdoor") == 0) {
        /* Direct sunshine from high on the right, blue sky fill. */
        set_rgb(o->ambient, 0.26f, 0.28f, 0.34f);
        o->n_lights = 2;
        set_light(&o->lights[0], 0.5f, 0.6f, 0.62f, 1.25f, 1.18f, 1.04f);
        set_light(&o->lights[1], -0.3f, 0.9f, 0.3f, 0.10f, 0.12f, 0.18f);
        o->specular = 0.28f;
        o->shadows = 1;
        o->gain = 0.92f;
        set_rgb(o->wb, 1.0f, 1.0f, 0.96f);
        o->noise_sigma = 1.5f;
        o->bg_level = 1.35f;
    } else if (strcmp(name, "dim") == 0) {
        /* A hotel room: one warm bedside lamp, high camera gain, noise, softness. */
        set_rgb(o->ambient, 0.12f, 0.10f, 0.08f);
        o->n_lights = 1;
        set_light(&o->lights[0], 0.7f, 0.25f, 0.65f, 0.36f, 0.27f, 0.17f);
        o->specular = 0.05f;
        o->shadows = 1;
        o->gain = 1.7f;
        set_rgb(o->wb, 0.95f, 1.0f, 1.15f);
        o->noise_sigma = 5.0f;
        o->blur_sigma = 0.7f;
        o->bg_level = 0.45f;
    } else if (strcmp(name, "side") == 0) {
        /* One hard light from the subject's right (image left), little fill. */
        set_rgb(o->ambient, 0.10f, 0.10f, 0.10f);
        o->n_lights = 1;
        set_light(&o->lights[0], -0.95f, 0.15f, 0.25f, 1.0f, 0.98f, 0.95f);
        o->specular = 0.2f;
        o->shadows = 1;
        o->noise_sigma = 2.5f;
        o->bg_level = 0.7f;
    } else if (strcmp(name, "backlight") == 0) {
        /* A bright window behind the head: rim light, the face underexposed. */
        set_rgb(o->ambient, 0.22f, 0.23f, 0.25f);
        o->n_lights = 2;
        set_light(&o->lights[0], 0.25f, 0.35f, -0.9f, 1.2f, 1.2f, 1.15f);
        set_light(&o->lights[1], 0.0f, 0.2f, 1.0f, 0.08f, 0.08f, 0.09f);
        o->specular = 0.0f;
        o->shadows = 0;
        o->gain = 0.85f;
        o->noise_sigma = 3.0f;
        o->bg_level = 1.9f;
    } else if (strcmp(name, "warm_dim") == 0) {
        /* Candle or tungsten light, wrong white balance, strong noise. */
        set_rgb(o->ambient, 0.16f, 0.11f, 0.06f);
        o->n_lights = 1;
        set_light(&o->lights[0], -0.3f, 0.2f, 0.93f, 0.34f, 0.22f, 0.09f);
        o->specular = 0.04f;
        o->shadows = 1;
        o->gain = 1.9f;
        set_rgb(o->wb, 1.12f, 0.96f, 0.78f);
        o->gamma = 1.25f;
        o->noise_sigma = 6.5f;
        o->blur_sigma = 0.5f;
        o->bg_level = 0.4f;
    } else if (strcmp(name, "sun_harsh") == 0) {
        /* Noon sun from above-left: deep shadows, clipped highlights. */
        set_rgb(o->ambient, 0.08f, 0.09f, 0.11f);
        o->n_lights = 1;
        set_light(&o->lights[0], -0.45f, 0.85f, 0.3f, 1.65f, 1.58f, 1.45f);
        o->specular = 0.45f;
        o->shadows = 1;
        o->gain = 1.1f;
        o->gamma = 0.85f;
        o->noise_sigma = 1.5f;
        o->bg_level = 1.6f;
    } else {
        return FM_E_ARG;
    }
    strncpy(o->name, name, FMR_NAME_MAX - 1);
    return FM_OK;
}

/* --- backgrounds ----------------------------------------------------------------- */

int fmr_background_parse(const char *name)
{
    if (!name)
        return -1;
    if (strcmp(name, "plain") == 0)
        return FMR_BG_PLAIN;
    if (strcmp(name, "textured") == 0)
        return FMR_BG_TEXTURED;
    if (strcmp(name, "cluttered") == 0)
        return FMR_BG_CLUTTERED;
    return -1;
}

static uint32_t hash3(uint32_t x, uint32_t y, uint32_t s)
{
    uint32_t h = x * 0x8da6b343u ^ y * 0xd8163841u ^ s * 0xcb1ab31fu;
    h ^= h >> 15;
    h *= 0x2c1b3c6du;
    h ^= h >> 12;
    h *= 0x297a2d39u;
    h ^= h >> 15;
    return h;
}

/* Smooth value noise in [0, 1] at (x, y) in lattice units. */
static float value_noise(float x, float y, uint32_t s)
{
    float fx = floorf(x), fy = floorf(y);
    int32_t ix = (int32_t)fx, iy = (int32_t)fy;
    float tx = x - fx, ty = y - fy;
    tx = tx * tx * (3 - 2 * tx);
    ty = ty * ty * (3 - 2 * ty);
    float v00 = (float)(hash3((uint32_t)ix, (uint32_t)iy, s) >> 8) / 16777216.0f;
    float v10 = (float)(hash3((uint32_t)(ix + 1), (uint32_t)iy, s) >> 8) / 16777216.0f;
    float v01 = (float)(hash3((uint32_t)ix, (uint32_t)(iy + 1), s) >> 8) / 16777216.0f;
    float v11 = (float)(hash3((uint32_t)(ix + 1), (uint32_t)(iy + 1), s) >> 8) / 16777216.0f;
    float a = v00 + (v10 - v00) * tx, b = v01 + (v11 - v01) * tx;
    return a + (b - a) * ty;
}

static float fbm(float x, float y, uint32_t s)
{
    float v = 0, amp = 0.5f;
    for (int o = 0; o < 4; o++) {
        v += amp * value_noise(x, y, s + (uint32_t)o * 101u);
        x *= 2.03f;
        y *= 2.03f;
        amp *= 0.5f;
    }
    return v / 0.9375f;
}

static void random_colour(fmr_rng *g, float lo, float hi, float c[3])
{
    for (int i = 0; i < 3; i++)
        c[i] = lo + (hi - lo) * (float)fmr_rng_uniform(g);
}

void fmr__make_background(uint8_t *rgb, int w, int h, fmr_background_kind kind, uint32_t seed)
{
    fmr_rng g;
    fmr_rng_seed(&g, ((uint64_t)seed << 8) ^ (uint64_t)kind ^ 0xB6u);
    float c0[3], c1[3];
    random_colour(&g, 60, 200, c0);
    random_colour(&g, 60, 200, c1);
    if (kind != FMR_BG_PLAIN) {
        /* A dark and a light colour, so the texture shows in gray too. */
        random_colour(&g, 30, 110, c0);
        random_colour(&g, 140, 235, c1);
    }
    float scale = (float)(w > h ? w : h);
    uint32_t ns = (uint32_t)fmr_rng_u64(&g);
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++) {
            float t;
            if (kind == FMR_BG_PLAIN)
                t = 0.3f + 0.4f * (float)y / (float)(h > 1 ? h - 1 : 1);
            else
                t = fbm((float)x * 24.0f / scale, (float)y * 24.0f / scale, ns);
            uint8_t *p = rgb + ((size_t)y * (size_t)w + (size_t)x) * 3;
            for (int c = 0; c < 3; c++)
                p[c] = fmr__u8(c0[c] + (c1[c] - c0[c]) * t);
        }
    if (kind != FMR_BG_CLUTTERED)
        return;
    /* Clutter: shelves (horizontal bands), boxes, discs and thin stripes. */
    int n_shapes = 60;
    for (int i = 0; i < n_shapes; i++) {
        float col[3], grey = 40 + 180 * (float)fmr_rng_uniform(&g);
        random_colour(&g, 10, 245, col);
        for (int c = 0; c < 3; c++) /* household objects are rarely saturated */
            col[c] = 0.45f * col[c] + 0.55f * grey;
        int type = (int)(fmr_rng_u64(&g) % 4);
        float cx = (float)fmr_rng_uniform(&g) * (float)w, cy = (float)fmr_rng_uniform(&g) * (float)h;
        float sx = (0.02f + 0.18f * (float)fmr_rng_uniform(&g)) * scale;
        float sy = (0.02f + 0.18f * (float)fmr_rng_uniform(&g)) * scale;
        float ang = (float)fmr_rng_uniform(&g) * 3.14159265f;
        float ca = cosf(ang), sa = sinf(ang);
        if (type == 0) { /* shelf */
            sx = scale;
            sy = 0.01f * scale + 0.02f * scale * (float)fmr_rng_uniform(&g);
            ca = 1;
            sa = 0;
        }
        int x0 = 0, x1 = w - 1, y0 = 0, y1 = h - 1;
        float rad = sqrtf(sx * sx + sy * sy);
        if (type != 0) {
            x0 = (int)(cx - rad) < 0 ? 0 : (int)(cx - rad);
            x1 = (int)(cx + rad) > w - 1 ? w - 1 : (int)(cx + rad);
            y0 = (int)(cy - rad) < 0 ? 0 : (int)(cy - rad);
            y1 = (int)(cy + rad) > h - 1 ? h - 1 : (int)(cy + rad);
        }
        for (int y = y0; y <= y1; y++)
            for (int x = x0; x <= x1; x++) {
                float dx = (float)x - cx, dy = (float)y - cy;
                float u = ca * dx + sa * dy, v = -sa * dx + ca * dy;
                int in;
                if (type == 2)
                    in = (u * u) / (sx * sx) + (v * v) / (sy * sy) <= 0.25f;
                else if (type == 3)
                    in = fabsf(v) < 0.06f * sy && fabsf(u) < sx;
                else
                    in = fabsf(u) <= 0.5f * sx && fabsf(v) <= 0.5f * sy;
                if (!in)
                    continue;
                uint8_t *p = rgb + ((size_t)y * (size_t)w + (size_t)x) * 3;
                float shade = 0.8f + 0.2f * (float)(y - y0) / (float)(y1 - y0 + 1);
                for (int c = 0; c < 3; c++)
                    p[c] = fmr__u8(col[c] * shade);
            }
    }
}

/* --- software camera ------------------------------------------------------------------ */

#define NOISE_TABLE 4096
static float noise_table[NOISE_TABLE];
static pthread_once_t noise_table_once = PTHREAD_ONCE_INIT;

/* Standard-normal quantiles at (i + 0.5) / N, by bisection on erfc: exact,
 * platform independent up to libm rounding, computed once. */
static void init_noise_table(void)
{
    for (int i = 0; i < NOISE_TABLE; i++) {
        double p = ((double)i + 0.5) / NOISE_TABLE, lo = -8, hi = 8;
        for (int it = 0; it < 60; it++) {
            double mid = 0.5 * (lo + hi);
            if (0.5 * erfc(-mid / sqrt(2.0)) < p)
                lo = mid;
            else
                hi = mid;
        }
        noise_table[i] = (float)(0.5 * (lo + hi));
    }
}

static void blur_plane(float *buf, float *tmp, int w, int h, float sigma)
{
    int rad = (int)ceilf(3 * sigma);
    if (rad < 1)
        return;
    if (rad > 15)
        rad = 15;
    float k[31], sum = 0;
    for (int i = -rad; i <= rad; i++)
        sum += k[i + rad] = expf(-(float)(i * i) / (2 * sigma * sigma));
    for (int i = 0; i < 2 * rad + 1; i++)
        k[i] /= sum;
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++) {
            float a = 0;
            for (int i = -rad; i <= rad; i++) {
                int xx = x + i < 0 ? 0 : (x + i >= w ? w - 1 : x + i);
                a += k[i + rad] * buf[(size_t)y * (size_t)w + (size_t)xx];
            }
            tmp[(size_t)y * (size_t)w + (size_t)x] = a;
        }
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++) {
            float a = 0;
            for (int i = -rad; i <= rad; i++) {
                int yy = y + i < 0 ? 0 : (y + i >= h ? h - 1 : y + i);
                a += k[i + rad] * tmp[(size_t)yy * (size_t)w + (size_t)x];
            }
            buf[(size_t)y * (size_t)w + (size_t)x] = a;
        }
}

void fmr_camera_effects(uint8_t *rgb, int width, int height, const fmr_lighting *light,
                        uint32_t noise_seed)
{
    if (!rgb || !light || width <= 0 || height <= 0)
        return;
    size_t n = (size_t)width * (size_t)height;
    float lut[3][256];
    float ig = light->gamma > 0 ? 1.0f / light->gamma : 1.0f;
    for (int c = 0; c < 3; c++)
        for (int v = 0; v < 256; v++) {
            float x = (float)v / 255.0f * light->gain * light->wb[c];
            if (x > 1)
                x = 1;
            lut[c][v] = 255.0f * (ig == 1.0f ? x : powf(x, ig));
        }
    if (light->blur_sigma > 0.05f) {
        float *plane = malloc(n * sizeof *plane), *tmp = malloc(n * sizeof *tmp);
        if (plane && tmp)
            for (int c = 0; c < 3; c++) {
                for (size_t i = 0; i < n; i++)
                    plane[i] = (float)rgb[i * 3 + (size_t)c];
                blur_plane(plane, tmp, width, height, light->blur_sigma);
                for (size_t i = 0; i < n; i++)
                    rgb[i * 3 + (size_t)c] = fmr__u8(plane[i]);
            }
        free(plane);
        free(tmp);
    }
    pthread_once(&noise_table_once, init_noise_table);
    fmr_rng g;
    fmr_rng_seed(&g, 0xC0FFEEull ^ ((uint64_t)noise_seed << 20));
    float sigma = light->noise_sigma;
    uint64_t bits = 0;
    int nbits = 0;
    for (size_t i = 0; i < n * 3; i++) {
        float v = lut[i % 3][rgb[i]];
        if (sigma > 0) {
            if (nbits < 12) {
                bits = fmr_rng_u64(&g);
                nbits = 64;
            }
            v += sigma * noise_table[bits & (NOISE_TABLE - 1)];
            bits >>= 12;
            nbits -= 12;
        }
        rgb[i] = fmr__u8(v);
    }
}

void fmr_rgb_to_gray(const uint8_t *rgb, size_t n, uint8_t *gray)
{
    for (size_t i = 0; i < n; i++) {
        uint32_t y = 77u * rgb[3 * i] + 150u * rgb[3 * i + 1] + 29u * rgb[3 * i + 2];
        gray[i] = (uint8_t)((y + 128u) >> 8);
    }
}

/* --- ground truth ----------------------------------------------------------------------- */

int fmr_project_landmarks(const fmf_face *face, const fmr_view *view, int width, int height,
                          float *uv)
{
    if (!face || !view || !uv)
        return 0;
    fm__camera cam;
    fm__camera_init(&cam, view->focal, width, height);
    fm__rigid x;
    memcpy(x.rot, view->rot, sizeof x.rot);
    memcpy(x.trans, view->trans, sizeof x.trans);
    int n_front = 0;
    for (int k = 0; k < face->n_landmarks; k++) {
        float p[3];
        fmf_face_landmark_point(face, k, view->w_id, view->w_ex, p);
        fm__rigid_apply(&x, p, p);
        uv[2 * k] = uv[2 * k + 1] = NAN;
        n_front += fm__project(&cam, p, uv + 2 * k);
    }
    return n_front;
}
