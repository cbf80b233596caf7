/* Check suite: libfmio frame sources and writers - Y4M mono / 420 / 422 /
 * 444 (written then read, and hand-made), stdin, MJPEG with a corrupted
 * middle frame (skipped with an error while frames 1 and 3 decode), the
 * JPEG frame splitter on stuffed and restart-marked data, image folders
 * (sorted, bad file skipped), malformed Y4M, and V4L2 error paths. */
#include <check.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include "test_io_util.h"
#include <jpeglib.h>

#include <linux/videodev2.h>

#include "io/source_internal.h"
#include "io/video.h"

static const char *tmp_path(const char *name)
{
    return io_tmp_path("io_video_", name);
}

/* Frame k of a test sequence: a pattern that differs per frame. Colour
 * frames are flat over 2x2 blocks so that 4:2:0 keeps them. */
static void make_frame(fmio_image *im, int w, int h, int ch, int k)
{
    ck_assert_int_eq(fmio_image_alloc(im, w, h, ch, NULL, 0), FM_OK);
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++)
            for (int c = 0; c < ch; c++) {
                int bx = ch == 3 ? x / 2 : x, by = ch == 3 ? y / 2 : y;
                im->data[((size_t)y * w + x) * ch + c] =
                    (uint8_t)(30 + 7 * bx + 5 * by + 40 * k + 50 * c);
            }
}

static void assert_same(const fmio_image *a, const fmio_image *b, int tol)
{
    ck_assert_int_eq(a->width, b->width);
    ck_assert_int_eq(a->height, b->height);
    ck_assert_int_eq(a->channels, b->channels);
    size_t n = (size_t)a->width * a->height * a->channels;
    for (size_t i = 0; i < n; i++)
        ck_assert_msg(abs((int)a->data[i] - (int)b->data[i]) <= tol, "byte %zu: %d vs %d", i,
                      a->data[i], b->data[i]);
}

static fmio_source *open_ok(const char *spec, int want)
{
    char err[512];
    fmio_source_opts o = {want, 0, 0, 0, 0, 0};
    fmio_source *s = NULL;
    fm_status st = fmio_source_open(spec, &o, &s, err, sizeof err);
    ck_assert_msg(st == FM_OK, "open %s: %s", spec, err);
    return s;
}

static void expect_eof(fmio_source *s, long index)
{
    char err[256];
    fmio_frame f;
    ck_assert_int_eq(fmio_source_next(s, &f, err, sizeof err), FM_OK);
    ck_assert_int_eq(f.eof, 1);
    ck_assert_int_eq(f.index, index);
    ck_assert_ptr_null(f.image.data);
    /* and again */
    ck_assert_int_eq(fmio_source_next(s, &f, err, sizeof err), FM_OK);
    ck_assert_int_eq(f.eof, 1);
}

START_TEST(test_y4m_mono_round_trip)
{
    char err[512];
    const char *p = tmp_path("mono.y4m");
    fmio_y4m_writer *w;
    ck_assert_int_eq(fmio_y4m_writer_open(p, 17, 9, 25, 1, 0, &w, err, sizeof err), FM_OK);
    fmio_image fr[3];
    for (int k = 0; k < 3; k++) {
        make_frame(&fr[k], 17, 9, 1, k);
        ck_assert_int_eq(fmio_y4m_writer_frame(w, &fr[k], err, sizeof err), FM_OK);
    }
    fmio_image wrong;
    make_frame(&wrong, 16, 9, 1, 0);
    ck_assert_int_eq(fmio_y4m_writer_frame(w, &wrong, err, sizeof err), FM_E_ARG);
    fmio_image_free(&wrong);
    ck_assert_int_eq(fmio_y4m_writer_close(w, err, sizeof err), FM_OK);

    fmio_source *s = open_ok(p, FMIO_GRAY);
    ck_assert_int_eq(fmio_source_get_kind(s), FMIO_SOURCE_Y4M);
    ck_assert(fmio_source_fps(s) == 25.0);
    int sw, sh;
    fmio_source_size(s, &sw, &sh);
    ck_assert_int_eq(sw, 17);
    ck_assert_int_eq(sh, 9);
    for (int k = 0; k < 3; k++) {
        fmio_frame f;
        ck_assert_int_eq(fmio_source_next(s, &f, err, sizeof err), FM_OK);
        ck_assert_int_eq(f.eof, 0);
        ck_assert_int_eq(f.index, k);
        ck_assert_double_eq_tol(f.time_s, k / 25.0, 1e-12);
        assert_same(&f.image, &fr[k], 0);
        fmio_image_free(&fr[k]);
    }
    expect_eof(s, 3);
    fmio_source_close(s);
}
END_TEST

START_TEST(test_y4m_420_round_trip)
{
    char err[512];
    const char *p = tmp_path("c420.y4m");
    fmio_y4m_writer *w;
    ck_assert_int_eq(fmio_y4m_writer_open(p, 12, 8, 30000, 1001, 1, &w, err, sizeof err), FM_OK);
    fmio_image fr[2];
    for (int k = 0; k < 2; k++) {
        make_frame(&fr[k], 12, 8, 3, k);
        ck_assert_int_eq(fmio_y4m_writer_frame(w, &fr[k], err, sizeof err), FM_OK);
    }
    ck_assert_int_eq(fmio_y4m_writer_close(w, err, sizeof err), FM_OK);
    /* gray: exactly the BT.601 luma of the input */
    fmio_source *s = open_ok(p, FMIO_GRAY);
    ck_assert_double_eq_tol(fmio_source_fps(s), 30000.0 / 1001.0, 1e-9);
    fmio_frame f;
    ck_assert_int_eq(fmio_source_next(s, &f, err, sizeof err), FM_OK);
    for (int i = 0; i < 12 * 8; i++) {
        uint8_t y, u, v;
        const uint8_t *px = fr[0].data + 3 * i;
        fmio_rgb_to_ycc(px[0], px[1], px[2], &y, &u, &v);
        ck_assert_int_eq(f.image.data[i], y);
    }
    fmio_source_close(s);
    /* RGB: back within rounding (the pattern is flat over chroma blocks) */
    s = open_ok(p, FMIO_RGB);
    for (int k = 0; k < 2; k++) {
        ck_assert_int_eq(fmio_source_next(s, &f, err, sizeof err), FM_OK);
        ck_assert_int_eq(f.image.channels, 3);
        assert_same(&f.image, &fr[k], 3);
        fmio_image_free(&fr[k]);
    }
    expect_eof(s, 2);
    fmio_source_close(s);
}
END_TEST

/* Hand-made Y4M in other chroma layouts, with frame parameters. */
START_TEST(test_y4m_layouts_and_stdin)
{
    char err[512];
    static const struct {
        const char *cs;
        int extra; /* chroma bytes of a 4x2 frame */
    } lay[] = {{"C420jpeg", 4}, {"C420paldv", 4}, {"C420mpeg2", 4}, {"C420", 4},
               {"C422", 8},     {"C444", 16},     {"Cmono", 0}};
    for (size_t i = 0; i < sizeof lay / sizeof lay[0]; i++) {
        char buf[256];
        int n = snprintf(buf, sizeof buf, "YUV4MPEG2 W4 H2 F10:1 It A1:1 %s XYSCSS=X\n", lay[i].cs);
        for (int k = 0; k < 2; k++) {
            n += snprintf(buf + n, sizeof buf - (size_t)n, k ? "FRAME Ixyz\n" : "FRAME\n");
            for (int j = 0; j < 8; j++)
                buf[n++] = (char)(10 * k + j);
            for (int j = 0; j < lay[i].extra; j++)
                buf[n++] = (char)200;
        }
        const char *p = tmp_path("layout.y4m");
        io_write_bytes(p, buf, (size_t)n);
        fmio_source *s = open_ok(p, FMIO_GRAY);
        for (int k = 0; k < 2; k++) {
            fmio_frame f;
            ck_assert_int_eq(fmio_source_next(s, &f, err, sizeof err), FM_OK);
            ck_assert_int_eq(f.image.width, 4);
            for (int j = 0; j < 8; j++)
                ck_assert_int_eq(f.image.data[j], 10 * k + j);
        }
        expect_eof(s, 2);
        fmio_source_close(s);
    }
    /* "-" reads stdin (Check forks each test, so redirecting is safe). */
    ck_assert_ptr_nonnull(freopen(tmp_path("layout.y4m"), "rb", stdin));
    fmio_source *s = open_ok("-", FMIO_GRAY);
    ck_assert_int_eq(fmio_source_get_kind(s), FMIO_SOURCE_Y4M);
    fmio_frame f;
    ck_assert_int_eq(fmio_source_next(s, &f, err, sizeof err), FM_OK);
    ck_assert_int_eq(f.image.data[7], 7);
    fmio_source_close(s);
}
END_TEST

static void expect_open_error(const char *spec, fm_status want, const char *needle)
{
    char err[512] = "";
    fmio_source *s = (fmio_source *)1;
    fm_status st = fmio_source_open(spec, NULL, &s, err, sizeof err);
    ck_assert_msg(st == want, "%s: got %d (%s), want %d", spec, st, err, want);
    ck_assert_ptr_null(s);
    ck_assert_msg(strstr(err, spec) != NULL, "'%s' does not name %s", err, spec);
    if (needle)
        ck_assert_msg(strstr(err, needle) != NULL, "'%s' lacks '%s'", err, needle);
}

START_TEST(test_y4m_malformed)
{
    char err[512];
    /* truncated frame: an error naming the file, then the end */
    fmio_source *s = open_ok("fixtures/io/bad/truncated.y4m", FMIO_GRAY);
    fmio_frame f;
    ck_assert_int_eq(fmio_source_next(s, &f, err, sizeof err), FM_E_PARSE);
    ck_assert_ptr_nonnull(strstr(err, "fixtures/io/bad/truncated.y4m"));
    ck_assert_ptr_nonnull(strstr(err, "truncated"));
    ck_assert_int_eq(f.index, 0);
    expect_eof(s, 1);
    fmio_source_close(s);
    expect_open_error("fixtures/io/bad/huge.y4m", FM_E_PARSE, "too large");
    const char *p = tmp_path("bad1.y4m");
    io_write_bytes(p, "YUV4MPEG2 H4 F25:1\nFRAME\n", 25);
    expect_open_error(p, FM_E_PARSE, "W or H");
    p = tmp_path("bad2.y4m");
    io_write_bytes(p, "YUV4MPEG2 W4 H4 C420p10\n", 24);
    expect_open_error(p, FM_E_UNSUPPORTED, "C420p10");
    p = tmp_path("bad3.y4m");
    io_write_bytes(p, "YUV4MPEG2 W4 H4 Fx:1\n", 21);
    expect_open_error(p, FM_E_PARSE, "frame rate");
    p = tmp_path("bad4.y4m");
    io_write_bytes(p, "YUV4MPEG2 W4 H4 W-3", 19); /* no newline: truncated header */
    expect_open_error(p, FM_E_PARSE, "header");
    p = tmp_path("bad5.y4m");
    io_write_bytes(p, "YUV4MPEG2 W2 H1 Cmono\nFRAME\nabFRAMX\nab", 38);
    s = open_ok(p, FMIO_GRAY);
    ck_assert_int_eq(fmio_source_next(s, &f, err, sizeof err), FM_OK);
    ck_assert_int_eq(fmio_source_next(s, &f, err, sizeof err), FM_E_PARSE);
    ck_assert_ptr_nonnull(strstr(err, "FRAME"));
    expect_eof(s, 2);
    fmio_source_close(s);
    p = tmp_path("empty.bin");
    io_write_bytes(p, "", 0);
    expect_open_error(p, FM_E_PARSE, "empty");
    p = tmp_path("text.bin");
    io_write_bytes(p, "hello there", 11);
    expect_open_error(p, FM_E_UNSUPPORTED, NULL);
    expect_open_error("/nonexistent/file.y4m", FM_E_IO, NULL);
}
END_TEST

/* Three JPEG frames; returns their concatenation layout in off/len. */
static uint8_t *three_jpegs(size_t off[3], size_t len[3], size_t *total)
{
    char err[256];
    uint8_t *all = NULL;
    *total = 0;
    for (int k = 0; k < 3; k++) {
        fmio_image fr;
        make_frame(&fr, 24, 16, k == 1 ? 3 : 1, k);
        uint8_t *b;
        ck_assert_int_eq(fmio_jpeg_encode(&fr, 90, &b, &len[k], err, sizeof err), FM_OK);
        fmio_image_free(&fr);
        all = realloc(all, *total + len[k]);
        memcpy(all + *total, b, len[k]);
        off[k] = *total;
        *total += len[k];
        free(b);
    }
    return all;
}

/* Read the 3-frame stream; frame `bad` (or none when -1) must fail. */
static void check_mjpeg_skip(const uint8_t *bytes, size_t n, const size_t off[3],
                             const size_t len[3], int bad)
{
    char err[512];
    const char *p = tmp_path("three.mjpeg");
    io_write_bytes(p, bytes, n);
    fmio_source_opts o = {FMIO_GRAY, 0, 0, 10.0, 0, 0};
    fmio_source *s;
    ck_assert_int_eq(fmio_source_open(p, &o, &s, err, sizeof err), FM_OK);
    ck_assert_int_eq(fmio_source_get_kind(s), FMIO_SOURCE_MJPEG);
    for (int k = 0; k < 3; k++) {
        fmio_frame f;
        fm_status st = fmio_source_next(s, &f, err, sizeof err);
        ck_assert_int_eq(f.index, k);
        if (k == bad) {
            ck_assert_int_eq(st, FM_E_PARSE);
            ck_assert_ptr_nonnull(strstr(err, p));
            ck_assert_ptr_nonnull(strstr(err, "frame 1"));
            continue;
        }
        ck_assert_msg(st == FM_OK, "frame %d: %s", k, err);
        ck_assert_double_eq_tol(f.time_s, k / 10.0, 1e-12);
        /* exactly what decoding that frame alone gives */
        fmio_image ref = {0, 0, 0, NULL};
        ck_assert_int_eq(fmio_jpeg_decode(bytes + off[k], len[k], FMIO_GRAY, "ref", &ref, err,
                                          sizeof err),
                         FM_OK);
        assert_same(&f.image, &ref, 0);
        fmio_image_free(&ref);
    }
    expect_eof(s, 3);
    fmio_source_close(s);
}

START_TEST(test_mjpeg_corrupt_middle_frame)
{
    size_t off[3], len[3], n;
    uint8_t *all = three_jpegs(off, len, &n);
    /* intact: all three decode */
    check_mjpeg_skip(all, n, off, len, -1);
    free(all);

    /* (a) the middle frame cut in half: its data runs into frame 3's SOI */
    all = three_jpegs(off, len, &n);
    size_t cut = len[1] / 2;
    memmove(all + off[1] + cut, all + off[2], len[2]);
    size_t n_a = n - (len[1] - cut);
    size_t off_a[3] = {off[0], off[1], off[1] + cut};
    check_mjpeg_skip(all, n_a, off_a, len, 1);
    free(all);
    /* (b) the middle frame's SOF height set to 0 (a decoder error) */
    all = three_jpegs(off, len, &n);
    for (size_t i = off[1]; i + 9 < off[1] + len[1]; i++)
        if (all[i] == 0xFF && all[i + 1] == 0xC0) {
            all[i + 5] = 0;
            all[i + 6] = 0;
            break;
        }
    check_mjpeg_skip(all, n, off, len, 1);
    free(all);
    /* (c) garbage between frames and after the last one */
    all = three_jpegs(off, len, &n);
    uint8_t *g = malloc(n + 40);
    size_t m = 0;
    memcpy(g + m, all + off[0], len[0]);
    m += len[0];
    memcpy(g + m, "\x00\x13\xFF\x00junk", 8);
    m += 8;
    size_t off_c[3];
    off_c[0] = 0;
    off_c[1] = m;
    memcpy(g + m, all + off[1], len[1]);
    g[m + len[1] / 2] ^= 0x5A; /* may or may not break frame 2: not checked */
    m += len[1];
    off_c[2] = m;
    memcpy(g + m, all + off[2], len[2]);
    m += len[2];
    memcpy(g + m, "\xFF\xD8\xFF\xE0", 4); /* a cut frame at the end */
    m += 4;
    const char *p = tmp_path("garbage.mjpeg");
    io_write_bytes(p, g, m);
    fmio_source *s = open_ok(p, FMIO_GRAY);
    char err[512];
    fmio_frame f;
    ck_assert_int_eq(fmio_source_next(s, &f, err, sizeof err), FM_OK);
    fmio_source_next(s, &f, err, sizeof err); /* frame 1: either way */
    ck_assert_int_eq(fmio_source_next(s, &f, err, sizeof err), FM_OK);
    ck_assert_int_eq(f.index, 2);
    ck_assert_int_eq(fmio_source_next(s, &f, err, sizeof err), FM_E_PARSE);
    ck_assert_ptr_nonnull(strstr(err, "truncated"));
    expect_eof(s, 4);
    fmio_source_close(s);
    (void)off_c;
    free(g);
    free(all);
}
END_TEST

/* A JPEG made with libjpeg directly: progressive (several SOS scans) or
 * baseline with a restart marker after every MCU. */
static uint8_t *special_jpeg(const fmio_image *im, int progressive, size_t *len)
{
    struct jpeg_compress_struct c;
    struct jpeg_error_mgr jerr;
    c.err = jpeg_std_error(&jerr);
    jpeg_create_compress(&c);
    unsigned char *mem = NULL;
    unsigned long n = 0;
    jpeg_mem_dest(&c, &mem, &n);
    c.image_width = (JDIMENSION)im->width;
    c.image_height = (JDIMENSION)im->height;
    c.input_components = im->channels;
    c.in_color_space = im->channels == 1 ? JCS_GRAYSCALE : JCS_RGB;
    jpeg_set_defaults(&c);
    jpeg_set_quality(&c, 100, TRUE); /* q100: many 0xFF bytes to stuff */
    if (progressive)
        jpeg_simple_progression(&c);
    else
        c.restart_interval = 1;
    jpeg_start_compress(&c, TRUE);
    while (c.next_scanline < c.image_height) {
        JSAMPROW row = im->data + (size_t)c.next_scanline * im->width * im->channels;
        jpeg_write_scanlines(&c, &row, 1);
    }
    jpeg_finish_compress(&c);
    jpeg_destroy_compress(&c);
    *len = n;
    return mem;
}

START_TEST(test_mjpeg_progressive_and_restarts)
{
    char err[512];
    fmio_image a, b;
    make_frame(&a, 40, 24, 3, 1);
    make_frame(&b, 40, 24, 1, 2);
    for (int i = 0; i < 40 * 24; i++) /* noise: more 0xFF bytes in the scans */
        b.data[i] = (uint8_t)(b.data[i] ^ (i * 131 % 251));
    size_t l1, l2, l3;
    uint8_t *j1 = special_jpeg(&a, 1, &l1), *j2 = special_jpeg(&b, 0, &l2),
            *j3 = special_jpeg(&b, 1, &l3);
    int stuffed = 0, restarts = 0, scans = 0;
    for (size_t i = 0; i + 1 < l2; i++) {
        stuffed += j2[i] == 0xFF && j2[i + 1] == 0x00;
        restarts += j2[i] == 0xFF && j2[i + 1] >= 0xD0 && j2[i + 1] <= 0xD7;
    }
    for (size_t i = 0; i + 1 < l1; i++)
        scans += j1[i] == 0xFF && j1[i + 1] == 0xDA;
    ck_assert_int_gt(stuffed, 0);
    ck_assert_int_gt(restarts, 10);
    ck_assert_int_gt(scans, 2);
    uint8_t *all = malloc(l1 + l2 + l3);
    memcpy(all, j1, l1);
    memcpy(all + l1, j2, l2);
    memcpy(all + l1 + l2, j3, l3);
    size_t start, end;
    ck_assert_int_eq(fmio_mjpeg_find_frame(all, l1 + l2 + l3, &start, &end), 1);
    ck_assert_uint_eq(end, l1);
    ck_assert_int_eq(fmio_mjpeg_find_frame(all + l1, l2 + l3, &start, &end), 1);
    ck_assert_uint_eq(end, l2);
    const char *p = tmp_path("special.mjpeg");
    io_write_bytes(p, all, l1 + l2 + l3);
    fmio_source *s = open_ok(p, FMIO_GRAY);
    const uint8_t *ref[3] = {j1, j2, j3};
    size_t rl[3] = {l1, l2, l3};
    for (int k = 0; k < 3; k++) {
        fmio_frame f;
        ck_assert_msg(fmio_source_next(s, &f, err, sizeof err) == FM_OK, "frame %d: %s", k, err);
        fmio_image r = {0, 0, 0, NULL};
        ck_assert_int_eq(fmio_jpeg_decode(ref[k], rl[k], FMIO_GRAY, "r", &r, err, sizeof err),
                         FM_OK);
        assert_same(&f.image, &r, 0);
        fmio_image_free(&r);
    }
    expect_eof(s, 3);
    fmio_source_close(s);
    free(all);
    free(j1);
    free(j2);
    free(j3);
    fmio_image_free(&a);
    fmio_image_free(&b);
}
END_TEST

/* A live stream on stdin: frame 0 must come out while the writer is still
 * holding frame 1 back (no read-ahead that waits for more data). If next()
 * blocked, the alarm would kill the test. */
static void live_stream(const uint8_t *first, size_t n_first, const uint8_t *rest, size_t n_rest)
{
    char err[512];
    int data[2], go[2];
    ck_assert_int_eq(pipe(data), 0);
    ck_assert_int_eq(pipe(go), 0);
    pid_t pid = fork();
    ck_assert_int_ge(pid, 0);
    if (pid == 0) {
        close(data[0]);
        close(go[1]);
        if (write(data[1], first, n_first) != (ssize_t)n_first)
            _exit(1);
        char c;
        if (read(go[0], &c, 1) != 1) /* wait for the reader */
            _exit(1);
        if (write(data[1], rest, n_rest) != (ssize_t)n_rest)
            _exit(1);
        _exit(0);
    }
    close(data[1]);
    close(go[0]);
    ck_assert_int_eq(dup2(data[0], 0), 0);
    close(data[0]);
    alarm(20);
    fmio_source *s = open_ok("-", FMIO_GRAY);
    fmio_frame f;
    ck_assert_int_eq(fmio_source_next(s, &f, err, sizeof err), FM_OK);
    ck_assert_int_eq(f.index, 0);
    ck_assert_int_eq(f.eof, 0);
    ck_assert_int_eq(write(go[1], "g", 1), 1);
    close(go[1]);
    ck_assert_int_eq(fmio_source_next(s, &f, err, sizeof err), FM_OK);
    ck_assert_int_eq(f.index, 1);
    expect_eof(s, 2);
    alarm(0);
    fmio_source_close(s);
    int status;
    ck_assert_int_eq(waitpid(pid, &status, 0), pid);
    ck_assert(WIFEXITED(status) && WEXITSTATUS(status) == 0);
}

START_TEST(test_live_pipe_mjpeg)
{
    size_t off[3], len[3], n;
    uint8_t *all = three_jpegs(off, len, &n);
    live_stream(all, len[0], all + off[1], len[1]);
    free(all);
}
END_TEST

START_TEST(test_live_pipe_y4m)
{
    static uint8_t buf[2 * (6 + 64) + 64];
    int h = snprintf((char *)buf, sizeof buf, "YUV4MPEG2 W8 H8 F25:1 Cmono\n");
    size_t n = (size_t)h;
    for (int k = 0; k < 2; k++) {
        memcpy(buf + n, "FRAME\n", 6);
        n += 6;
        memset(buf + n, 50 + k, 64);
        n += 64;
    }
    size_t first = (size_t)h + 70;
    live_stream(buf, first, buf + first, n - first);
}
END_TEST

START_TEST(test_mjpeg_writer_and_colour)
{
    char err[512];
    const char *p = tmp_path("w.mjpeg");
    fmio_mjpeg_writer *w;
    ck_assert_int_eq(fmio_mjpeg_writer_open(p, 95, &w, err, sizeof err), FM_OK);
    fmio_image fr[2];
    for (int k = 0; k < 2; k++) {
        make_frame(&fr[k], 32, 16, 3, k);
        ck_assert_int_eq(fmio_mjpeg_writer_frame(w, &fr[k], err, sizeof err), FM_OK);
    }
    ck_assert_int_eq(fmio_mjpeg_writer_close(w, err, sizeof err), FM_OK);
    fmio_source *s = open_ok(p, FMIO_RGB);
    for (int k = 0; k < 2; k++) {
        fmio_frame f;
        ck_assert_int_eq(fmio_source_next(s, &f, err, sizeof err), FM_OK);
        ck_assert_int_eq(f.image.channels, 3);
        double sum = 0;
        for (int i = 0; i < 32 * 16 * 3; i++)
            sum += abs((int)f.image.data[i] - (int)fr[k].data[i]);
        ck_assert_msg(sum / (32 * 16 * 3) < 4.0, "frame %d error %g", k, sum / (32 * 16 * 3));
        fmio_image_free(&fr[k]);
    }
    expect_eof(s, 2);
    fmio_source_close(s);
    /* MJPEG on stdin */
    ck_assert_ptr_nonnull(freopen(p, "rb", stdin));
    s = open_ok("-", FMIO_GRAY);
    ck_assert_int_eq(fmio_source_get_kind(s), FMIO_SOURCE_MJPEG);
    fmio_frame f;
    ck_assert_int_eq(fmio_source_next(s, &f, err, sizeof err), FM_OK);
    ck_assert_int_eq(f.image.channels, 1);
    fmio_source_close(s);
}
END_TEST

/* want_colour: every frame's gray image is byte for byte the one of a plain
 * gray source (the tracker must read the same frames with or without an
 * overlay), and the colour copy is byte for byte the RGB source's frame. */
static void check_colour_copy(const char *p, int n_frames)
{
    char err[512];
    fmio_source *g = open_ok(p, FMIO_GRAY), *c = open_ok(p, FMIO_RGB), *b;
    fmio_source_opts o = {FMIO_GRAY, 0, 0, 0, 1, 0};
    ck_assert_int_eq(fmio_source_open(p, &o, &b, err, sizeof err), FM_OK);
    for (int k = 0; k < n_frames; k++) {
        fmio_frame fg, fc, fb;
        ck_assert_int_eq(fmio_source_next(g, &fg, err, sizeof err), FM_OK);
        ck_assert_int_eq(fmio_source_next(c, &fc, err, sizeof err), FM_OK);
        ck_assert_int_eq(fmio_source_next(b, &fb, err, sizeof err), FM_OK);
        ck_assert_ptr_null(fg.colour.data);
        ck_assert_msg(fb.image.channels == 1, "%s frame %d: eof %d, %dx%d x %d", p, k, fb.eof, fb.image.width, fb.image.height, fb.image.channels);
        assert_same(&fb.image, &fg.image, 0);
        ck_assert_ptr_nonnull(fb.colour.data);
        assert_same(&fb.colour, &fc.image, 0);
    }
    expect_eof(b, n_frames);
    fmio_source_close(g);
    fmio_source_close(c);
    fmio_source_close(b);
}

START_TEST(test_colour_copy)
{
    char err[512];
    fmio_image fr[2];
    char y[600], m[600], png[600]; /* tmp_path's buffer is reused */
    snprintf(y, sizeof y, "%s", tmp_path("colour.y4m"));
    snprintf(m, sizeof m, "%s", tmp_path("colour.mjpeg"));
    snprintf(png, sizeof png, "%s", tmp_path("colour.png"));
    fmio_y4m_writer *w;
    ck_assert_int_eq(fmio_y4m_writer_open(y, 12, 8, 30, 1, 1, &w, err, sizeof err), FM_OK);
    fmio_mjpeg_writer *mw;
    ck_assert_int_eq(fmio_mjpeg_writer_open(m, 90, &mw, err, sizeof err), FM_OK);
    for (int k = 0; k < 2; k++) {
        make_frame(&fr[k], 12, 8, 3, k);
        ck_assert_int_eq(fmio_y4m_writer_frame(w, &fr[k], err, sizeof err), FM_OK);
        ck_assert_int_eq(fmio_mjpeg_writer_frame(mw, &fr[k], err, sizeof err), FM_OK);
    }
    ck_assert_int_eq(fmio_y4m_writer_close(w, err, sizeof err), FM_OK);
    ck_assert_int_eq(fmio_mjpeg_writer_close(mw, err, sizeof err), FM_OK);
    ck_assert_int_eq(fmio_image_save_png(png, &fr[0], err, sizeof err), FM_OK);
    for (int k = 0; k < 2; k++)
        fmio_image_free(&fr[k]);
    check_colour_copy(y, 2);
    check_colour_copy(m, 2);
    check_colour_copy(png, 1);
}
END_TEST

START_TEST(test_mjpeg_splitter)
{
    /* SOI, APP0 whose payload holds FF D9, SOS, entropy data with stuffing
     * and restart markers, then EOI. */
    static const uint8_t j[] = {0xFF, 0xD8,                                     /* SOI */
                                0xFF, 0xE0, 0x00, 0x06, 0xFF, 0xD9, 0x12, 0x34, /* APP0 */
                                0xFF, 0xFF,                                     /* fill */
                                0xFF, 0xDA, 0x00, 0x03, 0x01,                   /* SOS */
                                0x11, 0xFF, 0x00, 0x22, 0xFF, 0xD3, 0x33, 0xFF, 0xFF, 0x00,
                                0x44, 0xFF, 0xD9, /* EOI at 28 */
                                0xAA};
    size_t start, end;
    ck_assert_int_eq(fmio_mjpeg_find_frame(j, sizeof j, &start, &end), 1);
    ck_assert_uint_eq(start, 0);
    ck_assert_uint_eq(end, 30);
    /* every prefix is "need more", never a read past the end */
    for (size_t n = 2; n < 30; n++) {
        uint8_t *cp = malloc(n); /* exact size: ASan would catch an overread */
        memcpy(cp, j, n);
        ck_assert_msg(fmio_mjpeg_find_frame(cp, n, &start, &end) == 0, "prefix %zu", n);
        ck_assert_uint_eq(start, 0);
        free(cp);
    }
    /* leading garbage is dropped: start moves to the SOI */
    uint8_t g[40];
    memset(g, 0x55, 5);
    memcpy(g + 5, j, 30);
    ck_assert_int_eq(fmio_mjpeg_find_frame(g, 35, &start, &end), 1);
    ck_assert_uint_eq(start, 5);
    ck_assert_uint_eq(end, 35);
    /* no SOI at all: everything may be dropped except a trailing 0xFF */
    uint8_t none[4] = {1, 2, 3, 0xFF};
    ck_assert_int_eq(fmio_mjpeg_find_frame(none, 4, &start, &end), 0);
    ck_assert_uint_eq(start, 3);
    /* a segment length below 2 is corrupt: resume after the SOI */
    uint8_t bad[8] = {0xFF, 0xD8, 0xFF, 0xDB, 0x00, 0x01, 0, 0};
    ck_assert_int_eq(fmio_mjpeg_find_frame(bad, 8, &start, &end), -1);
    ck_assert_uint_eq(end, 2);
}
END_TEST

START_TEST(test_folder_sorted)
{
    char err[512];
    char dir[512];
    snprintf(dir, sizeof dir, "%s", tmp_path("folder"));
    mkdir(dir, 0777);
    /* widths identify the files; names sort as 10.pgm, a.PNG, b.jpg, c.pgm, d.pgm */
    const char *names[] = {"b.jpg", "a.PNG", "10.pgm", "c.pgm", "d.pgm"};
    const int widths[] = {16, 8, 5, 7, 9};
    for (int i = 0; i < 5; i++) {
        fmio_image im;
        make_frame(&im, widths[i], 4, 1, i);
        char p[700];
        snprintf(p, sizeof p, "%s/%s", dir, names[i]);
        if (i == 1) /* the extension case does not matter for listing */
            ck_assert_int_eq(fmio_image_save_png(p, &im, err, sizeof err), FM_OK);
        else
            ck_assert_int_eq(fmio_image_save(p, &im, err, sizeof err), FM_OK);
        fmio_image_free(&im);
    }
    char p[700];
    snprintf(p, sizeof p, "%s/c.pgm", dir); /* corrupt c.pgm */
    io_write_bytes(p, "P5 7 4 255\nshort", 16);
    snprintf(p, sizeof p, "%s/notes.txt", dir);
    io_write_bytes(p, "not an image", 12);
    fmio_source *s = open_ok(dir, FMIO_GRAY);
    ck_assert_int_eq(fmio_source_get_kind(s), FMIO_SOURCE_FOLDER);
    const int want[] = {5, 8, 16, -1, 9};
    for (int k = 0; k < 5; k++) {
        fmio_frame f;
        fm_status st = fmio_source_next(s, &f, err, sizeof err);
        ck_assert_int_eq(f.index, k);
        if (want[k] < 0) {
            ck_assert_int_eq(st, FM_E_PARSE);
            ck_assert_ptr_nonnull(strstr(err, "c.pgm"));
            continue;
        }
        ck_assert_msg(st == FM_OK, "%s", err);
        ck_assert_int_eq(f.image.width, want[k]);
    }
    expect_eof(s, 5);
    fmio_source_close(s);
    /* a single image is a one-frame source */
    snprintf(p, sizeof p, "%s/a.PNG", dir);
    s = open_ok(p, FMIO_GRAY);
    ck_assert_int_eq(fmio_source_get_kind(s), FMIO_SOURCE_IMAGE);
    fmio_frame f;
    ck_assert_int_eq(fmio_source_next(s, &f, err, sizeof err), FM_OK);
    ck_assert_int_eq(f.image.width, 8);
    expect_eof(s, 1);
    fmio_source_close(s);
    /* an empty folder */
    snprintf(p, sizeof p, "%s/empty", dir);
    mkdir(p, 0777);
    expect_open_error(p, FM_E_IO, "no images");
}
END_TEST

START_TEST(test_v4l2_error_paths)
{
    char err[512];
    fmio_source *s = (fmio_source *)1;
    ck_assert_int_eq(fmio_v4l2_open("/dev/nonexistent", NULL, &s, err, sizeof err), FM_E_IO);
    ck_assert_ptr_null(s);
    ck_assert_ptr_nonnull(strstr(err, "/dev/nonexistent"));
    ck_assert_ptr_nonnull(strstr(err, "no such device"));
    /* a regular file */
    const char *p = tmp_path("regular");
    io_write_bytes(p, "x", 1);
    ck_assert_int_eq(fmio_v4l2_open(p, NULL, &s, err, sizeof err), FM_E_UNSUPPORTED);
    ck_assert_ptr_nonnull(strstr(err, "not a V4L2"));
    ck_assert_ptr_nonnull(strstr(err, p));
    char spec[600];
    snprintf(spec, sizeof spec, "v4l2:%s", p);
    ck_assert_int_eq(fmio_source_open(spec, NULL, &s, err, sizeof err), FM_E_UNSUPPORTED);
    /* /dev/null: a character device that is no camera */
    expect_open_error("/dev/null", FM_E_UNSUPPORTED, "not a V4L2 video device");
    ck_assert_int_eq(fmio_v4l2_open("/dev/null", NULL, &s, err, sizeof err), FM_E_UNSUPPORTED);
    /* a camera path that does not exist, through the generic open */
    expect_open_error("/dev/video99", FM_E_IO, "no such device");
}
END_TEST

/* A textured colour frame (4:2:0 JPEG at quality 90, as webcams send):
 * every 8x8 block differs, so a block from the wrong place shows. */
static void textured_jpeg(int w, int h, int k, uint8_t **jpg, size_t *len)
{
    fmio_image im;
    char err[256];
    ck_assert_int_eq(fmio_image_alloc(&im, w, h, 3, NULL, 0), FM_OK);
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++)
            for (int c = 0; c < 3; c++)
                im.data[((size_t)y * w + x) * 3 + c] =
                    (uint8_t)((x * 37 + y * 101 + (x / 8) * (y / 8) * 13 + k * 29 + c * 60) & 255);
    ck_assert_int_eq(fmio_jpeg_encode(&im, 90, jpg, len, err, sizeof err), FM_OK);
    fmio_image_free(&im);
}

/* The cropped decode: the box's pixels (widened to whole iMCU columns)
 * equal the full decode's; the rest keeps the earlier frame's; the first
 * decode, a box with nothing inside and a box of the whole frame decode it
 * all; boxes at every edge; a frame damaged below the box fails as its full
 * decode does. */
START_TEST(test_crop_decode)
{
    const int W = 200, H = 150; /* not a multiple of 16: partial iMCUs at the right and bottom */
    char err[512];
    uint8_t *jpg;
    size_t len;
    textured_jpeg(W, H, 1, &jpg, &len);
    fmio_image full, out;
    memset(&full, 0, sizeof full);
    memset(&out, 0, sizeof out);
    ck_assert_int_eq(fmio_jpeg_decode(jpg, len, FMIO_GRAY, "f", &full, err, sizeof err), FM_OK);
    int got[4];
    const int mid[4] = {60, 40, 120, 90};
    /* out empty: the first frame decodes whole */
    ck_assert_int_eq(fmio_jpeg_decode_crop(jpg, len, mid, "f", &out, got, err, sizeof err), FM_OK);
    ck_assert(got[0] == 0 && got[1] == 0 && got[2] == W - 1 && got[3] == H - 1);
    assert_same(&full, &out, 0);
    const int boxes[][4] = {
        {60, 40, 120, 90},      /* the middle */
        {0, 0, 30, 20},         /* top-left corner */
        {170, 120, 199, 149},   /* bottom-right corner, the partial iMCUs */
        {-50, 60, 17, 400},     /* reaching past the left and bottom edges */
        {190, -9, 500, 5},      /* past the right and top */
        {100, 70, 100, 70},     /* one pixel */
        {0, 0, 199, 149},       /* the whole frame */
        {300, 10, 400, 20},     /* nothing inside: whole */
    };
    for (size_t b = 0; b < sizeof boxes / sizeof boxes[0]; b++) {
        memset(out.data, 0xab, (size_t)W * H); /* "the earlier frame" */
        ck_assert_int_eq(fmio_jpeg_decode_crop(jpg, len, boxes[b], "f", &out, got, err, sizeof err),
                         FM_OK);
        int c[4] = {boxes[b][0] < 0 ? 0 : boxes[b][0], boxes[b][1] < 0 ? 0 : boxes[b][1],
                    boxes[b][2] > W - 1 ? W - 1 : boxes[b][2], boxes[b][3] > H - 1 ? H - 1 : boxes[b][3]};
        if (c[0] > c[2] || c[1] > c[3]) {
            c[0] = c[1] = 0;
            c[2] = W - 1;
            c[3] = H - 1;
        }
        ck_assert_msg(got[0] <= c[0] && got[1] <= c[1] && got[2] >= c[2] && got[3] >= c[3] &&
                          got[0] >= 0 && got[1] >= 0 && got[2] <= W - 1 && got[3] <= H - 1,
                      "box %zu: got %d,%d..%d,%d", b, got[0], got[1], got[2], got[3]);
        ck_assert_int_eq(got[0] % 16, 0); /* iMCU columns of 4:2:0 */
        ck_assert(got[1] == c[1] && got[3] == c[3]); /* rows exactly */
        long fresh = 0;
        for (int y = 0; y < H; y++)
            for (int x = 0; x < W; x++) {
                const uint8_t v = out.data[(size_t)y * W + x], f = full.data[(size_t)y * W + x];
                if (x >= got[0] && x <= got[2] && y >= got[1] && y <= got[3])
                    ck_assert_msg(v == f, "box %zu: pixel %d,%d: %d, full decode %d", b, x, y, v, f);
                else if (y < H - 1) /* the last row is read for the damage check */
                    ck_assert_msg(v == 0xab, "box %zu: pixel %d,%d outside rewritten", b, x, y);
                fresh += v != 0xab;
            }
        if (b == 0)
            ck_assert_int_lt(fresh, (long)W * H / 2);
    }
    /* damage below the box: the data cut at 80 % and an EOI appended */
    size_t cut = len * 8 / 10;
    uint8_t *bad = malloc(cut + 2);
    memcpy(bad, jpg, cut);
    bad[cut] = 0xff;
    bad[cut + 1] = 0xd9;
    fmio_image tmp;
    memset(&tmp, 0, sizeof tmp);
    ck_assert_int_eq(fmio_jpeg_decode(bad, cut + 2, FMIO_GRAY, "bad", &tmp, err, sizeof err),
                     FM_E_PARSE);
    ck_assert_int_eq(fmio_image_alloc(&tmp, W, H, 1, NULL, 0), FM_OK);
    const int top[4] = {20, 0, 80, 30};
    ck_assert_int_eq(fmio_jpeg_decode_crop(bad, cut + 2, top, "bad", &tmp, got, err, sizeof err),
                     FM_E_PARSE);
    ck_assert_ptr_null(tmp.data); /* freed, as fmio_jpeg_decode does */
    free(bad);
    fmio_image_free(&full);
    fmio_image_free(&out);
    free(jpg);
}
END_TEST

/* The source side: fmio_source_set_crop, frame.valid, fmio_source_refill;
 * a colour copy or a Y4M source ignores the crop. */
START_TEST(test_source_crop_and_refill)
{
    char err[512], path[600];
    snprintf(path, sizeof path, "%s", tmp_path("crop.mjpeg"));
    FILE *f = fopen(path, "wb");
    ck_assert_ptr_nonnull(f);
    uint8_t *jpg[3];
    size_t len[3];
    for (int k = 0; k < 3; k++) {
        textured_jpeg(160, 120, k, &jpg[k], &len[k]);
        fwrite(jpg[k], 1, len[k], f);
    }
    fclose(f);
    fmio_source *src = open_ok(path, FMIO_GRAY);
    fmio_frame fr;
    const int box[4] = {40, 30, 90, 70};
    fmio_source_set_crop(src, box); /* the first frame is whole all the same */
    ck_assert_int_eq(fmio_source_next(src, &fr, err, sizeof err), FM_OK);
    ck_assert(fr.valid[0] == 0 && fr.valid[1] == 0 && fr.valid[2] == 159 && fr.valid[3] == 119);
    ck_assert_ptr_eq(fr.luma.data, fr.image.data);
    ck_assert(fr.luma.pixel_step == 1 && fr.luma.stride == 160);
    ck_assert_int_eq(fmio_source_next(src, &fr, err, sizeof err), FM_OK);
    ck_assert(fr.valid[0] == 32 && fr.valid[1] == 30 && fr.valid[2] >= 90 && fr.valid[3] == 70);
    fmio_image full;
    memset(&full, 0, sizeof full);
    ck_assert_int_eq(fmio_jpeg_decode(jpg[1], len[1], FMIO_GRAY, "f", &full, err, sizeof err), FM_OK);
    for (int y = fr.valid[1]; y <= fr.valid[3]; y++)
        ck_assert_mem_eq(fr.image.data + y * 160 + fr.valid[0], full.data + y * 160 + fr.valid[0],
                         (size_t)(fr.valid[2] - fr.valid[0] + 1));
    /* the whole frame again, in place */
    ck_assert_int_eq(fmio_source_refill(src, &fr, err, sizeof err), FM_OK);
    ck_assert(fr.valid[0] == 0 && fr.valid[1] == 0 && fr.valid[2] == 159 && fr.valid[3] == 119);
    assert_same(&fr.image, &full, 0);
    fmio_source_set_crop(src, NULL);
    ck_assert_int_eq(fmio_source_next(src, &fr, err, sizeof err), FM_OK);
    ck_assert(fr.valid[0] == 0 && fr.valid[2] == 159 && fr.valid[3] == 119);
    ck_assert_int_eq(fmio_source_next(src, &fr, err, sizeof err), FM_OK);
    ck_assert(fr.eof);
    ck_assert_int_eq(fmio_source_refill(src, &fr, err, sizeof err), FM_E_ARG); /* nothing to redo */
    fmio_source_close(src);
    /* with a colour copy: whole frames */
    fmio_source_opts o = {FMIO_GRAY, 0, 0, 0, 1, 0};
    ck_assert_int_eq(fmio_source_open(path, &o, &src, err, sizeof err), FM_OK);
    ck_assert_int_eq(fmio_source_next(src, &fr, err, sizeof err), FM_OK);
    fmio_source_set_crop(src, box);
    ck_assert_int_eq(fmio_source_next(src, &fr, err, sizeof err), FM_OK);
    ck_assert(fr.valid[0] == 0 && fr.valid[1] == 0 && fr.valid[2] == 159 && fr.valid[3] == 119);
    fmio_source_close(src);
    fmio_image_free(&full);
    for (int k = 0; k < 3; k++)
        free(jpg[k]);
}
END_TEST

/* "yuyv:WxH:FILE": raw YUYV frames through the camera's conversion; the Y
 * bytes copied, or read in place (luma_in_place: pixel step 2, no image); a
 * cut last frame is a parse error that ends the stream; bad specs. */
START_TEST(test_yuyv_file_source)
{
    char err[512], path[600], spec[700];
    snprintf(path, sizeof path, "%s", tmp_path("raw.yuyv"));
    uint8_t raw[2 * 4 * 3 * 2 + 5]; /* two 4x3 frames and 5 bytes of a third */
    for (size_t i = 0; i < sizeof raw; i++)
        raw[i] = (uint8_t)(i & 1 ? 128 : i * 3);
    io_write_bytes(path, raw, sizeof raw);
    snprintf(spec, sizeof spec, "yuyv:4x3:%s", path);
    for (int in_place = 0; in_place < 2; in_place++) {
        fmio_source_opts o = {FMIO_GRAY, 0, 0, 0, 0, in_place};
        fmio_source *src;
        ck_assert_int_eq(fmio_source_open(spec, &o, &src, err, sizeof err), FM_OK);
        ck_assert_int_eq(fmio_source_get_kind(src), FMIO_SOURCE_YUYV);
        int w, h;
        fmio_source_size(src, &w, &h);
        ck_assert(w == 4 && h == 3);
        for (int k = 0; k < 2; k++) {
            fmio_frame fr;
            ck_assert_int_eq(fmio_source_next(src, &fr, err, sizeof err), FM_OK);
            ck_assert(!fr.eof && fr.index == k);
            ck_assert(fr.luma.width == 4 && fr.luma.height == 3 && fm_image_check(&fr.luma) == FM_OK);
            ck_assert_int_eq(fr.luma.pixel_step, in_place ? 2 : 1);
            ck_assert_int_eq(fr.luma.stride, in_place ? 8 : 4);
            ck_assert(in_place ? fr.image.data == NULL : fr.image.data == fr.luma.data);
            ck_assert(fr.valid[0] == 0 && fr.valid[1] == 0 && fr.valid[2] == 3 && fr.valid[3] == 2);
            for (int y = 0; y < 3; y++)
                for (int x = 0; x < 4; x++)
                    ck_assert_int_eq(fr.luma.data[y * fr.luma.stride + x * fr.luma.pixel_step],
                                     raw[(size_t)k * 24 + (size_t)y * 8 + (size_t)x * 2]);
        }
        fmio_frame fr;
        ck_assert_int_eq(fmio_source_next(src, &fr, err, sizeof err), FM_E_PARSE);
        ck_assert_ptr_nonnull(strstr(err, "truncated"));
        ck_assert_int_eq(fmio_source_next(src, &fr, err, sizeof err), FM_OK);
        ck_assert(fr.eof);
        fmio_source_close(src);
    }
    const char *bad[] = {"yuyv:4x3", "yuyv:0x3:f", "yuyv:4:f", "yuyv:4x3:", "yuyv:99999x3:f"};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        fmio_source *src = NULL;
        ck_assert_int_eq(fmio_source_open(bad[i], NULL, &src, err, sizeof err), FM_E_ARG);
        ck_assert_ptr_null(src);
    }
    fmio_source *src = NULL;
    ck_assert_int_eq(fmio_source_open("yuyv:4x3:/nonexistent/x", NULL, &src, err, sizeof err),
                     FM_E_IO);
}
END_TEST

/* The camera's buffer conversion, without a camera. */
START_TEST(test_v4l2_convert)
{
    char err[512];
    for (int want = 1; want <= 3; want += 2) {
        fmio_source *s = calloc(1, sizeof *s);
        s->kind = FMIO_SOURCE_IMAGE; /* closes as a plain source */
        s->width = 3;
        s->height = 2;
        s->want = want;
        snprintf(s->name, sizeof s->name, "/dev/fake");
        /* YUYV, 3 pixels wide with a padded row of 8 bytes: Y is every other byte */
        uint8_t yuyv[16] = {10, 128, 11, 128, 12, 128, 0, 0, 20, 128, 21, 128, 22, 128, 0, 0};
        for (int rep = 0; rep < 2; rep++) { /* twice: the buffer is reused */
            ck_assert_int_eq(fmio__v4l2_convert(s, V4L2_PIX_FMT_YUYV, 8, yuyv, 14, 0, err,
                                                sizeof err),
                             FM_OK);
            ck_assert_int_eq(s->frame.channels, want);
            ck_assert_int_eq(s->frame.data[0], 10);
            ck_assert_int_eq(s->frame.data[(size_t)want * 5], 22);
            ck_assert_int_eq(s->frame.data[(size_t)want * 5 - 1], 21); /* pixel 4 (last byte) */
        }
        /* short buffer: a skippable error naming the device */
        ck_assert_int_eq(
            fmio__v4l2_convert(s, V4L2_PIX_FMT_YUYV, 8, yuyv, 13, 4, err, sizeof err),
            FM_E_PARSE);
        ck_assert_ptr_nonnull(strstr(err, "/dev/fake: frame 4"));
        /* YUYV read in place (opts.luma_in_place): the runtime's image is
         * the buffer itself, 2 bytes per pixel, and no copy is made */
        if (want == 1) {
            s->want_luma = 1;
            ck_assert_int_eq(fmio__v4l2_convert(s, V4L2_PIX_FMT_YUYV, 8, yuyv, 14, 0, err,
                                                sizeof err),
                             FM_OK);
            fmio_frame fr;
            memset(&fr, 0, sizeof fr);
            fmio__frame_finish(s, &fr);
            ck_assert_ptr_eq(fr.luma.data, yuyv);
            ck_assert(fr.luma.pixel_step == 2 && fr.luma.stride == 8 && fr.luma.width == 3 &&
                      fr.luma.height == 2);
            ck_assert_int_eq(fm_image_check(&fr.luma), FM_OK);
            ck_assert_ptr_null(s->frame.data);
            ck_assert(fr.valid[0] == 0 && fr.valid[2] == 2 && fr.valid[3] == 1);
            ck_assert_int_eq(fr.luma.data[1 * 8 + 2 * 2], 22); /* pixel (2, 1) */
            s->want_luma = 0;
        }
        /* GREY and the Y plane of YU12 */
        uint8_t grey[8] = {1, 2, 3, 9, 4, 5, 6, 9};
        ck_assert_int_eq(
            fmio__v4l2_convert(s, V4L2_PIX_FMT_GREY, 4, grey, 8, 1, err, sizeof err), FM_OK);
        ck_assert_int_eq(s->frame.data[(size_t)want * 3], 4);
        ck_assert_int_eq(
            fmio__v4l2_convert(s, V4L2_PIX_FMT_RGB24, 9, grey, 8, 1, err, sizeof err),
            FM_E_UNSUPPORTED);
        /* MJPEG: decoded, a corrupt one is skippable */
        fmio_image im;
        make_frame(&im, 16, 8, 1, 0);
        uint8_t *jb;
        size_t jl;
        ck_assert_int_eq(fmio_jpeg_encode(&im, 90, &jb, &jl, err, sizeof err), FM_OK);
        ck_assert_int_eq(
            fmio__v4l2_convert(s, V4L2_PIX_FMT_MJPEG, 0, jb, jl, 2, err, sizeof err), FM_OK);
        ck_assert_int_eq(s->frame.width, 16);
        ck_assert_int_eq(s->frame.channels, want);
        ck_assert_int_eq(
            fmio__v4l2_convert(s, V4L2_PIX_FMT_MJPEG, 0, jb, jl / 2, 3, err, sizeof err),
            FM_E_PARSE);
        ck_assert_ptr_nonnull(strstr(err, "/dev/fake: frame 3"));
        free(jb);
        fmio_image_free(&im);
        fmio_source_close(s);
    }
}
END_TEST

static Suite *video_suite(void)
{
    Suite *s = suite_create("io_video");
    TCase *tc = tcase_create("video");
    tcase_add_test(tc, test_y4m_mono_round_trip);
    tcase_add_test(tc, test_y4m_420_round_trip);
    tcase_add_test(tc, test_y4m_layouts_and_stdin);
    tcase_add_test(tc, test_y4m_malformed);
    tcase_add_test(tc, test_mjpeg_corrupt_middle_frame);
    tcase_add_test(tc, test_mjpeg_progressive_and_restarts);
    tcase_add_test(tc, test_live_pipe_mjpeg);
    tcase_add_test(tc, test_live_pipe_y4m);
    tcase_add_test(tc, test_mjpeg_writer_and_colour);
    tcase_add_test(tc, test_colour_copy);
    tcase_add_test(tc, test_mjpeg_splitter);
    tcase_add_test(tc, test_folder_sorted);
    tcase_add_test(tc, test_v4l2_error_paths);
    tcase_add_test(tc, test_v4l2_convert);
    tcase_add_test(tc, test_crop_decode);
    tcase_add_test(tc, test_yuyv_file_source);
    tcase_add_test(tc, test_source_crop_and_refill);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(video_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed == 0 ? EXIT_SUCCESS : EXIT_FAILURE;
}
