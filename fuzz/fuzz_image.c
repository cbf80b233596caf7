/*
 * fuzz_image.c - the image decoders (JPEG, PNG, PGM/PPM: fmio_image_decode,
 * found by magic bytes), the JPEG decoder's buffer reuse of the video path
 * (fmio_jpeg_decode), and the MJPEG frame splitter (fmio_mjpeg_find_frame),
 * all from memory.
 *
 * Checked: documented statuses only; a decoded image is within FMIO_MAX_DIM
 * with the channels asked for, an error leaves the image empty and names the
 * input; every frame the splitter reports lies inside the buffer, decodes
 * (or fails cleanly) and the scan always advances.
 */
#include <stdlib.h>
#include <string.h>

#include "fuzz.h"
#include "io/image.h"
#include "io/video.h"

static void check_decoded(fm_status st, const fmio_image *im, int want, const char *err,
                          const char *what)
{
    if (st == FM_OK) {
        if (!im->data || im->width < 1 || im->width > FMIO_MAX_DIM || im->height < 1 ||
            im->height > FMIO_MAX_DIM || (im->channels != 1 && im->channels != 3) ||
            (want && im->channels != want))
            fuzz_fail("%s: bad image %dx%dx%d (asked for %d channels)", what, im->width,
                      im->height, im->channels, want);
        /* every pixel must be readable (ASan reports a short buffer) */
        size_t n = (size_t)im->width * (size_t)im->height * (size_t)im->channels;
        unsigned sum = 0;
        for (size_t i = 0; i < n; i += 97)
            sum += im->data[i];
        sum += im->data[n - 1];
        (void)sum;
        return;
    }
    if (st != FM_E_PARSE && st != FM_E_UNSUPPORTED && st != FM_E_NOMEM)
        fuzz_fail("%s: status %s (%s)", what, fm_status_name(st), err);
    if (im->data || im->width || im->height)
        fuzz_fail("%s: the image is not empty after %s", what, fm_status_name(st));
    fuzz_check_err(err, "fuzz");
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    char err[512];
    static const int want[3] = {FMIO_NATIVE, FMIO_GRAY, FMIO_RGB};
    for (int k = 0; k < 3; k++) {
        fmio_image im;
        memset(&im, 0xA5, sizeof im); /* an output, whatever it held */
        fm_status st = fmio_image_decode(data, size, want[k], "fuzz", &im, err, sizeof err);
        fuzz_note("fmio_image_decode (%d channels): %s %dx%dx%d", want[k], fm_status_name(st),
                  im.width, im.height, im.channels);
        check_decoded(st, &im, want[k], err, "fmio_image_decode");
        fmio_image_free(&im);
    }
    /* The splitter over the whole buffer, each frame decoded into one reused
     * image as fmtrack's MJPEG path does. */
    fmio_image frame;
    memset(&frame, 0, sizeof frame);
    size_t pos = 0;
    int frames = 0;
    while (pos < size && frames < 64) {
        size_t start = 0, end = 0;
        int fr = fmio_mjpeg_find_frame(data + pos, size - pos, &start, &end);
        if (fr == 0)
            break;
        if (fr != 1 && fr != -1)
            fuzz_fail("fmio_mjpeg_find_frame returned %d", fr);
        if (end == 0 || end > size - pos || (fr == 1 && start >= end))
            fuzz_fail("fmio_mjpeg_find_frame: frame [%zu, %zu) of a %zu-byte buffer", start, end,
                      size - pos);
        if (fr == 1) {
            fm_status st = fmio_jpeg_decode(data + pos + start, end - start, frames & 1 ? FMIO_RGB : FMIO_GRAY,
                                            "fuzz", &frame, err, sizeof err);
            check_decoded(st, &frame, frames & 1 ? FMIO_RGB : FMIO_GRAY, err, "fmio_jpeg_decode");
            frames++;
        }
        pos += end;
    }
    fmio_image_free(&frame);
    fuzz_note("fmio_mjpeg_find_frame: %d frames", frames);
    return 0;
}
