/*
 * reexpress.c - re-expressed copies of the setup shots (reexpress.h,
 * docs/training.md "Re-expressed copies"). Per shot and copy:
 *   1. the fitted mesh under the shot's motion and under the new one (same
 *      pose, stronger expression), projected; the shot's own rasterization
 *      says which of its pixels show the face;
 *   2. the new mesh rasterized: each of its pixels maps to the same surface
 *      point (triangle and barycentrics) of the shot's mesh, a backward
 *      displacement per pixel;
 *   3. pixels off the new mesh take a smooth extension of that field (a
 *      normalized box convolution, twice: a tent kernel), fading out with the
 *      distance from the mesh, so background and hair follow the jaw without
 *      a seam;
 *   4. holes in the new mesh (the mouth, enclosed by the face: not reachable
 *      from the region's border through pixels off the mesh) show the shot's
 *      own mouth interior where the displaced point falls off the shot's
 *      mesh too, and the shot's darkest face tone where it falls on the lips:
 *      a mouth opened wider than in the shot is dark inside.
 * Bilinear sampling throughout; pixels far from the face are copied.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "reexpress.h"
#include "train.h"

#define GAIN_STREAM 0x72657831u /* "rex1" */

void fmt_reexpress_gram(const fmt_relight_mesh *mesh, double *G)
{
    const int ne = mesh->n_expr, nv = mesh->n_verts;
    for (int a = 0; a < ne; a++)
        for (int b = a; b < ne; b++) {
            const float *da = mesh->deltas + (size_t)a * nv * 3, *db = mesh->deltas + (size_t)b * nv * 3;
            double s = 0;
            for (size_t k = 0; k < (size_t)nv * 3; k++)
                s += (double)da[k] * db[k];
            G[(size_t)a * ne + b] = G[(size_t)b * ne + a] = s;
        }
}

void fmt_reexpress_motion(int n_expr, int n_shots, const float *x, int i, float gain, const double *G,
                          float *x_out)
{
    const int dim = fmt_dim(n_expr), ne = n_expr;
    double t[FM_MAX_EXPR], e[FM_MAX_EXPR];
    memcpy(x_out, x + (size_t)i * dim, (size_t)dim * sizeof *x_out);
    for (int j = 0; j < ne; j++) {
        double mean = 0;
        for (int s = 0; s < n_shots; s++)
            mean += x[(size_t)s * dim + j];
        mean /= n_shots;
        t[j] = mean + gain * ((double)x[(size_t)i * dim + j] - mean);
        e[j] = t[j] < 0 ? 0 : t[j] > 1 ? 1 : t[j];
    }
    if (G) {
        /* The mesh closest to the unclamped exaggeration t with coefficients
         * in [0, 1]: min (e - t)' (G + lambda I) (e - t) by cyclic coordinate
         * descent from the clamped t. Clamping alone would drop the share of
         * the expression that needs a coefficient past its bound, and other
         * blendshapes can often carry it. */
        double tr = 0;
        for (int j = 0; j < ne; j++)
            tr += G[(size_t)j * ne + j];
        const double lambda = 1e-3 * tr / (ne > 0 ? ne : 1) + 1e-12;
        for (int sweep = 0; sweep < 200; sweep++)
            for (int j = 0; j < ne; j++) {
                double gr = lambda * (e[j] - t[j]);
                for (int k = 0; k < ne; k++)
                    gr += G[(size_t)j * ne + k] * (e[k] - t[k]);
                double v = e[j] - gr / (G[(size_t)j * ne + j] + lambda);
                e[j] = v < 0 ? 0 : v > 1 ? 1 : v;
            }
    }
    for (int j = 0; j < ne; j++)
        x_out[j] = (float)e[j];
}

static float sample_bilinear(const fm_image *im, float u, float v)
{
    const int W = im->width, H = im->height;
    u = u < 0 ? 0 : u > (float)(W - 1) ? (float)(W - 1) : u;
    v = v < 0 ? 0 : v > (float)(H - 1) ? (float)(H - 1) : v;
    int x0 = (int)u, y0 = (int)v;
    int x1 = x0 + 1 < W ? x0 + 1 : x0, y1 = y0 + 1 < H ? y0 + 1 : y0;
    float fx = u - (float)x0, fy = v - (float)y0;
    const uint8_t *r0 = im->data + (size_t)y0 * im->stride, *r1 = im->data + (size_t)y1 * im->stride;
    float a = r0[x0] + fx * (float)(r0[x1] - r0[x0]);
    float b = r1[x0] + fx * (float)(r1[x1] - r1[x0]);
    return a + fy * (b - a);
}

/* Box mean of radius r over [x0, x1] x [y0, y1] of f (stride W), zero
 * outside the rectangle (running sums: the cost does not grow with r). tmp
 * holds one row or column. */
static void box_mean(float *f, float *tmp, int W, int x0, int x1, int y0, int y1, int r)
{
    const float inv = 1.0f / (float)(2 * r + 1);
    for (int y = y0; y <= y1; y++) {
        float *row = f + (size_t)y * W;
        double s = 0;
        for (int x = x0; x <= x1 && x <= x0 + r; x++)
            s += row[x];
        for (int x = x0; x <= x1; x++) {
            tmp[x - x0] = (float)(s * inv);
            if (x + r + 1 <= x1)
                s += row[x + r + 1];
            if (x - r >= x0)
                s -= row[x - r];
        }
        memcpy(row + x0, tmp, (size_t)(x1 - x0 + 1) * sizeof *tmp);
    }
    for (int x = x0; x <= x1; x++) {
        double s = 0;
        for (int y = y0; y <= y1 && y <= y0 + r; y++)
            s += f[(size_t)y * W + x];
        for (int y = y0; y <= y1; y++) {
            tmp[y - y0] = (float)(s * inv);
            if (y + r + 1 <= y1)
                s += f[(size_t)(y + r + 1) * W + x];
            if (y - r >= y0)
                s -= f[(size_t)(y - r) * W + x];
        }
        for (int y = y0; y <= y1; y++)
            f[(size_t)y * W + x] = tmp[y - y0];
    }
}

/* The darkest face tone of src: the 3rd percentile of the pixels its mesh
 * covers (cov), or 20 when it covers none. */
static float dark_tone(const fm_image *src, const uint8_t *cov)
{
    long hist[256] = {0}, n = 0;
    for (int y = 0; y < src->height; y++)
        for (int x = 0; x < src->width; x++)
            if (cov[(size_t)y * src->width + x]) {
                hist[src->data[(size_t)y * src->stride + x]]++;
                n++;
            }
    if (n == 0)
        return 20.0f;
    long want = n * 3 / 100, acc = 0;
    for (int g = 0; g < 256; g++) {
        acc += hist[g];
        if (acc > want)
            return (float)g;
    }
    return 255.0f;
}

/* Rasterize mesh posed at P / xy / key (front-facing triangles only). */
static void raster_posed(const fmt_relight_mesh *mesh, const float *P, const float *xy, const float *key,
                         uint8_t *keep, int W, int H, float *zbuf, int32_t *tid, float *bary)
{
    for (int t = 0; t < mesh->n_tris; t++) {
        const int32_t *tv = mesh->tris + 3 * (size_t)t;
        float fn[3];
        keep[t] = (uint8_t)fmt__front_facing(P + 3 * (size_t)tv[0], P + 3 * (size_t)tv[1],
                                             P + 3 * (size_t)tv[2], fn);
    }
    for (size_t o = 0; o < (size_t)W * H; o++) {
        zbuf[o] = INFINITY;
        tid[o] = -1;
    }
    fmt__raster(xy, key, mesh->tris, mesh->n_tris, keep, W, H, zbuf, tid, bary);
}

/* reach[o] = 1 for the pixels off the mesh (tid < 0) connected to the border
 * of [x0, x1] x [y0, y1] through pixels off the mesh (4-neighbours). */
static void flood_outside(const int32_t *tid, int W, int x0, int x1, int y0, int y1, uint8_t *reach,
                          int32_t *queue)
{
    long head = 0, tail = 0;
    for (int y = y0; y <= y1; y++)
        for (int x = x0; x <= x1; x++) {
            size_t o = (size_t)y * W + x;
            reach[o] = 0;
            if ((x == x0 || x == x1 || y == y0 || y == y1) && tid[o] < 0) {
                reach[o] = 1;
                queue[tail++] = (int32_t)o;
            }
        }
    while (head < tail) {
        const int32_t o = queue[head++];
        const int x = o % W, y = o / W;
        const int nx[4] = {x - 1, x + 1, x, x}, ny[4] = {y, y, y - 1, y + 1};
        for (int k = 0; k < 4; k++) {
            if (nx[k] < x0 || nx[k] > x1 || ny[k] < y0 || ny[k] > y1)
                continue;
            size_t q = (size_t)ny[k] * W + nx[k];
            if (!reach[q] && tid[q] < 0) {
                reach[q] = 1;
                queue[tail++] = (int32_t)q;
            }
        }
    }
}

fm_status fmt_reexpress_image(const fmt_relight_mesh *mesh, const fm_image *src, const float *x_src,
                              const float *x_new, float focal, uint8_t *dst, float *moved_px)
{
    if (moved_px)
        *moved_px = 0;
    if (!x_src || !x_new || !dst || !fmt__mesh_image_ok(mesh, src, focal))
        return FM_E_ARG;
    const int nv = mesh->n_verts, nt = mesh->n_tris, W = src->width, H = src->height;
    const size_t npx = (size_t)W * H;
    float *Ps = malloc((size_t)nv * 3 * sizeof *Ps), *Pn = malloc((size_t)nv * 3 * sizeof *Pn);
    float *xys = malloc((size_t)nv * 2 * sizeof *xys), *xyn = malloc((size_t)nv * 2 * sizeof *xyn);
    float *key = malloc((size_t)nv * sizeof *key);
    float *zbuf = malloc(npx * sizeof *zbuf), *bary = malloc(npx * 2 * sizeof *bary);
    float *fw = malloc(npx * sizeof *fw), *fx = malloc(npx * sizeof *fx), *fy = malloc(npx * sizeof *fy);
    float *tmp = malloc((size_t)(W > H ? W : H) * sizeof *tmp);
    int32_t *tid = malloc(npx * sizeof *tid), *queue = malloc(npx * sizeof *queue);
    uint8_t *keep = malloc((size_t)nt), *cov = calloc(npx, 1), *reach = calloc(npx, 1);
    fm_status st = FM_E_NOMEM;
    if (!Ps || !Pn || !xys || !xyn || !key || !zbuf || !bary || !fw || !fx || !fy || !tmp || !tid || !queue ||
        !keep || !cov || !reach)
        goto out;
    st = FM_OK;
    for (int y = 0; y < H; y++)
        memcpy(dst + (size_t)y * W, src->data + (size_t)y * src->stride, (size_t)W);

    /* 1. which pixels of the shot show its face */
    fmt__pose_mesh(mesh, x_src, focal, W, H, Ps, xys, key);
    raster_posed(mesh, Ps, xys, key, keep, W, H, zbuf, tid, NULL);
    for (size_t o = 0; o < npx; o++)
        cov[o] = tid[o] >= 0;
    const float dark = dark_tone(src, cov);

    /* 2. the new mesh and the backward displacement of its pixels */
    fmt__pose_mesh(mesh, x_new, focal, W, H, Pn, xyn, key);
    raster_posed(mesh, Pn, xyn, key, keep, W, H, zbuf, tid, bary);
    int bx0 = W, by0 = H, bx1 = -1, by1 = -1;
    for (int y = 0; y < H; y++)
        for (int x = 0; x < W; x++)
            if (tid[(size_t)y * W + x] >= 0) {
                bx0 = x < bx0 ? x : bx0;
                bx1 = x > bx1 ? x : bx1;
                by0 = y < by0 ? y : by0;
                by1 = y > by1 ? y : by1;
            }
    if (bx1 < 0)
        goto out; /* the face is not in the image: the copy is the shot */
    /* the smoothing radius: a sixteenth of the face's width */
    const int r = (bx1 - bx0 + 1) / 16 > 3 ? (bx1 - bx0 + 1) / 16 : 3;
    const int x0 = bx0 - 3 * r > 0 ? bx0 - 3 * r : 0, x1 = bx1 + 3 * r < W - 1 ? bx1 + 3 * r : W - 1;
    const int y0 = by0 - 3 * r > 0 ? by0 - 3 * r : 0, y1 = by1 + 3 * r < H - 1 ? by1 + 3 * r : H - 1;
    float moved = 0;
    for (int y = y0; y <= y1; y++)
        for (int x = x0; x <= x1; x++) {
            size_t o = (size_t)y * W + x;
            fw[o] = fx[o] = fy[o] = 0;
            if (tid[o] < 0)
                continue;
            const int32_t *tv = mesh->tris + 3 * (size_t)tid[o];
            const float l1 = bary[2 * o], l2 = bary[2 * o + 1], l0 = 1 - l1 - l2;
            const float u = l0 * xys[2 * (size_t)tv[0]] + l1 * xys[2 * (size_t)tv[1]] + l2 * xys[2 * (size_t)tv[2]];
            const float v = l0 * xys[2 * (size_t)tv[0] + 1] + l1 * xys[2 * (size_t)tv[1] + 1] +
                            l2 * xys[2 * (size_t)tv[2] + 1];
            if (!(fabsf(u) < 1e8f && fabsf(v) < 1e8f)) { /* a corner behind the camera in the shot */
                tid[o] = -1;
                continue;
            }
            fw[o] = 1;
            fx[o] = u - (float)x;
            fy[o] = v - (float)y;
            float m = sqrtf(fx[o] * fx[o] + fy[o] * fy[o]);
            moved = m > moved ? m : moved;
        }
    if (moved_px)
        *moved_px = moved;
    /* 3.-4. the field off the mesh, the holes, and the new image */
    flood_outside(tid, W, x0, x1, y0, y1, reach, queue);
    for (int pass = 0; pass < 2; pass++) {
        box_mean(fw, tmp, W, x0, x1, y0, y1, r);
        box_mean(fx, tmp, W, x0, x1, y0, y1, r);
        box_mean(fy, tmp, W, x0, x1, y0, y1, r);
    }
    for (int y = y0; y <= y1; y++)
        for (int x = x0; x <= x1; x++) {
            size_t o = (size_t)y * W + x;
            float u = (float)x, v = (float)y;
            if (tid[o] >= 0) {
                const int32_t *tv = mesh->tris + 3 * (size_t)tid[o];
                const float l1 = bary[2 * o], l2 = bary[2 * o + 1], l0 = 1 - l1 - l2;
                u = l0 * xys[2 * (size_t)tv[0]] + l1 * xys[2 * (size_t)tv[1]] + l2 * xys[2 * (size_t)tv[2]];
                v = l0 * xys[2 * (size_t)tv[0] + 1] + l1 * xys[2 * (size_t)tv[1] + 1] +
                    l2 * xys[2 * (size_t)tv[2] + 1];
            } else if (fw[o] > 1e-4f) {
                /* the mean displacement of the mesh pixels nearby; off the
                 * face it fades with the share of them (a half at the edge) */
                float fade = reach[o] ? (2 * fw[o] < 1 ? 2 * fw[o] : 1) : 1;
                u += fade * fx[o] / fw[o];
                v += fade * fy[o] / fw[o];
            }
            /* a hole pixel whose source is on the shot's face: a candidate
             * for the dark fill (reach 2), decided below */
            if (tid[o] < 0 && !reach[o]) {
                int qx = (int)lroundf(u), qy = (int)lroundf(v);
                if (qx >= 0 && qx < W && qy >= 0 && qy < H && cov[(size_t)qy * W + qx])
                    reach[o] = 2;
            }
            long q = lroundf(sample_bilinear(src, u, v));
            dst[o] = (uint8_t)(q < 0 ? 0 : q > 255 ? 255 : q);
        }
    /* The dark fill where the candidates survive a morphological opening:
     * one-pixel cracks between triangles that turn away keep the warped
     * colour, a mouth that opened is dark. */
    for (int y = y0 + 1; y < y1; y++)
        for (int x = x0 + 1; x < x1; x++) {
            size_t o = (size_t)y * W + x;
            if (reach[o] == 2 && (reach[o - 1] & 2) && (reach[o + 1] & 2) && (reach[o - W] & 2) &&
                (reach[o + W] & 2))
                reach[o] = 3;
        }
    for (int y = y0 + 1; y < y1; y++)
        for (int x = x0 + 1; x < x1; x++) {
            size_t o = (size_t)y * W + x;
            if (reach[o] >= 2 && (reach[o] == 3 || reach[o - 1] == 3 || reach[o + 1] == 3 ||
                                  reach[o - W] == 3 || reach[o + W] == 3))
                dst[o] = (uint8_t)lroundf(dark);
        }
out:
    free(Ps);
    free(Pn);
    free(xys);
    free(xyn);
    free(key);
    free(zbuf);
    free(bary);
    free(fw);
    free(fx);
    free(fy);
    free(tmp);
    free(tid);
    free(queue);
    free(keep);
    free(cov);
    free(reach);
    return st;
}

typedef struct reexpress_job {
    const fmt_relight_mesh *mesh;
    int n_shots;
    const fm_image *images;
    const float *x;
    float focal;
    const float *xn;
    uint8_t *out;
} reexpress_job;

static fm_status reexpress_item(void *ctx, int item)
{
    const reexpress_job *j = ctx;
    const int dim = fmt_dim(j->mesh->n_expr), i = item % j->n_shots;
    const size_t npx = (size_t)j->images[0].width * j->images[0].height;
    return fmt_reexpress_image(j->mesh, &j->images[i], j->x + (size_t)i * dim, j->xn + (size_t)item * dim,
                               j->focal, j->out + (size_t)item * npx, NULL);
}

fm_status fmt_reexpress_shots(const fmt_relight_mesh *mesh, int n_shots, const fm_image *images,
                              const float *x, float focal, int n_copies, float gain_lo, float gain_hi,
                              uint64_t seed, int threads, uint8_t **out_px, float **out_x)
{
    if (!out_px || !out_x)
        return FM_E_ARG;
    *out_px = NULL;
    *out_x = NULL;
    if (!mesh || !images || !x || n_shots < 1 || n_copies < 1 || n_copies > 255 || threads < 1 ||
        !(gain_lo >= 0 && gain_hi >= gain_lo && gain_hi <= 16))
        return FM_E_ARG;
    const int W = images[0].width, H = images[0].height, dim = fmt_dim(mesh->n_expr);
    for (int i = 0; i < n_shots; i++)
        if (fm_image_check(&images[i]) != FM_OK || images[i].width != W || images[i].height != H ||
            images[i].pixel_step != 1)
            return FM_E_ARG;
    const int n = n_copies * n_shots;
    uint8_t *buf = malloc((size_t)n * W * H);
    float *xn = malloc((size_t)n * dim * sizeof *xn);
    if (!buf || !xn) {
        free(buf);
        free(xn);
        return FM_E_NOMEM;
    }
    double *G = malloc((size_t)(mesh->n_expr > 0 ? mesh->n_expr : 1) * (mesh->n_expr > 0 ? mesh->n_expr : 1) *
                       sizeof *G);
    if (!G) {
        free(buf);
        free(xn);
        return FM_E_NOMEM;
    }
    fmt_reexpress_gram(mesh, G);
    for (int item = 0; item < n; item++) {
        fmt__rng r;
        fmt__rng_seed(&r, seed, GAIN_STREAM, (uint64_t)item);
        float gain = gain_lo + (gain_hi - gain_lo) * (float)fmt__rng_uniform(&r);
        fmt_reexpress_motion(mesh->n_expr, n_shots, x, item % n_shots, gain, G, xn + (size_t)item * dim);
    }
    free(G);
    reexpress_job job = {mesh, n_shots, images, x, focal, xn, buf};
    fm_status st = fmt__parallel(n, threads, reexpress_item, &job);
    if (st != FM_OK) {
        free(buf);
        free(xn);
        return st;
    }
    *out_px = buf;
    *out_x = xn;
    return FM_OK;
}
