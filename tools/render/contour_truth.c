/*
 * contour_truth.c - ground truth of the silhouette (jaw contour) landmarks as
 * a human labeller clicks them: on the outline of the face in the image, not
 * on a fixed surface point. Needs no OpenGL. See render.h and docs/fmsynth.md.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "render.h"
#include "runtime/geometry.h"

typedef struct cedge {
    int a, b; /* vertices, a < b */
    int front; /* 1: its triangle faces the camera */
} cedge;

static int cedge_cmp(const void *x, const void *y)
{
    const cedge *p = x, *q = y;
    if (p->a != q->a)
        return p->a < q->a ? -1 : 1;
    return (p->b > q->b) - (p->b < q->b);
}

/* The ray c + s d (s > 0) against the segment p q: s at the crossing, or -1. */
static float ray_cross(const float c[2], const float d[2], const float p[2], const float q[2])
{
    float ex = q[0] - p[0], ey = q[1] - p[1];
    float det = d[0] * (-ey) - d[1] * (-ex);
    if (fabsf(det) < 1e-12f)
        return -1.0f;
    float rx = p[0] - c[0], ry = p[1] - c[1];
    float s = (rx * (-ey) - ry * (-ex)) / det, u = (d[0] * ry - d[1] * rx) / det;
    return u >= 0 && u <= 1 && s > 0 ? s : -1.0f;
}

int fmr_project_contour(const fmf_face *face, const fmr_view *view, int width, int height, float radius_cm,
                        float *uv)
{
    if (!face || !view || !uv || !(radius_cm > 0))
        return -1;
    int n_sil = 0;
    for (int k = 0; k < face->n_landmarks; k++)
        n_sil += face->landmarks[k].silhouette != 0;
    if (n_sil == 0 || face->n_tris <= 0 || !face->tris)
        return 0;
    const int nv = face->n_verts;
    float *pos = malloc((size_t)nv * 3 * sizeof *pos);
    cedge *e = malloc((size_t)face->n_tris * 3 * sizeof *e);
    if (!pos || !e) {
        free(pos);
        free(e);
        return -1;
    }
    fm__camera cam;
    fm__camera_init(&cam, view->focal, width, height);
    fm__rigid x;
    memcpy(x.rot, view->rot, sizeof x.rot);
    memcpy(x.trans, view->trans, sizeof x.trans);
    fmf_face_eval(face, view->w_id, view->w_ex, pos);
    for (int v = 0; v < nv; v++)
        fm__rigid_apply(&x, pos + 3 * (size_t)v, pos + 3 * (size_t)v);
    /* every triangle's edges with its facing: the camera is at the origin, so
     * a triangle faces it when its normal points toward -p */
    int ne = 0;
    for (int t = 0; t < face->n_tris; t++) {
        const int32_t *tv = face->tris + 3 * (size_t)t;
        if (tv[0] < 0 || tv[0] >= nv || tv[1] < 0 || tv[1] >= nv || tv[2] < 0 || tv[2] >= nv)
            continue;
        const float *a = pos + 3 * (size_t)tv[0], *b = pos + 3 * (size_t)tv[1], *c = pos + 3 * (size_t)tv[2];
        float u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]}, w[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
        float n[3] = {u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]};
        int front = n[0] * a[0] + n[1] * a[1] + n[2] * a[2] < 0;
        for (int j = 0; j < 3; j++) {
            int p = tv[j], q = tv[(j + 1) % 3];
            e[ne].a = p < q ? p : q;
            e[ne].b = p < q ? q : p;
            e[ne].front = front;
            ne++;
        }
    }
    qsort(e, (size_t)ne, sizeof *e, cedge_cmp);
    /* keep the silhouette edges (two triangles, one facing the camera) at the
     * front of the array */
    int ns = 0;
    for (int i = 0; i + 1 < ne; i++)
        if (e[i].a == e[i + 1].a && e[i].b == e[i + 1].b) {
            if (e[i].front != e[i + 1].front && (i + 2 >= ne || e[i + 2].a != e[i].a || e[i + 2].b != e[i].b))
                e[ns++] = e[i];
            while (i + 1 < ne && e[i + 1].a == e[i].a && e[i + 1].b == e[i].b)
                i++;
        }
    /* the face centre in the image: the projection of the landmarks' mean */
    float mc[3] = {0, 0, 0}, c[2];
    for (int k = 0; k < face->n_landmarks; k++) {
        float p[3];
        fmf_face_landmark_point(face, k, view->w_id, view->w_ex, p);
        for (int j = 0; j < 3; j++)
            mc[j] += p[j] / (float)face->n_landmarks;
    }
    fm__rigid_apply(&x, mc, mc);
    int moved = 0;
    const float r2 = radius_cm * radius_cm;
    for (int k = 0; k < face->n_landmarks && fm__project(&cam, mc, c); k++) {
        if (!face->landmarks[k].silhouette || !(uv[2 * k] == uv[2 * k]))
            continue;
        float p[3], d[2] = {uv[2 * k] - c[0], uv[2 * k + 1] - c[1]};
        float dn = hypotf(d[0], d[1]);
        if (!(dn > 0))
            continue;
        d[0] /= dn;
        d[1] /= dn;
        fmf_face_landmark_point(face, k, view->w_id, view->w_ex, p);
        fm__rigid_apply(&x, p, p);
        /* the outermost crossing of the outline by the ray from the face
         * centre through the landmark: inner silhouettes (the nose, the eye
         * sockets) lie inside the face's outline, so they are never taken */
        float best = -1;
        for (int s = 0; s < ns; s++) {
            const float *pa = pos + 3 * (size_t)e[s].a, *pb = pos + 3 * (size_t)e[s].b;
            float da = 0, db = 0;
            for (int j = 0; j < 3; j++) {
                da += (pa[j] - p[j]) * (pa[j] - p[j]);
                db += (pb[j] - p[j]) * (pb[j] - p[j]);
            }
            float ua[2], ub[2];
            if (da > r2 || db > r2 || !fm__project(&cam, pa, ua) || !fm__project(&cam, pb, ub))
                continue;
            float sc = ray_cross(c, d, ua, ub);
            best = sc > best ? sc : best;
        }
        if (best > 0) {
            uv[2 * k] = c[0] + best * d[0];
            uv[2 * k + 1] = c[1] + best * d[1];
            moved++;
        }
    }
    free(pos);
    free(e);
    return moved;
}
