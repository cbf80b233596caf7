/*
 * fmtrain - make a user's model.bin from a setup directory.
 *
 *   fmtrain [options] SETUP_DIR MODEL.bin      fit, then train the regressor
 *   fmtrain --fit-only [options] SETUP_DIR OUT.txt   fit only, dump it as text
 *   fmtrain --rebasis [options] IN.bin OUT.bin       IN's bins in a basis
 *
 * Part 1 (this file): read the setup directory (tools/io/setup.h) and its face
 * model (fmf_face_read), fit the user's blendshapes, focal length and every
 * shot's motion (src/trainer/fit.h, paper §2.1), report the residuals and the
 * shots whose labels look wrong. Part 2, the regressor (src/trainer/train.h,
 * paper §2.2-2.3), starts from the fmtrain_job filled here: see train_model().
 */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "face/face.h"
#include "io/image.h"
#include "io/number.h"
#include "io/outfile.h"
#include "io/setup.h"
#include "io/setup_fit.h"
#include "io/version.h"
#include "train_cmd.h"
#include "trainer/fit.h"

/* Everything the regressor trainer needs, as the fit leaves it. */
typedef struct fmtrain_job {
    const char *setup_dir;
    const char *out_path;     /* MODEL.bin */
    fmio_setup setup;         /* the shots (landmarks, priors, lighting tags) */
    fmf_face face;            /* the generic face model of setup.ini */
    fmio_image *images;       /* setup.n_shots gray images, all width x height */
    int width, height;
    fmt_fit_result fit;       /* focal, identity, x per shot, lm_b0 / lm_deltas */
    int verbose;
} fmtrain_job;

static void usage(FILE *fp)
{
    fprintf(fp,
            "usage: fmtrain [options] SETUP_DIR MODEL.bin\n"
            "       fmtrain --fit-only [options] SETUP_DIR OUT.txt\n"
            "       fmtrain --add-refine2d IN.bin [options] SETUP_DIR MODEL.bin\n"
            "       fmtrain --rebasis [--bin-rank R|auto] [--bin-energy X] [--refine2d-rank R|auto|off]\n"
            "               IN.bin OUT.bin\n"
            "\n"
            "Fit the user's blendshapes, the camera focal length and every setup shot's\n"
            "motion to the landmarks of SETUP_DIR (docs/setup-directory.md, docs/fitting.md),\n"
            "then train the regressor and write MODEL.bin. The residual of every shot is\n"
            "printed and shots whose labels look wrong are named.\n"
            "\n"
            "options:\n"
            "  --fit-only        stop after the fit and write it as text to OUT.txt\n"
            "  --add-refine2d IN.bin  no fit and no regressor: write MODEL.bin as IN.bin (a\n"
            "                    model trained on SETUP_DIR, without a 2D refinement) plus a 2D\n"
            "                    landmark refinement trained on SETUP_DIR (--refine2d N stages,\n"
            "                    default 3, and the --refine2d-* options)\n"
            "  --rebasis         re-write the model IN.bin with its bins in a per-stage basis\n"
            "                    (the same ferns; rank 20 without --bin-rank; docs/training.md),\n"
            "                    and its 2D refinement's at --refine2d-rank (a model of the\n"
            "                    defaults has one already: --refine2d-rank off keeps it)\n"
            "  --focal F         the focal length in pixels is known: F (default: setup.ini's\n"
            "                    focal if given, else estimated)\n"
            "  --no-silhouette   keep the jaw-contour landmarks on fixed surface points\n"
            "  --iterations N    at most N alternations of the fit (default 20)\n"
            "  --outlier X       name shots with residual > X times the median (default 3)\n"
            "  --expr-ridge W    px^2 per unit of squared coefficient pulling the expressions\n"
            "                    of shots of unknown expression ('-') together (default 80)\n"
            "  --ridge-centre mean|zero  toward their mean expression, which stays free\n"
            "                    (default), or toward neutral\n"
            "  --landmark-offsets W  also fit a 3D offset of the user's face at every\n"
            "                    non-contour landmark, prior W px^2 per cm^2 (default 200; 0: off)\n"
            "  --id-prior W      px^2 per unit of squared identity weight / sigma (default 4)\n"
            "  -q, --quiet       no progress on stderr\n"
            "  -h, --help        this help\n"
            "  --version         the libfm version (as the first argument)\n"
            "\n");
    fmtrain_train_usage(fp);
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + ts.tv_nsec * 1e-9;
}

/* CPU seconds of the process, all threads (the verbose log's time per phase). */
static double cpu_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return ts.tv_sec + ts.tv_nsec * 1e-9;
}

static void job_free(fmtrain_job *job)
{
    if (job->images)
        for (int i = 0; i < job->setup.n_shots; i++)
            fmio_image_free(&job->images[i]);
    free(job->images);
    fmt_fit_result_free(&job->fit);
    fmf_face_free(&job->face);
    fmio_setup_free(&job->setup);
}

static int load_images(fmtrain_job *job)
{
    char err[512];
    const fmio_setup *s = &job->setup;
    job->images = calloc((size_t)s->n_shots, sizeof *job->images);
    if (!job->images) {
        fprintf(stderr, "fmtrain: out of memory\n");
        return 0;
    }
    for (int i = 0; i < s->n_shots; i++) {
        if (fmio_setup_load_image(s, i, FMIO_GRAY, &job->images[i], err, sizeof err) != FM_OK) {
            fprintf(stderr, "fmtrain: %s\n", err);
            return 0;
        }
        if (i == 0) {
            job->width = job->images[0].width;
            job->height = job->images[0].height;
        } else if (job->images[i].width != job->width || job->images[i].height != job->height) {
            fprintf(stderr, "fmtrain: %s: %dx%d, but %s is %dx%d (all setup images must have one "
                            "size)\n",
                    s->shots[i].image_path, job->images[i].width, job->images[i].height,
                    s->shots[0].image_path, job->width, job->height);
            return 0;
        }
    }
    return 1;
}

/* Below this many shots fmtrain warns: the paper takes about 60 (§2.1), and
 * with a handful the fit and the regressor see too few poses and
 * expressions to generalize (docs/bad-inputs.md). */
#define FMTRAIN_FEW_SHOTS 20

/* Landmarks that no fit can use, found before fitting (the fit would report
 * a small residual for them and "no suspect labels"): a shot with more than
 * half of its points outside the image (labels of another image, a shot
 * scaled wildly), or spanning under 2 px (all on one pixel or line), or all
 * shots with the same landmarks. Errors return 0 with a message naming the
 * .pts file; a few shots, or two shots with the same landmarks, only warn. */
static int check_setup(const fmtrain_job *job)
{
    const fmio_setup *s = &job->setup;
    const int n = s->n_points, w = job->width, h = job->height;
    for (int i = 0; i < s->n_shots; i++) {
        const float *xy = s->shots[i].landmarks;
        float x0 = xy[0], x1 = xy[0], y0 = xy[1], y1 = xy[1];
        int out = 0;
        for (int k = 0; k < n; k++) {
            float x = xy[2 * k], y = xy[2 * k + 1];
            out += !(x >= 0 && y >= 0 && x < (float)w && y < (float)h);
            x0 = fminf(x0, x);
            x1 = fmaxf(x1, x);
            y0 = fminf(y0, y);
            y1 = fmaxf(y1, y);
        }
        if (2 * out > n) {
            fprintf(stderr, "fmtrain: %s: %d of the %d landmarks are outside the %dx%d image %s "
                            "(labels of another image or size?)\n",
                    s->shots[i].pts_path, out, n, w, h, s->shots[i].image);
            return 0;
        }
        if (!(x1 - x0 >= 2) || !(y1 - y0 >= 2)) {
            fprintf(stderr, "fmtrain: %s: the landmarks span %.3g x %.3g px (all on one pixel "
                            "or one line): not a labelled face\n",
                    s->shots[i].pts_path, (double)(x1 - x0), (double)(y1 - y0));
            return 0;
        }
    }
    /* The same landmarks twice: a copied file (exact, to 1e-3 px). */
    int n_same = 0, first_a = -1, first_b = -1;
    for (int i = 1; i < s->n_shots; i++)
        for (int j = 0; j < i; j++) {
            const float *a = s->shots[i].landmarks, *b = s->shots[j].landmarks;
            int same = 1;
            for (int k = 0; k < 2 * n && same; k++)
                same = fabsf(a[k] - b[k]) < 1e-3f;
            if (same) {
                if (first_a < 0) {
                    first_a = j;
                    first_b = i;
                }
                n_same++;
                break;
            }
        }
    if (s->n_shots > 1 && n_same == s->n_shots - 1) {
        fprintf(stderr, "fmtrain: %s: all %d shots have the same landmarks (%s): the fit needs "
                        "different views and expressions\n",
                s->dir, s->n_shots, s->shots[0].pts_path);
        return 0;
    }
    if (n_same > 0)
        fprintf(stderr, "fmtrain: warning: %s: %d shot(s) repeat the landmarks of an earlier "
                        "one, e.g. %s = %s (a copied file?)\n",
                s->dir, n_same, s->shots[first_b].pts_path, s->shots[first_a].pts_path);
    if (s->n_shots < FMTRAIN_FEW_SHOTS)
        fprintf(stderr, "fmtrain: warning: %s: only %d shots; the paper takes about 60 (head "
                        "rotations and expressions, docs/setup-directory.md), with fewer than "
                        "%d the model generalizes poorly\n",
                s->dir, s->n_shots, FMTRAIN_FEW_SHOTS);
    return 1;
}

/* Per-shot residuals and the shots whose labels look wrong. */
static void report(const fmtrain_job *job, double factor, double seconds)
{
    const fmt_fit_result *r = &job->fit;
    printf("# shot residual_px (mean landmark distance)\n");
    for (int i = 0; i < r->n_shots; i++)
        printf("%s %.3f\n", job->setup.shots[i].image, (double)r->shot_res[i]);
    printf("fit: %d shots, focal %.1f px, mean residual %.3f px, %d iterations, %.2f s\n",
           r->n_shots, (double)r->focal, (double)r->mean_res, r->iterations, seconds);
    fmio_setup_report_suspects(stdout, &job->setup, NULL, r, (float)factor, NULL);
}

/*
 * Part 2: the regressor (paper §2.2-2.3, src/trainer/train.h) from the fitted
 * job, written to job->out_path. Not wired in yet: the regressor trainer's
 * engineer adds the fmt_train call here.
 */
static int train_model(fmtrain_job *job, fmio_out *out)
{
    return fmtrain_train_run(job->setup_dir, out, &job->setup, job->images, job->width,
                             job->height, &job->face, &job->fit, job->verbose);
}

int main(int argc, char **argv)
{
    int fit_only = 0, rebasis = 0, quiet = 0, silhouette = 1, iterations = -1, topt, ridge_to_mean = -1;
    double focal = 0, factor = 3.0, expr_ridge = -1, id_prior = -1, lm_offsets = -1;
    const char *pos[2], *add_refine2d = NULL;
    int npos = 0;
    if (fmio_version_option(argc, argv, "fmtrain"))
        return 0;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        if (!strcmp(a, "-h") || !strcmp(a, "--help")) {
            usage(stdout);
            return 0;
        } else if (!strcmp(a, "--fit-only")) {
            fit_only = 1;
        } else if (!strcmp(a, "--add-refine2d")) {
            if (i + 1 >= argc) {
                fprintf(stderr, "fmtrain: --add-refine2d needs a model.bin\n");
                return 2;
            }
            add_refine2d = argv[++i];
        } else if (!strcmp(a, "--rebasis")) {
            rebasis = 1;
        } else if (!strcmp(a, "-q") || !strcmp(a, "--quiet")) {
            quiet = 1;
        } else if (!strcmp(a, "--ridge-centre")) {
            const char *v = i + 1 < argc ? argv[i + 1] : NULL;
            if (!v || (strcmp(v, "mean") && strcmp(v, "zero"))) {
                fprintf(stderr, "fmtrain: --ridge-centre needs mean or zero, got '%s'\n", v ? v : "");
                return 2;
            }
            ridge_to_mean = !strcmp(v, "mean");
            i++;
        } else if (!strcmp(a, "--no-silhouette")) {
            silhouette = 0;
        } else if (!strcmp(a, "--expr-ridge") || !strcmp(a, "--id-prior") ||
                   !strcmp(a, "--landmark-offsets")) {
            double v;
            if (i + 1 >= argc || !fmio_parse_double(argv[i + 1], &v) || !(v >= 0) || v > 1e6) {
                fprintf(stderr, "fmtrain: %s needs a number in [0, 1e6]\n", a);
                return 2;
            }
            i++;
            if (!strcmp(a, "--expr-ridge"))
                expr_ridge = v;
            else if (!strcmp(a, "--id-prior"))
                id_prior = v;
            else
                lm_offsets = v;
        } else if (!strcmp(a, "--iterations")) {
            /* an integer: 0.5 used to be read as 0, i.e. silently the default */
            long n;
            if (i + 1 >= argc || !fmio_parse_long(argv[i + 1], 1, 10000, &n)) {
                fprintf(stderr, "fmtrain: --iterations needs an integer in [1, 10000]\n");
                return 2;
            }
            i++;
            iterations = (int)n;
        } else if (!strcmp(a, "--focal") || !strcmp(a, "--outlier")) {
            double v;
            if (i + 1 >= argc || !fmio_parse_double(argv[i + 1], &v) || !(v > 0)) {
                fprintf(stderr, "fmtrain: %s needs a positive number\n", a);
                return 2;
            }
            i++;
            if (!strcmp(a, "--focal"))
                focal = v;
            else
                factor = v;
        } else if ((topt = fmtrain_train_option(argc, argv, &i)) != 0) {
            if (topt < 0)
                return 2;
        } else if (a[0] == '-' && a[1]) {
            fprintf(stderr, "fmtrain: unknown option %s (see --help)\n", a);
            return 2;
        } else if (npos < 2) {
            pos[npos++] = a;
        } else {
            fprintf(stderr, "fmtrain: too many arguments (see --help)\n");
            return 2;
        }
    }
    if (npos != 2) {
        usage(stderr);
        return 2;
    }
    if (!fmtrain_train_options_ok())
        return 2;
    if (rebasis) /* an existing model.bin, not a setup directory */
        return fmtrain_rebasis(pos[0], pos[1], !quiet);
    fmtrain_job job;
    memset(&job, 0, sizeof job);
    fmf_face_init(&job.face);
    fmt_fit_result_init(&job.fit);
    job.setup_dir = pos[0];
    job.out_path = pos[1];
    job.verbose = !quiet;
    char err[512];
    int rc = 1;
    /* The output first: a path that cannot be written is found before the
     * fit and the training, and the temporary it is written to (outfile.h)
     * is removed if anything fails or a signal stops the run. */
    fmio_out_remove_on_signal();
    fmio_out *out = NULL;
    if (fmio_out_open(job.out_path, 0, &out, err, sizeof err) != FM_OK) {
        fprintf(stderr, "fmtrain: %s\n", err);
        return 1;
    }
    if (fmio_setup_read(job.setup_dir, &job.setup, err, sizeof err) != FM_OK) {
        fprintf(stderr, "fmtrain: %s\n", err);
        goto out;
    }
    if (fmf_face_read(&job.face, job.setup.model_path, err, sizeof err) != FM_OK) {
        fprintf(stderr, "fmtrain: %s\n", err);
        goto out;
    }
    if (job.setup.n_points != job.face.n_landmarks) {
        fprintf(stderr, "fmtrain: %s: the shots have %d landmarks but the face model %s has %d\n",
                job.setup_dir, job.setup.n_points, job.setup.model_path,
                (int)job.face.n_landmarks);
        goto out;
    }
    if (!load_images(&job) || !check_setup(&job))
        goto out;
    if (add_refine2d) { /* no fit, no regressor: the model given gets a refinement */
        rc = fmtrain_add_refine2d(add_refine2d, &job.setup, job.images, out, job.verbose);
        out = NULL; /* committed or discarded */
        goto out;
    }
    {
        const int ns = job.setup.n_shots, ne = job.face.n_expr;
        fmt_fit_params p;
        fmt_fit_params_default(&p);
        p.verbose = job.verbose;
        p.threads = fmtrain_train_threads();
        p.silhouette = silhouette;
        if (iterations > 0)
            p.max_iter = iterations;
        if (expr_ridge >= 0)
            p.expr_ridge = expr_ridge;
        if (ridge_to_mean >= 0)
            p.expr_ridge_to_mean = ridge_to_mean;
        if (id_prior >= 0)
            p.id_prior = id_prior;
        if (lm_offsets >= 0)
            p.lm_offset_prior = lm_offsets;
        float f0 = (float)(focal > 0 ? focal : job.setup.focal);
        p.fit_focal = !(f0 > 0);
        if (job.verbose)
            fprintf(stderr, "fmtrain: %s: %d shots of %dx%d, model %s (%d landmarks, %d "
                            "expressions, %d identity modes), focal %s\n",
                    job.setup_dir, ns, job.width, job.height, job.setup.model_path,
                    (int)job.face.n_landmarks, ne, (int)job.face.n_id,
                    p.fit_focal ? "estimated" : "known");
        double t0 = now_s(), c0 = cpu_s();
        fm_status st = fmio_setup_fit(&job.setup, &job.face, NULL, ns, job.width, job.height, f0,
                                      &p, &job.fit, err, sizeof err);
        double t1 = now_s();
        if (st != FM_OK) {
            if (st == FM_E_PARSE) /* the message names manifest.tsv */
                fprintf(stderr, "fmtrain: %s\n", err);
            else
                fprintf(stderr, "fmtrain: %s: %s\n", job.setup_dir, err);
            goto out;
        }
        report(&job, factor, t1 - t0);
        if (job.verbose)
            fprintf(stderr, "fmtrain: time: fit %.2f s wall, %.2f s CPU\n", t1 - t0, cpu_s() - c0);
    }
    if (fit_only) {
        const char **names = calloc((size_t)job.setup.n_shots, sizeof *names);
        if (!names) {
            fprintf(stderr, "fmtrain: out of memory\n");
            goto out;
        }
        for (int i = 0; i < job.setup.n_shots; i++)
            names[i] = job.setup.shots[i].image;
        fmt_fit_write_stream(&job.fit, &job.face, names, fmio_out_file(out));
        free(names);
        fm_status st = fmio_out_commit(out, err, sizeof err);
        out = NULL;
        if (st != FM_OK) {
            fprintf(stderr, "fmtrain: %s\n", err);
            goto out;
        }
        if (job.verbose)
            fprintf(stderr, "fmtrain: wrote %s\n", job.out_path);
        rc = 0;
    } else {
        rc = train_model(&job, out);
        out = NULL; /* committed or discarded */
    }
out:
    fmio_out_discard(out);
    job_free(&job);
    return rc;
}
