/*
 * bench_fit - time of the setup fit (Eq. 1-4) on 60 synthetic shots (15
 * neutral rotations + 45 expression shots, 640x480, 1 px landmark noise) of
 * the procedural head and of the small analytic test head of tests/test_fit.c,
 * with sliding and with fixed silhouettes. Needs no data.
 */
#include <stdio.h>
#include <time.h>

#include "../tests/fit_testface.h"
#include "face/procedural.h"
#include "io/machine.h"
#include "trainer/fit.h"

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + ts.tv_nsec * 1e-9;
}

/* CPU time of the process (all threads): the wall time on a shared, loaded
 * machine says little. */
static double cpu_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return ts.tv_sec + ts.tv_nsec * 1e-9;
}

static int bench(const char *name, const fmf_face *f)
{
    tf_setup s;
    tf_make_setup(f, &s, 45, 760.0f, 1.0, 0, 23);
    fmt_fit_shot shots[64];
    for (int i = 0; i < s.n_shots; i++) {
        shots[i].landmarks = s.lm + (size_t)i * s.n_lm * 2;
        shots[i].prior_known = 1;
        shots[i].expr_prior = s.prior + (size_t)i * s.n_expr;
    }
    for (int sil = 1; sil >= 0; sil--) {
        fmt_fit_params p;
        fmt_fit_params_default(&p);
        p.silhouette = sil;
        fmt_fit_result r;
        fmt_fit_result_init(&r);
        char err[256];
        double t0 = now_s(), c0 = cpu_s();
        fm_status st = fmt_fit(f, s.n_shots, shots, s.w, s.h, 0, &p, &r, err, sizeof err);
        double t = now_s() - t0, ct = cpu_s() - c0;
        if (st != FM_OK) {
            fprintf(stderr, "bench_fit: %s\n", err);
            tf_setup_free(&s);
            return 1;
        }
        printf("%s (%d vertices, %d expressions, %d identity modes, %d landmarks), %d shots, "
               "%s silhouettes: %.2f s wall (%.2f s CPU), focal %.1f (truth 760), mean residual "
               "%.3f px\n",
               name, (int)f->n_verts, (int)f->n_expr, (int)f->n_id, (int)f->n_landmarks,
               s.n_shots, sil ? "sliding" : "fixed", t, ct, (double)r.focal, (double)r.mean_res);
        fmt_fit_result_free(&r);
    }
    tf_setup_free(&s);
    return 0;
}

int main(void)
{
    fmio_print_machine(stdout);
    fmf_face f;
    char err[256];
    fmf_face_init(&f);
    if (fmf_face_synth(&f, 1, err, sizeof err) != FM_OK) {
        fprintf(stderr, "bench_fit: %s\n", err);
        return 1;
    }
    int rc = bench("procedural head", &f);
    fmf_face_free(&f);
    tf_build_face(&f);
    rc |= bench("analytic test head", &f);
    fmf_face_free(&f);
    return rc;
}
