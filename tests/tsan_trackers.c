/*
 * tsan_trackers.c - two trackers sharing one model in two threads (fm.h: "A
 * model is read-only after init: any number of trackers (and threads) may
 * share it"; distinct trackers are thread-safe). Built with
 * gcc -fsanitize=thread together with a TSan build of libfm by
 * make check-tsan, so that a write to the shared model, to a static of the
 * runtime (the kernel choice of fm_tracker_init, say) or any other race
 * between the two is reported; and the results must equal those of the same
 * work done serially, bit for bit.
 *
 *   tsan_trackers MODEL.bin...   exit 0 when every model passes
 *
 * Each thread inits its own tracker (concurrently: the CPU probe runs in
 * both), starts it from a box on its own synthetic frame sequence (a bright
 * oval moving over a ramp, shifted by the thread number), restarts when the
 * face is lost, and records every result. Not a Check suite (the name does
 * not match tests/test_*.c): Check's fork mode and TSan do not mix.
 */
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fm.h"
#include "fm_result_eq.h"

#define THREADS 2
#define FRAMES 24
#define MAX_W 320
#define MAX_H 240

typedef struct job {
    const fm_model *model;
    int id, w, h;
    fm_status status[FRAMES];
    fm_result result[FRAMES];
    int failed; /* a call that the contract does not allow */
} job;

static void frame(uint8_t *px, int w, int h, int k, int id)
{
    int cx = w / 2 + (k % 8) - 4 + id * 2, cy = h / 2 + (k % 5) - 2;
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++) {
            int dx = 2 * (x - cx) * 100 / w, dy = 2 * (y - cy) * 100 / h;
            int v = (x * 3 + y * 5 + id * 11) & 63;
            if (dx * dx + dy * dy < 40 * 40)
                v += 150 + ((x * y) & 31);
            px[y * w + x] = (uint8_t)v;
        }
}

static void *run(void *arg)
{
    job *j = arg;
    fm_tracker_config cfg;
    fm_tracker_config_default(&cfg);
    cfg.start_hypotheses = 5;
    size_t need;
    void *mem = NULL;
    uint8_t *px = malloc((size_t)j->w * (size_t)j->h);
    fm_tracker *t = NULL;
    if (!px || fm_tracker_size(j->model, &cfg, &need) != FM_OK || !(mem = malloc(need)) ||
        fm_tracker_init(mem, need, j->model, &cfg, FM_VERSION_NUMBER, &t) != FM_OK) {
        j->failed = 1;
        free(px);
        free(mem);
        return NULL;
    }
    int started = 0;
    for (int k = 0; k < FRAMES; k++) {
        frame(px, j->w, j->h, k, j->id);
        fm_image im = {px, j->w, j->h, j->w, 1};
        memset(&j->result[k], 0, sizeof j->result[k]);
        if (!started) {
            j->status[k] = fm_tracker_start_box(t, &im, (float)j->w / 4, (float)j->h / 4,
                                                (float)j->w / 2, (float)j->h / 2);
            started = j->status[k] == FM_OK;
        } else {
            j->status[k] = fm_track(t, &im, &j->result[k]);
            started = j->status[k] == FM_OK;
        }
        fm_status s = j->status[k];
        if (s != FM_OK && s != FM_E_LOST && s != FM_E_NUMERIC)
            j->failed = 1;
    }
    free(mem);
    free(px);
    return NULL;
}

static int check_model(const char *path)
{
    FILE *f = fopen(path, "rb");
    if (!f) {
        fprintf(stderr, "%s: cannot open\n", path);
        return 1;
    }
    static uint8_t file[1 << 20];
    size_t n = fread(file, 1, sizeof file, f);
    fclose(f);
    size_t need;
    fm_status st = fm_model_measure(file, n, &need);
    void *mem = st == FM_OK ? malloc(need) : NULL;
    fm_model *m = NULL;
    if (st != FM_OK || !mem || (st = fm_model_init(mem, need, file, n, &m)) != FM_OK) {
        fprintf(stderr, "%s: %s\n", path, fm_status_name(st));
        free(mem);
        return 1;
    }
    fm_model_info info;
    fm_model_info_get(m, &info);
    int w = info.image_width <= MAX_W ? info.image_width : MAX_W;
    int h = info.image_height <= MAX_H ? info.image_height : MAX_H;
    static job serial[THREADS], par[THREADS];
    for (int i = 0; i < THREADS; i++) {
        job proto = {m, i, w, h, {0}, {{0}}, 0};
        serial[i] = proto;
        par[i] = proto;
        run(&serial[i]);
    }
    pthread_t th[THREADS];
    for (int i = 0; i < THREADS; i++)
        if (pthread_create(&th[i], NULL, run, &par[i]) != 0) {
            fprintf(stderr, "pthread_create failed\n");
            exit(1);
        }
    for (int i = 0; i < THREADS; i++)
        pthread_join(th[i], NULL);
    int bad = 0, tracked = 0;
    for (int i = 0; i < THREADS; i++) {
        if (serial[i].failed || par[i].failed) {
            fprintf(stderr, "%s: thread %d: a call failed outside its contract\n", path, i);
            bad = 1;
        }
        for (int k = 0; k < FRAMES; k++) {
            tracked += par[i].status[k] == FM_OK;
            if (par[i].status[k] != serial[i].status[k] ||
                !fm_test_result_eq(&par[i].result[k], &serial[i].result[k])) {
                fprintf(stderr, "%s: thread %d frame %d: %s in the threads, %s serially, or the results differ\n",
                        path, i, k, fm_status_name(par[i].status[k]),
                        fm_status_name(serial[i].status[k]));
                bad = 1;
            }
        }
    }
    if (tracked == 0) {
        fprintf(stderr, "%s: no frame tracked: the test would prove nothing\n", path);
        bad = 1;
    }
    printf("%s: %d threads x %d frames (%d tracked) as serially, bit for bit%s\n", path, THREADS,
           FRAMES, tracked, bad ? ": FAILED" : "");
    free(mem);
    return bad;
}

int main(int argc, char **argv)
{
    if (argc < 2) {
        fprintf(stderr, "usage: %s MODEL.bin...\n", argv[0]);
        return 2;
    }
    int bad = 0;
    for (int i = 1; i < argc; i++)
        bad |= check_model(argv[i]);
    return bad;
}
