/*
 * output.h - what fmtrack writes per frame: the motion CSV (tools/io's
 * writer, FMIO_CSV_TRACK layout), JSON Lines with the same fields, and VMC
 * over OSC/UDP.
 *
 * JSONL: one object per frame, keys exactly the CSV's column names in the
 * same order, numbers as in the CSV (%.9g, time_s %.6f), status a string,
 * a non-finite number as null:
 *   {"frame":0,"time_s":0.000000,"status":"tracked","confidence":0.93,
 *    "tx":..,"ty":..,"tz":..,"qw":..,"qx":..,"qy":..,"qz":..,
 *    "yaw_deg":..,"pitch_deg":..,"roll_deg":..,"<expr name>":..,...
 *    [,"x0":..,"y0":..,...]}
 */
#ifndef FM_TRACK_OUTPUT_H
#define FM_TRACK_OUTPUT_H

#include <stdint.h>
#include <stdio.h>

#include "arkit.h"
#include "fm.h"
#include "io/motion_csv.h"
#include "io/outfile.h"
#include "osc.h"

typedef struct fmtk_outputs {
    int n_expr;
    const char *const *expr_names;
    int n_landmarks; /* landmark columns written (0 without --landmarks) */

    fmio_csv_writer *csv;
    fmio_out *jsonl; /* outfile.h: a temporary renamed at the close, or stdout */
    int flush_each; /* flush every frame (a pipe or a live camera) */

    int osc_on;
    fmo_sender osc;
    fmk_map map;
    int osc_warned;
    uint8_t osc_buf[16384];
} fmtk_outputs;

typedef struct fmtk_output_opts {
    const char *csv_path;   /* NULL: none; "-": stdout */
    const char *jsonl_path; /* NULL: none; "-": stdout */
    const char *osc;        /* NULL or HOST:PORT */
    int landmarks;          /* 1: landmark columns */
    int flush_each;
} fmtk_output_opts;

/* Open every requested output: the OSC destination first (nothing is
 * created when it is bad), then the files, each to a temporary that replaces
 * it only at fmtk_outputs_close. FM_OK or an error naming the file or the
 * destination; on error nothing is left open and no file was touched. */
fm_status fmtk_outputs_open(fmtk_outputs *o, const fmtk_output_opts *opt, int n_expr,
                            const char *const *expr_names, int n_landmarks, char *err,
                            size_t err_size);
/* One frame to every output. */
fm_status fmtk_outputs_frame(fmtk_outputs *o, long frame, double time_s, const fm_result *res,
                             char *err, size_t err_size);
/* Write the JSON object of one frame to f (exposed for the benchmark). */
int fmtk_jsonl_row(FILE *f, int n_expr, const char *const *names, int n_landmarks, long frame,
                   double time_s, const fm_result *res);
/* Flush and close everything, renaming the files into place; the first
 * error is returned. */
fm_status fmtk_outputs_close(fmtk_outputs *o, char *err, size_t err_size);
/* Close everything without keeping the files (a run that failed before its
 * first frame): existing files at the paths stay as they were. */
void fmtk_outputs_discard(fmtk_outputs *o);

#endif /* FM_TRACK_OUTPUT_H */
