/*
 * contour.c - candidate surface points of the silhouette landmarks (the
 * approach of Cao et al. for contour landmarks): points along the horizontal
 * section of the fitted user's face through each jaw landmark, stored as the
 * user's blendshapes there, for the runtime to pick the one on the silhouette
 * of the current pose. See contour.h and docs/runtime.md.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "contour.h"
#include "runtime/format/model_format.h"
#include "runtime/geometry.h"

/* One crossing of the section plane by a mesh edge: vertices a, b, weight of b. */
typedef struct xing {
    int a, b;
    float t;
    float x, z;
} xing;

static xing edge_cross(const float *B0, int a, int b, float y0)
{
    const float *pa = B0 + 3 * (size_t)a, *pb = B0 + 3 * (size_t)b;
    xing r = {a, b, 0, 0, 0};
    float den = pb[1] - pa[1];
    r.t = den != 0 ? (y0 - pa[1]) / den : 0.5f;
    r.x = pa[0] + r.t * (pb[0] - pa[0]);
    r.z = pa[2] + r.t * (pb[2] - pa[2]);
    return r;
}

/* out[0..2] = the sum over the 4 weighted vertices of src (blocks of nv * 3). */
static void interp(const float *src, const int v[4], const float w[4], float out[3])
{
    for (int c = 0; c < 3; c++) {
        float s = 0;
        for (int i = 0; i < 4; i++)
            s += w[i] * src[3 * (size_t)v[i] + (size_t)c];
        out[c] = s;
    }
}

/* 1: a silhouette landmark off the midline, with a side contour to slide along. */
static int is_side(const float *p, float cx, float width) { return fabsf(p[0] - cx) > 0.15f * width; }

/* The fitted blendshapes (b0[3], deltas at stride nc3 per expression) at the
 * mean, weighted by wshot[shot], of the surface points the fit slid landmark k
 * to; the landmark's own point when no weighted shot has a usable slide. */
static void slid_mean(const fmt_fit_result *fit, int k, const double *wshot, float *b0, float *deltas,
                      size_t nc3)
{
    const int nl = fit->n_landmarks, ne = fit->n_expr, nv = fit->n_verts;
    double acc[3] = {0, 0, 0}, wsum = 0;
    for (int sh = 0; sh < fit->n_shots; sh++) {
        const fmf_landmark *l = &fit->shot_lm[(size_t)sh * (size_t)nl + (size_t)k];
        for (int t = 0; t < 3; t++)
            if (l->v[t] >= 0 && l->v[t] < nv) {
                wsum += wshot[sh] * (double)l->w[t];
                for (int d = 0; d < 3; d++)
                    acc[d] += wshot[sh] * (double)l->w[t] * fit->B0[3 * (size_t)l->v[t] + (size_t)d];
            }
    }
    if (!(wsum > 1e-9)) { /* no usable slides: the landmark's own point */
        for (int d = 0; d < 3; d++)
            b0[d] = fit->lm_b0[3 * (size_t)k + (size_t)d];
        for (int e = 0; e < ne; e++)
            for (int d = 0; d < 3; d++)
                deltas[(size_t)e * nc3 + (size_t)d] = fit->lm_deltas[((size_t)e * (size_t)nl + (size_t)k) * 3 + (size_t)d];
        return;
    }
    for (int d = 0; d < 3; d++)
        b0[d] = (float)(acc[d] / wsum);
    for (int e = 0; e < ne; e++)
        for (int d = 0; d < 3; d++) {
            double v = 0;
            for (int sh = 0; sh < fit->n_shots; sh++) {
                const fmf_landmark *l = &fit->shot_lm[(size_t)sh * (size_t)nl + (size_t)k];
                for (int t = 0; t < 3; t++)
                    if (l->v[t] >= 0 && l->v[t] < nv && wshot[sh] != 0)
                        v += wshot[sh] * (double)l->w[t] *
                             fit->deltas[((size_t)e * (size_t)nv + (size_t)l->v[t]) * 3 + (size_t)d];
            }
            deltas[(size_t)e * nc3 + (size_t)d] = (float)(v / wsum);
        }
}

/* The yaw of the camera seen from the head in shot sh, radians (as the
 * runtime computes it: atan2(v.x, v.z) of v = R^-1 (-T)). */
static float shot_yaw(const fmt_fit_result *fit, int sh)
{
    const int ne = fit->n_expr;
    const float *xs = fit->x + (size_t)sh * (size_t)(ne + 7);
    const float qc[4] = {xs[ne], -xs[ne + 1], -xs[ne + 2], -xs[ne + 3]};
    const float mt[3] = {-xs[ne + 4], -xs[ne + 5], -xs[ne + 6]};
    float v[3];
    fm__quat_rotate(qc, mt, v);
    return atan2f(v[0], v[2]);
}

/* The yaw map of landmark k from the fit's slides: candidate j is the
 * kernel-weighted mean of the points the fit slid k to in the shots whose yaw
 * is near knot j, the knots spread evenly over the setup's yaws, so the
 * runtime's index c0 + c1 * yaw is linear from the smallest to the largest
 * setup yaw (clamped beyond). Writes candidates ci * n_cand .. + n_cand - 1
 * and map entries 2 ci, 2 ci + 1. yaw: the shots' yaws; w: n_shots scratch. */
static void yaw_map_build(const fmt_fit_result *fit, int k, int ci, int n_cand, const float *yaw, double *w,
                          fmt_model *m)
{
    const size_t nc3 = (size_t)m->n_contour * (size_t)n_cand * 3;
    float ymin = yaw[0], ymax = yaw[0];
    for (int sh = 1; sh < fit->n_shots; sh++) {
        ymin = yaw[sh] < ymin ? yaw[sh] : ymin;
        ymax = yaw[sh] > ymax ? yaw[sh] : ymax;
    }
    const float deg = 3.14159265f / 180.0f, span = ymax - ymin;
    const double step = n_cand > 1 ? (double)span / (n_cand - 1) : 0.0;
    const double band = step > FMT_CONTOUR_BAND_DEG * deg ? step : FMT_CONTOUR_BAND_DEG * deg;
    for (int j = 0; j < n_cand; j++) {
        const double knot = (double)ymin + step * j;
        for (int sh = 0; sh < fit->n_shots; sh++) {
            const double u = ((double)yaw[sh] - knot) / band;
            w[sh] = exp(-0.5 * u * u);
        }
        const size_t o = ((size_t)ci * (size_t)n_cand + (size_t)j) * 3;
        slid_mean(fit, k, w, m->cand_b0 + o, m->cand_deltas + o, nc3);
    }
    const float c1 = n_cand > 1 && span > 1e-6f ? (float)(n_cand - 1) / span : 0.0f;
    m->contour_map[2 * ci] = -c1 * ymin;
    m->contour_map[2 * ci + 1] = c1;
}

fm_status fmt_contour_build(const fmf_face *face, const fmt_fit_result *fit, int n_cand,
                            float front_deg, float back_deg, fmt_model *m)
{
    if (!face || !fit || !m || n_cand < 1 || n_cand > 32)
        return FM_E_ARG;
    free(m->contour_landmark);
    free(m->cand_b0);
    free(m->cand_deltas);
    free(m->contour_map);
    m->contour_landmark = NULL;
    m->contour_map = NULL;
    m->cand_b0 = m->cand_deltas = NULL;
    m->n_contour = m->n_cand = 0;
    const int nl = fit->n_landmarks, ne = fit->n_expr, nv = fit->n_verts;
    if (face->n_tris <= 0 || !face->tris || !fit->B0 || (ne > 0 && !fit->deltas) || !fit->lm_b0 ||
        nv != face->n_verts || nl != face->n_landmarks || nl < 1)
        return FM_OK;
    const float *lb = fit->lm_b0;
    float cx = 0, cz = 0, xmin = lb[0], xmax = lb[0];
    for (int k = 0; k < nl; k++) {
        cx += lb[3 * k];
        cz += lb[3 * k + 2];
        xmin = lb[3 * k] < xmin ? lb[3 * k] : xmin;
        xmax = lb[3 * k] > xmax ? lb[3 * k] : xmax;
    }
    cx /= (float)nl;
    const float width = xmax - xmin;
    cz = cz / (float)nl - 0.5f * width;
    const int use_fit = fit->shot_lm && fit->x && fit->n_shots > 0;
    int nc = 0;
    for (int k = 0; k < nl; k++)
        nc += face->landmarks[k].silhouette && (use_fit || is_side(lb + 3 * k, cx, width));
    if (nc == 0 || !(width > 0))
        return FM_OK;
    const size_t nc3 = (size_t)nc * (size_t)n_cand * 3;
    m->contour_landmark = malloc((size_t)nc * sizeof *m->contour_landmark);
    m->cand_b0 = malloc(nc3 * sizeof(float));
    m->cand_deltas = malloc((nc3 * (size_t)ne + 1) * sizeof(float));
    m->contour_map = calloc((size_t)nc * 2, sizeof(float));
    xing *seg = use_fit ? NULL : malloc((size_t)face->n_tris * 2 * sizeof *seg);
    float *yaw = use_fit ? malloc((size_t)fit->n_shots * sizeof *yaw) : NULL;
    double *w = use_fit ? malloc((size_t)fit->n_shots * sizeof *w) : NULL;
    if (!m->contour_landmark || !m->cand_b0 || !m->cand_deltas || !m->contour_map || (use_fit ? !yaw || !w : !seg)) {
        free(seg);
        free(yaw);
        free(w);
        free(m->contour_map);
        m->contour_map = NULL;
        free(m->contour_landmark);
        free(m->cand_b0);
        free(m->cand_deltas);
        m->contour_landmark = NULL;
        m->cand_b0 = m->cand_deltas = NULL;
        return FM_E_NOMEM;
    }
    m->n_contour = nc;
    if (use_fit) {
        /* what the fit's sliding silhouettes measured on the setup images,
         * carried to new poses by the yaw (docs/runtime.md) */
        for (int sh = 0; sh < fit->n_shots; sh++)
            yaw[sh] = shot_yaw(fit, sh);
        int ci = 0;
        for (int k = 0; k < nl; k++)
            if (face->landmarks[k].silhouette) {
                yaw_map_build(fit, k, ci, n_cand, yaw, w, m);
                m->contour_landmark[ci++] = k;
            }
    }
    const float deg = 3.14159265f / 180.0f;
    int ci = 0;
    for (int k = 0; k < nl && !use_fit; k++) {
        const float *p = lb + 3 * k;
        if (!face->landmarks[k].silhouette || !is_side(p, cx, width))
            continue;
        const float th_k = atan2f(p[0] - cx, p[2] - cz), side = p[0] > cx ? 1.0f : -1.0f;
        const float y0 = p[1], lo = th_k - side * front_deg * deg, hi = th_k + side * back_deg * deg;
        /* the section segments of the plane y = y0 */
        int nseg = 0;
        for (int t = 0; t < face->n_tris; t++) {
            const int32_t *tv = face->tris + 3 * (size_t)t;
            if (tv[0] < 0 || tv[0] >= nv || tv[1] < 0 || tv[1] >= nv || tv[2] < 0 || tv[2] >= nv)
                continue;
            xing e[2];
            int ne2 = 0;
            for (int j = 0; j < 3 && ne2 < 2; j++) {
                int a = tv[j], b = tv[(j + 1) % 3];
                float ya = fit->B0[3 * (size_t)a + 1] - y0, yb = fit->B0[3 * (size_t)b + 1] - y0;
                if ((ya < 0) != (yb < 0))
                    e[ne2++] = edge_cross(fit->B0, a, b, y0);
            }
            if (ne2 == 2) {
                seg[2 * nseg] = e[0];
                seg[2 * nseg + 1] = e[1];
                nseg++;
            }
        }
        /* the rays start on the axis at the landmark's distance from it */
        float r_k = hypotf(p[0] - cx, p[2] - cz);
        for (int j = 0; j < n_cand; j++) {
            float f = n_cand > 1 ? (float)j / (float)(n_cand - 1) : 0.5f;
            float th = lo + (hi - lo) * f;
            float dx = sinf(th), dz = cosf(th);
            float best = -1;
            int bi = -1;
            float bu = 0;
            for (int s = 0; s < nseg; s++) {
                const xing *a = &seg[2 * s], *b = &seg[2 * s + 1];
                /* (cx, cz) + r (dx, dz) = a + u (b - a) */
                float ex = b->x - a->x, ez = b->z - a->z;
                float det = dx * (-ez) - dz * (-ex);
                if (fabsf(det) < 1e-12f)
                    continue;
                float rx = a->x - cx, rz = a->z - cz;
                float r = (rx * (-ez) - rz * (-ex)) / det;
                float u = (dx * rz - dz * rx) / det;
                if (u < 0 || u > 1 || r < 0.5f * r_k || r > 1.5f * r_k)
                    continue;
                if (r > best) {
                    best = r;
                    bi = s;
                    bu = u;
                }
            }
            float *ob = m->cand_b0 + ((size_t)ci * (size_t)n_cand + (size_t)j) * 3;
            if (bi < 0) { /* no crossing: the landmark's own point */
                memcpy(ob, p, 3 * sizeof(float));
                for (int e = 0; e < ne; e++)
                    memcpy(m->cand_deltas + (size_t)e * nc3 + (size_t)(ob - m->cand_b0),
                           fit->lm_deltas + ((size_t)e * (size_t)nl + (size_t)k) * 3,
                           3 * sizeof(float));
                continue;
            }
            const xing *a = &seg[2 * bi], *b = &seg[2 * bi + 1];
            int v[4] = {a->a, a->b, b->a, b->b};
            float wt[4] = {(1 - bu) * (1 - a->t), (1 - bu) * a->t, bu * (1 - b->t), bu * b->t};
            interp(fit->B0, v, wt, ob);
            for (int e = 0; e < ne; e++)
                interp(fit->deltas + (size_t)e * (size_t)nv * 3, v, wt,
                       m->cand_deltas + (size_t)e * nc3 + (size_t)(ob - m->cand_b0));
        }
        m->contour_landmark[ci++] = k;
    }
    free(seg);
    free(yaw);
    free(w);
    m->n_cand = n_cand;
    m->contour_rule = use_fit ? FM_CONTOUR_YAW_MAP : FM_CONTOUR_OUTERMOST;
    return FM_OK;
}
