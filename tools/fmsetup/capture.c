/*
 * capture.c - fmsetup capture: the setup protocol's 60 shots from a camera
 * (or any fmtrack source), one plain-language instruction and a countdown
 * per shot, written as a setup directory (docs/setup-directory.md) that
 * `fmsetup label` and then fmtrain take as it is. The studio's Capture page
 * saves its shots with the same functions (fmsetup_capture_save).
 *
 * Shots are named shotNN_LABEL_TAG.png, NN the protocol index and TAG the
 * lighting (paper §3: the same list again under another light is another
 * pass with another tag, appended to the same manifest).
 */
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "fmsetup.h"
#include "io/number.h"
#include "io/setup.h"
#include "io/video.h"

struct fmsetup_capture {
    char *dir;
    char *model;   /* absolute path of the face model, setup.ini's model */
    double focal;  /* kept from an earlier setup.ini (0: none) */
    fmf_face face;
    int n_rows, cap;
    fmio_shot *rows; /* image, prior, weights and lighting owned (strdup) */
};

int fmsetup_valid_tag(const char *tag)
{
    size_t n = tag ? strlen(tag) : 0;
    if (n < 1 || n > FMSETUP_TAG_MAX)
        return 0;
    for (const char *p = tag; *p; p++)
        if (!((*p >= 'a' && *p <= 'z') || (*p >= 'A' && *p <= 'Z') || (*p >= '0' && *p <= '9') ||
              *p == '_' || *p == '-'))
            return 0;
    return 1;
}

void fmsetup_shot_name(int shot, const char *tag, char *buf, size_t n)
{
    const fmio_protocol_shot *p = fmio_protocol();
    snprintf(buf, n, "shot%02d_%s_%s.png", shot, p[shot].label, tag);
}

static void free_row(fmio_shot *r)
{
    for (int k = 0; k < r->n_weights; k++)
        free(r->weights[k].name);
    free(r->weights);
    free(r->image);
    free(r->lighting);
    memset(r, 0, sizeof *r);
}

void fmsetup_capture_close(fmsetup_capture *c)
{
    if (!c)
        return;
    for (int i = 0; i < c->n_rows; i++)
        free_row(&c->rows[i]);
    free(c->rows);
    fmf_face_free(&c->face);
    free(c->model);
    free(c->dir);
    free(c);
}

/* A row copied from src (names duplicated) into dst. 0, or -1 out of memory. */
static int copy_row(const fmio_shot *src, fmio_shot *dst)
{
    memset(dst, 0, sizeof *dst);
    dst->image = strdup(src->image);
    dst->lighting = strdup(src->lighting ? src->lighting : "");
    dst->prior = src->prior;
    if (src->n_weights > 0 && !(dst->weights = calloc((size_t)src->n_weights, sizeof *dst->weights)))
        return -1;
    for (int k = 0; k < src->n_weights; k++) {
        dst->weights[k].weight = src->weights[k].weight;
        if (!(dst->weights[k].name = strdup(src->weights[k].name)))
            return -1;
        dst->n_weights = k + 1;
    }
    return dst->image && dst->lighting ? 0 : -1;
}

fm_status fmsetup_capture_open(const char *dir, const char *model, fmsetup_capture **out,
                               char *err, size_t err_size)
{
    *out = NULL;
    fmsetup_capture *c = calloc(1, sizeof *c);
    if (!c) {
        snprintf(err, err_size, "out of memory");
        return FM_E_NOMEM;
    }
    fmf_face_init(&c->face);
    fmio_setup old;
    memset(&old, 0, sizeof old);
    fm_status st = FM_OK;
    char ini[PATH_MAX + 16];
    struct stat sb;
    snprintf(ini, sizeof ini, "%s/setup.ini", dir);
    int have_old = stat(ini, &sb) == 0;
    if (have_old) {
        /* An earlier pass (another lighting, or an interrupted capture): its
         * rows are kept, and its model unless another is given. */
        char e2[1024];
        if ((st = fmio_setup_read_flags(dir, FMIO_SETUP_NO_LANDMARKS, &old, e2, sizeof e2)) !=
            FM_OK) {
            snprintf(err, err_size, "%s (the directory's earlier capture)", e2);
            goto fail;
        }
        c->focal = old.focal;
    }
    const char *m = model ? model : have_old ? old.model_path : NULL;
    if (!m) {
        snprintf(err, err_size, "%s: a new setup directory needs the face model (--model FILE)", dir);
        st = FM_E_ARG;
        goto fail;
    }
    /* created: this call made the directory, so a failure below removes it
     * again (rmdir: it is still empty) rather than leave an empty setup */
    const int created = mkdir(dir, 0777) == 0;
    if (!created && errno != EEXIST) {
        snprintf(err, err_size, "%s: cannot create directory: %s", dir, strerror(errno));
        st = FM_E_IO;
        goto fail;
    }
    char abs[PATH_MAX];
    if (!realpath(m, abs)) {
        snprintf(err, err_size, "%s: %s", m, strerror(errno));
        st = FM_E_IO;
        goto fail_created;
    }
    if (!(c->model = strdup(abs)) || !(c->dir = strdup(dir))) {
        snprintf(err, err_size, "out of memory");
        st = FM_E_NOMEM;
        goto fail_created;
    }
    if ((st = fmf_face_read(&c->face, c->model, err, err_size)) != FM_OK)
        goto fail_created;
    if (old.n_shots > 0) {
        if (!(c->rows = calloc((size_t)old.n_shots, sizeof *c->rows))) {
            snprintf(err, err_size, "out of memory");
            st = FM_E_NOMEM;
            goto fail_created;
        }
        c->cap = old.n_shots;
        for (int i = 0; i < old.n_shots; i++, c->n_rows++)
            if (copy_row(&old.shots[i], &c->rows[i])) {
                c->n_rows++;
                snprintf(err, err_size, "out of memory");
                st = FM_E_NOMEM;
                goto fail_created;
            }
    }
    fmio_setup_free(&old);
    *out = c;
    return FM_OK;
fail_created:
    if (created)
        rmdir(dir);
fail:
    fmio_setup_free(&old);
    fmsetup_capture_close(c);
    return st;
}

static int find_row(const fmsetup_capture *c, const char *image)
{
    for (int i = 0; i < c->n_rows; i++)
        if (!strcmp(c->rows[i].image, image))
            return i;
    return -1;
}

int fmsetup_capture_has(const fmsetup_capture *c, int shot, const char *tag)
{
    char name[128];
    if (shot < 0 || shot >= FMIO_PROTOCOL_SHOTS || !fmsetup_valid_tag(tag))
        return 0;
    fmsetup_shot_name(shot, tag, name, sizeof name);
    return find_row(c, name) >= 0;
}

/* The requested expression of protocol shot `shot` as a manifest row's
 * prior, in the face model's names. 0, or -1 out of memory. */
static int shot_prior(const fmsetup_capture *c, int shot, fmio_shot *r)
{
    const fmf_face *f = &c->face;
    const fmio_protocol_shot *d = &fmio_protocol()[shot];
    r->prior = FMIO_PRIOR_NEUTRAL;
    if (d->n_terms == 0 || f->n_expr <= 0)
        return 0;
    float *w = calloc((size_t)f->n_expr, sizeof *w);
    if (!w || !(r->weights = calloc((size_t)f->n_expr, sizeof *r->weights))) {
        free(w);
        return -1;
    }
    fmio_protocol_weights(f, d, fmio_protocol_fallback(shot), w);
    for (int j = 0; j < f->n_expr; j++)
        if (w[j] != 0.0f) {
            if (!(r->weights[r->n_weights].name = strdup(f->expr_names[j]))) {
                free(w);
                return -1;
            }
            r->weights[r->n_weights++].weight = w[j];
        }
    free(w);
    if (r->n_weights > 0)
        r->prior = FMIO_PRIOR_WEIGHTS;
    return 0;
}

fm_status fmsetup_capture_save(fmsetup_capture *c, int shot, const char *tag,
                               const fmio_image *im, char *err, size_t err_size)
{
    if (shot < 0 || shot >= FMIO_PROTOCOL_SHOTS) {
        snprintf(err, err_size, "shot %d: the protocol has shots 0-%d", shot,
                 FMIO_PROTOCOL_SHOTS - 1);
        return FM_E_ARG;
    }
    if (!fmsetup_valid_tag(tag)) {
        snprintf(err, err_size, "lighting tag '%s': 1-%d letters, digits, '_' or '-'",
                 tag ? tag : "", FMSETUP_TAG_MAX);
        return FM_E_ARG;
    }
    char name[128];
    fmsetup_shot_name(shot, tag, name, sizeof name);
    size_t n = strlen(c->dir) + strlen(name) + 2;
    char *path = malloc(n);
    if (!path) {
        snprintf(err, err_size, "out of memory");
        return FM_E_NOMEM;
    }
    snprintf(path, n, "%s/%s", c->dir, name);
    fm_status st = fmio_image_save(path, im, err, err_size);
    if (st == FM_OK) {
        /* A .pts of this name labelled the image just replaced. */
        size_t k = strlen(path);
        memcpy(path + k - 4, ".pts", 4);
        if (unlink(path) != 0 && errno != ENOENT) {
            snprintf(err, err_size, "%s: cannot remove the old landmarks: %s", path, strerror(errno));
            st = FM_E_IO;
        }
    }
    free(path);
    if (st != FM_OK)
        return st;
    int i = find_row(c, name);
    if (i < 0) {
        if (c->n_rows == c->cap) {
            int cap = c->cap ? 2 * c->cap : 64;
            fmio_shot *r = realloc(c->rows, (size_t)cap * sizeof *r);
            if (!r) {
                snprintf(err, err_size, "out of memory");
                return FM_E_NOMEM;
            }
            c->rows = r;
            c->cap = cap;
        }
        i = c->n_rows++;
    } else {
        free_row(&c->rows[i]);
    }
    fmio_shot *r = &c->rows[i];
    memset(r, 0, sizeof *r);
    r->image = strdup(name);
    r->lighting = strdup(tag);
    if (!r->image || !r->lighting || shot_prior(c, shot, r)) {
        snprintf(err, err_size, "out of memory");
        return FM_E_NOMEM;
    }
    fmio_setup s;
    memset(&s, 0, sizeof s);
    s.model = c->model;
    s.focal = c->focal;
    s.n_points = 0; /* the landmarks come later (fmsetup label) */
    s.n_shots = c->n_rows;
    s.shots = c->rows;
    return fmio_setup_write(c->dir, &s, err, err_size);
}

/* --- the terminal command --------------------------------------------------- */

int fmsetup_tag_option(const char *v)
{
    if (fmsetup_valid_tag(v))
        return 1;
    fprintf(stderr, "fmsetup: --lighting '%s': 1-%d letters, digits, '_' or '-'\n", v,
            FMSETUP_TAG_MAX);
    return 0;
}

int fmsetup_parse_size(const char *v, int max, int *width, int *height)
{
    float wh[2];
    if (!fmio_parse_floats(v, 2, wh, 'x') || wh[0] < 16 || wh[1] < 16 || wh[0] > (float)max ||
        wh[1] > (float)max || wh[0] != floorf(wh[0]) || wh[1] != floorf(wh[1])) {
        fprintf(stderr, "fmsetup: --size %s: expected WxH (16-%d)\n", v, max);
        return 0;
    }
    *width = (int)wh[0];
    *height = (int)wh[1];
    return 1;
}

int fmsetup_size_option(const char *v, fmio_source_opts *so)
{
    return fmsetup_parse_size(v, FMIO_MAX_DIM, &so->width, &so->height);
}

void fmsetup_capture_usage(FILE *fp)
{
    fprintf(fp,
            "usage: fmsetup capture DIR --source SRC [options]\n"
            "\n"
            "capture: walk the setup protocol's 60 shots (15 neutral head rotations, then 15\n"
            "  expressions at 3 head angles; the list fmsynth renders), each with an\n"
            "  instruction on the terminal and a countdown, and take the frame after the\n"
            "  countdown. Writes DIR/shotNN_LABEL_TAG.png, setup.ini and manifest.tsv (the\n"
            "  requested expression per shot). Then: fmsetup label DIR, fmtrain DIR model.bin.\n"
            "  A directory captured before keeps its shots: --lighting TAG adds the list\n"
            "  again under another light (paper section 3), the same TAG replaces them.\n"
            "\n"
            "options:\n"
            "  --source SRC      any fmtrack source: /dev/videoN, a .y4m, an MJPEG file, an\n"
            "                    image folder, '-' (required)\n"
            "  --model FILE      the face model (.fmf) for setup.ini (required for a new DIR)\n"
            "  --countdown S     seconds between the instruction and the shot (default 3; 0\n"
            "                    takes the next frame). A file source skips S x its fps frames\n"
            "  --lighting TAG    the lighting tag of this pass (default room)\n"
            "  --size WxH        camera: the size to ask for (default: the driver's)\n"
            "  -q, --quiet       only errors and the last line\n");
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + ts.tv_nsec * 1e-9;
}

/* The next good frame (a corrupt one is skipped, as fmtrack does). 1, 0 at
 * the end, -1 on an error (message printed). */
static int next_frame(fmio_source *src, fmio_frame *fr)
{
    char err[1024];
    for (;;) {
        fm_status st = fmio_source_next(src, fr, err, sizeof err);
        if (st == FM_E_PARSE) {
            fprintf(stderr, "fmsetup: skipped a frame: %s\n", err);
            continue;
        }
        if (st != FM_OK) {
            fprintf(stderr, "fmsetup: %s\n", err);
            return -1;
        }
        return fr->eof ? 0 : 1;
    }
}

int fmsetup_capture_main(int argc, char **argv)
{
    const char *dir = NULL, *source = NULL, *model = NULL, *tag = "room";
    double countdown = 3;
    int quiet = 0;
    fmio_source_opts so = {FMIO_RGB, 0, 0, 0, 0, 0};
    for (int i = 2; i < argc; i++) {
        const char *a = argv[i];
        if (!strcmp(a, "-h") || !strcmp(a, "--help")) {
            fmsetup_capture_usage(stdout);
            return 0;
        } else if (!strcmp(a, "-q") || !strcmp(a, "--quiet")) {
            quiet = 1;
        } else if (!strcmp(a, "--source") || !strcmp(a, "--model") || !strcmp(a, "--countdown") ||
                   !strcmp(a, "--lighting") || !strcmp(a, "--size")) {
            if (i + 1 >= argc) {
                fprintf(stderr, "fmsetup: %s needs a value (see --help)\n", a);
                return 2;
            }
            const char *v = argv[++i];
            if (!strcmp(a, "--source")) {
                source = v;
            } else if (!strcmp(a, "--model")) {
                model = v;
            } else if (!strcmp(a, "--lighting")) {
                tag = v;
            } else if (!strcmp(a, "--countdown")) {
                if (!fmio_parse_option("fmsetup", a, v, 0, 60, &countdown))
                    return 2;
            } else if (!fmsetup_size_option(v, &so)) {
                return 2;
            }
        } else if (a[0] == '-' && a[1]) {
            fprintf(stderr, "fmsetup: unknown option %s (see --help)\n", a);
            return 2;
        } else if (!dir) {
            dir = a;
        } else {
            fprintf(stderr, "fmsetup: too many arguments (see --help)\n");
            return 2;
        }
    }
    if (!dir || !source) {
        fprintf(stderr, "fmsetup capture: needs DIR and --source SRC (see --help)\n");
        return 2;
    }
    if (!fmsetup_tag_option(tag))
        return 2;
    char err[1024];
    /* the source first: a camera or file that cannot be opened leaves no
     * directory behind */
    fmio_source *src;
    if (fmio_source_open(source, &so, &src, err, sizeof err) != FM_OK) {
        fprintf(stderr, "fmsetup: %s\n", err);
        return 1;
    }
    fmsetup_capture *cap;
    if (fmsetup_capture_open(dir, model, &cap, err, sizeof err) != FM_OK) {
        fprintf(stderr, "fmsetup: %s\n", err);
        fmio_source_close(src);
        return 1;
    }
    const int live = fmio_source_get_kind(src) == FMIO_SOURCE_V4L2;
    const long skip = live ? 0 : lround(countdown * fmio_source_fps(src));
    const fmio_protocol_shot *proto = fmio_protocol();
    if (!quiet)
        printf("fmsetup: %s -> %s, lighting '%s', %d shots\n", fmio_source_describe(src), dir,
               tag, FMIO_PROTOCOL_SHOTS);
    int rc = 0, done = 0;
    fmio_frame fr;
    for (int s = 0; s < FMIO_PROTOCOL_SHOTS && rc == 0; s++) {
        if (!quiet) {
            printf("[%2d/%d] %s\n", s + 1, FMIO_PROTOCOL_SHOTS, proto[s].instruction);
            fflush(stdout);
        }
        int got = 1;
        if (live) {
            /* Keep reading while the person gets ready, so the shot is a
             * fresh frame and not one queued in the driver. */
            double t0 = now_s();
            int shown = (int)ceil(countdown) + 1;
            while (got == 1 && now_s() - t0 < countdown) {
                int left = (int)ceil(countdown - (now_s() - t0));
                if (!quiet && left < shown) {
                    printf("  %d...\n", left);
                    fflush(stdout);
                    shown = left;
                }
                got = next_frame(src, &fr);
            }
        } else {
            for (long k = 0; k < skip && got == 1; k++)
                got = next_frame(src, &fr);
        }
        if (got == 1)
            got = next_frame(src, &fr);
        if (got <= 0) {
            if (got == 0)
                fprintf(stderr, "fmsetup: %s ended after %d of %d shots (the manifest has "
                                "those)\n", source, done, FMIO_PROTOCOL_SHOTS);
            rc = 1;
            break;
        }
        if (fmsetup_capture_save(cap, s, tag, &fr.image, err, sizeof err) != FM_OK) {
            fprintf(stderr, "fmsetup: %s\n", err);
            rc = 1;
            break;
        }
        done++;
        if (!quiet) {
            char name[128];
            fmsetup_shot_name(s, tag, name, sizeof name);
            printf("  saved %s (frame %ld)\n", name, fr.index);
        }
    }
    fmio_source_close(src);
    fmsetup_capture_close(cap);
    if (rc == 0)
        printf("fmsetup: %s: %d shots under lighting '%s'. Next: fmsetup label %s (or label by "
               "hand), then fmtrain %s model.bin\n",
               dir, done, tag, dir, dir);
    return rc;
}
