/* model.c - lifetime of the trainer-side regressor struct fmt_model. */
#include <stdlib.h>
#include <string.h>

#include "model.h"

void fmt_model_init(fmt_model *m)
{
    memset(m, 0, sizeof *m);
}

void fmt_stages_free(fmt_stage *stages, int n)
{
    if (!stages)
        return;
    for (int t = 0; t < n; t++) {
        fmt_stage *s = &stages[t];
        free(s->point_landmark);
        free(s->point_offset);
        if (s->ferns)
            for (int k = 0; k < s->n_ferns; k++) {
                free(s->ferns[k].bins);
                free(s->ferns[k].coef);
            }
        free(s->ferns);
        free(s->basis);
    }
    free(stages);
}

void fmt_model_free(fmt_model *m)
{
    if (!m)
        return;
    free(m->expr_names);
    free(m->b0);
    free(m->deltas);
    free(m->setup_x);
    free(m->aug_expr_src);
    free(m->aug_rot_src);
    free(m->aug_trans);
    free(m->contour_landmark);
    free(m->contour_map);
    free(m->cand_b0);
    free(m->cand_deltas);
    free(m->verify.point_landmark);
    free(m->verify.point_offset);
    free(m->verify.pair);
    free(m->verify.thresh);
    free(m->verify.score);
    fmt_stages_free(m->stages, m->n_stages);
    fmt_stages_free(m->refine2d, m->n_refine2d);
    memset(m, 0, sizeof *m);
}
