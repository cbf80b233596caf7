/*
 * room.c - fmtrain --room-video / --room-track: the light of the room the
 * tracker will run in, read from a few frames of a clip filmed there and
 * tracked by a first model, so that a share of the relit copies is made near
 * it (docs/training.md, "Copies near the room's light").
 *
 * Only the frames' images and the tracked motions are used, never labels: a
 * frame's light is the first-order shading fit of its face pixels over the
 * user's fitted mesh posed by the tracked motion (fmt_relight_estimate).
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "io/motion_csv.h"
#include "io/video.h"
#include "room.h"

/* The columns of the motion in the track CSV: tx ty tz qw qx qy qz, then the
 * model's expressions by name. 0 after a message when one is missing. */
static int motion_columns(const fmio_csv_table *t, const char *path, int n_expr,
                          const char (*expr_names)[FMT_NAME_MAX], int *col)
{
    static const char *const pose[7] = {"qw", "qx", "qy", "qz", "tx", "ty", "tz"};
    for (int k = 0; k < 7; k++)
        if ((col[n_expr + k] = fmio_csv_col(t, pose[k])) < 0) {
            fprintf(stderr, "fmtrain: %s: no column '%s' (not a track CSV of fmtrack --csv)\n", path, pose[k]);
            return 0;
        }
    for (int j = 0; j < n_expr; j++)
        if ((col[j] = fmio_csv_col(t, expr_names[j])) < 0) {
            fprintf(stderr,
                    "fmtrain: %s: no column for the expression '%s': tracked with a model of another face "
                    "model?\n",
                    path, expr_names[j]);
            return 0;
        }
    return 1;
}

int fmtrain_room_lights(const char *video, const char *track, const fmt_relight_mesh *mesh,
                        const char (*expr_names)[FMT_NAME_MAX], float focal, int verbose, fmt_light *lights,
                        int *n_lights)
{
    *n_lights = 0;
    const int ne = mesh->n_expr, dim = ne + 7;
    char err[512];
    fmio_csv_table t;
    if (fmio_csv_read(track, &t, err, sizeof err) != FM_OK) {
        fprintf(stderr, "fmtrain: %s\n", err);
        return 0;
    }
    int ok = 0, *col = malloc((size_t)dim * sizeof *col);
    long *rows = malloc((size_t)(t.n_rows > 0 ? t.n_rows : 1) * sizeof *rows);
    fmio_source *src = NULL;
    const int c_frame = fmio_csv_col(&t, "frame"), c_status = fmio_csv_col(&t, "status");
    if (!col || !rows) {
        fprintf(stderr, "fmtrain: %s: out of memory\n", track);
        goto out;
    }
    if (c_frame < 0 || c_status < 0) {
        fprintf(stderr, "fmtrain: %s: no 'frame' or 'status' column (not a track CSV of fmtrack --csv)\n", track);
        goto out;
    }
    if (!motion_columns(&t, track, ne, expr_names, col))
        goto out;
    /* the tracked rows, then FMTRAIN_ROOM_FRAMES of them spread evenly */
    long n_tracked = 0;
    for (long r = 0; r < t.n_rows; r++)
        if (fmio_csv_get(&t, r, c_status) == 1.0 && fmio_csv_get(&t, r, c_frame) >= 0)
            rows[n_tracked++] = r;
    if (n_tracked == 0) {
        fprintf(stderr, "fmtrain: %s: no tracked frame to read the room's light from\n", track);
        goto out;
    }
    const int n_pick = n_tracked < FMTRAIN_ROOM_FRAMES ? (int)n_tracked : FMTRAIN_ROOM_FRAMES;
    long want[FMTRAIN_ROOM_FRAMES];
    for (int k = 0; k < n_pick; k++)
        want[k] = rows[(long)((k + 0.5) * (double)n_tracked / n_pick)];
    if (fmio_source_open(video, NULL, &src, err, sizeof err) != FM_OK) {
        fprintf(stderr, "fmtrain: %s\n", err);
        goto out;
    }
    int k = 0;
    for (;;) {
        fmio_frame fr;
        if (fmio_source_next(src, &fr, err, sizeof err) != FM_OK) {
            fprintf(stderr, "fmtrain: %s\n", err);
            goto out;
        }
        if (fr.eof || k == n_pick)
            break;
        if ((double)fr.index != fmio_csv_get(&t, want[k], c_frame))
            continue;
        float x[FM_MAX_EXPR + 7];
        int finite = 1;
        for (int d = 0; d < dim; d++) {
            x[d] = (float)fmio_csv_get(&t, want[k], col[d]);
            finite &= isfinite(x[d]);
        }
        fmt_light L;
        fm_status st = finite ? fmt_relight_estimate(mesh, &fr.luma, x, focal, &L) : FM_E_ARG;
        if (st == FM_OK) {
            lights[(*n_lights)++] = L;
            if (verbose)
                fprintf(stderr, "fmtrain: %s frame %ld: light from (%.2f, %.2f, %.2f), ambient %.2f\n", video,
                        fr.index, (double)L.dir[0], (double)L.dir[1], (double)L.dir[2], (double)L.ambient);
        } else if (verbose)
            fprintf(stderr, "fmtrain: %s frame %ld: no light read (%s)\n", video, fr.index, fm_strerror(st));
        k++;
    }
    if (k < n_pick)
        fprintf(stderr, "fmtrain: %s: the video ends before frame %.0f of %s\n", video,
                fmio_csv_get(&t, want[k], c_frame), track);
    else if (*n_lights == 0)
        fprintf(stderr, "fmtrain: %s: no frame gave a light (the face too small, or the track not of this video?)\n",
                video);
    else
        ok = 1;
out:
    fmio_source_close(src);
    fmio_csv_table_free(&t);
    free(col);
    free(rows);
    return ok;
}
