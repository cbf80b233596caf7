/* bench_synth: the cost of fmsynth's parts on the procedural head at
 * 640x480: a lit, textured, shadowed render with the software camera, the
 * key-colour pass, gray conversion and PNG compression of a noisy frame.
 * Prints the figures and the machine; asserts nothing. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "face/face.h"
#include "face/procedural.h"
#include "io/image.h"
#include "io/machine.h"
#include "render/render.h"

static double now_s(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

static double cpu_s(void) { return (double)clock() / CLOCKS_PER_SEC; }

int main(void)
{
    char err[512];
    fmf_face face;
    fmf_face_init(&face);
    if (fmf_face_synth(&face, 1, err, sizeof err) != FM_OK) {
        fprintf(stderr, "bench_synth: %s\n", err);
        return 1;
    }
    const int w = 640, h = 480, n_frames = 120, n_png = 8;
    fmr_renderer *r;
    if (fmr_create(&r, &face, w, h, err, sizeof err) != FM_OK) {
        fprintf(stderr, "bench_synth: %s\n", err);
        return 1;
    }
    fmio_print_machine(stdout);
    printf("model: procedural head, %d vertices, %d triangles, %d expressions\n", face.n_verts,
           face.n_tris, face.n_expr);
    fmr_set_background(r, FMR_BG_CLUTTERED, 1);
    fmio_image im = {0}, gray = {0};
    if (fmio_image_alloc(&im, w, h, 3, err, sizeof err) != FM_OK ||
        fmio_image_alloc(&gray, w, h, 1, err, sizeof err) != FM_OK) {
        fprintf(stderr, "bench_synth: %s\n", err);
        return 1;
    }
    float *wex = calloc((size_t)face.n_expr + 1, sizeof *wex);
    fmr_lighting L;
    fmr_lighting_preset("outdoor", &L); /* shadows, specular, noise */
    fmr_view v = {608, NULL, wex, {1, 0, 0, 0}, {0, 1, -55}};
    /* warm up (context, texture upload) */
    fmr_render(r, &v, &L, 0, im.data);
    double t0 = now_s(), c0 = cpu_s();
    for (int f = 0; f < n_frames; f++) {
        for (int j = 0; j < face.n_expr; j++)
            wex[j] = (float)((f * 7 + j * 13) % 10) / 20.0f;
        v.rot[0] = 1;
        v.rot[2] = 0.002f * (float)(f % 50);
        fmr_render(r, &v, &L, (uint32_t)f, im.data);
    }
    double t_render = (now_s() - t0) / n_frames, c_render = (cpu_s() - c0) / n_frames;
    t0 = now_s();
    for (int f = 0; f < 20; f++)
        fmr_render_keys(r, &v, 3.5f, NULL, im.data);
    double t_keys = (now_s() - t0) / 20;
    fmr_render(r, &v, &L, 1, im.data);
    t0 = now_s();
    for (int f = 0; f < 50; f++)
        fmr_rgb_to_gray(im.data, (size_t)w * h, gray.data);
    double t_gray = (now_s() - t0) / 50;
    const char *tmp = getenv("TMPDIR");
    char path[600];
    snprintf(path, sizeof path, "%s/bench_synth_%d.png", tmp ? tmp : "/tmp", (int)getpid());
    t0 = now_s();
    c0 = cpu_s();
    for (int i = 0; i < n_png; i++)
        fmio_image_save_png(path, &im, err, sizeof err);
    double t_png = (now_s() - t0) / n_png, c_png = (cpu_s() - c0) / n_png;
    remove(path);
    printf("render 640x480 (lit, textured, shadows, camera): %.2f ms wall, %.2f ms CPU per frame\n",
           1e3 * t_render, 1e3 * c_render);
    printf("key-colour pass: %.2f ms; RGB->gray: %.2f ms; PNG save (RGB, noisy): %.1f ms wall, "
           "%.1f ms CPU\n",
           1e3 * t_keys, 1e3 * t_gray, 1e3 * t_png, 1e3 * c_png);
    printf("estimate, 60 setup shots (render + PNG, one thread) + 300-frame video: %.1f s wall, "
           "%.1f s CPU\n",
           60 * (t_render + t_png) + 300 * (t_render + t_gray), 60 * (c_render + c_png) + 300 * c_render);
    double la[1] = {0};
    FILE *f = fopen("/proc/loadavg", "r");
    if (f) {
        if (fscanf(f, "%lf", &la[0]) != 1)
            la[0] = 0;
        fclose(f);
    }
    printf("load average while measuring: %.2f (wall times grow with it)\n", la[0]);
    fmio_image_free(&im);
    fmio_image_free(&gray);
    free(wex);
    fmr_destroy(r);
    fmf_face_free(&face);
    return 0;
}
