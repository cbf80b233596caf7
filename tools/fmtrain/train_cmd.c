/*
 * train_cmd.c - fmtrain part 2: parse the regressor options, build the
 * training input from the setup fit (user blendshapes at the landmarks,
 * focal, per-shot motion, lighting tags), train (src/trainer/train.h) and
 * write model.bin (src/trainer/model.h), then print the summary.
 */
#include <errno.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "io/file.h"
#include "io/number.h"
#include "runtime/format/model_format.h"
#include "runtime/sample.h"
#include "room.h"
#include "train_cmd.h"
#include "trainer/contour.h"
#include "trainer/model.h"
#include "trainer/reexpress.h"
#include "trainer/relight.h"
#include "trainer/train.h"
#include "trainer/refine2d.h"
#include "trainer/verify.h"

static fmt_train_params g_params;
static int g_params_set;
static int g_bin_bits = 8;
static int g_contour_cand = FMT_CONTOUR_CAND;
static int g_verify = 1;
static int g_verify_ferns = -1; /* -1: the verifier's default */
/* relit copies per shot (docs/training.md, "Relighting") */
#define FMTRAIN_RELIGHT_DEFAULT 0
static int g_relight = FMTRAIN_RELIGHT_DEFAULT;
static const char *g_relight_dump; /* a folder for the relit copies as PGM, or NULL */
static const char *g_room_video, *g_room_track; /* --room-video, --room-track, or NULL */
static int g_room_copies = -1;                  /* --room-copies; -1: half of --relight */
static double g_relight_falloff; /* --relight-falloff: the copies' largest fmt_light.falloff (default 0) */
/* re-expressed copies per shot and their gain range (docs/training.md,
 * "Re-expressed copies") */
#define FMTRAIN_REEXPRESS_DEFAULT 4
#define FMTRAIN_REEXPRESS_MIN 1.3
#define FMTRAIN_REEXPRESS_MAX 2.2
static int g_reexpress = FMTRAIN_REEXPRESS_DEFAULT;
static double g_reexpress_min = FMTRAIN_REEXPRESS_MIN, g_reexpress_max = FMTRAIN_REEXPRESS_MAX;
static const char *g_reexpress_dump;
/* the 2D landmark refinement (docs/training.md, "2D landmark refinement") */
#define FMTRAIN_REFINE2D_DEFAULT 3
/* the refinement's moves in a basis of 32 per stage (docs/training.md "Bin basis") */
#define FMTRAIN_REFINE2D_RANK 32
static int g_refine2d = FMTRAIN_REFINE2D_DEFAULT;
static int g_refine2d_given; /* --refine2d on the command line */
static fmt_refine2d_params g_r2;
static int g_r2_set;

static fmt_refine2d_params *r2_params(void)
{
    if (!g_r2_set) {
        fmt_refine2d_params_default(&g_r2);
        g_r2_set = 1;
    }
    return &g_r2;
}

/* Wall and process CPU seconds (all threads), for the verbose log's time per
 * phase: on a shared machine the CPU time is the figure the load does not
 * change, and wall / CPU shows how parallel a phase is. */
typedef struct phase_clock {
    double wall, cpu;
} phase_clock;

static phase_clock clock_now(void)
{
    struct timespec w, c;
    clock_gettime(CLOCK_MONOTONIC, &w);
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &c);
    return (phase_clock){(double)w.tv_sec + 1e-9 * (double)w.tv_nsec,
                         (double)c.tv_sec + 1e-9 * (double)c.tv_nsec};
}

/* "NAME W s wall, C s CPU" since *t, then *t = now. */
static void phase_report(int verbose, const char *name, phase_clock *t)
{
    phase_clock n = clock_now();
    if (verbose)
        fprintf(stderr, "fmtrain: time: %s %.2f s wall, %.2f s CPU\n", name, n.wall - t->wall, n.cpu - t->cpu);
    *t = n;
}
/* the bins in a per-stage basis (docs/training.md "Bin basis"): rank -1 off
 * (the default), 0 auto (the fewest components keeping g_bin_energy of each
 * stage's landmark-space energy), else that many. The rank to use, 20, is
 * the smallest of 8, 12, 16, 20, 24 within 1 % of the plain bins on all three
 * errors of the cross-validated Talking Face benchmark (mean of 5 folds x 3
 * seeds; the energy rule measured worse per byte). It is not the default:
 * the clamp once per stage loses starts from rough boxes (test_verify's
 * start-box grid: 160 of 162 at rank 20, 159 at rank 33 of 34, 162 plain) */
#define FMTRAIN_BIN_RANK 20
#define FMTRAIN_BIN_ENERGY 0.99
static int g_bin_rank = -1;
static int g_bin_rank_given; /* --bin-rank on the command line (--rebasis defaults to 20) */
static double g_bin_energy = FMTRAIN_BIN_ENERGY;
static int g_r2d_rank = FMTRAIN_REFINE2D_RANK; /* --refine2d-rank: -1 off, 0 auto, else the rank */

static fmt_train_params *params(void)
{
    if (!g_params_set) {
        fmt_train_params_default(&g_params);
        g_params_set = 1;
    }
    return &g_params;
}

int fmtrain_train_threads(void)
{
    return params()->threads;
}

void fmtrain_train_usage(FILE *fp)
{
    fmt_train_params d;
    fmt_train_params_default(&d);
    fmt_refine2d_params r2d;
    fmt_refine2d_params_default(&r2d);
    fmt_verify_params vd;
    fmt_verify_params_default(&vd);
    fprintf(fp,
            "regressor options (docs/training.md):\n"
            "  --stages T        first-level stages (default %d)\n"
            "  --points P        sample points per stage (default %d)\n"
            "  --ferns K         ferns per stage (default %d)\n"
            "  --depth F         features per fern, 1..%d (default %d)\n"
            "  --beta B          bin shrinkage of Eq. 7 (default %g)\n"
            "  --learning-rate R each fern's outputs times R, in (0, 1] (default %g; 1: the paper)\n"
            "  --pixel-noise S   Gaussian noise of S gray levels on the training appearance\n"
            "                    vectors (default %g; 0: the paper)\n"
            "  --aug-grid N      jittered grid translations per shot, a cube (default %d)\n"
            "  --aug-rot N       random translations per other shot's rotation (default %d)\n"
            "  --aug-expr N      random translations per other shot's expression (default %d)\n"
            "  --grid-xy S       grid half-width in x, y as a fraction of the face size (default %g)\n"
            "  --grid-z S        grid half-width in z as a fraction of the face size (default %g)\n"
            "  --offset-radius R sample-point offsets within R x face size (default %g)\n"
            "  --offsets ball|hull  offsets in the whole ball, or only where they stay inside\n"
            "                    the hull of the neutral landmarks (default %s)\n"
            "  --relight N       N relit copies of every shot under random lights, re-shaded\n"
            "                    with the fitted mesh's normals (default %d; 0: off; needs\n"
            "                    a face model with triangles)\n"
            "  --relight-share S share of the samples trained on a relit copy (default %g)\n"
            "  --relight-falloff K  each copy also lit more on the light's side, smoothly\n"
            "                    across the whole image: a gain of up to exp(K) per face\n"
            "                    width (a lamp near the head; default 0: none)\n"
            "  --relight-dump DIR  also write the relit copies to DIR as PGM (to look at)\n",
            d.n_stages, d.n_points, d.n_ferns, FMT_MAX_FERN_DEPTH, d.fern_depth, (double)d.beta,
            (double)d.learning_rate, (double)d.pixel_noise, d.aug_grid, d.aug_rot, d.aug_expr, (double)d.grid_xy, (double)d.grid_z,
            (double)d.offset_radius, d.offsets == FMT_OFFSETS_HULL ? "hull" : "ball",
            FMTRAIN_RELIGHT_DEFAULT, (double)d.relight_share);
    /* two calls: C99 compilers need support only 4095 characters a string */
    fprintf(fp,
            "  --reexpress N     N re-expressed copies of every shot: the shot warped to a\n"
            "                    stronger version of its own expression, for expressions\n"
            "                    beyond the setup's (default %d; 0: off; needs a face model\n"
            "                    with triangles)\n"
            "  --reexpress-share S  share of the samples not on a relit copy trained on one\n"
            "                    (default %g)\n"
            "  --reexpress-min G, --reexpress-max G  the gain range: the expression's distance\n"
            "                    from the setup's mean face times G (default %g..%g)\n"
            "  --reexpress-dump DIR  also write the re-expressed copies to DIR as PGM\n"
            "  --crop-share S    share of the samples that see a frame border cut through the\n"
            "                    face, for faces leaving the frame in part (default %g)\n"
            "  --appearance rank|log|logz|raw  what the fern features compare: the samples\n"
            "                    histogram-normalized (rank, the paper's, default), their\n"
            "                    logarithms (log: a pair difference is a log ratio, blind to a\n"
            "                    gain common to both pixels), the logarithms standardized over\n"
            "                    the stage's samples (logz: also blind to a global gamma) or\n"
            "                    as they are (raw)\n"
            "  --no-hist-norm    the same as --appearance raw\n"
            "  --pair-dist D     fern features pair only sample points at most D x face size\n"
            "                    apart on the mean face (default 0: any pair)\n"
            "  --select motion|landmarks  random directions for choosing fern features: in\n"
            "                    the Table 1-scaled motion space (the paper) or in the space\n"
            "                    of the landmark displacements (default %s)\n"
            "  --threads N       worker threads of the fit, the regressor and the verifier\n"
            "                    (default %d; the model does not depend on it)\n"
            "  --seed S          random seed (default %llu)\n"
            "  --bits 8|16       bin quantization in model.bin (default 8)\n"
            "  --contour-cand N  silhouette candidates per contour landmark in model.bin, 0: none\n"
            "                    (default %d; docs/runtime.md)\n"
            "  --verify-ferns N  ferns of the face verifier (default %d; docs/training.md)\n"
            "  --no-verify       no face verifier in model.bin (the tracker then behaves as\n"
            "                    before it existed)\n"
            "  --bin-rank R      the bins of each stage in a basis of R components (%d measured\n"
            "                    best; a stage of dim <= R stays plain), auto (the fewest keeping\n"
            "                    --bin-energy of each stage's landmark-space energy) or off\n"
            "                    (default: bins as motion deltas)\n"
            "  --bin-energy X    the energy fraction of --bin-rank auto, (0, 1] (default %g)\n",
            FMTRAIN_REEXPRESS_DEFAULT,
            (double)d.reexpr_share, FMTRAIN_REEXPRESS_MIN, FMTRAIN_REEXPRESS_MAX, (double)d.crop_share,
            d.select == FMT_SELECT_LANDMARKS ? "landmarks" : "motion", d.threads, (unsigned long long)d.seed,
            FMT_CONTOUR_CAND, vd.n_ferns, FMTRAIN_BIN_RANK, FMTRAIN_BIN_ENERGY);
    fputs(            "  --room-video V --room-track CSV  the room the tracker will run in: a clip V\n"
            "                    filmed there and fmtrack --csv's track of it (a first model);\n"
            "                    the light read from 8 of its frames, and --room-copies of\n"
            "                    the --relight copies made near it\n"
            "  --room-copies K   relit copies of each shot near the room's light (default\n"
            "                    half of --relight, at least 1)\n",
          fp);
    fprintf(fp,
            "  --refine2d N      stages of the 2D landmark refinement in model.bin (default %d;\n"
            "                    0: none): ferns on pixels around each landmark that move the\n"
            "                    reported landmarks toward the setup's labels\n"
            "  --refine2d-ferns K, --refine2d-points P, --refine2d-depth F  its ferns and\n"
            "                    sample points per stage, features per fern (default %d, %d, %d)\n"
            "  --refine2d-samples N  tracked starts per shot it trains on (default %d)\n"
            "  --refine2d-radius R  its point offsets within R x face size (default %g)\n"
            "  --refine2d-beta B, --refine2d-rate R  its shrinkage and learning rate\n"
            "                    (default %g, %g)\n"
            "  --refine2d-noise S  pixel noise on its training samples (default %g)\n"
            "  --refine2d-rank R its moves in a basis of R components per stage, 1..64, auto\n"
            "                    (--bin-energy) or off (default %d)\n",
            FMTRAIN_REFINE2D_DEFAULT, r2d.n_ferns, r2d.n_points, r2d.depth, r2d.per_shot, (double)r2d.radius,
            (double)r2d.beta, (double)r2d.learning_rate, (double)r2d.pixel_noise, FMTRAIN_REFINE2D_RANK);
}

int fmtrain_train_options_ok(void)
{
    if (!g_room_video != !g_room_track) {
        fprintf(stderr, "fmtrain: --room-video and --room-track go together (the clip and fmtrack's CSV of it)\n");
        return 0;
    }
    if (g_room_video && g_relight < 1) {
        fprintf(stderr, "fmtrain: --room-video needs relit copies (--relight N, N >= 1)\n");
        return 0;
    }
    if (!g_room_video && g_room_copies >= 0) {
        fprintf(stderr, "fmtrain: --room-copies needs --room-video and --room-track\n");
        return 0;
    }
    /* before the fit, not after it: a mistyped clip would otherwise cost
     * the fit and the copies first (a folder opens too: a folder source) */
    const char *room_files[2] = {g_room_video, g_room_track};
    for (int k = 0; k < 2 && g_room_video; k++) {
        FILE *f = fopen(room_files[k], "rb");
        if (!f) {
            fprintf(stderr, "fmtrain: %s %s: %s\n", k ? "--room-track" : "--room-video", room_files[k],
                    strerror(errno));
            return 0;
        }
        fclose(f);
    }
    return 1;
}

int fmtrain_train_option(int argc, char **argv, int *i)
{
    static const struct {
        const char *name;
        double lo, hi;
        int integer;
    } opts[] = {
        {"--stages", 1, FMT_TRAIN_MAX_STAGES, 1}, {"--points", 2, 65535, 1},
        {"--ferns", 1, 100000, 1},                {"--depth", 1, FMT_MAX_FERN_DEPTH, 1},
        {"--beta", 0, 1e9, 0},                    {"--aug-grid", 0, 1000, 1},
        {"--aug-rot", 0, 10000, 1},               {"--aug-expr", 0, 10000, 1},
        {"--grid-xy", 0, 10, 0},                  {"--grid-z", 0, 10, 0},
        {"--offset-radius", 0, 10, 0},            {"--threads", 1, 256, 1},
        {"--seed", 0, 1.8e19, 1},                 {"--bits", 8, 16, 1},
        {"--contour-cand", 0, 32, 1},             {"--learning-rate", 0.001, 1, 0},
        {"--pixel-noise", 0, 64, 0},              {"--verify-ferns", 1, 4096, 1},
        {"--relight", 0, 255, 1},                 {"--relight-share", 0, 1, 0},
        {"--reexpress", 0, 255, 1},               {"--reexpress-share", 0, 1, 0},
        {"--reexpress-min", 0, 16, 0},            {"--reexpress-max", 0, 16, 0},
        {"--pair-dist", 0, 10, 0},                {"--refine2d", 0, FMT_REFINE2D_MAX_STAGES, 1},
        {"--refine2d-ferns", 1, 4096, 1},         {"--refine2d-points", 2, 1024, 1},
        {"--refine2d-depth", 1, FMT_MAX_FERN_DEPTH, 1}, {"--refine2d-samples", 1, 10000, 1},
        {"--refine2d-radius", 0.001, 10, 0},      {"--refine2d-beta", 0, 1e9, 0},
        {"--refine2d-rate", 0.001, 1, 0},         {"--refine2d-noise", 0, 64, 0},
        {"--crop-share", 0, 1, 0},                {"--room-copies", 0, 255, 1},
        {"--relight-falloff", 0, 4, 0},
    };
    const char *a = argv[*i];
    fmt_train_params *p = params();
    const int is_bin_rank = !strcmp(a, "--bin-rank");
    if (is_bin_rank || !strcmp(a, "--refine2d-rank")) {
        /* auto (0), off (-1) or a rank up to the format's limit */
        const char *v = *i + 1 < argc ? argv[*i + 1] : NULL;
        const int max = is_bin_rank ? FM_MAX_EXPR + 7 : FM_MODEL_MAX_REFINE2D_RANK;
        int *out = is_bin_rank ? &g_bin_rank : &g_r2d_rank;
        double r = 0;
        if (v && !strcmp(v, "auto"))
            *out = 0;
        else if (v && !strcmp(v, "off"))
            *out = -1;
        else if (v && fmio_parse_double(v, &r) && r >= 1 && r <= max && r == (int)r)
            *out = (int)r;
        else {
            fprintf(stderr, "fmtrain: %s needs auto, off or 1..%d\n", a, max);
            return -1;
        }
        g_bin_rank_given |= is_bin_rank;
        (*i)++;
        return 1;
    }
    if (!strcmp(a, "--bin-energy")) {
        double v;
        if (*i + 1 >= argc || !fmio_parse_double(argv[*i + 1], &v) || !(v > 0 && v <= 1)) {
            fprintf(stderr, "fmtrain: --bin-energy needs a number in (0, 1]\n");
            return -1;
        }
        g_bin_energy = v;
        (*i)++;
        return 1;
    }
    if (!strcmp(a, "--room-video") || !strcmp(a, "--room-track")) {
        if (*i + 1 >= argc) {
            fprintf(stderr, "fmtrain: %s needs a %s\n", a, !strcmp(a, "--room-video") ? "video" : "CSV file");
            return -1;
        }
        *(!strcmp(a, "--room-video") ? &g_room_video : &g_room_track) = argv[++*i];
        return 1;
    }
    if (!strcmp(a, "--relight-dump") || !strcmp(a, "--reexpress-dump")) {
        if (*i + 1 >= argc) {
            fprintf(stderr, "fmtrain: %s needs a folder\n", a);
            return -1;
        }
        *(!strcmp(a, "--relight-dump") ? &g_relight_dump : &g_reexpress_dump) = argv[++*i];
        return 1;
    }
    if (!strcmp(a, "--no-verify")) {
        g_verify = 0;
        return 1;
    }
    if (!strcmp(a, "--no-hist-norm")) {
        p->hist_norm = FM_APPEARANCE_RAW;
        return 1;
    }
    if (!strcmp(a, "--appearance")) {
        static const char *const modes[] = {"raw", "rank", "log", "logz"}; /* FM_APPEARANCE_* order */
        const char *v = *i + 1 < argc ? argv[*i + 1] : NULL;
        for (int k = 0; v && k < 4; k++)
            if (!strcmp(v, modes[k])) {
                p->hist_norm = k;
                (*i)++;
                return 1;
            }
        fprintf(stderr, "fmtrain: --appearance needs raw, rank, log or logz, got '%s'\n", v ? v : "");
        return -1;
    }
    if (!strcmp(a, "--select") || !strcmp(a, "--offsets")) {
        int sel = !strcmp(a, "--select");
        const char *first = sel ? "motion" : "ball", *second = sel ? "landmarks" : "hull";
        const char *v = *i + 1 < argc ? argv[*i + 1] : NULL;
        if (!v || (strcmp(v, first) && strcmp(v, second))) {
            fprintf(stderr, "fmtrain: %s needs %s or %s, got '%s'\n", a, first, second, v ? v : "");
            return -1;
        }
        int is_second = !strcmp(v, second);
        if (sel)
            p->select = is_second ? FMT_SELECT_LANDMARKS : FMT_SELECT_MOTION;
        else
            p->offsets = is_second ? FMT_OFFSETS_HULL : FMT_OFFSETS_BALL;
        (*i)++;
        return 1;
    }
    for (size_t k = 0; k < sizeof opts / sizeof opts[0]; k++) {
        if (strcmp(a, opts[k].name))
            continue;
        double v;
        if (*i + 1 >= argc) {
            fprintf(stderr, "fmtrain: %s needs a value\n", a);
            return -1;
        }
        if (!fmio_parse_option("fmtrain", a, argv[*i + 1], opts[k].lo, opts[k].hi, &v))
            return -1;
        if (opts[k].integer && v != (double)(long long)v) {
            fprintf(stderr, "fmtrain: %s needs an integer, got '%s'\n", a, argv[*i + 1]);
            return -1;
        }
        (*i)++;
        switch (k) {
        case 0: p->n_stages = (int)v; break;
        case 1: p->n_points = (int)v; break;
        case 2: p->n_ferns = (int)v; break;
        case 3: p->fern_depth = (int)v; break;
        case 4: p->beta = (float)v; break;
        case 5: p->aug_grid = (int)v; break;
        case 6: p->aug_rot = (int)v; break;
        case 7: p->aug_expr = (int)v; break;
        case 8: p->grid_xy = (float)v; break;
        case 9: p->grid_z = (float)v; break;
        case 10: p->offset_radius = (float)v; break;
        case 11: p->threads = (int)v; break;
        case 12: p->seed = (uint64_t)v; break;
        case 14: g_contour_cand = (int)v; break;
        case 15: p->learning_rate = (float)v; break;
        case 16: p->pixel_noise = (float)v; break;
        case 17: g_verify_ferns = (int)v; break;
        case 18: g_relight = (int)v; break;
        case 19: p->relight_share = (float)v; break;
        case 20: g_reexpress = (int)v; break;
        case 21: p->reexpr_share = (float)v; break;
        case 22: g_reexpress_min = v; break;
        case 23: g_reexpress_max = v; break;
        case 24: p->pair_dist = (float)v; break;
        case 25: g_refine2d = (int)v; g_refine2d_given = 1; break;
        case 26: r2_params()->n_ferns = (int)v; break;
        case 27: r2_params()->n_points = (int)v; break;
        case 28: r2_params()->depth = (int)v; break;
        case 29: r2_params()->per_shot = (int)v; break;
        case 30: r2_params()->radius = (float)v; break;
        case 31: r2_params()->beta = (float)v; break;
        case 32: r2_params()->learning_rate = (float)v; break;
        case 33: r2_params()->pixel_noise = (float)v; break;
        case 34: p->crop_share = (float)v; break;
        case 35: g_room_copies = (int)v; break;
        case 36: g_relight_falloff = v; break;
        default:
            if (v != 8 && v != 16) {
                fprintf(stderr, "fmtrain: --bits must be 8 or 16\n");
                return -1;
            }
            g_bin_bits = (int)v;
            break;
        }
        return 1;
    }
    return 0;
}

/* Lighting tags as small integers in order of first appearance. */
static int *lighting_tags(const fmio_setup *s, int verbose)
{
    int *tag = malloc((size_t)s->n_shots * sizeof *tag);
    if (!tag)
        return NULL;
    int n = 0;
    for (int i = 0; i < s->n_shots; i++) {
        const char *li = s->shots[i].lighting ? s->shots[i].lighting : "";
        tag[i] = -1;
        for (int j = 0; j < i; j++)
            if (!strcmp(li, s->shots[j].lighting ? s->shots[j].lighting : "")) {
                tag[i] = tag[j];
                break;
            }
        if (tag[i] < 0) {
            tag[i] = n++;
            if (verbose)
                fprintf(stderr, "fmtrain: lighting tag %d = '%s'\n", tag[i], li);
        }
    }
    return tag;
}

/* The relit or re-expressed copies as DIR/PREFIX_K_SHOT.pgm. */
static int dump_copies(const char *dir, const char *prefix, const fm_image *copies, int n_copies, int ns)
{
    for (int k = 0; k < n_copies * ns; k++) {
        char path[4096], err[512];
        snprintf(path, sizeof path, "%s/%s_%d_%03d.pgm", dir, prefix, k / ns, k % ns);
        const fm_image *im = &copies[k];
        const fmio_image view = {im->width, im->height, 1, (uint8_t *)im->data};
        if (fmio_image_save_pnm(path, &view, err, sizeof err) != FM_OK) {
            fprintf(stderr, "fmtrain: writing the %s copies: %s\n", prefix, err);
            return 0;
        }
    }
    return 1;
}

typedef struct reexpress_copies {
    uint8_t *px;
    fm_image *images;
    float *x;
} reexpress_copies;

/* The re-expressed copies into in (docs/training.md, "Re-expressed copies");
 * 1, or 0 after a message. A face model without triangles trains without
 * them (with a note). */
static int reexpress(const char *setup_dir, const fmf_face *face, const fmt_fit_result *fit, int ns, int width,
                     int height, const fm_image *im, const fmt_train_params *p, int verbose,
                     fmt_train_input *in, reexpress_copies *rx)
{
    if (!(face->n_tris > 0 && fit->B0 && fit->n_verts == face->n_verts)) {
        if (verbose)
            fprintf(stderr, "fmtrain: no re-expressed copies: the face model %s\n",
                    face->n_tris > 0 ? "does not match the fit" : "has no triangles");
        return 1;
    }
    if (!(g_reexpress_min <= g_reexpress_max) || in->n_relit + g_reexpress > 255) {
        fprintf(stderr, "fmtrain: --reexpress-min must not exceed --reexpress-max, and --relight plus "
                        "--reexpress at most 255\n");
        return 0;
    }
    const fmt_relight_mesh mesh = {fit->n_verts, face->n_tris, fit->n_expr, fit->B0, fit->deltas, face->tris, 0, NULL, NULL};
    struct timespec t0, t1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    fm_status rs = fmt_reexpress_shots(&mesh, ns, im, fit->x, fit->focal, g_reexpress, (float)g_reexpress_min,
                                       (float)g_reexpress_max, p->seed, p->threads, &rx->px, &rx->x);
    rx->images = rs == FM_OK ? malloc((size_t)g_reexpress * ns * sizeof *rx->images) : NULL;
    if (!rx->images) {
        fprintf(stderr, "fmtrain: %s: re-expressing the shots: %s\n", setup_dir,
                fm_strerror(rs == FM_OK ? FM_E_NOMEM : rs));
        return 0;
    }
    clock_gettime(CLOCK_MONOTONIC, &t1);
    for (int k = 0; k < g_reexpress * ns; k++)
        rx->images[k] = (fm_image){rx->px + (size_t)k * width * height, width, height, width, 1};
    if (g_reexpress_dump && !dump_copies(g_reexpress_dump, "reexpr", rx->images, g_reexpress, ns))
        return 0;
    in->n_reexpr = g_reexpress;
    in->reexpr = rx->images;
    in->reexpr_x = rx->x;
    if (verbose)
        fprintf(stderr, "fmtrain: %d re-expressed copies of each shot, gain %.2f..%.2f (%.1f s), %.0f %% of the "
                        "other samples on them\n",
                g_reexpress, g_reexpress_min, g_reexpress_max,
                (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec), 100.0 * p->reexpr_share);
    return 1;
}

/* The setup's labels in one array (n_shots * 2 n_points), or NULL. */
static float *setup_labels(const fmio_setup *setup)
{
    const size_t per = 2 * (size_t)setup->n_points;
    float *labels = malloc((size_t)setup->n_shots * per * sizeof *labels + 1);
    for (int i = 0; labels && i < setup->n_shots; i++)
        memcpy(labels + (size_t)i * per, setup->shots[i].landmarks, per * sizeof *labels);
    return labels;
}

/* Trains the 2D refinement of m (g_refine2d stages, at least 1) on the model
 * so far, serialized in buf, as the runtime will load it. 0 after a message. */
static int train_refine2d(const char *what, const fmio_setup *setup, const fm_image *im, int n_relit,
                          const fm_image *relit, const uint8_t *buf, size_t size, int threads, uint64_t seed,
                          fmt_model *m, int verbose)
{
    const int ns = setup->n_shots, nl = m->n_landmarks;
    if (setup->n_points != nl) {
        fprintf(stderr, "fmtrain: %s: 2D refinement: %d labels per shot, the model has %d landmarks\n", what,
                setup->n_points, nl);
        return 0;
    }
    float *labels = setup_labels(setup);
    if (!labels) {
        fprintf(stderr, "fmtrain: out of memory\n");
        return 0;
    }
    fmt_refine2d_params *rp = r2_params();
    rp->n_stages = g_refine2d;
    rp->crop_share = params()->crop_share;
    rp->threads = threads;
    rp->seed = seed;
    rp->verbose = verbose;
    const fmt_refine2d_input rin = {ns, im, labels, n_relit, relit, buf, size};
    fmt_refine2d_report rep;
    char err[512] = "";
    fm_status st = fmt_refine2d_train(&rin, rp, m, &rep, err, sizeof err);
    free(labels);
    if (st != FM_OK) {
        fprintf(stderr, "fmtrain: %s: %s\n", what, err[0] ? err : fm_strerror(st));
        return 0;
    }
    printf("train: 2D refinement %d stages x %d ferns on %d tracked starts: training landmark error "
           "%.3f px as tracked,",
           g_refine2d, rp->n_ferns, rep.n_samples, (double)rep.err_start_px);
    for (int t = 0; t < g_refine2d; t++)
        printf(" %.3f", (double)rep.err_px[t]);
    printf(" after each stage (%.1f s)\n", rep.seconds);
    return 1;
}

/* The 2D refinement of a model being trained (m, filled but for it). */
static int refine2d(const fmio_setup *setup, const fm_image *im, const fmt_train_input *in,
                    const fmt_train_params *p, fmt_model *m, int verbose)
{
    uint8_t *buf = NULL;
    size_t size = 0;
    fm_status st = fmt_model_serialize_ex(m, g_bin_bits, &buf, &size);
    if (st != FM_OK) {
        fprintf(stderr, "fmtrain: %s: cannot serialize the model: %s\n", setup->dir, fm_strerror(st));
        return 0;
    }
    int ok = train_refine2d(setup->dir, setup, im, in->n_relit, in->relit, buf, size, p->threads, p->seed, m,
                            verbose);
    free(buf);
    return ok;
}

/* "fmtrain: WHAT, rank (kept energy) per stage: ..." on stderr. */
static void print_ranks(const char *what, const fmt_stage *st, int n, const double *kept)
{
    fprintf(stderr, "fmtrain: %s, rank (kept energy) per stage:", what);
    for (int t = 0; t < n; t++)
        fprintf(stderr, " %d (%.4f)", st[t].rank, kept[t]);
    fprintf(stderr, "\n");
}

fm_status fmtrain_factor_bins(fmt_model *m, int verbose)
{
    if (g_bin_rank < 0)
        return FM_OK;
    double kept[FM_MAX_STAGES];
    fm_status st = fmt_model_factor_bins(m, g_bin_rank, g_bin_energy, kept);
    if (st == FM_OK && verbose)
        print_ranks("bin basis", m->stages, m->n_stages, kept);
    return st;
}

/* The refinement's stages in a basis (--refine2d-rank); FM_OK when off or
 * the model has none. */
static fm_status factor_refine2d(fmt_model *m, int verbose)
{
    if (g_r2d_rank < 0 || m->n_refine2d < 1)
        return FM_OK;
    double kept[FM_MODEL_MAX_REFINE2D];
    fm_status st = fmt_model_factor_refine2d(m, g_r2d_rank, g_bin_energy, kept);
    if (st == FM_OK && verbose)
        print_ranks("2D refinement basis", m->refine2d, m->n_refine2d, kept);
    return st;
}

int fmtrain_add_refine2d(const char *model_path, const fmio_setup *setup, const fmio_image *images,
                         fmio_out *out, int verbose)
{
    const int ns = setup->n_shots;
    size_t n = 0, out_n = 0;
    uint8_t *buf = NULL, *res = NULL;
    fm_image *im = malloc((size_t)ns * sizeof *im);
    int rc = 1;
    fmt_model full; /* the model as read (checked by the runtime's parser), then with the refinement */
    fmt_model_init(&full);
    char err[512];
    fm_status st = fmio_read_file(model_path, (size_t)1 << 30, &buf, &n, err, sizeof err);
    if (st != FM_OK || !im) {
        fprintf(stderr, "fmtrain: %s\n", st != FM_OK ? err : "out of memory");
        goto done;
    }
    if ((st = fmt_model_load(buf, n, &full)) != FM_OK) {
        fprintf(stderr, "fmtrain: %s: not a usable model: %s\n", model_path, fm_strerror(st));
        goto done;
    }
    if (full.n_refine2d > 0 || full.n_setup != ns) {
        fprintf(stderr, "fmtrain: %s: %s\n", model_path,
                full.n_refine2d > 0 ? "has a 2D refinement already"
                                    : "was not trained on this setup (another shot count)");
        goto done;
    }
    for (int i = 0; i < ns; i++)
        im[i] = (fm_image){images[i].data, images[i].width, images[i].height, images[i].width, 1};
    if (g_refine2d < 1)
        g_refine2d = FMTRAIN_REFINE2D_DEFAULT;
    fmt_train_params *p = params();
    if (!train_refine2d(model_path, setup, im, 0, NULL, buf, n, p->threads, p->seed, &full, verbose))
        goto done;
    if (factor_refine2d(&full, verbose) != FM_OK) {
        fprintf(stderr, "fmtrain: %s: cannot factor the 2D refinement\n", model_path);
        goto done;
    }
    /* written whole, as the full training writes it: a factored refinement
     * gives every stage record the basis flag's rank field */
    if ((st = fmt_model_serialize_ex(&full, buf[22], &res, &out_n)) != FM_OK) {
        fprintf(stderr, "fmtrain: %s: cannot add the refinement: %s\n", model_path, fm_strerror(st));
        goto done;
    }
    fwrite(res, 1, out_n, fmio_out_file(out));
    st = fmio_out_commit(out, err, sizeof err);
    out = NULL;
    if (st != FM_OK) {
        fprintf(stderr, "fmtrain: %s\n", err);
        goto done;
    }
    rc = 0;
done:
    fmio_out_discard(out);
    fmt_model_free(&full);
    free(buf);
    free(res);
    free(im);
    return rc;
}

int fmtrain_rebasis(const char *in_path, const char *out_path, int verbose)
{
    char err[512];
    size_t n = 0;
    uint8_t *data = NULL;
    if (fmio_read_file(in_path, (size_t)1 << 30, &data, &n, err, sizeof err) != FM_OK) {
        fprintf(stderr, "fmtrain: %s\n", err);
        return 1;
    }
    fmt_model m;
    fm_status st = fmt_model_load(data, n, &m);
    const int bits = n > 22 ? data[22] : 8; /* the header's bin_bits (checked by the load) */
    free(data);
    if (st != FM_OK) {
        fprintf(stderr, "fmtrain: %s: %s\n", in_path, fm_strerror(st));
        return 1;
    }
    int rc = 1;
    if (!g_bin_rank_given)
        g_bin_rank = FMTRAIN_BIN_RANK;
    for (int t = 0; g_bin_rank >= 0 && t < m.n_stages; t++)
        if (m.stages[t].rank > 0) {
            fprintf(stderr, "fmtrain: %s: its bins are in a basis already\n", in_path);
            goto out;
        }
    if (g_bin_rank < 0 && g_r2d_rank < 0) {
        fprintf(stderr, "fmtrain: --rebasis with --bin-rank off (and no --refine2d-rank) would copy the model\n");
        goto out;
    }
    if (fmtrain_factor_bins(&m, verbose) != FM_OK) {
        fprintf(stderr, "fmtrain: %s: cannot factor the bins (out of memory?)\n", in_path);
        goto out;
    }
    for (int t = 0; g_r2d_rank >= 0 && t < m.n_refine2d; t++)
        if (m.refine2d[t].rank > 0) {
            fprintf(stderr, "fmtrain: %s: its 2D refinement is in a basis already (--refine2d-rank off "
                            "keeps it as it is)\n", in_path);
            goto out;
        }
    if (factor_refine2d(&m, verbose) != FM_OK) {
        fprintf(stderr, "fmtrain: %s: cannot factor the 2D refinement\n", in_path);
        goto out;
    }
    uint8_t *buf = NULL;
    size_t size = 0;
    if ((st = fmt_model_serialize_ex(&m, bits, &buf, &size)) != FM_OK) {
        fprintf(stderr, "fmtrain: %s: cannot serialize the model: %s\n", out_path, fm_strerror(st));
        goto out;
    }
    fmio_out *out = NULL;
    if (fmio_out_open(out_path, 0, &out, err, sizeof err) != FM_OK) {
        fprintf(stderr, "fmtrain: %s\n", err);
        free(buf);
        goto out;
    }
    fwrite(buf, 1, size, fmio_out_file(out));
    free(buf);
    if (fmio_out_commit(out, err, sizeof err) != FM_OK) {
        fprintf(stderr, "fmtrain: %s\n", err);
        goto out;
    }
    printf("rebasis: %s %zu bytes -> %s %zu bytes\n", in_path, n, out_path, size);
    rc = 0;
out:
    fmt_model_free(&m);
    return rc;
}

int fmtrain_train_run(const char *setup_dir, fmio_out *out, const fmio_setup *setup,
                      const fmio_image *images, int width, int height, const fmf_face *face,
                      const fmt_fit_result *fit, int verbose)
{
    const char *out_path = fmio_out_path(out);
    const int ns = setup->n_shots, ne = fit->n_expr;
    fmt_train_params *p = params();
    p->verbose = verbose; /* progress (stage, fern, elapsed, ETA) every 2 s on stderr */
    fm_image *im = malloc((size_t)ns * sizeof *im);
    char (*names)[FMT_NAME_MAX] = calloc((size_t)(ne > 0 ? ne : 1), sizeof *names);
    int *tags = lighting_tags(setup, verbose);
    int rc = 1;
    fmt_model m;
    fmt_model_init(&m);
    uint8_t *relit_px = NULL;
    fm_image *relit = NULL;
    reexpress_copies rx = {NULL, NULL, NULL};
    if (!im || !names || !tags) {
        fprintf(stderr, "fmtrain: out of memory\n");
        goto out;
    }
    for (int i = 0; i < ns; i++)
        im[i] = (fm_image){images[i].data, images[i].width, images[i].height, images[i].width, 1};
    for (int j = 0; j < ne; j++)
        snprintf(names[j], FMT_NAME_MAX, "%s", face->expr_names[j]);
    fmt_train_input in;
    memset(&in, 0, sizeof in);
    in.n_shots = ns;
    in.images = im;
    in.setup_x = fit->x;
    in.lighting = tags;
    in.n_expr = ne;
    in.n_landmarks = fit->n_landmarks;
    in.b0 = fit->lm_b0;
    in.deltas = fit->lm_deltas;
    in.expr_names = (const char(*)[FMT_NAME_MAX])names;
    in.focal = fit->focal;
    in.image_w = width;
    in.image_h = height;
    char err[512];
    phase_clock pc = clock_now();
    if (g_relight > 0 && face->n_tris > 0 && fit->B0 && fit->n_verts == face->n_verts) {
        const fmt_relight_mesh mesh = {fit->n_verts, face->n_tris, ne, fit->B0, fit->deltas, face->tris,
                                       fit->n_landmarks, fit->lm_b0, fit->lm_deltas};
        struct timespec t0, t1;
        clock_gettime(CLOCK_MONOTONIC, &t0);
        fmt_light room[FMTRAIN_ROOM_FRAMES];
        int n_room = 0, room_copies = 0;
        if (g_room_video) {
            if (!fmtrain_room_lights(g_room_video, g_room_track, &mesh, (const char(*)[FMT_NAME_MAX])names,
                                     fit->focal, verbose, room, &n_room))
                goto out;
            /* default: half of the copies, rounded, at least one (chosen on
             * the development videos: docs/training.md, "How many copies") */
            const int half = (g_relight + 1) / 2;
            room_copies = g_room_copies >= 0 ? g_room_copies : (half > 1 ? half : 1);
            room_copies = room_copies > g_relight ? g_relight : room_copies;
            if (verbose)
                fprintf(stderr, "fmtrain: %d of the %d relit copies of each shot near the light of %d frame(s) of %s\n",
                        room_copies, g_relight, n_room, g_room_video);
        }
        fm_status rs = fmt_relight_shots_near(&mesh, ns, im, fit->x, fit->focal, g_relight, room, n_room,
                                              room_copies, (float)g_relight_falloff, p->seed, p->threads,
                                              &relit_px);
        relit = rs == FM_OK ? malloc((size_t)g_relight * ns * sizeof *relit) : NULL;
        if (!relit) {
            fprintf(stderr, "fmtrain: %s: relighting the shots: %s\n", setup_dir,
                    fm_strerror(rs == FM_OK ? FM_E_NOMEM : rs));
            goto out;
        }
        clock_gettime(CLOCK_MONOTONIC, &t1);
        for (int k = 0; k < g_relight * ns; k++)
            relit[k] = (fm_image){relit_px + (size_t)k * width * height, width, height, width, 1};
        if (g_relight_dump && !dump_copies(g_relight_dump, "relit", relit, g_relight, ns))
            goto out;
        in.n_relit = g_relight;
        in.relit = relit;
        if (verbose)
            fprintf(stderr, "fmtrain: %d relit copies of each shot (%.1f s), %.0f %% of the samples on them\n",
                    g_relight, (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec),
                    100.0 * p->relight_share);
    } else if (g_room_video) {
        fprintf(stderr, "fmtrain: %s: --room-video: no relighting, the face model %s\n", setup_dir,
                face->n_tris > 0 ? "does not match the fit" : "has no triangles");
        goto out;
    } else if (g_relight > 0 && verbose) {
        fprintf(stderr, "fmtrain: no relighting: the face model %s\n",
                face->n_tris > 0 ? "does not match the fit" : "has no triangles");
    }
    phase_report(verbose && in.n_relit > 0, "relit copies", &pc);
    if (g_reexpress > 0 && !reexpress(setup_dir, face, fit, ns, width, height, im, p, verbose, &in, &rx))
        goto out;
    phase_report(verbose && in.n_reexpr > 0, "re-expressed copies", &pc);
    fmt_train_summary sum;
    if (fmt_train(&in, p, &m, &sum, err, sizeof err) != FM_OK) {
        fprintf(stderr, "fmtrain: %s: %s\n", setup_dir, err);
        goto out;
    }
    phase_report(verbose, "regressor", &pc);
    /* the silhouette candidates of the contour landmarks (optional section) */
    if (g_contour_cand > 0 &&
        fmt_contour_build(face, fit, g_contour_cand, FMT_CONTOUR_FRONT_DEG, FMT_CONTOUR_BACK_DEG,
                          &m) != FM_OK) {
        fprintf(stderr, "fmtrain: %s: out of memory (contour candidates)\n", out_path);
        goto out;
    }
    if (verbose && m.n_contour > 0)
        fprintf(stderr, "fmtrain: %d contour landmarks, %d silhouette candidates each\n",
                m.n_contour, m.n_cand);
    phase_report(verbose && m.n_contour > 0, "contour candidates", &pc);
    /* the face verifier (optional section; after the contour section, whose
     * silhouette landmarks it leaves out) */
    fmt_verify_report vrep;
    memset(&vrep, 0, sizeof vrep);
    if (g_verify) {
        fmt_verify_params vp;
        fmt_verify_params_default(&vp);
        vp.seed = p->seed;
        vp.threads = p->threads;
        vp.crop_share = p->crop_share;
        vp.verbose = verbose;
        if (g_verify_ferns > 0)
            vp.n_ferns = g_verify_ferns;
        if (fmt_verify_train(&in, &vp, &m, &vrep, err, sizeof err) != FM_OK) {
            fprintf(stderr, "fmtrain: %s: %s\n", setup_dir, err);
            goto out;
        }
        phase_report(verbose, "verifier", &pc);
    }
    /* the face model's landmark layout, for viewers (fm_model_landmark_layout) */
    m.ibug68 = face->ibug68 && m.n_landmarks == 68;
    if (fmtrain_factor_bins(&m, verbose) != FM_OK) {
        fprintf(stderr, "fmtrain: %s: cannot factor the bins (out of memory?)\n", out_path);
        goto out;
    }
    if (g_refine2d > 0 && setup->auto_labels && !g_refine2d_given) {
        /* It learns the labels' own definition of each point: with a
         * detector's labels, its bias (on fmsynth it made the tracked error
         * larger, tests/test_fmsetup.c). */
        printf("train: no 2D refinement: the labels are automatic (%s/setup.ini: labels = automatic; "
               "--refine2d N trains one anyway)\n",
               setup->dir);
    } else if (g_refine2d > 0 && !refine2d(setup, im, &in, p, &m, verbose)) {
        goto out;
    }
    if (factor_refine2d(&m, verbose) != FM_OK) {
        fprintf(stderr, "fmtrain: %s: cannot factor the 2D refinement\n", out_path);
        goto out;
    }
    uint8_t *buf = NULL;
    size_t size = 0;
    fm_status st = fmt_model_serialize_ex(&m, g_bin_bits, &buf, &size);
    if (st != FM_OK) {
        fprintf(stderr, "fmtrain: %s: cannot serialize the model: %s\n", out_path,
                fm_strerror(st));
        goto out;
    }
    fwrite(buf, 1, size, fmio_out_file(out));
    free(buf);
    /* out_path is out's own string, and the commit frees out. */
    char shown[1024];
    snprintf(shown, sizeof shown, "%s", out_path);
    st = fmio_out_commit(out, err, sizeof err);
    out = NULL;
    if (st != FM_OK) {
        fprintf(stderr, "fmtrain: %s\n", err);
        goto out;
    }
    phase_report(verbose, "writing", &pc);
    printf("train: %d samples, %d lighting tag(s), %.1f s, peak memory %.0f MB, model %s %.2f MB\n",
           sum.n_samples, sum.n_light_tags, sum.seconds, (double)sum.peak_rss_kb / 1024.0,
           shown, (double)size / (1024.0 * 1024.0));
    printf("train: error per stage (mean landmark px):");
    for (int t = 0; t <= sum.n_stages; t++)
        printf(" %.3f", (double)sum.err_px[t]);
    printf("\n");
    if (g_verify)
        printf("train: verifier %d ferns, held-out shots: AUC %.4f, rejects %.1f %% of faces, "
               "accepts %.2f %% of non-faces (shifted %.2f, scaled %.2f, elsewhere %.2f, noise "
               "%.2f, regressed %.2f %%)\n",
               m.verify.n_ferns, (double)vrep.auc, 100.0 * vrep.false_reject,
               100.0 * vrep.false_accept, 100.0 * vrep.false_accept_kind[0],
               100.0 * vrep.false_accept_kind[1], 100.0 * vrep.false_accept_kind[2],
               100.0 * vrep.false_accept_kind[3], 100.0 * vrep.false_accept_kind[4]);
    rc = 0;
out:
    fmio_out_discard(out); /* an error: the old model stays */
    fmt_model_free(&m);
    free(im);
    free(names);
    free(tags);
    free(relit);
    free(relit_px);
    free(rx.images);
    free(rx.px);
    free(rx.x);
    return rc;
}
