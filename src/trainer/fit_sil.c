/*
 * fit_sil.c - sliding silhouette (jaw contour) landmarks.
 *
 * In an image a jaw-contour landmark lies on the face's outline, which is a
 * different surface point for every head pose. For each landmark flagged
 * `silhouette`, the candidates are the mesh vertices within radius_cm of its
 * surface point on the generic neutral face, and the candidate edges are the
 * mesh edges between two candidates. At each pose step of the fit, for the
 * shot's current expression, identity and pose, an edge is on the silhouette
 * when one of its two triangles faces the camera and the other does not; the
 * landmark then uses, among the points of the silhouette edges and the model's
 * own surface point, the one whose projection is closest to the 2D landmark
 * (the closest point of each projected edge segment, so the point slides
 * continuously along the contour, not from vertex to vertex). Including the
 * model's point means a slide never raises that landmark's error at the
 * current pose. See docs/fitting.md.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fit_internal.h"

void fmt__sil_free(fmt__sil *s)
{
    free(s->sil_k);
    free(s->cand_off);
    free(s->cand);
    free(s->loc_v);
    free(s->ltri);
    free(s->edge_v);
    free(s->edge_t);
    free(s->cedge_off);
    free(s->cedge);
    free(s->loc_ub0);
    free(s->loc_ex);
    free(s->pos);
    free(s->front);
    memset(s, 0, sizeof *s);
}

typedef struct edge_rec {
    int a, b, t;
} edge_rec;

static int edge_cmp(const void *x, const void *y)
{
    const edge_rec *p = x, *q = y;
    if (p->a != q->a)
        return p->a < q->a ? -1 : 1;
    if (p->b != q->b)
        return p->b < q->b ? -1 : 1;
    return (p->t > q->t) - (p->t < q->t);
}

int fmt__sil_init(fmt__ctx *c, float radius_cm)
{
    const fmf_face *f = c->face;
    fmt__sil *sl = &c->sil;
    memset(sl, 0, sizeof *sl);
    if (f->n_tris <= 0 || !f->tris || !(radius_cm > 0))
        return 0;
    int nsil = 0;
    for (int k = 0; k < f->n_landmarks; k++)
        nsil += f->landmarks[k].silhouette != 0;
    if (nsil == 0)
        return 0;
    const int nv = f->n_verts;
    int *g2l = malloc((size_t)nv * sizeof *g2l);
    unsigned char *iscand = calloc((size_t)nv, 1);
    sl->sil_k = malloc((size_t)nsil * sizeof *sl->sil_k);
    sl->cand_off = calloc((size_t)nsil + 1, sizeof *sl->cand_off);
    if (!g2l || !iscand || !sl->sil_k || !sl->cand_off)
        goto oom;
    /* Candidates: vertices near each silhouette landmark (generic neutral). */
    const double r2 = (double)radius_cm * radius_cm;
    int ncand = 0;
    for (int pass = 0; pass < 2; pass++) {
        int s = 0;
        ncand = 0;
        for (int k = 0; k < f->n_landmarks; k++) {
            const fmf_landmark *lm = &f->landmarks[k];
            if (!lm->silhouette)
                continue;
            double p[3] = {0, 0, 0};
            for (int t = 0; t < 3; t++)
                for (int d = 0; d < 3; d++)
                    p[d] += lm->w[t] * f->neutral[(size_t)lm->v[t] * 3 + d];
            if (pass == 1) {
                sl->sil_k[s] = k;
                sl->cand_off[s] = ncand;
            }
            for (int v = 0; v < nv; v++) {
                const float *q = f->neutral + (size_t)v * 3;
                double dx = q[0] - p[0], dy = q[1] - p[1], dz = q[2] - p[2];
                if (dx * dx + dy * dy + dz * dz <= r2) {
                    if (pass == 1) {
                        sl->cand[ncand] = v; /* global for now */
                        iscand[v] = 1;
                    }
                    ncand++;
                }
            }
            s++;
        }
        if (pass == 0) {
            sl->cand = malloc((size_t)(ncand ? ncand : 1) * sizeof *sl->cand);
            if (!sl->cand)
                goto oom;
        } else {
            sl->cand_off[s] = ncand;
        }
    }
    sl->n_sil = nsil;
    /* Local triangles: every triangle touching a candidate. */
    int nlt = 0;
    for (int t = 0; t < f->n_tris; t++) {
        const int32_t *tv = f->tris + 3 * t;
        if (tv[0] < 0 || tv[0] >= nv || tv[1] < 0 || tv[1] >= nv || tv[2] < 0 || tv[2] >= nv)
            continue;
        if (iscand[tv[0]] || iscand[tv[1]] || iscand[tv[2]])
            nlt++;
    }
    sl->ltri = malloc((size_t)(nlt ? nlt : 1) * 3 * sizeof *sl->ltri);
    if (!sl->ltri)
        goto oom;
    for (int v = 0; v < nv; v++)
        g2l[v] = -1;
    int nloc = 0;
    sl->loc_v = malloc((size_t)nv * sizeof *sl->loc_v);
    if (!sl->loc_v)
        goto oom;
    for (int v = 0; v < nv; v++)
        if (iscand[v]) {
            g2l[v] = nloc;
            sl->loc_v[nloc++] = v;
        }
    nlt = 0;
    for (int t = 0; t < f->n_tris; t++) {
        const int32_t *tv = f->tris + 3 * t;
        if (tv[0] < 0 || tv[0] >= nv || tv[1] < 0 || tv[1] >= nv || tv[2] < 0 || tv[2] >= nv)
            continue;
        if (!(iscand[tv[0]] || iscand[tv[1]] || iscand[tv[2]]))
            continue;
        for (int j = 0; j < 3; j++) {
            if (g2l[tv[j]] < 0) {
                g2l[tv[j]] = nloc;
                sl->loc_v[nloc++] = tv[j];
            }
            sl->ltri[3 * nlt + j] = g2l[tv[j]];
        }
        nlt++;
    }
    sl->n_ltri = nlt;
    sl->n_loc = nloc;
    for (int i = 0; i < ncand; i++)
        sl->cand[i] = g2l[sl->cand[i]];
    /* Interior edges of the local triangles: sort (min, max, triangle). */
    sl->loc_ub0 = malloc((size_t)nloc * 3 * sizeof *sl->loc_ub0);
    sl->pos = malloc((size_t)nloc * 3 * sizeof *sl->pos);
    sl->front = malloc((size_t)(nlt ? nlt : 1));
    sl->loc_ex = malloc(((size_t)nloc * c->ne * 3 + 1) * sizeof *sl->loc_ex);
    if (sl->loc_ex)
        for (int i = 0; i < nloc; i++)
            for (int j = 0; j < c->ne; j++)
                memcpy(sl->loc_ex + ((size_t)i * c->ne + j) * 3,
                       f->expr_basis + (size_t)j * nv * 3 + (size_t)sl->loc_v[i] * 3,
                       3 * sizeof(float));
    edge_rec *er = malloc((size_t)(nlt ? nlt : 1) * 3 * sizeof *er);
    if (!sl->loc_ub0 || !sl->pos || !sl->front || !sl->loc_ex || !er) {
        free(er);
        goto oom;
    }
    for (int t = 0; t < nlt; t++)
        for (int j = 0; j < 3; j++) {
            int a = sl->ltri[3 * t + j], b = sl->ltri[3 * t + (j + 1) % 3];
            er[3 * t + j].a = a < b ? a : b;
            er[3 * t + j].b = a < b ? b : a;
            er[3 * t + j].t = t;
        }
    qsort(er, (size_t)nlt * 3, sizeof *er, edge_cmp);
    int ned = 0;
    for (int i = 0; i + 1 < nlt * 3; i++)
        if (er[i].a == er[i + 1].a && er[i].b == er[i + 1].b)
            ned++;
    sl->edge_v = malloc((size_t)(ned ? ned : 1) * 2 * sizeof *sl->edge_v);
    sl->edge_t = malloc((size_t)(ned ? ned : 1) * 2 * sizeof *sl->edge_t);
    if (!sl->edge_v || !sl->edge_t) {
        free(er);
        goto oom;
    }
    ned = 0;
    for (int i = 0; i + 1 < nlt * 3; i++)
        if (er[i].a == er[i + 1].a && er[i].b == er[i + 1].b) {
            sl->edge_v[2 * ned] = er[i].a;
            sl->edge_v[2 * ned + 1] = er[i].b;
            sl->edge_t[2 * ned] = er[i].t;
            sl->edge_t[2 * ned + 1] = er[i + 1].t;
            ned++;
            i++;
        }
    sl->n_edges = ned;
    free(er);
    /* Each landmark's candidate edges: both ends among its candidates. */
    int *stamp = g2l; /* reuse (nloc <= nv) */
    for (int v = 0; v < nloc; v++)
        stamp[v] = -1;
    sl->cedge_off = calloc((size_t)nsil + 1, sizeof *sl->cedge_off);
    int cap = 0;
    for (int si = 0; si < nsil; si++) {
        for (int ci = sl->cand_off[si]; ci < sl->cand_off[si + 1]; ci++)
            stamp[sl->cand[ci]] = si;
        for (int e = 0; e < ned; e++)
            cap += stamp[sl->edge_v[2 * e]] == si && stamp[sl->edge_v[2 * e + 1]] == si;
    }
    sl->cedge = malloc((size_t)(cap ? cap : 1) * sizeof *sl->cedge);
    if (!sl->cedge_off || !sl->cedge)
        goto oom;
    for (int v = 0; v < nloc; v++)
        stamp[v] = -1;
    int nce = 0;
    for (int si = 0; si < nsil; si++) {
        sl->cedge_off[si] = nce;
        for (int ci = sl->cand_off[si]; ci < sl->cand_off[si + 1]; ci++)
            stamp[sl->cand[ci]] = si;
        for (int e = 0; e < ned; e++)
            if (stamp[sl->edge_v[2 * e]] == si && stamp[sl->edge_v[2 * e + 1]] == si)
                sl->cedge[nce++] = e;
    }
    sl->cedge_off[nsil] = nce;
    sl->id_version = -1;
    free(g2l);
    free(iscand);
    return nsil;
oom:
    free(g2l);
    free(iscand);
    fmt__sil_free(sl);
    return -1;
}

void fmt__sil_prepare(fmt__ctx *c)
{
    fmt__sil *sl = &c->sil;
    const fmf_face *f = c->face;
    if (sl->n_sil == 0 || sl->id_version == c->id_version)
        return;
    const size_t nv3 = (size_t)f->n_verts * 3;
    if (c->tensor) {
        double *ex = malloc(((size_t)c->ne * 3 + 1) * sizeof *ex);
        if (!ex)
            return;
        for (int i = 0; i < sl->n_loc; i++) {
            fmt__tensor_vertex(c, sl->loc_v[i], sl->loc_ub0 + 3 * i, ex);
            for (int t = 0; t < c->ne * 3; t++)
                sl->loc_ex[(size_t)i * c->ne * 3 + t] = (float)ex[t];
        }
        free(ex);
    } else {
        for (int i = 0; i < sl->n_loc; i++) {
            size_t o = (size_t)sl->loc_v[i] * 3;
            for (int d = 0; d < 3; d++) {
                double v = f->neutral[o + d];
                for (int k = 0; k < c->nid; k++)
                    v += c->wid[k] * f->id_basis[k * nv3 + o + d];
                sl->loc_ub0[3 * i + d] = v;
            }
        }
    }
    sl->id_version = c->id_version;
}

void fmt__sil_update(fmt__ctx *c, fmt__shot *s, const fmt__cam *cam)
{
    fmt__sil *sl = &c->sil;
    const fmf_face *f = c->face;
    if (sl->n_sil == 0)
        return;
    const size_t nv3 = (size_t)f->n_verts * 3;
    fmt__sil_prepare(c);
    /* Local vertices in camera space. */
    double R[9];
    fmt__quat_to_mat_d(s->q, R);
    int act[FMT_MAX_EXPR_FIT], na = 0;
    for (int j = 0; j < c->ne; j++)
        if (s->a[j] != 0)
            act[na++] = j;
    for (int i = 0; i < sl->n_loc; i++) {
        double p[3] = {sl->loc_ub0[3 * i], sl->loc_ub0[3 * i + 1], sl->loc_ub0[3 * i + 2]};
        const float *ex = sl->loc_ex + (size_t)i * c->ne * 3;
        for (int m = 0; m < na; m++) {
            int j = act[m];
            double a = s->a[j];
            const float *d = ex + 3 * j;
            p[0] += a * d[0];
            p[1] += a * d[1];
            p[2] += a * d[2];
        }
        for (int k = 0; k < 3; k++)
            sl->pos[3 * i + k] = R[3 * k] * p[0] + R[3 * k + 1] * p[1] + R[3 * k + 2] * p[2] + s->T[k];
    }
    /* Facing of the local triangles: the camera is at the origin. */
    for (int t = 0; t < sl->n_ltri; t++) {
        const double *p0 = sl->pos + 3 * sl->ltri[3 * t], *p1 = sl->pos + 3 * sl->ltri[3 * t + 1],
                     *p2 = sl->pos + 3 * sl->ltri[3 * t + 2];
        double e1[3] = {p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]};
        double e2[3] = {p2[0] - p0[0], p2[1] - p0[1], p2[2] - p0[2]};
        double n[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2],
                       e1[0] * e2[1] - e1[1] * e2[0]};
        sl->front[t] = (n[0] * p0[0] + n[1] * p0[1] + n[2] * p0[2]) < 0;
    }
    int changed = 0;
    for (int si = 0; si < sl->n_sil; si++) {
        int k = sl->sil_k[si];
        const float *obs = s->lm2d + 2 * k;
        /* The model's own surface point first. */
        const fmf_landmark *orig = &f->landmarks[k];
        double p[3] = {0, 0, 0};
        if (c->tensor)
            fmt__tensor_point(c, orig, s->a, p);
        for (int t = 0; t < 3 && !c->tensor; t++) {
            if (orig->w[t] == 0)
                continue;
            size_t o = (size_t)orig->v[t] * 3;
            double q[3];
            for (int d = 0; d < 3; d++) {
                q[d] = f->neutral[o + d];
                for (int i = 0; i < c->nid; i++)
                    q[d] += c->wid[i] * f->id_basis[i * nv3 + o + d];
                for (int j = 0; j < c->ne; j++)
                    if (s->a[j] != 0)
                        q[d] += s->a[j] * f->expr_basis[j * nv3 + o + d];
                p[d] += orig->w[t] * q[d];
            }
        }
        double cp[3];
        for (int d = 0; d < 3; d++)
            cp[d] = R[3 * d] * p[0] + R[3 * d + 1] * p[1] + R[3 * d + 2] * p[2] + s->T[d];
        double zp = -cp[2] > 0.1 ? -cp[2] : 0.1;
        double du = cam->cx + cam->f * cp[0] / zp - obs[0];
        double dv = cam->cy - cam->f * cp[1] / zp - obs[1];
        double best = du * du + dv * dv;
        int best_e = -1;
        double best_t = 0;
        for (int ci = sl->cedge_off[si]; ci < sl->cedge_off[si + 1]; ci++) {
            int e = sl->cedge[ci];
            if (sl->front[sl->edge_t[2 * e]] == sl->front[sl->edge_t[2 * e + 1]])
                continue;
            double uv[2][2];
            for (int j = 0; j < 2; j++) {
                const double *q = sl->pos + 3 * sl->edge_v[2 * e + j];
                double z = -q[2] > 0.1 ? -q[2] : 0.1;
                uv[j][0] = cam->cx + cam->f * q[0] / z;
                uv[j][1] = cam->cy - cam->f * q[1] / z;
            }
            /* Closest point of the projected segment (the projection of the
             * edge is a straight segment; the parameter is reused in 3D, a
             * close approximation over one short edge). */
            double dx = uv[1][0] - uv[0][0], dy = uv[1][1] - uv[0][1];
            double l2 = dx * dx + dy * dy, t = 0;
            if (l2 > 1e-18)
                t = ((obs[0] - uv[0][0]) * dx + (obs[1] - uv[0][1]) * dy) / l2;
            t = t < 0 ? 0 : t > 1 ? 1 : t;
            double ex = uv[0][0] + t * dx - obs[0], ey = uv[0][1] + t * dy - obs[1];
            double d2 = ex * ex + ey * ey;
            if (d2 < best) {
                best = d2;
                best_e = e;
                best_t = t;
            }
        }
        fmf_landmark nl;
        if (best_e < 0) {
            nl = *orig;
        } else {
            memset(&nl, 0, sizeof nl);
            nl.v[0] = sl->loc_v[sl->edge_v[2 * best_e]];
            nl.v[1] = nl.v[2] = sl->loc_v[sl->edge_v[2 * best_e + 1]];
            nl.w[0] = (float)(1 - best_t);
            nl.w[1] = (float)best_t;
            nl.silhouette = 1;
        }
        const fmf_landmark *cur = &s->lm[k];
        if (memcmp(cur->v, nl.v, sizeof nl.v) != 0 || memcmp(cur->w, nl.w, sizeof nl.w) != 0) {
            fmt__shot_set_point(c, s, k, &nl);
            changed = 1;
            if (c->tensor)
                continue; /* all bases refreshed below */
            /* ub0 at k: gneu + sum w gid. */
            const int L3 = c->L * 3;
            for (int d = 0; d < 3; d++) {
                double v = s->gneu[3 * k + d];
                for (int i = 0; i < c->nid; i++)
                    v += c->wid[i] * s->gid[(size_t)i * L3 + 3 * k + d];
                s->ub0[3 * k + d] = v;
            }
        }
    }
    if (changed && c->tensor)
        fmt__shot_update_ub0(c, s);
}
