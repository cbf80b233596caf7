/* view.c - overlay, avatar, side-by-side and snapshots (see view.h). */
#include "view.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>
#include <unistd.h>

#include "arkit.h"
#include "io/outfile.h"
#include "io/video.h"
#include "render/render.h"
#include "runtime/geometry.h"

struct fmtk_view {
    fmtk_view_opts opt;
    const fmtk_tracker *trk;
    int same_file; /* overlay and avatar to one side-by-side video */

    fmf_face face;   /* overlay mesh (n_verts 0: none) */
    fmf_face avatar; /* avatar head (n_verts 0: none) */
    const fmf_face *avatar_face;
    float *face_w, *avatar_w, *verts;
    float avatar_centre[3], avatar_height;
    char credit[128];

    int width, height; /* of the input; 0 before the first frame */
    fmr_renderer *renderer;
    fmr_lighting light;
    fmio_y4m_writer *overlay_out, *avatar_out;
    fmio_image overlay, avatar_img, both;
    long n_frames;
    int size_warned;
};

/* ---- a tiny 5x7 font (only the glyphs the credit lines need) ------------- */
static const struct {
    char c;
    unsigned char rows[7];
} fmtk_font[] = {
    {'a', {0, 0, 14, 1, 15, 17, 15}},    {'b', {16, 16, 22, 25, 17, 25, 22}},
    {'c', {0, 0, 14, 16, 16, 17, 14}},   {'d', {1, 1, 13, 19, 17, 19, 13}},
    {'e', {0, 0, 14, 17, 31, 16, 14}},   {'l', {12, 4, 4, 4, 4, 4, 14}},
    {'m', {0, 0, 26, 21, 21, 21, 21}},   {'o', {0, 0, 14, 17, 17, 17, 14}},
    {'p', {0, 0, 30, 17, 30, 16, 16}},   {'y', {0, 0, 17, 17, 15, 1, 14}},
    {'s', {0, 0, 15, 16, 14, 1, 30}},    {'t', {8, 8, 28, 8, 8, 9, 6}},
    {'C', {14, 17, 16, 16, 16, 17, 14}}, {'F', {31, 16, 16, 30, 16, 16, 16}},
    {' ', {0, 0, 0, 0, 0, 0, 0}},
};

static void fmtk_put(unsigned char *rgb, int w, int h, int x, int y, const unsigned char col[3],
                     int alpha256)
{
    if (x < 0 || y < 0 || x >= w || y >= h)
        return;
    unsigned char *p = rgb + ((size_t)y * (size_t)w + (size_t)x) * 3;
    for (int c = 0; c < 3; c++)
        p[c] = (unsigned char)((p[c] * (256 - alpha256) + col[c] * alpha256) >> 8);
}

void fmtk_draw_text(unsigned char *rgb, int w, int h, int x, int y, int s, const char *text,
                    const unsigned char col[3])
{
    for (; *text; text++, x += 6 * s) {
        const unsigned char *rows = NULL;
        static const unsigned char box[7] = {31, 17, 17, 17, 17, 17, 31};
        for (size_t i = 0; i < sizeof fmtk_font / sizeof fmtk_font[0]; i++)
            if (fmtk_font[i].c == *text)
                rows = fmtk_font[i].rows;
        if (!rows)
            rows = box; /* a glyph this font lacks */
        for (int r = 0; r < 7; r++)
            for (int b = 0; b < 5; b++)
                if (rows[r] & (16 >> b))
                    for (int dy = 0; dy < s; dy++)
                        for (int dx = 0; dx < s; dx++)
                            fmtk_put(rgb, w, h, x + b * s + dx, y + r * s + dy, col, 256);
    }
}

static void fmtk_line(unsigned char *rgb, int w, int h, float x0, float y0, float x1, float y1,
                      const unsigned char col[3], int alpha256)
{
    if (!isfinite(x0) || !isfinite(y0) || !isfinite(x1) || !isfinite(y1))
        return;
    float dx = x1 - x0, dy = y1 - y0;
    float len = fmaxf(fabsf(dx), fabsf(dy));
    if (len > 4.0f * (float)(w + h))
        return; /* a wild projection: skip rather than walk far off-screen */
    int n = (int)len + 1;
    for (int i = 0; i <= n; i++) {
        float t = (float)i / (float)n;
        fmtk_put(rgb, w, h, (int)lrintf(x0 + t * dx), (int)lrintf(y0 + t * dy), col, alpha256);
    }
}

/* ---- expression matching ---------------------------------------------------- */

int fmtk_match_expr(const char *const *from, int n_from, const float *from_w,
                    const char (*to)[FMF_NAME_MAX], int n_to, float *out)
{
    int driven = 0;
    for (int j = 0; j < n_to; j++) {
        float s = 0;
        int c = 0;
        for (int i = 0; i < n_from; i++)
            if (strcasecmp(from[i], to[j]) == 0) {
                s += from_w[i];
                c++;
            }
        if (!c) {
            int tt[2], nt = fmk_lookup(to[j], tt);
            for (int i = 0; i < n_from && nt; i++) {
                int ft[2], nf = fmk_lookup(from[i], ft);
                int hit = 0;
                for (int a = 0; a < nf; a++)
                    for (int b = 0; b < nt; b++)
                        hit |= ft[a] == tt[b];
                if (hit) {
                    s += from_w[i];
                    c++;
                }
            }
        }
        out[j] = c ? s / (float)c : 0.0f;
        driven += c > 0;
    }
    return driven;
}

static int fmtk_contains_ci(const char *s, const char *sub)
{
    size_t n = strlen(sub);
    for (; *s; s++)
        if (strncasecmp(s, sub, n) == 0)
            return 1;
    return 0;
}

/* ---- setup ------------------------------------------------------------------- */

static fm_status fmtk_load_face(fmf_face *f, const char *path, const char *what, char *err,
                                size_t err_size)
{
    char e[512];
    fm_status st = fmf_face_read(f, path, e, sizeof e);
    if (st) {
        snprintf(err, err_size, "%s: %s", what, e);
        return st;
    }
    if (f->n_tris <= 0) {
        snprintf(err, err_size, "%s %s: the face model has no mesh to draw", what, path);
        fmf_face_free(f);
        return FM_E_UNSUPPORTED;
    }
    return FM_OK;
}

/* The videos are opened at the first frame (their size is the input's) and
 * the snapshots written from it on: whether they can be written is found
 * here, before any output is opened (docs/bad-inputs.md). */
static fm_status fmtk_view_check_paths(const fmtk_view_opts *opt, char *err, size_t err_size)
{
    char e[512];
    const char *what[2] = {"--overlay", "--avatar"};
    const char *path[2] = {opt->overlay_path, opt->avatar_path};
    for (int i = 0; i < 2; i++)
        if (path[i] && fmio_out_check(path[i], FMIO_OUT_STDOUT, e, sizeof e) != FM_OK) {
            snprintf(err, err_size, "%s %s", what[i], e);
            return FM_E_IO;
        }
    const char *dir = opt->snapshot_dir;
    struct stat sb;
    if (!dir)
        return FM_OK;
    if (mkdir(dir, 0777) != 0 && errno != EEXIST) {
        snprintf(err, err_size, "--snapshot %s: cannot create the folder: %s", dir,
                 strerror(errno));
        return FM_E_IO;
    }
    if (stat(dir, &sb) != 0 || !S_ISDIR(sb.st_mode)) {
        snprintf(err, err_size, "--snapshot %s: not a folder", dir);
        return FM_E_IO;
    }
    if (access(dir, W_OK | X_OK) != 0) {
        snprintf(err, err_size, "--snapshot %s: cannot write in the folder: %s", dir,
                 strerror(errno));
        return FM_E_IO;
    }
    return FM_OK;
}

fm_status fmtk_view_open(fmtk_view **out, const fmtk_view_opts *opt, const fmtk_tracker *trk,
                         char *err, size_t err_size)
{
    *out = NULL;
    fmtk_view *v = calloc(1, sizeof *v);
    if (!v) {
        snprintf(err, err_size, "out of memory");
        return FM_E_NOMEM;
    }
    v->opt = *opt;
    v->trk = trk;
    fmf_face_init(&v->face);
    fmf_face_init(&v->avatar);
    v->same_file = opt->overlay_path && opt->avatar_path &&
                   strcmp(opt->overlay_path, opt->avatar_path) == 0;
    fm_status st = FM_OK;
    if (opt->face_path)
        st = fmtk_load_face(&v->face, opt->face_path, "--face", err, err_size);
    if (!st && opt->avatar_path) {
        if (opt->avatar_model && !(opt->face_path && !strcmp(opt->avatar_model, opt->face_path))) {
            st = fmtk_load_face(&v->avatar, opt->avatar_model, "--avatar-model", err, err_size);
            v->avatar_face = &v->avatar;
        } else {
            v->avatar_face = &v->face;
        }
    }
    if (!st)
        st = fmtk_view_check_paths(opt, err, err_size);
    int nv = v->face.n_verts > v->avatar.n_verts ? v->face.n_verts : v->avatar.n_verts;
    if (!st && (!(v->verts = malloc(sizeof(float) * 3 * (size_t)(nv + 1))) ||
                !(v->face_w = calloc((size_t)v->face.n_expr + 1, sizeof(float))) ||
                !(v->avatar_w = calloc(
                      (size_t)(v->avatar_face ? v->avatar_face->n_expr : 0) + 1, sizeof(float))))) {
        snprintf(err, err_size, "out of memory");
        st = FM_E_NOMEM;
    }
    if (!st && v->avatar_face) {
        const fmf_face *a = v->avatar_face;
        float lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
        for (int i = 0; i < a->n_verts; i++)
            for (int c = 0; c < 3; c++) {
                lo[c] = fminf(lo[c], a->neutral[3 * i + c]);
                hi[c] = fmaxf(hi[c], a->neutral[3 * i + c]);
            }
        for (int c = 0; c < 3; c++)
            v->avatar_centre[c] = 0.5f * (lo[c] + hi[c]);
        v->avatar_height = fmaxf(hi[1] - lo[1], 1.0f);
        const char *m = opt->avatar_model ? opt->avatar_model : opt->face_path;
        if (opt->credit)
            snprintf(v->credit, sizeof v->credit, "%s", opt->credit);
        else if (fmtk_contains_ci(m, "facecap") || fmtk_contains_ci(m, "face_cap") ||
                 fmtk_contains_ci(m, "face-cap"))
            snprintf(v->credit, sizeof v->credit, "model by Face Cap");
        if (v->credit[0])
            fprintf(stderr, "fmtrack: avatar %s: %s\n", m, v->credit);
        if (fmtk_match_expr(fmtk_expr_names(trk), trk->info.n_expr, trk->last_motion.expr,
                            (const char(*)[FMF_NAME_MAX])a->expr_names, a->n_expr,
                            v->avatar_w) == 0 && a->n_expr > 0)
            fprintf(stderr, "fmtrack: warning: --avatar-model %s: none of its %d expressions "
                            "matches the tracking model's names; only the head moves\n",
                    m, a->n_expr);
    }
    fmr_lighting_preset("office", &v->light);
    v->light.noise_sigma = 0;
    if (st) {
        fmtk_view_discard(v);
        return st;
    }
    *out = v;
    return FM_OK;
}

static fm_status fmtk_view_start(fmtk_view *v, int w, int h, char *err, size_t err_size)
{
    v->width = w;
    v->height = h;
    char e[512];
    fm_status st = FM_OK;
    int fn = (int)lrint(v->opt.fps * 1000.0), fd = 1000;
    if (fn <= 0)
        fn = 30000;
    if (fn % 1000 == 0) {
        fn /= 1000;
        fd = 1;
    }
    if (v->opt.overlay_path || v->opt.snapshot_dir)
        st = fmio_image_alloc(&v->overlay, w, h, 3, e, sizeof e);
    if (!st && v->avatar_face) {
        st = fmio_image_alloc(&v->avatar_img, w, h, 3, e, sizeof e);
        if (!st)
            st = fmr_create(&v->renderer, v->avatar_face, w, h, e, sizeof e);
    }
    if (!st && (v->same_file || (v->opt.snapshot_dir && v->overlay.data && v->avatar_img.data)))
        st = fmio_image_alloc(&v->both, 2 * w, h, 3, e, sizeof e);
    if (!st && v->same_file)
        st = fmio_y4m_writer_open(v->opt.overlay_path, 2 * w, h, fn, fd, 1, &v->overlay_out, e,
                                  sizeof e);
    else {
        if (!st && v->opt.overlay_path)
            st = fmio_y4m_writer_open(v->opt.overlay_path, w, h, fn, fd, 1, &v->overlay_out, e,
                                      sizeof e);
        if (!st && v->opt.avatar_path)
            st = fmio_y4m_writer_open(v->opt.avatar_path, w, h, fn, fd, 1, &v->avatar_out, e,
                                      sizeof e);
    }
    if (st)
        snprintf(err, err_size, "rendering: %s", e);
    return st;
}

/* iBUG-68 contours: (first, last, closed). */
static const int fmtk_ibug_parts[][3] = {{0, 16, 0},  {17, 21, 0}, {22, 26, 0}, {27, 30, 0},
                                         {31, 35, 0}, {36, 41, 1}, {42, 47, 1}, {48, 59, 1},
                                         {60, 67, 1}};

static void fmtk_draw_overlay(fmtk_view *v, const fmio_image *gray, const fmio_image *colour,
                              const fm_result *res)
{
    int w = v->width, h = v->height;
    unsigned char *rgb = v->overlay.data;
    if (colour)
        memcpy(rgb, colour->data, (size_t)w * (size_t)h * 3);
    else
        for (size_t i = 0; i < (size_t)w * (size_t)h; i++)
            rgb[3 * i] = rgb[3 * i + 1] = rgb[3 * i + 2] = gray->data[i];
    int tracked = res->state == FM_STATE_TRACKED;
    const fmtk_tracker *t = v->trk;
    fm__camera cam;
    fm__camera_init(&cam, t->info.focal * (float)w / (float)t->info.image_width, w, h);
    if (v->face.n_verts > 0) {
        fmtk_match_expr(fmtk_expr_names(t), t->info.n_expr, res->motion.expr,
                        (const char(*)[FMF_NAME_MAX])v->face.expr_names, v->face.n_expr,
                        v->face_w);
        fmf_face_eval(&v->face, NULL, v->face_w, v->verts);
        fm__rigid x;
        memcpy(x.rot, res->motion.rot, sizeof x.rot);
        memcpy(x.trans, res->motion.trans, sizeof x.trans);
        for (int i = 0; i < v->face.n_verts; i++) {
            float p[3], uv[2] = {NAN, NAN};
            fm__rigid_apply(&x, v->verts + 3 * i, p);
            fm__project(&cam, p, uv);
            v->verts[3 * i] = uv[0];
            v->verts[3 * i + 1] = uv[1];
        }
        static const unsigned char mesh_col[3] = {80, 200, 255};
        /* A dense mesh at video size would paint the face over: when the
         * front-facing triangles average under ~40 px^2, draw every s-th. */
        double area_sum = 0;
        long n_front = 0;
        for (int pass = 0, step = 1; pass < 2; pass++) {
            if (pass == 1 && n_front > 0)
                step = (int)ceil(40.0 / fmax(area_sum / (double)n_front, 1e-3));
            for (int k = 0; k < v->face.n_tris; k++) {
                const int32_t *tri = v->face.tris + 3 * k;
                const float *a = v->verts + 3 * tri[0], *b = v->verts + 3 * tri[1],
                            *c = v->verts + 3 * tri[2];
                float area = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
                if (!(area < 0)) /* back-facing (or degenerate / behind the camera) */
                    continue;
                if (pass == 0) {
                    area_sum += -0.5 * (double)area;
                    n_front++;
                    continue;
                }
                if (k % step)
                    continue;
                fmtk_line(rgb, w, h, a[0], a[1], b[0], b[1], mesh_col, 110);
                fmtk_line(rgb, w, h, b[0], b[1], c[0], c[1], mesh_col, 110);
                fmtk_line(rgb, w, h, c[0], c[1], a[0], a[1], mesh_col, 110);
            }
        }
    }
    static const unsigned char good[3] = {40, 255, 40}, bad[3] = {255, 50, 50};
    const unsigned char *col = tracked ? good : bad;
    const float *xy = res->landmarks;
    int n = res->n_landmarks;
    /* The iBUG contours only for a model that says its points are iBUG's: a
     * 68-point model of another layout (Talking Face's) gets points only. */
    if (n == 68 && fm_model_landmark_layout(t->model) == FM_LAYOUT_IBUG68)
        for (size_t p = 0; p < sizeof fmtk_ibug_parts / sizeof fmtk_ibug_parts[0]; p++) {
            int a = fmtk_ibug_parts[p][0], b = fmtk_ibug_parts[p][1];
            for (int k = a; k < b; k++)
                fmtk_line(rgb, w, h, xy[2 * k], xy[2 * k + 1], xy[2 * k + 2], xy[2 * k + 3], col,
                          160);
            if (fmtk_ibug_parts[p][2])
                fmtk_line(rgb, w, h, xy[2 * b], xy[2 * b + 1], xy[2 * a], xy[2 * a + 1], col, 160);
        }
    for (int k = 0; k < n; k++) {
        if (!isfinite(xy[2 * k]) || !isfinite(xy[2 * k + 1]))
            continue;
        int cx = (int)lrintf(xy[2 * k]), cy = (int)lrintf(xy[2 * k + 1]);
        for (int dy = -1; dy <= 1; dy++)
            for (int dx = -1; dx <= 1; dx++)
                fmtk_put(rgb, w, h, cx + dx, cy + dy, col, 256);
    }
    char label[64];
    snprintf(label, sizeof label, "%s", tracked ? "" : "lost");
    fmtk_draw_text(rgb, w, h, 4, 4, 2, label, bad);
}

static fm_status fmtk_draw_avatar(fmtk_view *v, const fm_result *res)
{
    const fmtk_tracker *t = v->trk;
    const fmf_face *a = v->avatar_face;
    int w = v->width, h = v->height;
    fmtk_match_expr(fmtk_expr_names(t), t->info.n_expr, res->motion.expr,
                    (const char(*)[FMF_NAME_MAX])a->expr_names, a->n_expr, v->avatar_w);
    fmr_view view;
    memset(&view, 0, sizeof view);
    view.focal = t->info.focal * (float)w / (float)t->info.image_width;
    view.w_ex = v->avatar_w;
    memcpy(view.rot, res->motion.rot, sizeof view.rot);
    /* Centred, the head filling ~70% of the height: T = (0,0,-D) - R c. */
    float d = view.focal * v->avatar_height / (0.7f * (float)h), rc[3];
    fm__quat_rotate(view.rot, v->avatar_centre, rc);
    view.trans[0] = -rc[0];
    view.trans[1] = -rc[1];
    view.trans[2] = -d - rc[2];
    fm_status st = fmr_render(v->renderer, &view, &v->light, 0, v->avatar_img.data);
    if (st)
        return st;
    if (v->credit[0]) {
        static const unsigned char white[3] = {255, 255, 255};
        int s = h >= 360 ? 2 : 1;
        fmtk_draw_text(v->avatar_img.data, w, h, 6, h - 6 - 7 * s, s, v->credit, white);
    }
    return FM_OK;
}

fm_status fmtk_view_frame(fmtk_view *v, const fmio_image *gray, const fmio_image *colour, long frame,
                          const fm_result *res, char *err, size_t err_size)
{
    char e[512];
    fm_status st;
    if (!v->width && (st = fmtk_view_start(v, gray->width, gray->height, err, err_size)))
        return st;
    if (gray->width != v->width || gray->height != v->height || gray->channels != 1) {
        if (!v->size_warned++)
            fprintf(stderr, "fmtrack: warning: frame %ld is %dx%d, the rendered video %dx%d: "
                            "not rendered\n",
                    frame, gray->width, gray->height, v->width, v->height);
        return FM_OK;
    }
    v->n_frames++;
    if (colour && (!colour->data || colour->channels != 3 || colour->width != gray->width ||
                   colour->height != gray->height))
        colour = NULL; /* no colour copy of this frame: the gray one */
    if (v->overlay.data)
        fmtk_draw_overlay(v, gray, colour, res);
    if (v->renderer && (st = fmtk_draw_avatar(v, res))) {
        snprintf(err, err_size, "avatar rendering failed: %s", fm_strerror(st));
        return st;
    }
    if (v->both.data) {
        size_t row = (size_t)v->width * 3;
        for (int y = 0; y < v->height; y++) {
            memcpy(v->both.data + (size_t)y * 2 * row, v->overlay.data + (size_t)y * row, row);
            memcpy(v->both.data + (size_t)y * 2 * row + row, v->avatar_img.data + (size_t)y * row,
                   row);
        }
    }
    st = FM_OK;
    if (v->same_file)
        st = fmio_y4m_writer_frame(v->overlay_out, &v->both, e, sizeof e);
    else {
        if (v->overlay_out)
            st = fmio_y4m_writer_frame(v->overlay_out, &v->overlay, e, sizeof e);
        if (!st && v->avatar_out)
            st = fmio_y4m_writer_frame(v->avatar_out, &v->avatar_img, e, sizeof e);
    }
    if (!st && v->opt.snapshot_dir && frame % v->opt.snapshot_every == 0) {
        char path[1200];
        snprintf(path, sizeof path, "%s/frame_%06ld.png", v->opt.snapshot_dir, frame);
        const fmio_image *im = v->both.data ? &v->both : v->overlay.data ? &v->overlay
                                                                         : &v->avatar_img;
        st = fmio_image_save_png(path, im, e, sizeof e);
    }
    if (st)
        snprintf(err, err_size, "%s", e);
    return st;
}

/* Closes the videos, renamed into place when keep (else their temporaries
 * are removed), and frees v; the first error. */
static fm_status fmtk_view_end(fmtk_view *v, int keep, char *err, size_t err_size)
{
    if (!v)
        return FM_OK;
    char e[512];
    fm_status first = FM_OK;
    fmio_y4m_writer *w[2] = {v->overlay_out, v->avatar_out};
    for (int i = 0; i < 2; i++) {
        fm_status st = FM_OK;
        if (keep)
            st = fmio_y4m_writer_close(w[i], e, sizeof e);
        else
            fmio_y4m_writer_discard(w[i]);
        if (st && !first) {
            first = st;
            if (err_size)
                snprintf(err, err_size, "%s", e);
        }
    }
    fmr_destroy(v->renderer);
    fmio_image_free(&v->overlay);
    fmio_image_free(&v->avatar_img);
    fmio_image_free(&v->both);
    fmf_face_free(&v->face);
    fmf_face_free(&v->avatar);
    free(v->face_w);
    free(v->avatar_w);
    free(v->verts);
    free(v);
    return first;
}

fm_status fmtk_view_close(fmtk_view *v, char *err, size_t err_size)
{
    return fmtk_view_end(v, 1, err, err_size);
}

void fmtk_view_discard(fmtk_view *v) { fmtk_view_end(v, 0, NULL, 0); }
