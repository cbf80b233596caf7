/*
 * label.c - fmsetup label: the automatic landmarks of a setup directory.
 *
 * The generic 2D face alignment of the paper's §2.1 (Figure 2) in place of
 * hours of hand labelling. Every setup image of DIR is given to the face
 * detector and 68-point predictor of tools/detect (dlib's), the 68 iBUG
 * points are mapped to the face model's landmark layout (itself when the
 * face model's landmarks are iBUG's 68, else a --map file) and written as
 * the shot's .pts. Existing .pts files are hand labels and are kept (used as
 * they are in the check) unless --force. Then the whole setup is fitted as
 * fmtrain fits it and fmtrain's suspect-label check (tools/io/setup_fit.h)
 * names the shots whose landmarks the fit disagrees with; those and the
 * shots where no face was found are listed for correction. With
 * --calibration the placed points are first moved from the predictor's
 * point definitions to the face model's (calibrate.h), which a model
 * trained on them would otherwise track instead. The studio runs the same
 * function (fmsetup_label) from its Review page.
 */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "calibrate.h"
#include "detect/detect.h"
#include "face/face.h"
#include "io/image.h"
#include "io/number.h"
#include "io/pts.h"
#include "io/setup.h"
#include "io/setup_fit.h"
#include "trainer/fit.h"
#include "fmsetup.h"

void fmsetup_label_usage(FILE *fp)
{
    fprintf(fp,
            "usage: fmsetup label [options] DIR\n"
            "\n"
            "label: find the face in every setup image of DIR (docs/setup-directory.md) with\n"
            "  dlib's face detector, place its 68 iBUG landmarks with a shape predictor, map\n"
            "  them to the face model's landmarks and write each shot's .pts. Then fit the\n"
            "  setup as fmtrain does and list the shots to correct: where no face was found\n"
            "  (no .pts written) and where the fit disagrees with the landmarks (fmtrain's\n"
            "  suspect-label check). Existing .pts files are kept (and checked) unless --force.\n"
            "\n"
            "options:\n"
            "  --calibration CAL move the predictor's points to the face model's landmark\n"
            "                    definitions with a file of fmsetup calibrate (made with the\n"
            "                    same --map, and its --mirror/--boxes are used)\n"
            "  --force           replace existing .pts files too\n");
    fmsetup_detector_usage(fp);
    fprintf(fp,
            "  --outlier X       suspect shots: residual > X times the median (default 3, as fmtrain)\n"
            "  --no-check        do not fit the setup afterwards\n"
            "  -q, --quiet       only the list of shots to correct\n"
            "  -h, --help        this help\n"
            "\n"
            "Exit status: 0 every shot has landmarks (suspect shots are listed, not errors),\n"
            "1 error (message on stderr), 2 bad usage, 3 no face found in some shots (listed;\n"
            "label them by hand or remove them from manifest.tsv before fmtrain).\n");
}

void fmsetup_detector_usage(FILE *fp)
{
    fprintf(fp,
            "  --map FILE        the face model's landmarks from the 68 iBUG points, one line\n"
            "                    per model landmark: 'MODEL IBUG' or 'MODEL IBUG_A IBUG_B' (the\n"
            "                    midpoint; IBUG_B -1: IBUG_A alone), further columns ignored,\n"
            "                    # comments; needed when the face model's landmarks are not\n"
            "                    iBUG's 68 (default: the identity)\n"
            "  --predictor FILE  a 68-point shape predictor in dlib's format (default\n"
            "                    " FMD_DEFAULT_PREDICTOR ",\n"
            "                    Debian's libdlib-data, trained on iBUG 300-W: no commercial use)\n"
            "  --mirror          average the points with the predictor's on the mirror image\n"
            "  --boxes N         average the predictions of N boxes around the detector's\n"
            "                    (1-%d; default 1)\n",
            FMD_MAX_BOXES);
}

/* The --map file into *m for a model of n landmarks. 0, or -1 with a
 * message naming FILE:LINE. */
static int read_map(FILE *errs, const char *path, int n, fmc_map *m)
{
    FILE *f = fopen(path, "r");
    if (!f) {
        fprintf(errs, "fmsetup: --map %s: %s\n", path, strerror(errno));
        return -1;
    }
    m->n = n;
    for (int k = 0; k < n; k++)
        m->a[k] = m->b[k] = -1;
    char line[1024];
    int ln = 0, rc = 0;
    while (rc == 0 && fgets(line, sizeof line, f)) {
        ln++;
        char *p = line;
        while (*p == ' ' || *p == '\t')
            p++;
        if (*p == '#' || *p == '\n' || *p == '\r' || *p == '\0')
            continue;
        int k, a, b = -1, used = 0;
        int got = sscanf(p, "%d %d%n %d%n", &k, &a, &used, &b, &used);
        if (got < 2) {
            fprintf(errs, "fmsetup: %s:%d: expected 'MODEL IBUG [IBUG_B]'\n", path, ln);
            rc = -1;
        } else if (k < 0 || k >= n) {
            fprintf(errs, "fmsetup: %s:%d: model landmark %d: the face model has %d (0-%d)\n",
                    path, ln, k, n, n - 1);
            rc = -1;
        } else if (a < 0 || a >= FMD_N_POINTS || b < -1 || b >= FMD_N_POINTS) {
            fprintf(errs, "fmsetup: %s:%d: iBUG points are 0-%d\n", path, ln,
                    FMD_N_POINTS - 1);
            rc = -1;
        } else if (m->a[k] >= 0) {
            fprintf(errs, "fmsetup: %s:%d: model landmark %d is mapped twice\n", path, ln, k);
            rc = -1;
        } else {
            m->a[k] = a;
            m->b[k] = b;
        }
    }
    if (ferror(f)) {
        fprintf(errs, "fmsetup: --map %s: read error\n", path);
        rc = -1;
    }
    fclose(f);
    for (int k = 0; rc == 0 && k < n; k++)
        if (m->a[k] < 0) {
            fprintf(errs, "fmsetup: %s: model landmark %d is not mapped (every one of the face "
                            "model's %d landmarks needs a line)\n",
                    path, k, n);
            rc = -1;
        }
    return rc;
}

int fmsetup_face_map(FILE *errs, const char *model_path, const fmf_face *face,
                     const char *map_path, fmc_map *map)
{
    if (face->n_landmarks < 1 || face->n_landmarks > FM_MAX_LANDMARKS) {
        fprintf(errs, "fmsetup: %s: %d landmarks (1-%d supported)\n", model_path,
                (int)face->n_landmarks, FM_MAX_LANDMARKS);
        return -1;
    }
    if (map_path)
        return read_map(errs, map_path, (int)face->n_landmarks, map);
    if (face->ibug68 && face->n_landmarks == FMD_N_POINTS) {
        map->n = FMD_N_POINTS;
        for (int k = 0; k < FMD_N_POINTS; k++) {
            map->a[k] = k;
            map->b[k] = -1;
        }
        return 0;
    }
    fprintf(errs, "fmsetup: %s: its %d landmarks are not iBUG's 68 (the points the "
                  "predictor places): give --map FILE\n",
            model_path, (int)face->n_landmarks);
    return -1;
}

int fmsetup_open_detector(FILE *errs, const char *predictor, int mirror, int boxes,
                          fmd_detector **det)
{
    char err[1024];
    if (fmd_open(predictor, det, err, sizeof err) != FM_OK) {
        fprintf(errs, "fmsetup: %s\n", err);
        return -1;
    }
    if (fmd_set_refine(*det, mirror, boxes) != FM_OK) {
        fprintf(errs, "fmsetup: --mirror %d --boxes %d: not supported\n", mirror, boxes);
        return -1;
    }
    return 0;
}

static int file_exists(const char *path)
{
    struct stat sb;
    return stat(path, &sb) == 0;
}

/* Detect and place (or keep) every shot's landmarks: kind[i] per shot, the
 * landmarks in s->shots[i].landmarks (through cal when not NULL). The
 * detector is opened into *det with fmd_set_refine's mirror and boxes. 0,
 * or 1 with a message. */
static int place_all(const fmsetup_label_opts *o, FILE *out, FILE *errs, fmio_setup *s,
                     const fmc_map *map, const fmc_calibration *cal, int mirror, int boxes,
                     fmd_detector **det, int *kind, int *width, int *height)
{
    char err[1024];
    for (int i = 0; i < s->n_shots; i++) {
        fmio_shot *sh = &s->shots[i];
        fmio_image img;
        if (fmio_setup_load_image(s, i, FMIO_GRAY, &img, err, sizeof err) != FM_OK) {
            fprintf(errs, "fmsetup: %s\n", err);
            return 1;
        }
        if (i == 0) {
            *width = img.width;
            *height = img.height;
        } else if (img.width != *width || img.height != *height) {
            fprintf(errs, "fmsetup: %s: %dx%d, but %s is %dx%d (all setup images must have one "
                            "size)\n",
                    sh->image_path, img.width, img.height, s->shots[0].image_path, *width,
                    *height);
            fmio_image_free(&img);
            return 1;
        }
        if (!o->force && file_exists(sh->pts_path)) {
            int n = 0;
            fmio_image_free(&img);
            if (fmio_pts_read(sh->pts_path, map->n, &sh->landmarks, &n, err, sizeof err) != FM_OK) {
                fprintf(errs, "fmsetup: %s (an existing .pts: fix it, or --force to replace "
                                "it)\n",
                        err);
                return 1;
            }
            kind[i] = FMSETUP_SHOT_KEPT;
            if (!o->quiet)
                fprintf(out, "%s: kept %s\n", sh->image, sh->pts_path);
            continue;
        }
        /* The detector is loaded for the first shot that needs it: a setup
         * whose shots all have .pts is only checked (builds without dlib too). */
        if (!*det && fmsetup_open_detector(errs, o->predictor, mirror, boxes, det)) {
            fmio_image_free(&img);
            return 1;
        }
        fm_image fi;
        fmd_face face;
        int found = 0;
        fm_status st = fmio_image_as_fm(&img, &fi);
        if (st == FM_OK)
            st = fmd_find(*det, &fi, FMD_UPSAMPLE_BELOW, &face, &found, err, sizeof err);
        fmio_image_free(&img);
        if (st != FM_OK) {
            fprintf(errs, "fmsetup: %s: %s\n", sh->image_path, err);
            return 1;
        }
        if (!found) {
            kind[i] = FMSETUP_SHOT_NO_FACE;
            if (!o->quiet)
                fprintf(out, "%s: no face found\n", sh->image);
            continue;
        }
        if (!(sh->landmarks = malloc(sizeof(float) * 2 * (size_t)map->n))) {
            fprintf(errs, "fmsetup: out of memory\n");
            return 1;
        }
        fmc_map_apply(map, face.pts, sh->landmarks);
        /* A shape the calibration cannot align (degenerate) keeps its points. */
        if (cal)
            fmc_apply(cal, sh->landmarks, sh->landmarks);
        if (fmio_pts_write(sh->pts_path, sh->landmarks, map->n, err, sizeof err) != FM_OK) {
            fprintf(errs, "fmsetup: %s\n", err);
            return 1;
        }
        kind[i] = FMSETUP_SHOT_PLACED;
        if (!o->quiet)
            fprintf(out, "%s: placed %d landmarks (face box %.0f,%.0f %.0fx%.0f, detector score "
                   "%.2f)\n",
                   sh->image, map->n, (double)face.box[0], (double)face.box[1],
                   (double)face.box[2], (double)face.box[3], (double)face.score);
    }
    s->n_points = map->n;
    return 0;
}

/* fmtrain's fit and suspect-label check on the shots that have landmarks;
 * marks the suspects in *suspect. 0, or 1 with a message. */
static int check_fit(const fmsetup_label_opts *o, FILE *out, FILE *errs, const fmio_setup *s,
                     const fmf_face *face, const int *kind, int width, int height, int *suspect,
                     float *residual, float *mean_res)
{
    char err[1024];
    int *idx = malloc(sizeof(int) * (size_t)s->n_shots);
    int *bad = malloc(sizeof(int) * (size_t)s->n_shots);
    if (!idx || !bad) {
        free(idx);
        free(bad);
        fprintf(errs, "fmsetup: out of memory\n");
        return 1;
    }
    int n = 0;
    for (int i = 0; i < s->n_shots; i++)
        if (kind[i] != FMSETUP_SHOT_NO_FACE)
            idx[n++] = i;
    int rc = 0;
    if (n > 0) {
        fmt_fit_params p;
        fmt_fit_params_default(&p);
        p.fit_focal = !(s->focal > 0); /* as fmtrain: setup.ini's focal is known */
        fmt_fit_result r;
        fmt_fit_result_init(&r);
        fm_status st = fmio_setup_fit(s, face, idx, n, width, height, (float)s->focal, &p, &r,
                                      err, sizeof err);
        if (st != FM_OK) {
            fprintf(errs, "fmsetup: %s\n", err);
            rc = 1;
        } else {
            if (!o->quiet)
                fprintf(out, "fit: %d shots, focal %.1f px, mean residual %.3f px\n", n,
                       (double)r.focal, (double)r.mean_res);
            int nb = fmio_setup_report_suspects(o->quiet ? errs : out, s, idx, &r,
                                                (float)o->outlier, bad);
            for (int k = 0; k < nb; k++)
                suspect[bad[k]] = 1;
            for (int k = 0; k < n; k++)
                residual[idx[k]] = r.shot_res[k];
            *mean_res = r.mean_res;
        }
        fmt_fit_result_free(&r);
    }
    free(idx);
    free(bad);
    return rc;
}

void fmsetup_label_report_free(fmsetup_label_report *rep)
{
    if (!rep)
        return;
    for (int i = 0; rep->images && i < rep->n_shots; i++)
        free(rep->images[i]);
    free(rep->images);
    free(rep->kind);
    free(rep->suspect);
    free(rep->residual);
    memset(rep, 0, sizeof *rep);
}

/* The outcome into *rep (kind and suspect are handed over). 0, or 1 out of
 * memory. */
static int fill_report(const fmio_setup *s, int **kind, int **suspect, float **residual,
                       float mean_res, fmsetup_label_report *rep)
{
    memset(rep, 0, sizeof *rep);
    rep->n_shots = s->n_shots;
    rep->mean_res = mean_res;
    rep->kind = *kind;
    rep->suspect = *suspect;
    rep->residual = *residual;
    *kind = *suspect = NULL;
    *residual = NULL;
    if (!(rep->images = calloc((size_t)s->n_shots, sizeof *rep->images)))
        return 1;
    for (int i = 0; i < s->n_shots; i++)
        if (!(rep->images[i] = strdup(s->shots[i].image)))
            return 1;
    return 0;
}

int fmsetup_label(const fmsetup_label_opts *o, FILE *out, FILE *errs, fmsetup_label_report *rep)
{
    char err[1024];
    fmio_setup s;
    fmf_face face;
    fmf_face_init(&face);
    if (fmio_setup_read_flags(o->dir, FMIO_SETUP_NO_LANDMARKS, &s, err, sizeof err) != FM_OK) {
        fprintf(errs, "fmsetup: %s\n", err);
        return 1;
    }
    int rc = 1;
    fmd_detector *det = NULL;
    int *kind = calloc((size_t)s.n_shots, sizeof *kind);
    int *suspect = calloc((size_t)s.n_shots, sizeof *suspect);
    float *residual = malloc(sizeof *residual * (size_t)(s.n_shots > 0 ? s.n_shots : 1));
    float mean_res = -1;
    static fmc_map map;
    fmc_calibration cal;
    fmc_init(&cal);
    if (!kind || !suspect || !residual) {
        fprintf(errs, "fmsetup: out of memory\n");
        goto out;
    }
    for (int i = 0; i < s.n_shots; i++)
        residual[i] = -1;
    if (fmf_face_read(&face, s.model_path, err, sizeof err) != FM_OK) {
        fprintf(errs, "fmsetup: %s\n", err);
        goto out;
    }
    if (fmsetup_face_map(errs, s.model_path, &face, o->map_path, &map))
        goto out;
    /* The calibration is read (and its averaging checked) before any
     * detection, so that a bad file is an error in builds without dlib too. */
    if (o->calibration && fmc_read(o->calibration, map.n, &cal, err, sizeof err) != FM_OK) {
        fprintf(errs, "fmsetup: --calibration %s\n", err);
        goto out;
    }
    int mirror = o->mirror ? 1 : o->calibration ? cal.mirror : 0;
    int boxes = o->boxes > 0 ? o->boxes : o->calibration ? cal.boxes : 1;
    if (o->calibration && (mirror != cal.mirror || boxes != cal.boxes)) {
        fprintf(errs, "fmsetup: --calibration %s was learned with --mirror %d --boxes %d: "
                      "label with those (or calibrate again)\n",
                o->calibration, cal.mirror, cal.boxes);
        goto out;
    }
    int width = 0, height = 0;
    if (place_all(o, out, errs, &s, &map, o->calibration ? &cal : NULL, mirror, boxes, &det,
                  kind, &width, &height))
        goto out;
    if (o->check && check_fit(o, out, errs, &s, &face, kind, width, height, suspect, residual, &mean_res))
        goto out;
    int n_placed = 0, n_kept = 0, n_none = 0, n_fix = 0;
    for (int i = 0; i < s.n_shots; i++) {
        n_placed += kind[i] == FMSETUP_SHOT_PLACED;
        n_kept += kind[i] == FMSETUP_SHOT_KEPT;
        n_none += kind[i] == FMSETUP_SHOT_NO_FACE;
        n_fix += kind[i] == FMSETUP_SHOT_NO_FACE || suspect[i];
    }
    /* fmtrain then leaves out the 2D refinement, which would learn the
     * detector's definition of every point (docs/training.md) */
    if (n_placed > 0 && !s.auto_labels) {
        s.auto_labels = 1;
        if (fmio_setup_write_ini(o->dir, &s, err, sizeof err) != FM_OK) {
            fprintf(errs, "fmsetup: %s\n", err);
            goto out;
        }
    }
    if (!o->quiet)
        fprintf(out, "%d shots: %d placed, %d kept, %d without a face\n", s.n_shots, n_placed, n_kept,
               n_none);
    if (n_fix == 0) {
        fprintf(out, "to correct: none\n");
    } else {
        fprintf(out, "to correct:");
        for (int i = 0; i < s.n_shots; i++)
            if (kind[i] == FMSETUP_SHOT_NO_FACE || suspect[i])
                fprintf(out, " %s (%s)", s.shots[i].image,
                       kind[i] == FMSETUP_SHOT_NO_FACE ? "no face found" : "suspect");
        fprintf(out, "\n");
    }
    rc = n_none ? 3 : 0;
    if (rep && fill_report(&s, &kind, &suspect, &residual, mean_res, rep)) {
        fmsetup_label_report_free(rep);
        fprintf(errs, "fmsetup: out of memory\n");
        rc = 1;
    }
out:
    fmd_close(det);
    fmc_free(&cal);
    free(kind);
    free(suspect);
    free(residual);
    fmf_face_free(&face);
    fmio_setup_free(&s);
    return rc;
}

int fmsetup_label_main(int argc, char **argv)
{
    fmsetup_label_opts o = {NULL, NULL, NULL, 0, 1, 0, 3.0, NULL, 0, 0};
    for (int i = 2; i < argc; i++) {
        const char *a = argv[i];
        if (!strcmp(a, "-h") || !strcmp(a, "--help")) {
            fmsetup_label_usage(stdout);
            return 0;
        } else if (!strcmp(a, "--force")) {
            o.force = 1;
        } else if (!strcmp(a, "--no-check")) {
            o.check = 0;
        } else if (!strcmp(a, "--mirror")) {
            o.mirror = 1;
        } else if (!strcmp(a, "-q") || !strcmp(a, "--quiet")) {
            o.quiet = 1;
        } else if (!strcmp(a, "--map") || !strcmp(a, "--predictor") || !strcmp(a, "--outlier") ||
                   !strcmp(a, "--calibration") || !strcmp(a, "--boxes")) {
            if (i + 1 >= argc) {
                fprintf(stderr, "fmsetup: %s needs a value (see --help)\n", a);
                return 2;
            }
            const char *v = argv[++i];
            if (!strcmp(a, "--map")) {
                o.map_path = v;
            } else if (!strcmp(a, "--predictor")) {
                o.predictor = v;
            } else if (!strcmp(a, "--calibration")) {
                o.calibration = v;
            } else if (!strcmp(a, "--boxes")) {
                double b;
                if (!fmio_parse_option("fmsetup", a, v, 1, FMD_MAX_BOXES, &b))
                    return 2;
                o.boxes = (int)b;
            } else {
                if (!fmio_parse_double(v, &o.outlier) || !(o.outlier > 0)) {
                    fprintf(stderr, "fmsetup: --outlier %s: expected a positive number\n", v);
                    return 2;
                }
            }
        } else if (fmsetup_operand(a, &o.dir)) {
            return 2;
        }
    }
    if (!o.dir) {
        fmsetup_label_usage(stderr);
        return 2;
    }
    return fmsetup_label(&o, stdout, stderr, NULL);
}

int fmsetup_operand(const char *a, const char **slot)
{
    if (a[0] == '-' && a[1]) {
        fprintf(stderr, "fmsetup: unknown option %s (see --help)\n", a);
        return 2;
    }
    if (*slot) {
        fprintf(stderr, "fmsetup: too many arguments (see --help)\n");
        return 2;
    }
    *slot = a;
    return 0;
}
