/*
 * setup_fit.h - a setup directory's fit (src/trainer/fit.h, paper §2.1) and
 * its suspect-label check, as fmtrain runs them: shared by fmtrain and by
 * fmsetup label, which checks the landmarks it placed the same way.
 */
#ifndef FMIO_SETUP_FIT_H
#define FMIO_SETUP_FIT_H

#include <stdio.h>

#include "face/face.h"
#include "setup.h"
#include "trainer/fit.h"

/* Fit the shots idx[0..n-1] of s (idx NULL: all s->n_shots, n ignored) to
 * face, with each shot's manifest expression as its prior. requires: every
 * chosen shot has landmarks of face->n_landmarks points; width, height the
 * images' size; focal and p as fmt_fit (p NULL: defaults); *out initialized
 * with fmt_fit_result_init. Result shot k is shot idx[k]. FM_OK, FM_E_PARSE
 * (an expression the face model does not have: the message names
 * manifest.tsv, the shot and the model), FM_E_ARG, FM_E_NOMEM. */
fm_status fmio_setup_fit(const fmio_setup *s, const fmf_face *face, const int *idx, int n,
                         int width, int height, float focal, const fmt_fit_params *p,
                         fmt_fit_result *out, char *err, size_t err_size);

/* fmtrain's suspect-label report of a fit of shots idx (NULL: all, as
 * above) on fp: the shots with residual > factor x the median and > 2 px
 * (fmt_fit_outliers), each with its three worst landmarks, or a line saying
 * there are none. bad (NULL, or room for r->n_shots) receives the suspect
 * shots' indices in s. Returns their count. */
int fmio_setup_report_suspects(FILE *fp, const fmio_setup *s, const int *idx,
                               const fmt_fit_result *r, float factor, int *bad);

#endif /* FMIO_SETUP_FIT_H */
