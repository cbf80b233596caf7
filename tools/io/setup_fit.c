/* setup_fit.c - the setup fit and its suspect-label report (setup_fit.h). */
#include "setup_fit.h"

#include <stdarg.h>
#include <stdlib.h>
#include <string.h>

#include "io_internal.h"

#define SUSPECT_MIN_PX 2.0f /* a shot under this residual is never suspect */

static int shot_of(const int *idx, int k) { return idx ? idx[k] : k; }

/* Each chosen shot's expression prior as the model's coefficient vector. */
static fm_status build_priors(const fmio_setup *s, const fmf_face *face, const int *idx, int n,
                              float *priors, fmt_fit_shot *shots, char *err, size_t err_size)
{
    const int ne = face->n_expr;
    for (int k = 0; k < n; k++) {
        const fmio_shot *sh = &s->shots[shot_of(idx, k)];
        float *a = priors + (size_t)k * (size_t)ne;
        if (!sh->landmarks)
            return fmio__err(FM_E_ARG, err, err_size, "%s: shot %s has no landmarks", s->dir,
                             sh->image);
        shots[k].landmarks = sh->landmarks;
        shots[k].prior_known = sh->prior != FMIO_PRIOR_UNKNOWN;
        shots[k].expr_prior = shots[k].prior_known ? a : NULL;
        for (int w = 0; w < sh->n_weights; w++) {
            int j = fmf_face_find_expr(face, sh->weights[w].name);
            if (j < 0)
                return fmio__err(FM_E_PARSE, err, err_size,
                                 "%s/manifest.tsv: shot %s: expression '%s' is not in the face "
                                 "model %s",
                                 s->dir, sh->image, sh->weights[w].name, s->model_path);
            a[j] = sh->weights[w].weight;
        }
    }
    return FM_OK;
}

fm_status fmio_setup_fit(const fmio_setup *s, const fmf_face *face, const int *idx, int n,
                         int width, int height, float focal, const fmt_fit_params *p,
                         fmt_fit_result *out, char *err, size_t err_size)
{
    if (!s || !face || !out)
        return fmio__err(FM_E_ARG, err, err_size, "setup fit: NULL argument");
    if (!idx)
        n = s->n_shots;
    if (n < 1)
        return fmio__err(FM_E_ARG, err, err_size, "%s: no shots to fit", s->dir);
    const int ne = face->n_expr;
    float *priors = calloc((size_t)n * (size_t)(ne ? ne : 1), sizeof *priors);
    fmt_fit_shot *shots = calloc((size_t)n, sizeof *shots);
    fm_status st = priors && shots ? FM_OK
                                   : fmio__err(FM_E_NOMEM, err, err_size, "out of memory");
    if (st == FM_OK)
        st = build_priors(s, face, idx, n, priors, shots, err, err_size);
    if (st == FM_OK)
        st = fmt_fit(face, n, shots, width, height, focal, p, out, err, err_size);
    free(priors);
    free(shots);
    return st;
}

int fmio_setup_report_suspects(FILE *fp, const fmio_setup *s, const int *idx,
                               const fmt_fit_result *r, float factor, int *bad)
{
    int *k_bad = malloc((size_t)r->n_shots * sizeof *k_bad);
    if (!k_bad)
        return 0;
    int n = fmt_fit_outliers(r, factor, SUSPECT_MIN_PX, k_bad);
    if (n == 0) {
        fprintf(fp, "no suspect labels (no shot above %.1f x the median residual and %.0f px)\n",
                (double)factor, (double)SUSPECT_MIN_PX);
    } else {
        fprintf(fp, "suspect labels (residual > %.1f x the median and > %.0f px):",
                (double)factor, (double)SUSPECT_MIN_PX);
        for (int k = 0; k < n; k++)
            fprintf(fp, " %s (%.2f px)", s->shots[shot_of(idx, k_bad[k])].image,
                    (double)r->shot_res[k_bad[k]]);
        fprintf(fp, "\n");
        /* Where to look: each suspect shot's worst landmarks. */
        for (int k = 0; k < n; k++) {
            const float *pr = r->point_res + (size_t)k_bad[k] * (size_t)r->n_landmarks;
            int worst[3] = {-1, -1, -1};
            for (int l = 0; l < r->n_landmarks; l++)
                for (int m = 0; m < 3; m++)
                    if (worst[m] < 0 || pr[l] > pr[worst[m]]) {
                        for (int q = 2; q > m; q--)
                            worst[q] = worst[q - 1];
                        worst[m] = l;
                        break;
                    }
            fprintf(fp, "  %s: worst landmarks", s->shots[shot_of(idx, k_bad[k])].image);
            for (int m = 0; m < 3 && worst[m] >= 0; m++)
                fprintf(fp, " %d (%.1f px)", worst[m], (double)pr[worst[m]]);
            fprintf(fp, "\n");
        }
    }
    for (int k = 0; bad && k < n; k++)
        bad[k] = shot_of(idx, k_bad[k]);
    free(k_bad);
    return n;
}
