/*
 * fmtrack - track a face in a camera or a video with a libfm model:
 *     fmtrack --model model.bin /dev/video0 --csv - --osc 127.0.0.1:39539
 * See docs/fmtrack.md and `fmtrack --help`.
 */
#include <errno.h>
#include <fcntl.h>
#include <getopt.h>
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "fm.h"
#include "io/image.h"
#include "io/number.h"
#include "io/pts.h"
#include "io/version.h"
#include "io/video.h"
#include "output.h"
#include "track.h"
#include "view.h"

static volatile sig_atomic_t g_stop = 0;
static int g_devnull = -1; /* >= 0 when the source is stdin */

/* Only sets the flag; the loop sees it after the current frame and shuts
 * down. When reading stdin, fd 0 is also pointed at /dev/null (dup2 is
 * async-signal-safe): a read blocked on an idle pipe then ends at once
 * instead of waiting for the producer. */
static void on_signal(int sig)
{
    g_stop = sig;
    if (g_devnull >= 0)
        dup2(g_devnull, 0);
}

static void usage(FILE *f)
{
    fm_tracker_config d; /* the defaults shown are the library's */
    fm_tracker_config_default(&d);
    fprintf(f,
            "usage: fmtrack --model MODEL.bin [options] SOURCE\n"
            "\n"
            "Track a face with a libfm model (Weng et al. 2013) and write its motion.\n"
            "\n"
            "SOURCE: /dev/videoN (V4L2 camera), FILE.y4m, - (Y4M or MJPEG on stdin),\n"
            "        an MJPEG file (concatenated JPEGs), an image, a folder of images\n"
            "        (sorted by name), or yuyv:WxH:FILE (raw YUYV frames, as a camera's).\n"
            "\n"
            "Input:\n"
            "  --size WxH          camera frame size (default: the driver's)\n"
            "  --fps N             camera rate; time stamps of MJPEG/folders (default 30)\n"
            "  --max-frames N      stop after N input frames\n"
            "  --retry             camera lost or busy: wait and reopen instead of stopping\n"
            "Starting (one of these; none: the face detector, in builds with dlib):\n"
            "  --init-pts FILE     the first frame's landmarks (ibug .pts, model order)\n"
            "  --init-box X,Y,W,H  a box around the face in the first frame (pixels)\n"
            "  --search            experimental: find the face with the regressor itself\n"
            "                      (a grid of boxes, a few hundred ms per try; it can lock\n"
            "                      onto a wrong place with a weak model: check the overlay)\n"
            "  After a loss the tracker restarts by itself from the last tracked face\n"
            "  (then the --init-box, a new detection or a new --search), without\n"
            "  restarting fmtrack.\n"
            "  --redetect N        automatic start: while the face is lost, run the\n"
            "                      detector on at most every N-th frame (default %d)\n"
            "  --predictor FILE    automatic start: a 68-point dlib shape predictor\n"
            "                      (default " FMD_DEFAULT_PREDICTOR ")\n"
            "Outputs (any number):\n"
            "  --csv FILE|-        motion CSV (frame,time_s,status,confidence,tx,...)\n"
            "  --jsonl FILE|-      the same fields, one JSON object per frame\n"
            "  --landmarks         add x0,y0,x1,y1,... (pixels) to CSV and JSONL\n"
            "  --osc HOST:PORT     VMC protocol over UDP (VSeeFace & co: 127.0.0.1:39539)\n"
            "  --overlay FILE.y4m  the input with the tracked landmarks and mesh\n"
            "  --face USER.fmf     the mesh drawn by --overlay (default: landmarks only)\n"
            "  --avatar FILE.y4m   an avatar driven by the coefficients (OSMesa)\n"
            "  --avatar-model M.fmf  the avatar (default: --face); names matched to the\n"
            "                      model's (ARKit-compatible names map across models)\n"
            "  --credit TEXT       credit line drawn on the avatar (default for a Face Cap\n"
            "                      file: \"model by Face Cap\")\n"
            "                      --overlay and --avatar with the same FILE: side by side\n"
            "  --snapshot DIR      PNG of the rendered view every --snapshot-every N frames\n"
            "  --snapshot-every N  (default 30)\n",
            FMTK_REDETECT_DEFAULT);
    fprintf(f,
            "Tracker:\n"
            "  --n-init L          initial shapes per frame (default %d)\n"
            "  --lost-spread PX    lost when the L results spread more than PX pixels\n"
            "                      (default %g; lower it for small frames)\n"
            "  --lost-jump S       lost when the head moved more than S face sizes from the\n"
            "                      previous frame (default %g; 0: off)\n"
            "  --smooth FRAMES     temporal filter of the motion: time constant at rest,\n"
            "                      in frames; adaptive, fast motion is not held back\n"
            "                      (default %g; 0: off, the raw regression result)\n"
            "  --no-refine2d       report the projection of the motion, not the landmarks of\n"
            "                      the model's 2D refinement (docs/runtime.md)\n"
            "  --refine2d-smooth FRAMES  temporal filter of the refinement's landmark moves\n"
            "                      (default %g; 0: off)\n"
            "  --no-verify         the model's face verifier reports but does not decide\n"
            "                      (docs/runtime.md)\n"
            "  --scalar            scalar kernels only\n"
            "  --kernels LEVEL     the best kernel level to use: best, scalar, sse2, ssse3,\n"
            "                      sse4.1, avx2 (x86), neon (ARM); default $FM_KERNELS,\n"
            "                      else best (a cap: a CPU without LEVEL runs its best below)\n"
            "  --no-crop           decode every frame whole (by default only the face's\n"
            "                      pixels are, when no --overlay/--snapshot shows the\n"
            "                      frame: the same results, less decoding)\n"
            "Terminal:\n"
            "  --quiet             no status line or summary\n"
            "  --progress          status line even when stderr is not a terminal\n"
            "  --help\n"
            "  --version           the libfm version (as the first argument)\n"
            "\n"
            "Exit status: 0 done, 1 error (message on stderr), 2 bad usage.\n",
            d.n_init, (double)d.lost_spread_px, (double)d.lost_jump, (double)d.smooth,
            (double)d.refine2d_smooth);
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int is_camera_spec(const char *spec)
{
    struct stat sb;
    if (strncmp(spec, "v4l2:", 5) == 0 || strncmp(spec, "/dev/video", 10) == 0)
        return 1;
    return stat(spec, &sb) == 0 && S_ISCHR(sb.st_mode);
}

/* Sleep about s seconds unless a signal asks to stop. */
static void nap(double s)
{
    struct timespec ts = {(time_t)s, (long)((s - (double)(time_t)s) * 1e9)};
    while (!g_stop && nanosleep(&ts, &ts) != 0 && errno == EINTR)
        ;
}

enum {
    OPT_MODEL = 256, OPT_SIZE, OPT_FPS, OPT_MAX, OPT_RETRY, OPT_PTS, OPT_BOX, OPT_CSV,
    OPT_JSONL, OPT_LMK, OPT_OSC, OPT_OVERLAY, OPT_FACE, OPT_AVATAR, OPT_AVATAR_MODEL,
    OPT_CREDIT, OPT_SNAP, OPT_SNAP_EVERY, OPT_NINIT, OPT_SPREAD, OPT_JUMP, OPT_SMOOTH, OPT_R2D_OFF, OPT_R2D_SMOOTH, OPT_SCALAR,
    OPT_QUIET, OPT_SEARCH, OPT_PROGRESS, OPT_NO_VERIFY, OPT_KERNELS, OPT_REDETECT, OPT_PREDICTOR, OPT_NO_CROP,
    OPT_HELP
};

/* Everything the command line says. */
typedef struct {
    const char *model_path, *pts_path, *spec, *predictor;
    fmtk_output_opts oo;
    fmtk_view_opts vo;
    fmio_source_opts so;
    fm_tracker_config cfg;
    int have_box, retry, quiet, progress, search;
    int no_crop;  /* --no-crop: decode and copy every frame whole */
    int crop;     /* cropped decodes to the tracker's footprint (no view needs the image) */
    int detect;   /* no start option: the face detector starts the face */
    int redetect; /* frames between detections while lost */
    float box[4];
    long max_frames;
} options;

/* One option with its argument into *o; 0, or 2 (bad usage, message printed). */
static int set_option(options *o, int c, const char *arg)
{
    long v;
    float f;
    switch (c) {
    case OPT_MODEL: o->model_path = arg; return 0;
    case OPT_SIZE: {
        int w = 0, h = 0;
        char x = 0, extra = 0;
        if (sscanf(arg, "%d%c%d%c", &w, &x, &h, &extra) != 3 || (x != 'x' && x != 'X') || w < 1 ||
            h < 1 || w > 16384 || h > 16384) {
            fprintf(stderr, "fmtrack: --size %s: expected WxH, e.g. 640x480\n", arg);
            return 2;
        }
        o->so.width = w;
        o->so.height = h;
        return 0;
    }
    case OPT_FPS:
        if (!fmio_parse_float(arg, &f) || f <= 0 || f > 1000) {
            fprintf(stderr, "fmtrack: --fps %s: expected a rate in (0, 1000]\n", arg);
            return 2;
        }
        o->so.fps = f;
        return 0;
    case OPT_MAX:
        if (!fmio_parse_long(arg, 1, 2000000000L, &o->max_frames)) {
            fprintf(stderr, "fmtrack: --max-frames %s: expected a positive count\n", arg);
            return 2;
        }
        return 0;
    case OPT_RETRY: o->retry = 1; return 0;
    case OPT_PTS: o->pts_path = arg; return 0;
    case OPT_BOX:
        if (!fmio_parse_floats(arg, 4, o->box, ',') || o->box[2] <= 0 || o->box[3] <= 0) {
            fprintf(stderr, "fmtrack: --init-box %s: expected X,Y,W,H with W, H > 0\n", arg);
            return 2;
        }
        o->have_box = 1;
        return 0;
    case OPT_CSV: o->oo.csv_path = arg; return 0;
    case OPT_JSONL: o->oo.jsonl_path = arg; return 0;
    case OPT_LMK: o->oo.landmarks = 1; return 0;
    case OPT_OSC: o->oo.osc = arg; return 0;
    case OPT_OVERLAY: o->vo.overlay_path = arg; return 0;
    case OPT_FACE: o->vo.face_path = arg; return 0;
    case OPT_AVATAR: o->vo.avatar_path = arg; return 0;
    case OPT_AVATAR_MODEL: o->vo.avatar_model = arg; return 0;
    case OPT_CREDIT: o->vo.credit = arg; return 0;
    case OPT_SNAP: o->vo.snapshot_dir = arg; return 0;
    case OPT_SNAP_EVERY:
        if (!fmio_parse_long(arg, 1, 1000000, &v)) {
            fprintf(stderr, "fmtrack: --snapshot-every %s: expected a positive count\n", arg);
            return 2;
        }
        o->vo.snapshot_every = (int)v;
        return 0;
    case OPT_NINIT:
        if (!fmio_parse_long(arg, 1, FM_MAX_L, &v)) {
            fprintf(stderr, "fmtrack: --n-init %s: expected 1..%d\n", arg, FM_MAX_L);
            return 2;
        }
        o->cfg.n_init = (int)v;
        return 0;
    case OPT_SPREAD:
        if (!fmio_parse_float(arg, &f) || f <= 0) {
            fprintf(stderr, "fmtrack: --lost-spread %s: expected pixels > 0\n", arg);
            return 2;
        }
        o->cfg.lost_spread_px = f;
        return 0;
    case OPT_JUMP:
        if (!fmio_parse_float(arg, &f) || !(f >= 0 && f < 1e6f)) {
            fprintf(stderr, "fmtrack: --lost-jump %s: expected face sizes >= 0\n", arg);
            return 2;
        }
        o->cfg.lost_jump = f;
        return 0;
    case OPT_SMOOTH:
        if (!fmio_parse_float(arg, &f) || !(f >= 0 && f <= 1000)) {
            fprintf(stderr, "fmtrack: --smooth %s: expected frames in 0..1000\n", arg);
            return 2;
        }
        o->cfg.smooth = f;
        return 0;
    case OPT_R2D_OFF: o->cfg.refine2d = 0; return 0;
    case OPT_R2D_SMOOTH:
        if (!fmio_parse_float(arg, &f) || !(f >= 0 && f <= 1000)) {
            fprintf(stderr, "fmtrack: --refine2d-smooth %s: expected frames in 0..1000\n", arg);
            return 2;
        }
        o->cfg.refine2d_smooth = f;
        return 0;
    case OPT_SCALAR: o->cfg.force_scalar = 1; return 0;
    case OPT_KERNELS:
        if (fm_kernels_parse(arg, &o->cfg.max_kernels) != FM_OK) {
            fprintf(stderr, "fmtrack: --kernels %s: expected best, scalar, sse2, ssse3, sse4.1, avx2 or neon\n",
                    arg);
            return 2;
        }
        return 0;
    case OPT_NO_VERIFY: o->cfg.verify = 0; return 0;
    case OPT_QUIET: o->quiet = 1; return 0;
    case OPT_NO_CROP: o->no_crop = 1; return 0;
    case OPT_SEARCH: o->search = 1; return 0;
    case OPT_PROGRESS: o->progress = 1; return 0;
    case OPT_PREDICTOR: o->predictor = arg; return 0;
    case OPT_REDETECT:
        if (!fmio_parse_long(arg, 1, 1000000, &v)) {
            fprintf(stderr, "fmtrack: --redetect %s: expected frames >= 1\n", arg);
            return 2;
        }
        o->redetect = (int)v;
        return 0;
    default: usage(stderr); return 2;
    }
}

/* The options that only make sense together; 0, or 2 (message printed). */
static int check_options(options *o)
{
    if (!o->model_path) {
        fprintf(stderr, "fmtrack: --model MODEL.bin is required\n");
        return 2;
    }
    const char *csv = o->oo.csv_path, *jsonl = o->oo.jsonl_path;
    if (csv && jsonl && !strcmp(csv, "-") && !strcmp(jsonl, "-")) {
        fprintf(stderr, "fmtrack: --csv - and --jsonl - cannot both go to stdout\n");
        return 2;
    }
    o->detect = !o->pts_path && !o->have_box && !o->search;
    if (o->detect && !fmd_available()) {
        fprintf(stderr, "fmtrack: how should the face be found on the first frame? This build "
                        "has no face detector for the automatic start (libfm was built without "
                        "dlib: install libdlib-dev libdlib-data and rebuild). Give "
                        "--init-pts FILE (its landmarks), --init-box X,Y,W,H, or --search "
                        "(experimental automatic acquisition)\n");
        return 2;
    }
    if (!o->detect && (o->predictor || o->redetect)) {
        fprintf(stderr, "fmtrack: --predictor and --redetect are for the automatic start (no "
                        "--init-pts, --init-box or --search)\n");
        return 2;
    }
    if (o->vo.avatar_path && !o->vo.avatar_model && !o->vo.face_path) {
        fprintf(stderr, "fmtrack: --avatar needs --avatar-model M.fmf (or --face USER.fmf)\n");
        return 2;
    }
    return 0;
}

/* The command line into *o. -1: go on; else the exit status (0 after
 * --help or --version, 2 on bad usage, with a message). */
static int parse_options(int argc, char **argv, options *o)
{
    static const struct option lopts[] = {
        {"model", required_argument, 0, OPT_MODEL},
        {"size", required_argument, 0, OPT_SIZE},
        {"fps", required_argument, 0, OPT_FPS},
        {"max-frames", required_argument, 0, OPT_MAX},
        {"retry", no_argument, 0, OPT_RETRY},
        {"init-pts", required_argument, 0, OPT_PTS},
        {"init-box", required_argument, 0, OPT_BOX},
        {"csv", required_argument, 0, OPT_CSV},
        {"jsonl", required_argument, 0, OPT_JSONL},
        {"landmarks", no_argument, 0, OPT_LMK},
        {"osc", required_argument, 0, OPT_OSC},
        {"overlay", required_argument, 0, OPT_OVERLAY},
        {"face", required_argument, 0, OPT_FACE},
        {"avatar", required_argument, 0, OPT_AVATAR},
        {"avatar-model", required_argument, 0, OPT_AVATAR_MODEL},
        {"credit", required_argument, 0, OPT_CREDIT},
        {"snapshot", required_argument, 0, OPT_SNAP},
        {"snapshot-every", required_argument, 0, OPT_SNAP_EVERY},
        {"n-init", required_argument, 0, OPT_NINIT},
        {"lost-spread", required_argument, 0, OPT_SPREAD},
        {"lost-jump", required_argument, 0, OPT_JUMP},
        {"smooth", required_argument, 0, OPT_SMOOTH},
        {"no-refine2d", no_argument, 0, OPT_R2D_OFF},
        {"refine2d-smooth", required_argument, 0, OPT_R2D_SMOOTH},
        {"no-verify", no_argument, 0, OPT_NO_VERIFY},
        {"scalar", no_argument, 0, OPT_SCALAR},
        {"kernels", required_argument, 0, OPT_KERNELS},
        {"quiet", no_argument, 0, OPT_QUIET},
        {"no-crop", no_argument, 0, OPT_NO_CROP},
        {"search", no_argument, 0, OPT_SEARCH},
        {"progress", no_argument, 0, OPT_PROGRESS},
        {"redetect", required_argument, 0, OPT_REDETECT},
        {"predictor", required_argument, 0, OPT_PREDICTOR},
        {"help", no_argument, 0, OPT_HELP},
        {0, 0, 0, 0}};
    memset(o, 0, sizeof *o);
    o->vo.snapshot_every = 30;
    o->so.want_channels = FMIO_GRAY;
    fm_tracker_config_default(&o->cfg);
    if (fmio_version_option(argc, argv, "fmtrack"))
        return 0;
    /* the library reads no environment: the kernel cap of FM_KERNELS is the
     * tool's (--kernels overrides it) */
    const char *env = getenv("FM_KERNELS");
    if (env && *env && fm_kernels_parse(env, &o->cfg.max_kernels) != FM_OK) {
        fprintf(stderr, "fmtrack: FM_KERNELS=%s: expected best, scalar, sse2, ssse3, sse4.1, avx2 or neon\n",
                env);
        return 2;
    }
    int c;
    while ((c = getopt_long(argc, argv, "h", lopts, NULL)) != -1) {
        if (c == OPT_HELP || c == 'h') {
            usage(stdout);
            return 0;
        }
        if (set_option(o, c, optarg))
            return 2;
    }
    if (optind != argc - 1) {
        fprintf(stderr, optind >= argc ? "fmtrack: no SOURCE given\n"
                                       : "fmtrack: one SOURCE only (got '%s' too)\n",
                optind < argc ? argv[optind + 1] : "");
        usage(stderr);
        return 2;
    }
    o->spec = argv[optind];
    /* the overlay and snapshots show a colour source in colour; the tracker
     * reads the same gray frames either way */
    o->so.want_colour = o->vo.overlay_path || o->vo.snapshot_dir;
    /* Only the face's pixels are decoded when nothing shows the frame
     * (docs/fmtrack.md, "Decoding only the face"), and a YUYV camera's Y is
     * read in place when nothing draws from the frame at all. */
    o->crop = !o->no_crop && !o->vo.overlay_path && !o->vo.snapshot_dir;
    o->cfg.footprint = o->crop;
    o->so.luma_in_place = o->crop && !o->vo.avatar_path;
    return check_options(o) ? 2 : -1;
}

/* Loads the model into trk and sets how the first face is found (--init-pts,
 * --init-box, --search, else the detector). 0, or 1 with a message (trk
 * closed). */
static int open_tracker(const options *o, fmtk_tracker *trk, char *err, size_t err_size)
{
    if (fmtk_open(trk, o->model_path, &o->cfg, err, err_size)) {
        fprintf(stderr, "fmtrack: %s\n", err);
        return 1;
    }
    int n_lmk = trk->info.n_landmarks;
    if (o->pts_path) {
        float *xy = NULL;
        int n = 0;
        if (fmio_pts_read(o->pts_path, n_lmk, &xy, &n, err, err_size)) {
            fprintf(stderr, "fmtrack: --init-pts: %s\n", err);
            fmtk_close(trk);
            return 1;
        }
        memcpy(trk->init_pts, xy, sizeof(float) * 2 * (size_t)n);
        trk->have_init_pts = 1;
        free(xy);
        float b[4];
        if (!fmtk_bbox(trk->init_pts, n_lmk, b) || b[2] < 2 || b[3] < 2) {
            fprintf(stderr, "fmtrack: --init-pts %s: the points span less than 2 px (all on "
                            "one pixel or one line): not a face\n", o->pts_path);
            fmtk_close(trk);
            return 1;
        }
    }
    /* The runtime's automatic acquisition, on the first frame and after a loss. */
    trk->auto_search = o->search;
    if (o->detect && fmtk_open_detector(trk, o->predictor, o->redetect, err, err_size)) {
        fprintf(stderr, "fmtrack: %s\n", err);
        fmtk_close(trk);
        return 1;
    }
    if (o->have_box) {
        memcpy(trk->init_box, o->box, sizeof o->box);
        trk->have_init_box = 1;
    } else if (o->pts_path) {
        /* The first face's box is the last resort of re-acquisition. */
        trk->have_init_box = fmtk_bbox(trk->init_pts, n_lmk, trk->init_box);
    }
    return 0;
}

/* Installs the stop signals, then opens the source (with --retry, waiting
 * for a busy or missing camera). 0; 1 on an error, -1 when a signal stopped
 * the wait (not an error); a message either way. */
static int open_source(const options *o, int camera, fmio_source **src, char *err, size_t err_size)
{
    if (!strcmp(o->spec, "-"))
        g_devnull = open("/dev/null", O_RDONLY);
    struct sigaction sa; /* no SA_RESTART: a blocking read returns EINTR */
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
    signal(SIGPIPE, SIG_IGN); /* a closed pipe shows up as a write error */

    fm_status st;
    while ((st = fmio_source_open(o->spec, &o->so, src, err, err_size)) != FM_OK) {
        if (!(o->retry && camera && st == FM_E_IO) || g_stop)
            break;
        fprintf(stderr, "fmtrack: %s; retrying (--retry)\n", err);
        nap(1.0);
    }
    if (st != FM_OK && g_stop) {
        fprintf(stderr, "fmtrack: %s: stopped while waiting for the camera\n", o->spec);
        return -1;
    }
    if (st != FM_OK) {
        fprintf(stderr, "fmtrack: %s\n", err);
        return 1;
    }
    return 0;
}

/* Whether the start given can find a face in a w x h frame: most --init-pts
 * points and the --init-box centre inside it (a face cut by the border is
 * fine; one outside would only give lost frames). 0, or 1 with a message. */
static int check_start(const options *o, const fmtk_tracker *trk, int w, int h)
{
    if (o->pts_path) {
        int n = trk->info.n_landmarks, in = 0;
        for (int i = 0; i < n; i++) {
            float x = trk->init_pts[2 * i], y = trk->init_pts[2 * i + 1];
            in += x >= 0 && y >= 0 && x < (float)w && y < (float)h;
        }
        if (2 * in < n) {
            fprintf(stderr, "fmtrack: --init-pts %s: only %d of its %d points are inside the "
                            "%dx%d frame\n", o->pts_path, in, n, w, h);
            return 1;
        }
    }
    if (o->have_box) {
        const float *b = o->box;
        float cx = b[0] + 0.5f * b[2], cy = b[1] + 0.5f * b[3];
        if (!(cx >= 0 && cy >= 0 && cx < (float)w && cy < (float)h)) {
            fprintf(stderr, "fmtrack: --init-box %g,%g,%g,%g: its centre (%g, %g) is outside "
                            "the %dx%d frame\n", (double)b[0], (double)b[1], (double)b[2],
                    (double)b[3], (double)cx, (double)cy, w, h);
            return 1;
        }
    }
    return 0;
}

/* The rendered views, then the motion outputs: every input (--face,
 * --avatar-model, the video paths, the snapshot folder, --osc) is checked
 * before the first output file is opened, and the files are written to
 * temporaries renamed at the end (outfile.h). 0, or 1 with a message. */
static int open_outputs(options *o, int camera, const fmtk_tracker *trk, const fmio_source *src,
                        fmtk_outputs *out, fmtk_view **view, char *err, size_t err_size)
{
    const char *csv = o->oo.csv_path, *jsonl = o->oo.jsonl_path;
    /* Live input, or a program reading our stdout: every frame at once. */
    o->oo.flush_each = camera || !strcmp(o->spec, "-") || (csv && !strcmp(csv, "-")) ||
                       (jsonl && !strcmp(jsonl, "-"));
    o->vo.fps = fmio_source_fps(src);
    if ((o->vo.overlay_path || o->vo.avatar_path || o->vo.snapshot_dir) &&
        fmtk_view_open(view, &o->vo, trk, err, err_size)) {
        fprintf(stderr, "fmtrack: %s\n", err);
        return 1;
    }
    if (fmtk_outputs_open(out, &o->oo, trk->info.n_expr, fmtk_expr_names(trk),
                          trk->info.n_landmarks, err, err_size)) {
        fprintf(stderr, "fmtrack: %s\n", err);
        return 1;
    }
    return 0;
}

/* check_start before any output is opened, when the source knows its frame
 * size (Y4M, camera); else the loop checks the first frame. 0, or 1. */
static int start_known(const options *o, const fmtk_tracker *trk, const fmio_source *src)
{
    int w = 0, h = 0;
    fmio_source_size(src, &w, &h);
    return w > 0 && h > 0 ? check_start(o, trk, w, h) : 0;
}

/* What the loop counted, for the summary. */
typedef struct {
    long n_in, n_tracked, n_lost, n_skipped;
    double t0;
    int status_shown;  /* a status line was printed */
    int start_checked; /* check_start passed on the first frame's size */
} loop_counts;

/* The status line of the current frame, at most 4 (terminal) or 1 per
 * second; fps is the rate over the last second (or since the start). */
typedef struct {
    int on, tty;
    double t_status, t_fps, fps;
    long fps_frames;
} status_line;

/* Returns 1 when it printed the line. */
static int status_update(status_line *sl, const loop_counts *lc, long frame, int tracked,
                         int searching, float conf)
{
    sl->fps_frames++;
    double tn = now_s();
    if (tn - sl->t_fps >= 1.0) {
        sl->fps = (double)sl->fps_frames / (tn - sl->t_fps);
        sl->fps_frames = 0;
        sl->t_fps = tn;
    } else if (sl->fps == 0 && tn > lc->t0) {
        sl->fps = (double)lc->n_in / (tn - lc->t0);
    }
    if (sl->on && tn - sl->t_status >= (sl->tty ? 0.25 : 1.0)) {
        sl->t_status = tn;
        fprintf(stderr, "%sframe %ld  %.1f fps  %s  confidence %.2f%s", sl->tty ? "\r\033[K" : "",
                frame, sl->fps, tracked ? "tracked  " : searching ? "searching" : "lost     ",
                (double)conf, sl->tty ? "" : "\n");
        return 1;
    }
    return 0;
}

/* One frame: on its cropped decode when it is one and the tracker's reads
 * stay inside it, else on its whole decode (fmtk_frame_crop); *im is then
 * the whole frame. 1 tracked, 0 lost, -1 when the whole decode failed (err). */
static int fmtk_track_frame(fmio_source *src, fmio_frame *fr, fm_image *im, fmtk_tracker *trk,
                            fm_result *res, char *err, size_t err_size)
{
    const int whole = fr->valid[0] == 0 && fr->valid[1] == 0 && fr->valid[2] == im->width - 1 &&
                      fr->valid[3] == im->height - 1;
    if (!whole) {
        int r = fmtk_frame_crop(trk, im, fr->valid, res);
        if (r >= 0)
            return r;
        if (fmio_source_refill(src, fr, err, err_size) != FM_OK)
            return -1;
        *im = fr->luma;
    }
    return fmtk_frame(trk, im, res);
}

/* Every frame of the source until its end, a stop signal or --max-frames:
 * track, write, draw. Returns 0, or 1 after an error (message printed). */
static int track_loop(const options *o, int camera, fmtk_tracker *trk, fmio_source **srcp,
                      fmtk_outputs *out, fmtk_view *view, fm_result *res, loop_counts *lc)
{
    char err[1024];
    long index_base = 0, last_index = -1;
    double time_base = 0, last_time = 0;
    const char *spec = o->spec;
    status_line sl = {!o->quiet && (o->progress || isatty(2)), isatty(2), lc->t0, lc->t0, 0, 0};
    while (!g_stop && !(o->max_frames && lc->n_in >= o->max_frames)) {
        fmio_frame fr;
        fm_status st = fmio_source_next(*srcp, &fr, err, sizeof err);
        if (g_stop)
            break; /* the input was cut off by the signal: not a bad frame */
        if (st == FM_E_PARSE) {
            fprintf(stderr, "%sfmtrack: warning: %s: frame %ld skipped: %s\n",
                    lc->status_shown && sl.tty ? "\r\033[K" : "", spec, index_base + fr.index, err);
            lc->n_skipped++;
            lc->n_in++;
            last_index = fr.index;
            continue;
        }
        if (st != FM_OK) {
            if (o->retry && camera) {
                fprintf(stderr, "\nfmtrack: %s; waiting for the camera (--retry)\n", err);
                fmio_source_close(*srcp);
                *srcp = NULL;
                index_base += last_index + 1;
                time_base = last_time;
                while (!g_stop && fmio_source_open(spec, &o->so, srcp, err, sizeof err) != FM_OK)
                    nap(1.0);
                if (!*srcp)
                    break;
                trk->started = 0; /* the face moved meanwhile: start again */
                last_index = -1;
                continue;
            }
            fprintf(stderr, "%sfmtrack: %s: %s; stopping after %ld frames\n",
                    lc->status_shown && sl.tty ? "\n" : "", spec, err, lc->n_in);
            return 1;
        }
        if (fr.eof)
            break;
        if (!lc->start_checked) {
            if (check_start(o, trk, fr.luma.width, fr.luma.height))
                return 1;
            lc->start_checked = 1;
        }
        lc->n_in++;
        last_index = fr.index;
        fm_image im = fr.luma;
        if (fm_image_check(&im) != FM_OK) {
            fprintf(stderr, "fmtrack: warning: %s: frame %ld: not a gray image, skipped\n", spec,
                    index_base + fr.index);
            lc->n_skipped++;
            continue;
        }
        long frame = index_base + fr.index;
        double t = time_base + fr.time_s;
        last_time = t;
        int tracked = fmtk_track_frame(*srcp, &fr, &im, trk, res, err, sizeof err);
        if (tracked < 0) {
            fprintf(stderr, "fmtrack: warning: %s: frame %ld skipped: %s\n", spec, frame, err);
            lc->n_skipped++;
            continue;
        }
        if (o->crop) {
            int box[4];
            fmio_source_set_crop(*srcp, fmtk_next_crop(trk, im.width, im.height, box) ? box : NULL);
        }
        lc->n_tracked += tracked;
        lc->n_lost += !tracked;
        if (fmtk_outputs_frame(out, frame, t, res, err, sizeof err) ||
            (view && fmtk_view_frame(view, &fr.image, &fr.colour, frame, res, err, sizeof err))) {
            fprintf(stderr, "fmtrack: %s\n", err);
            return 1;
        }
        lc->status_shown |= status_update(&sl, lc, frame, tracked, fmtk_searching(trk),
                                          res->confidence);
    }
    return 0;
}

/* The end of a run on stderr: why it stopped and what it counted. */
static void print_summary(const options *o, const fmtk_tracker *trk, const loop_counts *lc)
{
    if (lc->status_shown && isatty(2))
        fputc('\n', stderr);
    if (g_stop && !o->quiet)
        fprintf(stderr, "fmtrack: %s: stopping\n", g_stop == SIGINT ? "interrupted" : "terminated");
    if (o->quiet)
        return;
    double el = now_s() - lc->t0;
    fprintf(stderr,
            "fmtrack: %ld frames: %ld tracked, %ld lost, %ld skipped, %ld restarts after "
            "loss, %ld face searches, %ld detections; %.1f fps\n",
            lc->n_in, lc->n_tracked, lc->n_lost, lc->n_skipped, trk->n_reacquired, trk->n_searches,
            trk->n_detections,
            el > 0 ? (double)(lc->n_tracked + lc->n_lost) / el : 0.0);
    if (o->crop && trk->n_cropped + trk->n_refills > 0) /* a source that crops */
        fprintf(stderr, "fmtrack: %ld frames tracked on a cropped decode, %ld decoded again whole\n",
                trk->n_cropped, trk->n_refills);
}

int main(int argc, char **argv)
{
    options o;
    int rc = parse_options(argc, argv, &o);
    if (rc >= 0)
        return rc;
    char err[1024];
    fmtk_tracker *trk = calloc(1, sizeof *trk);
    if (!trk) {
        fprintf(stderr, "fmtrack: out of memory\n");
        return 1;
    }
    if (open_tracker(&o, trk, err, sizeof err)) {
        free(trk);
        return 1;
    }
    int camera = is_camera_spec(o.spec);
    fmio_source *src = NULL;
    fmtk_outputs *out = calloc(1, sizeof *out);
    fm_result *res = calloc(1, sizeof *res);
    fmtk_view *view = NULL;
    long written = 0; /* frames written to the outputs */
    rc = 0;
    if (!out || !res) {
        fprintf(stderr, "fmtrack: out of memory\n");
        rc = 1;
    } else if ((rc = open_source(&o, camera, &src, err, sizeof err)) != 0) {
        rc = rc > 0;
    } else if (start_known(&o, trk, src)) {
        rc = 1;
    } else if (open_outputs(&o, camera, trk, src, out, &view, err, sizeof err)) {
        rc = 1;
    } else {
        if (!o.quiet)
            fprintf(stderr, "fmtrack: %s: %s\n", o.spec, fmio_source_describe(src));
        loop_counts lc = {0, 0, 0, 0, now_s(), 0, 0};
        rc = track_loop(&o, camera, trk, &src, out, view, res, &lc);
        print_summary(&o, trk, &lc);
        written = lc.n_tracked + lc.n_lost;
    }
    /* A run that failed before writing a frame leaves every output file as
     * it was; otherwise what was tracked is kept (a stop signal included). */
    if (written == 0 && (rc != 0 || g_stop)) {
        fmtk_view_discard(view);
        if (out)
            fmtk_outputs_discard(out);
    } else {
        if (fmtk_view_close(view, err, sizeof err)) {
            fprintf(stderr, "fmtrack: %s\n", err);
            rc = 1;
        }
        if (out && fmtk_outputs_close(out, err, sizeof err)) {
            fprintf(stderr, "fmtrack: %s\n", err);
            rc = 1;
        }
    }
    free(res);
    free(out);
    fmio_source_close(src);
    fmtk_close(trk);
    free(trk);
    return rc;
}
