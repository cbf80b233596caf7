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
#include "image.h"
#include "output.h"
#include "pts.h"
#include "track.h"
#include "video.h"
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
    fprintf(f,
            "usage: fmtrack --model MODEL.bin [options] SOURCE\n"
            "\n"
            "Track a face with a libfm model (Weng et al. 2013) and write its motion.\n"
            "\n"
            "SOURCE: /dev/videoN (V4L2 camera), FILE.y4m, - (Y4M or MJPEG on stdin),\n"
            "        an MJPEG file (concatenated JPEGs), an image, or a folder of images\n"
            "        (sorted by name).\n"
            "\n"
            "Input:\n"
            "  --size WxH          camera frame size (default: the driver's)\n"
            "  --fps N             camera rate; time stamps of MJPEG/folders (default 30)\n"
            "  --max-frames N      stop after N input frames\n"
            "  --retry             camera lost or busy: wait and reopen instead of stopping\n"
            "Starting (one of these):\n"
            "  --init-pts FILE     the first frame's landmarks (ibug .pts, model order)\n"
            "  --init-box X,Y,W,H  a box around the face in the first frame (pixels)\n"
            "  --search            experimental: find the face with the regressor itself\n"
            "                      (a grid of boxes, a few hundred ms per try; it can lock\n"
            "                      onto a wrong place with a weak model: check the overlay)\n"
            "  After a loss the tracker restarts by itself from the last tracked face\n"
            "  (then the --init-box, or a new --search), without restarting fmtrack.\n"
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
            "  --snapshot-every N  (default 30)\n"
            "Tracker:\n"
            "  --n-init L          initial shapes per frame (default 5)\n"
            "  --lost-spread PX    lost when the L results spread more than PX pixels\n"
            "                      (default 12; lower it for small frames)\n"
            "  --smooth FRAMES     temporal filter of the motion: time constant at rest,\n"
            "                      in frames; adaptive, fast motion is not held back\n"
            "                      (default %g; 0: off, the raw regression result)\n"
            "  --no-verify         the model's face verifier reports but does not decide\n"
            "                      (docs/runtime.md)\n"
            "  --scalar            scalar kernels only\n"
            "Terminal:\n"
            "  --quiet             no status line or summary\n"
            "  --progress          status line even when stderr is not a terminal\n"
            "  --help\n"
            "\n"
            "Exit status: 0 done, 1 error (message on stderr), 2 bad usage.\n",
            (double)FM_SMOOTH_DEFAULT);
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int parse_long(const char *s, long lo, long hi, long *out)
{
    char *end;
    errno = 0;
    long v = strtol(s, &end, 10);
    if (errno || end == s || *end || v < lo || v > hi)
        return -1;
    *out = v;
    return 0;
}

static int parse_floats(const char *s, int n, float *out, char sep)
{
    const char *p = s;
    for (int i = 0; i < n; i++) {
        char *end;
        errno = 0;
        double v = strtod(p, &end);
        if (errno || end == p || !isfinite(v))
            return -1;
        out[i] = (float)v;
        p = end;
        if (i < n - 1) {
            if (*p != sep)
                return -1;
            p++;
        }
    }
    return *p ? -1 : 0;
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
    OPT_CREDIT, OPT_SNAP, OPT_SNAP_EVERY, OPT_NINIT, OPT_SPREAD, OPT_SMOOTH, OPT_SCALAR, OPT_QUIET, OPT_SEARCH,
    OPT_PROGRESS, OPT_NO_VERIFY,
    OPT_HELP
};

int main(int argc, char **argv)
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
        {"smooth", required_argument, 0, OPT_SMOOTH},
        {"no-verify", no_argument, 0, OPT_NO_VERIFY},
        {"scalar", no_argument, 0, OPT_SCALAR},
        {"quiet", no_argument, 0, OPT_QUIET},
        {"search", no_argument, 0, OPT_SEARCH},
        {"progress", no_argument, 0, OPT_PROGRESS},
        {"help", no_argument, 0, OPT_HELP},
        {0, 0, 0, 0}};
    const char *model_path = NULL, *pts_path = NULL;
    fmtk_output_opts oo;
    fmtk_view_opts vo;
    memset(&oo, 0, sizeof oo);
    memset(&vo, 0, sizeof vo);
    vo.snapshot_every = 30;
    fmio_source_opts so;
    memset(&so, 0, sizeof so);
    so.want_channels = FMIO_GRAY;
    int have_box = 0, retry = 0, quiet = 0, progress = 0, search = 0;
    float box[4] = {0, 0, 0, 0};
    long max_frames = 0, v;
    fm_tracker_config cfg;
    fm_tracker_config_default(&cfg);

    int c;
    while ((c = getopt_long(argc, argv, "h", lopts, NULL)) != -1) {
        switch (c) {
        case OPT_MODEL: model_path = optarg; break;
        case OPT_SIZE: {
            int w = 0, h = 0;
            char x = 0, extra = 0;
            if (sscanf(optarg, "%d%c%d%c", &w, &x, &h, &extra) != 3 || (x != 'x' && x != 'X') ||
                w < 1 || h < 1 || w > 16384 || h > 16384) {
                fprintf(stderr, "fmtrack: --size %s: expected WxH, e.g. 640x480\n", optarg);
                return 2;
            }
            so.width = w;
            so.height = h;
            break;
        }
        case OPT_FPS: {
            float f;
            if (parse_floats(optarg, 1, &f, ',') || f <= 0 || f > 1000) {
                fprintf(stderr, "fmtrack: --fps %s: expected a rate in (0, 1000]\n", optarg);
                return 2;
            }
            so.fps = f;
            break;
        }
        case OPT_MAX:
            if (parse_long(optarg, 1, 2000000000L, &max_frames)) {
                fprintf(stderr, "fmtrack: --max-frames %s: expected a positive count\n", optarg);
                return 2;
            }
            break;
        case OPT_RETRY: retry = 1; break;
        case OPT_PTS: pts_path = optarg; break;
        case OPT_BOX:
            if (parse_floats(optarg, 4, box, ',') || box[2] <= 0 || box[3] <= 0) {
                fprintf(stderr, "fmtrack: --init-box %s: expected X,Y,W,H with W, H > 0\n",
                        optarg);
                return 2;
            }
            have_box = 1;
            break;
        case OPT_CSV: oo.csv_path = optarg; break;
        case OPT_JSONL: oo.jsonl_path = optarg; break;
        case OPT_LMK: oo.landmarks = 1; break;
        case OPT_OSC: oo.osc = optarg; break;
        case OPT_OVERLAY: vo.overlay_path = optarg; break;
        case OPT_FACE: vo.face_path = optarg; break;
        case OPT_AVATAR: vo.avatar_path = optarg; break;
        case OPT_AVATAR_MODEL: vo.avatar_model = optarg; break;
        case OPT_CREDIT: vo.credit = optarg; break;
        case OPT_SNAP: vo.snapshot_dir = optarg; break;
        case OPT_SNAP_EVERY:
            if (parse_long(optarg, 1, 1000000, &v)) {
                fprintf(stderr, "fmtrack: --snapshot-every %s: expected a positive count\n",
                        optarg);
                return 2;
            }
            vo.snapshot_every = (int)v;
            break;
        case OPT_NINIT:
            if (parse_long(optarg, 1, FM_MAX_L, &v)) {
                fprintf(stderr, "fmtrack: --n-init %s: expected 1..%d\n", optarg, FM_MAX_L);
                return 2;
            }
            cfg.n_init = (int)v;
            break;
        case OPT_SPREAD: {
            float f;
            if (parse_floats(optarg, 1, &f, ',') || f <= 0) {
                fprintf(stderr, "fmtrack: --lost-spread %s: expected pixels > 0\n", optarg);
                return 2;
            }
            cfg.lost_spread_px = f;
            break;
        }
        case OPT_SMOOTH: {
            float f;
            if (parse_floats(optarg, 1, &f, ',') || !(f >= 0 && f <= 1000)) {
                fprintf(stderr, "fmtrack: --smooth %s: expected frames in 0..1000\n", optarg);
                return 2;
            }
            cfg.smooth = f;
            break;
        }
        case OPT_SCALAR: cfg.force_scalar = 1; break;
        case OPT_NO_VERIFY: cfg.verify = 0; break;
        case OPT_QUIET: quiet = 1; break;
        case OPT_SEARCH: search = 1; break;
        case OPT_PROGRESS: progress = 1; break;
        case OPT_HELP:
        case 'h': usage(stdout); return 0;
        default: usage(stderr); return 2;
        }
    }
    if (optind != argc - 1) {
        fprintf(stderr, optind >= argc ? "fmtrack: no SOURCE given\n"
                                       : "fmtrack: one SOURCE only (got '%s' too)\n",
                optind < argc ? argv[optind + 1] : "");
        usage(stderr);
        return 2;
    }
    const char *spec = argv[optind];
    if (!model_path) {
        fprintf(stderr, "fmtrack: --model MODEL.bin is required\n");
        return 2;
    }
    if (oo.csv_path && oo.jsonl_path && !strcmp(oo.csv_path, "-") && !strcmp(oo.jsonl_path, "-")) {
        fprintf(stderr, "fmtrack: --csv - and --jsonl - cannot both go to stdout\n");
        return 2;
    }
    if (!pts_path && !have_box && !search) {
        fprintf(stderr, "fmtrack: how should the face be found on the first frame? Give "
                        "--init-pts FILE (its landmarks), --init-box X,Y,W,H, or --search "
                        "(experimental automatic acquisition)\n");
        return 2;
    }
    if (vo.avatar_path && !vo.avatar_model && !vo.face_path) {
        fprintf(stderr, "fmtrack: --avatar needs --avatar-model M.fmf (or --face USER.fmf)\n");
        return 2;
    }

    char err[1024];
    fmtk_tracker *trk = calloc(1, sizeof *trk);
    if (!trk) {
        fprintf(stderr, "fmtrack: out of memory\n");
        return 1;
    }
    if (fmtk_open(trk, model_path, &cfg, err, sizeof err)) {
        fprintf(stderr, "fmtrack: %s\n", err);
        free(trk);
        return 1;
    }
    int n_lmk = trk->info.n_landmarks;
    if (pts_path) {
        float *xy = NULL;
        int n = 0;
        if (fmio_pts_read(pts_path, n_lmk, &xy, &n, err, sizeof err)) {
            fprintf(stderr, "fmtrack: --init-pts: %s\n", err);
            fmtk_close(trk);
            free(trk);
            return 1;
        }
        memcpy(trk->init_pts, xy, sizeof(float) * 2 * (size_t)n);
        trk->have_init_pts = 1;
        free(xy);
    }
    /* The runtime's automatic acquisition, on the first frame and after a loss. */
    trk->auto_search = search;
    if (have_box) {
        memcpy(trk->init_box, box, sizeof box);
        trk->have_init_box = 1;
    } else if (pts_path) {
        /* The first face's box is the last resort of re-acquisition. */
        trk->have_init_box = fmtk_bbox(trk->init_pts, n_lmk, trk->init_box);
    }

    int camera = is_camera_spec(spec);
    int rc = 0;
    fmio_source *src = NULL;
    fmtk_outputs *out = calloc(1, sizeof *out);
    fmtk_view *view = NULL;

    if (!strcmp(spec, "-"))
        g_devnull = open("/dev/null", O_RDONLY);
    struct sigaction sa; /* no SA_RESTART: a blocking read returns EINTR */
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
    signal(SIGPIPE, SIG_IGN); /* a closed pipe shows up as a write error */

    fm_status st;
    while ((st = fmio_source_open(spec, &so, &src, err, sizeof err)) != FM_OK) {
        if (!(retry && camera && st == FM_E_IO) || g_stop)
            break;
        fprintf(stderr, "fmtrack: %s; retrying (--retry)\n", err);
        nap(1.0);
    }
    if (st != FM_OK && g_stop) {
        fprintf(stderr, "fmtrack: %s: stopped while waiting for the camera\n", spec);
        goto done;
    }
    if (st != FM_OK || !out) {
        fprintf(stderr, "fmtrack: %s\n", out ? err : "out of memory");
        rc = 1;
        goto done;
    }
    /* Live input, or a program reading our stdout: every frame at once. */
    oo.flush_each = camera || !strcmp(spec, "-") || (oo.csv_path && !strcmp(oo.csv_path, "-")) ||
                    (oo.jsonl_path && !strcmp(oo.jsonl_path, "-"));
    if (fmtk_outputs_open(out, &oo, trk->info.n_expr, fmtk_expr_names(trk), n_lmk, err,
                          sizeof err)) {
        fprintf(stderr, "fmtrack: %s\n", err);
        rc = 1;
        goto done;
    }
    vo.fps = fmio_source_fps(src);
    if ((vo.overlay_path || vo.avatar_path || vo.snapshot_dir) &&
        fmtk_view_open(&view, &vo, trk, err, sizeof err)) {
        fprintf(stderr, "fmtrack: %s\n", err);
        rc = 1;
        goto done;
    }
    int status_line = !quiet && (progress || isatty(2));
    int tty = isatty(2);
    if (!quiet)
        fprintf(stderr, "fmtrack: %s: %s\n", spec, fmio_source_describe(src));

    long n_in = 0, n_tracked = 0, n_lost = 0, n_skipped = 0, index_base = 0, last_index = -1;
    double time_base = 0, last_time = 0, t0 = now_s(), t_status = t0, t_fps = t0;
    long fps_frames = 0;
    int status_shown = 0;
    double fps = 0;
    float conf = 0;
    fm_result *res = calloc(1, sizeof *res);
    if (!res) {
        fprintf(stderr, "fmtrack: out of memory\n");
        rc = 1;
        goto done;
    }
    while (!g_stop && !(max_frames && n_in >= max_frames)) {
        fmio_frame fr;
        st = fmio_source_next(src, &fr, err, sizeof err);
        if (g_stop)
            break; /* the input was cut off by the signal: not a bad frame */
        if (st == FM_E_PARSE) {
            fprintf(stderr, "%sfmtrack: warning: %s: frame %ld skipped: %s\n",
                    status_shown && tty ? "\r\033[K" : "", spec, index_base + fr.index, err);
            n_skipped++;
            n_in++;
            last_index = fr.index;
            continue;
        }
        if (st != FM_OK) {
            if (g_stop)
                break;
            if (retry && camera) {
                fprintf(stderr, "\nfmtrack: %s; waiting for the camera (--retry)\n", err);
                fmio_source_close(src);
                src = NULL;
                index_base += last_index + 1;
                time_base = last_time;
                while (!g_stop && fmio_source_open(spec, &so, &src, err, sizeof err) != FM_OK)
                    nap(1.0);
                if (!src)
                    break;
                trk->started = 0; /* the face moved meanwhile: start again */
                last_index = -1;
                continue;
            }
            fprintf(stderr, "%sfmtrack: %s: %s; stopping after %ld frames\n",
                    status_shown && tty ? "\n" : "", spec, err, n_in);
            rc = 1;
            break;
        }
        if (fr.eof)
            break;
        n_in++;
        last_index = fr.index;
        fm_image im;
        if (fmio_image_as_fm(&fr.image, &im) != FM_OK) {
            fprintf(stderr, "fmtrack: warning: %s: frame %ld: not a gray image, skipped\n", spec,
                    index_base + fr.index);
            n_skipped++;
            continue;
        }
        long frame = index_base + fr.index;
        double t = time_base + fr.time_s;
        last_time = t;
        int tracked = fmtk_frame(trk, &im, res);
        n_tracked += tracked;
        n_lost += !tracked;
        conf = res->confidence;
        if (fmtk_outputs_frame(out, frame, t, res, err, sizeof err)) {
            fprintf(stderr, "fmtrack: %s\n", err);
            rc = 1;
            break;
        }
        if (view && fmtk_view_frame(view, &fr.image, frame, res, err, sizeof err)) {
            fprintf(stderr, "fmtrack: %s\n", err);
            rc = 1;
            break;
        }
        fps_frames++;
        double tn = now_s();
        if (tn - t_fps >= 1.0) {
            fps = (double)fps_frames / (tn - t_fps);
            fps_frames = 0;
            t_fps = tn;
        } else if (fps == 0 && tn > t0) {
            fps = (double)n_in / (tn - t0);
        }
        if (status_line && tn - t_status >= (tty ? 0.25 : 1.0)) {
            t_status = tn;
            status_shown = 1;
            fprintf(stderr, "%sframe %ld  %.1f fps  %s  confidence %.2f%s", tty ? "\r\033[K" : "",
                    frame, fps, tracked ? "tracked" : "lost   ", (double)conf, tty ? "" : "\n");
        }
    }
    if (status_shown && tty)
        fputc('\n', stderr);
    if (g_stop && !quiet)
        fprintf(stderr, "fmtrack: %s: stopping\n", g_stop == SIGINT ? "interrupted" : "terminated");
    if (!quiet) {
        double el = now_s() - t0;
        fprintf(stderr,
                "fmtrack: %ld frames: %ld tracked, %ld lost, %ld skipped, %ld restarts after "
                "loss, %ld face searches; %.1f fps\n",
                n_in, n_tracked, n_lost, n_skipped, trk->n_reacquired, trk->n_searches,
                el > 0 ? (double)(n_tracked + n_lost) / el : 0.0);
    }
    free(res);
done:
    if (view && fmtk_view_close(view, err, sizeof err)) {
        fprintf(stderr, "fmtrack: %s\n", err);
        rc = 1;
    }
    if (out && fmtk_outputs_close(out, err, sizeof err)) {
        fprintf(stderr, "fmtrack: %s\n", err);
        rc = 1;
    }
    free(out);
    fmio_source_close(src);
    fmtk_close(trk);
    free(trk);
    return rc;
}
