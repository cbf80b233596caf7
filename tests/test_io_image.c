/* Check suite: libfmio images - PNG, PGM/PPM and JPEG round trips, magic
 * detection, conversions, and malformed files (truncated PNG and JPEG, bad
 * PNM headers) with their status and a message naming the file. */
#include <check.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "test_io_util.h"
#include <png.h>

#include "io/image.h"

static const char *tmp_path(const char *name)
{
    return io_tmp_path("io_image_", name);
}

/* A smooth gradient with a bright square: compresses well, and JPEG keeps it
 * within a few levels. */
static void make_image(fmio_image *im, int w, int h, int ch)
{
    ck_assert_int_eq(fmio_image_alloc(im, w, h, ch, NULL, 0), FM_OK);
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++)
            for (int c = 0; c < ch; c++) {
                int v = 40 + 3 * x + 2 * y + 30 * c;
                if (x >= w / 4 && x < w / 2 && y >= h / 4 && y < h / 2)
                    v = 220 - 20 * c;
                im->data[((size_t)y * w + x) * ch + c] = (uint8_t)(v > 255 ? 255 : v);
            }
}

static int max_abs_diff(const fmio_image *a, const fmio_image *b)
{
    ck_assert_int_eq(a->width, b->width);
    ck_assert_int_eq(a->height, b->height);
    ck_assert_int_eq(a->channels, b->channels);
    int m = 0;
    size_t n = (size_t)a->width * a->height * a->channels;
    for (size_t i = 0; i < n; i++) {
        int d = abs((int)a->data[i] - (int)b->data[i]);
        if (d > m)
            m = d;
    }
    return m;
}

static double mean_abs_diff(const fmio_image *a, const fmio_image *b)
{
    size_t n = (size_t)a->width * a->height * a->channels;
    double s = 0;
    for (size_t i = 0; i < n; i++)
        s += abs((int)a->data[i] - (int)b->data[i]);
    return s / (double)n;
}

static uint8_t *read_bytes(const char *path, size_t *n)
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

START_TEST(test_png_round_trip)
{
    char err[512];
    for (int ch = 1; ch <= 3; ch += 2) {
        fmio_image a, b;
        make_image(&a, 13, 7, ch);
        const char *p = tmp_path(ch == 1 ? "g.png" : "c.png");
        ck_assert_int_eq(fmio_image_save_png(p, &a, err, sizeof err), FM_OK);
        ck_assert_int_eq(fmio_image_load(p, FMIO_NATIVE, &b, err, sizeof err), FM_OK);
        ck_assert_int_eq(max_abs_diff(&a, &b), 0);
        fmio_image_free(&b);
        /* Conversions on load: gray <-> RGB. */
        int other = ch == 1 ? 3 : 1;
        ck_assert_int_eq(fmio_image_load(p, other, &b, err, sizeof err), FM_OK);
        ck_assert_int_eq(b.channels, other);
        fmio_image conv = {0, 0, 0, NULL};
        ck_assert_int_eq(fmio_image_convert(&a, other, &conv, err, sizeof err), FM_OK);
        /* libpng's rgb->gray weights differ slightly from ours. */
        ck_assert_int_le(max_abs_diff(&conv, &b), 2);
        fmio_image_free(&conv);
        fmio_image_free(&b);
        fmio_image_free(&a);
    }
}
END_TEST

/* Write a PNG of any layout with libpng directly: rows of raw bytes. */
static void write_png_raw(const char *path, int w, int h, int depth, int type, int interlace,
                          const uint8_t *rows, size_t stride, const png_color *pal, int n_pal)
{
    FILE *f = fopen(path, "wb");
    ck_assert_ptr_nonnull(f);
    png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, NULL, NULL, NULL);
    png_infop info = png_create_info_struct(png);
    ck_assert(png && info);
    png_init_io(png, f);
    png_set_IHDR(png, info, (png_uint_32)w, (png_uint_32)h, depth, type, interlace,
                 PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
    if (pal)
        png_set_PLTE(png, info, pal, n_pal);
    png_write_info(png, info);
    int passes = png_set_interlace_handling(png);
    for (int p = 0; p < passes; p++)
        for (int y = 0; y < h; y++)
            png_write_row(png, rows + (size_t)y * stride);
    png_write_end(png, NULL);
    png_destroy_write_struct(&png, &info);
    fclose(f);
}

START_TEST(test_png_variants)
{
    char err[512];
    fmio_image b;
    /* RGBA 8-bit: alpha dropped */
    uint8_t rgba[2 * 4] = {10, 20, 30, 255, 200, 100, 50, 0};
    const char *p = tmp_path("rgba.png");
    write_png_raw(p, 2, 1, 8, PNG_COLOR_TYPE_RGB_ALPHA, PNG_INTERLACE_NONE, rgba, 8, NULL, 0);
    ck_assert_int_eq(fmio_image_load(p, FMIO_NATIVE, &b, err, sizeof err), FM_OK);
    ck_assert_int_eq(b.channels, 3);
    ck_assert_int_eq(b.data[3], 200);
    ck_assert_int_eq(b.data[5], 50);
    fmio_image_free(&b);
    /* palette, 2 bits per pixel */
    png_color pal[4] = {{0, 0, 0}, {255, 0, 0}, {0, 255, 0}, {255, 255, 255}};
    uint8_t idx[1] = {0x1B}; /* 00 01 10 11 */
    p = tmp_path("pal.png");
    write_png_raw(p, 4, 1, 2, PNG_COLOR_TYPE_PALETTE, PNG_INTERLACE_NONE, idx, 1, pal, 4);
    ck_assert_int_eq(fmio_image_load(p, FMIO_NATIVE, &b, err, sizeof err), FM_OK);
    ck_assert_int_eq(b.channels, 3);
    ck_assert_int_eq(b.data[3], 255); /* pixel 1 red */
    ck_assert_int_eq(b.data[7], 255); /* pixel 2 green */
    ck_assert_int_eq(b.data[9] + b.data[10] + b.data[11], 765);
    fmio_image_free(&b);
    ck_assert_int_eq(fmio_image_load(p, FMIO_GRAY, &b, err, sizeof err), FM_OK);
    ck_assert_int_eq(b.channels, 1);
    ck_assert_int_eq(b.data[0], 0);
    ck_assert_int_eq(b.data[3], 255);
    ck_assert(b.data[2] > b.data[1]); /* green is brighter than red */
    fmio_image_free(&b);
    /* 16-bit gray, big-endian samples: the high byte is kept */
    uint8_t g16[2 * 2] = {0x12, 0x34, 0xAB, 0xCD};
    p = tmp_path("g16.png");
    write_png_raw(p, 2, 1, 16, PNG_COLOR_TYPE_GRAY, PNG_INTERLACE_NONE, g16, 4, NULL, 0);
    ck_assert_int_eq(fmio_image_load(p, FMIO_NATIVE, &b, err, sizeof err), FM_OK);
    ck_assert_int_eq(b.channels, 1);
    ck_assert_int_eq(b.data[0], 0x12);
    ck_assert_int_eq(b.data[1], 0xAB);
    fmio_image_free(&b);
    /* 1-bit gray, expanded to 0 / 255 */
    uint8_t bits[1] = {0xA0}; /* 1 0 1 0 */
    p = tmp_path("g1.png");
    write_png_raw(p, 4, 1, 1, PNG_COLOR_TYPE_GRAY, PNG_INTERLACE_NONE, bits, 1, NULL, 0);
    ck_assert_int_eq(fmio_image_load(p, FMIO_NATIVE, &b, err, sizeof err), FM_OK);
    ck_assert_int_eq(b.data[0], 255);
    ck_assert_int_eq(b.data[1], 0);
    ck_assert_int_eq(b.data[2], 255);
    fmio_image_free(&b);
    /* gray + alpha, interlaced (Adam7) */
    uint8_t ga[9 * 9 * 2];
    for (int i = 0; i < 81; i++) {
        ga[2 * i] = (uint8_t)(i * 3);
        ga[2 * i + 1] = 7;
    }
    p = tmp_path("ga.png");
    write_png_raw(p, 9, 9, 8, PNG_COLOR_TYPE_GRAY_ALPHA, PNG_INTERLACE_ADAM7, ga, 18, NULL, 0);
    ck_assert_int_eq(fmio_image_load(p, FMIO_NATIVE, &b, err, sizeof err), FM_OK);
    ck_assert_int_eq(b.channels, 1);
    for (int i = 0; i < 81; i++)
        ck_assert_int_eq(b.data[i], i * 3);
    fmio_image_free(&b);
}
END_TEST

START_TEST(test_pnm_round_trip)
{
    char err[512];
    fmio_image a, b;
    make_image(&a, 9, 5, 1);
    const char *p = tmp_path("g.pgm");
    ck_assert_int_eq(fmio_image_save(p, &a, err, sizeof err), FM_OK);
    ck_assert_int_eq(fmio_image_load(p, FMIO_NATIVE, &b, err, sizeof err), FM_OK);
    ck_assert_int_eq(max_abs_diff(&a, &b), 0);
    fmio_image_free(&b);
    fmio_image_free(&a);
    make_image(&a, 6, 4, 3);
    p = tmp_path("c.ppm");
    ck_assert_int_eq(fmio_image_save(p, &a, err, sizeof err), FM_OK);
    ck_assert_int_eq(fmio_image_load(p, FMIO_RGB, &b, err, sizeof err), FM_OK);
    ck_assert_int_eq(max_abs_diff(&a, &b), 0);
    fmio_image_free(&b);
    ck_assert_int_eq(fmio_image_load(p, FMIO_GRAY, &b, err, sizeof err), FM_OK);
    ck_assert_int_eq(b.channels, 1);
    /* (77 R + 150 G + 29 B + 128) >> 8 of pixel 0 */
    int want = (77 * a.data[0] + 150 * a.data[1] + 29 * a.data[2] + 128) >> 8;
    ck_assert_int_eq(b.data[0], want);
    fmio_image_free(&b);
    fmio_image_free(&a);
    /* A header with a comment and odd whitespace. */
    static const char hand[] = "P5\n# made by hand\n3  2\n255\n\x01\x02\x03\x04\x05\x06";
    ck_assert_int_eq(fmio_image_decode((const uint8_t *)hand, sizeof hand - 1, 0, "hand", &b, err,
                                       sizeof err),
                     FM_OK);
    ck_assert_int_eq(b.width, 3);
    ck_assert_int_eq(b.height, 2);
    ck_assert_int_eq(b.data[5], 6);
    fmio_image_free(&b);
}
END_TEST

START_TEST(test_jpeg_round_trip)
{
    char err[512];
    fmio_image a, b;
    make_image(&a, 32, 24, 1);
    const char *p = tmp_path("g.jpg");
    ck_assert_int_eq(fmio_image_save_jpeg(p, &a, 95, err, sizeof err), FM_OK);
    ck_assert_int_eq(fmio_image_load(p, FMIO_NATIVE, &b, err, sizeof err), FM_OK);
    ck_assert_int_eq(b.channels, 1);
    ck_assert_msg(mean_abs_diff(&a, &b) < 2.0, "gray JPEG error %g", mean_abs_diff(&a, &b));
    fmio_image_free(&b);
    fmio_image_free(&a);

    make_image(&a, 32, 24, 3);
    p = tmp_path("c.jpeg.bin"); /* the extension does not matter when loading */
    uint8_t *buf;
    size_t len;
    ck_assert_int_eq(fmio_jpeg_encode(&a, 95, &buf, &len, err, sizeof err), FM_OK);
    io_write_bytes(p, buf, len);
    free(buf);
    ck_assert_int_eq(fmio_image_load(p, FMIO_NATIVE, &b, err, sizeof err), FM_OK);
    ck_assert_int_eq(b.channels, 3);
    ck_assert_msg(mean_abs_diff(&a, &b) < 4.0, "colour JPEG error %g", mean_abs_diff(&a, &b));
    fmio_image_free(&b);
    /* Decoding a colour JPEG straight to gray matches our luma closely. */
    ck_assert_int_eq(fmio_image_load(p, FMIO_GRAY, &b, err, sizeof err), FM_OK);
    ck_assert_int_eq(b.channels, 1);
    fmio_image g = {0, 0, 0, NULL};
    ck_assert_int_eq(fmio_image_convert(&a, 1, &g, err, sizeof err), FM_OK);
    ck_assert_msg(mean_abs_diff(&g, &b) < 3.0, "JPEG gray error %g", mean_abs_diff(&g, &b));
    fmio_image_free(&g);
    fmio_image_free(&b);
    fmio_image_free(&a);
}
END_TEST

START_TEST(test_jpeg_decode_reuses_buffer)
{
    char err[256];
    fmio_image a, b = {0, 0, 0, NULL};
    make_image(&a, 16, 16, 1);
    uint8_t *buf;
    size_t len;
    ck_assert_int_eq(fmio_jpeg_encode(&a, 90, &buf, &len, err, sizeof err), FM_OK);
    ck_assert_int_eq(fmio_jpeg_decode(buf, len, FMIO_GRAY, "f", &b, err, sizeof err), FM_OK);
    uint8_t *first = b.data;
    ck_assert_int_eq(fmio_jpeg_decode(buf, len, FMIO_GRAY, "f", &b, err, sizeof err), FM_OK);
    ck_assert_ptr_eq(b.data, first);
    free(buf);
    fmio_image_free(&b);
    fmio_image_free(&a);
}
END_TEST

START_TEST(test_as_fm_image)
{
    fmio_image a;
    fm_image v;
    make_image(&a, 5, 3, 1);
    ck_assert_int_eq(fmio_image_as_fm(&a, &v), FM_OK);
    ck_assert_int_eq(fm_image_check(&v), FM_OK);
    ck_assert_ptr_eq(v.data, a.data);
    ck_assert_int_eq((int)v.stride, 5);
    ck_assert_int_eq(v.pixel_step, 1);
    fmio_image_free(&a);
    make_image(&a, 5, 3, 3);
    ck_assert_int_eq(fmio_image_as_fm(&a, &v), FM_E_IMAGE);
    fmio_image_free(&a);
    ck_assert_int_eq(fmio_image_as_fm(&a, &v), FM_E_IMAGE);
}
END_TEST

/* Truncated files must fail with FM_E_PARSE and a message naming the file. */
static void expect_bad(const char *path, fm_status want)
{
    char err[512] = "";
    fmio_image b = {0, 0, 0, NULL};
    fm_status st = fmio_image_load(path, FMIO_NATIVE, &b, err, sizeof err);
    ck_assert_msg(st == want, "%s: got %d (%s), want %d", path, st, err, want);
    ck_assert_msg(strstr(err, path) != NULL, "message '%s' does not name %s", err, path);
    ck_assert_ptr_null(b.data);
}

START_TEST(test_truncated_files)
{
    char err[256];
    fmio_image a;
    make_image(&a, 32, 32, 3);
    const char *names[3] = {"t.png", "t.jpg", "t.ppm"};
    for (int k = 0; k < 3; k++) {
        char full[512];
        snprintf(full, sizeof full, "%s", tmp_path(names[k]));
        ck_assert_int_eq(fmio_image_save(full, &a, err, sizeof err), FM_OK);
        size_t n;
        uint8_t *bytes = read_bytes(full, &n);
        /* cut at half, and at a quarter */
        char cut[600];
        snprintf(cut, sizeof cut, "%s.half", full);
        io_write_bytes(cut, bytes, n / 2);
        expect_bad(cut, FM_E_PARSE);
        snprintf(cut, sizeof cut, "%s.quarter", full);
        io_write_bytes(cut, bytes, n / 4);
        expect_bad(cut, FM_E_PARSE);
        free(bytes);
    }
    fmio_image_free(&a);
}
END_TEST

START_TEST(test_bad_files)
{
    char err[256];
    const char *p = tmp_path("missing.png");
    remove(p);
    fmio_image b;
    ck_assert_int_eq(fmio_image_load(p, 0, &b, err, sizeof err), FM_E_IO);
    ck_assert_ptr_nonnull(strstr(err, p));
    /* Unknown magic, whatever the extension says. */
    p = tmp_path("text.png");
    io_write_bytes(p, "hello world", 11);
    expect_bad(p, FM_E_UNSUPPORTED);
    /* PGM with maxval 65535 and one with an absurd size. */
    p = tmp_path("deep.pgm");
    io_write_bytes(p, "P5 2 2 65535\n12345678", 21);
    expect_bad(p, FM_E_UNSUPPORTED);
    p = tmp_path("huge.pgm");
    io_write_bytes(p, "P5 100000 100000 255\n\0", 22);
    expect_bad(p, FM_E_PARSE);
    p = tmp_path("empty.jpg");
    io_write_bytes(p, "", 0);
    expect_bad(p, FM_E_PARSE);
    /* Committed fixtures. */
    expect_bad("fixtures/io/bad/truncated.png", FM_E_PARSE);
    expect_bad("fixtures/io/bad/truncated.jpg", FM_E_PARSE);
    /* Saving to an unknown extension or a missing folder. */
    fmio_image a;
    make_image(&a, 4, 4, 1);
    ck_assert_int_eq(fmio_image_save(tmp_path("x.bmp"), &a, err, sizeof err), FM_E_ARG);
    ck_assert_int_eq(fmio_image_save("/nonexistent-dir/x.png", &a, err, sizeof err), FM_E_IO);
    ck_assert_ptr_nonnull(strstr(err, "/nonexistent-dir/x.png"));
    fmio_image_free(&a);
}
END_TEST

static Suite *image_suite(void)
{
    Suite *s = suite_create("io_image");
    TCase *tc = tcase_create("image");
    tcase_add_test(tc, test_png_round_trip);
    tcase_add_test(tc, test_png_variants);
    tcase_add_test(tc, test_pnm_round_trip);
    tcase_add_test(tc, test_jpeg_round_trip);
    tcase_add_test(tc, test_jpeg_decode_reuses_buffer);
    tcase_add_test(tc, test_as_fm_image);
    tcase_add_test(tc, test_truncated_files);
    tcase_add_test(tc, test_bad_files);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(image_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed == 0 ? EXIT_SUCCESS : EXIT_FAILURE;
}
