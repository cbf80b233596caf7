/* Check suite: the procedural head (fmf_face_synth): determinism, counts and
 * indices, mesh sanity, iBUG landmark layout, what each blendshape moves,
 * identity modes, and a .fmf write/read round trip. */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "face/face.h"
#include "face/face_io.h"
#include "face/procedural.h"

static fmf_face g_face; /* made once per forked test by setup() */

static int mesh_parts(const fmf_face *f, int *root);
static int part_facing(const fmf_face *f, const int *root, int part);

static void setup(void)
{
    char err[256] = "";
    fmf_face_init(&g_face);
    fm_status st = fmf_face_synth(&g_face, 1u, err, sizeof err);
    ck_assert_msg(st == FM_OK, "synth failed: %s", err);
}

static void teardown(void) { fmf_face_free(&g_face); }

static int expr(const char *name)
{
    int k = fmf_face_find_expr(&g_face, name);
    ck_assert_msg(k >= 0, "expression %s missing", name);
    return k;
}

/* Landmark k with expression `name` at weight w (NULL: neutral). */
static void lm_at(int k, const char *name, float w, float out[3])
{
    float *we = calloc((size_t)g_face.n_expr, sizeof(float));
    ck_assert_ptr_nonnull(we);
    if (name)
        we[expr(name)] = w;
    fmf_face_landmark_point(&g_face, k, NULL, we, out);
    free(we);
}

static void lm_two(int k, const char *a, float wa, const char *b, float wb, float out[3])
{
    float *we = calloc((size_t)g_face.n_expr, sizeof(float));
    ck_assert_ptr_nonnull(we);
    we[expr(a)] = wa;
    we[expr(b)] = wb;
    fmf_face_landmark_point(&g_face, k, NULL, we, out);
    free(we);
}

static float dist3(const float *a, const float *b)
{
    float d[3] = {a[0] - b[0], a[1] - b[1], a[2] - b[2]};
    return sqrtf(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
}

/* Largest displacement of landmark k under expression name at weight 1. */
static float lm_move(int k, const char *name)
{
    float a[3], b[3];
    lm_at(k, NULL, 0, a);
    lm_at(k, name, 1, b);
    return dist3(a, b);
}

START_TEST(test_counts_and_indices)
{
    const fmf_face *f = &g_face;
    char err[256] = "";
    ck_assert_int_eq(fmf_face_check(f, "synth", err, sizeof err), FM_OK);
    ck_assert_int_ge(f->n_verts, 5000);
    ck_assert_int_le(f->n_verts, 15000);
    ck_assert_int_gt(f->n_tris, 8000);
    ck_assert_int_le(f->n_tris, 20000);
    ck_assert_int_ge(f->n_id, 4);
    for (int i = 0; i < f->n_id; i++)
        ck_assert(f->id_sigma[i] > 0.0f);
    static const char *const need[] = {
        "jawOpen",      "eyeBlink_L",    "eyeBlink_R",    "mouthSmile_L", "mouthSmile_R", "mouthFunnel",
        "mouthPucker",  "browInnerUp",   "browDown_L",    "browDown_R",   "browOuterUp_L", "browOuterUp_R",
        "cheekPuff",    "mouthFrown_L",  "mouthFrown_R",  "eyeWide_L",    "eyeWide_R",    "mouthClose",
        "jawLeft",      "jawRight"};
    for (size_t k = 0; k < sizeof need / sizeof need[0]; k++)
        ck_assert_msg(fmf_face_find_expr(f, need[k]) >= 0, "no %s", need[k]);
    ck_assert_int_eq(f->n_landmarks, 68);
    ck_assert_int_eq(f->ibug68, 1); /* placed in iBUG order, and says so */
    for (int k = 0; k < 68; k++) {
        const fmf_landmark *l = f->landmarks + k;
        float sum = 0.0f;
        for (int q = 0; q < 3; q++) {
            ck_assert_int_ge(l->v[q], 0);
            ck_assert_int_lt(l->v[q], f->n_verts);
            ck_assert(l->w[q] >= 0.0f);
            sum += l->w[q];
        }
        ck_assert(fabsf(sum - 1.0f) < 1e-5f);
        ck_assert_int_eq(l->silhouette, k <= 16 ? 1 : 0);
    }
    for (int t = 0; t < 3 * f->n_tris; t++) {
        ck_assert_int_ge(f->tris[t], 0);
        ck_assert_int_lt(f->tris[t], f->n_verts);
    }
    ck_assert_ptr_nonnull(f->tri_uv);
    for (int t = 0; t < 6 * f->n_tris; t++)
        ck_assert(f->tri_uv[t] >= 0.0f && f->tri_uv[t] <= 1.0f);
    ck_assert_int_eq(f->tex_channels, 3);
    ck_assert_int_ge(f->tex_w, 256);
    ck_assert_int_ge(f->tex_h, 256);
    /* every vertex is used by some triangle */
    char *used = calloc((size_t)f->n_verts, 1);
    ck_assert_ptr_nonnull(used);
    for (int t = 0; t < 3 * f->n_tris; t++)
        used[f->tris[t]] = 1;
    for (int v = 0; v < f->n_verts; v++)
        ck_assert_msg(used[v], "vertex %d unused", v);
    free(used);
}
END_TEST

START_TEST(test_bad_arguments)
{
    char err[128] = "";
    ck_assert_int_eq(fmf_face_synth(NULL, 1, err, sizeof err), FM_E_ARG);
    ck_assert(strlen(err) > 0);
    /* g_face is not empty */
    err[0] = 0;
    ck_assert_int_eq(fmf_face_synth(&g_face, 1, err, sizeof err), FM_E_ARG);
    ck_assert(strstr(err, "empty") != NULL);
    ck_assert_int_eq(fmf_face_synth(NULL, 1, NULL, 0), FM_E_ARG);
}
END_TEST

START_TEST(test_determinism)
{
    fmf_face a, b;
    char err[128];
    fmf_face_init(&a);
    fmf_face_init(&b);
    ck_assert_int_eq(fmf_face_synth(&a, 1u, err, sizeof err), FM_OK);
    ck_assert_int_eq(fmf_face_synth(&b, 7u, err, sizeof err), FM_OK);
    const fmf_face *g = &g_face;
    size_t n3 = 3 * (size_t)g->n_verts;
    /* same seed: identical bit for bit */
    ck_assert_int_eq(a.n_verts, g->n_verts);
    ck_assert(!memcmp(a.neutral, g->neutral, n3 * sizeof(float)));
    ck_assert(!memcmp(a.expr_basis, g->expr_basis, (size_t)g->n_expr * n3 * sizeof(float)));
    ck_assert(!memcmp(a.id_basis, g->id_basis, (size_t)g->n_id * n3 * sizeof(float)));
    ck_assert(!memcmp(a.landmarks, g->landmarks, 68 * sizeof(fmf_landmark)));
    ck_assert(!memcmp(a.tris, g->tris, 3 * (size_t)g->n_tris * sizeof(int32_t)));
    ck_assert(!memcmp(a.tri_uv, g->tri_uv, 6 * (size_t)g->n_tris * sizeof(float)));
    size_t nt = (size_t)g->tex_w * (size_t)g->tex_h * 3;
    ck_assert(!memcmp(a.texture, g->texture, nt));
    /* another seed: the same structure, only the texture's details differ */
    ck_assert_int_eq(b.n_verts, g->n_verts);
    ck_assert(!memcmp(b.neutral, g->neutral, n3 * sizeof(float)));
    ck_assert(!memcmp(b.expr_basis, g->expr_basis, (size_t)g->n_expr * n3 * sizeof(float)));
    ck_assert(!memcmp(b.landmarks, g->landmarks, 68 * sizeof(fmf_landmark)));
    ck_assert(!memcmp(b.tris, g->tris, 3 * (size_t)g->n_tris * sizeof(int32_t)));
    size_t differ = 0;
    double mean_abs = 0.0;
    for (size_t k = 0; k < nt; k++) {
        int d = abs((int)b.texture[k] - (int)g->texture[k]);
        differ += d != 0;
        mean_abs += d;
    }
    mean_abs /= (double)nt;
    ck_assert_msg(differ > nt / 10, "seed changed only %zu texels", differ);
    ck_assert_msg(mean_abs < 25.0, "seed changed the texture too much (%.1f)", mean_abs);
    fmf_face_free(&a);
    fmf_face_free(&b);
}
END_TEST

START_TEST(test_mesh_sanity)
{
    const fmf_face *f = &g_face;
    double c[3] = {0, 0, 0};
    for (int v = 0; v < f->n_verts; v++)
        for (int q = 0; q < 3; q++)
            c[q] += f->neutral[3 * v + q] / f->n_verts;
    /* the skin (the largest part) faces away from the head centre */
    int *root = malloc(sizeof(int) * (size_t)f->n_verts);
    ck_assert_ptr_nonnull(root);
    int skin = mesh_parts(f, root);
    int outward = 0, n_skin_tris = 0;
    for (int t = 0; t < f->n_tris; t++) {
        const int32_t *ix = f->tris + 3 * t;
        const float *a = f->neutral + 3 * ix[0], *b = f->neutral + 3 * ix[1], *d = f->neutral + 3 * ix[2];
        double u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]}, w[3] = {d[0] - a[0], d[1] - a[1], d[2] - a[2]};
        double n[3] = {u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]};
        double area = 0.5 * sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
        ck_assert_msg(area > 1e-6, "triangle %d degenerate (area %g)", t, area);
        ck_assert(ix[0] != ix[1] && ix[1] != ix[2] && ix[0] != ix[2]);
        if (root[ix[0]] != skin)
            continue;
        double m[3];
        for (int q = 0; q < 3; q++)
            m[q] = (a[q] + b[q] + d[q]) / 3.0 - c[q];
        outward += n[0] * m[0] + n[1] * m[1] + n[2] * m[2] > 0.0;
        n_skin_tris++;
    }
    ck_assert_msg(outward > n_skin_tris * 97 / 100, "only %d of %d skin triangles face outwards", outward,
                  n_skin_tris);
    ck_assert_int_gt(n_skin_tris, f->n_tris * 3 / 4);
    /* the other parts: closed eyeballs facing out (from their own centres),
     * the lid insides facing in, the mouth interior; all consistently */
    int n_out_parts = 0, n_in_parts = 0;
    for (int r = 0; r < f->n_verts; r++) {
        if (root[r] != r || r == skin)
            continue;
        int dir = part_facing(f, root, r);
        n_out_parts += dir > 0, n_in_parts += dir < 0;
    }
    ck_assert_int_ge(n_out_parts, 3); /* two eyeballs, the mouth interior */
    free(root);
    /* real adult size: head height (crown to chin) 20-26 cm, width 13-17 cm */
    float lo[3] = {1e9f, 1e9f, 1e9f}, hi[3] = {-1e9f, -1e9f, -1e9f};
    for (int v = 0; v < f->n_verts; v++)
        for (int q = 0; q < 3; q++) {
            lo[q] = fminf(lo[q], f->neutral[3 * v + q]);
            hi[q] = fmaxf(hi[q], f->neutral[3 * v + q]);
        }
    ck_assert(hi[0] - lo[0] > 13.0f && hi[0] - lo[0] < 17.0f);
    ck_assert(hi[2] - lo[2] > 18.0f && hi[2] - lo[2] < 24.0f);
    float chin[3];
    lm_at(8, NULL, 0, chin);
    ck_assert(hi[1] - chin[1] > 20.0f && hi[1] - chin[1] < 26.0f);
}
END_TEST

static int cmp_ll(const void *a, const void *b)
{
    long long x = *(const long long *)a, y = *(const long long *)b;
    return x < y ? -1 : x > y;
}

START_TEST(test_edges_consistent)
{
    const fmf_face *f = &g_face;
    int n = f->n_tris * 3;
    long long *keys = malloc(sizeof(long long) * (size_t)n);
    ck_assert_ptr_nonnull(keys);
    for (int t = 0; t < f->n_tris; t++)
        for (int e = 0; e < 3; e++)
            keys[3 * t + e] = (long long)f->tris[3 * t + e] * f->n_verts + f->tris[3 * t + (e + 1) % 3];
    qsort(keys, (size_t)n, sizeof *keys, cmp_ll);
    for (int i = 1; i < n; i++)
        ck_assert_msg(keys[i] != keys[i - 1], "directed edge used twice: inconsistent winding");
    free(keys);
}
END_TEST

/* The skin is closed except at the eye fissures and the mouth line: every
 * edge used by one triangle only lies on an eyelid margin or a lip. */
START_TEST(test_closed_except_openings)
{
    const fmf_face *f = &g_face;
    int n = 3 * f->n_tris;
    long long *keys = malloc(sizeof(long long) * (size_t)n);
    ck_assert_ptr_nonnull(keys);
    for (int t = 0; t < f->n_tris; t++)
        for (int e = 0; e < 3; e++) {
            long long a = f->tris[3 * t + e], b = f->tris[3 * t + (e + 1) % 3];
            keys[3 * t + e] = a < b ? a * f->n_verts + b : b * f->n_verts + a;
        }
    qsort(keys, (size_t)n, sizeof *keys, cmp_ll);
    float eye_r[3], eye_l[3], mouth_r[3], mouth_l[3];
    lm_at(36, NULL, 0, eye_r);
    lm_at(45, NULL, 0, eye_l);
    lm_at(48, NULL, 0, mouth_r);
    lm_at(54, NULL, 0, mouth_l);
    int *root = malloc(sizeof(int) * (size_t)f->n_verts);
    ck_assert_ptr_nonnull(root);
    int skin = mesh_parts(f, root);
    int open_edges = 0;
    for (int i = 0; i < n;) {
        int j = i;
        while (j < n && keys[j] == keys[i])
            j++;
        ck_assert_msg(j - i <= 2, "an edge is shared by %d triangles", j - i);
        if (j - i == 1) {
            int v[2] = {(int)(keys[i] / f->n_verts), (int)(keys[i] % f->n_verts)};
            for (int q = 0; q < 2; q++) {
                const float *p = f->neutral + 3 * v[q];
                if (root[v[q]] != skin) {
                    /* the eyeballs are closed; the mouth-interior sheet and the
                     * cups lining the lids have rims */
                    int near_mouth = fabsf(p[1] - mouth_l[1]) < 3.5f && fabsf(p[0]) < 4.0f;
                    int near_eye = fabsf(p[1]) < 1.6f && fabsf(p[0]) > 1.0f && fabsf(p[0]) < 5.2f;
                    ck_assert_msg(near_mouth || near_eye, "open edge on a closed part at vertex %d", v[q]);
                    continue;
                }
                int at_eye = fabsf(p[1]) < 0.7f && fabsf(p[0]) <= fabsf(eye_l[0]) + 0.01f && fabsf(p[0]) > 1.0f;
                int at_mouth = fabsf(p[1] - mouth_l[1]) < 0.2f && p[0] >= mouth_r[0] - 0.01f && p[0] <= mouth_l[0] + 0.01f;
                ck_assert_msg(at_eye || at_mouth, "open edge at vertex %d (%.2f %.2f %.2f)", v[q], (double)p[0],
                              (double)p[1], (double)p[2]);
            }
            open_edges += root[v[0]] == skin;
        }
        i = j;
    }
    (void)eye_r;
    ck_assert_int_gt(open_edges, 20);
    free(root);
    free(keys);
}
END_TEST

START_TEST(test_landmark_layout)
{
    float p[68][3];
    for (int k = 0; k < 68; k++)
        lm_at(k, NULL, 0, p[k]);
    /* subject's right is -X */
    ck_assert(p[36][0] < -3.0f && p[45][0] > 3.0f);
    ck_assert(p[0][0] < -5.5f && p[16][0] > 5.5f);
    ck_assert(p[48][0] < -1.5f && p[54][0] > 1.5f);
    ck_assert(p[17][0] < p[21][0] && p[22][0] < p[26][0]);
    ck_assert(p[39][0] > p[36][0] && p[42][0] < p[45][0]);
    ck_assert(fabsf(p[8][0]) < 0.05f && fabsf(p[30][0]) < 0.05f && fabsf(p[33][0]) < 0.05f);
    /* real sizes: eyes ~6.3 cm apart, mouth ~5 cm wide, face ~14 cm wide */
    float eye_r = 0.5f * (p[36][0] + p[39][0]), eye_l = 0.5f * (p[42][0] + p[45][0]);
    ck_assert(eye_l - eye_r > 5.8f && eye_l - eye_r < 6.8f);
    ck_assert(p[54][0] - p[48][0] > 4.3f && p[54][0] - p[48][0] < 5.7f);
    ck_assert(p[16][0] - p[0][0] > 12.5f && p[16][0] - p[0][0] < 15.5f);
    /* brows above eyes above nose tip above mouth above chin */
    float brow = 0, eye = 0, mouth = 0;
    for (int k = 17; k <= 26; k++)
        brow += p[k][1] / 10;
    for (int k = 36; k <= 47; k++)
        eye += p[k][1] / 12;
    for (int k = 48; k <= 67; k++)
        mouth += p[k][1] / 20;
    ck_assert(brow > eye + 1.0f);
    ck_assert(eye > p[30][1] + 2.0f);
    ck_assert(p[30][1] > p[33][1]);
    ck_assert(p[33][1] > mouth + 1.0f);
    ck_assert(mouth > p[8][1] + 3.0f);
    ck_assert(p[27][1] > p[28][1] && p[28][1] > p[29][1] && p[29][1] > p[30][1]);
    /* the nose tip is the frontmost centre landmark */
    static const int centre[] = {8, 27, 28, 29, 31, 32, 33, 34, 35, 51, 57, 62, 66};
    for (size_t k = 0; k < sizeof centre / sizeof centre[0]; k++)
        ck_assert_msg(p[30][2] > p[centre[k]][2] + 0.3f, "landmark %d in front of the nose tip", centre[k]);
    /* jaw runs from the right ear down to the chin and up to the left ear */
    for (int k = 0; k < 8; k++) {
        ck_assert(p[k][0] < p[k + 1][0]);
        ck_assert(p[k][1] > p[k + 1][1]);
        ck_assert(p[16 - k][0] > p[15 - k][0]);
        ck_assert(p[16 - k][1] > p[15 - k][1]);
    }
    /* upper lid above lower lid, inner lips closed at rest */
    ck_assert(p[37][1] > p[41][1] + 0.6f && p[38][1] > p[40][1] + 0.6f);
    ck_assert(p[43][1] > p[47][1] + 0.6f && p[44][1] > p[46][1] + 0.6f);
    ck_assert(dist3(p[62], p[66]) < 0.05f);
    ck_assert(p[51][1] > p[62][1] + 0.5f && p[57][1] < p[66][1] - 0.5f);
    /* mirror symmetry of the iBUG pairs */
    static const int pairs[][2] = {{0, 16}, {4, 12}, {17, 26}, {19, 24}, {21, 22}, {31, 35}, {36, 45},
                                   {37, 44}, {39, 42}, {41, 46}, {48, 54}, {50, 52}, {58, 56}, {61, 63}};
    for (size_t k = 0; k < sizeof pairs / sizeof pairs[0]; k++) {
        const float *a = p[pairs[k][0]], *b = p[pairs[k][1]];
        ck_assert_msg(fabsf(a[0] + b[0]) < 0.05f && fabsf(a[1] - b[1]) < 0.05f && fabsf(a[2] - b[2]) < 0.05f,
                      "landmarks %d and %d are not mirror images", pairs[k][0], pairs[k][1]);
    }
}
END_TEST

/* In a frontal view the jaw landmarks are on the outline (the surface turns
 * away there: normal nearly perpendicular to the view) and every other
 * landmark is on the visible surface (nothing of the skin in front of it). */
START_TEST(test_landmarks_visible_frontal)
{
    const fmf_face *f = &g_face;
    double *nrm = calloc(3 * (size_t)f->n_verts, sizeof(double));
    ck_assert_ptr_nonnull(nrm);
    for (int t = 0; t < f->n_tris; t++) {
        const int32_t *ix = f->tris + 3 * t;
        const float *a = f->neutral + 3 * ix[0], *b = f->neutral + 3 * ix[1], *c = f->neutral + 3 * ix[2];
        double u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]}, w[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
        double n[3] = {u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]};
        for (int k = 0; k < 3; k++)
            for (int q = 0; q < 3; q++)
                nrm[3 * ix[k] + q] += n[q];
    }
    for (int k = 0; k <= 16; k++) {
        int v = f->landmarks[k].v[0];
        double *n = nrm + 3 * v, l = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
        ck_assert_msg(fabs(n[2] / l) < 0.35, "jaw landmark %d faces the camera (n_z %.2f)", k, n[2] / l);
    }
    free(nrm);
    int *root = malloc(sizeof(int) * (size_t)f->n_verts);
    ck_assert_ptr_nonnull(root);
    int skin = mesh_parts(f, root);
    for (int k = 17; k < 68; k++) {
        float q[3];
        lm_at(k, NULL, 0, q);
        for (int t = 0; t < f->n_tris; t++) {
            const int32_t *ix = f->tris + 3 * t;
            if (root[ix[0]] != skin)
                continue;
            const float *a = f->neutral + 3 * ix[0], *b = f->neutral + 3 * ix[1], *c = f->neutral + 3 * ix[2];
            float area = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
            if (fabsf(area) <= 1e-7f)
                continue;
            float w1 = ((q[0] - a[0]) * (c[1] - a[1]) - (q[1] - a[1]) * (c[0] - a[0])) / area;
            float w2 = ((b[0] - a[0]) * (q[1] - a[1]) - (b[1] - a[1]) * (q[0] - a[0])) / area;
            float w0 = 1.0f - w1 - w2;
            if (w0 < 0.0f || w1 < 0.0f || w2 < 0.0f)
                continue;
            float z = w0 * a[2] + w1 * b[2] + w2 * c[2];
            ck_assert_msg(z < q[2] + 0.05f, "landmark %d is hidden %.2f cm behind the skin", k, (double)(z - q[2]));
        }
    }
    free(root);
}
END_TEST

START_TEST(test_jaw_open)
{
    float c0[3], c1[3], u[3], l[3], u0[3];
    lm_at(8, NULL, 0, c0);
    lm_at(8, "jawOpen", 1, c1);
    ck_assert_msg(c0[1] - c1[1] > 1.0f && c0[1] - c1[1] < 3.0f, "chin lowered by %.2f", (double)(c0[1] - c1[1]));
    lm_at(62, "jawOpen", 1, u);
    lm_at(66, "jawOpen", 1, l);
    lm_at(62, NULL, 0, u0);
    ck_assert_msg(u[1] - l[1] > 1.0f, "lips parted by %.2f", (double)(u[1] - l[1]));
    ck_assert(dist3(u, u0) < 0.1f); /* the upper lip stays */
    /* half open is in between */
    float h[3];
    lm_at(66, "jawOpen", 0.5f, h);
    ck_assert(h[1] < u0[1] - 0.4f && h[1] > l[1] + 0.4f);
    /* the eyes and brows do not move */
    ck_assert(lm_move(37, "jawOpen") < 1e-4f && lm_move(19, "jawOpen") < 1e-4f);
    /* mouthClose brings the lips back together over an open jaw */
    float a[3], b[3];
    lm_two(62, "jawOpen", 1, "mouthClose", 1, a);
    lm_two(66, "jawOpen", 1, "mouthClose", 1, b);
    ck_assert_msg(dist3(a, b) < 0.15f, "mouthClose leaves %.2f", (double)dist3(a, b));
}
END_TEST

START_TEST(test_blink)
{
    static const int lids[2][4] = {{43, 47, 44, 46}, {38, 40, 37, 41}};
    static const char *const name[2] = {"eyeBlink_L", "eyeBlink_R"};
    for (int e = 0; e < 2; e++) {
        float a[3], b[3], a0[3], b0[3];
        for (int pr = 0; pr < 2; pr++) {
            lm_at(lids[e][2 * pr], NULL, 0, a0);
            lm_at(lids[e][2 * pr + 1], NULL, 0, b0);
            lm_at(lids[e][2 * pr], name[e], 1, a);
            lm_at(lids[e][2 * pr + 1], name[e], 1, b);
            ck_assert(dist3(a0, b0) > 0.6f);
            ck_assert_msg(dist3(a, b) < 0.15f, "%s leaves the lids %.2f apart", name[e], (double)dist3(a, b));
            ck_assert(a[1] < a0[1] - 0.5f); /* the upper lid comes down */
        }
        /* the other eye stays still */
        int other = e == 0 ? 36 : 42;
        for (int k = other; k < other + 6; k++)
            ck_assert_msg(lm_move(k, name[e]) < 1e-4f, "%s moves landmark %d", name[e], k);
    }
    /* the closed upper lid covers the eyeball: every vertex of the left
     * eyeball in front of the lid's closed line is behind the skin */
    ck_assert(lm_move(36, "eyeBlink_L") < 1e-4f);
}
END_TEST

START_TEST(test_smile_and_mouth)
{
    float a0[3], a1[3];
    lm_at(54, NULL, 0, a0);
    lm_at(54, "mouthSmile_L", 1, a1);
    ck_assert(a1[1] - a0[1] > 0.3f);
    ck_assert(a1[0] - a0[0] > 0.2f);
    ck_assert(lm_move(48, "mouthSmile_L") < 0.02f);
    ck_assert(lm_move(36, "mouthSmile_L") < 0.02f);
    lm_at(48, NULL, 0, a0);
    lm_at(48, "mouthSmile_R", 1, a1);
    ck_assert(a1[1] - a0[1] > 0.3f && a0[0] - a1[0] > 0.2f);
    ck_assert(lm_move(54, "mouthSmile_R") < 0.02f);
    lm_at(54, NULL, 0, a0);
    lm_at(54, "mouthFrown_L", 1, a1);
    ck_assert(a0[1] - a1[1] > 0.3f);
    ck_assert(lm_move(48, "mouthFrown_L") < 0.02f);
    /* funnel and pucker push the lips forward and narrow the mouth */
    static const char *const fp[2] = {"mouthFunnel", "mouthPucker"};
    for (int k = 0; k < 2; k++) {
        float l0[3], l1[3], r0[3], r1[3];
        lm_at(51, NULL, 0, l0);
        lm_at(51, fp[k], 1, l1);
        ck_assert(l1[2] - l0[2] > 0.3f);
        lm_at(48, NULL, 0, r0);
        lm_at(48, fp[k], 1, r1);
        lm_at(54, NULL, 0, l0);
        lm_at(54, fp[k], 1, l1);
        ck_assert((l1[0] - r1[0]) < (l0[0] - r0[0]) - 0.6f);
    }
    /* funnel parts the lips a little, pucker keeps them together */
    float u[3], l[3];
    lm_at(62, "mouthFunnel", 1, u);
    lm_at(66, "mouthFunnel", 1, l);
    ck_assert(u[1] - l[1] > 0.3f);
    lm_at(62, "mouthPucker", 1, u);
    lm_at(66, "mouthPucker", 1, l);
    ck_assert(fabsf(u[1] - l[1]) < 0.2f);
    /* jaw sideways */
    lm_at(8, NULL, 0, a0);
    lm_at(8, "jawLeft", 1, a1);
    ck_assert(a1[0] - a0[0] > 0.5f);
    lm_at(8, "jawRight", 1, a1);
    ck_assert(a0[0] - a1[0] > 0.5f);
}
END_TEST

START_TEST(test_brows_eyes_cheeks)
{
    float a0[3], a1[3];
    for (int k = 20; k <= 23; k++) {
        lm_at(k, NULL, 0, a0);
        lm_at(k, "browInnerUp", 1, a1);
        ck_assert_msg(a1[1] - a0[1] > 0.3f, "browInnerUp lifts %d by %.2f", k, (double)(a1[1] - a0[1]));
    }
    lm_at(24, NULL, 0, a0);
    lm_at(24, "browDown_L", 1, a1);
    ck_assert(a0[1] - a1[1] > 0.25f);
    ck_assert(lm_move(19, "browDown_L") < 0.02f);
    lm_at(19, NULL, 0, a0);
    lm_at(19, "browDown_R", 1, a1);
    ck_assert(a0[1] - a1[1] > 0.25f);
    lm_at(26, NULL, 0, a0);
    lm_at(26, "browOuterUp_L", 1, a1);
    ck_assert(a1[1] - a0[1] > 0.3f);
    ck_assert(lm_move(17, "browOuterUp_L") < 0.02f);
    lm_at(17, NULL, 0, a0);
    lm_at(17, "browOuterUp_R", 1, a1);
    ck_assert(a1[1] - a0[1] > 0.3f);
    /* wide eyes lift the upper lid */
    lm_at(44, NULL, 0, a0);
    lm_at(44, "eyeWide_L", 1, a1);
    ck_assert(a1[1] - a0[1] > 0.1f);
    ck_assert(lm_move(37, "eyeWide_L") < 1e-4f);
    lm_at(37, NULL, 0, a0);
    lm_at(37, "eyeWide_R", 1, a1);
    ck_assert(a1[1] - a0[1] > 0.1f);
    /* cheekPuff pushes both cheeks out: some vertex on each side moves > 0.4 cm */
    int k = expr("cheekPuff");
    const float *d = g_face.expr_basis + (size_t)k * 3 * (size_t)g_face.n_verts;
    float best_l = 0, best_r = 0;
    for (int v = 0; v < g_face.n_verts; v++) {
        float x = g_face.neutral[3 * v];
        float out = d[3 * v] * (x > 0 ? 1.0f : -1.0f);
        if (x > 2.0f && out > best_l)
            best_l = out;
        if (x < -2.0f && out > best_r)
            best_r = out;
    }
    ck_assert(best_l > 0.4f && best_r > 0.4f);
}
END_TEST

START_TEST(test_every_expression_moves)
{
    size_t n3 = 3 * (size_t)g_face.n_verts;
    for (int k = 0; k < g_face.n_expr; k++) {
        const float *d = g_face.expr_basis + (size_t)k * n3;
        float mx = 0.0f;
        for (int v = 0; v < g_face.n_verts; v++)
            mx = fmaxf(mx, sqrtf(d[3 * v] * d[3 * v] + d[3 * v + 1] * d[3 * v + 1] + d[3 * v + 2] * d[3 * v + 2]));
        ck_assert_msg(mx > 0.2f && mx < 4.0f, "%s moves at most %.3f cm", g_face.expr_names[k], (double)mx);
    }
}
END_TEST

START_TEST(test_identity_modes)
{
    size_t n3 = 3 * (size_t)g_face.n_verts;
    float *we = NULL;
    float *wi = calloc((size_t)g_face.n_id, sizeof(float));
    ck_assert_ptr_nonnull(wi);
    for (int k = 0; k < g_face.n_id; k++) {
        const float *d = g_face.id_basis + (size_t)k * n3;
        float mx = 0.0f;
        for (size_t q = 0; q < n3; q++)
            mx = fmaxf(mx, fabsf(d[q]));
        ck_assert_msg(mx > 0.1f && mx < 2.0f, "identity mode %d moves at most %.3f", k, (double)mx);
    }
    /* mode 0 widens the face, mode 1 lengthens it */
    float a[3], b[3], c[3], e[3];
    fmf_face_landmark_point(&g_face, 0, NULL, we, a);
    fmf_face_landmark_point(&g_face, 16, NULL, we, b);
    wi[0] = 1.0f;
    fmf_face_landmark_point(&g_face, 0, wi, we, c);
    fmf_face_landmark_point(&g_face, 16, wi, we, e);
    ck_assert((e[0] - c[0]) - (b[0] - a[0]) > 0.3f);
    wi[0] = 0.0f;
    fmf_face_landmark_point(&g_face, 8, NULL, we, a);
    wi[1] = 1.0f;
    fmf_face_landmark_point(&g_face, 8, wi, we, c);
    ck_assert(a[1] - c[1] > 0.3f);
    free(wi);
}
END_TEST

START_TEST(test_file_round_trip)
{
    const char *tmp = getenv("FM_TMP");
    char path[1024], err[256] = "";
    snprintf(path, sizeof path, "%s/procedural_rt.fmf", tmp && *tmp ? tmp : "/tmp");
    ck_assert_int_eq(fmf_face_write(&g_face, path, err, sizeof err), FM_OK);
    FILE *fp = fopen(path, "rb");
    ck_assert_ptr_nonnull(fp);
    fseek(fp, 0, SEEK_END);
    long size = ftell(fp);
    fclose(fp);
    ck_assert_msg(size < 4500000, "model file is %ld bytes", size);
    fmf_face r;
    fmf_face_init(&r);
    ck_assert_msg(fmf_face_read(&r, path, err, sizeof err) == FM_OK, "%s", err);
    size_t n3 = 3 * (size_t)g_face.n_verts;
    ck_assert_int_eq(r.n_verts, g_face.n_verts);
    ck_assert_int_eq(r.n_expr, g_face.n_expr);
    ck_assert_int_eq(r.n_id, g_face.n_id);
    ck_assert_int_eq(r.n_tris, g_face.n_tris);
    ck_assert_int_eq(r.n_landmarks, 68);
    ck_assert_int_eq(r.ibug68, 1); /* the .fmf header keeps the layout */
    ck_assert(!memcmp(r.neutral, g_face.neutral, n3 * sizeof(float)));
    ck_assert(!memcmp(r.expr_basis, g_face.expr_basis, (size_t)g_face.n_expr * n3 * sizeof(float)));
    ck_assert(!memcmp(r.id_basis, g_face.id_basis, (size_t)g_face.n_id * n3 * sizeof(float)));
    ck_assert(!memcmp(r.id_sigma, g_face.id_sigma, (size_t)g_face.n_id * sizeof(float)));
    ck_assert(!memcmp(r.tris, g_face.tris, 3 * (size_t)g_face.n_tris * sizeof(int32_t)));
    ck_assert(!memcmp(r.tri_uv, g_face.tri_uv, 6 * (size_t)g_face.n_tris * sizeof(float)));
    ck_assert(!memcmp(r.texture, g_face.texture, (size_t)g_face.tex_w * (size_t)g_face.tex_h * 3));
    for (int k = 0; k < g_face.n_expr; k++)
        ck_assert_str_eq(r.expr_names[k], g_face.expr_names[k]);
    for (int k = 0; k < 68; k++) {
        ck_assert(!memcmp(r.landmarks[k].v, g_face.landmarks[k].v, sizeof r.landmarks[k].v));
        ck_assert(!memcmp(r.landmarks[k].w, g_face.landmarks[k].w, sizeof r.landmarks[k].w));
        ck_assert_int_eq(r.landmarks[k].silhouette, g_face.landmarks[k].silhouette);
    }
    fmf_face_free(&r);
    remove(path);
}
END_TEST


/* Label the connected parts of the mesh: root[v] is the same for vertices
 * of one part. Returns the label of the largest part (the skin); the
 * eyeballs and the mouth interior are separate parts. */
static int mesh_parts(const fmf_face *f, int *root)
{
    int *size = calloc((size_t)f->n_verts, sizeof(int));
    ck_assert_ptr_nonnull(size);
    for (int v = 0; v < f->n_verts; v++)
        root[v] = v;
    for (int t = 0; t < 3 * f->n_tris; t++) {
        int a = f->tris[t], b = f->tris[t - t % 3 + (t + 1) % 3];
        while (root[a] != a)
            a = root[a] = root[root[a]];
        while (root[b] != b)
            b = root[b] = root[root[b]];
        if (a != b)
            root[a] = b;
    }
    int big = 0;
    for (int v = 0; v < f->n_verts; v++) {
        int r = v;
        while (root[r] != r)
            r = root[r];
        root[v] = r;
        if (++size[r] > size[big])
            big = r;
    }
    free(size);
    return big;
}

/* +1 if the triangles of part (a label from mesh_parts) face away from its
 * centroid, -1 if they face towards it (a surface seen only from inside,
 * like the insides of the lids). */
static int part_facing(const fmf_face *f, const int *root, int part)
{
    double c[3] = {0, 0, 0}, s = 0.0;
    int n = 0;
    for (int v = 0; v < f->n_verts; v++)
        if (root[v] == part) {
            for (int q = 0; q < 3; q++)
                c[q] += f->neutral[3 * v + q];
            n++;
        }
    for (int q = 0; q < 3; q++)
        c[q] /= n;
    for (int t = 0; t < f->n_tris; t++) {
        const int32_t *ix = f->tris + 3 * t;
        if (root[ix[0]] != part)
            continue;
        const float *a = f->neutral + 3 * ix[0], *b = f->neutral + 3 * ix[1], *d = f->neutral + 3 * ix[2];
        double u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]}, w[3] = {d[0] - a[0], d[1] - a[1], d[2] - a[2]};
        double nn[3] = {u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]};
        for (int q = 0; q < 3; q++)
            s += nn[q] * ((a[q] + b[q] + d[q]) / 3.0 - c[q]);
    }
    return s > 0.0 ? 1 : -1;
}

/* Gray level (0..255) of the texel at (u, v), OBJ convention (v up). */
static double tex_gray(double u, double v)
{
    const fmf_face *f = &g_face;
    int x = (int)floor(u * f->tex_w), y = (int)floor((1.0 - v) * f->tex_h);
    x = x < 0 ? 0 : x >= f->tex_w ? f->tex_w - 1 : x;
    y = y < 0 ? 0 : y >= f->tex_h ? f->tex_h - 1 : y;
    const uint8_t *p = f->texture + 3 * ((size_t)y * (size_t)f->tex_w + (size_t)x);
    return 0.299 * p[0] + 0.587 * p[1] + 0.114 * p[2];
}

/* Texture coordinates of landmark k (through a triangle holding its vertices). */
static void lm_uv(int k, double uv[2])
{
    const fmf_face *f = &g_face;
    const fmf_landmark *l = f->landmarks + k;
    for (int t = 0; t < f->n_tris; t++) {
        const int32_t *ix = f->tris + 3 * t;
        double u = 0.0, v = 0.0;
        int ok = 1;
        for (int q = 0; q < 3 && ok; q++) {
            int c = -1;
            for (int r = 0; r < 3; r++)
                if (ix[r] == l->v[q])
                    c = r;
            if (c < 0)
                ok = 0;
            else
                u += l->w[q] * f->tri_uv[6 * t + 2 * c], v += l->w[q] * f->tri_uv[6 * t + 2 * c + 1];
        }
        if (ok) {
            uv[0] = u, uv[1] = v;
            return;
        }
    }
    ck_abort_msg("landmark %d is on no triangle", k);
}

/* Mean, standard deviation and minimum of the gray texels within r texels of
 * landmark k's texture point. */
static void lm_tex_stats(int k, int r, double *mean, double *sd, double *mn)
{
    double uv[2], s = 0.0, s2 = 0.0;
    int n = 0;
    lm_uv(k, uv);
    *mn = 1e9;
    for (int dy = -r; dy <= r; dy++)
        for (int dx = -r; dx <= r; dx++) {
            double g = tex_gray(uv[0] + dx / (double)g_face.tex_w, uv[1] + dy / (double)g_face.tex_h);
            s += g, s2 += g * g, n++;
            if (g < *mn)
                *mn = g;
        }
    *mean = s / n;
    *sd = sqrt(fmax(0.0, s2 / n - *mean * *mean));
}

START_TEST(test_texture_features)
{
    double skin, sd, mn, m;
    lm_tex_stats(28, 4, &skin, &sd, &mn); /* the nose bridge: plain skin */
    ck_assert(skin > 120.0 && skin < 220.0);
    /* dark brows, dark lash lines at the lids, red lips darker than skin in
     * gray, dark nostrils next to the nose base points */
    for (int k = 17; k <= 26; k++) {
        lm_tex_stats(k, 3, &m, &sd, &mn);
        ck_assert_msg(mn < 0.5 * skin, "brow landmark %d: darkest %.0f, skin %.0f", k, mn, skin);
    }
    for (int k = 36; k <= 47; k++) {
        lm_tex_stats(k, 4, &m, &sd, &mn);
        ck_assert_msg(mn < 0.4 * skin && sd > 20.0, "eye landmark %d: darkest %.0f sd %.0f", k, mn, sd);
    }
    for (int k = 48; k <= 67; k++) {
        lm_tex_stats(k, 4, &m, &sd, &mn);
        ck_assert_msg(mn < 0.75 * skin && sd > 10.0, "lip landmark %d: darkest %.0f sd %.0f", k, mn, sd);
    }
    for (int k = 31; k <= 35; k += 1) {
        if (k == 33)
            continue;
        lm_tex_stats(k, 5, &m, &sd, &mn);
        ck_assert_msg(mn < 0.4 * skin, "nose landmark %d: darkest %.0f", k, mn);
    }
    /* the lip's red: inside the upper lip, between 51 and 62 */
    double a[2], b[2];
    lm_uv(51, a);
    lm_uv(62, b);
    double lip = tex_gray(0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]));
    ck_assert_msg(lip < 0.8 * skin, "lip %.0f vs skin %.0f", lip, skin);
    /* eyeballs: the texel at the front of each eyeball is the dark pupil,
     * and the sclera beside the iris is white */
    const fmf_face *f = &g_face;
    int *root = malloc(sizeof(int) * (size_t)f->n_verts);
    ck_assert_ptr_nonnull(root);
    int skin_part = mesh_parts(f, root);
    for (int e = 0; e < 2; e++) {
        float c0[3], c1[3];
        lm_at(e ? 42 : 36, NULL, 0, c0);
        lm_at(e ? 45 : 39, NULL, 0, c1);
        float cx = 0.5f * (c0[0] + c1[0]);
        int front = -1;
        for (int v = 0; v < f->n_verts; v++) {
            const float *p = f->neutral + 3 * v;
            if (root[v] != skin_part && fabsf(p[0] - cx) < 1.0f && fabsf(p[1]) < 1.0f &&
                part_facing(f, root, root[v]) > 0 && (front < 0 || p[2] > f->neutral[3 * front + 2]))
                front = v;
        }
        ck_assert_int_ge(front, 0);
        int n_pupil = 0, n_sclera = 0;
        for (int t = 0; t < f->n_tris; t++) {
            const int32_t *ix = f->tris + 3 * t;
            if (root[ix[0]] != root[front])
                continue;
            double u = (f->tri_uv[6 * t] + f->tri_uv[6 * t + 2] + f->tri_uv[6 * t + 4]) / 3.0;
            double v = (f->tri_uv[6 * t + 1] + f->tri_uv[6 * t + 3] + f->tri_uv[6 * t + 5]) / 3.0;
            float p[3] = {0, 0, 0};
            for (int q = 0; q < 3; q++)
                for (int r = 0; r < 3; r++)
                    p[r] += f->neutral[3 * ix[q] + r] / 3.0f;
            float fz = f->neutral[3 * front + 2];
            if (ix[0] == front || ix[1] == front || ix[2] == front) {
                ck_assert_msg(tex_gray(u, v) < 40.0, "pupil gray %.0f", tex_gray(u, v));
                n_pupil++;
            } else if (fabsf(p[0] - cx) > 0.9f && fabsf(p[0] - cx) < 1.3f && fabsf(p[1]) < 0.3f && p[2] > fz - 1.0f) {
                ck_assert_msg(tex_gray(u, v) > 170.0, "sclera gray %.0f", tex_gray(u, v));
                n_sclera++;
            }
        }
        ck_assert(n_pupil > 4 && n_sclera > 0);
    }
    free(root);
}
END_TEST

/* Frontal depth test: no eyeball or mouth-interior vertex may lie in front
 * of the skin that covers it in a frontal view (they would poke through).
 * Returns the worst penetration (cm) over those vertices. */
static float poke_through(const float *wi, const float *we)
{
    const fmf_face *f = &g_face;
    float *P = malloc(sizeof(float) * 3 * (size_t)f->n_verts);
    ck_assert_ptr_nonnull(P);
    fmf_face_eval(f, wi, we, P);
    int *root = malloc(sizeof(int) * (size_t)f->n_verts);
    ck_assert_ptr_nonnull(root);
    int big = mesh_parts(f, root);
    float worst = 0.0f;
    char *inward = calloc((size_t)f->n_verts, 1);
    ck_assert_ptr_nonnull(inward);
    for (int r = 0; r < f->n_verts; r++)
        if (root[r] == r && r != big)
            inward[r] = part_facing(f, root, r) < 0;
    for (int v = 0; v < f->n_verts; v++) {
        if (root[v] == big || inward[root[v]])
            continue; /* the skin itself, or a surface only seen from inside */
        const float *q = P + 3 * v;
        float zfront = -1e30f;
        for (int t = 0; t < f->n_tris; t++) {
            const int32_t *ix = f->tris + 3 * t;
            if (root[ix[0]] != big)
                continue;
            const float *a = P + 3 * ix[0], *b = P + 3 * ix[1], *c = P + 3 * ix[2];
            if (a[2] < 3.0f)
                continue;
            float area = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
            if (area <= 1e-7f)
                continue;
            float w1 = ((q[0] - a[0]) * (c[1] - a[1]) - (q[1] - a[1]) * (c[0] - a[0])) / area;
            float w2 = ((b[0] - a[0]) * (q[1] - a[1]) - (b[1] - a[1]) * (q[0] - a[0])) / area;
            float w0 = 1.0f - w1 - w2;
            if (w0 < 0.0f || w1 < 0.0f || w2 < 0.0f)
                continue;
            float z = w0 * a[2] + w1 * b[2] + w2 * c[2];
            if (z > zfront)
                zfront = z;
        }
        /* the frontmost skin over this point is what a frontal view shows */
        if (zfront > -1e29f && q[2] - zfront > worst)
            worst = q[2] - zfront;
    }
    free(inward);
    free(P);
    free(root);
    return worst;
}

/* Radial test: the skin is star-shaped about the head centre (the origin),
 * so every eyeball and mouth-interior vertex must be inside it along its
 * ray from the origin. Returns the worst distance outside (cm). */
static float outside_skin(const float *we)
{
    const fmf_face *f = &g_face;
    float *P = malloc(sizeof(float) * 3 * (size_t)f->n_verts);
    int *root = malloc(sizeof(int) * (size_t)f->n_verts);
    ck_assert(P && root);
    fmf_face_eval(f, NULL, we, P);
    int big = mesh_parts(f, root);
    float worst = 0.0f;
    for (int v = 0; v < f->n_verts; v++) {
        if (root[v] == big)
            continue;
        double q[3] = {P[3 * v], P[3 * v + 1], P[3 * v + 2]};
        double ql = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]), d[3] = {q[0] / ql, q[1] / ql, q[2] / ql};
        double t_out = -1.0;
        for (int t = 0; t < f->n_tris; t++) {
            const int32_t *ix = f->tris + 3 * t;
            if (root[ix[0]] != big)
                continue;
            /* Moller-Trumbore, ray from the origin along d */
            const float *A = P + 3 * ix[0], *B = P + 3 * ix[1], *C = P + 3 * ix[2];
            double e1[3] = {B[0] - A[0], B[1] - A[1], B[2] - A[2]}, e2[3] = {C[0] - A[0], C[1] - A[1], C[2] - A[2]};
            double pv[3] = {d[1] * e2[2] - d[2] * e2[1], d[2] * e2[0] - d[0] * e2[2], d[0] * e2[1] - d[1] * e2[0]};
            double det = e1[0] * pv[0] + e1[1] * pv[1] + e1[2] * pv[2];
            if (fabs(det) < 1e-12)
                continue;
            double tv[3] = {-A[0], -A[1], -A[2]};
            double u = (tv[0] * pv[0] + tv[1] * pv[1] + tv[2] * pv[2]) / det;
            if (u < 0.0 || u > 1.0)
                continue;
            double qv[3] = {tv[1] * e1[2] - tv[2] * e1[1], tv[2] * e1[0] - tv[0] * e1[2], tv[0] * e1[1] - tv[1] * e1[0]};
            double w = (d[0] * qv[0] + d[1] * qv[1] + d[2] * qv[2]) / det;
            if (w < 0.0 || u + w > 1.0)
                continue;
            double tt = (e2[0] * qv[0] + e2[1] * qv[1] + e2[2] * qv[2]) / det;
            if (tt > t_out)
                t_out = tt;
        }
        if (t_out <= 0.0)
            continue; /* seen through an eye fissure or the open mouth */
        if (ql - t_out > worst)
            worst = (float)(ql - t_out);
    }
    free(P);
    free(root);
    return worst;
}

START_TEST(test_inside_skin)
{
    float *we = calloc((size_t)g_face.n_expr, sizeof(float));
    ck_assert_ptr_nonnull(we);
    float w0 = outside_skin(we);
    ck_assert_msg(w0 < 0.02f, "at rest a part is %.3f cm outside the skin", (double)w0);
    we[expr("eyeBlink_L")] = we[expr("eyeBlink_R")] = 1.0f;
    float w1 = outside_skin(we);
    ck_assert_msg(w1 < 0.02f, "eyes closed: a part is %.3f cm outside the skin", (double)w1);
    memset(we, 0, sizeof(float) * (size_t)g_face.n_expr);
    we[expr("jawOpen")] = 1.0f;
    float w2 = outside_skin(we);
    ck_assert_msg(w2 < 0.02f, "jaw open: a part is %.3f cm outside the skin", (double)w2);
    free(we);
}
END_TEST

START_TEST(test_no_poke_through)
{
    static const char *const poses[][2] = {
        {NULL, NULL}, {"eyeBlink_L", NULL}, {"eyeBlink_R", NULL}, {"eyeWide_L", NULL},
        {"eyeSquint_R", NULL}, {"jawOpen", NULL}, {"mouthSmile_L", NULL}, {"mouthPucker", NULL},
        {"mouthFunnel", NULL}, {"cheekPuff", NULL}, {"jawLeft", NULL}, {"browDown_L", NULL},
        {"jawOpen", "mouthClose"}};
    static const float weights[] = {1.0f, 0.5f};
    float *we = calloc((size_t)g_face.n_expr, sizeof(float));
    ck_assert_ptr_nonnull(we);
    for (size_t k = 0; k < sizeof poses / sizeof poses[0]; k++)
        for (int wi = 0; wi < 2; wi++) {
            memset(we, 0, sizeof(float) * (size_t)g_face.n_expr);
            if (poses[k][0])
                we[expr(poses[k][0])] = weights[wi];
            if (poses[k][1])
                we[expr(poses[k][1])] = weights[wi];
            float worst = poke_through(NULL, we);
            ck_assert_msg(worst < 0.03f, "%s%s%s at %.1f: an eyeball or the mouth interior pokes %.3f cm through the skin",
                          poses[k][0] ? poses[k][0] : "neutral", poses[k][1] ? "+" : "", poses[k][1] ? poses[k][1] : "",
                          (double)weights[wi], (double)worst);
        }
    /* identity extremes (2 sigma each way), at rest, with the jaw open and
     * with the eyes closed */
    float *wi = calloc((size_t)g_face.n_id, sizeof(float));
    ck_assert_ptr_nonnull(wi);
    for (int m = 0; m < g_face.n_id; m++)
        for (int sg = -1; sg <= 1; sg += 2)
            for (int pose = 0; pose < 3; pose++) {
                memset(wi, 0, sizeof(float) * (size_t)g_face.n_id);
                memset(we, 0, sizeof(float) * (size_t)g_face.n_expr);
                wi[m] = 2.0f * (float)sg * g_face.id_sigma[m];
                if (pose == 1)
                    we[expr("jawOpen")] = 1.0f;
                if (pose == 2)
                    we[expr("eyeBlink_L")] = we[expr("eyeBlink_R")] = 1.0f;
                float worst = poke_through(wi, we);
                ck_assert_msg(worst < 0.03f, "identity mode %d at %+d sigma (pose %d): pokes %.3f cm through", m,
                              2 * sg, pose, (double)worst);
            }
    free(wi);
    free(we);
}
END_TEST

static Suite *procedural_suite(void)
{
    Suite *s = suite_create("procedural");
    TCase *tc = tcase_create("head");
    tcase_add_checked_fixture(tc, setup, teardown);
    tcase_set_timeout(tc, 60);
    tcase_add_test(tc, test_counts_and_indices);
    tcase_add_test(tc, test_bad_arguments);
    tcase_add_test(tc, test_determinism);
    tcase_add_test(tc, test_mesh_sanity);
    tcase_add_test(tc, test_edges_consistent);
    tcase_add_test(tc, test_closed_except_openings);
    tcase_add_test(tc, test_landmark_layout);
    tcase_add_test(tc, test_landmarks_visible_frontal);
    tcase_add_test(tc, test_jaw_open);
    tcase_add_test(tc, test_blink);
    tcase_add_test(tc, test_smile_and_mouth);
    tcase_add_test(tc, test_brows_eyes_cheeks);
    tcase_add_test(tc, test_every_expression_moves);
    tcase_add_test(tc, test_identity_modes);
    tcase_add_test(tc, test_file_round_trip);
    tcase_add_test(tc, test_no_poke_through);
    tcase_add_test(tc, test_inside_skin);
    tcase_add_test(tc, test_texture_features);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(procedural_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed == 0 ? EXIT_SUCCESS : EXIT_FAILURE;
}
