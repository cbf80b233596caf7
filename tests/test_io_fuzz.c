/* Check suite: libfmio on randomly damaged inputs (a deterministic mutation
 * fuzzer). Every decoder and parser must return one of its documented
 * statuses, hand out only valid images, and every frame source must reach
 * its end in a bounded number of calls. Under `make check SANITIZE=1` this
 * also proves the readers stay inside their buffers. The coverage-guided
 * counterparts of these checks (libFuzzer, and their replays over
 * fixtures/fuzz/) are fuzz/fuzz_image.c, fuzz_source.c and fuzz_pts.c. */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "io/image.h"
#include "io/motion_csv.h"
#include "io/pts.h"
#include "io/video.h"
#include "test_io_util.h"

#define ROUNDS 150

static uint32_t g_rng = 12345;

static uint32_t rnd(void)
{
    g_rng = g_rng * 1664525u + 1013904223u;
    return g_rng >> 8;
}

/* A damaged copy of src: a few byte flips, maybe a cut, maybe a marker
 * byte pair planted. *n is the new length. */
static uint8_t *mutate(const uint8_t *src, size_t len, size_t *n)
{
    uint8_t *d = malloc(len + 8);
    memcpy(d, src, len);
    size_t m = len;
    int k = 1 + (int)(rnd() % 6);
    for (int i = 0; i < k && m > 0; i++) {
        size_t at = rnd() % m;
        switch (rnd() % 4) {
        case 0:
            d[at] = (uint8_t)rnd();
            break;
        case 1:
            d[at] ^= (uint8_t)(1u << (rnd() % 8));
            break;
        case 2:
            d[at] = 0xFF;
            if (at + 1 < m)
                d[at + 1] = (uint8_t)(0xC0 + rnd() % 0x40);
            break;
        default:
            m = at + 1; /* cut */
            break;
        }
    }
    *n = m;
    /* an exact-size buffer, so ASan sees any overread */
    uint8_t *e = malloc(m ? m : 1);
    memcpy(e, d, m);
    free(d);
    return e;
}

static uint8_t *file_bytes(const char *path, size_t *n)
{
    FILE *f = fopen(path, "rb");
    ck_assert_ptr_nonnull(f);
    fseek(f, 0, SEEK_END);
    long sz = ftell(f);
    fseek(f, 0, SEEK_SET);
    uint8_t *b = malloc((size_t)sz + 1);
    ck_assert_uint_eq(fread(b, 1, (size_t)sz, f), (size_t)sz);
    fclose(f);
    *n = (size_t)sz;
    return b;
}

static void sample_image(fmio_image *im, int ch)
{
    ck_assert_int_eq(fmio_image_alloc(im, 19, 13, ch, NULL, 0), FM_OK);
    for (size_t i = 0; i < (size_t)19 * 13 * ch; i++)
        im->data[i] = (uint8_t)(i * 37 + (i >> 3));
}

static void check_image_ok(const fmio_image *im)
{
    ck_assert_ptr_nonnull(im->data);
    ck_assert(im->width >= 1 && im->width <= FMIO_MAX_DIM);
    ck_assert(im->height >= 1 && im->height <= FMIO_MAX_DIM);
    ck_assert(im->channels == 1 || im->channels == 3);
}

START_TEST(test_fuzz_images)
{
    char err[512];
    const char *ext[3] = {"f.png", "f.jpg", "f.pgm"};
    for (int e = 0; e < 3; e++) {
        fmio_image im;
        sample_image(&im, e == 2 ? 1 : 3);
        char path[512];
        snprintf(path, sizeof path, "%s", io_tmp_path("io_fuzz_", ext[e]));
        ck_assert_int_eq(fmio_image_save(path, &im, err, sizeof err), FM_OK);
        fmio_image_free(&im);
        size_t len;
        uint8_t *good = file_bytes(path, &len);
        for (int r = 0; r < ROUNDS; r++) {
            size_t n;
            uint8_t *bad = mutate(good, len, &n);
            for (int want = 0; want <= 3; want += (want == 0 ? 1 : 2)) {
                fmio_image out;
                fm_status st = fmio_image_decode(bad, n, want, "fuzz", &out, err, sizeof err);
                ck_assert_msg(st == FM_OK || st == FM_E_PARSE || st == FM_E_UNSUPPORTED,
                              "%s round %d: status %d (%s)", ext[e], r, st, err);
                if (st == FM_OK) {
                    check_image_ok(&out);
                    if (want)
                        ck_assert_int_eq(out.channels, want);
                } else {
                    ck_assert_ptr_null(out.data);
                    ck_assert_ptr_nonnull(strstr(err, "fuzz"));
                }
                fmio_image_free(&out);
            }
            free(bad);
        }
        free(good);
    }
}
END_TEST

/* Drain a source; it must end within max_calls and use only the
 * documented statuses. */
static void drain(const char *path, int max_calls)
{
    char err[512];
    fmio_source *s;
    fm_status st = fmio_source_open(path, NULL, &s, err, sizeof err);
    ck_assert_msg(st == FM_OK || st == FM_E_PARSE || st == FM_E_UNSUPPORTED, "open: %d (%s)", st,
                  err);
    if (st)
        return;
    int calls = 0;
    long last = -1;
    for (;; calls++) {
        ck_assert_msg(calls < max_calls, "%s: no end after %d calls", path, calls);
        fmio_frame f;
        st = fmio_source_next(s, &f, err, sizeof err);
        ck_assert_msg(st == FM_OK || st == FM_E_PARSE || st == FM_E_IO, "next: %d (%s)", st, err);
        if (st == FM_E_IO)
            break;
        if (st == FM_OK && f.eof)
            break;
        ck_assert_int_gt(f.index, last);
        last = f.index;
        if (st == FM_OK)
            check_image_ok(&f.image);
    }
    fmio_source_close(s);
}

START_TEST(test_fuzz_streams)
{
    char err[512];
    char y4m[512], mjpeg[512], bad[512];
    snprintf(y4m, sizeof y4m, "%s", io_tmp_path("io_fuzz_", "v.y4m"));
    snprintf(mjpeg, sizeof mjpeg, "%s", io_tmp_path("io_fuzz_", "v.mjpeg"));
    snprintf(bad, sizeof bad, "%s", io_tmp_path("io_fuzz_", "bad.bin"));
    fmio_image im;
    sample_image(&im, 3);
    fmio_y4m_writer *yw;
    ck_assert_int_eq(fmio_y4m_writer_open(y4m, 19, 13, 25, 1, 1, &yw, err, sizeof err), FM_OK);
    fmio_mjpeg_writer *mw;
    ck_assert_int_eq(fmio_mjpeg_writer_open(mjpeg, 80, &mw, err, sizeof err), FM_OK);
    for (int k = 0; k < 4; k++) {
        ck_assert_int_eq(fmio_y4m_writer_frame(yw, &im, err, sizeof err), FM_OK);
        ck_assert_int_eq(fmio_mjpeg_writer_frame(mw, &im, err, sizeof err), FM_OK);
    }
    ck_assert_int_eq(fmio_y4m_writer_close(yw, err, sizeof err), FM_OK);
    ck_assert_int_eq(fmio_mjpeg_writer_close(mw, err, sizeof err), FM_OK);
    fmio_image_free(&im);
    const char *src[2] = {y4m, mjpeg};
    for (int k = 0; k < 2; k++) {
        size_t len;
        uint8_t *good = file_bytes(src[k], &len);
        for (int r = 0; r < ROUNDS; r++) {
            size_t n;
            uint8_t *b = mutate(good, len, &n);
            io_write_bytes(bad, b, n);
            /* at most one frame per SOI-sized step, plus the end */
            drain(bad, (int)n + 4);
            /* the splitter itself, on the exact-size buffer */
            size_t pos = 0;
            while (pos < n) {
                size_t start = 0, end = 0;
                int fr = fmio_mjpeg_find_frame(b + pos, n - pos, &start, &end);
                if (fr == 0)
                    break;
                ck_assert(end > start || fr < 0);
                ck_assert(end <= n - pos && end > 0);
                pos += end;
            }
            free(b);
        }
        free(good);
    }
}
END_TEST

START_TEST(test_fuzz_text)
{
    char err[512];
    char pts[512], csv[512];
    snprintf(pts, sizeof pts, "%s", io_tmp_path("io_fuzz_", "p.pts"));
    snprintf(csv, sizeof csv, "%s", io_tmp_path("io_fuzz_", "m.csv"));
    float xy[8] = {1, 2, 3, 4, 5.5f, 6.5f, 7, 8};
    ck_assert_int_eq(fmio_pts_write(pts, xy, 4, err, sizeof err), FM_OK);
    const char *names[2] = {"jawOpen", "smile"};
    fmio_csv_writer *w;
    ck_assert_int_eq(
        fmio_csv_writer_open(csv, FMIO_CSV_TRACK, 2, names, 2, &w, err, sizeof err), FM_OK);
    fm_motion m;
    memset(&m, 0, sizeof m);
    m.n_expr = 2;
    m.rot[0] = 1;
    for (int k = 0; k < 3; k++)
        ck_assert_int_eq(fmio_csv_writer_row(w, k, k / 30.0, 1, 0.5f, &m, xy, err, sizeof err),
                         FM_OK);
    ck_assert_int_eq(fmio_csv_writer_close(w, err, sizeof err), FM_OK);
    const char *src[2] = {pts, csv};
    char bad[512];
    snprintf(bad, sizeof bad, "%s", io_tmp_path("io_fuzz_", "bad.txt"));
    for (int k = 0; k < 2; k++) {
        size_t len;
        uint8_t *good = file_bytes(src[k], &len);
        for (int r = 0; r < ROUNDS * 2; r++) {
            size_t n;
            uint8_t *b = mutate(good, len, &n);
            io_write_bytes(bad, b, n);
            free(b);
            fm_status st;
            if (k == 0) {
                float *p;
                int np;
                st = fmio_pts_read(bad, 0, &p, &np, err, sizeof err);
                if (st == FM_OK) {
                    ck_assert(np >= 1 && np <= FMIO_PTS_MAX);
                    for (int i = 0; i < 2 * np; i++)
                        ck_assert(isfinite(p[i]));
                }
                free(p);
            } else {
                fmio_csv_table t;
                st = fmio_csv_read(bad, &t, err, sizeof err);
                if (st == FM_OK)
                    ck_assert(t.n_cols >= 1 && t.n_rows >= 0);
                fmio_csv_table_free(&t);
            }
            ck_assert_msg(st == FM_OK || st == FM_E_PARSE, "round %d: %d (%s)", r, st, err);
            if (st)
                ck_assert_ptr_nonnull(strstr(err, bad));
        }
        free(good);
    }
}
END_TEST

static Suite *fuzz_suite(void)
{
    Suite *s = suite_create("io_fuzz");
    TCase *tc = tcase_create("fuzz");
    tcase_add_test(tc, test_fuzz_images);
    tcase_add_test(tc, test_fuzz_streams);
    tcase_add_test(tc, test_fuzz_text);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(fuzz_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed == 0 ? EXIT_SUCCESS : EXIT_FAILURE;
}
