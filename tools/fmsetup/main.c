/*
 * fmsetup - prepare a setup directory for fmtrain.
 *
 *   fmsetup label [options] DIR    place every shot's landmarks automatically
 *   fmsetup calibrate [options] FACE.fmf -o CAL.txt
 *                                  learn the predictor's offsets from the face
 *                                  model's landmark definitions (calibrate.h)
 *   fmsetup --version
 *
 * label: the generic 2D face alignment of the paper's §2.1 (Figure 2) in
 * place of hours of hand labelling. Every setup image of DIR is given to the
 * face detector and 68-point predictor of tools/detect (dlib's), the 68 iBUG
 * points are mapped to the face model's landmark layout (itself when the
 * face model's landmarks are iBUG's 68, else a --map file) and written as
 * the shot's .pts. Existing .pts files are hand labels and are kept (used as
 * they are in the check) unless --force. Then the whole setup is fitted as
 * fmtrain fits it and fmtrain's suspect-label check (tools/io/setup_fit.h)
 * names the shots whose landmarks the fit disagrees with; those and the
 * shots where no face was found are listed for correction. With
 * --calibration the placed points are first moved from the predictor's
 * point definitions to the face model's (calibrate.h), which a model
 * trained on them would otherwise track instead.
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
#include "io/version.h"
#include "trainer/fit.h"

/* What happened to one shot. */
enum { SHOT_PLACED, SHOT_KEPT, SHOT_NO_FACE };

static void usage(FILE *fp)
{
    fprintf(fp,
            "usage: fmsetup label [options] DIR\n"
            "       fmsetup calibrate [options] FACE.fmf -o CAL.txt\n"
            "       fmsetup --version\n"
            "\n"
            "label: find the face in every setup image of DIR (docs/setup-directory.md) with\n"
            "  dlib's face detector, place its 68 iBUG landmarks with a shape predictor, map\n"
            "  them to the face model's landmarks and write each shot's .pts. Then fit the\n"
            "  setup as fmtrain does and list the shots to correct: where no face was found\n"
            "  (no .pts written) and where the fit disagrees with the landmarks (fmtrain's\n"
            "  suspect-label check). Existing .pts files are kept (and checked) unless --force.\n"
            "\n"
            "calibrate: learn where the predictor's points lie from the face model's own\n"
            "  landmark definitions: render FACE.fmf (random identities, poses, expressions,\n"
            "  backgrounds), detect, and fit the offset per landmark in a face-normalized\n"
            "  frame, as a function of the predicted shape (tools/fmsetup/calibrate.h); write\n"
            "  it to CAL.txt for label --calibration. Never rendered from the user's images.\n"
            "\n"
            "label options:\n"
            "  --calibration CAL move the predictor's points to the face model's landmark\n"
            "                    definitions with a file of fmsetup calibrate (made with the\n"
            "                    same --map, and its --mirror/--boxes are used)\n"
            "  --force           replace existing .pts files too\n"
            "  --outlier X       suspect shots: residual > X times the median (default 3, as fmtrain)\n"
            "  --no-check        do not fit the setup afterwards\n"
            "  -q, --quiet       only the list of shots to correct\n"
            "options of both:\n"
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
            "                    (1-%d; default 1)\n"
            "calibrate options:\n"
            "  -o CAL.txt        the calibration file (required)\n"
            "  --size WxH        render size: the setup images' (default 320x240)\n"
            "  --focal F         focal length in pixels (default 0.95 * width, as fmsynth)\n"
            "  --distance CM     head distance (default 55, as fmsynth setup)\n"
            "  --lighting L,L..  fmsynth lighting presets, one per view at random (default\n"
            "                    office,outdoor,dim; give the setup's if it is known)\n"
            "  --renders N       views rendered (default 600)\n"
            "  --components P    at most P shape components (default 32, up to 32)\n"
            "  --seed S          the views' random seed (default 1)\n"
            "  -h, --help        this help\n"
            "\n"
            "Exit status: 0 every shot has landmarks (suspect shots are listed, not errors),\n"
            "1 error (message on stderr), 2 bad usage, 3 no face found in some shots (listed;\n"
            "label them by hand or remove them from manifest.tsv before fmtrain).\n",
            FMD_MAX_BOXES);
}

/* The --map file into *m for a model of n landmarks. 0, or -1 with a
 * message naming FILE:LINE. */
static int read_map(const char *path, int n, fmc_map *m)
{
    FILE *f = fopen(path, "r");
    if (!f) {
        fprintf(stderr, "fmsetup: --map %s: %s\n", path, strerror(errno));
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
            fprintf(stderr, "fmsetup: %s:%d: expected 'MODEL IBUG [IBUG_B]'\n", path, ln);
            rc = -1;
        } else if (k < 0 || k >= n) {
            fprintf(stderr, "fmsetup: %s:%d: model landmark %d: the face model has %d (0-%d)\n",
                    path, ln, k, n, n - 1);
            rc = -1;
        } else if (a < 0 || a >= FMD_N_POINTS || b < -1 || b >= FMD_N_POINTS) {
            fprintf(stderr, "fmsetup: %s:%d: iBUG points are 0-%d\n", path, ln,
                    FMD_N_POINTS - 1);
            rc = -1;
        } else if (m->a[k] >= 0) {
            fprintf(stderr, "fmsetup: %s:%d: model landmark %d is mapped twice\n", path, ln, k);
            rc = -1;
        } else {
            m->a[k] = a;
            m->b[k] = b;
        }
    }
    if (ferror(f)) {
        fprintf(stderr, "fmsetup: --map %s: read error\n", path);
        rc = -1;
    }
    fclose(f);
    for (int k = 0; rc == 0 && k < n; k++)
        if (m->a[k] < 0) {
            fprintf(stderr, "fmsetup: %s: model landmark %d is not mapped (every one of the face "
                            "model's %d landmarks needs a line)\n",
                    path, k, n);
            rc = -1;
        }
    return rc;
}

static int file_exists(const char *path)
{
    struct stat sb;
    return stat(path, &sb) == 0;
}

typedef struct label_opts {
    const char *dir, *map_path, *predictor, *calibration;
    int force, check, quiet;
    int mirror, boxes; /* fmd_set_refine's; -1: not given (the calibration's, else 0 and 1) */
    double outlier;
} label_opts;

/* Detect and place (or keep) every shot's landmarks: kind[i] per shot, the
 * landmarks in s->shots[i].landmarks (through cal when not NULL). 0, or 1
 * with a message. */
static int place_all(const label_opts *o, fmio_setup *s, const fmc_map *map,
                     const fmc_calibration *cal, fmd_detector *det, int *kind, int *width,
                     int *height)
{
    char err[1024];
    for (int i = 0; i < s->n_shots; i++) {
        fmio_shot *sh = &s->shots[i];
        fmio_image img;
        if (fmio_setup_load_image(s, i, FMIO_GRAY, &img, err, sizeof err) != FM_OK) {
            fprintf(stderr, "fmsetup: %s\n", err);
            return 1;
        }
        if (i == 0) {
            *width = img.width;
            *height = img.height;
        } else if (img.width != *width || img.height != *height) {
            fprintf(stderr, "fmsetup: %s: %dx%d, but %s is %dx%d (all setup images must have one "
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
                fprintf(stderr, "fmsetup: %s (an existing .pts: fix it, or --force to replace "
                                "it)\n",
                        err);
                return 1;
            }
            kind[i] = SHOT_KEPT;
            if (!o->quiet)
                printf("%s: kept %s\n", sh->image, sh->pts_path);
            continue;
        }
        fm_image fi;
        fmd_face face;
        int found = 0;
        fm_status st = fmio_image_as_fm(&img, &fi);
        if (st == FM_OK)
            st = fmd_find(det, &fi, FMD_UPSAMPLE_BELOW, &face, &found, err, sizeof err);
        fmio_image_free(&img);
        if (st != FM_OK) {
            fprintf(stderr, "fmsetup: %s: %s\n", sh->image_path, err);
            return 1;
        }
        if (!found) {
            kind[i] = SHOT_NO_FACE;
            if (!o->quiet)
                printf("%s: no face found\n", sh->image);
            continue;
        }
        if (!(sh->landmarks = malloc(sizeof(float) * 2 * (size_t)map->n))) {
            fprintf(stderr, "fmsetup: out of memory\n");
            return 1;
        }
        fmc_map_apply(map, face.pts, sh->landmarks);
        /* A shape the calibration cannot align (degenerate) keeps its points. */
        if (cal)
            fmc_apply(cal, sh->landmarks, sh->landmarks);
        if (fmio_pts_write(sh->pts_path, sh->landmarks, map->n, err, sizeof err) != FM_OK) {
            fprintf(stderr, "fmsetup: %s\n", err);
            return 1;
        }
        kind[i] = SHOT_PLACED;
        if (!o->quiet)
            printf("%s: placed %d landmarks (face box %.0f,%.0f %.0fx%.0f, detector score "
                   "%.2f)\n",
                   sh->image, map->n, (double)face.box[0], (double)face.box[1],
                   (double)face.box[2], (double)face.box[3], (double)face.score);
    }
    s->n_points = map->n;
    return 0;
}

/* fmtrain's fit and suspect-label check on the shots that have landmarks;
 * marks the suspects in *suspect. 0, or 1 with a message. */
static int check_fit(const label_opts *o, const fmio_setup *s, const fmf_face *face,
                     const int *kind, int width, int height, int *suspect)
{
    char err[1024];
    int *idx = malloc(sizeof(int) * (size_t)s->n_shots);
    int *bad = malloc(sizeof(int) * (size_t)s->n_shots);
    if (!idx || !bad) {
        free(idx);
        free(bad);
        fprintf(stderr, "fmsetup: out of memory\n");
        return 1;
    }
    int n = 0;
    for (int i = 0; i < s->n_shots; i++)
        if (kind[i] != SHOT_NO_FACE)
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
            fprintf(stderr, "fmsetup: %s\n", err);
            rc = 1;
        } else {
            if (!o->quiet)
                printf("fit: %d shots, focal %.1f px, mean residual %.3f px\n", n,
                       (double)r.focal, (double)r.mean_res);
            int nb = fmio_setup_report_suspects(o->quiet ? stderr : stdout, s, idx, &r,
                                                (float)o->outlier, bad);
            for (int k = 0; k < nb; k++)
                suspect[bad[k]] = 1;
        }
        fmt_fit_result_free(&r);
    }
    free(idx);
    free(bad);
    return rc;
}

/* The model's landmarks from the predictor's points: the --map file, or
 * the identity for a model whose landmarks are iBUG's 68. 0, or -1 with a
 * message. */
static int face_map(const char *model_path, const fmf_face *face, const char *map_path,
                    fmc_map *map)
{
    if (face->n_landmarks < 1 || face->n_landmarks > FM_MAX_LANDMARKS) {
        fprintf(stderr, "fmsetup: %s: %d landmarks (1-%d supported)\n", model_path,
                (int)face->n_landmarks, FM_MAX_LANDMARKS);
        return -1;
    }
    if (map_path)
        return read_map(map_path, (int)face->n_landmarks, map);
    if (face->ibug68 && face->n_landmarks == FMD_N_POINTS) {
        map->n = FMD_N_POINTS;
        for (int k = 0; k < FMD_N_POINTS; k++) {
            map->a[k] = k;
            map->b[k] = -1;
        }
        return 0;
    }
    fprintf(stderr, "fmsetup: %s: its %d landmarks are not iBUG's 68 (the points the "
                    "predictor places): give --map FILE\n",
            model_path, (int)face->n_landmarks);
    return -1;
}

/* The detector with its point averaging. 0, or -1 with a message. */
static int open_detector(const char *predictor, int mirror, int boxes, fmd_detector **det)
{
    char err[1024];
    if (fmd_open(predictor, det, err, sizeof err) != FM_OK) {
        fprintf(stderr, "fmsetup: %s\n", err);
        return -1;
    }
    if (fmd_set_refine(*det, mirror, boxes) != FM_OK) {
        fprintf(stderr, "fmsetup: --mirror %d --boxes %d: not supported\n", mirror, boxes);
        return -1;
    }
    return 0;
}

static int label(const label_opts *o)
{
    char err[1024];
    fmio_setup s;
    fmf_face face;
    fmf_face_init(&face);
    if (fmio_setup_read_flags(o->dir, FMIO_SETUP_NO_LANDMARKS, &s, err, sizeof err) != FM_OK) {
        fprintf(stderr, "fmsetup: %s\n", err);
        return 1;
    }
    int rc = 1;
    fmd_detector *det = NULL;
    int *kind = calloc((size_t)s.n_shots, sizeof *kind);
    int *suspect = calloc((size_t)s.n_shots, sizeof *suspect);
    static fmc_map map;
    fmc_calibration cal;
    fmc_init(&cal);
    if (!kind || !suspect) {
        fprintf(stderr, "fmsetup: out of memory\n");
        goto out;
    }
    if (fmf_face_read(&face, s.model_path, err, sizeof err) != FM_OK) {
        fprintf(stderr, "fmsetup: %s\n", err);
        goto out;
    }
    if (face_map(s.model_path, &face, o->map_path, &map))
        goto out;
    if (o->calibration && fmc_read(o->calibration, map.n, &cal, err, sizeof err) != FM_OK) {
        fprintf(stderr, "fmsetup: --calibration %s\n", err);
        goto out;
    }
    int mirror = o->mirror >= 0 ? o->mirror : o->calibration ? cal.mirror : 0;
    int boxes = o->boxes >= 0 ? o->boxes : o->calibration ? cal.boxes : 1;
    if (o->calibration && (mirror != cal.mirror || boxes != cal.boxes)) {
        fprintf(stderr, "fmsetup: --calibration %s was learned with --mirror %d --boxes %d: "
                        "label with those (or calibrate again)\n",
                o->calibration, cal.mirror, cal.boxes);
        goto out;
    }
    if (open_detector(o->predictor, mirror, boxes, &det))
        goto out;
    int width = 0, height = 0;
    if (place_all(o, &s, &map, o->calibration ? &cal : NULL, det, kind, &width, &height))
        goto out;
    if (o->check && check_fit(o, &s, &face, kind, width, height, suspect))
        goto out;
    int n_placed = 0, n_kept = 0, n_none = 0, n_fix = 0;
    for (int i = 0; i < s.n_shots; i++) {
        n_placed += kind[i] == SHOT_PLACED;
        n_kept += kind[i] == SHOT_KEPT;
        n_none += kind[i] == SHOT_NO_FACE;
        n_fix += kind[i] == SHOT_NO_FACE || suspect[i];
    }
    if (!o->quiet)
        printf("%d shots: %d placed, %d kept, %d without a face\n", s.n_shots, n_placed, n_kept,
               n_none);
    if (n_fix == 0) {
        printf("to correct: none\n");
    } else {
        printf("to correct:");
        for (int i = 0; i < s.n_shots; i++)
            if (kind[i] == SHOT_NO_FACE || suspect[i])
                printf(" %s (%s)", s.shots[i].image,
                       kind[i] == SHOT_NO_FACE ? "no face found" : "suspect");
        printf("\n");
    }
    rc = n_none ? 3 : 0;
out:
    fmd_close(det);
    fmc_free(&cal);
    free(kind);
    free(suspect);
    fmf_face_free(&face);
    fmio_setup_free(&s);
    return rc;
}

typedef struct calib_opts {
    const char *face_path, *out, *map_path, *predictor;
    fmc_render_opts r;
    int max_comp, quiet, mirror, boxes;
} calib_opts;

/* fmsetup calibrate: renders, detection, the fit of the calibration, the
 * file. 0 or 1 (message on stderr). */
static int calibrate(const calib_opts *o)
{
    char err[1024];
    fmf_face face;
    fmf_face_init(&face);
    static fmc_map map;
    fmd_detector *det = NULL;
    fmc_calibration cal;
    fmc_init(&cal);
    float *dets = NULL, *truth = NULL;
    int rc = 1;
    if (fmf_face_read(&face, o->face_path, err, sizeof err) != FM_OK) {
        fprintf(stderr, "fmsetup: %s\n", err);
        goto out;
    }
    if (face_map(o->face_path, &face, o->map_path, &map))
        goto out;
    if (face.n_tris <= 0) {
        fprintf(stderr, "fmsetup: %s: the face model has no mesh to render\n", o->face_path);
        goto out;
    }
    if (open_detector(o->predictor, o->mirror, o->boxes, &det))
        goto out;
    size_t per = (size_t)o->r.n_renders * 2 * (size_t)map.n;
    dets = malloc(sizeof *dets * per);
    truth = malloc(sizeof *truth * per);
    if (!dets || !truth) {
        fprintf(stderr, "fmsetup: out of memory\n");
        goto out;
    }
    int kept = 0;
    if (fmc_render_samples(&face, &map, det, &o->r, o->quiet, dets, truth, &kept, err,
                           sizeof err) != FM_OK) {
        fprintf(stderr, "fmsetup: %s\n", err);
        goto out;
    }
    double held[FMC_MAX_COMPONENTS + 1], raw = 0;
    if (kept < 8) {
        fprintf(stderr, "fmsetup: the face was found in %d of %d views (8 needed)\n", kept,
                o->r.n_renders);
        goto out;
    }
    int max_comp = o->max_comp < kept / 8 ? o->max_comp : kept / 8;
    if (fmc_learn(dets, truth, kept, map.n, max_comp, &cal, held, &raw, err, sizeof err) !=
        FM_OK) {
        fprintf(stderr, "fmsetup: %s\n", err);
        goto out;
    }
    cal.mirror = o->mirror;
    cal.boxes = o->boxes;
    char note[512];
    snprintf(note, sizeof note,
             "%s, %d of %d views (%dx%d, seed %llu): %.2f px raw, %.2f px held out "
             "calibrated",
             o->face_path, kept, o->r.n_renders, o->r.width, o->r.height, o->r.seed, raw,
             cal.held_px);
    if (fmc_write(o->out, &cal, note, err, sizeof err) != FM_OK) {
        fprintf(stderr, "fmsetup: %s\n", err);
        goto out;
    }
    if (!o->quiet) {
        printf("held-out mean point error by shape components:");
        for (int p = 0; p <= max_comp; p++)
            printf(" %d: %.3f", p, held[p]);
        printf(" px\n");
    }
    printf("calibration: %d of %d views, predictor %.2f px from the model's landmarks, "
           "calibrated %.2f px (held out, %d components, products of %d); wrote %s\n",
           kept, o->r.n_renders, raw, cal.held_px, cal.n_comp, cal.n_quad, o->out);
    rc = 0;
out:
    free(dets);
    free(truth);
    fmc_free(&cal);
    fmd_close(det);
    fmf_face_free(&face);
    return rc;
}

/* A command line's operand a (not an option) into *slot, which takes one.
 * 0, or 2 (bad usage) with a message. */
static int operand(const char *a, const char **slot)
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

/* --lighting NAME,NAME,...: fmsynth's presets into r. 0, or -1 with a
 * message. */
static int parse_lightings(const char *list, fmc_render_opts *r)
{
    r->n_lightings = 0;
    const char *p = list;
    for (;;) {
        size_t len = strcspn(p, ",");
        char name[FMR_NAME_MAX];
        if (len == 0 || len >= sizeof name || r->n_lightings == FMC_MAX_LIGHTINGS) {
            fprintf(stderr, "fmsetup: --lighting %s: expected up to %d preset names, comma "
                            "separated\n",
                    list, FMC_MAX_LIGHTINGS);
            return -1;
        }
        memcpy(name, p, len);
        name[len] = '\0';
        if (fmr_lighting_preset(name, &r->lightings[r->n_lightings]) != FM_OK) {
            fprintf(stderr, "fmsetup: --lighting: unknown lighting '%s' (fmsynth's presets:",
                    name);
            for (int i = 0; fmr_lighting_names[i]; i++)
                fprintf(stderr, " %s", fmr_lighting_names[i]);
            fprintf(stderr, ")\n");
            return -1;
        }
        r->n_lightings++;
        if (!p[len])
            return 0;
        p += len + 1;
    }
}

/* fmsetup calibrate's command line. */
static int calibrate_main(int argc, char **argv)
{
    calib_opts o;
    memset(&o, 0, sizeof o);
    o.r.width = 320;
    o.r.height = 240;
    o.r.distance = 55;
    o.r.n_renders = 600;
    o.r.seed = 1;
    o.max_comp = FMC_MAX_COMPONENTS;
    o.boxes = 1;
    const char *lightings = "office,outdoor,dim";
    for (int i = 2; i < argc; i++) {
        const char *a = argv[i];
        double v;
        if (!strcmp(a, "-h") || !strcmp(a, "--help")) {
            usage(stdout);
            return 0;
        } else if (!strcmp(a, "-q") || !strcmp(a, "--quiet")) {
            o.quiet = 1;
        } else if (!strcmp(a, "--mirror")) {
            o.mirror = 1;
        } else if (!strcmp(a, "-o") || !strcmp(a, "--map") || !strcmp(a, "--predictor") ||
                   !strcmp(a, "--renders") || !strcmp(a, "--size") || !strcmp(a, "--focal") ||
                   !strcmp(a, "--distance") || !strcmp(a, "--seed") ||
                   !strcmp(a, "--components") || !strcmp(a, "--lighting") ||
                   !strcmp(a, "--boxes")) {
            if (i + 1 >= argc) {
                fprintf(stderr, "fmsetup: %s needs a value (see --help)\n", a);
                return 2;
            }
            const char *s = argv[++i];
            float wh[2];
            if (!strcmp(a, "-o")) {
                o.out = s;
            } else if (!strcmp(a, "--map")) {
                o.map_path = s;
            } else if (!strcmp(a, "--predictor")) {
                o.predictor = s;
            } else if (!strcmp(a, "--lighting")) {
                lightings = s;
            } else if (!strcmp(a, "--boxes")) {
                if (!fmio_parse_option("fmsetup", a, s, 1, FMD_MAX_BOXES, &v))
                    return 2;
                o.boxes = (int)v;
            } else if (!strcmp(a, "--size")) {
                if (!fmio_parse_floats(s, 2, wh, 'x') || wh[0] < 16 || wh[1] < 16 ||
                    wh[0] > 4096 || wh[1] > 4096 || wh[0] != (int)wh[0] || wh[1] != (int)wh[1]) {
                    fprintf(stderr, "fmsetup: --size %s: expected WxH, 16-4096 each\n", s);
                    return 2;
                }
                o.r.width = (int)wh[0];
                o.r.height = (int)wh[1];
            } else if (!strcmp(a, "--renders")) {
                if (!fmio_parse_option("fmsetup", a, s, 8, 100000, &v))
                    return 2;
                o.r.n_renders = (int)v;
            } else if (!strcmp(a, "--focal")) {
                if (!fmio_parse_option("fmsetup", a, s, 1, 1e6, &v))
                    return 2;
                o.r.focal = (float)v;
            } else if (!strcmp(a, "--distance")) {
                if (!fmio_parse_option("fmsetup", a, s, 5, 1000, &v))
                    return 2;
                o.r.distance = (float)v;
            } else if (!strcmp(a, "--seed")) {
                if (!fmio_parse_option("fmsetup", a, s, 0, 4294967295.0, &v))
                    return 2;
                o.r.seed = (unsigned long long)v;
            } else {
                if (!fmio_parse_option("fmsetup", a, s, 0, FMC_MAX_COMPONENTS, &v))
                    return 2;
                o.max_comp = (int)v;
            }
        } else if (operand(a, &o.face_path)) {
            return 2;
        }
    }
    if (!o.face_path || !o.out) {
        fprintf(stderr, "fmsetup: calibrate needs FACE.fmf and -o CAL.txt (see --help)\n");
        return 2;
    }
    if (parse_lightings(lightings, &o.r))
        return 2;
    return calibrate(&o);
}

int main(int argc, char **argv)
{
    if (fmio_version_option(argc, argv, "fmsetup"))
        return 0;
    if (argc >= 2 && (!strcmp(argv[1], "-h") || !strcmp(argv[1], "--help"))) {
        usage(stdout);
        return 0;
    }
    if (argc >= 2 && !strcmp(argv[1], "calibrate"))
        return calibrate_main(argc, argv);
    if (argc < 2 || strcmp(argv[1], "label") != 0) {
        if (argc >= 2)
            fprintf(stderr, "fmsetup: unknown command '%s'\n", argv[1]);
        usage(stderr);
        return 2;
    }
    label_opts o = {NULL, NULL, NULL, NULL, 0, 1, 0, -1, -1, 3.0};
    for (int i = 2; i < argc; i++) {
        const char *a = argv[i];
        if (!strcmp(a, "-h") || !strcmp(a, "--help")) {
            usage(stdout);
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
        } else if (operand(a, &o.dir)) {
            return 2;
        }
    }
    if (!o.dir) {
        usage(stderr);
        return 2;
    }
    return label(&o);
}
