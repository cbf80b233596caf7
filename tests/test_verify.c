/* Check suite: the face verifier (docs/runtime.md, "Face verifier") end to
 * end. The procedural head -> fmsynth setup (60 shots, office) -> fmtrain
 * (reduced regressor, the default verifier) -> fmsynth talk video (office,
 * textured background), then with libfm in-process:
 *  - the model carries a verifier, and tracking the video from the first
 *    frame's landmarks loses no frame (no false reject);
 *  - starts from rough boxes (the true landmarks' box scaled 0.7 / 1 / 1.5
 *    and shifted by -25 / 0 / +25 % in x and y, on 6 frames) reach the face
 *    (landmark RMSE < 5 px) within 3 frames, and no frame more than 20 px
 *    off is reported tracked;
 *  - a frame whose content jumps by 80-150 px is not tracked off the face;
 *  - an 8x6 noise frame (fm_tracker_start_search) and a 17x13 gradient
 *    (start box 2,2,10,8) report no tracked frame;
 *  - cfg.verify = 0 tracks the same motions (the margin still reported);
 *  - the verifier section of model.bin: sizes, every reader check, a model
 *    without it loads (margin 0), and the tracker's margin equals the
 *    trainer's reference (fmt_verify_margin) on a hand model.
 * Needs $FM_BUILD/bin/fmsynth and fmtrain; writes only under $FM_TMP. */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "face/face.h"
#include "face/procedural.h"
#include "fm.h"
#include "io/motion_csv.h"
#include "io/video.h"
#include "runtime/format/model_format.h"
#include "test_model_fixture.h"
#include "test_tool_util.h"
#include "trainer/verify.h"

#define W 640
#define H 480
#define N_FRAMES 100

static char g_dir[256], g_bin[256];
static uint8_t *g_frames;  /* N_FRAMES gray frames */
static float g_gt[N_FRAMES][2 * 68];

static void run(const char *cmd)
{
    tt_run(g_dir, cmd);
}

/* Face, setup, model and video under g_dir. */
static void build_fixture(void)
{
    char cmd[4096];
    tt_fresh_face(g_dir);
    snprintf(cmd, sizeof cmd,
             "%s/fmsynth setup --model %s/face.fmf --out %s/setup --gray --seed 1 --identity zero",
             g_bin, g_dir, g_dir);
    run(cmd);
    /* a reduced regressor: what is tested here is the verifier */
    snprintf(cmd, sizeof cmd,
             "%s/fmtrain -q --ferns 100 --aug-rot 4 --aug-expr 2 %s/setup %s/model.bin",
             g_bin, g_dir, g_dir);
    run(cmd);
    snprintf(cmd, sizeof cmd,
             "%s/fmsynth video --model %s/face.fmf --out %s/video.y4m --gt %s/gt.csv --frames %d "
             "--lighting office --seed 2 --identity zero",
             g_bin, g_dir, g_dir, g_dir, N_FRAMES);
    run(cmd);

}

/* The fixture, once per process. */
static void fixture(void)
{
    if (g_frames)
        return;
    const char *tmp = getenv("FM_TMP"), *build = getenv("FM_BUILD");
    snprintf(g_dir, sizeof g_dir, "%s/verify", tmp ? tmp : "/tmp");
    snprintf(g_bin, sizeof g_bin, "%s/bin", build ? build : "build");
    char path[1024], err[512];
    /* FM_TEST_REUSE=1: keep an earlier run's fixture (while developing) */
    snprintf(path, sizeof path, "%s/gt.csv", g_dir);
    FILE *old = getenv("FM_TEST_REUSE") ? fopen(path, "r") : NULL;
    if (old)
        fclose(old);
    else
        build_fixture();
    fmio_csv_table gt;
    snprintf(path, sizeof path, "%s/gt.csv", g_dir);
    ck_assert_int_eq(fmio_csv_read(path, &gt, err, sizeof err), FM_OK);
    ck_assert_int_eq(gt.n_rows, N_FRAMES);
    int cx0 = fmio_csv_col(&gt, "x0");
    ck_assert_int_ge(cx0, 0);
    for (int i = 0; i < N_FRAMES; i++)
        for (int k = 0; k < 2 * 68; k++)
            g_gt[i][k] = (float)fmio_csv_get(&gt, i, cx0 + k);
    fmio_csv_table_free(&gt);
    g_frames = malloc((size_t)N_FRAMES * W * H);
    fmio_source *src;
    snprintf(path, sizeof path, "%s/video.y4m", g_dir);
    ck_assert_int_eq(fmio_source_open(path, NULL, &src, err, sizeof err), FM_OK);
    for (int i = 0; i < N_FRAMES; i++) {
        fmio_frame fr;
        ck_assert_int_eq(fmio_source_next(src, &fr, err, sizeof err), FM_OK);
        ck_assert(!fr.eof);
        fm_image im;
        ck_assert_int_eq(fmio_image_as_fm(&fr.image, &im), FM_OK);
        ck_assert_int_eq(im.width, W);
        for (int y = 0; y < H; y++)
            for (int x = 0; x < W; x++)
                g_frames[((size_t)i * H + (size_t)y) * W + (size_t)x] =
                    im.data[(ptrdiff_t)y * im.stride + (ptrdiff_t)x * im.pixel_step];
    }
    fmio_source_close(src);
}

static fm_image frame(int i)
{
    fm_image im = {g_frames + (size_t)i * W * H, W, H, W, 1};
    return im;
}

typedef struct {
    void *model_mem, *tracker_mem;
    fm_model *m;
    fm_tracker *t;
} rig;

static void rig_open(rig *r, const char *name, const fm_tracker_config *cfg)
{
    char path[1024];
    size_t n, need;
    snprintf(path, sizeof path, "%s/%s", g_dir, name);
    uint8_t *blob = tt_read_file(path, &n);
    ck_assert_int_eq(fm_model_measure(blob, n, &need), FM_OK);
    r->model_mem = malloc(need);
    ck_assert_int_eq(fm_model_init(r->model_mem, need, blob, n, &r->m), FM_OK);
    free(blob);
    ck_assert_int_eq(fm_tracker_size(r->m, cfg, &need), FM_OK);
    r->tracker_mem = malloc(need);
    ck_assert_int_eq(fm_tracker_init(r->tracker_mem, need, r->m, cfg, FM_VERSION_NUMBER, &r->t),
                     FM_OK);
}

static void rig_close(rig *r)
{
    free(r->tracker_mem);
    free(r->model_mem);
}

static double rmse(const fm_result *r, const float *gt)
{
    double s = 0;
    for (int k = 0; k < 68; k++) {
        double dx = r->landmarks[2 * k] - gt[2 * k], dy = r->landmarks[2 * k + 1] - gt[2 * k + 1];
        s += dx * dx + dy * dy;
    }
    return sqrt(s / 68);
}

START_TEST(test_no_false_reject)
{
    fixture();
    rig r;
    rig_open(&r, "model.bin", NULL);
    fm_model_info info;
    fm_model_info_get(r.m, &info);
    ck_assert_int_gt(info.n_verify_ferns, 0);
    fm_image im = frame(0);
    ck_assert_int_eq(fm_tracker_start_landmarks(r.t, &im, g_gt[0], 68), FM_OK);
    int lost = 0;
    double sum = 0, min_margin = INFINITY;
    for (int i = 0; i < N_FRAMES; i++) {
        im = frame(i);
        fm_result res;
        fm_status st = fm_track(r.t, &im, &res);
        if (st != FM_OK) {
            lost++;
            ck_assert_int_eq(fm_tracker_start_landmarks(r.t, &im, g_gt[i], 68), FM_OK);
            continue;
        }
        sum += rmse(&res, g_gt[i]);
        min_margin = res.verify < min_margin ? res.verify : min_margin;
    }
    fprintf(stderr, "verify: tracked video: %d of %d frames lost, RMSE %.3f px, lowest margin %.3f\n",
            lost, N_FRAMES, sum / (N_FRAMES - lost), min_margin);
    ck_assert_int_eq(lost, 0);
    rig_close(&r);
}
END_TEST

START_TEST(test_start_box_grid)
{
    fixture();
    rig r;
    rig_open(&r, "model.bin", NULL);
    static const float scales[3] = {0.7f, 1.0f, 1.5f}, shifts[3] = {-0.25f, 0.0f, 0.25f};
    int starts = 0, reached = 0, bad = 0;
    double worst_bad = 0;
    for (int f0 = 0; f0 + 3 <= N_FRAMES; f0 += 19) {
        float mn[2] = {INFINITY, INFINITY}, mx[2] = {-INFINITY, -INFINITY};
        for (int k = 0; k < 68; k++)
            for (int c = 0; c < 2; c++) {
                mn[c] = g_gt[f0][2 * k + c] < mn[c] ? g_gt[f0][2 * k + c] : mn[c];
                mx[c] = g_gt[f0][2 * k + c] > mx[c] ? g_gt[f0][2 * k + c] : mx[c];
            }
        const float bw = mx[0] - mn[0], bh = mx[1] - mn[1];
        const float cx = 0.5f * (mn[0] + mx[0]), cy = 0.5f * (mn[1] + mx[1]);
        for (int si = 0; si < 3; si++)
            for (int xi = 0; xi < 3; xi++)
                for (int yi = 0; yi < 3; yi++) {
                    const float w = scales[si] * bw, h = scales[si] * bh;
                    const float x = cx + shifts[xi] * bw - 0.5f * w, y = cy + shifts[yi] * bh - 0.5f * h;
                    fm_image im = frame(f0);
                    starts++;
                    fm_status st = fm_tracker_start_box(r.t, &im, x, y, w, h);
                    int ok = 0;
                    double best = INFINITY;
                    fm_status st0 = st;
                    for (int i = f0; i < f0 + 3 && st == FM_OK; i++) {
                        im = frame(i);
                        fm_result res;
                        st = fm_track(r.t, &im, &res);
                        if (st != FM_OK)
                            break;
                        double e = rmse(&res, g_gt[i]);
                        best = e < best ? e : best;
                        ok |= e < 5.0;
                        if (e > 20.0) {
                            bad++;
                            worst_bad = e > worst_bad ? e : worst_bad;
                        }
                    }
                    reached += ok;
                    if (!ok)
                        fprintf(stderr, "verify: start box frame %d scale %.2f shift %+.2f %+.2f: not reached "
                                "(start %s, best %.1f px)\n", f0, (double)scales[si], (double)shifts[xi],
                                (double)shifts[yi], fm_status_name(st0), best);
                }
    }
    fprintf(stderr, "verify: start boxes: %d of %d reached the face within 3 frames, %d frames > 20 px "
                    "reported tracked (worst %.1f px)\n", reached, starts, bad, worst_bad);
    ck_assert_int_eq(bad, 0);
    ck_assert_int_eq(reached, starts);
    rig_close(&r);
}
END_TEST

START_TEST(test_jump_lost)
{
    fixture();
    rig r;
    rig_open(&r, "model.bin", NULL);
    uint8_t *shifted = malloc((size_t)W * H);
    static const int jumps[4][2] = {{80, 0}, {-120, 0}, {0, 100}, {150, -40}};
    int tracked_off = 0, tracked_frames = 0;
    for (int j = 0; j < 4; j++) {
        const int f0 = 10 + 20 * j, dx = jumps[j][0], dy = jumps[j][1];
        fm_image im = frame(f0);
        ck_assert_int_eq(fm_tracker_start_landmarks(r.t, &im, g_gt[f0], 68), FM_OK);
        fm_result res;
        ck_assert_int_eq(fm_track(r.t, &im, &res), FM_OK);
        /* the next 5 frames with their content moved by (dx, dy) (border
         * pixels repeated): the face is now 80-150 px from the last result */
        for (int i = f0 + 1; i <= f0 + 5; i++) {
            const uint8_t *src = g_frames + (size_t)i * W * H;
            for (int y = 0; y < H; y++)
                for (int x = 0; x < W; x++) {
                    int sx = x - dx, sy = y - dy;
                    sx = sx < 0 ? 0 : (sx >= W ? W - 1 : sx);
                    sy = sy < 0 ? 0 : (sy >= H ? H - 1 : sy);
                    shifted[(size_t)y * W + (size_t)x] = src[(size_t)sy * W + (size_t)sx];
                }
            fm_image sim = {shifted, W, H, W, 1};
            if (fm_track(r.t, &sim, &res) != FM_OK)
                break;
            float gt[2 * 68];
            for (int k = 0; k < 68; k++) {
                gt[2 * k] = g_gt[i][2 * k] + (float)dx;
                gt[2 * k + 1] = g_gt[i][2 * k + 1] + (float)dy;
            }
            tracked_frames++;
            tracked_off += rmse(&res, gt) > 20.0;
            fprintf(stderr, "verify: jump (%d, %d) at frame %d: frame %d tracked, %.1f px from the face, "
                    "margin %.2f\n", dx, dy, f0, i, rmse(&res, gt), (double)res.verify);
        }
    }
    fprintf(stderr, "verify: jumps: %d frames reported tracked after the jump, %d of them > 20 px off\n",
            tracked_frames, tracked_off);
    ck_assert_int_eq(tracked_off, 0);
    free(shifted);
    rig_close(&r);
}
END_TEST

/* Ten frames of an image after a start: how many report TRACKED. */
static int tracked_of(fm_tracker *t, const fm_image *im, fm_status start)
{
    int n = 0;
    for (int i = 0; i < 10 && start == FM_OK; i++) {
        fm_result res;
        fm_status st = fm_track(t, im, &res);
        ck_assert(st == FM_OK || st == FM_E_LOST);
        ck_assert_int_eq(res.state, st == FM_OK ? FM_STATE_TRACKED : FM_STATE_LOST);
        n += st == FM_OK;
    }
    return n;
}

START_TEST(test_non_faces_lost)
{
    fixture();
    rig r;
    rig_open(&r, "model.bin", NULL);
    /* an 8x6 crop of noise, searched */
    uint8_t noise[8 * 6];
    unsigned s = 12345;
    for (int i = 0; i < 8 * 6; i++) {
        s = s * 1664525u + 1013904223u;
        noise[i] = (uint8_t)(s >> 24);
    }
    fm_image nim = {noise, 8, 6, 8, 1};
    fm_status st = fm_tracker_start_search(r.t, &nim);
    ck_assert(st == FM_OK || st == FM_E_LOST);
    ck_assert_int_eq(tracked_of(r.t, &nim, st), 0);
    /* a 17x13 gradient with a start box 2,2,10,8 */
    uint8_t grad[17 * 13];
    for (int y = 0; y < 13; y++)
        for (int x = 0; x < 17; x++)
            grad[y * 17 + x] = (uint8_t)(x * 12 + y * 5);
    fm_image gim = {grad, 17, 13, 17, 1};
    st = fm_tracker_start_box(r.t, &gim, 2, 2, 10, 8);
    ck_assert(st == FM_OK || st == FM_E_LOST);
    ck_assert_int_eq(tracked_of(r.t, &gim, st), 0);
    /* a background-only frame: the video frame with the face region filled
     * by the frame's left columns, started where the face was */
    uint8_t *bg = malloc((size_t)W * H);
    memcpy(bg, g_frames, (size_t)W * H);
    for (int y = 0; y < H; y++)
        for (int x = W / 4; x < 3 * W / 4; x++)
            bg[(size_t)y * W + (size_t)x] = bg[(size_t)y * W + (size_t)(x % (W / 4))];
    fm_image bim = {bg, W, H, W, 1};
    st = fm_tracker_start_landmarks(r.t, &bim, g_gt[0], 68);
    ck_assert(st == FM_OK || st == FM_E_LOST);
    ck_assert_int_eq(tracked_of(r.t, &bim, st), 0);
    free(bg);
    rig_close(&r);
}
END_TEST

START_TEST(test_verify_off)
{
    fixture();
    fm_tracker_config cfg;
    fm_tracker_config_default(&cfg);
    cfg.verify = 0;
    rig a, b;
    rig_open(&a, "model.bin", &cfg);
    rig_open(&b, "model.bin", NULL);
    /* off: the result is the same motion, the margin is still reported */
    fm_image im = frame(0);
    ck_assert_int_eq(fm_tracker_start_landmarks(a.t, &im, g_gt[0], 68), FM_OK);
    ck_assert_int_eq(fm_tracker_start_landmarks(b.t, &im, g_gt[0], 68), FM_OK);
    for (int i = 0; i < 5; i++) {
        im = frame(i);
        fm_result ra, rb;
        ck_assert_int_eq(fm_track(a.t, &im, &ra), FM_OK);
        ck_assert_int_eq(fm_track(b.t, &im, &rb), FM_OK);
        ck_assert(memcmp(&ra.motion, &rb.motion, sizeof ra.motion) == 0);
        ck_assert(ra.verify == rb.verify && ra.verify > 0);
    }
    /* with verification off the gradient frame is what the tracker reported
     * before the verifier: tracked (the failure this suite guards against) */
    uint8_t grad[17 * 13];
    for (int y = 0; y < 13; y++)
        for (int x = 0; x < 17; x++)
            grad[y * 17 + x] = (uint8_t)(x * 12 + y * 5);
    fm_image gim = {grad, 17, 13, 17, 1};
    fm_status st = fm_tracker_start_box(a.t, &gim, 2, 2, 10, 8);
    fprintf(stderr, "verify: off: the gradient frame start %s, %d of 10 frames tracked\n",
            fm_status_name(st), tracked_of(a.t, &gim, st));
    rig_close(&a);
    rig_close(&b);
}
END_TEST


/* A hand verifier on the small fixture model of the model suites. */
static void hand_verifier(fmt_model *fm)
{
    fmt_verifier *v = &fm->verify;
    v->n_points = 6;
    v->depth = 2;
    v->n_ferns = 3;
    v->point_landmark = calloc(6, sizeof *v->point_landmark);
    v->point_offset = calloc(18, sizeof *v->point_offset);
    v->pair = calloc(12, sizeof *v->pair);
    v->thresh = calloc(6, sizeof *v->thresh);
    v->score = calloc(12, sizeof *v->score);
    for (int p = 0; p < 6; p++) {
        v->point_landmark[p] = p * 2;
        v->point_offset[3 * p] = 0.5f * (float)(p % 3);
    }
    for (int i = 0; i < 6; i++) {
        v->pair[2 * i] = (uint16_t)(i % 6);
        v->pair[2 * i + 1] = (uint16_t)((i + 2) % 6);
        v->thresh[i] = (int16_t)(i * 3 - 7);
    }
    for (int i = 0; i < 12; i++)
        v->score[i] = (int16_t)((i * 37) % 200 - 100);
    v->unit = 1.0f / 256.0f;
    v->threshold = -50;
}

static void fix_crc(uint8_t *b, size_t n)
{
    uint32_t c = fm__crc32(0, b, n - 4);
    for (int i = 0; i < 4; i++)
        b[n - 4 + (size_t)i] = (uint8_t)(c >> (8 * i));
}

static fm_status measure_mod(const uint8_t *b, size_t n, size_t at, uint8_t val)
{
    uint8_t *c = malloc(n);
    memcpy(c, b, n);
    c[at] = val;
    fix_crc(c, n);
    size_t need;
    fm_status st = fm_model_measure(c, n, &need);
    free(c);
    return st;
}

START_TEST(test_verify_section)
{
    fmt_model fm, plain;
    fx_params p;
    fx_default(&p);
    fx_build(&plain, &p, 7);
    fx_build(&fm, &p, 7);
    hand_verifier(&fm);
    uint8_t *b, *b0;
    size_t n, n0, need;
    ck_assert_int_eq(fmt_model_serialize(&fm, &b, &n), FM_OK);
    ck_assert_int_eq(fmt_model_serialize(&plain, &b0, &n0), FM_OK);
    /* 16 header bytes, 6 points of 14, 3 ferns of 2 x 6 + 4 x 2 */
    ck_assert_uint_eq(n, n0 + 16 + 6 * 14 + 3 * 20);
    ck_assert_uint_eq(b[6] & FM_MODEL_FLAG_VERIFY, FM_MODEL_FLAG_VERIFY);
    ck_assert_uint_eq(b0[6] & FM_MODEL_FLAG_VERIFY, 0);
    ck_assert_int_eq(fm_model_measure(b, n, &need), FM_OK);
    const size_t sec = n - 4 - (16 + 6 * 14 + 3 * 20);
    /* the reader rejects what is wrong in the section */
    ck_assert_int_eq(measure_mod(b, n, sec + 3, 1), FM_E_MODEL_CORRUPT);          /* reserved */
    ck_assert_int_eq(measure_mod(b, n, sec + 2, 0), FM_E_MODEL_CORRUPT);          /* depth 0 */
    ck_assert_int_eq(measure_mod(b, n, sec + 2, 9), FM_E_MODEL_LIMIT);            /* depth 9 */
    ck_assert_int_eq(measure_mod(b, n, sec + 1, 0x10), FM_E_MODEL_LIMIT);         /* 4102 points */
    ck_assert_int_eq(measure_mod(b, n, sec + 16, 68), FM_E_MODEL_CORRUPT);        /* landmark 68 */
    ck_assert_int_eq(measure_mod(b, n, sec + 16 + 84, 6), FM_E_MODEL_CORRUPT);    /* pair a = 6 */
    ck_assert_int_eq(measure_mod(b, n, sec + 11, 0xff), FM_E_MODEL_CORRUPT);      /* unit NaN */
    ck_assert_int_eq(measure_mod(b, n, 6, b[6] & ~FM_MODEL_FLAG_VERIFY), FM_E_MODEL_CORRUPT);
    ck_assert_int_eq(measure_mod(b, n, 6, b[6] | 4u), FM_E_MODEL_CORRUPT);        /* unknown flag */
    ck_assert_int_eq(measure_mod(b0, n0, 6, b0[6] | FM_MODEL_FLAG_VERIFY), FM_E_MODEL_CORRUPT);
    /* both load; the margin the tracker reports is the trainer's reference */
    void *mm = malloc(need), *mm0;
    fm_model *m, *m0;
    ck_assert_int_eq(fm_model_init(mm, need, b, n, &m), FM_OK);
    ck_assert_int_eq(fm_model_measure(b0, n0, &need), FM_OK);
    mm0 = malloc(need);
    ck_assert_int_eq(fm_model_init(mm0, need, b0, n0, &m0), FM_OK);
    fm_model_info info;
    fm_model_info_get(m, &info);
    ck_assert_int_eq(info.n_verify_ferns, 3);
    fm_model_info_get(m0, &info);
    ck_assert_int_eq(info.n_verify_ferns, 0);
    uint8_t *px = malloc(320 * 240);
    for (int i = 0; i < 320 * 240; i++)
        px[i] = (uint8_t)((i * 2654435761u) >> 24);
    fm_image im = {px, 320, 240, 320, 1};
    fm_tracker_config cfg;
    fm_tracker_config_default(&cfg);
    cfg.verify = 0; /* a hand model: report the margin, do not decide */
    cfg.lost_spread_px = 1e6f;
    for (int k = 0; k < 2; k++) {
        fm_model *mk = k ? m0 : m;
        ck_assert_int_eq(fm_tracker_size(mk, &cfg, &need), FM_OK);
        void *tm = malloc(need);
        fm_tracker *t;
        ck_assert_int_eq(fm_tracker_init(tm, need, mk, &cfg, FM_VERSION_NUMBER, &t), FM_OK);
        fm_motion mo;
        memset(&mo, 0, sizeof mo);
        mo.n_expr = p.n_expr;
        mo.rot[0] = 1;
        mo.trans[2] = -60;
        ck_assert_int_eq(fm_tracker_start_motion(t, &im, &mo), FM_OK);
        fm_result r;
        ck_assert_int_eq(fm_track(t, &im, &r), FM_OK);
        float x[FM_MAX_EXPR + 7];
        memcpy(x, r.motion.expr, (size_t)p.n_expr * sizeof(float));
        memcpy(x + p.n_expr, r.motion.rot, 4 * sizeof(float));
        memcpy(x + p.n_expr + 4, r.motion.trans, 3 * sizeof(float));
        const float ref = fmt_verify_margin(k ? &plain : &fm, &im, x);
        ck_assert_msg(r.verify == ref, "margin %g, trainer %g", (double)r.verify, (double)ref);
        if (k)
            ck_assert(r.verify == 0.0f);
        free(tm);
    }
    free(px);
    free(mm);
    free(mm0);
    free(b);
    free(b0);
    fmt_model_free(&fm);
    fmt_model_free(&plain);
}
END_TEST

static Suite *verify_suite(void)
{
    Suite *s = suite_create("verify");
    TCase *tc = tcase_create("verify");
    tcase_set_timeout(tc, 300);
    tcase_add_test(tc, test_verify_section);
    tcase_add_test(tc, test_no_false_reject);
    tcase_add_test(tc, test_start_box_grid);
    tcase_add_test(tc, test_jump_lost);
    tcase_add_test(tc, test_non_faces_lost);
    tcase_add_test(tc, test_verify_off);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(verify_suite());
    /* one process: the fixture is built once for every test */
    srunner_set_fork_status(sr, CK_NOFORK);
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed == 0 ? EXIT_SUCCESS : EXIT_FAILURE;
}
