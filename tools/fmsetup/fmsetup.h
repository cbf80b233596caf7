/*
 * fmsetup.h - the parts of fmsetup (internal to the tool): the automatic
 * landmarks (label.c), the detector-to-face-model calibration of those
 * landmarks (calibrate.c), the guided capture (capture.c) and the studio
 * (studio.c), which uses label and capture as the terminal commands do.
 */
#ifndef FMSETUP_FMSETUP_H
#define FMSETUP_FMSETUP_H

#include <stddef.h>
#include <stdio.h>

#include "calibrate.h"
#include "detect/detect.h"
#include "face/face.h"
#include "fm.h"
#include "io/image.h"
#include "io/protocol.h"
#include "io/video.h"

/* --- label (label.c) ---------------------------------------------------- */

typedef struct fmsetup_label_opts {
    const char *dir, *map_path, *predictor;
    int force, check, quiet;
    double outlier;
    /* Zero (as the studio leaves them) is the default: no calibration, and
     * fmd_set_refine's averaging of the calibration, else none. */
    const char *calibration; /* a file of fmsetup calibrate, or NULL */
    int mirror;              /* 1: --mirror; 0: not given */
    int boxes;               /* 1..FMD_MAX_BOXES: --boxes; 0: not given */
} fmsetup_label_opts;

/* What happened to one shot. */
enum { FMSETUP_SHOT_PLACED, FMSETUP_SHOT_KEPT, FMSETUP_SHOT_NO_FACE };

/* The outcome of fmsetup_label per shot, in manifest order. */
typedef struct fmsetup_label_report {
    int n_shots;
    char **images;   /* the manifest's image names */
    int *kind;       /* FMSETUP_SHOT_* */
    int *suspect;    /* 1: the fit disagrees with the landmarks */
    float *residual; /* the shot's mean fit residual in px, -1 when not fitted */
    float mean_res;  /* over the fitted shots, px; -1 when not fitted */
} fmsetup_label_report;

/* `fmsetup label`: place (or keep) every shot's landmarks of o->dir, then
 * (o->check) fit them and name the suspects. Messages go to out (progress,
 * the list) and errs (errors; with o->quiet the suspects too). rep may be NULL; else it is filled (free
 * with fmsetup_label_report_free) when the return is 0 or 3. Returns the
 * exit status: 0 every shot has landmarks, 1 error, 3 some shot without a
 * face. */
int fmsetup_label(const fmsetup_label_opts *o, FILE *out, FILE *errs, fmsetup_label_report *rep);
void fmsetup_label_report_free(fmsetup_label_report *rep);
void fmsetup_label_usage(FILE *fp);
/* The command line after "label"; the exit status. */
int fmsetup_label_main(int argc, char **argv);

/* What label and calibrate share (label.c). */
/* The help lines of --map, --predictor, --mirror and --boxes. */
void fmsetup_detector_usage(FILE *fp);
/* The model's landmarks from the predictor's points: the --map file
 * map_path, or (NULL) the identity for a model whose landmarks are iBUG's
 * 68. 0, or -1 with a message on errs naming the file (and line). */
int fmsetup_face_map(FILE *errs, const char *model_path, const fmf_face *face,
                     const char *map_path, fmc_map *map);
/* fmd_open(predictor) into *det with fmd_set_refine(mirror, boxes). 0, or
 * -1 with a message on errs (*det may then need fmd_close). */
int fmsetup_open_detector(FILE *errs, const char *predictor, int mirror, int boxes,
                          fmd_detector **det);
/* A command line's operand a (not an option) into *slot, which takes one.
 * 0, or 2 (bad usage) with a message on stderr. */
int fmsetup_operand(const char *a, const char **slot);

/* --- calibrate (calibrate.c; the calibration itself in calibrate.h) ----- */

void fmsetup_calibrate_usage(FILE *fp);
/* The command line after "calibrate"; the exit status: 0, 1 error (also
 * fewer than 8 views with a face), 2 bad usage. */
int fmsetup_calibrate_main(int argc, char **argv);

/* --- capture (capture.c) ------------------------------------------------ */

/* A lighting tag: 1-32 of [A-Za-z0-9_-] (it goes into file names and the
 * manifest). */
#define FMSETUP_TAG_MAX 32
int fmsetup_valid_tag(const char *tag);

/* A setup directory being captured: its face model and the manifest rows
 * so far (those of an earlier pass are kept). */
typedef struct fmsetup_capture fmsetup_capture;

/* Open dir for capture (created if missing). model: the face model's path
 * (written into setup.ini as an absolute path); NULL takes setup.ini's of a
 * directory captured before. FM_OK, or an error with the message in err:
 * FM_E_ARG (no model, a bad earlier setup), FM_E_IO, FM_E_PARSE, FM_E_NOMEM. */
fm_status fmsetup_capture_open(const char *dir, const char *model, fmsetup_capture **out,
                               char *err, size_t err_size);
void fmsetup_capture_close(fmsetup_capture *c);

/* The image name of protocol shot `shot` (0-based) under lighting tag:
 * "shotNN_LABEL_TAG.png". buf of at least 96 bytes. */
void fmsetup_shot_name(int shot, const char *tag, char *buf, size_t n);

/* Save im as protocol shot `shot` under lighting `tag` into the directory:
 * the PNG, then setup.ini and manifest.tsv rewritten (the shot's row added,
 * or replaced when it was captured before; the requested expression in the
 * face model's names, fmio_protocol_weights) and a stale .pts of the same
 * name removed (it labelled another image). FM_OK, FM_E_ARG (shot out of
 * range, a bad tag), FM_E_IO, FM_E_NOMEM with the message in err. Not
 * thread-safe: one caller at a time. */
fm_status fmsetup_capture_save(fmsetup_capture *c, int shot, const char *tag,
                               const fmio_image *im, char *err, size_t err_size);

/* 1 when the manifest has protocol shot `shot` under tag. */
int fmsetup_capture_has(const fmsetup_capture *c, int shot, const char *tag);

void fmsetup_capture_usage(FILE *fp);
/* The options capture and studio share: --lighting TAG and --size WxH
 * (16-FMIO_MAX_DIM, into so's width and height). 1, or 0 after printing
 * the problem. */
int fmsetup_tag_option(const char *v);
int fmsetup_size_option(const char *v, fmio_source_opts *so);
/* --size WxH, each a whole number in 16..max, into *width, *height: 1, or 0
 * after a message. fmsetup_size_option is it with the image limit. */
int fmsetup_parse_size(const char *v, int max, int *width, int *height);
int fmsetup_capture_main(int argc, char **argv);

/* --- studio (studio.c) -------------------------------------------------- */

void fmsetup_studio_usage(FILE *fp);
/* Exit status 4 when built without libmicrohttpd (the message says so). */
int fmsetup_studio_main(int argc, char **argv, const char *argv0);

#endif /* FMSETUP_FMSETUP_H */
