/*
 * fit_par.c - the fit's per-shot loops on several threads.
 *
 * Every per-shot step (pose, expressions, silhouette re-selection, the focal
 * profile, a shot's Schur block, the tensor refresh) reads shared state that
 * no other shot writes and writes only its own shot, so shots can run in
 * parallel. Each thread works on a copy of the context whose scratch buffers
 * are its own; shot i goes to thread i mod T, and every sum over shots is
 * made afterwards in shot order, so the result does not depend on T.
 */
#include <pthread.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "fit_internal.h"

struct fmt__scratch {
    double *J, *H, *H2, *g, *r, *P, *P2, *qpwork, *tscr, *pos;
    unsigned char *front;
};

int fmt__default_threads(void)
{
    long n = sysconf(_SC_NPROCESSORS_ONLN);
    return n < 1 ? 1 : n > 8 ? 8 : (int)n;
}

static void scratch_free(struct fmt__scratch *s)
{
    free(s->J);
    free(s->H);
    free(s->H2);
    free(s->g);
    free(s->r);
    free(s->P);
    free(s->P2);
    free(s->qpwork);
    free(s->tscr);
    free(s->pos);
    free(s->front);
}

void fmt__workers_free(fmt__ctx *c)
{
    if (c->scr)
        for (int t = 0; t < c->n_workers; t++)
            scratch_free(&c->scr[t]);
    free(c->scr);
    c->scr = NULL;
    c->n_workers = 0;
}

int fmt__workers_init(fmt__ctx *c, int n_threads)
{
    fmt__workers_free(c);
    if (n_threads > c->n_shots)
        n_threads = c->n_shots;
    /* fmt__par_for runs at most this many (fmtrain --threads goes to 256):
     * more workers would leave the shots of the others undone */
    if (n_threads > FMT_FIT_MAX_THREADS)
        n_threads = FMT_FIT_MAX_THREADS;
    if (n_threads <= 1)
        return 0;
    const int L = c->L, n = 6 + c->ne, nmax = n > c->nid ? n : c->nid;
    const size_t tsz = c->tensor ? (size_t)c->cex * 4 + 3 * (size_t)c->ne +
                                       (size_t)3 * c->nid * c->cex
                                 : 1;
    c->scr = calloc((size_t)n_threads, sizeof *c->scr);
    if (!c->scr)
        return -1;
    c->n_workers = n_threads;
    for (int t = 0; t < n_threads; t++) {
        struct fmt__scratch *s = &c->scr[t];
        s->J = calloc((size_t)2 * L * nmax, sizeof(double));
        s->H = calloc((size_t)nmax * nmax, sizeof(double));
        s->H2 = calloc((size_t)nmax * nmax, sizeof(double));
        s->g = calloc((size_t)nmax, sizeof(double));
        s->r = calloc((size_t)2 * L, sizeof(double));
        s->P = calloc((size_t)3 * L, sizeof(double));
        s->P2 = calloc((size_t)3 * L, sizeof(double));
        s->qpwork = calloc((size_t)nmax * nmax + 4 * (size_t)nmax, sizeof(double));
        s->tscr = calloc(tsz, sizeof(double));
        s->pos = calloc((size_t)c->sil.n_loc * 3 + 1, sizeof(double));
        s->front = calloc((size_t)c->sil.n_ltri + 1, 1);
        if (!s->J || !s->H || !s->H2 || !s->g || !s->r || !s->P || !s->P2 || !s->qpwork ||
            !s->tscr || !s->pos || !s->front) {
            fmt__workers_free(c);
            return -1;
        }
    }
    return 0;
}

typedef struct par_job {
    fmt__ctx w;
    fmt__shot_fn fn;
    void *arg;
    int t, T;
} par_job;

static void *par_main(void *p)
{
    par_job *j = p;
    for (int i = j->t; i < j->w.n_shots; i += j->T)
        j->fn(&j->w, i, j->arg);
    return NULL;
}

void fmt__par_for(fmt__ctx *c, fmt__shot_fn fn, void *arg)
{
    const int T = c->n_workers;
    if (T <= 1) {
        for (int i = 0; i < c->n_shots; i++)
            fn(c, i, arg);
        return;
    }
    /* Lazy shared state is brought up to date first, never by a worker. */
    fmt__sil_prepare(c);
    par_job jobs[FMT_FIT_MAX_THREADS];
    pthread_t th[FMT_FIT_MAX_THREADS];
    int started[FMT_FIT_MAX_THREADS] = {0};
    for (int t = 0; t < T && t < FMT_FIT_MAX_THREADS; t++) {
        par_job *j = &jobs[t];
        const struct fmt__scratch *s = &c->scr[t];
        j->w = *c;
        j->w.J = s->J;
        j->w.H = s->H;
        j->w.H2 = s->H2;
        j->w.g = s->g;
        j->w.r = s->r;
        j->w.P = s->P;
        j->w.P2 = s->P2;
        j->w.qpwork = s->qpwork;
        j->w.tscr = s->tscr;
        j->w.sil.pos = s->pos;
        j->w.sil.front = s->front;
        j->w.n_workers = 0;
        j->w.worker = t;
        j->fn = fn;
        j->arg = arg;
        j->t = t;
        j->T = T;
        started[t] = pthread_create(&th[t], NULL, par_main, j) == 0;
    }
    for (int t = 0; t < T && t < FMT_FIT_MAX_THREADS; t++) {
        if (started[t])
            pthread_join(th[t], NULL);
        else /* could not start: do its shots here */
            par_main(&jobs[t]);
    }
}
