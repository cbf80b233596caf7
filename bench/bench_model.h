/* bench_model.h - the Talking Face data and loading model.bin, for the
 * benchmarks (header only: each bench is one C file). */
#ifndef BENCH_MODEL_H
#define BENCH_MODEL_H

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "fm.h"
#include "io/pts.h"

/* Reads and initializes the model at path in malloc'd memory (*mem, freed by
 * the caller). Returns the model, or NULL (with a message) on any error. */
static inline fm_model *bench_load_model(const char *path, void **mem)
{
    FILE *f = fopen(path, "rb");
    if (!f) {
        fprintf(stderr, "%s: cannot open\n", path);
        return NULL;
    }
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    unsigned char *blob = n > 0 ? malloc((size_t)n) : NULL;
    int ok = blob && fread(blob, 1, (size_t)n, f) == (size_t)n;
    fclose(f);
    size_t need = 0;
    fm_model *m = NULL;
    fm_status st = ok ? fm_model_measure(blob, (size_t)n, &need) : FM_E_IO;
    *mem = st == FM_OK ? malloc(need) : NULL;
    if (st == FM_OK)
        st = *mem ? fm_model_init(*mem, need, blob, (size_t)n, &m) : FM_E_NOMEM;
    free(blob);
    if (st != FM_OK) {
        fprintf(stderr, "%s: %s\n", path, fm_strerror(st));
        free(*mem);
        *mem = NULL;
        return NULL;
    }
    return m;
}

/* The Talking Face and ICT FaceKit folders under $FM_DATA (default
 * ../shared/data) into tf and ict (n bytes each); 0 (after printing
 * "skipped: ...") when either is absent. */
static inline int bench_talking_data(char *tf, char *ict, size_t n)
{
    const char *data = getenv("FM_DATA") ? getenv("FM_DATA") : "../shared/data";
    struct stat st;
    snprintf(tf, n, "%s/talking-face", data);
    snprintf(ict, n, "%s/ict-facekit-lite", data);
    if (stat(tf, &st) != 0 || stat(ict, &st) != 0) {
        printf("skipped: %s or %s not found (set FM_DATA)\n", tf, ict);
        return 0;
    }
    return 1;
}

/* The cross-validated Talking Face folds (issue 12, bench_cv_talking):
 * frames 0..499 in five folds of 100 consecutive frames; fold f's setup is
 * 60 frames spread evenly over the frames at least 10 away from it. */
#define BENCH_CV_FRAMES 500
#define BENCH_CV_FOLD_LEN 100
#define BENCH_CV_SETUP 60
#define BENCH_CV_MARGIN 10

/* Fold f's BENCH_CV_SETUP setup frames into frames; returns their count. */
static inline int bench_cv_fold_setup(int fold, int *frames)
{
    int cand[BENCH_CV_FRAMES], nc = 0;
    int a = fold * BENCH_CV_FOLD_LEN, b = a + BENCH_CV_FOLD_LEN - 1;
    for (int i = 0; i < BENCH_CV_FRAMES; i++)
        if (i < a - BENCH_CV_MARGIN || i > b + BENCH_CV_MARGIN)
            cand[nc++] = i;
    for (int j = 0; j < BENCH_CV_SETUP; j++)
        frames[j] = cand[(int)((j + 0.5) * nc / BENCH_CV_SETUP)];
    return BENCH_CV_SETUP;
}

/* A setup directory of Talking Face frames (tf_dir: the data's talking-face
 * folder): DIR emptied, a link per image, manifest.tsv (lighting "tf"),
 * setup.ini naming face; with labels (labels[i]: the n_points landmarks of
 * frames[i]; NULL: none) a .pts per image. Returns 0, or -1 with a message
 * naming who. */
static inline int bench_tf_setup(const char *who, const char *dir, const char *face, const char *tf_dir,
                                 const int *frames, int n, const float *const *labels, int n_points)
{
    char cmd[4096], path[2048];
    snprintf(cmd, sizeof cmd, "rm -rf '%s' && mkdir -p '%s'", dir, dir);
    if (system(cmd) != 0) {
        fprintf(stderr, "%s: cannot make %s\n", who, dir);
        return -1;
    }
    snprintf(path, sizeof path, "%s/setup.ini", dir);
    FILE *f = fopen(path, "w");
    if (!f)
        return -1;
    fprintf(f, "model = %s\n", face);
    fclose(f);
    snprintf(path, sizeof path, "%s/manifest.tsv", dir);
    f = fopen(path, "w");
    if (!f)
        return -1;
    fprintf(f, "image\texpression\tlighting\n");
    for (int i = 0; i < n; i++) {
        char src[2048], dst[2048];
        snprintf(src, sizeof src, "%s/images/franck_%05d.jpg", tf_dir, frames[i]);
        snprintf(dst, sizeof dst, "%s/franck_%05d.jpg", dir, frames[i]);
        if (symlink(src, dst) != 0) {
            fprintf(stderr, "%s: %s: %s\n", who, dst, strerror(errno));
            fclose(f);
            return -1;
        }
        snprintf(dst, sizeof dst, "%s/franck_%05d.pts", dir, frames[i]);
        if (labels && fmio_pts_write(dst, labels[i], n_points, path, sizeof path) != FM_OK) {
            fprintf(stderr, "%s: %s\n", who, path);
            fclose(f);
            return -1;
        }
        fprintf(f, "franck_%05d.jpg\t-\ttf\n", frames[i]);
    }
    fclose(f);
    return 0;
}

#endif /* BENCH_MODEL_H */
