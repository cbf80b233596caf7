/* bench_procedural: how long fmf_face_synth takes (wall and CPU, over a few
 * seeds) and how big the procedural head is in memory and as a .fmf file.
 * Target: under 0.5 s per head, a few MB per file. Prints the figures and
 * the machine; asserts nothing. Writes one scratch file under $FM_TMP (or
 * /tmp) and removes it. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "face/face.h"
#include "face/procedural.h"
#include "io/machine.h"

static double now_s(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

static double cpu_s(void) { return (double)clock() / CLOCKS_PER_SEC; }

int main(void)
{
    enum { N_RUNS = 5 };
    char err[256];
    double best_wall = 1e30, sum_wall = 0.0, sum_cpu = 0.0;
    fmf_face face;
    for (int r = 0; r < N_RUNS; r++) {
        fmf_face_init(&face);
        double w0 = now_s(), c0 = cpu_s();
        if (fmf_face_synth(&face, (uint32_t)(r + 1), err, sizeof err) != FM_OK) {
            fprintf(stderr, "bench_procedural: %s\n", err);
            return 1;
        }
        double w = now_s() - w0, c = cpu_s() - c0;
        sum_wall += w, sum_cpu += c;
        if (w < best_wall)
            best_wall = w;
        if (r + 1 < N_RUNS)
            fmf_face_free(&face);
    }
    size_t n3 = 3 * (size_t)face.n_verts;
    size_t mem = sizeof(float) * (n3 * (size_t)(1 + face.n_id + face.n_expr)) +
                 (size_t)face.n_tris * (3 * sizeof(int32_t) + 6 * sizeof(float)) +
                 (size_t)face.tex_w * (size_t)face.tex_h * (size_t)face.tex_channels;
    const char *tmp = getenv("FM_TMP");
    char path[1024];
    snprintf(path, sizeof path, "%s/bench_procedural.fmf", tmp && *tmp ? tmp : "/tmp");
    long file_size = -1;
    if (fmf_face_write(&face, path, err, sizeof err) == FM_OK) {
        FILE *f = fopen(path, "rb");
        if (f) {
            fseek(f, 0, SEEK_END);
            file_size = ftell(f);
            fclose(f);
        }
        remove(path);
    } else {
        fprintf(stderr, "bench_procedural: %s\n", err);
    }
    fmio_print_machine(stdout);
    printf("procedural head: %d vertices, %d triangles, %d identity modes, %d expressions, %d landmarks, "
           "%dx%d texture\n",
           face.n_verts, face.n_tris, face.n_id, face.n_expr, face.n_landmarks, face.tex_w, face.tex_h);
    printf("fmf_face_synth: %.3f s wall mean, %.3f s best, %.3f s CPU mean over %d seeds (target < 0.5 s)\n",
           sum_wall / N_RUNS, best_wall, sum_cpu / N_RUNS, N_RUNS);
    printf("size: %.2f MB in memory, %.2f MB as .fmf\n", (double)mem / 1e6, (double)file_size / 1e6);
    fmf_face_free(&face);
    return 0;
}
