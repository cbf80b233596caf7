/*
 * protocol.h - the 60-shot setup protocol (paper §2.1; docs/fmsynth.md,
 * "fmsynth setup: the 60-shot protocol"): 15 neutral head rotations, then
 * 15 expressions at 3 head angles. One list for the tool that renders it
 * (fmsynth setup) and the one that asks a person for it (fmsetup capture
 * and the studio), so a captured setup and a rendered one are the same
 * shots with the same requested expressions.
 *
 * Uses the face model (face/face.h) only to resolve expression names, as
 * setup_fit.h does for the fit.
 */
#ifndef FMIO_PROTOCOL_H
#define FMIO_PROTOCOL_H

#include "face/face.h"

#define FMIO_PROTOCOL_SHOTS 60
#define FMIO_PROTOCOL_MAX_TERMS 6 /* expression names in one shot */

/* One shot: head angles (degrees, the yaw/pitch/roll convention of
 * motion_csv.h) and the requested expression as ARKit names. */
typedef struct fmio_protocol_shot {
    const char *label;       /* short description, e.g. "smile"; file names use it */
    const char *instruction; /* what to tell the person, one plain sentence */
    float yaw, pitch, roll;  /* degrees */
    int n_terms;             /* 0: neutral */
    const char *names[FMIO_PROTOCOL_MAX_TERMS];
    float weights[FMIO_PROTOCOL_MAX_TERMS];
    /* Used instead when the model has none of names[] (0 terms: none). */
    int n_alt;
    const char *alt_names[FMIO_PROTOCOL_MAX_TERMS];
    float alt_weights[FMIO_PROTOCOL_MAX_TERMS];
} fmio_protocol_shot;

/* The FMIO_PROTOCOL_SHOTS shots, in order (built once, thread-safe). */
const fmio_protocol_shot *fmio_protocol(void);

/* The fallback index fmio_protocol_weights takes for shot i: spreads the
 * fallbacks of one expression's three head angles. */
int fmio_protocol_fallback(int shot);

/* The model's expressions for a name: the name itself, else name_L and
 * name_R (ICT splits browInnerUp and cheekPuff into sides). Returns how many
 * indices went into idx (0, 1 or 2). */
int fmio_protocol_find_expr(const fmf_face *face, const char *name, int idx[2]);

/* Expression weights of a shot for this model: names missing from the model
 * are dropped (fmio_protocol_find_expr); when none of the shot's names
 * exist, the alternative terms are tried; when none of those exist either,
 * one of the model's expressions that no protocol shot names is used at
 * weight 1 (the fallback_index-th of them, cyclically; expression
 * fallback_index mod n_expr if every expression is named). w_ex: n_expr
 * floats. Returns the number of non-zero weights. */
int fmio_protocol_weights(const fmf_face *face, const fmio_protocol_shot *d, int fallback_index,
                          float *w_ex);

#endif /* FMIO_PROTOCOL_H */
