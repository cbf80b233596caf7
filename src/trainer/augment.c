/*
 * augment.c - training-set construction (paper §2.2). For every setup image i
 * with fitted x_i^s = (a_i, R_i, T_i), the initial guesses x_ij^c are
 *   - (a_i,  R_i,  T_i + D) for D on a jittered g x g x g grid (g = 3: 27),
 *   - (a_i,  R_i', T_i + D) for every other image i', aug_rot random D each,
 *   - (a_i', R_i,  T_i + D) for every other image i', aug_expr random D each.
 * The grid spans +-grid_xy * s (x, y) and +-grid_z * s (z), s the face size;
 * each node is jittered uniformly by up to a quarter of the grid step; random
 * D are uniform in the same box. Each image draws from its own random stream.
 */
#include <math.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

#include "runtime/geometry.h"
#include "runtime/sample.h"
#include "train.h"

#define AUG_STREAM 0x61756731u /* "aug1" */
#define LIGHT_STREAM 0x6c696731u /* "lig1": which image (own or relit) a sample uses */
#define REEXPR_STREAM 0x72787331u /* "rxs1": which samples train on a re-expressed copy */
#define CROP_STREAM 0x63727031u /* "crp1": which samples see a frame border through the face */

static void random_delta(fmt__rng *r, const float half[3], float d[3])
{
    for (int a = 0; a < 3; a++)
        d[a] = (float)((2.0 * fmt__rng_uniform(r) - 1.0) * half[a]);
}

static int grid_side(int n)
{
    int g = 0;
    while ((g + 1) * (g + 1) * (g + 1) <= n)
        g++;
    return g;
}

void fmt__train_set_free(fmt__train_set *s)
{
    free(s->shot);
    free(s->expr_src);
    free(s->rot_src);
    free(s->trans);
    free(s->light);
    free(s->crop);
    memset(s, 0, sizeof *s);
}

static int cmp_xy(const void *a, const void *b)
{
    const float *p = a, *q = b;
    if (p[0] != q[0])
        return p[0] < q[0] ? -1 : 1;
    return (p[1] > q[1]) - (p[1] < q[1]);
}

static double cross_xy(const float *o, const float *a, const float *b)
{
    return ((double)a[0] - o[0]) * ((double)b[1] - o[1]) -
           ((double)a[1] - o[1]) * ((double)b[0] - o[0]);
}

int fmt__convex_hull(float *pts, int n, float *hull)
{
    qsort(pts, (size_t)n, 2 * sizeof *pts, cmp_xy);
    int k = 0;
    for (int pass = 0; pass < 2; pass++) {
        const int base = k;
        for (int i = 0; i < n; i++) {
            const float *q = pts + 2 * (pass ? n - 1 - i : i);
            while (k >= base + 2 && cross_xy(hull + 2 * (k - 2), hull + 2 * (k - 1), q) <= 0)
                k--;
            hull[2 * k] = q[0], hull[2 * k + 1] = q[1];
            k++;
        }
        k--; /* the last point starts the other chain */
    }
    return k < 3 ? 0 : k;
}

int fmt__inside_hull(const float *hull, int n, float x, float y)
{
    const float q[2] = {x, y};
    for (int i = 0; i < n; i++)
        if (cross_xy(hull + 2 * i, hull + 2 * ((i + 1) % n), q) < -1e-9)
            return 0;
    return 1;
}

int fmt__box_of_points(const float *uv, int n, float box[4])
{
    int used = 0;
    for (int k = 0; k < n; k++) {
        const float u = uv[2 * k], v = uv[2 * k + 1];
        if (!(u == u) || !(v == v) || fabsf(u) > 1e30f || fabsf(v) > 1e30f)
            continue;
        if (used++ == 0) {
            box[0] = box[2] = u;
            box[1] = box[3] = v;
        }
        box[0] = u < box[0] ? u : box[0];
        box[1] = v < box[1] ? v : box[1];
        box[2] = u > box[2] ? u : box[2];
        box[3] = v > box[3] ? v : box[3];
    }
    return used;
}

float *fmt__shot_boxes(const fmt_train_input *in)
{
    const int ne = in->n_expr, nl = in->n_landmarks;
    float *boxes = malloc((size_t)in->n_shots * 4 * sizeof *boxes);
    float *work = malloc((size_t)nl * 5 * sizeof *work); /* the blend (3 nl), then the pixels (2 nl) */
    if (!boxes || !work) {
        free(boxes);
        free(work);
        return NULL;
    }
    float *uv = work + 3 * (size_t)nl;
    fm__camera cam;
    fm__camera_init(&cam, in->focal, in->image_w, in->image_h);
    for (int i = 0; i < in->n_shots; i++) {
        const float *x = in->setup_x + (size_t)i * (size_t)fmt_dim(ne);
        fm__blend_points(in->b0, in->deltas, ne, nl, x, work);
        for (int k = 0; k < nl; k++) {
            float p[3];
            fm__quat_rotate(x + ne, work + 3 * k, p);
            for (int a = 0; a < 3; a++)
                p[a] += x[ne + 4 + a];
            if (!fm__project(&cam, p, uv + 2 * k))
                uv[2 * k] = uv[2 * k + 1] = NAN;
        }
        float *box = boxes + 4 * (size_t)i;
        if (!fmt__box_of_points(uv, nl, box)) {
            box[0] = box[1] = 0;
            box[2] = (float)in->image_w;
            box[3] = (float)in->image_h;
        }
    }
    free(work);
    return boxes;
}

static int16_t clamp_px(float v, int lo, int hi)
{
    int q = v == v ? (int)floorf(v + 0.5f) : lo;
    return (int16_t)(q < lo ? lo : q > hi ? hi : q);
}

/* One or two sides of the image cut (three in four: one), each at a line a
 * uniform 0-45 % of the way across the face box from its outer edge: the
 * face leaves the frame by up to almost half, as a user leaning in or
 * walking past a webcam's edge does. Five draws whatever the outcome. */
void fmt__draw_crop(fmt__rng *r, double share, const float box[4], int W, int H, int16_t c[4])
{
    c[0] = c[1] = 0;
    c[2] = (int16_t)W;
    c[3] = (int16_t)H;
    const int pick = fmt__rng_uniform(r) < share;
    const int side = fmt__rng_int(r, 4); /* 0 left, 1 top, 2 right, 3 bottom */
    const int two = fmt__rng_uniform(r) < 0.25;
    const float u0 = (float)(0.45 * fmt__rng_uniform(r)), u1 = (float)(0.45 * fmt__rng_uniform(r));
    if (!pick)
        return;
    const float bw = box[2] - box[0], bh = box[3] - box[1];
    for (int q = 0; q < 1 + two; q++) {
        const float u = q ? u1 : u0;
        switch ((side + q) & 3) { /* the second side is the next one round */
        case 0: c[0] = clamp_px(box[0] + u * bw, 0, W - 2); break;
        case 1: c[1] = clamp_px(box[1] + u * bh, 0, H - 2); break;
        case 2: c[2] = clamp_px(box[2] - u * bw, 2, W); break;
        default: c[3] = clamp_px(box[3] - u * bh, 2, H); break;
        }
    }
    /* at least 2 x 2 pixels */
    if (c[2] - c[0] < 2)
        c[2] = (int16_t)(c[0] + 2);
    if (c[3] - c[1] < 2)
        c[3] = (int16_t)(c[1] + 2);
}

void fmt__crop_view(const fm_image *img, const int16_t c[4], fm_image *view, int32_t off[2])
{
    *view = *img;
    off[0] = off[1] = 0;
    if (c[0] == 0 && c[1] == 0 && c[2] == img->width && c[3] == img->height)
        return;
    view->data += (ptrdiff_t)c[1] * img->stride + (ptrdiff_t)c[0] * img->pixel_step;
    view->width = c[2] - c[0];
    view->height = c[3] - c[1];
    off[0] = (int32_t)c[0] << FM_SAMPLE_FRAC_BITS;
    off[1] = (int32_t)c[1] << FM_SAMPLE_FRAC_BITS;
}

/* The frame-border windows (fmt_train_params crop_share), from a stream of
 * their own drawn for every sample, so that no other draw changes. */
static fm_status draw_crops(const fmt_train_input *in, const fmt_train_params *p, fmt__train_set *out)
{
    out->crop = malloc((size_t)out->n * 4 * sizeof *out->crop);
    float *boxes = fmt__shot_boxes(in);
    if (!out->crop || !boxes) {
        free(boxes);
        return FM_E_NOMEM;
    }
    fmt__rng r;
    fmt__rng_seed(&r, p->seed, CROP_STREAM, 0);
    for (int k = 0; k < out->n; k++)
        fmt__draw_crop(&r, p->crop_share, boxes + 4 * (size_t)out->shot[k], in->image_w, in->image_h,
                       out->crop + 4 * (size_t)k);
    free(boxes);
    return FM_OK;
}

fm_status fmt__augment(const fmt_train_input *in, const fmt_train_params *p, fmt__train_set *out)
{
    memset(out, 0, sizeof *out);
    const int ns = in->n_shots, dim = fmt_dim(in->n_expr);
    const int g = grid_side(p->aug_grid < 0 ? 0 : p->aug_grid);
    const int n_rot = p->aug_rot < 0 ? 0 : p->aug_rot, n_ex = p->aug_expr < 0 ? 0 : p->aug_expr;
    const long per = (long)g * g * g + (long)(ns - 1) * (n_rot + n_ex);
    if (ns < 1 || ns > 65535 || per < 1 || per * ns > 0x7fffffffL / 16)
        return FM_E_ARG;
    const int n = (int)(per * ns);
    out->shot = malloc((size_t)n * sizeof *out->shot);
    out->expr_src = malloc((size_t)n * sizeof *out->expr_src);
    out->rot_src = malloc((size_t)n * sizeof *out->rot_src);
    out->trans = malloc((size_t)n * 3 * sizeof *out->trans);
    out->light = calloc((size_t)n, sizeof *out->light);
    if (!out->shot || !out->expr_src || !out->rot_src || !out->trans || !out->light) {
        fmt__train_set_free(out);
        return FM_E_NOMEM;
    }
    const float s = fm__face_size(in->b0, in->n_landmarks);
    const float half[3] = {p->grid_xy * s, p->grid_xy * s, p->grid_z * s};
    int j = 0;
    for (int i = 0; i < ns; i++) {
        fmt__rng r;
        fmt__rng_seed(&r, p->seed, AUG_STREAM, (uint64_t)i);
        const float *T = in->setup_x + (size_t)i * dim + in->n_expr + 4;
        for (int c = 0; c < g * g * g; c++, j++) {
            const int idx[3] = {c % g, (c / g) % g, c / (g * g)};
            float *t = out->trans + 3 * (size_t)j;
            for (int a = 0; a < 3; a++) {
                /* node in [-half, half]; a 1-node grid is the fitted T. */
                float step = g > 1 ? 2.0f * half[a] / (float)(g - 1) : 0.0f;
                float node = g > 1 ? -half[a] + step * (float)idx[a] : 0.0f;
                float jit = (float)((fmt__rng_uniform(&r) - 0.5) * 0.5) * step;
                t[a] = T[a] + node + jit;
            }
            out->shot[j] = out->expr_src[j] = out->rot_src[j] = (uint16_t)i;
        }
        for (int pass = 0; pass < 2; pass++) {
            const int reps = pass == 0 ? n_rot : n_ex;
            for (int o = 0; o < ns; o++) {
                if (o == i)
                    continue;
                for (int k = 0; k < reps; k++, j++) {
                    float d[3];
                    random_delta(&r, half, d);
                    for (int a = 0; a < 3; a++)
                        out->trans[3 * (size_t)j + a] = T[a] + d[a];
                    out->shot[j] = (uint16_t)i;
                    out->rot_src[j] = (uint16_t)(pass == 0 ? o : i);
                    out->expr_src[j] = (uint16_t)(pass == 0 ? i : o);
                }
            }
        }
    }
    out->n = j;
    /* The relit copies (a stream of their own, so a model without them is the
     * same as before they existed): each sample keeps its shot's own image, or
     * with probability relight_share trains on one of its relit copies. */
    const int nr = in->n_relit > 0 && in->relit ? (in->n_relit > 255 ? 255 : in->n_relit) : 0;
    out->n_relit = nr;
    if (nr > 0 && p->relight_share > 0) {
        fmt__rng r;
        fmt__rng_seed(&r, p->seed, LIGHT_STREAM, 0);
        for (int k = 0; k < j; k++)
            if (fmt__rng_uniform(&r) < (double)p->relight_share)
                out->light[k] = (uint8_t)(1 + fmt__rng_int(&r, nr));
    }
    /* The re-expressed copies: a stream of their own again, drawn for every
     * sample so that the choice does not depend on the relit draws. */
    const int nx = in->n_reexpr > 0 && in->reexpr && in->reexpr_x ? in->n_reexpr : 0;
    if (nx > 0 && nr + nx <= 255 && p->reexpr_share > 0) {
        fmt__rng r;
        fmt__rng_seed(&r, p->seed, REEXPR_STREAM, 0);
        for (int k = 0; k < j; k++) {
            int pick = fmt__rng_uniform(&r) < (double)p->reexpr_share;
            int copy = fmt__rng_int(&r, nx);
            if (pick && out->light[k] == 0)
                out->light[k] = (uint8_t)(1 + nr + copy);
        }
    }
    if (p->crop_share > 0) {
        fm_status st = draw_crops(in, p, out);
        if (st != FM_OK) {
            fmt__train_set_free(out);
            return st;
        }
    }
    return FM_OK;
}

int fmt__train_set_target(const fmt_train_input *in, const fmt__train_set *s, int j)
{
    const int l = s->light ? s->light[j] : 0;
    return l <= s->n_relit ? s->shot[j] : (l - s->n_relit) * in->n_shots + s->shot[j];
}

const fm_image *fmt__train_set_image(const fmt_train_input *in, const fmt__train_set *s, int j)
{
    const int l = s->light ? s->light[j] : 0;
    if (l == 0)
        return &in->images[s->shot[j]];
    if (l <= s->n_relit)
        return &in->relit[(size_t)(l - 1) * in->n_shots + s->shot[j]];
    return &in->reexpr[(size_t)(l - 1 - s->n_relit) * in->n_shots + s->shot[j]];
}

void fmt__to_window(int32_t *xy, int n, const int32_t off[2])
{
    if (off[0] | off[1])
        for (int p = 0; p < n; p++) { /* no overflow: |xy| <= 2^30, the offset < 2^23 */
            xy[2 * p] -= off[0];
            xy[2 * p + 1] -= off[1];
        }
}

void fmt__train_set_view(const fmt_train_input *in, const fmt__train_set *s, int j, fm_image *view,
                         int32_t off[2])
{
    const fm_image *img = fmt__train_set_image(in, s, j);
    const int16_t full[4] = {0, 0, (int16_t)img->width, (int16_t)img->height};
    fmt__crop_view(img, s->crop ? s->crop + 4 * (size_t)j : full, view, off);
}

void fmt__train_set_init_x(const fmt__train_set *s, const float *setup_x, int n_expr, int j,
                           float *x)
{
    const int dim = fmt_dim(n_expr);
    memcpy(x, setup_x + (size_t)s->expr_src[j] * dim, (size_t)n_expr * sizeof *x);
    memcpy(x + n_expr, setup_x + (size_t)s->rot_src[j] * dim + n_expr, 4 * sizeof *x);
    memcpy(x + n_expr + 4, s->trans + 3 * (size_t)j, 3 * sizeof *x);
}
