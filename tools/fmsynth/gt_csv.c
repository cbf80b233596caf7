/*
 * gt_csv.c - fmsynth's own writer of the ground-truth CSV layout of
 * tools/io/motion_csv.h (FMIO_CSV_GT), used until libfmio's writer lands:
 *   frame,time_s,tx,ty,tz,qw,qx,qy,qz,<expr names...>,x0,y0,x1,y1,...
 * Numbers with %.9g (floats round-trip exactly), time_s with %.6f.
 */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "synth.h"

struct syn_gt_writer {
    FILE *f;
    char *path;
    int n_expr, n_landmarks;
};

fm_status syn_gt_open(const char *path, int n_expr, const char *const *names, int n_landmarks,
                      syn_gt_writer **out, char *err, size_t err_size)
{
    *out = NULL;
    syn_gt_writer *w = calloc(1, sizeof *w);
    if (!w)
        return FM_E_NOMEM;
    w->path = malloc(strlen(path) + 1);
    w->f = fopen(path, "w");
    if (!w->path || !w->f) {
        snprintf(err, err_size, "%s: cannot create: %s", path, strerror(errno));
        if (w->f)
            fclose(w->f);
        free(w->path);
        free(w);
        return FM_E_IO;
    }
    strcpy(w->path, path);
    w->n_expr = n_expr;
    w->n_landmarks = n_landmarks;
    fprintf(w->f, "frame,time_s,tx,ty,tz,qw,qx,qy,qz");
    for (int j = 0; j < n_expr; j++)
        fprintf(w->f, ",%s", names[j]);
    for (int k = 0; k < n_landmarks; k++)
        fprintf(w->f, ",x%d,y%d", k, k);
    fputc('\n', w->f);
    *out = w;
    return FM_OK;
}

static void put_num(FILE *f, float v)
{
    if (isfinite(v))
        fprintf(f, ",%.9g", (double)v);
    else
        fputc(',', f);
}

fm_status syn_gt_row(syn_gt_writer *w, long frame, double time_s, const fm_motion *m,
                     const float *landmarks, char *err, size_t err_size)
{
    fprintf(w->f, "%ld,%.6f", frame, time_s);
    for (int i = 0; i < 3; i++)
        put_num(w->f, m->trans[i]);
    for (int i = 0; i < 4; i++)
        put_num(w->f, m->rot[i]);
    for (int j = 0; j < w->n_expr; j++)
        put_num(w->f, m->expr[j]);
    for (int k = 0; k < 2 * w->n_landmarks; k++)
        put_num(w->f, landmarks[k]);
    fputc('\n', w->f);
    if (ferror(w->f)) {
        snprintf(err, err_size, "%s: write error", w->path);
        return FM_E_IO;
    }
    return FM_OK;
}

fm_status syn_gt_close(syn_gt_writer *w, char *err, size_t err_size)
{
    if (!w)
        return FM_OK;
    int bad = ferror(w->f) != 0;
    if (fclose(w->f) != 0)
        bad = 1;
    if (bad)
        snprintf(err, err_size, "%s: write error", w->path);
    free(w->path);
    free(w);
    return bad ? FM_E_IO : FM_OK;
}
