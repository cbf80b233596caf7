/*
 * setup.h - the setup directory (docs/setup-directory.md): the user's setup
 * shots with their landmarks, read by fmtrain and written by fmsynth.
 *
 *   DIR/setup.ini      model = PATH (relative to DIR), optional focal = F
 *   DIR/manifest.tsv   header line naming the columns image, expression,
 *                      lighting (any order, tab-separated), one line per shot
 *   DIR/<image>        one JPEG, PNG or PGM per shot
 *   DIR/<image stem>.pts  its ibug landmarks (pts.h)
 *
 * Reading checks everything but the image pixels (fmio_setup_load_image does
 * those), so fitting may run on landmarks alone.
 */
#ifndef FMIO_SETUP_H
#define FMIO_SETUP_H

#include <stddef.h>

#include "fm.h"
#include "image.h"

/* What the shot was asked to show (its expression prior in fitting). */
typedef enum {
    FMIO_PRIOR_UNKNOWN = 0, /* "-": no prior */
    FMIO_PRIOR_NEUTRAL = 1, /* "neutral": all coefficients 0 */
    FMIO_PRIOR_WEIGHTS = 2  /* "name=w,name=w": the named ones, the rest 0 */
} fmio_prior;

typedef struct fmio_expr_weight {
    char *name;   /* expression name as in the model (not checked here) */
    float weight; /* in [0, 1] */
} fmio_expr_weight;

typedef struct fmio_shot {
    char *image;      /* file name as in the manifest, relative to the dir */
    char *image_path; /* dir/image */
    char *pts_path;   /* dir/<image stem>.pts */
    float *landmarks; /* 2 * n_points (x0, y0, x1, ...) pixels */
    fmio_prior prior;
    int n_weights;             /* FMIO_PRIOR_WEIGHTS: >= 1; else 0 */
    fmio_expr_weight *weights; /* n_weights, distinct names */
    char *lighting;            /* free tag, "" if the column is empty */
} fmio_shot;

typedef struct fmio_setup {
    char *dir;        /* the directory as given */
    char *model;      /* model = value as written in setup.ini */
    char *model_path; /* resolved: dir/model (or model itself when absolute) */
    double focal;     /* pixels; 0 = absent (estimate it) */
    int auto_labels;  /* setup.ini "labels = automatic" (fmsetup label placed them); 0: hand */
    int n_points;     /* landmarks per shot, the same for every shot */
    int n_shots;
    fmio_shot *shots;
} fmio_setup;

/* Read DIR/setup.ini, DIR/manifest.tsv and every shot's .pts.
 * Checks: setup.ini syntax and keys (unknown key -> error naming key and
 * file:line), model present, focal > 0 when given; manifest header has the
 * three columns, each row the same number of fields; expression syntax,
 * weights numbers in [0, 1], no name twice in a shot; no image listed twice;
 * every image file and its .pts exist; the same landmark count in every shot;
 * at least one shot. Messages name file (and line for text files).
 * ensures: on FM_OK *out is filled (free with fmio_setup_free); on error *out
 * is zeroed. Errors: FM_E_IO (missing file), FM_E_PARSE, FM_E_NOMEM. */
fm_status fmio_setup_read(const char *dir, fmio_setup *out, char *err, size_t err_size);
void fmio_setup_free(fmio_setup *s);

/* fmio_setup_read with flags (0: the same). FMIO_SETUP_NO_LANDMARKS: the
 * .pts files are neither required nor read (every shot's landmarks NULL,
 * n_points 0; pts_path is set), for fmsetup label, which writes them. */
#define FMIO_SETUP_NO_LANDMARKS 1u
fm_status fmio_setup_read_flags(const char *dir, unsigned flags, fmio_setup *out, char *err,
                                size_t err_size);

/* Load shot i's image (want_channels as in image.h). */
fm_status fmio_setup_load_image(const fmio_setup *s, int i, int want_channels, fmio_image *out,
                                char *err, size_t err_size);

/* Write a setup directory (created if missing): setup.ini from s->model and
 * s->focal (written when > 0), manifest.tsv and each shot's .pts (named from
 * shots[i].image); n_points 0 writes no .pts and needs no landmarks (a
 * capture before its labels, fmsetup capture). Uses only: model, focal, auto_labels, n_points, n_shots and per shot
 * image, landmarks, prior, n_weights, weights, lighting (NULL = ""); the
 * images themselves are NOT written: save them with fmio_image_save to
 * DIR/shots[i].image. Weights are written with %.9g. */
fm_status fmio_setup_write(const char *dir, const fmio_setup *s, char *err, size_t err_size);

/* Rewrite only DIR/setup.ini from s->model, s->focal and s->auto_labels
 * (through a temporary). */
fm_status fmio_setup_write_ini(const char *dir, const fmio_setup *s, char *err, size_t err_size);

/* Parse one manifest expression field ("-", "neutral", "a=0.5,b=1") into
 * shot's prior, n_weights and weights (malloc'd). FM_E_PARSE with the
 * problem in err (no file name). Exposed for tools taking --expression. */
fm_status fmio_parse_expression(const char *text, fmio_shot *shot, char *err, size_t err_size);

#endif /* FMIO_SETUP_H */
