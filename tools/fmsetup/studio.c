/*
 * studio.c - fmsetup studio: the setup steps in a local web page
 * (docs/setup-studio.md). A small HTTP server (GNU libmicrohttpd, built
 * only when `pkg-config libmicrohttpd` finds it) serves one page, embedded
 * in the binary (studio.html), with three parts:
 *   Capture         the camera's MJPEG preview, the protocol's shot list with
 *                   its instructions and a countdown; saves through
 *                   fmsetup_capture_save (capture.c), as `fmsetup capture`
 *   Review          every shot with its landmarks; fmsetup_label (label.c)
 *                   places the missing ones and names the suspects with their
 *                   residuals; dragged points are saved as the shot's .pts
 *   Train and try   fmtrain as a child process, its progress and ETA
 *                   streamed to the page; then the live preview tracked by
 *                   the new model (fm_track) and a face drawn from the
 *                   tracked landmarks
 *
 * Safety, because a web server on a workstation with a camera is reachable
 * by every web page the user opens and, unless loopback, by the network:
 *  - it listens on 127.0.0.1 only, unless --listen ADDR (which warns), and
 *    then answers only requests whose Host is a loopback name (a page of
 *    another site whose name was rebound to 127.0.0.1 gets 421);
 *  - a random per-session token, printed on the terminal (and in the
 *    address to open, after '#', which the browser never sends), must come
 *    in the X-Studio-Token header of every request that changes anything
 *    (every POST; GET never changes anything). A custom header cannot be
 *    sent by another site's page without a CORS preflight, which the server
 *    never grants;
 *  - files are served from DIR only: a path with "..", an absolute one, a
 *    backslash or any '%' (percent-decoding is turned off, so no encoded
 *    climb can be decoded later) is refused, and the resolved path must be
 *    a regular file under DIR's resolved path (no symbolic link out);
 *  - request bodies are bounded (STUDIO_MAX_BODY), every number is parsed
 *    strictly (io/number.h) and every name checked against the manifest.
 */
#include <stdio.h>
#include <string.h>

#include "fmsetup.h"

void fmsetup_studio_usage(FILE *fp)
{
    fprintf(fp,
            "usage: fmsetup studio DIR [--source SRC] [options]\n"
            "\n"
            "studio: a local web page for the whole setup: capture the protocol's shots\n"
            "  from SRC with instructions and a countdown, review and drag every shot's\n"
            "  landmarks (placed by fmsetup label's code, suspects listed with their fit\n"
            "  residuals), run fmtrain with its progress, then try the model on the live\n"
            "  preview. Prints the address to open (with the session's token).\n"
            "\n"
            "options:\n"
            "  --source SRC      the camera or any fmtrack source (a file source loops at its\n"
            "                    frame rate); without it: review and training only\n"
            "  --model FILE      the face model for a new DIR (as fmsetup capture)\n"
            "  --port N          the TCP port (default 8765; 0: any free port)\n"
            "  --listen ADDR     listen on ADDR instead of 127.0.0.1 (an IPv4 or IPv6\n"
            "                    address; anything but loopback warns: other machines can\n"
            "                    then see the camera and the shots)\n"
            "  --lighting TAG    the lighting tag the page starts with (default room)\n"
            "  --size WxH        camera: the size to ask for\n"
            "Needs a build with libmicrohttpd (Debian libmicrohttpd-dev); exit status 4\n"
            "without it.\n");
}

#ifndef FM_HAVE_MHD

int fmsetup_studio_main(int argc, char **argv, const char *argv0)
{
    (void)argc;
    (void)argv;
    (void)argv0;
    fprintf(stderr, "fmsetup: studio: this fmsetup was built without libmicrohttpd (install "
                    "libmicrohttpd-dev and rebuild); the same steps on the terminal: fmsetup "
                    "capture, fmsetup label, fmtrain\n");
    return 4;
}

#else /* FM_HAVE_MHD */

#include <arpa/inet.h>
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <math.h>
#include <microhttpd.h>
#include <netinet/in.h>
#include <pthread.h>
#include <signal.h>
#include <spawn.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdlib.h>
#include <strings.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "detect/detect.h"
#include "io/file.h"
#include "io/number.h"
#include "io/pts.h"
#include "io/setup.h"
#include "io/video.h"

#include "fmsetup/studio_page.h" /* generated from studio.html (Makefile) */

extern char **environ;

#define STUDIO_MAX_BODY (256u << 10) /* a .pts of FM_MAX_LANDMARKS points is ~4 KB */
#define STUDIO_LOG_MAX 16384         /* the job log kept for the page (its end) */
#define STUDIO_JPEG_QUALITY 80
#define STUDIO_RETRY_FRAMES 10       /* a lost face is searched for every this many frames */
#define STUDIO_BOUNDARY "fmstudioframe"

enum { JOB_NONE, JOB_LABEL, JOB_TRAIN };

typedef struct studio {
    char *dir;                       /* as given */
    char dir_real[PATH_MAX];         /* resolved, for the containment check */
    char token[33];
    int loopback;                    /* listening on a loopback address only */
    const char *source_spec;
    fmio_source_opts source_opts;
    char fmtrain[PATH_MAX + 16];
    char lighting[FMSETUP_TAG_MAX + 1];
    volatile sig_atomic_t running;

    /* the camera: the latest frame, under mu; cv on each new one */
    pthread_mutex_t mu;
    pthread_cond_t cv;
    pthread_t cam_thread;
    int cam_started;
    int live;                        /* a V4L2 camera (else a looping file) */
    char source_desc[256], source_err[1100];
    fmio_image frame;                /* RGB */
    uint8_t *jpeg;
    size_t jpeg_len;
    long seq;                        /* frames published; 0 = none yet */

    /* the tracker of "try": the model and tracker under trk_mu (the camera
     * thread tracks with it, a finished training swaps it), the latest
     * result under mu */
    pthread_mutex_t trk_mu;
    void *model_mem, *tracker_mem;
    fm_model *model;
    fm_tracker *tracker;
    int tracking;                    /* started and not lost */
    long since_start;
    fmd_detector *det;               /* the camera thread's, opened when needed */
    int det_failed;
    int res_state;                   /* 0 no model, 1 tracked, 2 searching */
    fm_result res;
    int res_w, res_h;

    /* capture (fmsetup_capture_*), under cap_mu */
    pthread_mutex_t cap_mu;
    fmsetup_capture *cap;
    char cap_err[1100];

    /* the one job at a time (label or train), under job_mu */
    pthread_mutex_t job_mu;
    pthread_t job_thread;
    int job_joinable;
    int job_kind, job_running, job_rc;
    pid_t child;
    char job_log[STUDIO_LOG_MAX + 1];
    int stage, n_stages, fern, n_ferns, stages_done;
    double elapsed, eta;
    char *train_argv[24];
    char train_args[24][32];
    fmsetup_label_report rep;
    int have_rep;
} studio;

static studio g;

/* --- small helpers ------------------------------------------------------- */

typedef struct sbuf {
    char *p;
    size_t n, cap;
    int oom;
} sbuf;

static void sb_add(sbuf *b, const char *s, size_t n)
{
    if (b->oom)
        return;
    if (b->n + n + 1 > b->cap) {
        size_t cap = b->cap ? b->cap : 1024;
        while (cap < b->n + n + 1)
            cap *= 2;
        char *p = realloc(b->p, cap);
        if (!p) {
            b->oom = 1;
            return;
        }
        b->p = p;
        b->cap = cap;
    }
    memcpy(b->p + b->n, s, n);
    b->n += n;
    b->p[b->n] = 0;
}

static void sb_printf(sbuf *b, const char *fmt, ...)
{
    char tmp[1024];
    va_list ap;
    va_start(ap, fmt);
    int n = vsnprintf(tmp, sizeof tmp, fmt, ap);
    va_end(ap);
    if (n < 0)
        return;
    if ((size_t)n < sizeof tmp) {
        sb_add(b, tmp, (size_t)n);
        return;
    }
    char *big = malloc((size_t)n + 1);
    if (!big) {
        b->oom = 1;
        return;
    }
    va_start(ap, fmt);
    vsnprintf(big, (size_t)n + 1, fmt, ap);
    va_end(ap);
    sb_add(b, big, (size_t)n);
    free(big);
}

/* One request's state: its body, bounded by STUDIO_MAX_BODY. */
typedef struct request {
    sbuf body;
    int too_big;
} request;

/* A JSON string (quoted, escaped; NULL is null). */
static void sb_json_str(sbuf *b, const char *s)
{
    if (!s) {
        sb_add(b, "null", 4);
        return;
    }
    sb_add(b, "\"", 1);
    for (const unsigned char *p = (const unsigned char *)s; *p; p++) {
        if (*p == '"' || *p == '\\') {
            char e[2] = {'\\', (char)*p};
            sb_add(b, e, 2);
        } else if (*p < 0x20) {
            sb_printf(b, "\\u%04x", *p);
        } else {
            sb_add(b, (const char *)p, 1);
        }
    }
    sb_add(b, "\"", 1);
}

/* A float as JSON (non-finite as null). */
static void sb_json_num(sbuf *b, double v)
{
    if (isfinite(v))
        sb_printf(b, "%.6g", v);
    else
        sb_add(b, "null", 4);
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + ts.tv_nsec * 1e-9;
}

/* The end of the job log keeps the newest lines (under job_mu). */
static void job_log_add(const char *s)
{
    size_t n = strlen(s), have = strlen(g.job_log);
    if (n >= STUDIO_LOG_MAX) {
        s += n - STUDIO_LOG_MAX / 2;
        n = STUDIO_LOG_MAX / 2;
    }
    if (have + n > STUDIO_LOG_MAX) {
        size_t drop = have + n - STUDIO_LOG_MAX;
        memmove(g.job_log, g.job_log + drop, have - drop + 1);
        have -= drop;
    }
    memcpy(g.job_log + have, s, n + 1);
}

/* 1 when the two strings are equal, in time independent of where they differ. */
static int token_equal(const char *a, const char *b)
{
    size_t na = strlen(a), nb = strlen(b);
    unsigned d = na != nb;
    for (size_t i = 0; i < na && i < nb; i++)
        d |= (unsigned)(a[i] ^ b[i]);
    return d == 0;
}

static int make_token(char *out)
{
    unsigned char r[16];
    FILE *f = fopen("/dev/urandom", "rb");
    if (!f)
        return -1;
    size_t got = fread(r, 1, sizeof r, f);
    fclose(f);
    if (got != sizeof r)
        return -1;
    for (int i = 0; i < 16; i++)
        snprintf(out + 2 * i, 3, "%02x", r[i]);
    return 0;
}

/* A relative path inside DIR, as a request names it: 1 when acceptable and
 * the resolved file is a regular file under DIR (its path into out). */
static int safe_path(const char *rel, char *out, size_t n)
{
    if (!rel || !*rel || rel[0] == '/' || strchr(rel, '%') || strchr(rel, '\\') ||
        strlen(rel) > 512)
        return 0;
    for (const char *p = rel; *p; p++) {
        if ((unsigned char)*p < 0x20)
            return 0;
        /* a ".." path component anywhere */
        if ((p == rel || p[-1] == '/') && p[0] == '.' && p[1] == '.' && (p[2] == '/' || !p[2]))
            return 0;
    }
    char joined[PATH_MAX + 600];
    snprintf(joined, sizeof joined, "%s/%s", g.dir_real, rel);
    char real[PATH_MAX];
    if (!realpath(joined, real))
        return 0;
    size_t nd = strlen(g.dir_real);
    if (strncmp(real, g.dir_real, nd) != 0 || real[nd] != '/')
        return 0;
    struct stat sb;
    if (stat(real, &sb) != 0 || !S_ISREG(sb.st_mode))
        return 0;
    snprintf(out, n, "%s", real);
    return 1;
}

/* --- responses ----------------------------------------------------------- */

static enum MHD_Result send_buf(struct MHD_Connection *c, unsigned status, const char *type,
                                const void *data, size_t len)
{
    struct MHD_Response *r =
        MHD_create_response_from_buffer(len, (void *)data, MHD_RESPMEM_MUST_COPY);
    if (!r)
        return MHD_NO;
    MHD_add_response_header(r, "Content-Type", type);
    MHD_add_response_header(r, "Cache-Control", "no-store");
    MHD_add_response_header(r, "X-Content-Type-Options", "nosniff");
    MHD_add_response_header(r, "X-Frame-Options", "DENY");
    enum MHD_Result ret = MHD_queue_response(c, status, r);
    MHD_destroy_response(r);
    return ret;
}

static enum MHD_Result send_json(struct MHD_Connection *c, unsigned status, sbuf *b)
{
    if (b->oom) {
        free(b->p);
        return send_buf(c, 500, "application/json", "{\"error\":\"out of memory\"}", 25);
    }
    enum MHD_Result r = send_buf(c, status, "application/json", b->p ? b->p : "{}", b->p ? b->n : 2);
    free(b->p);
    return r;
}

static enum MHD_Result send_error(struct MHD_Connection *c, unsigned status, const char *fmt, ...)
{
    char msg[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    sbuf b = {0};
    sb_add(&b, "{\"error\":", 9);
    sb_json_str(&b, msg);
    sb_add(&b, "}", 1);
    return send_json(c, status, &b);
}

static const char *content_type(const char *path)
{
    const char *dot = strrchr(path, '.');
    if (!dot)
        return "application/octet-stream";
    if (!strcasecmp(dot, ".png"))
        return "image/png";
    if (!strcasecmp(dot, ".jpg") || !strcasecmp(dot, ".jpeg"))
        return "image/jpeg";
    if (!strcasecmp(dot, ".pgm") || !strcasecmp(dot, ".ppm"))
        return "image/x-portable-anymap";
    if (!strcasecmp(dot, ".pts") || !strcasecmp(dot, ".tsv") || !strcasecmp(dot, ".ini") ||
        !strcasecmp(dot, ".txt") || !strcasecmp(dot, ".csv"))
        return "text/plain; charset=utf-8";
    return "application/octet-stream";
}

static enum MHD_Result send_file(struct MHD_Connection *c, const char *rel)
{
    char path[PATH_MAX];
    if (!safe_path(rel, path, sizeof path))
        return send_error(c, 404, "no such file in the setup directory: %s", rel);
    int fd = open(path, O_RDONLY);
    struct stat sb;
    if (fd < 0 || fstat(fd, &sb) != 0) {
        if (fd >= 0)
            close(fd);
        return send_error(c, 404, "%s: %s", rel, strerror(errno));
    }
    struct MHD_Response *r = MHD_create_response_from_fd((uint64_t)sb.st_size, fd);
    if (!r) {
        close(fd);
        return MHD_NO;
    }
    MHD_add_response_header(r, "Content-Type", content_type(path));
    MHD_add_response_header(r, "Cache-Control", "no-store");
    MHD_add_response_header(r, "X-Content-Type-Options", "nosniff");
    enum MHD_Result ret = MHD_queue_response(c, 200, r);
    MHD_destroy_response(r);
    return ret;
}

static char *g_page;
static size_t g_page_len;

/* The page's lines (studio_page.h) as one buffer, once before serving. */
static int join_page(void)
{
    sbuf b = {0};
    for (size_t i = 0; i < sizeof studio_page_lines / sizeof studio_page_lines[0]; i++)
        sb_add(&b, studio_page_lines[i], strlen(studio_page_lines[i]));
    g_page = b.p;
    g_page_len = b.n;
    return b.oom ? -1 : 0;
}

static enum MHD_Result send_page(struct MHD_Connection *c, request *req)
{
    (void)req;
    struct MHD_Response *r =
        MHD_create_response_from_buffer(g_page_len, g_page, MHD_RESPMEM_PERSISTENT);
    if (!r)
        return MHD_NO;
    MHD_add_response_header(r, "Content-Type", "text/html; charset=utf-8");
    MHD_add_response_header(r, "Cache-Control", "no-store");
    MHD_add_response_header(r, "X-Content-Type-Options", "nosniff");
    MHD_add_response_header(r, "X-Frame-Options", "DENY");
    /* Everything from this server, nothing from elsewhere (no CDN). */
    MHD_add_response_header(r, "Content-Security-Policy",
                            "default-src 'self'; script-src 'self' 'unsafe-inline'; "
                            "style-src 'self' 'unsafe-inline'; img-src 'self' blob: data:; "
                            "connect-src 'self'; frame-ancestors 'none'");
    enum MHD_Result ret = MHD_queue_response(c, 200, r);
    MHD_destroy_response(r);
    return ret;
}

/* --- the camera and the tracker ------------------------------------------ */

/* Model and tracker from DIR/model.bin into *g (replacing the old ones).
 * 0, or -1 with the message in err. */
static int load_model(char *err, size_t n)
{
    char path[PATH_MAX + 16];
    snprintf(path, sizeof path, "%s/model.bin", g.dir);
    uint8_t *blob = NULL;
    size_t len = 0, need = 0;
    if (fmio_read_file(path, (size_t)1 << 30, &blob, &len, err, n) != FM_OK)
        return -1;
    void *mmem = NULL, *tmem = NULL;
    fm_model *m = NULL;
    fm_tracker *t = NULL;
    fm_status st = fm_model_measure(blob, len, &need);
    if (st == FM_OK && !(mmem = malloc(need)))
        st = FM_E_NOMEM;
    if (st == FM_OK)
        st = fm_model_init(mmem, need, blob, len, &m);
    free(blob);
    fm_tracker_config cfg;
    fm_tracker_config_default(&cfg);
    if (st == FM_OK)
        st = fm_tracker_size(m, &cfg, &need);
    if (st == FM_OK && !(tmem = malloc(need)))
        st = FM_E_NOMEM;
    if (st == FM_OK)
        st = fm_tracker_init(tmem, need, m, &cfg, FM_VERSION_NUMBER, &t);
    if (st != FM_OK) {
        snprintf(err, n, "%.900s: %s", path, fm_strerror(st));
        free(mmem);
        free(tmem);
        return -1;
    }
    pthread_mutex_lock(&g.trk_mu);
    void *om = g.model_mem, *ot = g.tracker_mem;
    g.model_mem = mmem;
    g.tracker_mem = tmem;
    g.model = m;
    g.tracker = t;
    g.tracking = 0;
    g.since_start = 0;
    pthread_mutex_unlock(&g.trk_mu);
    pthread_mutex_lock(&g.mu);
    g.res_state = 2;
    pthread_mutex_unlock(&g.mu);
    free(om);
    free(ot);
    return 0;
}

/* Start the tracker on this frame: from the detector's landmarks' box when
 * this build has one, else the runtime's own search. Under trk_mu. */
static void start_tracker(const fm_image *fi)
{
    fm_status st = FM_E_LOST;
    if (!g.det && !g.det_failed) {
        char err[512];
        if (!fmd_available() || fmd_open(NULL, &g.det, err, sizeof err) != FM_OK)
            g.det_failed = 1;
    }
    if (g.det) {
        fmd_face face;
        int found = 0;
        char err[512];
        if (fmd_find(g.det, fi, FMD_UPSAMPLE_BELOW, &face, &found, err, sizeof err) == FM_OK &&
            found) {
            float x0 = face.pts[0], x1 = x0, y0 = face.pts[1], y1 = y0;
            for (int k = 1; k < FMD_N_POINTS; k++) {
                x0 = fminf(x0, face.pts[2 * k]);
                x1 = fmaxf(x1, face.pts[2 * k]);
                y0 = fminf(y0, face.pts[2 * k + 1]);
                y1 = fmaxf(y1, face.pts[2 * k + 1]);
            }
            st = fm_tracker_start_box(g.tracker, fi, x0, y0, x1 - x0, y1 - y0);
        }
    } else {
        st = fm_tracker_start_search(g.tracker, fi);
    }
    g.tracking = st == FM_OK;
}

/* Track one gray frame with the loaded model, if any: the state (0 no
 * model, 1 tracked into *r, 2 searching). Under trk_mu. */
static int track_frame(const fmio_image *gray, fm_result *r)
{
    fm_image fi;
    if (!g.tracker || fmio_image_as_fm(gray, &fi) != FM_OK)
        return 0;
    if (!g.tracking && g.since_start++ % STUDIO_RETRY_FRAMES == 0)
        start_tracker(&fi);
    if (g.tracking) {
        if (fm_track(g.tracker, &fi, r) == FM_OK)
            return 1;
        g.tracking = 0;
        g.since_start = 0;
    }
    return 2;
}

static void *camera_main(void *arg)
{
    (void)arg;
    char err[1024];
    fmio_source *src = NULL;
    fmio_image gray = {0};
    static fm_result res; /* the camera thread's alone */
    double fps = 30, next_t = now_s();
    while (g.running) {
        if (!src) {
            if (fmio_source_open(g.source_spec, &g.source_opts, &src, err, sizeof err) != FM_OK) {
                pthread_mutex_lock(&g.mu);
                snprintf(g.source_err, sizeof g.source_err, "%s", err);
                pthread_mutex_unlock(&g.mu);
                break;
            }
            fps = fmio_source_fps(src);
            if (!(fps > 0))
                fps = 30;
            pthread_mutex_lock(&g.mu);
            g.live = fmio_source_get_kind(src) == FMIO_SOURCE_V4L2;
            snprintf(g.source_desc, sizeof g.source_desc, "%s", fmio_source_describe(src));
            pthread_mutex_unlock(&g.mu);
        }
        fmio_frame fr;
        fm_status st = fmio_source_next(src, &fr, err, sizeof err);
        if (st == FM_E_PARSE)
            continue; /* a corrupt frame: skip it, as fmtrack does */
        if (st != FM_OK || (fr.eof && g.live)) {
            pthread_mutex_lock(&g.mu);
            snprintf(g.source_err, sizeof g.source_err, "%s",
                     st != FM_OK ? err : "the camera stopped");
            pthread_mutex_unlock(&g.mu);
            break;
        }
        if (fr.eof) { /* a file stands in for a camera: play it again */
            fmio_source_close(src);
            src = NULL;
            continue;
        }
        uint8_t *jpeg = NULL;
        size_t jlen = 0;
        fmio_image copy = {0};
        if (fmio_jpeg_encode(&fr.image, STUDIO_JPEG_QUALITY, &jpeg, &jlen, err, sizeof err) !=
                FM_OK ||
            fmio_image_convert(&fr.image, 3, &copy, err, sizeof err) != FM_OK ||
            fmio_image_convert(&fr.image, 1, &gray, err, sizeof err) != FM_OK) {
            free(jpeg);
            fmio_image_free(&copy);
            continue;
        }
        pthread_mutex_lock(&g.trk_mu);
        int state = track_frame(&gray, &res);
        pthread_mutex_unlock(&g.trk_mu);
        pthread_mutex_lock(&g.mu);
        g.res_state = state;
        if (state == 1) {
            g.res = res;
            g.res_w = gray.width;
            g.res_h = gray.height;
        }
        fmio_image_free(&g.frame);
        g.frame = copy;
        free(g.jpeg);
        g.jpeg = jpeg;
        g.jpeg_len = jlen;
        g.seq++;
        pthread_cond_broadcast(&g.cv);
        pthread_mutex_unlock(&g.mu);
        if (!g.live) { /* a file at its own frame rate */
            next_t += 1.0 / fps;
            double wait = next_t - now_s();
            if (wait > 0) {
                struct timespec ts = {(time_t)wait, (long)((wait - floor(wait)) * 1e9)};
                nanosleep(&ts, NULL);
            } else if (wait < -1.0) {
                next_t = now_s();
            }
        }
    }
    fmio_source_close(src);
    fmio_image_free(&gray);
    pthread_mutex_lock(&g.mu);
    pthread_cond_broadcast(&g.cv);
    pthread_mutex_unlock(&g.mu);
    return NULL;
}

/* The MJPEG stream: multipart/x-mixed-replace, one JPEG part per new frame. */
typedef struct stream {
    long seq;
    uint8_t *part;
    size_t len, off;
} stream;

static ssize_t stream_read(void *cls, uint64_t pos, char *buf, size_t max)
{
    (void)pos;
    stream *s = cls;
    if (s->off == s->len) {
        pthread_mutex_lock(&g.mu);
        while (g.running && g.seq == s->seq && !g.source_err[0]) {
            struct timespec ts;
            clock_gettime(CLOCK_REALTIME, &ts);
            ts.tv_sec += 1;
            pthread_cond_timedwait(&g.cv, &g.mu, &ts);
        }
        if (!g.running || g.seq == s->seq || !g.jpeg) {
            pthread_mutex_unlock(&g.mu);
            return MHD_CONTENT_READER_END_OF_STREAM;
        }
        char head[160];
        int hn = snprintf(head, sizeof head,
                          "--" STUDIO_BOUNDARY "\r\nContent-Type: image/jpeg\r\nContent-Length: "
                          "%zu\r\n\r\n",
                          g.jpeg_len);
        uint8_t *p = realloc(s->part, (size_t)hn + g.jpeg_len + 2);
        if (!p) {
            pthread_mutex_unlock(&g.mu);
            return MHD_CONTENT_READER_END_WITH_ERROR;
        }
        s->part = p;
        memcpy(p, head, (size_t)hn);
        memcpy(p + hn, g.jpeg, g.jpeg_len);
        memcpy(p + hn + g.jpeg_len, "\r\n", 2);
        s->len = (size_t)hn + g.jpeg_len + 2;
        s->off = 0;
        s->seq = g.seq;
        pthread_mutex_unlock(&g.mu);
    }
    size_t n = s->len - s->off < max ? s->len - s->off : max;
    memcpy(buf, s->part + s->off, n);
    s->off += n;
    return (ssize_t)n;
}

static void stream_free(void *cls)
{
    stream *s = cls;
    free(s->part);
    free(s);
}

static enum MHD_Result send_stream(struct MHD_Connection *c, request *req)
{
    (void)req;
    if (!g.cam_started)
        return send_error(c, 404, "no --source: the studio has no camera");
    stream *s = calloc(1, sizeof *s);
    if (!s)
        return MHD_NO;
    struct MHD_Response *r =
        MHD_create_response_from_callback(MHD_SIZE_UNKNOWN, 64 * 1024, stream_read, s, stream_free);
    if (!r) {
        free(s);
        return MHD_NO;
    }
    MHD_add_response_header(r, "Content-Type",
                            "multipart/x-mixed-replace; boundary=" STUDIO_BOUNDARY);
    MHD_add_response_header(r, "Cache-Control", "no-store");
    enum MHD_Result ret = MHD_queue_response(c, 200, r);
    MHD_destroy_response(r);
    return ret;
}

static enum MHD_Result send_frame(struct MHD_Connection *c, request *req)
{
    (void)req;
    pthread_mutex_lock(&g.mu);
    if (!g.jpeg) {
        pthread_mutex_unlock(&g.mu);
        return send_error(c, 503, "no frame yet%s%s", g.source_err[0] ? ": " : "", g.source_err);
    }
    enum MHD_Result r = send_buf(c, 200, "image/jpeg", g.jpeg, g.jpeg_len);
    pthread_mutex_unlock(&g.mu);
    return r;
}

/* --- jobs: fmsetup label's code, fmtrain as a child ------------------------ */

static void *label_main(void *arg)
{
    (void)arg;
    char *log = NULL;
    size_t log_len = 0;
    FILE *out = open_memstream(&log, &log_len);
    fmsetup_label_report rep;
    memset(&rep, 0, sizeof rep);
    int rc = 1;
    if (out) {
        /* The terminal's defaults: no calibration, the predictor's points
         * unaveraged. */
        fmsetup_label_opts o = {g.dir, NULL, NULL, 0, 1, 0, 3.0, NULL, 0, 0};
        rc = fmsetup_label(&o, out, out, &rep);
        fclose(out);
    }
    pthread_mutex_lock(&g.job_mu);
    job_log_add(log ? log : "fmsetup: out of memory\n");
    g.job_rc = rc;
    g.job_running = 0;
    if (rc == 0 || rc == 3) {
        fmsetup_label_report_free(&g.rep);
        g.rep = rep;
        g.have_rep = 1;
    } else {
        fmsetup_label_report_free(&rep);
    }
    pthread_mutex_unlock(&g.job_mu);
    free(log);
    printf("fmsetup studio: label finished (exit status %d)\n", rc);
    fflush(stdout);
    return NULL;
}

/* One line of fmtrain's output: its progress (train.h's verbose lines)
 * into the job's fields. Under job_mu. */
static void train_line(const char *line)
{
    int a, b, c, d;
    double el, eta;
    if (sscanf(line, "fmtrain: stage %d/%d fern %d/%d elapsed %lf s ETA %lf s", &a, &b, &c, &d,
               &el, &eta) == 6) {
        g.stage = a;
        g.n_stages = b;
        g.fern = c;
        g.n_ferns = d;
        g.elapsed = el;
        g.eta = eta;
    } else if (sscanf(line, "fmtrain: stage %d/%d done", &a, &b) == 2) {
        g.stages_done = a;
        g.n_stages = b;
        if (g.stage <= a) { /* the stage's last ferns came after the last progress line */
            g.stage = a;
            g.fern = g.n_ferns;
        }
    }
    job_log_add(line);
}

static void *train_main(void *arg)
{
    int fd = *(int *)arg;
    free(arg);
    FILE *f = fdopen(fd, "r");
    char line[2048];
    while (f && fgets(line, sizeof line, f)) {
        pthread_mutex_lock(&g.job_mu);
        train_line(line);
        pthread_mutex_unlock(&g.job_mu);
    }
    if (f)
        fclose(f);
    else
        close(fd);
    int status = 0, rc;
    pid_t pid = g.child;
    while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
    }
    rc = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + (WIFSIGNALED(status) ? WTERMSIG(status) : 0);
    char err[1024] = "";
    int loaded = rc == 0 && load_model(err, sizeof err) == 0;
    pthread_mutex_lock(&g.job_mu);
    g.child = 0;
    g.job_rc = rc;
    if (rc == 0 && !loaded) {
        job_log_add("fmsetup: the new model does not load: ");
        job_log_add(err);
        job_log_add("\n");
        g.job_rc = 1;
    }
    g.job_running = 0;
    pthread_mutex_unlock(&g.job_mu);
    printf("fmsetup studio: fmtrain finished (exit status %d)\n", rc);
    fflush(stdout);
    return NULL;
}

/* Starts fmtrain DIR DIR/model.bin with the page's options (already checked)
 * as a child whose output a thread reads. Under job_mu. 0, or -1 with err. */
static int spawn_train(char **argv, char *err, size_t n)
{
    int pfd[2];
    if (pipe(pfd) != 0) {
        snprintf(err, n, "pipe: %s", strerror(errno));
        return -1;
    }
    fcntl(pfd[0], F_SETFD, FD_CLOEXEC);
    fcntl(pfd[1], F_SETFD, FD_CLOEXEC);
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_addopen(&fa, 0, "/dev/null", O_RDONLY, 0);
    posix_spawn_file_actions_adddup2(&fa, pfd[1], 1);
    posix_spawn_file_actions_adddup2(&fa, pfd[1], 2);
    pid_t pid;
    int e = posix_spawnp(&pid, argv[0], &fa, NULL, argv, environ);
    posix_spawn_file_actions_destroy(&fa);
    close(pfd[1]);
    if (e != 0) {
        close(pfd[0]);
        snprintf(err, n, "%s: %s", argv[0], strerror(e));
        return -1;
    }
    int *fd = malloc(sizeof *fd);
    if (!fd) {
        kill(pid, SIGTERM);
        close(pfd[0]);
        snprintf(err, n, "out of memory");
        return -1;
    }
    *fd = pfd[0];
    g.child = pid;
    if (pthread_create(&g.job_thread, NULL, train_main, fd) != 0) {
        kill(pid, SIGTERM);
        waitpid(pid, NULL, 0);
        g.child = 0;
        close(pfd[0]);
        free(fd);
        snprintf(err, n, "cannot start a thread");
        return -1;
    }
    return 0;
}

/* --- requests -------------------------------------------------------------- */

static const char *arg_of(struct MHD_Connection *c, const char *key)
{
    return MHD_lookup_connection_value(c, MHD_GET_ARGUMENT_KIND, key);
}

/* A query argument as an integer in [lo, hi]; 1 when it is one. */
static int int_arg(struct MHD_Connection *c, const char *key, long lo, long hi, long *v)
{
    const char *s = arg_of(c, key);
    return s && fmio_parse_long(s, lo, hi, v);
}

/* The manifest's shots (images need not have landmarks). 0, or -1 with err. */
static int read_setup(fmio_setup *s, char *err, size_t n)
{
    return fmio_setup_read_flags(g.dir, FMIO_SETUP_NO_LANDMARKS, s, err, n) == FM_OK ? 0 : -1;
}

static int find_shot(const fmio_setup *s, const char *image)
{
    for (int i = 0; image && i < s->n_shots; i++)
        if (!strcmp(s->shots[i].image, image))
            return i;
    return -1;
}

/* The protocol shot of a studio image name "shotNN_...", or -1. */
static int protocol_index(const char *image)
{
    int k = -1, used = 0;
    if (sscanf(image, "shot%2d_%n", &k, &used) == 1 && used > 0 && k >= 0 &&
        k < FMIO_PROTOCOL_SHOTS)
        return k;
    return -1;
}

static enum MHD_Result api_state(struct MHD_Connection *c, request *req)
{
    (void)req;
    sbuf b = {0};
    const fmio_protocol_shot *p = fmio_protocol();
    pthread_mutex_lock(&g.mu);
    sb_add(&b, "{\"dir\":", 7);
    sb_json_str(&b, g.dir);
    sb_add(&b, ",\"camera\":", 10);
    sb_add(&b, g.cam_started ? "true" : "false", g.cam_started ? 4 : 5);
    sb_add(&b, ",\"source\":", 10);
    sb_json_str(&b, g.source_desc[0] ? g.source_desc : NULL);
    sb_add(&b, ",\"source_error\":", 16);
    sb_json_str(&b, g.source_err[0] ? g.source_err : NULL);
    sb_printf(&b, ",\"width\":%d,\"height\":%d", g.frame.width, g.frame.height);
    pthread_mutex_unlock(&g.mu);
    pthread_mutex_lock(&g.cap_mu);
    sb_add(&b, ",\"capture_error\":", 17);
    sb_json_str(&b, g.cap ? NULL : g.cap_err);
    pthread_mutex_unlock(&g.cap_mu);
    sb_add(&b, ",\"lighting\":", 12);
    sb_json_str(&b, g.lighting);
    sb_printf(&b, ",\"detector\":%s,\"protocol\":[", fmd_available() ? "true" : "false");
    for (int i = 0; i < FMIO_PROTOCOL_SHOTS; i++) {
        sb_printf(&b, "%s{\"label\":", i ? "," : "");
        sb_json_str(&b, p[i].label);
        sb_add(&b, ",\"instruction\":", 15);
        sb_json_str(&b, p[i].instruction);
        sb_printf(&b, ",\"yaw\":%g,\"pitch\":%g,\"roll\":%g}", (double)p[i].yaw,
                  (double)p[i].pitch, (double)p[i].roll);
    }
    sb_add(&b, "]}", 2);
    return send_json(c, 200, &b);
}

static enum MHD_Result api_shots(struct MHD_Connection *c, request *req)
{
    (void)req;
    fmio_setup s;
    char err[1024];
    sbuf b = {0};
    sb_add(&b, "{\"shots\":[", 10);
    int ok = read_setup(&s, err, sizeof err) == 0;
    pthread_mutex_lock(&g.job_mu);
    for (int i = 0; ok && i < s.n_shots; i++) {
        const fmio_shot *sh = &s.shots[i];
        struct stat sb;
        int has_pts = stat(sh->pts_path, &sb) == 0;
        sb_printf(&b, "%s{\"image\":", i ? "," : "");
        sb_json_str(&b, sh->image);
        sb_add(&b, ",\"lighting\":", 12);
        sb_json_str(&b, sh->lighting);
        sb_printf(&b, ",\"shot\":%d,\"pts\":%s", protocol_index(sh->image), has_pts ? "true" : "false");
        for (int k = 0; g.have_rep && k < g.rep.n_shots; k++)
            if (!strcmp(g.rep.images[k], sh->image)) {
                sb_printf(&b, ",\"no_face\":%s,\"suspect\":%s,\"residual\":",
                          g.rep.kind[k] == FMSETUP_SHOT_NO_FACE ? "true" : "false",
                          g.rep.suspect[k] ? "true" : "false");
                sb_json_num(&b, g.rep.residual[k] >= 0 ? g.rep.residual[k] : NAN);
                break;
            }
        sb_add(&b, "}", 1);
    }
    sb_add(&b, "],\"mean_residual\":", 18);
    sb_json_num(&b, g.have_rep && g.rep.mean_res >= 0 ? g.rep.mean_res : NAN);
    pthread_mutex_unlock(&g.job_mu);
    sb_add(&b, ",\"error\":", 9);
    sb_json_str(&b, ok ? NULL : err);
    sb_add(&b, "}", 1);
    if (ok)
        fmio_setup_free(&s);
    return send_json(c, 200, &b);
}

/* The setup (*s, to free) and the index of the shot named by ?image=, or -1
 * with the error answer queued in *ret. */
static int request_shot(struct MHD_Connection *c, fmio_setup *s, enum MHD_Result *ret)
{
    char err[1024];
    if (read_setup(s, err, sizeof err)) {
        *ret = send_error(c, 404, "%s", err);
        return -1;
    }
    int i = find_shot(s, arg_of(c, "image"));
    if (i < 0) {
        fmio_setup_free(s);
        *ret = send_error(c, 404, "no such shot in manifest.tsv");
    }
    return i;
}

static enum MHD_Result api_pts_get(struct MHD_Connection *c, request *req)
{
    (void)req;
    fmio_setup s;
    char err[1024];
    enum MHD_Result ret;
    int i = request_shot(c, &s, &ret);
    if (i < 0)
        return ret;
    float *xy = NULL;
    int n = 0;
    fm_status st = fmio_pts_read(s.shots[i].pts_path, 0, &xy, &n, err, sizeof err);
    fmio_setup_free(&s);
    if (st != FM_OK)
        return send_error(c, 404, "%s", err);
    sbuf b = {0};
    sb_printf(&b, "{\"n\":%d,\"pts\":[", n);
    for (int k = 0; k < 2 * n; k++) {
        if (k)
            sb_add(&b, ",", 1);
        sb_printf(&b, "%.9g", (double)xy[k]);
    }
    sb_add(&b, "]}", 2);
    free(xy);
    return send_json(c, 200, &b);
}

/* POST /api/pts?image=NAME, body "x0 y0 x1 y1 ..." (any whitespace or
 * commas): the shot's corrected landmarks. The count must be the existing
 * .pts file's, else the face model's. */
static enum MHD_Result api_pts_post(struct MHD_Connection *c, request *r)
{
    fmio_setup s;
    char err[1024];
    enum MHD_Result ret;
    int i = request_shot(c, &s, &ret);
    if (i < 0)
        return ret;
    int want = 0;
    float *old = NULL;
    if (fmio_pts_read(s.shots[i].pts_path, 0, &old, &want, err, sizeof err) != FM_OK) {
        fmf_face face;
        fmf_face_init(&face);
        if (fmf_face_read(&face, s.model_path, err, sizeof err) == FM_OK)
            want = (int)face.n_landmarks;
        fmf_face_free(&face);
    }
    free(old);
    if (want < 1 || want > FM_MAX_LANDMARKS) {
        fmio_setup_free(&s);
        return send_error(c, 400, "cannot tell how many landmarks the shot has");
    }
    float *xy = malloc(sizeof(float) * 2 * (size_t)want);
    int n = 0, bad = !xy;
    char empty[1] = "", *save = NULL;
    char *text = r->body.p ? r->body.p : empty;
    /* strtok_r: connections are served by threads of their own */
    for (char *tok = strtok_r(text, " \t\r\n,", &save); tok && !bad;
         tok = strtok_r(NULL, " \t\r\n,", &save)) {
        float v;
        if (n >= 2 * want || !fmio_parse_float(tok, &v) || fabsf(v) > 1e6f)
            bad = 1;
        else
            xy[n++] = v;
    }
    if (bad || n != 2 * want) {
        ret = send_error(c, 400, "expected %d finite x y pairs", want);
    } else if (fmio_pts_write(s.shots[i].pts_path, xy, want, err, sizeof err) != FM_OK) {
        ret = send_error(c, 500, "%s", err);
    } else {
        printf("fmsetup studio: saved %s\n", s.shots[i].pts_path);
        fflush(stdout);
        sbuf b = {0};
        sb_printf(&b, "{\"saved\":%d}", want);
        ret = send_json(c, 200, &b);
    }
    free(xy);
    fmio_setup_free(&s);
    return ret;
}

/* POST /api/capture?shot=N&lighting=TAG: the current frame as that shot. */
static enum MHD_Result api_capture(struct MHD_Connection *c, request *req)
{
    (void)req;
    long shot;
    const char *tag = arg_of(c, "lighting");
    if (!int_arg(c, "shot", 0, FMIO_PROTOCOL_SHOTS - 1, &shot))
        return send_error(c, 400, "shot: a number 0-%d", FMIO_PROTOCOL_SHOTS - 1);
    if (!fmsetup_valid_tag(tag))
        return send_error(c, 400, "lighting: 1-%d letters, digits, '_' or '-'", FMSETUP_TAG_MAX);
    fmio_image im = {0};
    char err[1024];
    pthread_mutex_lock(&g.mu);
    fm_status st = g.frame.data ? fmio_image_convert(&g.frame, 3, &im, err, sizeof err) : FM_E_IO;
    if (!g.frame.data)
        snprintf(err, sizeof err, "no camera frame yet%s%.900s", g.source_err[0] ? ": " : "",
                 g.source_err);
    pthread_mutex_unlock(&g.mu);
    if (st != FM_OK)
        return send_error(c, 503, "%s", err);
    pthread_mutex_lock(&g.cap_mu);
    if (!g.cap) {
        snprintf(err, sizeof err, "%.900s", g.cap_err);
        st = FM_E_ARG;
    } else {
        st = fmsetup_capture_save(g.cap, (int)shot, tag, &im, err, sizeof err);
    }
    pthread_mutex_unlock(&g.cap_mu);
    fmio_image_free(&im);
    if (st != FM_OK)
        return send_error(c, st == FM_E_ARG ? 409 : 500, "%s", err);
    char name[128];
    fmsetup_shot_name((int)shot, tag, name, sizeof name);
    printf("fmsetup studio: captured %s\n", name);
    fflush(stdout);
    sbuf b = {0};
    sb_add(&b, "{\"image\":", 9);
    sb_json_str(&b, name);
    sb_add(&b, "}", 1);
    return send_json(c, 200, &b);
}

/* The job slot: 1 and running set when it was free. Under job_mu. */
static int take_job(int kind)
{
    if (g.job_running)
        return 0;
    if (g.job_joinable)
        pthread_join(g.job_thread, NULL);
    g.job_joinable = 0;
    g.job_kind = kind;
    g.job_running = 1;
    g.job_rc = -1;
    g.job_log[0] = 0;
    g.stage = g.n_stages = g.fern = g.n_ferns = g.stages_done = 0;
    g.elapsed = g.eta = 0;
    return 1;
}

static enum MHD_Result api_label(struct MHD_Connection *c, request *req)
{
    (void)req;
    pthread_mutex_lock(&g.job_mu);
    if (!take_job(JOB_LABEL)) {
        pthread_mutex_unlock(&g.job_mu);
        return send_error(c, 409, "another job is running");
    }
    int ok = pthread_create(&g.job_thread, NULL, label_main, NULL) == 0;
    g.job_joinable = ok;
    g.job_running = ok;
    pthread_mutex_unlock(&g.job_mu);
    if (!ok)
        return send_error(c, 500, "cannot start a thread");
    static const char started[] = "{\"started\":\"label\"}";
    return send_buf(c, 200, "application/json", started, sizeof started - 1);
}

/* POST /api/train?stages=S&ferns=F&points=P&quick=1: fmtrain on DIR. */
static enum MHD_Result api_train(struct MHD_Connection *c, request *req)
{
    (void)req;
    static const struct {
        const char *arg, *opt;
        long lo, hi;
    } nums[] = {{"stages", "--stages", 1, 20},
                {"ferns", "--ferns", 1, 1000},
                {"points", "--points", 10, 2000}};
    long v[3] = {0, 0, 0}, quick = 0;
    for (int k = 0; k < 3; k++)
        if (arg_of(c, nums[k].arg) && !int_arg(c, nums[k].arg, nums[k].lo, nums[k].hi, &v[k]))
            return send_error(c, 400, "%s: a number %ld-%ld", nums[k].arg, nums[k].lo, nums[k].hi);
    if (arg_of(c, "quick") && !int_arg(c, "quick", 0, 1, &quick))
        return send_error(c, 400, "quick: 0 or 1");
    pthread_mutex_lock(&g.job_mu);
    if (!take_job(JOB_TRAIN)) {
        pthread_mutex_unlock(&g.job_mu);
        return send_error(c, 409, "another job is running");
    }
    int n = 0;
    char **a = g.train_argv;
#define ADD(s) (snprintf(g.train_args[n], sizeof g.train_args[n], "%s", (s)), a[n] = g.train_args[n], n++)
    a[n++] = g.fmtrain;
    if (quick) {
        /* a small model in seconds, to see the whole chain work (the
         * parameters of the tests' small models) */
        ADD("--aug-grid");
        ADD("4");
        ADD("--aug-rot");
        ADD("2");
        ADD("--aug-expr");
        ADD("1");
        if (!v[0])
            v[0] = 3;
        if (!v[1])
            v[1] = 30;
        if (!v[2])
            v[2] = 80;
    }
    for (int k = 0; k < 3; k++)
        if (v[k]) {
            char num[24];
            snprintf(num, sizeof num, "%ld", v[k]);
            ADD(nums[k].opt);
            ADD(num);
        }
#undef ADD
    static char model_path[PATH_MAX + 16];
    snprintf(model_path, sizeof model_path, "%s/model.bin", g.dir);
    a[n++] = g.dir;
    a[n++] = model_path;
    a[n] = NULL;
    sbuf cmd = {0};
    for (int k = 0; k < n; k++)
        sb_printf(&cmd, "%s%s", k ? " " : "", a[k]);
    job_log_add("$ ");
    job_log_add(cmd.p ? cmd.p : "fmtrain");
    job_log_add("\n");
    printf("fmsetup studio: %s\n", cmd.p ? cmd.p : "fmtrain");
    fflush(stdout);
    free(cmd.p);
    char err[1024];
    int rc = spawn_train(a, err, sizeof err);
    g.job_joinable = rc == 0;
    if (rc) {
        g.job_running = 0;
        g.job_rc = 1;
        job_log_add(err);
    }
    pthread_mutex_unlock(&g.job_mu);
    if (rc)
        return send_error(c, 500, "%s", err);
    static const char started[] = "{\"started\":\"train\"}";
    return send_buf(c, 200, "application/json", started, sizeof started - 1);
}

static enum MHD_Result api_job(struct MHD_Connection *c, request *req)
{
    (void)req;
    sbuf b = {0};
    pthread_mutex_lock(&g.job_mu);
    static const char *kinds[] = {"none", "label", "train"};
    sb_printf(&b, "{\"kind\":\"%s\",\"running\":%s,\"rc\":%d", kinds[g.job_kind],
              g.job_running ? "true" : "false", g.job_rc);
    double frac = 0;
    if (g.n_stages > 0 && g.n_ferns > 0)
        frac = ((g.stage - 1) + (double)g.fern / g.n_ferns) / g.n_stages;
    if (g.n_stages > 0 && g.stages_done > 0 && (double)g.stages_done / g.n_stages > frac)
        frac = (double)g.stages_done / g.n_stages;
    if (g.job_kind == JOB_TRAIN && !g.job_running && g.job_rc == 0)
        frac = 1;
    sb_printf(&b, ",\"stage\":%d,\"n_stages\":%d,\"fern\":%d,\"n_ferns\":%d,\"progress\":", g.stage,
              g.n_stages, g.fern, g.n_ferns);
    sb_json_num(&b, frac);
    sb_add(&b, ",\"elapsed\":", 11);
    sb_json_num(&b, g.elapsed);
    sb_add(&b, ",\"eta\":", 7);
    sb_json_num(&b, g.eta);
    sb_add(&b, ",\"log\":", 7);
    sb_json_str(&b, g.job_log);
    pthread_mutex_unlock(&g.job_mu);
    sb_add(&b, "}", 1);
    return send_json(c, 200, &b);
}

static enum MHD_Result api_track(struct MHD_Connection *c, request *req)
{
    (void)req;
    sbuf b = {0};
    pthread_mutex_lock(&g.trk_mu);
    const fm_model *m = g.model;
    pthread_mutex_lock(&g.mu);
    static const char *states[] = {"no model", "tracked", "searching"};
    sb_printf(&b, "{\"state\":\"%s\",\"seq\":%ld", states[g.res_state], g.seq);
    if (g.res_state == 1 && m) {
        const fm_result *r = &g.res;
        sb_printf(&b, ",\"width\":%d,\"height\":%d,\"confidence\":", g.res_w, g.res_h);
        sb_json_num(&b, r->confidence);
        sb_add(&b, ",\"pts\":[", 8);
        for (int k = 0; k < 2 * r->n_landmarks; k++) {
            if (k)
                sb_add(&b, ",", 1);
            sb_printf(&b, "%.2f", (double)r->landmarks[k]);
        }
        sb_add(&b, "],\"expr\":{", 10);
        for (int k = 0; k < r->motion.n_expr; k++) {
            if (k)
                sb_add(&b, ",", 1);
            sb_json_str(&b, fm_model_expr_name(m, k));
            sb_add(&b, ":", 1);
            sb_json_num(&b, r->motion.expr[k]);
        }
        sb_add(&b, "},\"rot\":[", 9);
        for (int k = 0; k < 4; k++) {
            if (k)
                sb_add(&b, ",", 1);
            sb_json_num(&b, r->motion.rot[k]);
        }
        sb_add(&b, "]", 1);
    }
    pthread_mutex_unlock(&g.mu);
    pthread_mutex_unlock(&g.trk_mu);
    sb_add(&b, "}", 1);
    return send_json(c, 200, &b);
}

/* What each GET (post 0) and POST (post 1, the token checked before) does;
 * GET /files/NAME serves DIR's files (safe_path). */
/* A Host header naming the loopback machine: "localhost", "127.x.y.z" or
 * "[::1]", with any port. A loopback studio refuses other names, so that a
 * web page whose own name was made to resolve to 127.0.0.1 (DNS rebinding)
 * cannot read the camera or the shots as if it were the studio's own page. */
static int loopback_host(const char *host)
{
    if (!host)
        return 0;
    char h[256];
    snprintf(h, sizeof h, "%s", host);
    char *colon = h[0] == '[' ? strchr(h, ']') : strrchr(h, ':');
    if (h[0] == '[') {
        if (!colon || (colon[1] && colon[1] != ':'))
            return 0;
        colon[1] = 0;
        return !strcmp(h, "[::1]");
    }
    if (colon)
        *colon = 0;
    if (!strcasecmp(h, "localhost"))
        return 1;
    struct in_addr a;
    return inet_pton(AF_INET, h, &a) == 1 && ((const uint8_t *)&a)[0] == 127;
}

static const struct {
    int post;
    const char *path;
    enum MHD_Result (*fn)(struct MHD_Connection *c, request *r);
} routes[] = {
    {0, "/", send_page},           {0, "/index.html", send_page}, {0, "/stream.mjpg", send_stream},
    {0, "/frame.jpg", send_frame}, {0, "/api/state", api_state},  {0, "/api/shots", api_shots},
    {0, "/api/pts", api_pts_get},  {0, "/api/job", api_job},      {0, "/api/track", api_track},
    {1, "/api/capture", api_capture}, {1, "/api/pts", api_pts_post}, {1, "/api/label", api_label},
    {1, "/api/train", api_train},
};

static enum MHD_Result handle(void *cls, struct MHD_Connection *c, const char *url,
                              const char *method, const char *version, const char *upload,
                              size_t *upload_size, void **con_cls)
{
    (void)cls;
    (void)version;
    request *r = *con_cls;
    if (!r) { /* the headers: a request of our own for the body */
        if (!(r = calloc(1, sizeof *r)))
            return MHD_NO;
        *con_cls = r;
        return MHD_YES;
    }
    if (*upload_size) {
        if (r->body.n + *upload_size > STUDIO_MAX_BODY)
            r->too_big = 1;
        else
            sb_add(&r->body, upload, *upload_size);
        *upload_size = 0;
        return MHD_YES;
    }
    int get = !strcmp(method, "GET") || !strcmp(method, "HEAD");
    int post = !strcmp(method, "POST");
    if (!get && !post)
        return send_error(c, 405, "method %s not allowed", method);
    if (g.loopback && !loopback_host(MHD_lookup_connection_value(c, MHD_HEADER_KIND, "Host")))
        return send_error(c, 421, "this studio answers requests for 127.0.0.1, localhost or "
                                  "[::1] only");
    if (post) {
        const char *tok = MHD_lookup_connection_value(c, MHD_HEADER_KIND, "X-Studio-Token");
        if (!tok || !token_equal(tok, g.token))
            return send_error(c, 403, "a request that changes anything needs the session's "
                                      "token (the address printed on the terminal)");
        if (r->too_big || r->body.oom)
            return send_error(c, 413, "request body over %u bytes", STUDIO_MAX_BODY);
    }
    for (size_t i = 0; i < sizeof routes / sizeof routes[0]; i++)
        if (routes[i].post == post && !strcmp(url, routes[i].path))
            return routes[i].fn(c, r);
    if (get && !strncmp(url, "/files/", 7))
        return send_file(c, url + 7);
    return send_error(c, 404, post ? "no such action" : "not found");
}

static void completed(void *cls, struct MHD_Connection *c, void **con_cls,
                      enum MHD_RequestTerminationCode toe)
{
    (void)cls;
    (void)c;
    (void)toe;
    request *r = *con_cls;
    if (r) {
        free(r->body.p);
        free(r);
    }
    *con_cls = NULL;
}

/* No percent-decoding of the path or the arguments: a '%' reaches the
 * handlers as it is, and every name they accept is plain (safe_path,
 * fmsetup_valid_tag, manifest names, numbers), so no encoded ".." or "/"
 * can be decoded into one after the checks. */
static size_t no_unescape(void *cls, struct MHD_Connection *c, char *s)
{
    (void)cls;
    (void)c;
    return strlen(s);
}

/* --- the command ------------------------------------------------------------- */

/* fmtrain beside this executable (the build's or the installed bin/), else
 * fmtrain from PATH. */
static void find_fmtrain(const char *argv0)
{
    char self[PATH_MAX];
    ssize_t n = readlink("/proc/self/exe", self, sizeof self - 1);
    if (n <= 0 && argv0 && realpath(argv0, self))
        n = (ssize_t)strlen(self);
    if (n > 0) {
        self[n] = 0;
        char *slash = strrchr(self, '/');
        if (slash) {
            *slash = 0;
            snprintf(g.fmtrain, sizeof g.fmtrain, "%s/fmtrain", self);
            if (access(g.fmtrain, X_OK) == 0)
                return;
        }
    }
    snprintf(g.fmtrain, sizeof g.fmtrain, "fmtrain");
}

static int is_loopback(int family, const void *addr)
{
    if (family == AF_INET)
        return ((const uint8_t *)addr)[0] == 127;
    static const uint8_t lo6[16] = {0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1};
    return memcmp(addr, lo6, 16) == 0;
}

int fmsetup_studio_main(int argc, char **argv, const char *argv0)
{
    const char *model = NULL, *listen_addr = "127.0.0.1";
    double port = 8765;
    memset(&g, 0, sizeof g);
    snprintf(g.lighting, sizeof g.lighting, "room");
    g.source_opts.want_channels = FMIO_RGB;
    for (int i = 2; i < argc; i++) {
        const char *a = argv[i];
        if (!strcmp(a, "-h") || !strcmp(a, "--help")) {
            fmsetup_studio_usage(stdout);
            return 0;
        } else if (!strcmp(a, "--source") || !strcmp(a, "--model") || !strcmp(a, "--port") ||
                   !strcmp(a, "--listen") || !strcmp(a, "--lighting") || !strcmp(a, "--size")) {
            if (i + 1 >= argc) {
                fprintf(stderr, "fmsetup: %s needs a value (see --help)\n", a);
                return 2;
            }
            const char *v = argv[++i];
            if (!strcmp(a, "--source")) {
                g.source_spec = v;
            } else if (!strcmp(a, "--model")) {
                model = v;
            } else if (!strcmp(a, "--listen")) {
                listen_addr = v;
            } else if (!strcmp(a, "--port")) {
                if (!fmio_parse_option("fmsetup", a, v, 0, 65535, &port) || port != floor(port))
                    return 2;
            } else if (!strcmp(a, "--lighting")) {
                if (!fmsetup_tag_option(v))
                    return 2;
                snprintf(g.lighting, sizeof g.lighting, "%s", v);
            } else if (!fmsetup_size_option(v, &g.source_opts)) {
                return 2;
            }
        } else if (a[0] == '-' && a[1]) {
            fprintf(stderr, "fmsetup: unknown option %s (see --help)\n", a);
            return 2;
        } else if (!g.dir) {
            g.dir = (char *)a;
        } else {
            fprintf(stderr, "fmsetup: too many arguments (see --help)\n");
            return 2;
        }
    }
    if (!g.dir) {
        fprintf(stderr, "fmsetup studio: needs DIR (see --help)\n");
        return 2;
    }
    struct sockaddr_in sa4;
    struct sockaddr_in6 sa6;
    memset(&sa4, 0, sizeof sa4);
    memset(&sa6, 0, sizeof sa6);
    int v6 = 0;
    if (inet_pton(AF_INET, listen_addr, &sa4.sin_addr) == 1) {
        sa4.sin_family = AF_INET;
        sa4.sin_port = htons((uint16_t)port);
    } else if (inet_pton(AF_INET6, listen_addr, &sa6.sin6_addr) == 1) {
        v6 = 1;
        sa6.sin6_family = AF_INET6;
        sa6.sin6_port = htons((uint16_t)port);
    } else {
        fprintf(stderr, "fmsetup: --listen %s: expected an IPv4 or IPv6 address\n", listen_addr);
        return 2;
    }
    g.loopback = is_loopback(v6 ? AF_INET6 : AF_INET,
                             v6 ? (const void *)&sa6.sin6_addr : (const void *)&sa4.sin_addr);
    if (!g.loopback)
        fprintf(stderr, "fmsetup: warning: listening on %s, not loopback: other machines that "
                        "can reach it see the camera preview and the shots (changes still need "
                        "the token)\n",
                listen_addr);

    /* The directory: a capture of it (a new one needs --model), or review
     * and training only when it cannot be captured into. */
    char err[1024];
    if (fmsetup_capture_open(g.dir, model, &g.cap, err, sizeof err) != FM_OK) {
        snprintf(g.cap_err, sizeof g.cap_err, "capture is off: %s", err);
        fprintf(stderr, "fmsetup: %s\n", g.cap_err);
    }
    if (!realpath(g.dir, g.dir_real)) {
        fprintf(stderr, "fmsetup: %s: %s\n", g.dir, strerror(errno));
        fmsetup_capture_close(g.cap);
        return 1;
    }
    if (make_token(g.token) || join_page()) {
        fprintf(stderr, "fmsetup: cannot make the session token (/dev/urandom) or the page\n");
        fmsetup_capture_close(g.cap);
        return 1;
    }
    find_fmtrain(argv0);
    pthread_mutex_init(&g.mu, NULL);
    pthread_mutex_init(&g.trk_mu, NULL);
    pthread_mutex_init(&g.cap_mu, NULL);
    pthread_mutex_init(&g.job_mu, NULL);
    pthread_cond_init(&g.cv, NULL);
    {
        struct stat sb;
        char mp[PATH_MAX + 16];
        snprintf(mp, sizeof mp, "%s/model.bin", g.dir);
        if (stat(mp, &sb) == 0 && load_model(err, sizeof err) != 0)
            fprintf(stderr, "fmsetup: warning: %s (train again from the page)\n", err);
    }

    /* Every thread from here on has the stop signals blocked: the main
     * thread takes them with sigwait. SIGPIPE (a closed browser tab) is
     * ignored. */
    signal(SIGPIPE, SIG_IGN);
    sigset_t stop;
    sigemptyset(&stop);
    sigaddset(&stop, SIGINT);
    sigaddset(&stop, SIGTERM);
    sigaddset(&stop, SIGHUP);
    pthread_sigmask(SIG_BLOCK, &stop, NULL);
    g.running = 1;
    if (g.source_spec) {
        if (pthread_create(&g.cam_thread, NULL, camera_main, NULL) == 0)
            g.cam_started = 1;
        else
            fprintf(stderr, "fmsetup: cannot start the camera thread\n");
    }
    unsigned flags = MHD_USE_INTERNAL_POLLING_THREAD | MHD_USE_THREAD_PER_CONNECTION |
                     (v6 ? MHD_USE_IPv6 : 0);
    struct MHD_Daemon *d = MHD_start_daemon(
        flags, (uint16_t)port, NULL, NULL, handle, NULL, MHD_OPTION_SOCK_ADDR,
        v6 ? (struct sockaddr *)&sa6 : (struct sockaddr *)&sa4, MHD_OPTION_NOTIFY_COMPLETED,
        completed, NULL, MHD_OPTION_UNESCAPE_CALLBACK, no_unescape, NULL,
        MHD_OPTION_CONNECTION_LIMIT, 64u, MHD_OPTION_END);
    int rc = 0;
    if (!d) {
        fprintf(stderr, "fmsetup: cannot listen on %s port %d: %s\n", listen_addr, (int)port,
                strerror(errno));
        rc = 1;
    } else {
        const union MHD_DaemonInfo *info = MHD_get_daemon_info(d, MHD_DAEMON_INFO_BIND_PORT);
        int bound = info ? (int)info->port : (int)port;
        char host[96];
        snprintf(host, sizeof host, v6 ? "[%s]" : "%s", listen_addr);
        printf("fmsetup studio: %s on http://%s:%d/ (port %d)\n", g.dir, host, bound, bound);
        printf("fmsetup studio: session token %s (every change needs it)\n", g.token);
        printf("fmsetup studio: open http://%s:%d/#token=%s\n", host, bound, g.token);
        printf("fmsetup studio: Ctrl-C stops\n");
        fflush(stdout);
        int sig = 0;
        sigwait(&stop, &sig);
        printf("fmsetup studio: stopping (signal %d)\n", sig);
        fflush(stdout);
    }
    g.running = 0;
    pthread_mutex_lock(&g.mu);
    pthread_cond_broadcast(&g.cv);
    pthread_mutex_unlock(&g.mu);
    pthread_mutex_lock(&g.job_mu);
    if (g.child > 0)
        kill(g.child, SIGTERM); /* fmtrain removes its temporary output (outfile.h) */
    pthread_mutex_unlock(&g.job_mu);
    if (d)
        MHD_stop_daemon(d);
    if (g.cam_started)
        pthread_join(g.cam_thread, NULL);
    if (g.job_joinable)
        pthread_join(g.job_thread, NULL);
    fmd_close(g.det);
    fmsetup_capture_close(g.cap);
    fmsetup_label_report_free(&g.rep);
    fmio_image_free(&g.frame);
    free(g.jpeg);
    free(g.model_mem);
    free(g.tracker_mem);
    free(g_page);
    return rc;
}

#endif /* FM_HAVE_MHD */
