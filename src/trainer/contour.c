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
#include "format/model_format.h"
#include "geometry.h"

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

/* The fitted blendshapes (b0[3], deltas at stride nc3 per expression) at the mean
 * over the setup shots of the surface points the fit slid landmark k to. */
static void mean_slid_point(const fmt_fit_result *fit, int k, float *b0, float *deltas, size_t nc3)
{
    const int nl = fit->n_landmarks, ne = fit->n_expr, nv = fit->n_verts;
    double acc[3] = {0, 0, 0};
    for (int e = 0; e < ne; e++)
        for (int d = 0; d < 3; d++)
            deltas[(size_t)e * nc3 + (size_t)d] = 0;
    for (int sh = 0; sh < fit->n_shots; sh++) {
        const fmf_landmark *l = &fit->shot_lm[(size_t)sh * (size_t)nl + (size_t)k];
        for (int t = 0; t < 3; t++) {
            if (l->v[t] < 0 || l->v[t] >= nv)
                continue;
            const double w = (double)l->w[t] / fit->n_shots;
            for (int d = 0; d < 3; d++)
                acc[d] += w * fit->B0[3 * (size_t)l->v[t] + (size_t)d];
            for (int e = 0; e < ne; e++)
                for (int d = 0; d < 3; d++)
                    deltas[(size_t)e * nc3 + (size_t)d] +=
                        (float)(w * fit->deltas[((size_t)e * (size_t)nv + (size_t)l->v[t]) * 3 + (size_t)d]);
        }
    }
    double wsum = 0;
    for (int sh = 0; sh < fit->n_shots; sh++)
        for (int t = 0; t < 3; t++) {
            const fmf_landmark *l = &fit->shot_lm[(size_t)sh * (size_t)nl + (size_t)k];
            wsum += l->v[t] >= 0 && l->v[t] < nv ? (double)l->w[t] / fit->n_shots : 0.0;
        }
    if (!(fabs(wsum - 1.0) < 0.01)) {
        /* no usable slides: the landmark's own point */
        for (int d = 0; d < 3; d++)
            b0[d] = fit->lm_b0[3 * (size_t)k + (size_t)d];
        for (int e = 0; e < ne; e++)
            for (int d = 0; d < 3; d++)
                deltas[(size_t)e * nc3 + (size_t)d] = fit->lm_deltas[((size_t)e * (size_t)nl + (size_t)k) * 3 + (size_t)d];
        return;
    }
    for (int d = 0; d < 3; d++)
        b0[d] = (float)acc[d];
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
    xing *seg = malloc((size_t)face->n_tris * 2 * sizeof *seg);
    float *az = malloc((size_t)(fit->n_shots > 0 ? fit->n_shots : 1) * 2 * sizeof *az);
    if (!m->contour_landmark || !m->cand_b0 || !m->cand_deltas || !m->contour_map || !seg || !az) {
        free(seg);
        free(az);
        free(m->contour_map);
        m->contour_map = NULL;
        free(m->contour_landmark);
        free(m->cand_b0);
        free(m->cand_deltas);
        m->contour_landmark = NULL;
        m->cand_b0 = m->cand_deltas = NULL;
        return FM_E_NOMEM;
    }
    const float deg = 3.14159265f / 180.0f;
    int ci = 0;
    for (int k = 0; k < nl; k++) {
        const float *p = lb + 3 * k;
        if (!face->landmarks[k].silhouette)
            continue;
        if (!is_side(p, cx, width)) {
            if (use_fit) {
                /* near the midline (the chin): no side contour to slide along; every
                 * candidate is the mean of the points the fit slid the landmark to, so
                 * the runtime reports what the regressor was trained on */
                mean_slid_point(fit, k, m->cand_b0 + (size_t)ci * (size_t)n_cand * 3,
                                m->cand_deltas + (size_t)ci * (size_t)n_cand * 3, nc3);
                for (int j = 1; j < n_cand; j++) {
                    size_t o = ((size_t)ci * (size_t)n_cand + (size_t)j) * 3, o0 = (size_t)ci * (size_t)n_cand * 3;
                    memcpy(m->cand_b0 + o, m->cand_b0 + o0, 3 * sizeof(float));
                    for (int e = 0; e < ne; e++)
                        memcpy(m->cand_deltas + (size_t)e * nc3 + o, m->cand_deltas + (size_t)e * nc3 + o0,
                               3 * sizeof(float));
                }
                m->contour_map[2 * ci] = m->contour_map[2 * ci + 1] = 0.0f;
                m->contour_landmark[ci++] = k;
            }
            continue;
        }
        const float side = p[0] > cx ? 1.0f : -1.0f;
        const float th_k = atan2f(p[0] - cx, p[2] - cz);
        float y0 = p[1];
        float lo = th_k - side * front_deg * deg, hi = th_k + side * back_deg * deg;
        if (use_fit) {
            /* the azimuths of the points the fit slid this landmark to */
            float amin = 1e9f, amax = -1e9f, ysum = 0;
            for (int sh = 0; sh < fit->n_shots; sh++) {
                const fmf_landmark *l = &fit->shot_lm[(size_t)sh * (size_t)nl + (size_t)k];
                float q[3] = {0, 0, 0};
                for (int t = 0; t < 3; t++)
                    for (int d = 0; d < 3; d++)
                        if (l->v[t] >= 0 && l->v[t] < nv)
                            q[d] += l->w[t] * fit->B0[3 * (size_t)l->v[t] + (size_t)d];
                ysum += q[1];
                float a = side * atan2f(q[0] - cx, q[2] - cz);
                amin = a < amin ? a : amin;
                amax = a > amax ? a : amax;
                az[2 * sh] = a;
                /* the yaw of the camera seen from the head (as the runtime) */
                const float *xs = fit->x + (size_t)sh * (size_t)(ne + 7);
                const float qc[4] = {xs[ne], -xs[ne + 1], -xs[ne + 2], -xs[ne + 3]};
                const float mt[3] = {-xs[ne + 4], -xs[ne + 5], -xs[ne + 6]};
                float v[3];
                fm__quat_rotate(qc, mt, v);
                az[2 * sh + 1] = atan2f(v[0], v[2]);
            }
            const float margin = FMT_CONTOUR_MARGIN_DEG * deg;
            lo = side * (amin - margin);
            hi = side * (amax + margin);
            y0 = ysum / (float)fit->n_shots;
            /* the fractional candidate index of each shot's slid point, linear
             * in the yaw: ridge regression toward the slope of a round head
             * (the silhouette azimuth turns with the view: d az / d yaw = 1),
             * which dominates when the setup's yaws hardly vary */
            double sy = 0, sf = 0, syy = 0, syf = 0, ns = (double)fit->n_shots;
            for (int sh = 0; sh < fit->n_shots; sh++) {
                double f = (double)(n_cand - 1) * (double)(side * az[2 * sh] - lo) /
                           (double)(hi - lo);
                double yw = (double)az[2 * sh + 1];
                sy += yw;
                sf += f;
                syy += yw * yw;
                syf += yw * f;
            }
            double var = syy / ns - (sy / ns) * (sy / ns);
            const double prior = (double)(n_cand - 1) / (double)(hi - lo);
            const double lam = (double)(FMT_CONTOUR_RIDGE_DEG * deg) * (double)(FMT_CONTOUR_RIDGE_DEG * deg);
            double c1 = (syf / ns - sy / ns * sf / ns + lam * prior) / (var + lam);
            m->contour_map[2 * ci] = (float)(sf / ns - c1 * sy / ns);
            m->contour_map[2 * ci + 1] = (float)c1;
        }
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
            float w[4] = {(1 - bu) * (1 - a->t), (1 - bu) * a->t, bu * (1 - b->t), bu * b->t};
            interp(fit->B0, v, w, ob);
            for (int e = 0; e < ne; e++)
                interp(fit->deltas + (size_t)e * (size_t)nv * 3, v, w,
                       m->cand_deltas + (size_t)e * nc3 + (size_t)(ob - m->cand_b0));
        }
        m->contour_landmark[ci++] = k;
    }
    free(seg);
    free(az);
    m->n_contour = nc;
    m->n_cand = n_cand;
    m->contour_rule = use_fit ? FM_CONTOUR_YAW_MAP : FM_CONTOUR_OUTERMOST;
    return FM_OK;
}
