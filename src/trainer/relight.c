/*
 * relight.c - relighting augmentation (relight.h, docs/training.md
 * "Relighting"). Per shot and light:
 *   1. the fitted mesh in camera space (blendshapes, R, T of the shot's x),
 *      area-weighted vertex normals;
 *   2. a z-buffer rasterization (triangle id and barycentrics per pixel), so
 *      every face pixel has a normal and a 3D point;
 *   3. the original shading, estimated as the least-squares first-order
 *      spherical-harmonic fit I ~ c0 + c . n over the face pixels (constant
 *      albedo; a second fit without the pixels the first one explains worst:
 *      eyes, cast shadows, highlights); when the mesh has landmarks, over the
 *      pixels inside their convex hull only, so that hair, ears and neck,
 *      whose albedo is not the skin's, do not bend the fit; then lowered
 *      where the mesh shades itself along the fit's dominant light (the
 *      shot's own cast shadows, which the ratio would otherwise keep);
 *   4. the new shading ambient + (1 - ambient) max(0, n . d) vis, vis from a
 *      shadow map of the mesh along d (orthographic, 3x3 cells);
 *   5. the ratio new / original on the face (scaled to the light's face gain),
 *      bg_gain off it, box-blurred over 5 px so the seam where the fitted mesh
 *      and the real silhouette disagree is soft; with a falloff
 *      (fmt_light.falloff), times a smooth gain towards the light over the
 *      whole image; then the gamma and noise.
 * The estimated original shading is clamped from below (a fifth of the mean
 * face brightness) so that dark pixels are not amplified into noise.
 */
#include <math.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>

#include "relight.h"
#include "runtime/geometry.h"
#include "train.h"

#define LIGHT_STREAM 0x6c697431u /* "lit1" */
#define NOISE_STREAM 0x6c6e7331u /* "lns1" */
#define NEAR_STREAM 0x6c6e7231u  /* "lnr1" */
#define FALLOFF_STREAM 0x6c666f31u /* "lfo1" */
#define SHADOW_N 192             /* shadow-map cells per side */
#define FEATHER 2                /* box-blur radius of the ratio image, px */
#define PI_F 3.14159265f
#define MIN_HULL_SAMPLES 200     /* fewer face pixels inside the landmarks: fit the whole mesh */

static float dot3(const float *a, const float *b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

static void cross3(const float *a, const float *b, float *o)
{
    o[0] = a[1] * b[2] - a[2] * b[1];
    o[1] = a[2] * b[0] - a[0] * b[2];
    o[2] = a[0] * b[1] - a[1] * b[0];
}

static void normalize3(float *v)
{
    float n = sqrtf(dot3(v, v));
    if (n > 1e-12f)
        for (int a = 0; a < 3; a++)
            v[a] /= n;
}

static float uniform(fmt__rng *r, float lo, float hi) { return lo + (hi - lo) * (float)fmt__rng_uniform(r); }

void fmt_light_random(uint64_t seed, uint64_t index, fmt_light *L)
{
    fmt__rng r;
    fmt__rng_seed(&r, seed, LIGHT_STREAM, index);
    /* Anywhere from near the camera axis to well behind the head (theta up
     * to 115 deg: rim and back light), from every side (phi: below, above,
     * left, right), so hard side light and light from below are covered. */
    float th = uniform(&r, 15.0f, 115.0f) * (PI_F / 180.0f), ph = uniform(&r, 0.0f, 2.0f * PI_F);
    L->dir[0] = sinf(th) * cosf(ph);
    L->dir[1] = sinf(th) * sinf(ph);
    L->dir[2] = cosf(th);
    L->ambient = uniform(&r, 0.05f, 0.5f);
    /* log-uniform gains: dim faces (a third of the original brightness) to
     * over-exposed ones that clip; backgrounds darker or much brighter
     * (a window behind the head) */
    L->face_gain = expf(uniform(&r, logf(0.35f), logf(1.5f)));
    L->bg_gain = expf(uniform(&r, logf(0.5f), logf(2.2f)));
    L->gamma = expf(uniform(&r, logf(0.8f), logf(1.25f)));
    L->noise = uniform(&r, 0.0f, 5.0f);
    L->shadows = 1;
    L->falloff = 0.0f;
}

int fmt__mesh_image_ok(const fmt_relight_mesh *mesh, const fm_image *src, float focal)
{
    if (!mesh || !src || fm_image_check(src) != FM_OK || src->pixel_step != 1 || mesh->n_verts < 3 ||
        mesh->n_tris < 1 || mesh->n_expr < 0 || !mesh->B0 || !mesh->tris || (mesh->n_expr > 0 && !mesh->deltas) ||
        !(focal > 0))
        return 0;
    if (mesh->n_landmarks < 0 ||
        (mesh->n_landmarks > 0 && (!mesh->lm_b0 || (mesh->n_expr > 0 && !mesh->lm_deltas))))
        return 0;
    for (size_t i = 0; i < 3 * (size_t)mesh->n_tris; i++)
        if (mesh->tris[i] < 0 || mesh->tris[i] >= mesh->n_verts)
            return 0;
    return 1;
}

void fmt__pose_mesh(const fmt_relight_mesh *mesh, const float *x, float focal, int W, int H, float *P,
                    float *xy, float *key)
{
    const int nv = mesh->n_verts, ne = mesh->n_expr;
    float R[9];
    fm__quat_to_mat(x + ne, R);
    const float *T = x + ne + 4;
    fm__camera cam;
    fm__camera_init(&cam, focal, W, H);
    /* The blend into P, one expression after the other over all vertices:
     * each coordinate still sums B0 then x[0] d_0, x[1] d_1, ... in that
     * order (the same floats as a per-vertex loop over j), but the deltas
     * are read as they lie in memory instead of one cache line per term. */
    const size_t n3 = (size_t)nv * 3;
    memcpy(P, mesh->B0, n3 * sizeof *P);
    for (int j = 0; j < ne; j++) {
        const float c = x[j], *d = mesh->deltas + (size_t)j * n3;
        for (size_t k = 0; k < n3; k++)
            P[k] += c * d[k];
    }
    for (int v = 0; v < nv; v++) {
        float *p = P + 3 * (size_t)v;
        const float m[3] = {p[0], p[1], p[2]};
        for (int a = 0; a < 3; a++)
            p[a] = R[3 * a] * m[0] + R[3 * a + 1] * m[1] + R[3 * a + 2] * m[2] + T[a];
        if (p[2] < -1e-3f) {
            xy[2 * v] = cam.cx + p[0] * (focal / -p[2]);
            xy[2 * v + 1] = cam.cy - p[1] * (focal / -p[2]);
        } else {
            xy[2 * v] = xy[2 * v + 1] = -1e9f;
        }
        key[v] = -p[2];
    }
}

int fmt__front_facing(const float *a, const float *b, const float *c, float fn[3])
{
    float e1[3], e2[3];
    for (int k = 0; k < 3; k++) {
        e1[k] = b[k] - a[k];
        e2[k] = c[k] - a[k];
    }
    cross3(e1, e2, fn);
    return -dot3(fn, a) > 0 && a[2] < -1e-3f && b[2] < -1e-3f && c[2] < -1e-3f;
}

void fmt__raster(const float *xy, const float *key, const int32_t *tris, int n_tris,
                   const uint8_t *keep, int W, int H, float *zbuf, int32_t *tid, float *bary)
{
    for (int t = 0; t < n_tris; t++) {
        if (keep && !keep[t])
            continue;
        const int32_t *v = tris + 3 * (size_t)t;
        const float *A = xy + 2 * (size_t)v[0], *B = xy + 2 * (size_t)v[1], *C = xy + 2 * (size_t)v[2];
        float area = (B[0] - A[0]) * (C[1] - A[1]) - (B[1] - A[1]) * (C[0] - A[0]);
        if (!(fabsf(area) > 1e-9f))
            continue;
        float lo_x = fminf(A[0], fminf(B[0], C[0])), hi_x = fmaxf(A[0], fmaxf(B[0], C[0]));
        float lo_y = fminf(A[1], fminf(B[1], C[1])), hi_y = fmaxf(A[1], fmaxf(B[1], C[1]));
        if (!(hi_x >= 0 && hi_y >= 0 && lo_x <= (float)(W - 1) && lo_y <= (float)(H - 1)))
            continue;
        int x0 = lo_x < 0 ? 0 : (int)ceilf(lo_x), x1 = hi_x > W - 1 ? W - 1 : (int)floorf(hi_x);
        int y0 = lo_y < 0 ? 0 : (int)ceilf(lo_y), y1 = hi_y > H - 1 ? H - 1 : (int)floorf(hi_y);
        const float inv = 1.0f / area;
        const float kA = key[v[0]], kB = key[v[1]], kC = key[v[2]];
        for (int y = y0; y <= y1; y++)
            for (int x = x0; x <= x1; x++) {
                float px = (float)x, py = (float)y;
                float l1 = ((px - A[0]) * (C[1] - A[1]) - (py - A[1]) * (C[0] - A[0])) * inv;
                float l2 = ((B[0] - A[0]) * (py - A[1]) - (B[1] - A[1]) * (px - A[0])) * inv;
                float l0 = 1.0f - l1 - l2;
                if (l0 < 0 || l1 < 0 || l2 < 0)
                    continue;
                float k = l0 * kA + l1 * kB + l2 * kC;
                size_t o = (size_t)y * W + x;
                if (k < zbuf[o]) {
                    zbuf[o] = k;
                    if (tid)
                        tid[o] = t;
                    if (bary) {
                        bary[2 * o] = l1;
                        bary[2 * o + 1] = l2;
                    }
                }
            }
    }
}

/* Solve the 4 x 4 symmetric system A c = b (Gaussian elimination with a tiny
 * ridge). Returns 0 when it is singular. */
static int solve4(double A[4][4], double b[4], float c[4])
{
    double tr = A[0][0] + A[1][1] + A[2][2] + A[3][3];
    for (int i = 0; i < 4; i++)
        A[i][i] += 1e-9 * tr + 1e-12;
    for (int i = 0; i < 4; i++) {
        int p = i;
        for (int r = i + 1; r < 4; r++)
            if (fabs(A[r][i]) > fabs(A[p][i]))
                p = r;
        if (!(fabs(A[p][i]) > 0))
            return 0;
        for (int k = 0; k < 4; k++) {
            double t = A[i][k];
            A[i][k] = A[p][k];
            A[p][k] = t;
        }
        double t = b[i];
        b[i] = b[p];
        b[p] = t;
        for (int r = i + 1; r < 4; r++) {
            double f = A[r][i] / A[i][i];
            for (int k = i; k < 4; k++)
                A[r][k] -= f * A[i][k];
            b[r] -= f * b[i];
        }
    }
    for (int i = 3; i >= 0; i--) {
        double s = b[i];
        for (int k = i + 1; k < 4; k++)
            s -= A[i][k] * c[k];
        c[i] = (float)(s / A[i][i]);
    }
    return 1;
}

/* The first-order SH fit c0 + c . n of the face pixels' gray levels; sam
 * holds n samples (gray, nx, ny, nz); samples with |residual| > cut (cut < 0:
 * none) are left out. Returns the residual standard deviation of the fit over
 * all samples, or -1 when there are too few of them. */
static float fit_shading(const float *sam, long n, float cut, float c[4])
{
    double A[4][4] = {{0}}, b[4] = {0};
    long used = 0;
    for (long i = 0; i < n; i++) {
        const float *q = sam + 4 * i;
        const double a[4] = {1, q[1], q[2], q[3]};
        if (cut >= 0 && fabs(c[0] + c[1] * a[1] + c[2] * a[2] + c[3] * a[3] - q[0]) > cut)
            continue;
        for (int r = 0; r < 4; r++) {
            for (int k = 0; k < 4; k++)
                A[r][k] += a[r] * a[k];
            b[r] += a[r] * q[0];
        }
        used++;
    }
    if (used < 16 || !solve4(A, b, c))
        return -1;
    double ss = 0;
    for (long i = 0; i < n; i++) {
        const float *q = sam + 4 * i;
        double r = c[0] + c[1] * q[1] + c[2] * q[2] + c[3] * q[3] - q[0];
        ss += r * r;
    }
    return (float)sqrt(ss / (double)n);
}

/* Horizontal then vertical box blur of radius FEATHER over rows/columns
 * [x0, x1] x [y0, y1] of f (W wide), tmp the same size. */
static void box_blur(float *f, float *tmp, int W, int x0, int x1, int y0, int y1)
{
    const float inv = 1.0f / (2 * FEATHER + 1);
    for (int y = y0; y <= y1; y++)
        for (int x = x0; x <= x1; x++) {
            float s = 0;
            for (int k = -FEATHER; k <= FEATHER; k++) {
                int xx = x + k < x0 ? x0 : x + k > x1 ? x1 : x + k;
                s += f[(size_t)y * W + xx];
            }
            tmp[(size_t)y * W + x] = s * inv;
        }
    for (int y = y0; y <= y1; y++)
        for (int x = x0; x <= x1; x++) {
            float s = 0;
            for (int k = -FEATHER; k <= FEATHER; k++) {
                int yy = y + k < y0 ? y0 : y + k > y1 ? y1 : y + k;
                s += tmp[(size_t)yy * W + x];
            }
            f[(size_t)y * W + x] = s * inv;
        }
}

/* The shadow map along d of the camera-space vertices P: key = -(P . d) per
 * cell (smaller = nearer the light); *org, *cell map a point to cells. */
typedef struct shadow_map {
    float e1[3], e2[3], d[3];
    float org[2], cell, bias;
    float *key; /* SHADOW_N^2 */
} shadow_map;

static int shadow_build(shadow_map *sm, const float *P, int nv, const int32_t *tris, int nt,
                        const float d[3], float *xy, float *vkey)
{
    memcpy(sm->d, d, sizeof sm->d);
    const float up[3] = {fabsf(d[1]) < 0.9f ? 0.0f : 1.0f, fabsf(d[1]) < 0.9f ? 1.0f : 0.0f, 0.0f};
    cross3(up, d, sm->e1);
    normalize3(sm->e1);
    cross3(d, sm->e1, sm->e2);
    float lo[2] = {INFINITY, INFINITY}, hi[2] = {-INFINITY, -INFINITY};
    for (int v = 0; v < nv; v++) {
        const float *p = P + 3 * (size_t)v;
        float s[2] = {dot3(p, sm->e1), dot3(p, sm->e2)};
        for (int a = 0; a < 2; a++) {
            lo[a] = fminf(lo[a], s[a]);
            hi[a] = fmaxf(hi[a], s[a]);
        }
    }
    float ext = fmaxf(hi[0] - lo[0], hi[1] - lo[1]);
    if (!(ext > 0))
        return 0;
    sm->cell = ext / (float)(SHADOW_N - 2);
    sm->org[0] = lo[0] - sm->cell;
    sm->org[1] = lo[1] - sm->cell;
    /* a surface point is lit when it is within two cells' depth of the
     * nearest surface: slope and cell-size acne stay out, the nose's shadow
     * on the cheek (centimetres deep) stays in */
    sm->bias = 2.0f * sm->cell + 0.15f;
    for (int v = 0; v < nv; v++) {
        const float *p = P + 3 * (size_t)v;
        xy[2 * v] = (dot3(p, sm->e1) - sm->org[0]) / sm->cell;
        xy[2 * v + 1] = (dot3(p, sm->e2) - sm->org[1]) / sm->cell;
        vkey[v] = -dot3(p, d);
    }
    for (int i = 0; i < SHADOW_N * SHADOW_N; i++)
        sm->key[i] = INFINITY;
    fmt__raster(xy, vkey, tris, nt, NULL, SHADOW_N, SHADOW_N, sm->key, NULL, NULL);
    return 1;
}

/* Share of the 3x3 cells around point p that do not occlude it. */
static float shadow_vis(const shadow_map *sm, const float *p)
{
    float sx = (dot3(p, sm->e1) - sm->org[0]) / sm->cell, sy = (dot3(p, sm->e2) - sm->org[1]) / sm->cell;
    float k = -dot3(p, sm->d);
    int cx = (int)lroundf(sx), cy = (int)lroundf(sy), lit = 0;
    for (int dy = -1; dy <= 1; dy++)
        for (int dx = -1; dx <= 1; dx++) {
            int x = cx + dx, y = cy + dy;
            if (x < 0 || y < 0 || x >= SHADOW_N || y >= SHADOW_N) {
                lit++;
                continue;
            }
            lit += k <= sm->key[y * SHADOW_N + x] + sm->bias;
        }
    return (float)lit / 9.0f;
}

/* The camera-space point of face pixel o (tid[o] >= 0) on the posed mesh P. */
static void pixel_point(const fmt_relight_mesh *mesh, const float *P, const int32_t *tid, const float *bary,
                        size_t o, float p[3])
{
    const int32_t *tv = mesh->tris + 3 * (size_t)tid[o];
    const float l1 = bary[2 * o], l2 = bary[2 * o + 1], l0 = 1 - l1 - l2;
    for (int a = 0; a < 3; a++)
        p[a] = l0 * P[3 * (size_t)tv[0] + a] + l1 * P[3 * (size_t)tv[1] + a] + l2 * P[3 * (size_t)tv[2] + a];
}

/* The convex hull of the shot's landmarks under x in image pixels (of the
 * landmarks in front of the camera); its corner count, 0 when it has fewer
 * than 3. lm: room for 6 n_landmarks floats, hull for 4 n_landmarks. */
static int landmark_hull(const fmt_relight_mesh *mesh, const float *x, float focal, int W, int H, float *lm,
                         float *hull)
{
    const int nl = mesh->n_landmarks;
    const fmt_relight_mesh lmesh = {nl, 0, mesh->n_expr, mesh->lm_b0, mesh->lm_deltas, NULL, 0, NULL, NULL};
    float *P = lm + 3 * (size_t)nl; /* after the pixels (2 nl) and the depths (nl) */
    fmt__pose_mesh(&lmesh, x, focal, W, H, P, lm, lm + 2 * (size_t)nl);
    int n = 0;
    for (int k = 0; k < nl; k++)
        if (lm[2 * k] > -1e8f) {
            lm[2 * n] = lm[2 * k];
            lm[2 * n + 1] = lm[2 * k + 1];
            n++;
        }
    return n < 3 ? 0 : fmt__convex_hull(lm, n, hull);
}

/* Two unit vectors u, w that make (c, u, w) a right-handed frame, c unit:
 * the directions around c are then cos(t) c + sin(t) (cos(p) u + sin(p) w). */
static void cap_basis(const float c[3], float u[3], float w[3])
{
    float t[3] = {0, 0, 1};
    if (fabsf(c[2]) > 0.9f) {
        t[0] = 1;
        t[2] = 0;
    }
    cross3(c, t, u);
    normalize3(u);
    cross3(c, u, w);
}

/* The light of the samples (gray, nx, ny, nz) as gray = alpha + beta
 * max(0, n . l), alpha, beta >= 0: for each direction l of a Fibonacci
 * sphere, then of a finer one around the best, (alpha, beta) by least
 * squares; out = {alpha, beta, l}. The first-order fit of fit_shading cannot
 * give the direction: over a face, whose normals point mostly at the camera,
 * its constant and its n_z term are nearly the same function, and a light
 * that leaves half the face dark is not linear in n. 0 when nothing fits. */
static int fit_light(const float *sam, long n, float out[5])
{
    enum { COARSE = 2000, FINE = 400 };
    double best = INFINITY;
    float bl[3] = {0, 0, 1};
    for (int pass = 0; pass < 2; pass++) {
        const float c0[3] = {bl[0], bl[1], bl[2]};
        const int nd = pass ? FINE : COARSE;
        /* pass 1: directions within 8 deg of the coarse best */
        const float zmin = pass ? cosf(8.0f * (PI_F / 180.0f)) : -1.0f;
        float u[3], w[3];
        cap_basis(c0, u, w);
        for (int d = 0; d < nd; d++) {
            const float z = 1.0f - (1.0f - zmin) * ((float)d + 0.5f) / (float)nd;
            const float r = sqrtf(fmaxf(0.0f, 1.0f - z * z)), ph = (float)d * 2.39996323f;
            float l[3];
            for (int k = 0; k < 3; k++)
                l[k] = pass ? z * c0[k] + r * (cosf(ph) * u[k] + sinf(ph) * w[k])
                            : (k == 0 ? r * cosf(ph) : k == 1 ? r * sinf(ph) : z);
            double s1 = 0, s2 = 0, sy = 0, sxy = 0, syy = 0;
            for (long i = 0; i < n; i++) {
                const float *q = sam + 4 * i;
                const double v = fmaxf(0.0f, q[1] * l[0] + q[2] * l[1] + q[3] * l[2]);
                s1 += v;
                s2 += v * v;
                sy += q[0];
                sxy += v * q[0];
                syy += (double)q[0] * q[0];
            }
            const double nn = (double)n, det = nn * s2 - s1 * s1;
            if (!(det > 1e-9 * nn * (s2 + 1e-12)))
                continue;
            double beta = (nn * sxy - s1 * sy) / det, alpha = (sy - beta * s1) / nn;
            if (alpha < 0) { /* the constrained optimum is on an edge */
                alpha = 0;
                beta = s2 > 0 ? sxy / s2 : 0;
            }
            if (beta < 0) {
                beta = 0;
                alpha = sy / nn;
            }
            const double sse = syy - 2 * alpha * sy - 2 * beta * sxy + alpha * alpha * nn +
                               2 * alpha * beta * s1 + beta * beta * s2;
            if (sse < best) {
                best = sse;
                out[0] = (float)alpha;
                out[1] = (float)beta;
                memcpy(out + 2, l, sizeof l);
            }
        }
        memcpy(bl, out + 2, sizeof bl);
    }
    return best < INFINITY;
}

/* fmt_relight_image, or with L NULL only its steps 1-3 and the light of the
 * shot's face pixels (fit_light) into est (FM_E_NUMERIC when it cannot be
 * fitted). */
static fm_status relight_core(const fmt_relight_mesh *mesh, const fm_image *src, const float *x, float focal,
                              const fmt_light *L, uint64_t noise_seed, uint8_t *dst, int *face_px, float est[5])
{
    if (face_px)
        *face_px = 0;
    if (!x || (L ? !dst : !est) || !fmt__mesh_image_ok(mesh, src, focal))
        return FM_E_ARG;
    const int nv = mesh->n_verts, nt = mesh->n_tris, W = src->width, H = src->height;
    const size_t npx = (size_t)W * H;
    float *P = malloc((size_t)nv * 3 * sizeof *P), *N = calloc((size_t)nv * 3, sizeof *N);
    float *xy = malloc((size_t)nv * 2 * sizeof *xy), *vkey = malloc((size_t)nv * sizeof *vkey);
    float *zbuf = malloc(npx * sizeof *zbuf), *bary = malloc(npx * 2 * sizeof *bary);
    float *pn = malloc(npx * 3 * sizeof *pn), *ratio = malloc(npx * sizeof *ratio);
    float *tmp = malloc(npx * sizeof *tmp), *sam = malloc(npx * 4 * sizeof *sam);
    int32_t *tid = malloc(npx * sizeof *tid);
    uint8_t *keep = malloc((size_t)nt);
    const size_t nl = (size_t)mesh->n_landmarks;
    float *lm = malloc(6 * nl * sizeof *lm + 1), *hull = malloc(4 * nl * sizeof *hull + 1);
    float *shf = malloc(npx * sizeof *shf);
    shadow_map sm;
    sm.key = malloc((size_t)SHADOW_N * SHADOW_N * sizeof *sm.key);
    fm_status st = FM_E_NOMEM;
    if (!P || !N || !xy || !vkey || !zbuf || !bary || !pn || !ratio || !tmp || !tid || !keep || !sm.key || !sam ||
        !lm || !hull || !shf)
        goto out;
    st = FM_OK;
    const int n_hull = nl > 0 ? landmark_hull(mesh, x, focal, W, H, lm, hull) : 0;

    /* 1. the posed mesh and its normals in camera space */
    fmt__pose_mesh(mesh, x, focal, W, H, P, xy, vkey);
    for (int t = 0; t < nt; t++) {
        const int32_t *tv = mesh->tris + 3 * (size_t)t;
        const float *a = P + 3 * (size_t)tv[0], *b = P + 3 * (size_t)tv[1], *c = P + 3 * (size_t)tv[2];
        float fn[3];
        keep[t] = (uint8_t)fmt__front_facing(a, b, c, fn);
        for (int k = 0; k < 3; k++)
            for (int q = 0; q < 3; q++)
                N[3 * (size_t)tv[k] + q] += fn[q];
    }
    for (int v = 0; v < nv; v++)
        normalize3(N + 3 * (size_t)v);

    /* 2. rasterize: per pixel triangle, normal, 3D point */
    for (size_t o = 0; o < npx; o++) {
        zbuf[o] = INFINITY;
        tid[o] = -1;
    }
    fmt__raster(xy, vkey, mesh->tris, nt, keep, W, H, zbuf, tid, bary);
    int bx0 = W, by0 = H, bx1 = -1, by1 = -1, count = 0;
    long n_sam = 0;
    double mean_i = 0;
    for (int y = 0; y < H; y++)
        for (int xx = 0; xx < W; xx++) {
            size_t o = (size_t)y * W + xx;
            if (tid[o] < 0)
                continue;
            const int32_t *tv = mesh->tris + 3 * (size_t)tid[o];
            const float l1 = bary[2 * o], l2 = bary[2 * o + 1], l0 = 1 - l1 - l2;
            float *n = pn + 3 * o;
            for (int a = 0; a < 3; a++)
                n[a] = l0 * N[3 * (size_t)tv[0] + a] + l1 * N[3 * (size_t)tv[1] + a] +
                       l2 * N[3 * (size_t)tv[2] + a];
            normalize3(n);
            bx0 = xx < bx0 ? xx : bx0;
            bx1 = xx > bx1 ? xx : bx1;
            by0 = y < by0 ? y : by0;
            by1 = y > by1 ? y : by1;
            const int g = src->data[(size_t)y * src->stride + xx];
            mean_i += g;
            count++;
            /* clipped pixels say nothing of the shading */
            if (g >= 3 && g <= 250 && (!n_hull || fmt__inside_hull(hull, n_hull, (float)xx, (float)y))) {
                float *q = sam + 4 * n_sam++;
                q[0] = (float)g;
                memcpy(q + 1, n, 3 * sizeof *q);
            }
        }
    if (face_px)
        *face_px = count;
    if (n_hull && n_sam < MIN_HULL_SAMPLES) { /* a face too small or hidden: the whole mesh */
        n_sam = 0;
        for (int y = by0; y <= by1; y++)
            for (int xx = bx0; xx <= bx1; xx++) {
                size_t o = (size_t)y * W + xx;
                const int g = src->data[(size_t)y * src->stride + xx];
                if (tid[o] >= 0 && g >= 3 && g <= 250) {
                    float *q = sam + 4 * n_sam++;
                    q[0] = (float)g;
                    memcpy(q + 1, pn + 3 * o, 3 * sizeof *q);
                }
            }
    }

    /* 3. the original shading */
    float c[4] = {0, 0, 0, 0};
    float sd = fit_shading(sam, n_sam, -1.0f, c);
    if (sd >= 0)
        sd = fit_shading(sam, n_sam, 2.0f * sd + 1.0f, c) >= 0 ? sd : -1.0f;
    mean_i = count > 0 ? mean_i / count : 0;
    if (!L) {
        st = sd >= 0 && fit_light(sam, n_sam, est) ? FM_OK : FM_E_NUMERIC;
        goto out;
    }
    /* The shot's own cast shadows. Read as one light and an ambient, the fit
     * is c0 + |c| (n . l) with l = c / |c|: where the fitted mesh shades
     * itself along l (the nose on the cheek, the jaw on the neck) only c0
     * lights it, so the estimate there is lowered by |c| max(0, n . l) times
     * the occluded share; else the ratio would keep the shot's shadows under
     * every new light. shf: that term per face pixel. */
    float ls[3] = {c[1], c[2], c[3]};
    const float c_len = sqrtf(dot3(ls, ls));
    normalize3(ls);
    const int src_shadows = sd >= 0 && c_len > 0 && shadow_build(&sm, P, nv, mesh->tris, nt, ls, xy, vkey);
    if (src_shadows)
        for (int y = by0; y <= by1; y++)
            for (int xx = bx0; xx <= bx1; xx++) {
                const size_t o = (size_t)y * W + xx;
                if (tid[o] < 0)
                    continue;
                const float ld = dot3(pn + 3 * o, ls);
                float p[3];
                pixel_point(mesh, P, tid, bary, o, p);
                shf[o] = ld > 0 ? c_len * ld * (1.0f - shadow_vis(&sm, p)) : 0.0f;
            }

    /* 4.-5. the ratio image */
    for (size_t o = 0; o < npx; o++)
        ratio[o] = L->bg_gain;
    if (sd >= 0 && mean_i > 1) {
        const int shadows = L->shadows && shadow_build(&sm, P, nv, mesh->tris, nt, L->dir, xy, vkey);
        const float floor_o = 0.2f * (float)mean_i;
        double sum_o = 0, sum_n = 0;
        for (int y = by0; y <= by1; y++)
            for (int xx = bx0; xx <= bx1; xx++) {
                size_t o = (size_t)y * W + xx;
                if (tid[o] < 0)
                    continue;
                const float *n = pn + 3 * o;
                float so = c[0] + c[1] * n[0] + c[2] * n[1] + c[3] * n[2];
                if (src_shadows)
                    so -= shf[o];
                so = fmaxf(so, floor_o);
                float lam = fmaxf(0.0f, dot3(n, L->dir));
                if (shadows && lam > 0) {
                    float p[3];
                    pixel_point(mesh, P, tid, bary, o, p);
                    lam *= shadow_vis(&sm, p);
                }
                float sn = L->ambient + (1.0f - L->ambient) * lam;
                sum_o += so;
                sum_n += sn;
                tmp[o] = sn / so; /* kept until the scale is known */
            }
        const float scale = (float)(L->face_gain * sum_o / (sum_n > 1e-6 ? sum_n : 1e-6));
        for (int y = by0; y <= by1; y++)
            for (int xx = bx0; xx <= bx1; xx++) {
                size_t o = (size_t)y * W + xx;
                if (tid[o] >= 0)
                    ratio[o] = scale * tmp[o];
            }
        int x0 = bx0 - 2 * FEATHER < 0 ? 0 : bx0 - 2 * FEATHER;
        int x1 = bx1 + 2 * FEATHER > W - 1 ? W - 1 : bx1 + 2 * FEATHER;
        int y0 = by0 - 2 * FEATHER < 0 ? 0 : by0 - 2 * FEATHER;
        int y1 = by1 + 2 * FEATHER > H - 1 ? H - 1 : by1 + 2 * FEATHER;
        box_blur(ratio, tmp, W, x0, x1, y0, y1);
        if (L->falloff > 0) {
            const float k = L->falloff / (float)(bx1 - bx0 + 1);
            const float gx = k * L->dir[0], gy = -k * L->dir[1]; /* image y runs down */
            const float cx = 0.5f * (float)(bx0 + bx1), cy = 0.5f * (float)(by0 + by1), cap = logf(8.0f);
            for (int y = 0; y < H; y++)
                for (int xx = 0; xx < W; xx++) {
                    float e = gx * ((float)xx - cx) + gy * ((float)y - cy);
                    e = e > cap ? cap : e < -cap ? -cap : e;
                    ratio[(size_t)y * W + xx] *= expf(e);
                }
        }
    }
    float lut[1024];
    for (int i = 0; i < 1024; i++)
        lut[i] = 255.0f * powf((float)i / 1023.0f, L->gamma);
    fmt__rng r;
    fmt__rng_seed(&r, noise_seed, NOISE_STREAM, 0);
    for (int y = 0; y < H; y++)
        for (int xx = 0; xx < W; xx++) {
            size_t o = (size_t)y * W + xx;
            float v = (float)src->data[(size_t)y * src->stride + xx] * ratio[o];
            v = v >= 255.0f ? 255.0f : v;
            v = lut[(int)(v * (1023.0f / 255.0f) + 0.5f)];
            if (L->noise > 0)
                v += L->noise * (float)fmt__rng_normal(&r);
            long q = lroundf(v);
            dst[o] = (uint8_t)(q < 0 ? 0 : q > 255 ? 255 : q);
        }
out:
    free(P);
    free(N);
    free(xy);
    free(vkey);
    free(zbuf);
    free(bary);
    free(pn);
    free(ratio);
    free(tmp);
    free(sam);
    free(tid);
    free(keep);
    free(lm);
    free(hull);
    free(shf);
    free(sm.key);
    return st;
}

fm_status fmt_relight_image(const fmt_relight_mesh *mesh, const fm_image *src, const float *x,
                            float focal, const fmt_light *L, uint64_t noise_seed, uint8_t *dst,
                            int *face_px)
{
    if (!L) {
        if (face_px)
            *face_px = 0;
        return FM_E_ARG;
    }
    return relight_core(mesh, src, x, focal, L, noise_seed, dst, face_px, NULL);
}

fm_status fmt_relight_estimate(const fmt_relight_mesh *mesh, const fm_image *src, const float *x, float focal,
                               fmt_light *est)
{
    if (!est)
        return FM_E_ARG;
    float f[5];
    fm_status st = relight_core(mesh, src, x, focal, NULL, 0, NULL, NULL, f);
    if (st != FM_OK)
        return st;
    /* alpha + beta max(0, n . l) = gain (a + (1 - a) max(0, n . l)) */
    if (!(f[0] + f[1] > 1e-3f))
        return FM_E_NUMERIC;
    memset(est, 0, sizeof *est);
    memcpy(est->dir, f + 2, sizeof est->dir);
    const float a = f[0] / (f[0] + f[1]);
    est->ambient = a < 0.02f ? 0.02f : (a > 0.95f ? 0.95f : a);
    est->face_gain = est->bg_gain = est->gamma = 1.0f;
    est->shadows = 1;
    est->falloff = 0.0f;
    return FM_OK;
}

void fmt_light_near(uint64_t seed, uint64_t index, const fmt_light *centre, fmt_light *L)
{
    fmt_light_random(seed, index, L);
    fmt__rng r;
    fmt__rng_seed(&r, seed, NEAR_STREAM, index);
    /* a direction uniform in the cap of FMT_NEAR_CAP_DEG around the centre's */
    const float cz = 1.0f - (1.0f - cosf(FMT_NEAR_CAP_DEG * (PI_F / 180.0f))) * (float)fmt__rng_uniform(&r);
    const float ph = uniform(&r, 0.0f, 2.0f * PI_F), sz = sqrtf(fmaxf(0.0f, 1.0f - cz * cz));
    float d[3] = {centre->dir[0], centre->dir[1], centre->dir[2]}, u[3], w[3];
    normalize3(d);
    cap_basis(d, u, w);
    for (int k = 0; k < 3; k++)
        L->dir[k] = cz * d[k] + sz * (cosf(ph) * u[k] + sinf(ph) * w[k]);
    normalize3(L->dir);
    const float a = centre->ambient * expf(uniform(&r, logf(FMT_NEAR_AMBIENT_LO), logf(FMT_NEAR_AMBIENT_HI)));
    L->ambient = a < 0.02f ? 0.02f : (a > 0.95f ? 0.95f : a);
}

typedef struct par_job {
    int n_items, threads;
    fm_status (*fn)(void *ctx, int item);
    void *ctx;
    fm_status st[64];
} par_job;

typedef struct par_arg {
    par_job *job;
    int tid;
} par_arg;

static void *par_worker(void *p)
{
    par_arg *a = p;
    par_job *j = a->job;
    j->st[a->tid] = FM_OK;
    /* a fixed interleaved partition; every item is independent of the others */
    for (int item = a->tid; item < j->n_items; item += j->threads) {
        fm_status st = j->fn(j->ctx, item);
        if (st != FM_OK) {
            j->st[a->tid] = st;
            break;
        }
    }
    return NULL;
}

fm_status fmt__parallel(int n_items, int threads, fm_status (*fn)(void *ctx, int item), void *ctx)
{
    par_job job = {n_items, threads < 1 ? 1 : threads > 64 ? 64 : threads, fn, ctx, {0}};
    pthread_t th[64];
    par_arg args[64];
    int started[64] = {0};
    for (int t = 1; t < job.threads; t++) {
        args[t] = (par_arg){&job, t};
        started[t] = pthread_create(&th[t], NULL, par_worker, &args[t]) == 0;
    }
    /* this thread does part 0, and the part of any thread that did not start
     * (the partition stays the same, so the result does not depend on it) */
    args[0] = (par_arg){&job, 0};
    par_worker(&args[0]);
    for (int t = 1; t < job.threads; t++) {
        if (started[t])
            pthread_join(th[t], NULL);
        else
            par_worker(&args[t]);
    }
    for (int t = 0; t < job.threads; t++)
        if (job.st[t] != FM_OK)
            return job.st[t];
    return FM_OK;
}

typedef struct relight_job {
    const fmt_relight_mesh *mesh;
    int n_shots;
    const fm_image *images;
    const float *x;
    float focal;
    uint64_t seed;
    uint8_t *out;
    const fmt_light *near;
    int n_near, n_near_copies;
    float max_falloff;
} relight_job;

static fm_status relight_item(void *ctx, int item)
{
    const relight_job *j = ctx;
    const int dim = fmt_dim(j->mesh->n_expr);
    const size_t npx = (size_t)j->images[0].width * j->images[0].height;
    const int i = item % j->n_shots;
    fmt_light L;
    if (item / j->n_shots < j->n_near_copies)
        fmt_light_near(j->seed, (uint64_t)item, &j->near[item % j->n_near], &L);
    else
        fmt_light_random(j->seed, (uint64_t)item, &L);
    const uint64_t noise_seed = j->seed ^ (0x9e3779b97f4a7c15ULL * (uint64_t)(item + 1));
    if (j->max_falloff > 0) {
        fmt__rng r;
        fmt__rng_seed(&r, noise_seed, FALLOFF_STREAM, 0);
        L.falloff = j->max_falloff * (float)fmt__rng_uniform(&r);
    }
    return fmt_relight_image(j->mesh, &j->images[i], j->x + (size_t)i * dim, j->focal, &L, noise_seed,
                             j->out + (size_t)item * npx, NULL);
}

fm_status fmt_relight_shots(const fmt_relight_mesh *mesh, int n_shots, const fm_image *images,
                            const float *x, float focal, int n_light, uint64_t seed, int threads,
                            uint8_t **out)
{
    return fmt_relight_shots_near(mesh, n_shots, images, x, focal, n_light, NULL, 0, 0, 0.0f, seed, threads, out);
}

fm_status fmt_relight_shots_near(const fmt_relight_mesh *mesh, int n_shots, const fm_image *images,
                                 const float *x, float focal, int n_light, const fmt_light *near, int n_near,
                                 int n_near_copies, float max_falloff, uint64_t seed, int threads, uint8_t **out)
{
    if (!out)
        return FM_E_ARG;
    *out = NULL;
    if (!mesh || !images || !x || n_shots < 1 || n_light < 1 || n_light > 255 || threads < 1 ||
        n_near_copies < 0 || n_near_copies > n_light || (n_near_copies > 0 && (!near || n_near < 1)) ||
        !(max_falloff >= 0))
        return FM_E_ARG;
    const int W = images[0].width, H = images[0].height;
    for (int i = 0; i < n_shots; i++)
        if (fm_image_check(&images[i]) != FM_OK || images[i].width != W || images[i].height != H ||
            images[i].pixel_step != 1)
            return FM_E_ARG;
    uint8_t *buf = malloc((size_t)n_light * n_shots * W * H);
    if (!buf)
        return FM_E_NOMEM;
    relight_job job = {mesh, n_shots, images, x, focal, seed, buf, near, n_near, n_near_copies, max_falloff};
    fm_status st = fmt__parallel(n_light * n_shots, threads, relight_item, &job);
    if (st != FM_OK) {
        free(buf);
        return st;
    }
    *out = buf;
    return FM_OK;
}
