/*
 * render.c - the OSMesa part of the renderer: a legacy fixed-function GL
 * context, the exact camera frustum, the lit and textured face, shadows and
 * the landmark key-colour pass.
 *
 * Vertices are blended, posed and lit on the CPU (camera coordinates), so GL
 * only rasterizes: the modelview is the identity and the projection is
 * fmr__frustum's. Lighting is per vertex (Gouraud), colours modulate the
 * texture per fragment.
 */
#include <GL/gl.h>
#include <GL/osmesa.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "render.h"
#include "render_internal.h"
#include "runtime/geometry.h"

#define NEAR_CM 1.0
#define FAR_CM 2000.0
#define SHADOW_GRID 192

struct fmr_renderer {
    OSMesaContext ctx;
    int w, h;
    uint8_t *fb;   /* w * h * 4, OSMesa's colour buffer (row 0 at the bottom) */
    uint8_t *bg;   /* w * h * 3, row 0 at the top */
    const fmf_face *face;
    GLuint tex;
    int has_tex;
    float *vpos;   /* n_verts * 3, model then camera coordinates */
    float *vnrm;   /* n_verts * 3 */
    float *vlit;   /* n_verts * 3: lit colour factor */
    float *shadow; /* n_verts: 1 lit by light 0, 0 in its shadow */
    float *depth;  /* SHADOW_GRID^2 shadow map */
    float *cpos;   /* n_tris * 9 unrolled corner positions */
    uint8_t *ccol; /* n_tris * 12 unrolled corner colours RGBA */
    float *cuv;    /* n_tris * 6 unrolled texture coordinates */
    float *zbuf;   /* w * h depth readback for fmr_visibility (lazily allocated) */
};

/*
 * The frustum. GL maps NDC x in [-1, 1] to window x_w in [0, W], with pixel
 * column i covering [i, i + 1] and sampled at its centre i + 0.5. The project
 * puts pixel centres at integers with cx = (W - 1) / 2, so x_w = u + 0.5 and
 *   x_w = u + 0.5 = (W - 1) / 2 + f X / -Z + 0.5 = W / 2 + f X / -Z,
 *   x_ndc = 2 x_w / W - 1 = (2 f / W) X / -Z.
 * A symmetric glFrustum gives x_ndc = (2 n / (r - l)) X / -Z, hence
 * r = -l = n W / (2 f). Rows: after flipping the readback, image row v is GL
 * row H - 1 - v with centre y_w = H - 0.5 - v, and v = cy - f Y / -Z gives
 * y_w = H / 2 + f Y / -Z: the same form, t = -b = n H / (2 f). So the
 * principal point is exactly the image centre and no offset is needed.
 */
static void fmr__frustum(double focal, int w, int h, double out[4])
{
    out[0] = -NEAR_CM * w / (2.0 * focal);
    out[1] = NEAR_CM * w / (2.0 * focal);
    out[2] = -NEAR_CM * h / (2.0 * focal);
    out[3] = NEAR_CM * h / (2.0 * focal);
}

/*
 * LeakSanitizer's hook, read only in SANITIZE=1 builds (any program linking
 * the renderer): libOSMesa keeps a few hundred bytes of per-process state it
 * never frees (seen with Mesa 22, even after the context is unbound and
 * destroyed), which would fail every rendering test and tool run at exit.
 * Our own allocations stay checked.
 */
const char *__lsan_default_suppressions(void);
const char *__lsan_default_suppressions(void) { return "leak:libOSMesa.so\n"; }
const char *__lsan_default_options(void);
const char *__lsan_default_options(void) { return "print_suppressions=0"; }

static void set_err(char *err, size_t n, const char *msg)
{
    if (err && n)
        snprintf(err, n, "%s", msg);
}

void fmr_destroy(fmr_renderer *r)
{
    if (!r)
        return;
    if (r->ctx) {
        if (r->tex && OSMesaMakeCurrent(r->ctx, r->fb, GL_UNSIGNED_BYTE, r->w, r->h))
            glDeleteTextures(1, &r->tex);
        /* Unbind first: a context destroyed while current keeps its
         * framebuffer alive. */
        if (OSMesaGetCurrentContext() == r->ctx)
            OSMesaMakeCurrent(NULL, NULL, GL_UNSIGNED_BYTE, 0, 0);
        OSMesaDestroyContext(r->ctx);
    }
    free(r->fb);
    free(r->bg);
    free(r->vpos);
    free(r->vnrm);
    free(r->vlit);
    free(r->shadow);
    free(r->depth);
    free(r->cpos);
    free(r->ccol);
    free(r->cuv);
    free(r->zbuf);
    free(r);
}

static int face_ok(const fmf_face *f)
{
    if (f->n_verts <= 0 || !f->neutral || f->n_tris <= 0 || !f->tris)
        return 0;
    for (int64_t i = 0; i < (int64_t)f->n_tris * 3; i++)
        if (f->tris[i] < 0 || f->tris[i] >= f->n_verts)
            return 0;
    return 1;
}

fm_status fmr_create(fmr_renderer **out, const fmf_face *face, int width, int height, char *err,
                     size_t err_size)
{
    if (out)
        *out = NULL;
    if (!out || !face || width < 1 || height < 1 || width > 4096 || height > 4096) {
        set_err(err, err_size, "renderer: bad arguments (size must be 1..4096)");
        return FM_E_ARG;
    }
    if (!face_ok(face)) {
        set_err(err, err_size, "renderer: the face model has no valid triangle mesh");
        return FM_E_UNSUPPORTED;
    }
    fmr_renderer *r = calloc(1, sizeof *r);
    if (!r) {
        set_err(err, err_size, "renderer: out of memory");
        return FM_E_NOMEM;
    }
    r->w = width;
    r->h = height;
    r->face = face;
    size_t nv = (size_t)face->n_verts, nt = (size_t)face->n_tris, np = (size_t)width * (size_t)height;
    r->fb = malloc(np * 4);
    r->bg = malloc(np * 3);
    r->vpos = malloc(nv * 3 * sizeof(float));
    r->vnrm = malloc(nv * 3 * sizeof(float));
    r->vlit = malloc(nv * 3 * sizeof(float));
    r->shadow = malloc(nv * sizeof(float));
    r->depth = malloc(SHADOW_GRID * SHADOW_GRID * sizeof(float));
    r->cpos = malloc(nt * 9 * sizeof(float));
    r->ccol = malloc(nt * 12);
    r->cuv = malloc(nt * 6 * sizeof(float));
    if (!r->fb || !r->bg || !r->vpos || !r->vnrm || !r->vlit || !r->shadow || !r->depth ||
        !r->cpos || !r->ccol || !r->cuv) {
        fmr_destroy(r);
        set_err(err, err_size, "renderer: out of memory");
        return FM_E_NOMEM;
    }
    r->ctx = OSMesaCreateContextExt(OSMESA_RGBA, 24, 0, 0, NULL);
    if (!r->ctx || !OSMesaMakeCurrent(r->ctx, r->fb, GL_UNSIGNED_BYTE, width, height)) {
        fmr_destroy(r);
        set_err(err, err_size, "renderer: cannot create an OSMesa context");
        return FM_E_IO;
    }
    fmr__make_background(r->bg, width, height, FMR_BG_PLAIN, 0);
    if (face->texture && face->tri_uv && face->tex_w > 0 && face->tex_h > 0 &&
        (face->tex_channels == 1 || face->tex_channels == 3)) {
        glGenTextures(1, &r->tex);
        glBindTexture(GL_TEXTURE_2D, r->tex);
        glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
        glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_LINEAR_MIPMAP_LINEAR);
        glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
        glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
        glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
        glTexParameteri(GL_TEXTURE_2D, GL_GENERATE_MIPMAP, GL_TRUE);
        GLenum fmt = face->tex_channels == 1 ? GL_LUMINANCE : GL_RGB;
        glTexImage2D(GL_TEXTURE_2D, 0, (GLint)fmt, face->tex_w, face->tex_h, 0, fmt,
                     GL_UNSIGNED_BYTE, face->texture);
        glTexEnvi(GL_TEXTURE_ENV, GL_TEXTURE_ENV_MODE, GL_MODULATE);
        r->has_tex = glGetError() == GL_NO_ERROR;
    }
    /* Texture coordinates never change: unroll them once. Row 0 of the
     * texture is its top and is uploaded first (t = 0); OBJ v is up. */
    for (size_t c = 0; c < nt * 3; c++) {
        r->cuv[2 * c] = face->tri_uv ? face->tri_uv[2 * c] : 0.0f;
        r->cuv[2 * c + 1] = face->tri_uv ? 1.0f - face->tri_uv[2 * c + 1] : 0.0f;
    }
    *out = r;
    return FM_OK;
}

fm_status fmr_set_background(fmr_renderer *r, fmr_background_kind kind, uint32_t seed)
{
    if (!r || (int)kind < 0 || kind > FMR_BG_CLUTTERED)
        return FM_E_ARG;
    fmr__make_background(r->bg, r->w, r->h, kind, seed);
    return FM_OK;
}

/* Blend the mesh, pose it into camera coordinates and compute area-weighted
 * vertex normals of the blended mesh (rotated with it). */
static void pose_mesh(fmr_renderer *r, const fmr_view *v)
{
    const fmf_face *f = r->face;
    size_t nv = (size_t)f->n_verts;
    fmf_face_eval(f, v->w_id, v->w_ex, r->vpos);
    memset(r->vnrm, 0, nv * 3 * sizeof(float));
    for (int32_t t = 0; t < f->n_tris; t++) {
        const int32_t *ix = f->tris + (size_t)t * 3;
        const float *a = r->vpos + (size_t)ix[0] * 3, *b = r->vpos + (size_t)ix[1] * 3,
                    *c = r->vpos + (size_t)ix[2] * 3;
        float e1[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
        float e2[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
        float n[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2],
                      e1[0] * e2[1] - e1[1] * e2[0]};
        for (int k = 0; k < 3; k++)
            for (int d = 0; d < 3; d++)
                r->vnrm[(size_t)ix[k] * 3 + (size_t)d] += n[d];
    }
    fm__rigid x;
    memcpy(x.rot, v->rot, sizeof x.rot);
    memcpy(x.trans, v->trans, sizeof x.trans);
    float m[9];
    fm__quat_to_mat(v->rot, m);
    for (size_t i = 0; i < nv; i++) {
        float *p = r->vpos + i * 3, *n = r->vnrm + i * 3;
        fm__rigid_apply(&x, p, p);
        float q[3] = {m[0] * n[0] + m[1] * n[1] + m[2] * n[2], m[3] * n[0] + m[4] * n[1] + m[5] * n[2],
                      m[6] * n[0] + m[7] * n[1] + m[8] * n[2]};
        float len = sqrtf(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]);
        if (len > 0)
            for (int d = 0; d < 3; d++)
                n[d] = q[d] / len;
        else
            n[0] = n[1] = 0, n[2] = 1;
    }
}

static float dot3(const float *a, const float *b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

/* Per-vertex visibility from light 0: an orthographic depth map along the
 * light, filled by rasterizing every triangle at its cell centres, then a
 * 3x3 percentage-closer test per vertex. */
static void compute_shadows(fmr_renderer *r, const float L[3])
{
    const fmf_face *f = r->face;
    size_t nv = (size_t)f->n_verts;
    float u[3], w[3];
    /* u: a unit vector perpendicular to L; w = L x u. */
    if (fabsf(L[0]) < 0.9f) {
        u[0] = 0, u[1] = -L[2], u[2] = L[1];
    } else {
        u[0] = L[2], u[1] = 0, u[2] = -L[0];
    }
    float un = sqrtf(dot3(u, u));
    for (int d = 0; d < 3; d++)
        u[d] /= un;
    w[0] = L[1] * u[2] - L[2] * u[1];
    w[1] = L[2] * u[0] - L[0] * u[2];
    w[2] = L[0] * u[1] - L[1] * u[0];
    float amin = 1e30f, amax = -1e30f, bmin = 1e30f, bmax = -1e30f;
    for (size_t i = 0; i < nv; i++) {
        const float *p = r->vpos + i * 3;
        float a = dot3(p, u), b = dot3(p, w);
        amin = a < amin ? a : amin;
        amax = a > amax ? a : amax;
        bmin = b < bmin ? b : bmin;
        bmax = b > bmax ? b : bmax;
    }
    float ext = amax - amin > bmax - bmin ? amax - amin : bmax - bmin;
    float cell = ext / (float)(SHADOW_GRID - 4) + 1e-6f;
    float a0 = amin - 2 * cell, b0 = bmin - 2 * cell;
    for (int i = 0; i < SHADOW_GRID * SHADOW_GRID; i++)
        r->depth[i] = -1e30f;
    for (int32_t t = 0; t < f->n_tris; t++) {
        float A[3], B[3], D[3];
        for (int k = 0; k < 3; k++) {
            const float *p = r->vpos + (size_t)f->tris[(size_t)t * 3 + (size_t)k] * 3;
            A[k] = (dot3(p, u) - a0) / cell - 0.5f;
            B[k] = (dot3(p, w) - b0) / cell - 0.5f;
            D[k] = dot3(p, L);
        }
        float den = (B[1] - B[2]) * (A[0] - A[2]) + (A[2] - A[1]) * (B[0] - B[2]);
        int x0 = (int)ceilf(fminf(A[0], fminf(A[1], A[2]))), x1 = (int)floorf(fmaxf(A[0], fmaxf(A[1], A[2])));
        int y0 = (int)ceilf(fminf(B[0], fminf(B[1], B[2]))), y1 = (int)floorf(fmaxf(B[0], fmaxf(B[1], B[2])));
        if (fabsf(den) < 1e-12f || x0 < 0 || y0 < 0 || x1 >= SHADOW_GRID || y1 >= SHADOW_GRID)
            continue;
        for (int y = y0; y <= y1; y++)
            for (int x = x0; x <= x1; x++) {
                float l0 = ((B[1] - B[2]) * ((float)x - A[2]) + (A[2] - A[1]) * ((float)y - B[2])) / den;
                float l1 = ((B[2] - B[0]) * ((float)x - A[2]) + (A[0] - A[2]) * ((float)y - B[2])) / den;
                float l2 = 1 - l0 - l1;
                if (l0 < -1e-4f || l1 < -1e-4f || l2 < -1e-4f)
                    continue;
                float d = l0 * D[0] + l1 * D[1] + l2 * D[2];
                float *z = &r->depth[y * SHADOW_GRID + x];
                if (d > *z)
                    *z = d;
            }
    }
    for (size_t i = 0; i < nv; i++) {
        const float *p = r->vpos + i * 3;
        /* Slope-scaled bias: a surface at a grazing angle to the light
         * changes depth quickly across one cell. */
        float nd = dot3(r->vnrm + i * 3, L);
        float tn = nd > 0.2f ? sqrtf(1 - nd * nd) / nd : 4.9f;
        float bias = 0.15f + cell * (1.5f + 2.0f * tn);
        int cx = (int)floorf((dot3(p, u) - a0) / cell), cy = (int)floorf((dot3(p, w) - b0) / cell);
        float d = dot3(p, L);
        int lit = 0, tot = 0;
        for (int dy = -1; dy <= 1; dy++)
            for (int dx = -1; dx <= 1; dx++) {
                int x = cx + dx, y = cy + dy;
                if (x < 0 || y < 0 || x >= SHADOW_GRID || y >= SHADOW_GRID)
                    continue;
                tot++;
                lit += r->depth[y * SHADOW_GRID + x] <= d + bias;
            }
        r->shadow[i] = tot ? (float)lit / (float)tot : 1.0f;
    }
}

static void light_vertices(fmr_renderer *r, const fmr_lighting *L)
{
    const fmf_face *f = r->face;
    size_t nv = (size_t)f->n_verts;
    int nl = L->n_lights < 0 ? 0 : (L->n_lights > FMR_MAX_LIGHTS ? FMR_MAX_LIGHTS : L->n_lights);
    if (L->shadows && nl > 0)
        compute_shadows(r, L->lights[0].dir);
    for (size_t i = 0; i < nv; i++) {
        const float *n = r->vnrm + i * 3, *p = r->vpos + i * 3;
        float c[3] = {L->ambient[0], L->ambient[1], L->ambient[2]};
        float spec = 0;
        for (int l = 0; l < nl; l++) {
            const fmr_light *li = &L->lights[l];
            float nd = dot3(n, li->dir);
            if (nd <= 0)
                continue;
            float vis = (l == 0 && L->shadows) ? r->shadow[i] : 1.0f;
            for (int d = 0; d < 3; d++)
                c[d] += vis * nd * li->rgb[d];
            if (l == 0 && L->specular > 0 && vis > 0) {
                float pl = sqrtf(dot3(p, p)) + 1e-6f;
                float hv[3] = {li->dir[0] - p[0] / pl, li->dir[1] - p[1] / pl, li->dir[2] - p[2] / pl};
                float hl = sqrtf(dot3(hv, hv)) + 1e-6f;
                float nh = dot3(n, hv) / hl;
                if (nh > 0) {
                    float s2 = nh * nh, s4 = s2 * s2, s8 = s4 * s4, s16 = s8 * s8;
                    spec = vis * L->specular * s16 * s16;
                }
            }
        }
        for (int d = 0; d < 3; d++)
            r->vlit[i * 3 + (size_t)d] = c[d] + spec;
    }
}

/* Fill the unrolled corner arrays; key = 1 paints everything black. */
static void unroll(fmr_renderer *r, int key)
{
    const fmf_face *f = r->face;
    size_t nc = (size_t)f->n_tris * 3;
    for (size_t c = 0; c < nc; c++) {
        size_t v = (size_t)f->tris[c];
        memcpy(r->cpos + c * 3, r->vpos + v * 3, 3 * sizeof(float));
        uint8_t *o = r->ccol + c * 4;
        o[3] = 255;
        if (key) {
            o[0] = o[1] = o[2] = 0;
            continue;
        }
        float alb[3] = {0.80f, 0.62f, 0.52f};
        if (f->vert_rgb)
            for (int d = 0; d < 3; d++)
                alb[d] = f->vert_rgb[v * 3 + (size_t)d] / 255.0f;
        else if (r->has_tex)
            alb[0] = alb[1] = alb[2] = 1.0f;
        for (int d = 0; d < 3; d++)
            o[d] = fmr__u8(255.0f * alb[d] * r->vlit[v * 3 + (size_t)d]);
    }
}

static int begin_frame(fmr_renderer *r, const fmr_view *v)
{
    if (!OSMesaMakeCurrent(r->ctx, r->fb, GL_UNSIGNED_BYTE, r->w, r->h))
        return 0;
    glViewport(0, 0, r->w, r->h);
    glMatrixMode(GL_PROJECTION);
    glLoadIdentity();
    double fr[4];
    fmr__frustum(v->focal, r->w, r->h, fr);
    glFrustum(fr[0], fr[1], fr[2], fr[3], NEAR_CM, FAR_CM);
    glMatrixMode(GL_MODELVIEW);
    glLoadIdentity();
    glDisable(GL_LIGHTING);
    glDisable(GL_DITHER);
    glDisable(GL_BLEND);
    glDisable(GL_CULL_FACE);
    glEnable(GL_DEPTH_TEST);
    glDepthFunc(GL_LESS);
    glShadeModel(GL_SMOOTH);
    glClearColor(0, 0, 0, 0);
    glClearDepth(1.0);
    glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
    return 1;
}

static void draw_mesh(fmr_renderer *r, int textured)
{
    glEnableClientState(GL_VERTEX_ARRAY);
    glEnableClientState(GL_COLOR_ARRAY);
    glVertexPointer(3, GL_FLOAT, 0, r->cpos);
    glColorPointer(4, GL_UNSIGNED_BYTE, 0, r->ccol);
    if (textured) {
        glEnable(GL_TEXTURE_2D);
        glBindTexture(GL_TEXTURE_2D, r->tex);
        glEnableClientState(GL_TEXTURE_COORD_ARRAY);
        glTexCoordPointer(2, GL_FLOAT, 0, r->cuv);
    }
    glDrawArrays(GL_TRIANGLES, 0, r->face->n_tris * 3);
    if (textured) {
        glDisableClientState(GL_TEXTURE_COORD_ARRAY);
        glDisable(GL_TEXTURE_2D);
    }
    glDisableClientState(GL_COLOR_ARRAY);
    glDisableClientState(GL_VERTEX_ARRAY);
}

static int valid_view(const fmr_view *v)
{
    return v && v->focal > 0 && isfinite(v->focal) && isfinite(v->trans[0]) &&
           isfinite(v->trans[1]) && isfinite(v->trans[2]) && isfinite(v->rot[0]);
}

fm_status fmr_render(fmr_renderer *r, const fmr_view *view, const fmr_lighting *light,
                     uint32_t noise_seed, uint8_t *rgb)
{
    if (!r || !valid_view(view) || !light || !rgb)
        return FM_E_ARG;
    pose_mesh(r, view);
    light_vertices(r, light);
    unroll(r, 0);
    if (!begin_frame(r, view))
        return FM_E_IO;
    draw_mesh(r, r->has_tex);
    glFinish();
    /* Composite over the background (alpha 0 where nothing was drawn),
     * flipping GL's bottom-up rows. */
    float bl = light->bg_level;
    for (int y = 0; y < r->h; y++) {
        const uint8_t *src = r->fb + (size_t)(r->h - 1 - y) * (size_t)r->w * 4;
        const uint8_t *bg = r->bg + (size_t)y * (size_t)r->w * 3;
        uint8_t *dst = rgb + (size_t)y * (size_t)r->w * 3;
        for (int x = 0; x < r->w; x++) {
            if (src[4 * x + 3])
                for (int c = 0; c < 3; c++)
                    dst[3 * x + c] = src[4 * x + c];
            else
                for (int c = 0; c < 3; c++)
                    dst[3 * x + c] = fmr__u8(bl * (float)bg[3 * x + c]);
        }
    }
    fmr_camera_effects(rgb, r->w, r->h, light, noise_seed);
    return FM_OK;
}

void fmr_key_colour(int k, uint8_t rgb[3])
{
    k &= 4095;
    rgb[0] = (uint8_t)(40 + 13 * (k & 15));
    rgb[1] = (uint8_t)(40 + 13 * ((k >> 4) & 15));
    rgb[2] = (uint8_t)(40 + 13 * ((k >> 8) & 15));
}

fm_status fmr_render_keys(fmr_renderer *r, const fmr_view *view, float size_px,
                          const uint8_t *paint, uint8_t *rgb)
{
    if (!r || !valid_view(view) || !rgb || !(size_px > 0))
        return FM_E_ARG;
    pose_mesh(r, view);
    unroll(r, 1);
    if (!begin_frame(r, view))
        return FM_E_IO;
    draw_mesh(r, 0);
    fm__rigid x;
    memcpy(x.rot, view->rot, sizeof x.rot);
    memcpy(x.trans, view->trans, sizeof x.trans);
    glBegin(GL_QUADS);
    for (int k = 0; k < r->face->n_landmarks; k++) {
        float p[3];
        if (paint && !paint[k])
            continue;
        fmf_face_landmark_point(r->face, k, view->w_id, view->w_ex, p);
        fm__rigid_apply(&x, p, p);
        if (!(p[2] < -NEAR_CM))
            continue;
        /* Pull the square towards the camera along its viewing ray (which
         * keeps its projection) so the surface it sits on does not hide it. */
        float len = sqrtf(dot3(p, p)), s = 1.0f - 0.4f / len;
        for (int d = 0; d < 3; d++)
            p[d] *= s;
        float hw = 0.5f * size_px * -p[2] / view->focal;
        uint8_t c[3];
        fmr_key_colour(k, c);
        glColor3ub(c[0], c[1], c[2]);
        glVertex3f(p[0] - hw, p[1] - hw, p[2]);
        glVertex3f(p[0] + hw, p[1] - hw, p[2]);
        glVertex3f(p[0] + hw, p[1] + hw, p[2]);
        glVertex3f(p[0] - hw, p[1] + hw, p[2]);
    }
    glEnd();
    glFinish();
    for (int y = 0; y < r->h; y++) {
        const uint8_t *src = r->fb + (size_t)(r->h - 1 - y) * (size_t)r->w * 4;
        uint8_t *dst = rgb + (size_t)y * (size_t)r->w * 3;
        for (int xx = 0; xx < r->w; xx++)
            for (int c = 0; c < 3; c++)
                dst[3 * xx + c] = src[4 * xx + c];
    }
    return FM_OK;
}

fm_status fmr_visibility(fmr_renderer *r, const fmr_view *view, uint8_t *vis)
{
    if (!r || !valid_view(view) || !vis)
        return FM_E_ARG;
    if (!r->zbuf) {
        r->zbuf = malloc((size_t)r->w * (size_t)r->h * sizeof *r->zbuf);
        if (!r->zbuf)
            return FM_E_NOMEM;
    }
    if (!OSMesaMakeCurrent(r->ctx, r->fb, GL_UNSIGNED_BYTE, r->w, r->h))
        return FM_E_IO;
    glPixelStorei(GL_PACK_ALIGNMENT, 1);
    glReadPixels(0, 0, r->w, r->h, GL_DEPTH_COMPONENT, GL_FLOAT, r->zbuf);
    fm__camera cam;
    fm__camera_init(&cam, view->focal, r->w, r->h);
    fm__rigid x;
    memcpy(x.rot, view->rot, sizeof x.rot);
    memcpy(x.trans, view->trans, sizeof x.trans);
    const double n = NEAR_CM, f = FAR_CM;
    for (int k = 0; k < r->face->n_landmarks; k++) {
        float p[3], uv[2];
        vis[k] = 0;
        fmf_face_landmark_point(r->face, k, view->w_id, view->w_ex, p);
        fm__rigid_apply(&x, p, p);
        if (!fm__project(&cam, p, uv))
            continue;
        int u = (int)lroundf(uv[0]), v = (int)lroundf(uv[1]);
        if (u < 0 || v < 0 || u >= r->w || v >= r->h)
            continue;
        /* The farthest surface around the pixel, as a distance along -Z. */
        double far_d = 0;
        for (int dv = -1; dv <= 1; dv++)
            for (int du = -1; du <= 1; du++) {
                int uu = u + du, vv = v + dv;
                if (uu < 0 || vv < 0 || uu >= r->w || vv >= r->h)
                    continue;
                double d = r->zbuf[(size_t)(r->h - 1 - vv) * (size_t)r->w + (size_t)uu];
                double zn = 2 * d - 1, dist = d >= 1 ? f : 2 * f * n / ((f + n) - zn * (f - n));
                if (dist > far_d)
                    far_d = dist;
            }
        vis[k] = -p[2] <= far_d + 0.3;
    }
    return FM_OK;
}
