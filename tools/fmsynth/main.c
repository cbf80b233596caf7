/*
 * fmsynth - rendered setup images and test videos with exact ground truth
 * (docs/fmsynth.md).
 *
 *   fmsynth setup --model M --out DIR [options]
 *   fmsynth video --model M --out FILE.y4m --gt FILE.csv --frames N [options]
 */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "face/face.h"
#include "io/image.h"
#include "io/motion_csv.h"
#include "io/number.h"
#include "io/outfile.h"
#include "io/setup.h"
#include "io/version.h"
#include "io/video.h"
#include "render/render.h"
#include "synth.h"

#define ERR_MAX 512
#define MAX_LIGHTINGS 16
/* how far (cm) from a silhouette landmark's surface point its outline point may
 * be: the radius the fit slides within (docs/fitting.md) */
#define SYN_CONTOUR_RADIUS 2.0f

typedef struct options {
    const char *cmd;
    const char *model, *out, *gt;
    const char *visibility; /* video: per-frame landmark visibility CSV (NULL: none) */
    const char *lighting; /* comma-separated */
    float landmark_noise;
    uint64_t seed;
    uint64_t identity_seed; /* default: seed */
    int identity_seed_given;
    int width, height;
    int gray, color;
    int contour_truth; /* silhouette landmarks on the face's outline (fmr_project_contour) */
    const char *format; /* setup image extension: png, jpg, pgm/ppm */
    float focal; /* 0 = default */
    int identity_random;
    int frames;
    double fps;
    int motion;
    int background;
    float distance; /* cm, setup shots */
    int threads;    /* image-saving threads, 0 = one per CPU */
} options;

static void usage(FILE *f)
{
    fprintf(f,
            "usage: fmsynth setup --model M --out DIR [options]\n"
            "       fmsynth video --model M --out FILE.y4m --gt FILE.csv --frames N [options]\n"
            "       fmsynth gallery --model M --out DIR [--seed S]\n"
            "       fmsynth --version\n"
            "\n"
            "Render a face model (an fmface .fmf file) with OSMesa, with exact ground truth.\n"
            "\n"
            "setup: the 60-shot setup protocol (15 neutral head rotations, 15 expressions at\n"
            "  3 head angles) as a setup directory (setup.ini, manifest.tsv, PNG + .pts per\n"
            "  shot, a copy of the model as model.fmf) plus the truth: DIR/truth.csv (the\n"
            "  motion and noise-free landmarks of each manifest row) and DIR/truth.txt\n"
            "  (focal, size, identity weights), DIR/visibility.csv (which landmarks each\n"
            "  image shows).\n"
            "  --lighting L1,L2,..  render every shot under each lighting (default office)\n"
            "  --landmark-noise PX  Gaussian noise (sigma, pixels) on the written .pts (0)\n"
            "  --gray               write gray images (default colour)\n"
            "  --format F           png (default), jpg (quality 90: faster, lossy) or pnm\n"
            "                       (PGM/PPM: fastest, large)\n"
            "  --distance CM        head distance from the camera (55)\n"
            "  --threads N          threads compressing the PNGs (0 = one per CPU)\n"
            "\n"
            "video: a smooth co-articulated performance as Y4M, truth as CSV with columns\n"
            "  frame,time_s,tx,ty,tz,qw,qx,qy,qz,<expression names>,x0,y0,x1,y1,...\n"
            "  and a side file GT.txt (GT.csv with .txt: focal, identity weights, settings)\n"
            "  --frames N           number of frames (required)\n"
            "  --motion M           talk (default), free, extreme, or sweep (talk with the\n"
            "                       yaw 0, +25, 0, -25, 0 degrees over the video)\n"
            "  --lighting NAME      one lighting preset (default office)\n"

            "  --fps F              frames per second, an integer 1..240 (default 30)\n"
            "  --color, --colour    C420jpeg colour Y4M (default gray Cmono)\n"
            "  --visibility FILE    also write which landmarks each frame shows (CSV:\n"
            "                       frame,v0,v1,...; 1 visible, 0 hidden or outside)\n"
            "\n"
            "gallery: four small PNG contact sheets of the model (lighting presets, setup\n"
            "  shots with their landmarks, backgrounds, the key-colour pass) in DIR.\n"
            "\n"
            "common:\n"
            "  --seed S             random seed (default 1); the same seed gives the same bytes\n"
            "  --contour-truth      the landmarks flagged silhouette (the jaw line) on the\n"
            "                       face's outline, as a labeller clicks them (default: fixed\n"
            "                       surface points)\n"
            "  --size WxH           image size (default 640x480)\n"
            "  --focal F            focal length in pixels (default 0.95 * width)\n"
            "  --identity I         random (default) or zero identity weights\n"
            "  --identity-seed S    seed of the random identity (default: --seed), so a\n"
            "                       setup and a video of one person may differ in --seed\n"
            "  --background B       plain, textured or cluttered; setup also mixed (its\n"
            "                       default: each shot on its own background, so a model\n"
            "                       does not learn one); video default textured\n"
            "\n"
            "lighting presets: office, outdoor, dim (the paper's setup environments), side,\n"
            "  backlight, warm_dim, sun_harsh (unseen lightings for tests).\n");
}

static int parse_args(int argc, char **argv, options *o)
{
    memset(o, 0, sizeof *o);
    o->seed = 1;
    o->width = 640;
    o->height = 480;
    o->identity_random = 1;
    o->fps = 30;
    o->motion = SYN_MOTION_TALK;
    o->background = -1; /* setup: mixed, video: textured */
    o->distance = 55;
    o->lighting = "office";
    o->format = "png";
    if (argc < 2) {
        usage(stderr);
        return 0;
    }
    o->cmd = argv[1];
    if (!strcmp(o->cmd, "--help") || !strcmp(o->cmd, "-h")) {
        usage(stdout);
        exit(0);
    }
    if (strcmp(o->cmd, "setup") && strcmp(o->cmd, "video") && strcmp(o->cmd, "gallery")) {
        fprintf(stderr, "fmsynth: unknown command '%s' (want setup, video or gallery; see --help)\n",
                o->cmd);
        return 0;
    }
    for (int i = 2; i < argc; i++) {
        const char *a = argv[i];
        if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
            usage(stdout);
            exit(0);
        }
        if (!strcmp(a, "--gray")) {
            o->gray = 1;
            continue;
        }
        if (!strcmp(a, "--color") || !strcmp(a, "--colour")) {
            o->color = 1;
            continue;
        }
        if (!strcmp(a, "--contour-truth")) {
            o->contour_truth = 1;
            continue;
        }
        if (i + 1 >= argc) {
            fprintf(stderr, "fmsynth: %s needs a value (or is unknown; see --help)\n", a);
            return 0;
        }
        const char *v = argv[++i];
        double d;
        if (!strcmp(a, "--model"))
            o->model = v;
        else if (!strcmp(a, "--out"))
            o->out = v;
        else if (!strcmp(a, "--gt"))
            o->gt = v;
        else if (!strcmp(a, "--lighting"))
            o->lighting = v;
        else if (!strcmp(a, "--visibility"))
            o->visibility = v;
        else if (!strcmp(a, "--landmark-noise")) {
            if (!fmio_parse_option("fmsynth", a, v, 0, 100, &d))
                return 0;
            o->landmark_noise = (float)d;
        } else if (!strcmp(a, "--seed")) {
            if (!fmio_parse_option("fmsynth", a, v, 0, 4294967295.0, &d) || d != floor(d)) {
                fprintf(stderr, "fmsynth: --seed: want an integer in [0, 4294967295]\n");
                return 0;
            }
            o->seed = (uint64_t)d;
        } else if (!strcmp(a, "--identity-seed")) {
            if (!fmio_parse_option("fmsynth", a, v, 0, 4294967295.0, &d) || d != floor(d)) {
                fprintf(stderr, "fmsynth: --identity-seed: want an integer in [0, 4294967295]\n");
                return 0;
            }
            o->identity_seed = (uint64_t)d;
            o->identity_seed_given = 1;
        } else if (!strcmp(a, "--size")) {
            int w, h;
            char c;
            if (sscanf(v, "%dx%d%c", &w, &h, &c) != 2 || w < 16 || h < 16 || w > 4096 || h > 4096) {
                fprintf(stderr, "fmsynth: --size: bad value '%s' (want WxH, 16..4096)\n", v);
                return 0;
            }
            o->width = w;
            o->height = h;
        } else if (!strcmp(a, "--focal")) {
            if (!fmio_parse_option("fmsynth", a, v, 1, 1e6, &d))
                return 0;
            o->focal = (float)d;
        } else if (!strcmp(a, "--format")) {
            if (!strcmp(v, "png") || !strcmp(v, "jpg"))
                o->format = v;
            else if (!strcmp(v, "pnm"))
                o->format = "pnm";
            else {
                fprintf(stderr, "fmsynth: --format: want png, jpg or pnm, not '%s'\n", v);
                return 0;
            }
        } else if (!strcmp(a, "--threads")) {
            if (!fmio_parse_option("fmsynth", a, v, 0, 8, &d) || d != floor(d))
                return 0;
            o->threads = (int)d;
        } else if (!strcmp(a, "--distance")) {
            if (!fmio_parse_option("fmsynth", a, v, 10, 1000, &d))
                return 0;
            o->distance = (float)d;
        } else if (!strcmp(a, "--identity")) {
            if (!strcmp(v, "random"))
                o->identity_random = 1;
            else if (!strcmp(v, "zero"))
                o->identity_random = 0;
            else {
                fprintf(stderr, "fmsynth: --identity: want random or zero, not '%s'\n", v);
                return 0;
            }
        } else if (!strcmp(a, "--frames")) {
            if (!fmio_parse_option("fmsynth", a, v, 1, 1e7, &d) || d != floor(d)) {
                fprintf(stderr, "fmsynth: --frames: want an integer >= 1\n");
                return 0;
            }
            o->frames = (int)d;
        } else if (!strcmp(a, "--fps")) {
            if (!fmio_parse_option("fmsynth", a, v, 1, 240, &d) || d != floor(d))
                return 0;
            o->fps = d;
        } else if (!strcmp(a, "--motion")) {
            o->motion = syn_motion_parse(v);
            if (o->motion < 0) {
                fprintf(stderr, "fmsynth: --motion: want talk, free, extreme or sweep, not '%s'\n", v);
                return 0;
            }
        } else if (!strcmp(a, "--background")) {
            o->background = !strcmp(v, "mixed") ? SYN_BG_MIXED : fmr_background_parse(v);
            if (o->background < 0) {
                fprintf(stderr,
                        "fmsynth: --background: want plain, textured, cluttered or mixed, not '%s'\n",
                        v);
                return 0;
            }
        } else {
            fprintf(stderr, "fmsynth: unknown option '%s' (see --help)\n", a);
            return 0;
        }
    }
    if (!o->model || !o->out) {
        fprintf(stderr, "fmsynth %s: --model and --out are required (see --help)\n", o->cmd);
        return 0;
    }
    if (!strcmp(o->cmd, "video") && (!o->gt || o->frames <= 0)) {
        fprintf(stderr, "fmsynth video: --gt FILE.csv and --frames N are required\n");
        return 0;
    }
    if (o->focal <= 0)
        o->focal = 0.95f * (float)o->width;
    if (o->background < 0)
        o->background = !strcmp(o->cmd, "setup") ? SYN_BG_MIXED : FMR_BG_TEXTURED;
    if (o->background == SYN_BG_MIXED && strcmp(o->cmd, "setup")) {
        fprintf(stderr, "fmsynth %s: --background mixed is for setup only (one background per "
                        "shot); a video wants plain, textured or cluttered\n",
                o->cmd);
        return 0;
    }
    if (!o->identity_seed_given)
        o->identity_seed = o->seed;
    return 1;
}

/* Split the comma-separated lighting list into presets. */
static int parse_lightings(const char *list, fmr_lighting *out, int max)
{
    int n = 0;
    const char *p = list;
    while (*p) {
        const char *q = strchr(p, ',');
        size_t len = q ? (size_t)(q - p) : strlen(p);
        char name[FMR_NAME_MAX];
        if (len == 0 || len >= sizeof name) {
            fprintf(stderr, "fmsynth: --lighting: bad list '%s'\n", list);
            return 0;
        }
        memcpy(name, p, len);
        name[len] = 0;
        if (n >= max) {
            if (max == 1)
                fprintf(stderr, "fmsynth video: --lighting takes one preset name, not a list\n");
            else
                fprintf(stderr, "fmsynth: --lighting: at most %d names\n", max);
            return 0;
        }
        for (int i = 0; i < n; i++)
            if (!strcmp(out[i].name, name)) {
                fprintf(stderr, "fmsynth: --lighting: '%s' given twice\n", name);
                return 0;
            }
        if (fmr_lighting_preset(name, &out[n]) != FM_OK) {
            fprintf(stderr, "fmsynth: --lighting: unknown preset '%s' (known:", name);
            for (int i = 0; fmr_lighting_names[i]; i++)
                fprintf(stderr, " %s", fmr_lighting_names[i]);
            fprintf(stderr, ")\n");
            return 0;
        }
        n++;
        p += len;
        if (*p == ',')
            p++;
    }
    if (n == 0)
        fprintf(stderr, "fmsynth: --lighting: empty list\n");
    return n;
}

static int copy_file(const char *src, const char *dst)
{
    FILE *in = fopen(src, "rb");
    if (!in) {
        fprintf(stderr, "fmsynth: %s: cannot open: %s\n", src, strerror(errno));
        return 0;
    }
    char err[ERR_MAX];
    fmio_out *out;
    if (fmio_out_open(dst, 0, &out, err, sizeof err) != FM_OK) {
        fprintf(stderr, "fmsynth: %s\n", err);
        fclose(in);
        return 0;
    }
    char buf[1 << 16];
    size_t n;
    while ((n = fread(buf, 1, sizeof buf, in)) > 0)
        fwrite(buf, 1, n, fmio_out_file(out));
    int ok = !ferror(in);
    fclose(in);
    if (!ok) {
        fprintf(stderr, "fmsynth: %s: read error\n", src);
        fmio_out_discard(out);
    } else if (fmio_out_commit(out, err, sizeof err) != FM_OK) {
        fprintf(stderr, "fmsynth: %s\n", err);
        ok = 0;
    }
    return ok;
}

static void fill_motion(const fmf_face *face, const float *x, fm_motion *m)
{
    memset(m, 0, sizeof *m);
    m->n_expr = face->n_expr;
    memcpy(m->expr, x, (size_t)face->n_expr * sizeof(float));
    memcpy(m->rot, x + face->n_expr, 4 * sizeof(float));
    memcpy(m->trans, x + face->n_expr + 4, 3 * sizeof(float));
}

static void view_from_motion(const fmf_face *face, const float *x, const float *w_id, float focal,
                             fmr_view *v)
{
    v->focal = focal;
    v->w_id = w_id;
    v->w_ex = x;
    memcpy(v->rot, x + face->n_expr, 4 * sizeof(float));
    memcpy(v->trans, x + face->n_expr + 4, 3 * sizeof(float));
}

/* A per-shot jitter of the nominal pose: a real user never hits the angles
 * exactly. +-2 degrees and +-1 cm, deterministic for (seed, shot). */
static void shot_motion(const fmf_face *face, const syn_shot_def *d, int shot, uint64_t seed,
                        float distance, float *x)
{
    fmr_rng g;
    fmr_rng_seed(&g, seed * 1000003ull + (uint64_t)shot);
    float j[6];
    for (int i = 0; i < 6; i++)
        j[i] = (float)(2 * fmr_rng_uniform(&g) - 1);
    /* Spread the fallbacks of one expression's three head angles. */
    int fb = fmio_protocol_fallback(shot);
    fmio_protocol_weights(face, d, fb, x);
    syn_ypr_to_quat(d->yaw + 2 * j[0], d->pitch + 2 * j[1], d->roll + 2 * j[2], x + face->n_expr);
    x[face->n_expr + 4] = j[3];
    x[face->n_expr + 5] = 1.5f + j[4]; /* the camera a little below the eyes */
    x[face->n_expr + 6] = -distance + 2 * j[5];
}

/* Commit a text output (outfile.h); 0 (and a message) on any error. NULL
 * is fine. */
static int close_text(fmio_out *o)
{
    char err[ERR_MAX];
    if (fmio_out_commit(o, err, sizeof err) == FM_OK)
        return 1;
    fprintf(stderr, "fmsynth: %s\n", err);
    return 0;
}

/* Open a text output (outfile.h); NULL (and a message) on error. */
static fmio_out *open_text(const char *path)
{
    char err[ERR_MAX];
    fmio_out *o;
    if (fmio_out_open(path, 0, &o, err, sizeof err) == FM_OK)
        return o;
    fprintf(stderr, "fmsynth: %s\n", err);
    return NULL;
}

/* The truth that is not per frame: camera, identity weights, settings.
 * video: also the motion, lighting, background and fps. */
static int write_truth_txt(const char *path, const options *o, const fmf_face *face,
                           const float *w_id, int n_rows, int video)
{
    fmio_out *out = open_text(path);
    if (!out)
        return 0;
    FILE *f = fmio_out_file(out);
    fprintf(f, "# fmsynth %s ground truth (docs/fmsynth.md)\n", video ? "video" : "setup");
    fprintf(f, "model = %s\n", o->model);
    fprintf(f, "focal = %.9g\nwidth = %d\nheight = %d\nseed = %llu\nidentity_seed = %llu\n",
            (double)o->focal, o->width, o->height, (unsigned long long)o->seed,
            (unsigned long long)o->identity_seed);
    static const char *const bgs[] = {"plain", "textured", "cluttered", "mixed"};
    if (video) {
        static const char *const motions[] = {"talk", "free", "extreme"};
        fprintf(f, "fps = %.9g\nmotion = %s\nlighting = %s\nbackground = %s\ncolor = %d\n", o->fps,
                motions[o->motion], o->lighting, bgs[o->background], o->color);
    } else {
        fprintf(f, "landmark_noise = %.9g\nlighting = %s\nbackground = %s\ndistance = %.9g\n",
                (double)o->landmark_noise, o->lighting, bgs[o->background], (double)o->distance);
        if (o->background == SYN_BG_MIXED) {
            fprintf(f, "shot_backgrounds =");
            for (int row = 0; row < n_rows; row++) {
                uint32_t bseed;
                fmr_background_kind k = syn_mixed_background(o->seed, row, &bseed);
                fprintf(f, " %s:%lu", bgs[k], (unsigned long)bseed);
            }
            fprintf(f, "\n");
        }
    }
    fprintf(f, "rows = %d\nn_id = %d\nidentity =", n_rows, face->n_id);
    for (int i = 0; i < face->n_id; i++)
        fprintf(f, " %.9g", (double)w_id[i]);
    fprintf(f, "\n");
    return close_text(out);
}

static fmio_out *open_visibility(const char *path, int n_landmarks)
{
    fmio_out *o = open_text(path);
    if (!o)
        return NULL;
    FILE *f = fmio_out_file(o);
    fprintf(f, "frame");
    for (int k = 0; k < n_landmarks; k++)
        fprintf(f, ",v%d", k);
    fputc('\n', f);
    return o;
}

static void write_visibility_row(FILE *f, long row, const uint8_t *vis, int n_landmarks)
{
    fprintf(f, "%ld", row);
    for (int k = 0; k < n_landmarks; k++)
        fprintf(f, ",%d", vis[k]);
    fputc('\n', f);
}


static const char **expr_name_list(const fmf_face *face)
{
    const char **names = malloc(((size_t)face->n_expr + 1) * sizeof *names);
    if (names)
        for (int j = 0; j < face->n_expr; j++)
            names[j] = face->expr_names[j];
    return names;
}

static int cmd_setup(const options *o, const fmf_face *face)
{
    char err[ERR_MAX];
    fmr_lighting lights[MAX_LIGHTINGS];
    int n_light = parse_lightings(o->lighting, lights, MAX_LIGHTINGS);
    if (n_light <= 0)
        return 1;
    if (face->n_landmarks <= 0) {
        fprintf(stderr,
                "fmsynth: %s: the model has no landmarks, and a setup needs them "
                "(import it with fmface --landmarks MAP)\n",
                o->model);
        return 1;
    }
    if (mkdir(o->out, 0777) != 0 && errno != EEXIST) {
        fprintf(stderr, "fmsynth: %s: cannot create directory: %s\n", o->out, strerror(errno));
        return 1;
    }
    int dim = face->n_expr + 7, nl = face->n_landmarks;
    int n_rows = SYN_SETUP_SHOTS * n_light;
    const syn_shot_def *proto = fmio_protocol();
    float *w_id = calloc((size_t)face->n_id + 1, sizeof *w_id);
    float *x = calloc((size_t)SYN_SETUP_SHOTS * (size_t)dim, sizeof *x);
    float *uv = calloc((size_t)n_rows * (size_t)nl * 2 + 1, sizeof *uv);
    fmio_shot *shots = calloc((size_t)n_rows, sizeof *shots);
    char (*names)[64] = calloc((size_t)n_rows, sizeof *names);
    const char **expr_names = expr_name_list(face);
    fmio_image im = {0}, gray = {0};
    fmr_renderer *r = NULL;
    fmio_csv_writer *csv = NULL;
    syn_saver *saver = syn_saver_new(o->threads);
    int rc = 1;
    size_t path_len = strlen(o->out) + 96;
    char *path = malloc(path_len), *vis_path = malloc(path_len);
    uint8_t *vis = malloc((size_t)nl + 1);
    fmio_out *vis_f = NULL;
    if (!w_id || !x || !uv || !shots || !names || !expr_names || !path || !vis_path || !vis ||
        !saver) {
        fprintf(stderr, "fmsynth: out of memory\n");
        goto done;
    }
    syn_identity(face, o->identity_random, o->identity_seed, w_id);
    if (fmio_image_alloc(&im, o->width, o->height, 3, err, sizeof err) != FM_OK ||
        fmr_create(&r, face, o->width, o->height, err, sizeof err) != FM_OK) {
        fprintf(stderr, "fmsynth: %s\n", err);
        goto done;
    }
    if (o->background != SYN_BG_MIXED)
        fmr_set_background(r, (fmr_background_kind)o->background, (uint32_t)o->seed);
    if (o->gray && fmio_image_alloc(&gray, o->width, o->height, 1, err, sizeof err) != FM_OK) {
        fprintf(stderr, "fmsynth: %s\n", err);
        goto done;
    }
    snprintf(path, path_len, "%s/truth.csv", o->out);
    if (fmio_csv_writer_open(path, FMIO_CSV_GT, face->n_expr, expr_names, nl, &csv, err,
                             sizeof err) != FM_OK) {
        fprintf(stderr, "fmsynth: %s\n", err);
        goto done;
    }
    snprintf(vis_path, path_len, "%s/visibility.csv", o->out);
    if (!(vis_f = open_visibility(vis_path, nl)))
        goto done;
    fmr_rng noise;
    fmr_rng_seed(&noise, o->seed ^ 0x9075ull);
    for (int s = 0; s < SYN_SETUP_SHOTS; s++)
        shot_motion(face, &proto[s], s, o->seed, o->distance, x + (size_t)s * (size_t)dim);
    for (int li = 0; li < n_light; li++)
        for (int s = 0; s < SYN_SETUP_SHOTS; s++) {
            int row = li * SYN_SETUP_SHOTS + s;
            const float *xs = x + (size_t)s * (size_t)dim;
            fmr_view v;
            view_from_motion(face, xs, w_id, o->focal, &v);
            uint32_t nseed = (uint32_t)(o->seed * 7919u + (uint64_t)row);
            if (o->background == SYN_BG_MIXED) {
                uint32_t bseed;
                fmr_background_kind kind = syn_mixed_background(o->seed, row, &bseed);
                fmr_set_background(r, kind, bseed);
            }
            if (fmr_render(r, &v, &lights[li], nseed, im.data) != FM_OK) {
                fprintf(stderr, "fmsynth: rendering shot %d failed\n", s);
                goto done;
            }
            const char *ext = strcmp(o->format, "pnm") ? o->format : (o->gray ? "pgm" : "ppm");
            snprintf(names[row], sizeof names[row], "shot%02d_%s_%s.%s", s, proto[s].label,
                     lights[li].name, ext);
            snprintf(path, path_len, "%s/%s", o->out, names[row]);
            if (o->gray)
                fmr_rgb_to_gray(im.data, (size_t)o->width * (size_t)o->height, gray.data);
            if (syn_saver_put(saver, path, o->gray ? &gray : &im, err, sizeof err) != FM_OK) {
                fprintf(stderr, "fmsynth: %s\n", err);
                goto done;
            }
            if (fmr_visibility(r, &v, vis) != FM_OK) {
                fprintf(stderr, "fmsynth: landmark visibility of shot %d failed\n", s);
                goto done;
            }
            write_visibility_row(fmio_out_file(vis_f), row, vis, nl);
            float *p = uv + (size_t)row * (size_t)nl * 2;
            fmr_project_landmarks(face, &v, o->width, o->height, p);
            if (o->contour_truth && fmr_project_contour(face, &v, o->width, o->height, SYN_CONTOUR_RADIUS, p) < 0) {
                fprintf(stderr, "fmsynth: out of memory\n");
                goto done;
            }
            fm_motion m;
            fill_motion(face, xs, &m);
            if (fmio_csv_writer_row(csv, row, 0.0, 1, 1.0f, &m, p, err, sizeof err) != FM_OK) {
                fprintf(stderr, "fmsynth: %s\n", err);
                goto done;
            }
            /* The labelled landmarks: the truth plus labelling noise. */
            float *lab = malloc((size_t)nl * 2 * sizeof *lab + 1);
            if (!lab) {
                fprintf(stderr, "fmsynth: out of memory\n");
                goto done;
            }
            for (int k = 0; k < 2 * nl; k++)
                lab[k] = p[k] + (o->landmark_noise > 0 ? o->landmark_noise * (float)fmr_rng_normal(&noise) : 0.0f);
            fmio_shot *sh = &shots[row];
            sh->image = names[row];
            sh->landmarks = lab;
            sh->lighting = lights[li].name;
            /* The requested expression (what the user was asked to show). */
            if (proto[s].n_terms == 0) {
                sh->prior = FMIO_PRIOR_NEUTRAL;
            } else {
                sh->prior = FMIO_PRIOR_WEIGHTS;
                sh->weights = calloc((size_t)face->n_expr + 1, sizeof *sh->weights);
                if (!sh->weights) {
                    fprintf(stderr, "fmsynth: out of memory\n");
                    goto done;
                }
                for (int j = 0; j < face->n_expr; j++)
                    if (xs[j] != 0.0f) {
                        sh->weights[sh->n_weights].name = face->expr_names[j];
                        sh->weights[sh->n_weights].weight = xs[j];
                        sh->n_weights++;
                    }
                if (sh->n_weights == 0) /* a model without expressions */
                    sh->prior = FMIO_PRIOR_NEUTRAL;
            }
            if ((row + 1) % 20 == 0 || row + 1 == n_rows)
                fprintf(stderr, "fmsynth setup: %d/%d shots\n", row + 1, n_rows);
        }
    int vis_ok = close_text(vis_f);
    vis_f = NULL;
    if (!vis_ok)
        goto done;
    fm_status sst = syn_saver_finish(saver, err, sizeof err);
    saver = NULL;
    if (sst != FM_OK) {
        fprintf(stderr, "fmsynth: %s\n", err);
        goto done;
    }
    if (fmio_csv_writer_close(csv, err, sizeof err) != FM_OK) {
        csv = NULL;
        fprintf(stderr, "fmsynth: %s\n", err);
        goto done;
    }
    csv = NULL;
    snprintf(path, path_len, "%s/model.fmf", o->out);
    if (!copy_file(o->model, path))
        goto done;
    fmio_setup su;
    memset(&su, 0, sizeof su);
    su.model = (char *)"model.fmf";
    su.focal = o->focal;
    su.n_points = nl;
    su.n_shots = n_rows;
    su.shots = shots;
    if (fmio_setup_write(o->out, &su, err, sizeof err) != FM_OK) {
        fprintf(stderr, "fmsynth: %s\n", err);
        goto done;
    }
    snprintf(path, path_len, "%s/truth.txt", o->out);
    if (!write_truth_txt(path, o, face, w_id, n_rows, 0))
        goto done;
    rc = 0;
done:
    fmio_out_discard(vis_f);
    if (saver)
        syn_saver_finish(saver, err, sizeof err);
    fmio_csv_writer_discard(csv);
    if (shots)
        for (int i = 0; i < n_rows; i++) {
            free(shots[i].landmarks);
            free(shots[i].weights);
        }
    fmio_image_free(&gray);
    fmio_image_free(&im);
    fmr_destroy(r);
    free(vis);
    free(vis_path);
    free(path);
    free(expr_names);
    free(names);
    free(shots);
    free(uv);
    free(x);
    free(w_id);
    return rc;
}

static int cmd_video(const options *o, const fmf_face *face)
{
    char err[ERR_MAX];
    fmr_lighting light;
    if (parse_lightings(o->lighting, &light, 1) != 1)
        return 1;
    int dim = face->n_expr + 7, nl = face->n_landmarks;
    float *w_id = calloc((size_t)face->n_id + 1, sizeof *w_id);
    float *x = calloc((size_t)o->frames * (size_t)dim, sizeof *x);
    float *uv = calloc((size_t)nl * 2 + 1, sizeof *uv);
    const char **expr_names = expr_name_list(face);
    fmio_image im = {0};
    fmr_renderer *r = NULL;
    fmio_csv_writer *csv = NULL;
    fmio_y4m_writer *y4m = NULL;
    uint8_t *vis = malloc((size_t)nl + 1);
    fmio_out *vis_f = NULL;
    int rc = 1;
    if (!w_id || !x || !uv || !expr_names || !vis) {
        fprintf(stderr, "fmsynth: out of memory\n");
        goto done;
    }
    syn_identity(face, o->identity_random, o->identity_seed, w_id);
    syn_video_motion(face, (syn_motion_kind)o->motion, o->seed, o->frames, o->fps, o->width,
                     o->height, o->focal, x);
    if (fmio_image_alloc(&im, o->width, o->height, 3, err, sizeof err) != FM_OK ||
        fmr_create(&r, face, o->width, o->height, err, sizeof err) != FM_OK ||
        fmio_y4m_writer_open(o->out, o->width, o->height, (int)o->fps, 1, o->color, &y4m, err,
                             sizeof err) != FM_OK ||
        fmio_csv_writer_open(o->gt, FMIO_CSV_GT, face->n_expr, expr_names, nl, &csv, err,
                             sizeof err) != FM_OK) {
        fprintf(stderr, "fmsynth: %s\n", err);
        goto done;
    }
    fmr_set_background(r, (fmr_background_kind)o->background, (uint32_t)o->seed);
    if (o->visibility && !(vis_f = open_visibility(o->visibility, nl)))
        goto done;
    for (int f = 0; f < o->frames; f++) {
        const float *xf = x + (size_t)f * (size_t)dim;
        fmr_view v;
        view_from_motion(face, xf, w_id, o->focal, &v);
        if (fmr_render(r, &v, &light, (uint32_t)(o->seed * 104729u + (uint64_t)f), im.data) != FM_OK) {
            fprintf(stderr, "fmsynth: rendering frame %d failed\n", f);
            goto done;
        }
        if (vis_f) {
            if (fmr_visibility(r, &v, vis) != FM_OK) {
                fprintf(stderr, "fmsynth: landmark visibility of frame %d failed\n", f);
                goto done;
            }
            write_visibility_row(fmio_out_file(vis_f), f, vis, nl);
        }
        fmr_project_landmarks(face, &v, o->width, o->height, uv);
        if (o->contour_truth && fmr_project_contour(face, &v, o->width, o->height, SYN_CONTOUR_RADIUS, uv) < 0) {
            fprintf(stderr, "fmsynth: out of memory\n");
            goto done;
        }
        fm_motion m;
        fill_motion(face, xf, &m);
        if (fmio_y4m_writer_frame(y4m, &im, err, sizeof err) != FM_OK ||
            fmio_csv_writer_row(csv, f, f / o->fps, 1, 1.0f, &m, uv, err, sizeof err) != FM_OK) {
            fprintf(stderr, "fmsynth: %s\n", err);
            goto done;
        }
        if ((f + 1) % 100 == 0 || f + 1 == o->frames)
            fprintf(stderr, "fmsynth video: %d/%d frames\n", f + 1, o->frames);
    }
    /* The side file: GT.csv -> GT.txt (other names: GT + ".txt"). */
    size_t len = strlen(o->gt);
    char *info = malloc(len + 5);
    if (!info) {
        fprintf(stderr, "fmsynth: out of memory\n");
        goto done;
    }
    strcpy(info, o->gt);
    if (len > 4 && !strcmp(info + len - 4, ".csv"))
        info[len - 4] = 0;
    strcat(info, ".txt");
    int ok = write_truth_txt(info, o, face, w_id, o->frames, 1);
    free(info);
    if (!ok)
        goto done;
    ok = close_text(vis_f);
    vis_f = NULL;
    if (!ok)
        goto done;
    rc = 0;
done:
    /* A failed run keeps whatever was at the paths (outfile.h). */
    if (rc != 0) {
        fmio_y4m_writer_discard(y4m);
        fmio_csv_writer_discard(csv);
        y4m = NULL;
        csv = NULL;
    }
    if (fmio_y4m_writer_close(y4m, err, sizeof err) != FM_OK) {
        fprintf(stderr, "fmsynth: %s\n", err);
        rc = 1;
    }
    if (fmio_csv_writer_close(csv, err, sizeof err) != FM_OK) {
        fprintf(stderr, "fmsynth: %s\n", err);
        rc = 1;
    }
    fmio_out_discard(vis_f);
    fmio_image_free(&im);
    fmr_destroy(r);
    free(vis);
    free(expr_names);
    free(uv);
    free(x);
    free(w_id);
    return rc;
}

int main(int argc, char **argv)
{
    options o;
    if (fmio_version_option(argc, argv, "fmsynth"))
        return 0;
    if (!parse_args(argc, argv, &o))
        return 2;
    fmio_out_remove_on_signal(); /* ^C leaves no temporaries (outfile.h) */
    char err[ERR_MAX];
    fmf_face face;
    fmf_face_init(&face);
    if (fmf_face_read(&face, o.model, err, sizeof err) != FM_OK) {
        fprintf(stderr, "fmsynth: %s\n", err);
        return 1;
    }
    if (face.n_tris <= 0) {
        fprintf(stderr, "fmsynth: %s: the model has no triangle mesh to render\n", o.model);
        fmf_face_free(&face);
        return 1;
    }
    if (face.n_expr > FM_MAX_EXPR) {
        fprintf(stderr, "fmsynth: %s: %d expressions, more than the %d a motion vector holds\n",
                o.model, face.n_expr, FM_MAX_EXPR);
        fmf_face_free(&face);
        return 1;
    }
    int rc;
    if (!strcmp(o.cmd, "gallery")) {
        rc = 1;
        if (mkdir(o.out, 0777) != 0 && errno != EEXIST)
            fprintf(stderr, "fmsynth: %s: cannot create directory: %s\n", o.out, strerror(errno));
        else
            rc = !syn_gallery(&face, o.out, 0.95f, o.seed);
    } else {
        rc = !strcmp(o.cmd, "setup") ? cmd_setup(&o, &face) : cmd_video(&o, &face);
    }
    fmf_face_free(&face);
    return rc;
}
