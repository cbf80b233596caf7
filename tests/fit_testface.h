/* fit_testface.h - helpers of tests/test_fit.c (and bench/bench_fit.c): a small
 * analytic test head and synthetic setups projected exactly from known truth.
 * Header-only (static functions) so each program includes its own copy. */
#ifndef FM_TESTS_FIT_TESTFACE_H
#define FM_TESTS_FIT_TESTFACE_H

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "face/face.h"
#include "runtime/geometry.h"

#define TF_NT 61 /* azimuth samples */
#define TF_NP 41 /* elevation samples */
#define TF_T0 (-2.4)
#define TF_T1 2.4
#define TF_P0 (-1.2)
#define TF_P1 1.2

static double tf_theta(int i) { return TF_T0 + (TF_T1 - TF_T0) * i / (TF_NT - 1); }
static double tf_phi(int j) { return TF_P0 + (TF_P1 - TF_P0) * j / (TF_NP - 1); }
static double tf_gauss(double t, double p, double tc, double pc, double st, double sp)
{
    double a = (t - tc) / st, b = (p - pc) / sp;
    return exp(-(a * a + b * b));
}

/* The analytic head: an ellipsoid with a nose, 6 identity modes, 8 local
 * expressions, 40 landmarks (13 jaw-contour ones flagged silhouette). */
static void tf_build_face(fmf_face *f)
{
    static const char *names[] = {"jawOpen", "mouthSmile_L", "mouthSmile_R", "eyeBlink_L",
                                  "eyeBlink_R", "browInnerUp", "mouthPucker", "cheekPuff"};
    const int nv = TF_NT * TF_NP, nid = 6, ne = 8;
    fmf_face_init(f);
    f->n_verts = nv;
    f->neutral = calloc((size_t)nv * 3, sizeof(float));
    f->n_id = nid;
    f->id_basis = calloc((size_t)nid * nv * 3, sizeof(float));
    f->id_sigma = calloc((size_t)nid, sizeof(float));
    f->n_expr = ne;
    f->expr_names = calloc((size_t)ne, sizeof *f->expr_names);
    f->expr_basis = calloc((size_t)ne * nv * 3, sizeof(float));
    for (int k = 0; k < nid; k++)
        f->id_sigma[k] = 1.0f;
    for (int j = 0; j < ne; j++)
        snprintf(f->expr_names[j], FMF_NAME_MAX, "%s", names[j]);
    const size_t s3 = (size_t)nv * 3;
    for (int j = 0; j < TF_NP; j++)
        for (int i = 0; i < TF_NT; i++) {
            double t = tf_theta(i), p = tf_phi(j);
            int v = j * TF_NT + i;
            double st = sin(t), ct = cos(t), sp = sin(p), cp = cos(p);
            double nose = 2.0 * tf_gauss(t, p, 0, -0.05, 0.16, 0.25);
            float *n = f->neutral + 3 * v;
            n[0] = (float)(7.5 * st * cp);
            n[1] = (float)(10.0 * sp);
            n[2] = (float)(9.0 * ct * cp + nose);
            float *b;
            b = f->id_basis + 0 * s3 + 3 * v; b[0] = (float)(0.6 * st * cp);
            b = f->id_basis + 1 * s3 + 3 * v; b[1] = (float)(0.7 * sp);
            b = f->id_basis + 2 * s3 + 3 * v; b[2] = (float)(0.6 * ct * cp);
            b = f->id_basis + 3 * s3 + 3 * v; b[2] = (float)(0.3 * nose);
            b = f->id_basis + 4 * s3 + 3 * v; b[0] = (float)(0.5 * st * cp * (p < 0 ? -p : 0));
            b = f->id_basis + 5 * s3 + 3 * v; b[1] = (float)(0.4 * sp * (p > 0 ? p : 0));
            double w;
            float *e;
            /* jawOpen: the region under the mouth drops. */
            w = (-0.42 - p) / 0.25;
            w = w < 0 ? 0 : w > 1 ? 1 : w;
            w *= (fabs(t) < 1.3 ? 1.0 : exp(-(fabs(t) - 1.3) * 4));
            e = f->expr_basis + 0 * s3 + 3 * v; e[1] = (float)(-1.6 * w); e[2] = (float)(-0.5 * w);
            w = tf_gauss(t, p, 0.4, -0.45, 0.22, 0.15);
            e = f->expr_basis + 1 * s3 + 3 * v; e[0] = (float)(0.5 * w); e[1] = (float)(0.6 * w);
            w = tf_gauss(t, p, -0.4, -0.45, 0.22, 0.15);
            e = f->expr_basis + 2 * s3 + 3 * v; e[0] = (float)(-0.5 * w); e[1] = (float)(0.6 * w);
            w = tf_gauss(t, p, 0.35, 0.27, 0.2, 0.05);
            e = f->expr_basis + 3 * s3 + 3 * v; e[1] = (float)(-0.4 * w);
            w = tf_gauss(t, p, -0.35, 0.27, 0.2, 0.05);
            e = f->expr_basis + 4 * s3 + 3 * v; e[1] = (float)(-0.4 * w);
            w = tf_gauss(t, p, 0, 0.4, 0.6, 0.12);
            e = f->expr_basis + 5 * s3 + 3 * v; e[1] = (float)(0.6 * w);
            w = tf_gauss(t, p, 0, -0.46, 0.3, 0.12);
            e = f->expr_basis + 6 * s3 + 3 * v; e[0] = (float)(-1.2 * t * w); e[2] = (float)(0.6 * w);
            w = tf_gauss(t, p, 0.8, -0.35, 0.35, 0.3) + tf_gauss(t, p, -0.8, -0.35, 0.35, 0.3);
            e = f->expr_basis + 7 * s3 + 3 * v; e[0] = (float)(0.6 * st * w); e[2] = (float)(0.2 * w);
        }
    /* Mesh: two counter-clockwise (seen from outside) triangles per cell. */
    f->n_tris = 2 * (TF_NT - 1) * (TF_NP - 1);
    f->tris = calloc((size_t)f->n_tris * 3, sizeof(int32_t));
    int t = 0;
    for (int j = 0; j + 1 < TF_NP; j++)
        for (int i = 0; i + 1 < TF_NT; i++) {
            int a = j * TF_NT + i, b = a + 1, c = a + TF_NT + 1, d = a + TF_NT;
            int32_t *tr = f->tris + 6 * t++;
            tr[0] = a; tr[1] = b; tr[2] = c;
            tr[3] = a; tr[4] = c; tr[5] = d;
        }
    /* Landmarks at (theta, phi), the nearest vertex; a few barycentric. */
    static const double pos[][3] = {
        /* jaw contour (silhouette) */
        {-1.45, 0.1, 1}, {-1.45, -0.15, 1}, {-1.4, -0.4, 1}, {-1.3, -0.62, 1}, {-1.0, -0.82, 1},
        {-0.5, -0.96, 1}, {0, -1.02, 1}, {0.5, -0.96, 1}, {1.0, -0.82, 1}, {1.3, -0.62, 1},
        {1.4, -0.4, 1}, {1.45, -0.15, 1}, {1.45, 0.1, 1},
        /* brows */
        {-0.7, 0.4, 0}, {-0.45, 0.42, 0}, {-0.2, 0.4, 0}, {0.2, 0.4, 0}, {0.45, 0.42, 0}, {0.7, 0.4, 0},
        /* eyes: corners and lids */
        {-0.55, 0.22, 0}, {-0.35, 0.27, 0}, {-0.15, 0.22, 0}, {-0.35, 0.18, 0},
        {0.15, 0.22, 0}, {0.35, 0.27, 0}, {0.55, 0.22, 0}, {0.35, 0.18, 0},
        /* nose */
        {0, 0.15, 0}, {0, -0.05, 0}, {-0.16, -0.2, 0}, {0, -0.23, 0}, {0.16, -0.2, 0},
        /* mouth */
        {-0.4, -0.45, 0}, {-0.2, -0.4, 0}, {0, -0.38, 0}, {0.2, -0.4, 0}, {0.4, -0.45, 0},
        {0.2, -0.53, 0}, {0, -0.56, 0}, {-0.2, -0.53, 0}};
    const int nl = (int)(sizeof pos / sizeof pos[0]);
    f->n_landmarks = nl;
    f->landmarks = calloc((size_t)nl, sizeof *f->landmarks);
    for (int k = 0; k < nl; k++) {
        int i = (int)floor((pos[k][0] - TF_T0) / (TF_T1 - TF_T0) * (TF_NT - 1) + 0.5);
        int j = (int)floor((pos[k][1] - TF_P0) / (TF_P1 - TF_P0) * (TF_NP - 1) + 0.5);
        fmf_landmark *lm = &f->landmarks[k];
        int v = j * TF_NT + i;
        lm->silhouette = (uint8_t)pos[k][2];
        if (k >= 19 && k < 27) {
            /* barycentric inside the cell's first triangle */
            lm->v[0] = v;
            lm->v[1] = v + 1;
            lm->v[2] = v + TF_NT + 1;
            lm->w[0] = 0.5f;
            lm->w[1] = 0.3f;
            lm->w[2] = 0.2f;
        } else {
            lm->v[0] = lm->v[1] = lm->v[2] = v;
            lm->w[0] = 1;
        }
    }
}

/* Deterministic random numbers. */
typedef struct tf_rng {
    uint64_t s;
} tf_rng;
static double tf_uniform(tf_rng *r)
{
    r->s = r->s * 6364136223846793005ULL + 1442695040888963407ULL;
    return (double)(r->s >> 11) / 9007199254740992.0;
}
static double tf_gaussian(tf_rng *r)
{
    double u = tf_uniform(r), v = tf_uniform(r);
    if (u < 1e-300)
        u = 1e-300;
    return sqrt(-2 * log(u)) * cos(2 * M_PI * v);
}

/* A synthetic setup: truth and observations. */
typedef struct tf_setup {
    int n_shots, n_lm, n_expr, n_id, w, h;
    float focal;
    float *w_id;   /* truth identity */
    float *x;      /* truth motion, n_shots * (n_expr + 7) */
    float *prior;  /* n_shots * n_expr */
    int *known;    /* n_shots */
    float *lm;     /* n_shots * n_lm * 2 observations */
} tf_setup;

static void tf_setup_free(tf_setup *s)
{
    free(s->w_id);
    free(s->x);
    free(s->prior);
    free(s->known);
    free(s->lm);
    memset(s, 0, sizeof *s);
}

/* Project the truth of shot i. sil_truth: silhouette landmarks observed at
 * the true contour (the silhouette vertex of the truth mesh nearest in 3D to
 * the landmark's point) instead of the fixed surface point. */
static void tf_project_shot(const fmf_face *f, const tf_setup *s, int i, int sil_truth, float *out)
{
    const int ne = s->n_expr, dim = ne + 7;
    const float *x = s->x + (size_t)i * dim;
    fm__camera cam;
    fm__camera_init(&cam, s->focal, s->w, s->h);
    fm__rigid rg;
    memcpy(rg.rot, x + ne, sizeof rg.rot);
    memcpy(rg.trans, x + ne + 4, sizeof rg.trans);
    float *mesh = NULL, *camv = NULL;
    unsigned char *sil = NULL;
    if (sil_truth) {
        mesh = malloc((size_t)f->n_verts * 3 * sizeof *mesh);
        camv = malloc((size_t)f->n_verts * 3 * sizeof *camv);
        sil = calloc((size_t)f->n_verts, 1);
        fmf_face_eval(f, s->w_id, x, mesh);
        for (int v = 0; v < f->n_verts; v++)
            fm__rigid_apply(&rg, mesh + 3 * v, camv + 3 * v);
        /* bit 1: has a front-facing triangle, bit 2: a back-facing one */
        for (int t = 0; t < f->n_tris; t++) {
            const int32_t *tv = f->tris + 3 * t;
            const float *p0 = camv + 3 * tv[0], *p1 = camv + 3 * tv[1], *p2 = camv + 3 * tv[2];
            double e1[3] = {p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]};
            double e2[3] = {p2[0] - p0[0], p2[1] - p0[1], p2[2] - p0[2]};
            double n[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2],
                           e1[0] * e2[1] - e1[1] * e2[0]};
            int front = n[0] * p0[0] + n[1] * p0[1] + n[2] * p0[2] < 0;
            for (int c = 0; c < 3; c++)
                sil[tv[c]] |= (unsigned char)(front ? 1 : 2);
        }
    }
    for (int k = 0; k < s->n_lm; k++) {
        float p[3], c[3];
        fmf_face_landmark_point(f, k, s->w_id, x, p);
        if (sil_truth && f->landmarks[k].silhouette) {
            /* candidates: within 2.5 cm of the landmark on the generic neutral */
            float g[3];
            fmf_face_landmark_point(f, k, NULL, NULL, g);
            double best = 1e30;
            for (int v = 0; v < f->n_verts; v++) {
                const float *nv = f->neutral + 3 * v;
                double dn = (nv[0] - g[0]) * (nv[0] - g[0]) + (nv[1] - g[1]) * (nv[1] - g[1]) +
                            (nv[2] - g[2]) * (nv[2] - g[2]);
                if (sil[v] != 3 || dn > 2.0 * 2.0)
                    continue;
                const float *q = mesh + 3 * v;
                double d = (q[0] - p[0]) * (q[0] - p[0]) + (q[1] - p[1]) * (q[1] - p[1]) +
                           (q[2] - p[2]) * (q[2] - p[2]);
                if (d < best) {
                    best = d;
                    memcpy(p, q, sizeof p);
                }
            }
        }
        fm__rigid_apply(&rg, p, c);
        fm__project(&cam, c, out + 2 * k);
    }
    free(mesh);
    free(camv);
    free(sil);
}

/* A realistic setup: 15 neutral shots over yaw +-30, pitch +-20 with some
 * roll, then n_expr_shots shots with requested expressions (the truth is the
 * request perturbed, so the fit must find it), 640x480. noise: landmark
 * Gaussian sigma (px, per coordinate). */
static void tf_make_setup(const fmf_face *f, tf_setup *s, int n_expr_shots, float focal,
                          double noise, int sil_truth, uint64_t seed)
{
    tf_rng rng = {seed};
    memset(s, 0, sizeof *s);
    s->n_shots = 15 + n_expr_shots;
    s->n_lm = f->n_landmarks;
    s->n_expr = f->n_expr;
    s->n_id = f->n_id;
    s->w = 640;
    s->h = 480;
    s->focal = focal;
    const int ne = s->n_expr, dim = ne + 7, ns = s->n_shots;
    s->w_id = calloc((size_t)s->n_id, sizeof(float));
    s->x = calloc((size_t)ns * dim, sizeof(float));
    s->prior = calloc((size_t)ns * ne, sizeof(float));
    s->known = calloc((size_t)ns, sizeof(int));
    s->lm = calloc((size_t)ns * s->n_lm * 2, sizeof(float));
    for (int k = 0; k < s->n_id; k++)
        s->w_id[k] = (float)(0.8 * tf_gaussian(&rng) * f->id_sigma[k]);
    for (int i = 0; i < ns; i++) {
        float *x = s->x + (size_t)i * dim;
        float *pr = s->prior + (size_t)i * ne;
        double yaw, pitch, roll;
        s->known[i] = 1;
        if (i < 15) {
            yaw = (i % 5 - 2) * 15.0;
            pitch = (i / 5 - 1) * 20.0;
            roll = (tf_uniform(&rng) - 0.5) * 16.0;
        } else {
            yaw = (tf_uniform(&rng) - 0.5) * 30;
            pitch = (tf_uniform(&rng) - 0.5) * 20;
            roll = (tf_uniform(&rng) - 0.5) * 10;
            int j1 = (i - 15) % ne, j2 = (i - 15 + 3) % ne;
            pr[j1] = 1.0f;
            if ((i - 15) >= ne)
                pr[j2] = 0.5f;
            for (int j = 0; j < ne; j++) {
                double v = pr[j] > 0 ? pr[j] - 0.2 * tf_uniform(&rng)
                                     : (tf_uniform(&rng) < 0.25 ? 0.15 * tf_uniform(&rng) : 0);
                x[j] = (float)v;
            }
        }
        float ax[3] = {0, 1, 0}, bx[3] = {1, 0, 0}, cz[3] = {0, 0, 1}, qa[4], qb[4], qc[4], t[4];
        fm__quat_from_axis_angle(ax, (float)(yaw * M_PI / 180), qa);
        fm__quat_from_axis_angle(bx, (float)(pitch * M_PI / 180), qb);
        fm__quat_from_axis_angle(cz, (float)(roll * M_PI / 180), qc);
        fm__quat_mul(qb, qa, t);
        fm__quat_mul(qc, t, x + ne);
        fm__quat_normalize(x + ne);
        x[ne + 4] = (float)((tf_uniform(&rng) - 0.5) * 8);
        x[ne + 5] = (float)((tf_uniform(&rng) - 0.5) * 6);
        x[ne + 6] = (float)(-50 - 20 * tf_uniform(&rng));
        float *o = s->lm + (size_t)i * s->n_lm * 2;
        tf_project_shot(f, s, i, sil_truth, o);
        for (int k = 0; k < 2 * s->n_lm; k++)
            o[k] += (float)(noise * tf_gaussian(&rng));
    }
}

#endif /* FM_TESTS_FIT_TESTFACE_H */
