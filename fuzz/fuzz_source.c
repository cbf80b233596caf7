/*
 * fuzz_source.c - a file through the frame sources (fmio_source_open /
 * next / close: Y4M of every colour space, MJPEG, a single JPEG, PNG or
 * PGM/PPM, found by the magic bytes), as fmtrack reads a video.
 *
 * Inputs of odd length are read as gray, of even length as RGB, so both
 * conversions are reached; inputs whose length is a multiple of 3 are read
 * as "-", standard input (the file made fd 0: the stream kind is then found
 * by the first bytes alone, a single image is not one). Checked: documented statuses only, with the path
 * in the message; frame indices increase and every frame is a valid image of
 * the asked channels (of the header's size for Y4M); the source ends within
 * one call per input byte (a corrupt frame is skipped, never repeated), and
 * FM_E_IO stays FM_E_IO.
 */
#include <fcntl.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>

#include "fuzz.h"
#include "io/image.h"
#include "io/video.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    char path[1024], err[1024];
    fuzz_write("in.video", data, size, path, sizeof path);
    fmio_source_opts opts;
    memset(&opts, 0, sizeof opts);
    opts.want_channels = size & 1 ? FMIO_GRAY : FMIO_RGB;
    const char *spec = path, *name = path;
    if (size % 3 == 0) {
        int fd = open(path, O_RDONLY);
        if (fd < 0 || dup2(fd, 0) < 0)
            fuzz_fail("cannot make %s standard input", path);
        close(fd);
        clearerr(stdin);
        spec = "-";
        name = "(stdin)";
    }
    fmio_source *s = NULL;
    fm_status st = fmio_source_open(spec, &opts, &s, err, sizeof err);
    fuzz_note("fmio_source_open: %s %s", fm_status_name(st), st ? err : fmio_source_describe(s));
    if (st != FM_OK) {
        if (st != FM_E_PARSE && st != FM_E_UNSUPPORTED && st != FM_E_NOMEM)
            fuzz_fail("fmio_source_open: %s (%s)", fm_status_name(st), err);
        fuzz_check_err(err, name);
        return 0;
    }
    fmio_source_kind kind = fmio_source_get_kind(s);
    if (kind != FMIO_SOURCE_Y4M && kind != FMIO_SOURCE_MJPEG && kind != FMIO_SOURCE_IMAGE)
        fuzz_fail("a file opened as source kind %d", (int)kind);
    double fps = fmio_source_fps(s);
    if (!(fps > 0) || fps > 1e9)
        fuzz_fail("frame rate %g", fps);
    int hw = 0, hh = 0;
    fmio_source_size(s, &hw, &hh);
    if (strlen(fmio_source_describe(s)) == 0)
        fuzz_fail("empty source description");
    long last = -1;
    for (size_t calls = 0;; calls++) {
        if (calls > size + 4)
            fuzz_fail("no end after %zu calls on a %zu-byte file", calls, size);
        fmio_frame f;
        st = fmio_source_next(s, &f, err, sizeof err);
        fuzz_note("frame %ld: %s%s", f.index, fm_status_name(st), f.eof ? " (end)" : "");
        if (st == FM_E_IO || st == FM_E_NOMEM) {
            fuzz_check_err(err, name);
            if (st == FM_E_IO && fmio_source_next(s, &f, err, sizeof err) != FM_E_IO)
                fuzz_fail("FM_E_IO (fatal) was followed by another status");
            break;
        }
        if (st != FM_OK && st != FM_E_PARSE)
            fuzz_fail("fmio_source_next: %s (%s)", fm_status_name(st), err);
        if (st == FM_OK && f.eof)
            break;
        if (f.index <= last)
            fuzz_fail("frame index %ld after %ld", f.index, last);
        last = f.index;
        if (st == FM_E_PARSE) {
            fuzz_check_err(err, name);
            continue;
        }
        const fmio_image *im = &f.image;
        if (!im->data || im->width < 1 || im->width > FMIO_MAX_DIM || im->height < 1 ||
            im->height > FMIO_MAX_DIM || im->channels != opts.want_channels)
            fuzz_fail("frame %ld: bad image %dx%dx%d", f.index, im->width, im->height,
                      im->channels);
        if (hw && (im->width != hw || im->height != hh))
            fuzz_fail("frame %ld is %dx%d, the source said %dx%d", f.index, im->width, im->height,
                      hw, hh);
        size_t n = (size_t)im->width * (size_t)im->height * (size_t)im->channels;
        volatile uint8_t touch = im->data[0] ^ im->data[n - 1];
        (void)touch;
    }
    fmio_source_close(s);
    return 0;
}
