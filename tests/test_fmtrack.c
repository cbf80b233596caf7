/* Check suite: the fmtrack program, driven as a user runs it.
 *
 * main() builds a small tracking model once, before the suite runs, the way
 * a user does (all in child processes; this process never touches OpenGL):
 *   the procedural head (fmface synth's) -> fmsynth setup (320x240) -> fmtrain (small) ->
 *   fmsynth video (30 frames, with its ground-truth CSV)
 * and converts the video to an MJPEG file and an image folder with libfmio.
 * The tests track those inputs and compare the CSV and JSONL outputs with
 * the ground truth, and check the error paths. */
#include <check.h>
#include <dirent.h>
#include <errno.h>
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>

#include "detect/detect.h"
#include "face/face.h"
#include "face/procedural.h"
#include "io/file.h"
#include "io/image.h"
#include "io/motion_csv.h"
#include "io/pts.h"
#include "io/video.h"
#include "runtime/format/model_format.h"
#include "test_tool_util.h"

#define N_FRAMES 30
#define GAP_FRAMES 12 /* N_FRAMES + GAP_FRAMES = 42 */
#define MAX_LMK_PX 4.0 /* landmark RMS against the ground truth, 320x240 */
#define W 320
#define H 240

static char g_bin[256], g_tmp[256];
static char g_model[512], g_face[512], g_y4m[512], g_gt[512], g_pts[512], g_mjpeg[512],
    g_mjpeg_bad[512], g_folder[512], g_gap[512];
static float g_box[4]; /* bounding box of the first frame's true landmarks */
static int g_ready; /* the model chain was built */
static char g_chain_err[4096];

/* Run a shell command; returns the exit status (or -1), stderr of the
 * command captured into err_path when given. */
static int run(const char *cmd)
{
    int rc = system(cmd);
    if (rc == -1 || !WIFEXITED(rc))
        return -1;
    return WEXITSTATUS(rc);
}

/* The first temporary of output path in its folder ("PATH.tmpXXXXXX",
 * tools/io/outfile.h) into tmp; 1 when there is one. */
static int find_temp(const char *path, char *tmp, size_t tmp_size)
{
    char dir[640], pre[640];
    const char *slash = strrchr(path, '/');
    snprintf(dir, sizeof dir, "%.*s", slash ? (int)(slash - path) : 1, slash ? path : ".");
    snprintf(pre, sizeof pre, "%s.tmp", slash ? slash + 1 : path);
    DIR *d = opendir(dir);
    int found = 0;
    for (struct dirent *e; d && !found && (e = readdir(d));)
        if (!strncmp(e->d_name, pre, strlen(pre))) {
            snprintf(tmp, tmp_size, "%s/%s", dir, e->d_name);
            found = 1;
        }
    if (d)
        closedir(d);
    return found;
}

/* fmtrack with args; stdout/stderr to files in tmp named by tag. */
static int fmtrack(const char *tag, const char *args)
{
    char cmd[16384];
    snprintf(cmd, sizeof cmd, "%s/fmtrack %s >%s/%s.out 2>%s/%s.err", g_bin, args, g_tmp, tag,
             g_tmp, tag);
    return run(cmd);
}

static char *tmp_text(const char *tag, const char *ext)
{
    char p[640];
    snprintf(p, sizeof p, "%s/%s.%s", g_tmp, tag, ext);
    return tt_slurp(p);
}

/* ---- building the chain ---------------------------------------------------- */

static int chain_step(const char *what, const char *cmd)
{
    char full[16384];
    snprintf(full, sizeof full, "%s >%s/chain.log 2>&1", cmd, g_tmp);
    if (run(full) == 0)
        return 0;
    char p[512];
    snprintf(p, sizeof p, "%s/chain.log", g_tmp);
    char *log = tt_slurp(p);
    snprintf(g_chain_err, sizeof g_chain_err, "%s failed: %s\n%s", what, cmd, log ? log : "");
    free(log);
    return -1;
}

/* The bounding box (x, y, w, h) of n points; 1 when it is not empty. */
static int bbox(const float *xy, int n, float box[4])
{
    float x0 = 1e9f, y0 = 1e9f, x1 = -1e9f, y1 = -1e9f;
    for (int k = 0; k < n; k++) {
        x0 = fminf(x0, xy[2 * k]);
        x1 = fmaxf(x1, xy[2 * k]);
        y0 = fminf(y0, xy[2 * k + 1]);
        y1 = fmaxf(y1, xy[2 * k + 1]);
    }
    box[0] = x0;
    box[1] = y0;
    box[2] = x1 - x0;
    box[3] = y1 - y0;
    return box[2] > 0 && box[3] > 0;
}

/* The first ground-truth landmarks as an ibug .pts file. */
static int write_init_pts(void)
{
    fmio_csv_table t;
    char err[512];
    if (fmio_csv_read(g_gt, &t, err, sizeof err)) {
        snprintf(g_chain_err, sizeof g_chain_err, "%s", err);
        return -1;
    }
    int n = 0;
    float xy[2 * 256];
    for (;; n++) {
        char nx[16], ny[16];
        snprintf(nx, sizeof nx, "x%d", n);
        snprintf(ny, sizeof ny, "y%d", n);
        int cx = fmio_csv_col(&t, nx), cy = fmio_csv_col(&t, ny);
        if (cx < 0 || cy < 0 || n >= 256)
            break;
        xy[2 * n] = (float)fmio_csv_get(&t, 0, cx);
        xy[2 * n + 1] = (float)fmio_csv_get(&t, 0, cy);
    }
    fmio_csv_table_free(&t);
    bbox(xy, n, g_box);
    return n > 0 && fmio_pts_write(g_pts, xy, n, err, sizeof err) == FM_OK ? 0 : -1;
}

/* The Y4M as MJPEG (frame bad_frame, if >= 0, replaced by a corrupt JPEG)
 * and as a folder of PNGs. */
static int convert_video(void)
{
    char err[512];
    fmio_source *src;
    if (fmio_source_open(g_y4m, NULL, &src, err, sizeof err))
        return -1;
    FILE *good = fopen(g_mjpeg, "wb"), *bad = fopen(g_mjpeg_bad, "wb");
    mkdir(g_folder, 0777);
    int rc = good && bad ? 0 : -1;
    /* The gap video: frames 0-9, GAP_FRAMES frames where the face leaves,
     * then 10-29. */
    fmio_y4m_writer *gap = NULL;
    fmio_image blank;
    memset(&blank, 0, sizeof blank);
    if (rc == 0 && (fmio_y4m_writer_open(g_gap, W, H, 30, 1, 0, &gap, err, sizeof err) ||
                    fmio_image_alloc(&blank, W, H, 1, err, sizeof err)))
        rc = -1;

    for (int i = 0; rc == 0; i++) {
        fmio_frame fr;
        if (fmio_source_next(src, &fr, err, sizeof err) || fr.eof)
            break;
        uint8_t *jpg = NULL;
        size_t len = 0;
        if (fmio_jpeg_encode(&fr.image, 95, &jpg, &len, err, sizeof err)) {
            rc = -1;
            break;
        }
        fwrite(jpg, 1, len, good);
        if (i == 5) {
            /* A JPEG whose header is intact but whose data is garbage: the
             * scan stops early (a truncated, damaged frame). */
            static const uint8_t junk[] = {0xff, 0xd8, 0xff, 0xdb, 0x00, 0x03, 0x00, 0xff, 0xd9};
            fwrite(junk, 1, sizeof junk, bad);
        } else {
            fwrite(jpg, 1, len, bad);
        }
        free(jpg);
        /* The face leaves: frame 10 slides out to the right, 5% of the
         * width per frame (filled with gray), then the video jumps back. */
        for (int k = 0; i == 10 && k < GAP_FRAMES && rc == 0; k++) {
            int dx = (k + 1) * W / 20;
            for (int y = 0; y < H; y++)
                for (int x = 0; x < W; x++)
                    blank.data[y * W + x] = x >= dx ? fr.image.data[y * W + x - dx] : 90;
            if (fmio_y4m_writer_frame(gap, &blank, err, sizeof err))
                rc = -1;
        }
        if (rc == 0 && fmio_y4m_writer_frame(gap, &fr.image, err, sizeof err))
            rc = -1;
        char p[640];
        snprintf(p, sizeof p, "%s/f%03d.png", g_folder, i);
        if (fmio_image_save_png(p, &fr.image, err, sizeof err))
            rc = -1;
    }
    if (fmio_y4m_writer_close(gap, err, sizeof err))
        rc = -1;
    fmio_image_free(&blank);
    if (good)
        fclose(good);
    if (bad)
        fclose(bad);
    fmio_source_close(src);
    return rc;
}

static void build_chain(void)
{
    char cmd[8192], face[512], setup[512];
    snprintf(face, sizeof face, "%s/face.fmf", g_tmp);
    snprintf(setup, sizeof setup, "%s/setup", g_tmp);
    snprintf(g_face, sizeof g_face, "%s", face);
    snprintf(g_model, sizeof g_model, "%s/model.bin", g_tmp);
    snprintf(g_y4m, sizeof g_y4m, "%s/video.y4m", g_tmp);
    snprintf(g_gt, sizeof g_gt, "%s/gt.csv", g_tmp);
    snprintf(g_pts, sizeof g_pts, "%s/init.pts", g_tmp);
    snprintf(g_mjpeg, sizeof g_mjpeg, "%s/video.mjpeg", g_tmp);
    snprintf(g_mjpeg_bad, sizeof g_mjpeg_bad, "%s/bad.mjpeg", g_tmp);
    snprintf(g_folder, sizeof g_folder, "%s/frames", g_tmp);
    snprintf(g_gap, sizeof g_gap, "%s/gap.y4m", g_tmp);
    /* The procedural head (what `fmface synth` writes), made in process:
     * no OpenGL is involved. */
    fmf_face head;
    char err[512];
    fmf_face_init(&head);
    fm_status st = fmf_face_synth(&head, 3, err, sizeof err);
    if (st == FM_OK)
        st = fmf_face_write(&head, face, err, sizeof err);
    fmf_face_free(&head);
    if (st) {
        snprintf(g_chain_err, sizeof g_chain_err, "procedural head: %s", err);
        return;
    }
    snprintf(cmd, sizeof cmd, "%s/fmsynth setup --model %s --out %s --size %dx%d --seed 3 --identity zero", g_bin,
             face, setup, W, H);
    if (chain_step("fmsynth setup", cmd))
        return;
    snprintf(cmd, sizeof cmd,
             "%s/fmtrain -q --stages 5 --ferns 60 --points 120 --aug-grid 8 --aug-rot 4 "
             "--aug-expr 2 %s %s",
             g_bin, setup, g_model);
    if (chain_step("fmtrain", cmd))
        return;
    snprintf(cmd, sizeof cmd,
             "%s/fmsynth video --model %s --out %s --gt %s --frames %d --size %dx%d --seed 4 "
             "--identity zero",
             g_bin, face, g_y4m, g_gt, N_FRAMES, W, H);
    if (chain_step("fmsynth video", cmd))
        return;
    if (write_init_pts() || convert_video()) {
        if (!g_chain_err[0])
            snprintf(g_chain_err, sizeof g_chain_err, "converting the test video failed");
        return;
    }
    g_ready = 1;
}

/* ---- comparing with the ground truth ----------------------------------------- */

typedef struct accuracy {
    long rows, tracked;
    double lmk_rms_px; /* over tracked rows */
    double expr_mae;
    double rot_deg;    /* mean rotation error */
} accuracy;

/* Compare a tracker CSV with the ground truth; every row's frame must be a
 * GT frame, in increasing order. */
static void compare_gt(const char *csv_path, accuracy *a)
{
    fmio_csv_table t, g;
    char err[512];
    memset(a, 0, sizeof *a);
    ck_assert_msg(fmio_csv_read(csv_path, &t, err, sizeof err) == FM_OK, "%s", err);
    ck_assert_msg(fmio_csv_read(g_gt, &g, err, sizeof err) == FM_OK, "%s", err);
    int tf = fmio_csv_col(&t, "frame"), ts = fmio_csv_col(&t, "status");
    ck_assert_int_ge(tf, 0);
    ck_assert_int_ge(ts, 0);
    /* The header: the tracker's columns, the GT's expression names in order. */
    static const char *const head[] = {"frame",   "time_s",    "status",   "confidence",
                                       "tx",      "ty",        "tz",       "qw",
                                       "qx",      "qy",        "qz",       "yaw_deg",
                                       "pitch_deg", "roll_deg"};
    for (int i = 0; i < 14; i++)
        ck_assert_str_eq(t.names[i], head[i]);
    double se = 0, ee = 0, re = 0;
    long ne = 0, nl = 0;
    long prev = -1;
    for (long r = 0; r < t.n_rows; r++) {
        long frame = (long)fmio_csv_get(&t, r, tf);
        ck_assert_int_gt(frame, prev);
        prev = frame;
        ck_assert_int_lt(frame, g.n_rows);
        a->rows++;
        if (fmio_csv_get(&t, r, ts) != 1)
            continue;
        a->tracked++;
        for (int c = 0; c < g.n_cols; c++) {
            const char *name = g.names[c];
            int tc = fmio_csv_col(&t, name);
            double gv = fmio_csv_get(&g, frame, c), tv = tc >= 0 ? fmio_csv_get(&t, r, tc) : NAN;
            if ((name[0] == 'x' || name[0] == 'y') && name[1] >= '0' && name[1] <= '9') {
                if (tc < 0)
                    continue; /* no --landmarks */
                se += (tv - gv) * (tv - gv);
                nl++;
            } else if (c >= 9) { /* expression columns follow qz in the GT */
                ck_assert_msg(tc >= 0, "expression column %s missing", name);
                ee += fabs(tv - gv);
                ne++;
            }
        }
        /* rotation error: angle of q_t^-1 q_g */
        double qt[4], qg[4], dot = 0;
        static const char *const q[] = {"qw", "qx", "qy", "qz"};
        for (int i = 0; i < 4; i++) {
            qt[i] = fmio_csv_get(&t, r, fmio_csv_col(&t, q[i]));
            qg[i] = fmio_csv_get(&g, frame, fmio_csv_col(&g, q[i]));
            dot += qt[i] * qg[i];
        }
        re += 2 * acos(fmin(1.0, fabs(dot))) * 180 / M_PI;
    }
    if (nl)
        a->lmk_rms_px = sqrt(se / (double)nl * 2); /* per point: x and y */
    if (ne)
        a->expr_mae = ee / (double)ne;
    if (a->tracked)
        a->rot_deg = re / (double)a->tracked;
    fmio_csv_table_free(&t);
    fmio_csv_table_free(&g);
}

static void check_accuracy(const char *tag, const accuracy *a, long want_rows)
{
    fprintf(stderr, "  %s: %ld rows, %ld tracked, landmark RMS %.2f px, expression MAE %.3f, "
                    "rotation %.2f deg\n",
            tag, a->rows, a->tracked, a->lmk_rms_px, a->expr_mae, a->rot_deg);
    ck_assert_int_eq(a->rows, want_rows);
    ck_assert_int_ge(a->tracked, want_rows * 9 / 10);
    ck_assert_msg(a->lmk_rms_px < MAX_LMK_PX, "%s: landmark RMS %.2f px", tag,
                  a->lmk_rms_px);
    ck_assert_msg(a->rot_deg < 8.0, "%s: rotation error %.2f deg", tag, a->rot_deg);
    ck_assert_msg(a->expr_mae < 0.2, "%s: expression MAE %.3f", tag, a->expr_mae);
}

/* ---- a flat JSON object reader (keys, numbers, null, strings) --------------- */

typedef struct jfield {
    char key[40];
    double num; /* NaN for null */
    char str[16];
    int is_str;
} jfield;

/* Parse one line; returns the field count or -1 when malformed. */
static int parse_json_line(const char *s, jfield *f, int cap)
{
    int n = 0;
    while (*s == ' ')
        s++;
    if (*s++ != '{')
        return -1;
    for (;;) {
        if (*s == '}')
            return s[1] == 0 || s[1] == '\n' ? n : -1;
        if (n >= cap || *s++ != '"')
            return -1;
        const char *e = strchr(s, '"');
        if (!e || e - s >= 40)
            return -1;
        memcpy(f[n].key, s, (size_t)(e - s));
        f[n].key[e - s] = 0;
        s = e + 1;
        if (*s++ != ':')
            return -1;
        f[n].is_str = 0;
        if (*s == '"') {
            e = strchr(s + 1, '"');
            if (!e || e - s - 1 >= 16)
                return -1;
            memcpy(f[n].str, s + 1, (size_t)(e - s - 1));
            f[n].str[e - s - 1] = 0;
            f[n].is_str = 1;
            s = e + 1;
        } else if (strncmp(s, "null", 4) == 0) {
            f[n].num = NAN;
            s += 4;
        } else {
            char *end;
            f[n].num = strtod(s, &end);
            if (end == s)
                return -1;
            s = end;
        }
        n++;
        if (*s == ',')
            s++;
        else if (*s != '}')
            return -1;
    }
}

/* Every JSONL line has the CSV row's fields, same keys, same order, same values. */
static void compare_jsonl_csv(const char *jsonl_path, const char *csv_path)
{
    fmio_csv_table t;
    char err[512];
    ck_assert_msg(fmio_csv_read(csv_path, &t, err, sizeof err) == FM_OK, "%s", err);
    char *text = tt_slurp(jsonl_path);
    ck_assert_ptr_nonnull(text);
    jfield *f = malloc(sizeof(jfield) * 512);
    long row = 0;
    for (char *line = strtok(text, "\n"); line; line = strtok(NULL, "\n"), row++) {
        int n = parse_json_line(line, f, 512);
        ck_assert_msg(n == t.n_cols, "line %ld: %d fields, CSV has %d", row + 1, n, t.n_cols);
        ck_assert_int_lt(row, t.n_rows);
        for (int c = 0; c < n; c++) {
            ck_assert_str_eq(f[c].key, t.names[c]);
            double cv = fmio_csv_get(&t, row, c);
            if (f[c].is_str) {
                ck_assert_str_eq(f[c].key, "status");
                ck_assert_int_eq(strcmp(f[c].str, "tracked") == 0, cv == 1);
            } else if (isnan(cv)) {
                ck_assert(isnan(f[c].num));
            } else {
                ck_assert_msg(fabs(f[c].num - cv) <= 1e-6 * fmax(1, fabs(cv)),
                              "line %ld %s: %g vs %g", row + 1, f[c].key, f[c].num, cv);
            }
        }
    }
    ck_assert_int_eq(row, t.n_rows);
    free(f);
    free(text);
    fmio_csv_table_free(&t);
}

#define NEED_CHAIN() ck_assert_msg(g_ready, "model chain: %s", g_chain_err)

/* fmtrack from the first frame's landmarks on source with extra options
 * opts, the CSV (named tag.csv, path into csv) checked against the truth. */
static void track_checked(const char *tag, const char *opts, const char *source, char *csv, size_t n)
{
    char args[8192];
    accuracy a;
    snprintf(csv, n, "%s/%s.csv", g_tmp, tag);
    snprintf(args, sizeof args, "--model %s --init-pts %s --landmarks %s --csv %s %s", g_model, g_pts,
             opts, csv, source);
    ck_assert_int_eq(fmtrack(tag, args), 0);
    compare_gt(csv, &a);
    check_accuracy(tag, &a, N_FRAMES);
}

START_TEST(test_track_y4m)
{
    NEED_CHAIN();
    char args[8192], csv[512], jl[512];
    snprintf(csv, sizeof csv, "%s/y4m.csv", g_tmp);
    snprintf(jl, sizeof jl, "%s/y4m.jsonl", g_tmp);
    snprintf(args, sizeof args, "--model %s --init-pts %s --landmarks --csv %s --jsonl %s %s",
             g_model, g_pts, csv, jl, g_y4m);
    ck_assert_int_eq(fmtrack("y4m", args), 0);
    accuracy a;
    compare_gt(csv, &a);
    check_accuracy("y4m", &a, N_FRAMES);
    compare_jsonl_csv(jl, csv);
    /* --smooth 0: the raw regression results; the same first frame (the
     * filter starts on it), different ones after (the option reaches the
     * tracker), as accurate */
    char raw[512];
    track_checked("y4m_raw", "--smooth 0", g_y4m, raw, sizeof raw);
    char *t0 = tt_slurp(csv), *t1 = tt_slurp(raw);
    ck_assert(t0 && t1);
    const char *r0 = strchr(strchr(t0, '\n') + 1, '\n'), *r1 = strchr(strchr(t1, '\n') + 1, '\n');
    ck_assert(r0 && r1 && r0 - t0 == r1 - t1 && memcmp(t0, t1, (size_t)(r0 - t0)) == 0);
    ck_assert(strcmp(t0, t1) != 0);
    free(t0);
    free(t1);
}
END_TEST

START_TEST(test_track_mjpeg_and_folder)
{
    NEED_CHAIN();
    char csv[512];
    track_checked("mjpeg", "", g_mjpeg, csv, sizeof csv);
    track_checked("folder", "", g_folder, csv, sizeof csv);
}
END_TEST

/* A Y4M rewritten as MJPEG (quality 90) or, with yuyv, as raw YUYV frames
 * (the "yuyv:" source; chroma bytes the tracker must not read), for the
 * cropped-decode and in-place tests. */
static void y4m_rewrite(const char *in, const char *out, int yuyv)
{
    char err[512];
    fmio_source *src;
    ck_assert_msg(fmio_source_open(in, NULL, &src, err, sizeof err) == FM_OK, "%s", err);
    FILE *f = fopen(out, "wb");
    ck_assert_ptr_nonnull(f);
    for (;;) {
        fmio_frame fr;
        ck_assert_int_eq(fmio_source_next(src, &fr, err, sizeof err), FM_OK);
        if (fr.eof)
            break;
        const size_t n = (size_t)fr.image.width * (size_t)fr.image.height;
        for (size_t p = 0; yuyv && p < n; p++) {
            fputc(fr.image.data[p], f);
            fputc((int)(p * 7 & 255), f);
        }
        if (yuyv)
            continue;
        uint8_t *jpg;
        size_t len;
        ck_assert_int_eq(fmio_jpeg_encode(&fr.image, 90, &jpg, &len, err, sizeof err), FM_OK);
        ck_assert_uint_eq(fwrite(jpg, 1, len, f), len);
        free(jpg);
    }
    fclose(f);
    fmio_source_close(src);
}

/* Decoding only the face (the default) gives the CSV of whole decodes byte
 * for byte (fmtrack --no-crop): on the MJPEG video, on one with a corrupt
 * frame, and on the gap video (the face slides off the right edge, is lost,
 * and the frames after a loss decode whole); the summary shows that frames
 * were tracked on cropped decodes. */
START_TEST(test_crop_same_csv)
{
    NEED_CHAIN();
    char gap_mjpeg[600];
    snprintf(gap_mjpeg, sizeof gap_mjpeg, "%s/gap.mjpeg", g_tmp);
    y4m_rewrite(g_gap, gap_mjpeg, 0);
    const char *videos[3] = {g_mjpeg, g_mjpeg_bad, gap_mjpeg};
    for (int v = 0; v < 3; v++) {
        char args[8192], csv[2][600], tag[2][32];
        char *text[2];
        for (int k = 0; k < 2; k++) {
            snprintf(tag[k], sizeof tag[k], "crop%d_%d", v, k);
            snprintf(csv[k], sizeof csv[k], "%s/%s.csv", g_tmp, tag[k]);
            snprintf(args, sizeof args, "--model %s --init-pts %s %s --landmarks --csv %s %s %s",
                     g_model, g_pts, v == 2 ? "--lost-spread 5" : "", csv[k],
                     k ? "--no-crop" : "", videos[v]);
            ck_assert_int_eq(fmtrack(tag[k], args), 0);
            text[k] = tt_slurp(csv[k]);
            ck_assert_ptr_nonnull(text[k]);
        }
        ck_assert_msg(strcmp(text[0], text[1]) == 0, "%s: the CSVs with and without --no-crop differ",
                      videos[v]);
        char *e = tmp_text(tag[0], "err");
        ck_assert_ptr_nonnull(e);
        const char *m = strstr(e, "tracked on a cropped decode");
        ck_assert_msg(m, "%s", e);
        long n_crop = 0, n_again = 0;
        const char *line = m;
        while (line > e && line[-1] != '\n')
            line--;
        ck_assert_int_eq(sscanf(line, "fmtrack: %ld frames tracked on a cropped decode, %ld", &n_crop,
                                &n_again),
                         2);
        fprintf(stderr, "  crop %d: %ld frames on a cropped decode, %ld decoded again whole\n", v,
                n_crop, n_again);
        ck_assert_int_ge(n_crop, 15);
        char *e1 = tmp_text(tag[1], "err");
        ck_assert_ptr_null(strstr(e1, "cropped decode")); /* --no-crop: none */
        if (v == 2) /* the gap: lost frames, each then tracked on a whole decode */
            ck_assert_ptr_nonnull(strstr(text[0], ",lost,"));
        free(e);
        free(e1);
        free(text[0]);
        free(text[1]);
    }
}
END_TEST

/* A YUYV camera's frames (a raw yuyv: file made from the Y4M): tracked on
 * the buffer in place (the default) or on a copy of its Y (--no-crop): the
 * same CSV. */
START_TEST(test_yuyv_in_place_same_csv)
{
    NEED_CHAIN();
    char raw[600], spec[700];
    snprintf(raw, sizeof raw, "%s/video.yuyv", g_tmp);
    y4m_rewrite(g_y4m, raw, 1);
    snprintf(spec, sizeof spec, "yuyv:%dx%d:%s", W, H, raw);
    char csv[2][600], *text[2];
    for (int k = 0; k < 2; k++) {
        char args[8192], tag[32];
        snprintf(tag, sizeof tag, "yuyv%d", k);
        snprintf(csv[k], sizeof csv[k], "%s/%s.csv", g_tmp, tag);
        snprintf(args, sizeof args, "--model %s --init-pts %s --landmarks --csv %s %s %s", g_model,
                 g_pts, csv[k], k ? "--no-crop" : "", spec);
        ck_assert_int_eq(fmtrack(tag, args), 0);
        text[k] = tt_slurp(csv[k]);
        ck_assert_ptr_nonnull(text[k]);
    }
    ck_assert_str_eq(text[0], text[1]);
    accuracy a;
    compare_gt(csv[0], &a);
    check_accuracy("yuyv", &a, N_FRAMES);
    free(text[0]);
    free(text[1]);
}
END_TEST

START_TEST(test_init_box)
{
    NEED_CHAIN();
    char args[8192], csv[512];
    snprintf(csv, sizeof csv, "%s/box.csv", g_tmp);
    snprintf(args, sizeof args, "--model %s --init-box %g,%g,%g,%g --landmarks --csv %s %s",
             g_model, (double)g_box[0], (double)g_box[1], (double)g_box[2], (double)g_box[3],
             csv, g_y4m);
    ck_assert_int_eq(fmtrack("box", args), 0);
    accuracy a;
    compare_gt(csv, &a);
    fprintf(stderr, "  box: %ld rows, %ld tracked, landmark RMS %.2f px\n", a.rows, a.tracked,
            a.lmk_rms_px);
    ck_assert_int_eq(a.rows, N_FRAMES);
    ck_assert_int_ge(a.tracked, N_FRAMES * 2 / 3);
    ck_assert_msg(a.lmk_rms_px < 2 * MAX_LMK_PX, "landmark RMS %.2f px", a.lmk_rms_px);
}
END_TEST

/* --search: the runtime's automatic acquisition runs through fmtrack (one
 * search on the first frame, every frame gets a row). Its accuracy is not
 * asserted: with this test's small model the search can settle on a wrong
 * place (see docs/fmtrack.md); the runtime's own test (test_model_e2e)
 * checks the search on a fully trained model. */
START_TEST(test_search_runs)
{
    NEED_CHAIN();
    char args[8192], csv[512];
    snprintf(csv, sizeof csv, "%s/search.csv", g_tmp);
    snprintf(args, sizeof args, "--model %s --search --landmarks --csv %s %s", g_model, csv, g_y4m);
    ck_assert_int_eq(fmtrack("search", args), 0);
    accuracy a;
    compare_gt(csv, &a);
    fprintf(stderr, "  search: %ld rows, %ld tracked, landmark RMS %.2f px (not asserted)\n", a.rows,
            a.tracked, a.lmk_rms_px);
    ck_assert_int_eq(a.rows, N_FRAMES);
    char *e = tmp_text("search", "err");
    ck_assert_msg(e && strstr(e, " face searches") != NULL && strstr(e, " 0 face searches") == NULL,
                  "no face search in the summary: %s", e ? e : "(none)");
    free(e);
}
END_TEST

START_TEST(test_start_falls_through)
{
    NEED_CHAIN();
    /* Landmarks that cannot start the tracker (40 in a 12 px clump in the
     * frame's corner, 28 far off it: enough inside to pass fmtrack's check
     * of the start, docs/bad-inputs.md): fmtrack must go on to the next
     * start (the box) on the same frame and track. */
    char args[8192], csv[512], pts[512], err[512];
    snprintf(pts, sizeof pts, "%s/off.pts", g_tmp);
    float xy[2 * 68];
    for (int k = 0; k < 68; k++) {
        xy[2 * k] = k < 40 ? 2.0f + 1.5f * (float)(k % 8) : -900.0f - (float)(k % 17) * 5;
        xy[2 * k + 1] = k < 40 ? 2.0f + 1.5f * (float)(k / 8) : -700.0f - (float)(k / 17) * 5;
    }
    ck_assert_msg(fmio_pts_write(pts, xy, 68, err, sizeof err) == FM_OK, "%s", err);
    snprintf(csv, sizeof csv, "%s/fall.csv", g_tmp);
    snprintf(args, sizeof args,
             "--model %s --init-pts %s --init-box %g,%g,%g,%g --landmarks --csv %s %s", g_model,
             pts, (double)g_box[0], (double)g_box[1], (double)g_box[2], (double)g_box[3], csv,
             g_y4m);
    ck_assert_int_eq(fmtrack("fall", args), 0);
    accuracy a;
    compare_gt(csv, &a);
    fprintf(stderr, "  fall-through: %ld rows, %ld tracked, landmark RMS %.2f px\n", a.rows,
            a.tracked, a.lmk_rms_px);
    fmio_csv_table t;
    ck_assert_msg(fmio_csv_read(csv, &t, err, sizeof err) == FM_OK, "%s", err);
    ck_assert_int_eq(fmio_csv_get(&t, 0, fmio_csv_col(&t, "status")), 1); /* frame 0 already */
    fmio_csv_table_free(&t);
    ck_assert_int_ge(a.tracked, N_FRAMES * 2 / 3);
    ck_assert_msg(a.lmk_rms_px < 2 * MAX_LMK_PX, "landmark RMS %.2f px", a.lmk_rms_px);
}
END_TEST

START_TEST(test_face_leaves_and_returns)
{
    NEED_CHAIN();
    /* The face slides out of the frame for GAP_FRAMES frames, then the video
     * jumps back to where it was. fmtrack must go on through it: a row for
     * every frame, in order, and the count of restarts in its summary.
     * Whether the face is found again depends on the runtime noticing the
     * loss (fm_track often keeps reporting "tracked", at low confidence, on
     * the gray fill), so the accuracy after the gap is printed, not asserted.
     * test_start_falls_through checks that a failed start moves on to the
     * next candidate. */
    char args[8192], csv[512];
    snprintf(csv, sizeof csv, "%s/gap.csv", g_tmp);
    snprintf(args, sizeof args,
             "--model %s --init-pts %s --lost-spread 5 --landmarks --csv %s %s", g_model, g_pts,
             csv, g_gap);
    ck_assert_int_eq(fmtrack("gap", args), 0);
    fmio_csv_table t, g;
    char err[512];
    ck_assert_msg(fmio_csv_read(csv, &t, err, sizeof err) == FM_OK, "%s", err);
    ck_assert_msg(fmio_csv_read(g_gt, &g, err, sizeof err) == FM_OK, "%s", err);
    ck_assert_int_eq(t.n_rows, N_FRAMES + GAP_FRAMES);
    int sc = fmio_csv_col(&t, "status"), fc = fmio_csv_col(&t, "frame");
    long before = 0, after = 0, n_after = 0;
    double se = 0;
    long ns = 0;
    for (long r = 0; r < t.n_rows; r++) {
        ck_assert_int_eq((long)fmio_csv_get(&t, r, fc), r);
        int tr = fmio_csv_get(&t, r, sc) == 1;
        if (r < 10)
            before += tr;
        if (r < 10 + GAP_FRAMES + 3) /* three frames to find the face again */
            continue;
        n_after++;
        after += tr;
        for (int k = 0; k < 68; k++) {
            char nx[16], ny[16];
            snprintf(nx, sizeof nx, "x%d", k);
            snprintf(ny, sizeof ny, "y%d", k);
            if (fmio_csv_col(&t, nx) < 0)
                break;
            double dx = fmio_csv_get(&t, r, fmio_csv_col(&t, nx)) -
                        fmio_csv_get(&g, r - GAP_FRAMES, fmio_csv_col(&g, nx));
            double dy = fmio_csv_get(&t, r, fmio_csv_col(&t, ny)) -
                        fmio_csv_get(&g, r - GAP_FRAMES, fmio_csv_col(&g, ny));
            se += dx * dx + dy * dy;
            ns++;
        }
    }
    fmio_csv_table_free(&t);
    fmio_csv_table_free(&g);
    double rms = sqrt(se / (double)(ns ? ns : 1));
    fprintf(stderr, "  gap: %ld/10 tracked before, %ld/%ld after, landmark RMS after %.2f px\n",
            before, after, n_after, rms);
    ck_assert_int_ge(before, 9);
    ck_assert_int_gt(ns, 0);
    char *e = tmp_text("gap", "err");
    ck_assert_ptr_nonnull(e);
    ck_assert_msg(strstr(e, "42 frames:") && strstr(e, "restarts after loss"), "%s", e);
    free(e);
}
END_TEST

START_TEST(test_stdin_and_max_frames)
{
    NEED_CHAIN();
    char args[8192];
    /* CSV to stdout, Y4M from stdin, only 10 frames. */
    snprintf(args, sizeof args, "--model %s --init-pts %s --csv - --max-frames 10 - <%s",
             g_model, g_pts, g_y4m);
    ck_assert_int_eq(fmtrack("stdin", args), 0);
    char p[512];
    snprintf(p, sizeof p, "%s/stdin.out", g_tmp);
    accuracy a;
    compare_gt(p, &a);
    ck_assert_int_eq(a.rows, 10);
    ck_assert_int_ge(a.tracked, 9);
}
END_TEST

START_TEST(test_corrupt_jpeg_mid_stream)
{
    NEED_CHAIN();
    char args[8192], csv[512];
    snprintf(csv, sizeof csv, "%s/bad.csv", g_tmp);
    snprintf(args, sizeof args, "--model %s --init-pts %s --csv %s %s", g_model, g_pts, csv,
             g_mjpeg_bad);
    ck_assert_int_eq(fmtrack("badjpeg", args), 0);
    char *e = tmp_text("badjpeg", "err");
    ck_assert_ptr_nonnull(e);
    ck_assert_msg(strstr(e, "warning") && strstr(e, "frame 5"), "stderr: %s", e);
    free(e);
    fmio_csv_table t;
    char err[512];
    ck_assert_msg(fmio_csv_read(csv, &t, err, sizeof err) == FM_OK, "%s", err);
    ck_assert_int_eq(t.n_rows, N_FRAMES - 1);
    int fc = fmio_csv_col(&t, "frame"), sc = fmio_csv_col(&t, "status");
    ck_assert_int_eq((int)fmio_csv_get(&t, 4, fc), 4);
    ck_assert_int_eq((int)fmio_csv_get(&t, 5, fc), 6); /* 5 was skipped */
    long tracked_after = 0;
    for (long r = 5; r < t.n_rows; r++)
        tracked_after += fmio_csv_get(&t, r, sc) == 1;
    ck_assert_int_ge(tracked_after, (t.n_rows - 5) * 9 / 10); /* tracking went on */
    fmio_csv_table_free(&t);
}
END_TEST

START_TEST(test_no_device)
{
    NEED_CHAIN();
    char args[8192];
    snprintf(args, sizeof args, "--model %s --init-box 100,60,120,120 --csv - /dev/video99",
             g_model);
    int rc = fmtrack("nodev", args);
    ck_assert_int_ne(rc, 0);
    char *e = tmp_text("nodev", "err");
    ck_assert_ptr_nonnull(e);
    ck_assert_msg(strstr(e, "/dev/video99") != NULL, "stderr: %s", e);
    free(e);
}
END_TEST

START_TEST(test_bad_sources_and_outputs)
{
    NEED_CHAIN();
    char args[8192];
    /* Not a video: unsupported, named. */
    snprintf(args, sizeof args, "--model %s --init-box 1,1,50,50 fixtures/fmtrack/bad/garbage.bin",
             g_model);
    ck_assert_int_eq(fmtrack("unsup", args), 1);
    char *e = tmp_text("unsup", "err");
    ck_assert_msg(strstr(e, "fixtures/fmtrack/bad/garbage.bin") != NULL, "stderr: %s", e);
    free(e);
    /* A missing file, named. */
    snprintf(args, sizeof args, "--model %s --init-box 1,1,50,50 %s/none.y4m", g_model, g_tmp);
    ck_assert_int_eq(fmtrack("nofile", args), 1);
    e = tmp_text("nofile", "err");
    ck_assert_msg(strstr(e, "none.y4m") != NULL, "stderr: %s", e);
    free(e);
    /* An output that cannot be created, named. */
    snprintf(args, sizeof args, "--model %s --init-box 1,1,50,50 --jsonl %s/no/dir/x.jsonl %s",
             g_model, g_tmp, g_y4m);
    ck_assert_int_eq(fmtrack("noout", args), 1);
    e = tmp_text("noout", "err");
    ck_assert_msg(strstr(e, "no/dir/x.jsonl") != NULL, "stderr: %s", e);
    free(e);
}
END_TEST

/* ---- a failed start keeps the outputs (docs/bad-inputs.md) ------------------ */

/* Writes "precious\n" to path. */
static void write_precious(const char *path)
{
    FILE *f = fopen(path, "w");
    ck_assert_ptr_nonnull(f);
    fputs("precious\n", f);
    fclose(f);
}

/* Runs fmtrack with args plus --csv KEEP.csv --jsonl KEEP.jsonl over an
 * existing KEEP.csv and KEEP.jsonl: it must fail (exit 1) naming want in
 * its message, and leave both files as they were, with no temporary. */
static void start_fails(const char *tag, const char *args, const char *want)
{
    char csv[600], jsonl[600], full[12000], tmp[1024];
    snprintf(csv, sizeof csv, "%s/keep.csv", g_tmp);
    snprintf(jsonl, sizeof jsonl, "%s/keep.jsonl", g_tmp);
    write_precious(csv);
    write_precious(jsonl);
    snprintf(full, sizeof full, "--model %s --csv %s --jsonl %s %s", g_model, csv, jsonl, args);
    int rc = fmtrack(tag, full);
    char *e = tmp_text(tag, "err");
    ck_assert_msg(rc == 1, "%s: exit %d, stderr: %s", tag, rc, e ? e : "");
    ck_assert_msg(e && strstr(e, want), "%s: no '%s' in stderr: %s", tag, want, e ? e : "");
    free(e);
    const char *paths[2] = {csv, jsonl};
    for (int i = 0; i < 2; i++) {
        char *t = tt_slurp(paths[i]);
        ck_assert_msg(t && !strcmp(t, "precious\n"), "%s: %s was replaced: %.60s", tag,
                      paths[i], t ? t : "(gone)");
        free(t);
        ck_assert_msg(!find_temp(paths[i], tmp, sizeof tmp), "%s: temporary left: %s", tag, tmp);
    }
}

START_TEST(test_failed_start_keeps_outputs)
{
    NEED_CHAIN();
    char args[8192], face[600], file[600], pts[600], err[512];
    /* A truncated --face: named, after no output was opened. */
    snprintf(face, sizeof face, "%s/short.fmf", g_tmp);
    char *whole = tt_slurp(g_face);
    ck_assert_ptr_nonnull(whole);
    struct stat sb;
    ck_assert_int_eq(stat(g_face, &sb), 0);
    FILE *f = fopen(face, "wb");
    ck_assert_ptr_nonnull(f);
    fwrite(whole, 1, (size_t)sb.st_size / 2, f);
    fclose(f);
    free(whole);
    snprintf(args, sizeof args, "--init-pts %s --overlay %s/o.y4m --face %s %s", g_pts, g_tmp,
             face, g_y4m);
    start_fails("keep_face", args, "short.fmf");
    /* A garbage --avatar-model. */
    snprintf(args, sizeof args,
             "--init-pts %s --avatar %s/a.y4m --avatar-model fixtures/fmtrack/bad/garbage.bin %s",
             g_pts, g_tmp, g_y4m);
    start_fails("keep_avatar", args, "garbage.bin");
    /* A bad --osc destination. */
    snprintf(args, sizeof args, "--init-pts %s --osc 127.0.0.1:70000 %s", g_pts, g_y4m);
    start_fails("keep_osc", args, "--osc");
    /* A --snapshot "folder" that is a file, and one that cannot be made. */
    snprintf(file, sizeof file, "%s/plain_file", g_tmp);
    write_precious(file);
    snprintf(args, sizeof args, "--init-pts %s --snapshot %s %s", g_pts, file, g_y4m);
    start_fails("keep_snap_file", args, "not a folder");
    snprintf(args, sizeof args, "--init-pts %s --snapshot /nonexistent/snaps %s", g_pts, g_y4m);
    start_fails("keep_snap_missing", args, "/nonexistent/snaps");
    /* An --overlay in a missing folder: found before frame 0. */
    snprintf(args, sizeof args, "--init-pts %s --overlay /nonexistent/o.y4m %s", g_pts, g_y4m);
    start_fails("keep_overlay", args, "/nonexistent/o.y4m");
    /* Starts outside the frame, or on one pixel; with the folder source the
     * size is known only at the first frame, still before anything is
     * written. */
    snprintf(args, sizeof args, "--init-box 400,300,50,50 %s", g_y4m);
    start_fails("keep_box_out", args, "outside the 320x240 frame");
    snprintf(args, sizeof args, "--init-box -500,10,50,50 %s", g_folder);
    start_fails("keep_box_out_folder", args, "outside the 320x240 frame");
    float xy[2 * 68];
    for (int k = 0; k < 68; k++) {
        xy[2 * k] = -900.0f - (float)(k % 17) * 5;
        xy[2 * k + 1] = -700.0f - (float)(k / 17) * 5;
    }
    snprintf(pts, sizeof pts, "%s/outside.pts", g_tmp);
    ck_assert_msg(fmio_pts_write(pts, xy, 68, err, sizeof err) == FM_OK, "%s", err);
    snprintf(args, sizeof args, "--init-pts %s %s", pts, g_mjpeg);
    start_fails("keep_pts_out", args, "only 0 of its 68 points are inside the 320x240 frame");
    for (int k = 0; k < 68; k++)
        xy[2 * k] = xy[2 * k + 1] = 100.0f;
    snprintf(pts, sizeof pts, "%s/one_pixel.pts", g_tmp);
    ck_assert_msg(fmio_pts_write(pts, xy, 68, err, sizeof err) == FM_OK, "%s", err);
    snprintf(args, sizeof args, "--init-pts %s %s", pts, g_y4m);
    start_fails("keep_pts_pixel", args, "one_pixel.pts: the points span less than 2 px");
    /* --model a directory: said so. */
    snprintf(args, sizeof args, "--model %s --init-box 100,60,120,120 %s", g_tmp, g_y4m);
    ck_assert_int_eq(fmtrack("model_dir", args), 1);
    char *e = tmp_text("model_dir", "err");
    ck_assert_msg(e && strstr(e, "is a directory"), "%s", e ? e : "");
    free(e);
    /* An output that is a directory or a device is refused, the device left
     * a device (renaming over it would replace the node with a file). */
    snprintf(args, sizeof args, "--init-box 100,60,120,120 --overlay %s %s", g_tmp, g_y4m);
    start_fails("keep_overlay_dir", args, "is a directory");
    snprintf(args, sizeof args, "--model %s --init-box 100,60,120,120 --csv /dev/full %s",
             g_model, g_y4m);
    ck_assert_int_eq(fmtrack("csv_dev", args), 1);
    e = tmp_text("csv_dev", "err");
    ck_assert_msg(e && strstr(e, "/dev/full: not a regular file"), "%s", e ? e : "");
    free(e);
    ck_assert_int_eq(stat("/dev/full", &sb), 0);
    ck_assert(S_ISCHR(sb.st_mode));
    /* A good run replaces the old file, leaving no temporary. */
    char csv[600], tmp[1024];
    snprintf(csv, sizeof csv, "%s/keep.csv", g_tmp);
    write_precious(csv);
    snprintf(args, sizeof args, "--model %s --init-pts %s --csv %s %s", g_model, g_pts, csv,
             g_y4m);
    ck_assert_int_eq(fmtrack("keep_ok", args), 0);
    fmio_csv_table t;
    ck_assert_msg(fmio_csv_read(csv, &t, err, sizeof err) == FM_OK, "%s", err);
    ck_assert_int_eq(t.n_rows, N_FRAMES);
    fmio_csv_table_free(&t);
    ck_assert_msg(!find_temp(csv, tmp, sizeof tmp), "temporary left: %s", tmp);
}
END_TEST

START_TEST(test_retry_waits_and_stops)
{
    NEED_CHAIN();
    /* --retry on a missing camera waits (saying so) until SIGTERM, then exits 0. */
    char exe[512], errp[640];
    snprintf(exe, sizeof exe, "%s/fmtrack", g_bin);
    snprintf(errp, sizeof errp, "%s/retry.err", g_tmp);
    pid_t pid = fork();
    ck_assert_int_ge(pid, 0);
    if (pid == 0) {
        if (!freopen(errp, "w", stderr))
            _exit(126);
        char csv[640];
        snprintf(csv, sizeof csv, "%s/retry.csv", g_tmp);
        execl(exe, exe, "--model", g_model, "--init-box", "1,1,50,50", "--retry", "--csv", csv,
              "/dev/video99", (char *)NULL);
        _exit(127);
    }
    /* Wait until it says it is retrying (the handlers are installed by then). */
    int said = 0;
    for (int i = 0; i < 400 && !said; i++) {
        usleep(50000);
        char *t = tt_slurp(errp);
        said = t && strstr(t, "retrying") != NULL;
        free(t);
    }
    ck_assert_msg(said, "fmtrack --retry never said it was retrying");
    kill(pid, SIGTERM);
    int status;
    ck_assert_int_eq(waitpid(pid, &status, 0), pid);
    ck_assert(WIFEXITED(status));
    ck_assert_int_eq(WEXITSTATUS(status), 0);
    char *e = tt_slurp(errp);
    ck_assert_ptr_nonnull(e);
    ck_assert_msg(strstr(e, "/dev/video99") && strstr(e, "retrying") &&
                      strstr(e, "stopped while waiting"),
                  "stderr: %s", e);
    free(e);
    /* Stopped before a frame: no output was made (nor a temporary left). */
    char csv[640], tmp[1024];
    snprintf(csv, sizeof csv, "%s/retry.csv", g_tmp);
    struct stat sb;
    ck_assert_msg(stat(csv, &sb) != 0, "%s was written", csv);
    ck_assert_msg(!find_temp(csv, tmp, sizeof tmp), "temporary left: %s", tmp);
}
END_TEST

START_TEST(test_bad_model_and_usage)
{
    char args[4096];
    /* A corrupt model (hand-made fixture) is rejected, naming the file. */
    snprintf(args, sizeof args,
             "--model fixtures/fmtrack/bad/garbage.bin --init-box 0,0,10,10 --csv - x.y4m");
    ck_assert_int_eq(fmtrack("badmodel", args), 1);
    char *e = tmp_text("badmodel", "err");
    ck_assert_ptr_nonnull(e);
    ck_assert_msg(strstr(e, "fixtures/fmtrack/bad/garbage.bin") != NULL, "stderr: %s", e);
    free(e);
    /* A missing model names the file too. */
    ck_assert_int_eq(fmtrack("nomodel", "--model /nonexistent/m.bin --init-box 0,0,9,9 x.y4m"),
                     1);
    e = tmp_text("nomodel", "err");
    ck_assert_ptr_nonnull(strstr(e, "/nonexistent/m.bin"));
    free(e);
    /* Usage errors exit 2 with a message. */
    ck_assert_int_eq(fmtrack("usage1", "--init-box 0,0,9,9 x.y4m"), 2);
    e = tmp_text("usage1", "err");
    ck_assert_ptr_nonnull(strstr(e, "--model"));
    free(e);
    /* No start option: the face detector in builds with dlib (then the
     * missing model is the error), else a message saying why not. */
    int dlib = fmd_available();
    ck_assert_int_eq(fmtrack("usage2", "--model m.bin x.y4m"), dlib ? 1 : 2);
    e = tmp_text("usage2", "err");
    ck_assert_msg(strstr(e, dlib ? "m.bin" : "--init-pts") && (dlib || strstr(e, "without dlib")),
                  "%s", e);
    free(e);
    ck_assert_int_eq(fmtrack("usage5", "--model m.bin --redetect 0 x.y4m"), 2);
    ck_assert_int_eq(fmtrack("usage6", "--model m.bin --init-box 1,2,3,4 --redetect 3 x.y4m"), 2);
    e = tmp_text("usage6", "err");
    ck_assert_ptr_nonnull(strstr(e, "automatic start"));
    free(e);
    ck_assert_int_eq(fmtrack("usage3", "--model m.bin --init-box 1,2,0,4 x.y4m"), 2);
    ck_assert_int_eq(fmtrack("usage4", "--model m.bin --init-box 1,2,3,4 --smooth -1 x.y4m"), 2);
    e = tmp_text("usage4", "err");
    ck_assert_ptr_nonnull(strstr(e, "--smooth"));
    free(e);
    ck_assert_int_eq(fmtrack("help", "--help"), 0);
    e = tmp_text("help", "out");
    ck_assert_ptr_nonnull(strstr(e, "--osc HOST:PORT"));
    ck_assert_ptr_nonnull(strstr(e, "--smooth FRAMES"));
    free(e);
}
END_TEST

START_TEST(test_sigterm_flushes)
{
    NEED_CHAIN();
    /* fmtrack reads a pipe we keep open: after 10 frames, SIGTERM; the CSV
     * must hold those rows (flushed) and fmtrack must exit 0. */
    char csv[512];
    snprintf(csv, sizeof csv, "%s/sig.csv", g_tmp);
    unlink(csv);
    int pfd[2];
    ck_assert_int_eq(pipe(pfd), 0);
    pid_t pid = fork();
    ck_assert_int_ge(pid, 0);
    if (pid == 0) {
        dup2(pfd[0], 0);
        close(pfd[0]);
        close(pfd[1]);
        char exe[512];
        snprintf(exe, sizeof exe, "%s/fmtrack", g_bin);
        freopen("/dev/null", "w", stderr);
        execl(exe, exe, "--model", g_model, "--init-pts", g_pts, "--quiet", "--csv", csv, "-",
              (char *)NULL);
        _exit(127);
    }
    close(pfd[0]);
    /* The Y4M header plus 10 frames (each "FRAME\n" + W*H bytes, Cmono). */
    char *y4m = NULL;
    FILE *f = fopen(g_y4m, "rb");
    ck_assert_ptr_nonnull(f);
    size_t cap = 64 + 10 * (6 + (size_t)W * H * 3);
    y4m = malloc(cap);
    size_t n = fread(y4m, 1, cap, f);
    fclose(f);
    char *hdr_end = memchr(y4m, '\n', n);
    ck_assert_ptr_nonnull(hdr_end);
    ck_assert_ptr_nonnull(strstr(y4m, "Cmono"));
    size_t want = (size_t)(hdr_end + 1 - y4m) + 10 * (6 + (size_t)W * H);
    ck_assert_uint_le(want, n);
    ck_assert_int_eq((long)write(pfd[1], y4m, want), (long)want);
    free(y4m);
    /* Wait for the 10 rows to appear in the CSV's temporary (the writer
     * flushes per frame on a pipe; the file is renamed into place at the
     * end, docs/bad-inputs.md). */
    long rows = 0;
    char tmp[1024] = "";
    for (int i = 0; i < 400 && rows < 11; i++) {
        usleep(50000);
        if (!tmp[0])
            find_temp(csv, tmp, sizeof tmp);
        char *t = tmp[0] ? tt_slurp(tmp) : NULL;
        rows = 0;
        for (char *c = t; c && *c; c++)
            rows += *c == '\n';
        free(t);
    }
    ck_assert_int_eq(rows, 11); /* header + 10 */
    struct stat sb;
    ck_assert_msg(stat(csv, &sb) != 0, "%s exists before the end of the run", csv);
    kill(pid, SIGTERM);
    int status;
    ck_assert_int_eq(waitpid(pid, &status, 0), pid);
    close(pfd[1]);
    ck_assert(WIFEXITED(status));
    ck_assert_int_eq(WEXITSTATUS(status), 0);
    fmio_csv_table t;
    char err[512];
    ck_assert_msg(fmio_csv_read(csv, &t, err, sizeof err) == FM_OK, "%s", err);
    ck_assert_int_eq(t.n_rows, 10);
    fmio_csv_table_free(&t);
    ck_assert_msg(!find_temp(csv, tmp, sizeof tmp), "temporary left: %s", tmp);
}
END_TEST

START_TEST(test_osc_output)
{
    NEED_CHAIN();
    int fd = socket(AF_INET, SOCK_DGRAM, 0);
    struct sockaddr_in a;
    memset(&a, 0, sizeof a);
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    ck_assert_int_eq(bind(fd, (struct sockaddr *)&a, sizeof a), 0);
    socklen_t al = sizeof a;
    getsockname(fd, (struct sockaddr *)&a, &al);
    char args[8192];
    snprintf(args, sizeof args, "--model %s --init-pts %s --max-frames 5 --osc 127.0.0.1:%u %s",
             g_model, g_pts, (unsigned)ntohs(a.sin_port), g_y4m);
    ck_assert_int_eq(fmtrack("osc", args), 0);
    int got = 0, with_jaw = 0;
    uint8_t buf[65536];
    struct pollfd p = {fd, POLLIN, 0};
    while (poll(&p, 1, 200) == 1) {
        ssize_t n = recv(fd, buf, sizeof buf, 0);
        ck_assert_int_gt(n, 16);
        ck_assert_int_eq(memcmp(buf, "#bundle", 8), 0);
        got++;
        for (ssize_t i = 0; i + 8 < n; i++)
            if (memcmp(buf + i, "jawOpen", 8) == 0)
                with_jaw++;
    }
    close(fd);
    ck_assert_int_eq(got, 5);
    ck_assert_int_ge(with_jaw, 4); /* the procedural head's jawOpen is sent when tracked */
}
END_TEST

START_TEST(test_overlay_avatar_side_by_side)
{
    NEED_CHAIN();
    char args[8192], out[512], snap[512];
    snprintf(out, sizeof out, "%s/view.y4m", g_tmp);
    snprintf(snap, sizeof snap, "%s/snaps", g_tmp);
    snprintf(args, sizeof args,
             "--model %s --init-pts %s --max-frames 4 --face %s --overlay %s --avatar %s "
             "--snapshot %s --snapshot-every 2 %s",
             g_model, g_pts, g_face, out, out, snap, g_y4m);
    ck_assert_int_eq(fmtrack("view", args), 0);
    char err[512];
    fmio_source *src;
    ck_assert_msg(fmio_source_open(out, NULL, &src, err, sizeof err) == FM_OK, "%s", err);
    int n = 0;
    fmio_frame fr;
    while (fmio_source_next(src, &fr, err, sizeof err) == FM_OK && !fr.eof) {
        ck_assert_int_eq(fr.image.width, 2 * W);
        ck_assert_int_eq(fr.image.height, H);
        n++;
    }
    fmio_source_close(src);
    ck_assert_int_eq(n, 4);
    char p[640];
    fmio_image im;
    snprintf(p, sizeof p, "%s/frame_000002.png", snap);
    ck_assert_msg(fmio_image_load(p, 3, &im, err, sizeof err) == FM_OK, "%s", err);
    ck_assert_int_eq(im.width, 2 * W);
    /* The avatar half is not blank: pixels vary. */
    int lo = 255, hi = 0;
    for (int y = H / 4; y < 3 * H / 4; y++)
        for (int x = W + W / 4; x < W + 3 * W / 4; x++) {
            int v = im.data[((size_t)y * (size_t)im.width + (size_t)x) * 3 + 1];
            lo = v < lo ? v : lo;
            hi = v > hi ? v : hi;
        }
    ck_assert_int_gt(hi - lo, 30);
    fmio_image_free(&im);
    snprintf(p, sizeof p, "%s/frame_000001.png", snap);
    ck_assert_int_ne(access(p, F_OK), 0); /* every 2nd frame only */
}
END_TEST

/* Frame 0 of video in RGB (malloc'd). */
static uint8_t *rgb_frame0(const char *video)
{
    char err[512];
    fmio_source_opts so;
    memset(&so, 0, sizeof so);
    so.want_channels = FMIO_RGB;
    fmio_source *src;
    ck_assert_msg(fmio_source_open(video, &so, &src, err, sizeof err) == FM_OK, "%s", err);
    fmio_frame fr;
    ck_assert_int_eq(fmio_source_next(src, &fr, err, sizeof err), FM_OK);
    ck_assert(!fr.eof && fr.image.width == W && fr.image.height == H && fr.image.channels == 3);
    uint8_t *rgb = malloc((size_t)W * H * 3);
    memcpy(rgb, fr.image.data, (size_t)W * H * 3);
    fmio_source_close(src);
    return rgb;
}

/* Frame 0 of the --overlay video fmtrack writes for model (RGB, malloc'd). */
static uint8_t *overlay_frame0(const char *tag, const char *model)
{
    char args[4096], out[512];
    snprintf(out, sizeof out, "%s/%s.y4m", g_tmp, tag);
    snprintf(args, sizeof args, "--model %s --init-pts %s --max-frames 1 --overlay %s %s", model,
             g_pts, out, g_y4m);
    ck_assert_int_eq(fmtrack(tag, args), 0);
    return rgb_frame0(out);
}

/* The test video tinted (strong chroma: fmsynth's skin is nearly gray), as
 * a C420jpeg Y4M of n frames at path. */
static void write_tinted(const char *path, int n)
{
    char err[512];
    fmio_source_opts so;
    memset(&so, 0, sizeof so);
    so.want_channels = FMIO_RGB;
    fmio_source *src;
    ck_assert_msg(fmio_source_open(g_y4m, &so, &src, err, sizeof err) == FM_OK, "%s", err);
    fmio_y4m_writer *w;
    ck_assert_msg(fmio_y4m_writer_open(path, W, H, 30, 1, 1, &w, err, sizeof err) == FM_OK, "%s", err);
    for (int k = 0; k < n; k++) {
        fmio_frame fr;
        ck_assert_int_eq(fmio_source_next(src, &fr, err, sizeof err), FM_OK);
        ck_assert(!fr.eof && fr.image.channels == 3);
        for (size_t i = 0; i < (size_t)W * H; i++) {
            uint8_t *px = fr.image.data + 3 * i;
            px[1] = (uint8_t)(px[1] * 3 / 5);
            px[2] = (uint8_t)(px[2] / 3);
        }
        ck_assert_int_eq(fmio_y4m_writer_frame(w, &fr.image, err, sizeof err), FM_OK);
    }
    ck_assert_int_eq(fmio_y4m_writer_close(w, err, sizeof err), FM_OK);
    fmio_source_close(src);
}

/* A colour source is overlaid in colour (the drawing aside, the overlay is
 * the input frame within Y4M's 4:2:0 re-encoding; drawn on the gray frame it
 * would be off by the chroma), and the tracker reads the same gray frames as
 * without --overlay: the same CSV, byte for byte. */
START_TEST(test_overlay_keeps_colour)
{
    NEED_CHAIN();
    char args[4096], tinted[600], out[600];
    snprintf(tinted, sizeof tinted, "%s/tinted.y4m", g_tmp);
    snprintf(out, sizeof out, "%s/ovc.y4m", g_tmp);
    write_tinted(tinted, 6);
    for (int k = 0; k < 2; k++) {
        snprintf(args, sizeof args, "--model %s --init-pts %s --csv %s/ovc%d.csv %s%s %s", g_model,
                 g_pts, g_tmp, k, k ? "--overlay " : "", k ? out : "", tinted);
        ck_assert_int_eq(fmtrack(k ? "ovc1" : "ovc0", args), 0);
    }
    char *a = tmp_text("ovc0", "csv"), *b = tmp_text("ovc1", "csv");
    ck_assert(a && b);
    ck_assert_msg(strcmp(a, b) == 0, "the CSV changed with --overlay");
    free(a);
    free(b);
    uint8_t *in = rgb_frame0(tinted), *ov = rgb_frame0(out);
    double chroma = 0, diff = 0;
    for (size_t i = 0; i < (size_t)W * H; i++) {
        const uint8_t *p = in + 3 * i, *q = ov + 3 * i;
        chroma += abs(p[0] - p[1]) + abs(p[1] - p[2]);
        for (int c = 0; c < 3; c++)
            diff += abs(p[c] - q[c]);
    }
    chroma /= (double)W * H;
    diff /= 3.0 * W * H;
    ck_assert_msg(chroma > 30.0, "input chroma %.2f", chroma);
    ck_assert_msg(diff < 4.0, "overlay vs input: mean %.2f gray levels (chroma %.1f)", diff, chroma);
    free(in);
    free(ov);
}
END_TEST

/* The overlay joins the landmarks with the iBUG contours only for a model
 * that says its landmarks are iBUG's (the procedural head's do); the same
 * model with that header flag cleared gets the points alone. */
START_TEST(test_overlay_lines_need_ibug_layout)
{
    NEED_CHAIN();
    uint8_t *blob;
    size_t n;
    char err[512], plain[600];
    ck_assert_msg(fmio_read_file(g_model, (size_t)1 << 30, &blob, &n, err, sizeof err) == FM_OK,
                  "%s", err);
    ck_assert_uint_eq(blob[6] & FM_MODEL_FLAG_IBUG68, FM_MODEL_FLAG_IBUG68);
    blob[6] = (uint8_t)(blob[6] & ~FM_MODEL_FLAG_IBUG68);
    uint32_t crc = fm__crc32(0, blob, n - 4);
    for (int i = 0; i < 4; i++)
        blob[n - 4 + (size_t)i] = (uint8_t)(crc >> (8 * i));
    snprintf(plain, sizeof plain, "%s/model_no_layout.bin", g_tmp);
    FILE *f = fopen(plain, "wb");
    ck_assert_ptr_nonnull(f);
    ck_assert_uint_eq(fwrite(blob, 1, n, f), n);
    ck_assert_int_eq(fclose(f), 0);
    free(blob);
    uint8_t *lines = overlay_frame0("ov_ibug", g_model), *points = overlay_frame0("ov_plain", plain);
    /* Tracking is the same (the flag is only a label), so the frames differ
     * only where the contours run, and there the first is greener (Y4M's
     * 4:2:0 chroma blurs a 1-pixel line, so compare sums, not pixels). */
    long differ = 0;
    double green_lines = 0, green_points = 0;
    for (size_t i = 0; i < (size_t)W * H; i++) {
        const uint8_t *a = lines + 3 * i, *b = points + 3 * i;
        int d = 0;
        for (int c = 0; c < 3; c++)
            d = abs(a[c] - b[c]) > d ? abs(a[c] - b[c]) : d;
        differ += d > 24;
        green_lines += a[1] - 0.5 * (a[0] + a[2]);
        green_points += b[1] - 0.5 * (b[0] + b[2]);
    }
    ck_assert_msg(differ > 100, "%ld pixels differ", differ);
    ck_assert_msg(green_lines > green_points + 20.0 * (double)differ,
                  "green sum with lines %.0f, points only %.0f, %ld pixels differ", green_lines,
                  green_points, differ);
    free(lines);
    free(points);
}
END_TEST

/* ---- the automatic start (issue 14; builds with dlib) ------------------------ */


/* No start option: the detector finds the face on frame 0. */
START_TEST(test_auto_start)
{
    NEED_CHAIN();
    if (!tt_have_detector("test_auto_start"))
        return;
    char args[8192], csv[512], err[512];
    accuracy a;
    snprintf(csv, sizeof csv, "%s/auto.csv", g_tmp);
    snprintf(args, sizeof args, "--model %s --landmarks --csv %s %s", g_model, csv, g_y4m);
    ck_assert_int_eq(fmtrack("auto", args), 0);
    compare_gt(csv, &a);
    check_accuracy("auto start", &a, N_FRAMES);
    fmio_csv_table t;
    ck_assert_msg(fmio_csv_read(csv, &t, err, sizeof err) == FM_OK, "%s", err);
    ck_assert_int_eq(fmio_csv_get(&t, 0, fmio_csv_col(&t, "status")), 1); /* frame 0 */
    fmio_csv_table_free(&t);
    char *e = tmp_text("auto", "err");
    ck_assert_msg(e && strstr(e, " 1 detections"), "%s", e ? e : "(none)");
    free(e);
}
END_TEST

#define OCC_FRAMES 75 /* the occluder video: */
#define OCC_FROM 15   /* frames OCC_FROM.. */
#define OCC_LEN 30    /* ..OCC_FROM + OCC_LEN - 1 have the face hidden */
#define OCC_BACK 10   /* frames allowed to find the face again */

/* The face hidden for OCC_LEN frames: a flat gray card over the box of the
 * frame's true landmarks, 40% larger, so no face is in the frame. */
static void make_occluded(const char *in, const char *out, const fmio_csv_table *gt)
{
    char err[512];
    fmio_source *src;
    fmio_y4m_writer *w;
    ck_assert_int_eq(fmio_source_open(in, NULL, &src, err, sizeof err), FM_OK);
    ck_assert_int_eq(fmio_y4m_writer_open(out, W, H, 30, 1, 0, &w, err, sizeof err), FM_OK);
    int c0 = fmio_csv_col(gt, "x0");
    ck_assert_int_ge(c0, 0);
    for (long i = 0; i < OCC_FRAMES; i++) {
        fmio_frame fr;
        ck_assert_int_eq(fmio_source_next(src, &fr, err, sizeof err), FM_OK);
        ck_assert(!fr.eof);
        if (i >= OCC_FROM && i < OCC_FROM + OCC_LEN) {
            float xy[2 * 68], box[4];
            for (int k = 0; k < 2 * 68; k++)
                xy[k] = (float)fmio_csv_get(gt, i, c0 + k);
            ck_assert(bbox(xy, 68, box));
            int x0 = (int)(box[0] - 0.2f * box[2]), x1 = (int)(box[0] + 1.2f * box[2]);
            int y0 = (int)(box[1] - 0.2f * box[3]), y1 = (int)(box[1] + 1.2f * box[3]);
            for (int y = y0 < 0 ? 0 : y0; y < H && y <= y1; y++)
                for (int x = x0 < 0 ? 0 : x0; x < W && x <= x1; x++)
                    fr.image.data[y * W + x] = 110;
        }
        ck_assert_int_eq(fmio_y4m_writer_frame(w, &fr.image, err, sizeof err), FM_OK);
    }
    ck_assert_int_eq(fmio_y4m_writer_close(w, err, sizeof err), FM_OK);
    fmio_source_close(src);
}

/* No start option; the face hidden for 30 frames; found again within 10. */
START_TEST(test_auto_start_reacquires)
{
    NEED_CHAIN();
    if (!tt_have_detector("test_auto_start_reacquires"))
        return;
    char cmd[8192], video[512], gt_path[512], occ[512], csv[512], err[512];
    snprintf(video, sizeof video, "%s/occ_src.y4m", g_tmp);
    snprintf(gt_path, sizeof gt_path, "%s/occ_gt.csv", g_tmp);
    snprintf(occ, sizeof occ, "%s/occ.y4m", g_tmp);
    snprintf(csv, sizeof csv, "%s/occ.csv", g_tmp);
    snprintf(cmd, sizeof cmd,
             "%s/fmsynth video --model %s --out %s --gt %s --frames %d --size %dx%d --seed 9 "
             "--identity zero >%s/occ_synth.log 2>&1",
             g_bin, g_face, video, gt_path, OCC_FRAMES, W, H, g_tmp);
    ck_assert_int_eq(run(cmd), 0);
    fmio_csv_table gt, t;
    ck_assert_msg(fmio_csv_read(gt_path, &gt, err, sizeof err) == FM_OK, "%s", err);
    make_occluded(video, occ, &gt);
    snprintf(cmd, sizeof cmd, "--model %s --landmarks --csv %s %s", g_model, csv, occ);
    ck_assert_int_eq(fmtrack("occ", cmd), 0);
    ck_assert_msg(fmio_csv_read(csv, &t, err, sizeof err) == FM_OK, "%s", err);
    ck_assert_int_eq(t.n_rows, OCC_FRAMES);
    int sc = fmio_csv_col(&t, "status"), tx = fmio_csv_col(&t, "x0"), gx = fmio_csv_col(&gt, "x0");
    ck_assert(sc >= 0 && tx >= 0 && gx >= 0);
    /* Per frame: tracked and within 2 x the suite's landmark bound. */
    int good[OCC_FRAMES], n_before = 0, n_hidden_tracked = 0;
    for (long r = 0; r < OCC_FRAMES; r++) {
        double se = 0;
        for (int k = 0; k < 2 * 68; k++) {
            double d = fmio_csv_get(&t, r, tx + k) - fmio_csv_get(&gt, r, gx + k);
            se += d * d;
        }
        int tracked = fmio_csv_get(&t, r, sc) == 1;
        good[r] = tracked && sqrt(se / 68) < 2 * MAX_LMK_PX;
        n_before += r < OCC_FROM && good[r];
        n_hidden_tracked += r >= OCC_FROM && r < OCC_FROM + OCC_LEN && tracked;
    }
    /* The first frame from which every frame is good again. */
    int back = OCC_FRAMES;
    while (back > 0 && good[back - 1])
        back--;
    fmio_csv_table_free(&t);
    fmio_csv_table_free(&gt);
    char *e = tmp_text("occ", "err");
    fprintf(stderr,
            "  occluder: %d/%d good before, %d of %d hidden frames reported tracked, good again "
            "from frame %d (the face is back at %d); %s",
            n_before, OCC_FROM, n_hidden_tracked, OCC_LEN, back, OCC_FROM + OCC_LEN,
            e && strstr(e, "frames:") ? strstr(e, "frames:") : "\n");
    ck_assert_int_eq(n_before, OCC_FROM);
    ck_assert_msg(back <= OCC_FROM + OCC_LEN + OCC_BACK, "face found again only at frame %d",
                  back);
    ck_assert_msg(e && strstr(e, "restarts after loss") && !strstr(e, " 0 restarts after loss"),
                  "no restart after the occlusion: %s", e ? e : "(none)");
    free(e);
}
END_TEST

int main(void)
{
    const char *b = getenv("FM_BUILD"), *t = getenv("FM_TMP");
    snprintf(g_bin, sizeof g_bin, "%s/bin", b ? b : "build");
    snprintf(g_tmp, sizeof g_tmp, "%s/fmtrack", t ? t : "/tmp");
    mkdir(t ? t : "/tmp", 0777);
    mkdir(g_tmp, 0777);
    build_chain();
    if (!g_ready)
        fprintf(stderr, "test_fmtrack: %s\n", g_chain_err);

    Suite *s = suite_create("fmtrack");
    TCase *tc = tcase_create("core");
    tcase_set_timeout(tc, 120);
    tcase_add_test(tc, test_bad_model_and_usage);
    tcase_add_test(tc, test_overlay_lines_need_ibug_layout);
    tcase_add_test(tc, test_overlay_keeps_colour);
    tcase_add_test(tc, test_track_y4m);
    tcase_add_test(tc, test_track_mjpeg_and_folder);
    tcase_add_test(tc, test_crop_same_csv);
    tcase_add_test(tc, test_yuyv_in_place_same_csv);
    tcase_add_test(tc, test_init_box);
    tcase_add_test(tc, test_search_runs);
    tcase_add_test(tc, test_start_falls_through);
    tcase_add_test(tc, test_face_leaves_and_returns);
    tcase_add_test(tc, test_stdin_and_max_frames);
    tcase_add_test(tc, test_corrupt_jpeg_mid_stream);
    tcase_add_test(tc, test_no_device);
    tcase_add_test(tc, test_bad_sources_and_outputs);
    tcase_add_test(tc, test_failed_start_keeps_outputs);
    tcase_add_test(tc, test_retry_waits_and_stops);
    tcase_add_test(tc, test_sigterm_flushes);
    tcase_add_test(tc, test_osc_output);
    tcase_add_test(tc, test_overlay_avatar_side_by_side);
    tcase_add_test(tc, test_auto_start);
    tcase_add_test(tc, test_auto_start_reacquires);
    suite_add_tcase(s, tc);
    SRunner *sr = srunner_create(s);
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
