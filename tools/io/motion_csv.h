/*
 * motion_csv.h - the CSV layout shared by fmsynth's ground truth and
 * fmtrack's output, so that the two compare column by column.
 *
 *   ground truth (FMIO_CSV_GT):
 *     frame,time_s,tx,ty,tz,qw,qx,qy,qz,<expr names...>,x0,y0,x1,y1,...
 *   tracker (FMIO_CSV_TRACK):
 *     frame,time_s,status,confidence,tx,ty,tz,qw,qx,qy,qz,
 *     yaw_deg,pitch_deg,roll_deg,<expr names...>[,x0,y0,x1,y1,...]
 *
 * Translation in cm (camera coordinates), quaternion (w,x,y,z) model->camera
 * as in fm.h, expression coefficients named as in the model, landmarks in
 * pixels (image coordinates). status is "tracked" or "lost". Numbers are
 * written with %.9g (floats round-trip exactly); time_s with %.6f.
 *
 * Head angles (yaw_deg, pitch_deg, roll_deg), degrees, from R(q):
 *     R = Ry(yaw) * Rx(pitch) * Rz(roll)
 * i.e. yaw about +Y, then pitch about the (yawed) head's +X, then roll about
 * the head's +Z; all right-handed rotations about the model axes of fm.h.
 * With the camera looking at a frontal face (identity = 0, 0, 0):
 *   yaw   > 0  the face turns toward image right (the subject's left),
 *   pitch > 0  the face looks down (the forehead comes toward the camera),
 *   roll  > 0  counter-clockwise on screen (the head tilts toward the
 *              subject's right shoulder).
 * Ranges: yaw and roll in (-180, 180], pitch in [-90, 90].
 */
#ifndef FMIO_MOTION_CSV_H
#define FMIO_MOTION_CSV_H

#include <stddef.h>
#include <stdio.h>

#include "fm.h"

/* Quaternion (w,x,y,z) -> {yaw, pitch, roll} degrees (convention above). */
void fmio_quat_to_ypr_deg(const float q[4], float ypr_deg[3]);
/* The inverse: {yaw, pitch, roll} degrees -> unit quaternion. */
void fmio_ypr_deg_to_quat(const float ypr_deg[3], float q[4]);

typedef enum { FMIO_CSV_GT = 0, FMIO_CSV_TRACK = 1 } fmio_csv_kind;

typedef struct fmio_csv_writer fmio_csv_writer;

/* Open path ("-" = stdout) and write the header. The file is written to a
 * temporary next to it and replaces path only at fmio_csv_writer_close
 * (outfile.h: a directory or device is refused, an old file kept on error). expr_names: n_expr names
 * (from the model; must not contain ',', '"' or newlines); n_landmarks
 * landmark columns (0 = none; GT always has them in fmsynth, but 0 is
 * allowed). */
fm_status fmio_csv_writer_open(const char *path, fmio_csv_kind kind, int n_expr,
                               const char *const *expr_names, int n_landmarks,
                               fmio_csv_writer **out, char *err, size_t err_size);

/* One row. motion->n_expr must equal the writer's n_expr. landmarks holds
 * 2 * n_landmarks floats, or NULL (then written empty: ",,"). tracked and
 * confidence are used for FMIO_CSV_TRACK only; when !tracked the motion is
 * still written (the last estimate). */
fm_status fmio_csv_writer_row(fmio_csv_writer *w, long frame, double time_s, int tracked,
                              float confidence, const fm_motion *motion, const float *landmarks,
                              char *err, size_t err_size);
/* Flush (e.g. per frame to a pipe). */
fm_status fmio_csv_writer_flush(fmio_csv_writer *w, char *err, size_t err_size);
/* Flush and close (stdout flushed only), renaming the file into place. w
 * may be NULL. */
fm_status fmio_csv_writer_close(fmio_csv_writer *w, char *err, size_t err_size);
/* Close without keeping anything: the temporary is removed and an existing
 * file at the path stays as it was. w may be NULL. */
void fmio_csv_writer_discard(fmio_csv_writer *w);

/* A whole motion CSV in memory, columns by header name. Every cell is a
 * double: status is 1 for "tracked" and 0 for "lost"; an empty cell is NaN. */
typedef struct fmio_csv_table {
    int n_cols;
    char **names;   /* n_cols header names */
    long n_rows;
    double *values; /* n_rows * n_cols, row-major */
} fmio_csv_table;

/* Read a CSV (any header; every row must have n_cols cells that are
 * numbers, empty, or status words). Errors name file:line (and column).
 * FM_E_IO, FM_E_PARSE (also: empty file, duplicate column name), FM_E_NOMEM.
 * On error *t is zeroed. */
fm_status fmio_csv_read(const char *path, fmio_csv_table *t, char *err, size_t err_size);
void fmio_csv_table_free(fmio_csv_table *t);
/* Index of the column named name, or -1. */
int fmio_csv_col(const fmio_csv_table *t, const char *name);
/* t->values[row * n_cols + col], NaN when out of range. */
double fmio_csv_get(const fmio_csv_table *t, long row, int col);

#endif /* FMIO_MOTION_CSV_H */
