/*
 * saver.c - image files written by worker threads while the main thread
 * renders the next shot (PNG compression of noisy images costs several times
 * more than rendering them). Output bytes do not depend on the thread count.
 */
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "synth.h"

#define SAVER_MAX_THREADS 8

typedef struct job {
    fmio_image im;
    char *path;
    int full; /* 1: waiting for a worker */
    int busy; /* 1: a worker is saving it */
} job;

struct syn_saver {
    pthread_mutex_t mu;
    pthread_cond_t cv;
    int n_threads, n_jobs, stop;
    pthread_t threads[SAVER_MAX_THREADS];
    job *jobs;
    fm_status status;
    char err[512];
};

static void *worker(void *arg)
{
    syn_saver *s = arg;
    pthread_mutex_lock(&s->mu);
    for (;;) {
        job *j = NULL;
        for (int i = 0; i < s->n_jobs && !j; i++)
            if (s->jobs[i].full && !s->jobs[i].busy)
                j = &s->jobs[i];
        if (!j) {
            if (s->stop)
                break;
            pthread_cond_wait(&s->cv, &s->mu);
            continue;
        }
        j->busy = 1;
        pthread_mutex_unlock(&s->mu);
        char err[512];
        fm_status st = fmio_image_save(j->path, &j->im, err, sizeof err);
        pthread_mutex_lock(&s->mu);
        if (st != FM_OK && s->status == FM_OK) {
            s->status = st;
            snprintf(s->err, sizeof s->err, "%s", err);
        }
        j->busy = 0;
        j->full = 0;
        pthread_cond_broadcast(&s->cv);
    }
    pthread_mutex_unlock(&s->mu);
    return NULL;
}

syn_saver *syn_saver_new(int n_threads)
{
    if (n_threads <= 0) {
        long n = sysconf(_SC_NPROCESSORS_ONLN);
        n_threads = n < 1 ? 1 : (n > SAVER_MAX_THREADS ? SAVER_MAX_THREADS : (int)n);
    }
    if (n_threads > SAVER_MAX_THREADS)
        n_threads = SAVER_MAX_THREADS;
    syn_saver *s = calloc(1, sizeof *s);
    if (!s)
        return NULL;
    s->n_jobs = 2 * n_threads;
    s->jobs = calloc((size_t)s->n_jobs, sizeof *s->jobs);
    if (!s->jobs) {
        free(s);
        return NULL;
    }
    pthread_mutex_init(&s->mu, NULL);
    pthread_cond_init(&s->cv, NULL);
    for (int i = 0; i < n_threads; i++) {
        if (pthread_create(&s->threads[i], NULL, worker, s) != 0)
            break;
        s->n_threads++;
    }
    if (s->n_threads == 0) {
        pthread_cond_destroy(&s->cv);
        pthread_mutex_destroy(&s->mu);
        free(s->jobs);
        free(s);
        return NULL;
    }
    return s;
}

fm_status syn_saver_put(syn_saver *s, const char *path, const fmio_image *im, char *err,
                        size_t err_size)
{
    size_t n = (size_t)im->width * (size_t)im->height * (size_t)im->channels;
    pthread_mutex_lock(&s->mu);
    job *j = NULL;
    while (s->status == FM_OK) {
        for (int i = 0; i < s->n_jobs && !j; i++)
            if (!s->jobs[i].full)
                j = &s->jobs[i];
        if (j)
            break;
        pthread_cond_wait(&s->cv, &s->mu);
    }
    if (s->status != FM_OK) {
        snprintf(err, err_size, "%s", s->err);
        pthread_mutex_unlock(&s->mu);
        return s->status;
    }
    pthread_mutex_unlock(&s->mu);
    /* The slot is free and no worker touches it until it is marked full. */
    if (j->im.width != im->width || j->im.height != im->height || j->im.channels != im->channels) {
        fmio_image_free(&j->im);
        if (fmio_image_alloc(&j->im, im->width, im->height, im->channels, err, err_size) != FM_OK)
            return FM_E_NOMEM;
    }
    memcpy(j->im.data, im->data, n);
    free(j->path);
    j->path = malloc(strlen(path) + 1);
    if (!j->path) {
        snprintf(err, err_size, "out of memory");
        return FM_E_NOMEM;
    }
    strcpy(j->path, path);
    pthread_mutex_lock(&s->mu);
    j->full = 1;
    pthread_cond_broadcast(&s->cv);
    pthread_mutex_unlock(&s->mu);
    return FM_OK;
}

fm_status syn_saver_finish(syn_saver *s, char *err, size_t err_size)
{
    if (!s)
        return FM_OK;
    pthread_mutex_lock(&s->mu);
    s->stop = 1;
    pthread_cond_broadcast(&s->cv);
    pthread_mutex_unlock(&s->mu);
    for (int i = 0; i < s->n_threads; i++)
        pthread_join(s->threads[i], NULL);
    fm_status st = s->status;
    if (st != FM_OK)
        snprintf(err, err_size, "%s", s->err);
    for (int i = 0; i < s->n_jobs; i++) {
        fmio_image_free(&s->jobs[i].im);
        free(s->jobs[i].path);
    }
    pthread_cond_destroy(&s->cv);
    pthread_mutex_destroy(&s->mu);
    free(s->jobs);
    free(s);
    return st;
}
