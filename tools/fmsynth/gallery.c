/*
 * gallery.c - `fmsynth gallery`: small contact sheets of a model, to check an
 * install or a model at a glance (and the thumbnails of docs/fmsynth.md):
 *   fmsynth_lighting_setup.png   office, outdoor, dim
 *   fmsynth_lighting_unseen.png  side, backlight, warm_dim, sun_harsh
 *   fmsynth_setup.png            six setup-like shots with the true landmarks
 *   fmsynth_backgrounds.png      plain, textured, cluttered, the key pass
 * Each tile is a 640x480 render reduced 4x (box filter, which also lowers
 * the sensor noise), quantized a little so the PNGs stay small.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "io/image.h"
#include "render/render.h"
#include "synth.h"

#define G_W 640
#define G_H 480
#define G_K 4 /* reduction */
#define T_W (G_W / G_K)
#define T_H (G_H / G_K)

typedef struct sheet {
    fmio_image im;
    uint8_t mask; /* quantization: keep these bits */
} sheet;

static void put_tile(sheet *s, const uint8_t *src, int col, int row)
{
    for (int y = 0; y < T_H; y++)
        for (int x = 0; x < T_W; x++)
            for (int c = 0; c < 3; c++) {
                int sum = 0;
                for (int j = 0; j < G_K; j++)
                    for (int i = 0; i < G_K; i++)
                        sum += src[((size_t)(y * G_K + j) * G_W + (size_t)(x * G_K + i)) * 3 + (size_t)c];
                uint8_t v = (uint8_t)((sum + G_K * G_K / 2) / (G_K * G_K));
                size_t o = ((size_t)(row * T_H + y) * (size_t)s->im.width + (size_t)(col * T_W + x)) * 3;
                s->im.data[o + (size_t)c] = v & s->mask;
            }
}

/* Green dots at the landmarks (full-size pixel coordinates). */
static void put_dots(sheet *s, const float *uv, int n, int col, int row)
{
    for (int k = 0; k < n; k++) {
        if (!isfinite(uv[2 * k]) || !isfinite(uv[2 * k + 1]))
            continue;
        int x = (int)lroundf((uv[2 * k] + 0.5f) / G_K - 0.5f), y = (int)lroundf((uv[2 * k + 1] + 0.5f) / G_K - 0.5f);
        if (x < 0 || y < 0 || x >= T_W || y >= T_H)
            continue;
        uint8_t *p = s->im.data + ((size_t)(row * T_H + y) * (size_t)s->im.width + (size_t)(col * T_W + x)) * 3;
        p[0] = 40, p[1] = 255, p[2] = 40;
    }
}

static int save_sheet(sheet *s, const char *dir, const char *name)
{
    char path[4096], err[512];
    snprintf(path, sizeof path, "%s/%s", dir, name);
    fm_status st = fmio_image_save_png(path, &s->im, err, sizeof err);
    fmio_image_free(&s->im);
    if (st != FM_OK) {
        fprintf(stderr, "fmsynth: %s\n", err);
        return 0;
    }
    fprintf(stderr, "fmsynth gallery: wrote %s\n", path);
    return 1;
}

static int new_sheet(sheet *s, int cols, int rows, int quant_bits)
{
    char err[512];
    memset(s, 0, sizeof *s);
    s->mask = (uint8_t)(0xFF << quant_bits);
    if (fmio_image_alloc(&s->im, cols * T_W, rows * T_H, 3, err, sizeof err) != FM_OK) {
        fprintf(stderr, "fmsynth: %s\n", err);
        return 0;
    }
    memset(s->im.data, 0, (size_t)s->im.width * (size_t)s->im.height * 3);
    return 1;
}

static void set_expr(const fmf_face *face, float *w_ex, const char *const *names, const float *w, int n)
{
    memset(w_ex, 0, (size_t)face->n_expr * sizeof *w_ex);
    for (int t = 0; t < n; t++) {
        int idx[2], m = fmio_protocol_find_expr(face, names[t], idx);
        for (int i = 0; i < m; i++)
            w_ex[idx[i]] = w[t];
    }
}

int syn_gallery(const fmf_face *face, const char *dir, float focal_per_width, uint64_t seed)
{
    char err[512];
    fmr_renderer *r = NULL;
    uint8_t *img = malloc((size_t)G_W * G_H * 3);
    float *w_ex = calloc((size_t)face->n_expr + 1, sizeof *w_ex);
    float *uv = malloc(sizeof(float) * 2 * ((size_t)face->n_landmarks + 1));
    sheet sh;
    int ok = 0;
    memset(&sh, 0, sizeof sh);
    if (!img || !w_ex || !uv) {
        fprintf(stderr, "fmsynth: out of memory\n");
        goto done;
    }
    if (fmr_create(&r, face, G_W, G_H, err, sizeof err) != FM_OK) {
        fprintf(stderr, "fmsynth: %s\n", err);
        goto done;
    }
    float focal = focal_per_width * G_W;
    fmr_view v = {focal, NULL, w_ex, {1, 0, 0, 0}, {0, 0.5f, -44}};

    /* the lighting presets: the setup's three, then the unseen four */
    for (int part = 0; part < 2; part++) {
        int i0 = part ? 3 : 0, n = part ? 4 : 3;
        if (!new_sheet(&sh, n, 1, 2))
            goto done;
        memset(w_ex, 0, (size_t)face->n_expr * sizeof *w_ex);
        syn_ypr_to_quat(15, 3, 0, v.rot);
        v.trans[2] = -44;
        fmr_set_background(r, FMR_BG_PLAIN, (uint32_t)seed + 1);
        for (int i = 0; i < n; i++) {
            fmr_lighting L;
            fmr_lighting_preset(fmr_lighting_names[i0 + i], &L);
            fmr_render(r, &v, &L, (uint32_t)seed, img);
            put_tile(&sh, img, i, 0);
        }
        if (!save_sheet(&sh, dir, part ? "fmsynth_lighting_unseen.png" : "fmsynth_lighting_setup.png"))
            goto done;
    }

    /* setup-like shots with their true landmarks */
    {
        static const char *const names[6][4] = {
            {NULL}, {"mouthSmile_L", "mouthSmile_R"}, {"jawOpen"},
            {"eyeWide_L", "eyeWide_R", "browInnerUp", "jawOpen"}, {"browDown_L", "browDown_R"},
            {"mouthPucker"}};
        static const float weights[6][4] = {{0}, {1, 1}, {1}, {1, 1, 1, 0.6f}, {1, 1}, {1}};
        static const int counts[6] = {0, 2, 1, 4, 2, 1};
        static const float ang[6][3] = {{-30, 0, 0}, {0, 0, 0}, {20, -5, 3},
                                        {-20, 5, -3}, {0, 0, 0}, {20, -5, 3}};
        if (!new_sheet(&sh, 3, 2, 3))
            goto done;
        fmr_lighting L;
        fmr_lighting_preset("office", &L);
        fmr_set_background(r, FMR_BG_PLAIN, (uint32_t)seed);
        v.trans[2] = -46;
        for (int i = 0; i < 6; i++) {
            set_expr(face, w_ex, names[i], weights[i], counts[i]);
            syn_ypr_to_quat(ang[i][0], ang[i][1], ang[i][2], v.rot);
            fmr_render(r, &v, &L, (uint32_t)seed, img);
            put_tile(&sh, img, i % 3, i / 3);
            fmr_project_landmarks(face, &v, G_W, G_H, uv);
            put_dots(&sh, uv, face->n_landmarks, i % 3, i / 3);
        }
        if (!save_sheet(&sh, dir, "fmsynth_setup.png"))
            goto done;
    }

    /* the backgrounds, then the key-colour pass (the centre, zoomed 2x) */
    {
        if (!new_sheet(&sh, 4, 1, 2))
            goto done;
        fmr_lighting L;
        fmr_lighting_preset("office", &L);
        static const char *const jaw[1] = {"jawOpen"};
        static const float jw[1] = {0.4f};
        set_expr(face, w_ex, jaw, jw, 1);
        syn_ypr_to_quat(-12, 4, 5, v.rot);
        v.trans[2] = -44;
        for (int b = 0; b < 3; b++) {
            fmr_set_background(r, (fmr_background_kind)b, (uint32_t)seed + 2);
            fmr_render(r, &v, &L, (uint32_t)seed, img);
            put_tile(&sh, img, b, 0);
        }
        fmr_render_keys(r, &v, 4.5f, NULL, img);
        uint8_t *zoom = malloc((size_t)G_W * G_H * 3);
        if (!zoom) {
            fprintf(stderr, "fmsynth: out of memory\n");
            fmio_image_free(&sh.im);
            goto done;
        }
        for (int y = 0; y < G_H; y++)
            for (int x = 0; x < G_W; x++)
                memcpy(zoom + ((size_t)y * G_W + (size_t)x) * 3,
                       img + ((size_t)(y / 2 + G_H / 4) * G_W + (size_t)(x / 2 + G_W / 4)) * 3, 3);
        put_tile(&sh, zoom, 3, 0);
        free(zoom);
        if (!save_sheet(&sh, dir, "fmsynth_backgrounds.png"))
            goto done;
    }
    ok = 1;
done:
    fmio_image_free(&sh.im);
    fmr_destroy(r);
    free(uv);
    free(w_ex);
    free(img);
    return ok;
}
