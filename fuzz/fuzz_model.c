/*
 * fuzz_model.c - model.bin through fm_model_measure / fm_model_init, then a
 * few tracked frames with the model: the runtime's whole input surface.
 *
 * The harness writes the input's own size into the header (bytes 8..11) and
 * recomputes the CRC-32 into its last 4 bytes, so that mutations reach the
 * section parser instead of stopping at FM_E_MODEL_CHECKSUM (the envelope
 * itself is a few lines, and tests/test_rt_track.c covers its errors).
 *
 * Checked: measure and init agree and give documented statuses only; init
 * into unaligned memory of exactly the measured size works and one byte less
 * is FM_E_SMALL_BUFFER; the info and names are sane; and the SIMD and scalar
 * trackers, fed the same frames, give the same statuses and the same results
 * bit for bit (the runtime's own promise, here on models nobody trained).
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "../tests/fm_result_eq.h"
#include "fm.h"
#include "fuzz.h"
#include "runtime/format/model_format.h"

#define FRAMES 3
#define MAX_W 320
#define MAX_H 240

static uint8_t g_frame[FRAMES][MAX_H * MAX_W];

static int is_model_error(fm_status st)
{
    return st >= FM_E_MODEL_MAGIC && st <= FM_E_MODEL_LIMIT;
}

/* A textured frame (a bright oval on a ramp, shifted by k), so that the
 * samples differ and the contrast test may pass. */
static void make_frames(int w, int h)
{
    for (int k = 0; k < FRAMES; k++)
        for (int y = 0; y < h; y++)
            for (int x = 0; x < w; x++) {
                int dx = 2 * (x - w / 2 - k) * 100 / w, dy = 2 * (y - h / 2) * 100 / h;
                int v = (x * 3 + y * 5 + k * 7) & 63;
                if (dx * dx + dy * dy < 40 * 40)
                    v += 150 + ((x * y) & 31);
                g_frame[k][y * w + x] = (uint8_t)v;
            }
}

static void check_motion(const fm_motion *m, int n_expr, const char *what)
{
    if (m->n_expr != n_expr)
        fuzz_fail("%s: n_expr %d, the model has %d", what, m->n_expr, n_expr);
    for (int i = 0; i < n_expr; i++)
        if (!(m->expr[i] >= 0.0f && m->expr[i] <= 1.0f))
            fuzz_fail("%s: coefficient %d is %g, outside [0, 1]", what, i, m->expr[i]);
    for (int i = 0; i < 4; i++)
        if (!isfinite(m->rot[i]))
            fuzz_fail("%s: rotation not finite", what);
    for (int i = 0; i < 3; i++)
        if (!isfinite(m->trans[i]))
            fuzz_fail("%s: translation not finite", what);
}

static void track(const fm_model *m, const fm_model_info *info)
{
    int w = info->image_width, h = info->image_height;
    if (w > MAX_W || h > MAX_H) {
        w = MAX_W;
        h = MAX_H;
    }
    make_frames(w, h);
    fm_tracker *t[2];
    void *mem[2];
    for (int k = 0; k < 2; k++) {
        fm_tracker_config cfg;
        fm_tracker_config_default(&cfg);
        cfg.force_scalar = k;
        cfg.start_hypotheses = 3; /* the verifier's start search, kept short */
        size_t need;
        fm_status st = fm_tracker_size(m, &cfg, &need);
        if (st != FM_OK)
            fuzz_fail("fm_tracker_size: %s on a model init accepted", fm_status_name(st));
        mem[k] = malloc(need + 1);
        if (!mem[k])
            fuzz_fail("out of memory for a %zu-byte tracker", need);
        st = fm_tracker_init((uint8_t *)mem[k] + 1, need, m, &cfg, FM_VERSION_NUMBER, &t[k]);
        if (st != FM_OK)
            fuzz_fail("fm_tracker_init: %s on a model init accepted", fm_status_name(st));
    }
    for (int f = 0; f < FRAMES; f++) {
        fm_image im = {g_frame[f], w, h, w, 1};
        fm_result r[2];
        fm_status st[2];
        memset(r, 0, sizeof r);
        for (int k = 0; k < 2; k++) {
            if (f == 0) {
                st[k] = fm_tracker_start_box(t[k], &im, (float)w / 4, (float)h / 4, (float)w / 2,
                                             (float)h / 2);
                if (st[k] != FM_OK && st[k] != FM_E_NUMERIC && st[k] != FM_E_LOST)
                    fuzz_fail("fm_tracker_start_box: %s", fm_status_name(st[k]));
            } else {
                st[k] = fm_track(t[k], &im, &r[k]);
                if (st[k] != FM_OK && st[k] != FM_E_LOST && st[k] != FM_E_NOT_STARTED)
                    fuzz_fail("fm_track: %s", fm_status_name(st[k]));
                if (st[k] == FM_OK) {
                    check_motion(&r[k].motion, info->n_expr, "fm_track motion");
                    check_motion(&r[k].raw_motion, info->n_expr, "fm_track raw_motion");
                    if (r[k].n_landmarks != info->n_landmarks)
                        fuzz_fail("fm_track: %d landmarks, the model has %d", r[k].n_landmarks,
                                  info->n_landmarks);
                }
            }
        }
        if (st[0] != st[1])
            fuzz_fail("frame %d: SIMD %s, scalar %s", f, fm_status_name(st[0]), fm_status_name(st[1]));
        fuzz_note("frame %d: %s (confidence %.3f)", f, fm_status_name(st[0]), (double)r[0].confidence);
        if (f > 0 && !fm_test_result_eq(&r[0], &r[1]))
            fuzz_fail("frame %d: the SIMD and scalar results differ (kernels %s)", f,
                      fm_tracker_kernels(t[0]));
    }
    free(mem[0]);
    free(mem[1]);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    uint8_t *b = fuzz_fixed_copy(data, size, 8, 4, FM_MODEL_HEADER_BYTES + FM_MODEL_CRC_BYTES);
    size_t need = 0;
    fm_status st = fm_model_measure(b, size, &need);
    if (st != FM_OK && !is_model_error(st))
        fuzz_fail("fm_model_measure: %s", fm_status_name(st));
    fm_model *m = (fm_model *)b; /* must become NULL on error */
    fuzz_note("fm_model_measure: %s", fm_status_name(st));
    if (st != FM_OK) {
        uint8_t small[64];
        fm_status st2 = fm_model_init(small, sizeof small, b, size, &m);
        if (st2 != st || m != NULL)
            fuzz_fail("fm_model_init: %s (model %p), fm_model_measure: %s", fm_status_name(st2),
                      (void *)m, fm_status_name(st));
        free(b);
        return 0;
    }
    uint8_t *mem = malloc(need + 3);
    if (!mem)
        fuzz_fail("out of memory for a %zu-byte model", need);
    if (fm_model_init(mem + 3, need - 1, b, size, &m) != FM_E_SMALL_BUFFER || m != NULL)
        fuzz_fail("fm_model_init: one byte short of the measured size is not FM_E_SMALL_BUFFER");
    st = fm_model_init(mem + 3, need, b, size, &m); /* any alignment */
    free(b);                                        /* the model must not need the file */
    if (st != FM_OK || !m)
        fuzz_fail("fm_model_init: %s after fm_model_measure accepted", fm_status_name(st));
    fm_model_info info;
    if (fm_model_info_get(m, &info) != FM_OK)
        fuzz_fail("fm_model_info_get failed");
    if (info.n_expr < 0 || info.n_expr > FM_MAX_EXPR || info.n_landmarks < 1 ||
        info.n_landmarks > FM_MAX_LANDMARKS || info.image_width < 1 || info.image_height < 1 ||
        !(info.focal > 0) || info.memory_bytes != need || info.file_bytes != size)
        fuzz_fail("implausible model info (n_expr %d, %d landmarks, %dx%d, focal %g)", info.n_expr,
                  info.n_landmarks, info.image_width, info.image_height, info.focal);
    for (int i = 0; i < info.n_expr; i++) {
        const char *name = fm_model_expr_name(m, i);
        if (!name || memchr(name, 0, FM_MODEL_NAME_BYTES + 1) == NULL)
            fuzz_fail("expression %d has no NUL-terminated name", i);
    }
    if (fm_model_expr_name(m, info.n_expr) != NULL || fm_model_expr_name(m, -1) != NULL)
        fuzz_fail("fm_model_expr_name out of range is not NULL");
    fm_motion mo;
    memset(&mo, 0, sizeof mo);
    mo.n_expr = info.n_expr;
    mo.rot[0] = 1;
    mo.trans[2] = -60;
    float xy[2 * FM_MAX_LANDMARKS];
    if (fm_model_project(m, &mo, 320, 240, xy, 2 * FM_MAX_LANDMARKS) != FM_OK ||
        fm_model_project_fixed(m, &mo, 320, 240, xy, 2 * FM_MAX_LANDMARKS) != FM_OK)
        fuzz_fail("fm_model_project failed on a valid model");
    if (fm_model_project(m, &mo, 320, 240, xy, 2 * info.n_landmarks - 1) != FM_E_SMALL_BUFFER)
        fuzz_fail("fm_model_project into a short buffer is not FM_E_SMALL_BUFFER");
    track(m, &info);
    free(mem);
    return 0;
}
