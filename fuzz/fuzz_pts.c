/*
 * fuzz_pts.c - an ibug .pts landmark file through fmio_pts_read (pts.h),
 * once with any count and once requiring 68 points.
 *
 * Checked: FM_OK or FM_E_PARSE only (FM_E_NOMEM aside), the message naming
 * the file; on success 1..FMIO_PTS_MAX finite points, the same ones with the
 * count required, and a write and read round trip gives them back exactly;
 * on error *xy is NULL and *n is 0.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fuzz.h"
#include "io/pts.h"

static fm_status read_pts(const char *path, int expected, float **xy, int *n)
{
    char err[1024];
    *xy = (float *)path; /* outputs, whatever they held */
    *n = -7;
    fm_status st = fmio_pts_read(path, expected, xy, n, err, sizeof err);
    fuzz_note("fmio_pts_read (%d expected): %s, %d points", expected, fm_status_name(st), *n);
    if (st == FM_OK) {
        if (!*xy || *n < 1 || *n > FMIO_PTS_MAX || (expected > 0 && *n != expected))
            fuzz_fail("fmio_pts_read: %d points (%d expected)", *n, expected);
        for (int i = 0; i < 2 * *n; i++)
            if (!isfinite((*xy)[i]))
                fuzz_fail("fmio_pts_read: coordinate %d is not finite", i);
        return st;
    }
    if (st != FM_E_PARSE && st != FM_E_NOMEM)
        fuzz_fail("fmio_pts_read: %s (%s)", fm_status_name(st), err);
    if (*xy != NULL || *n != 0)
        fuzz_fail("fmio_pts_read: outputs not cleared on %s", fm_status_name(st));
    fuzz_check_err(err, path);
    return st;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    char path[1024], again[1024], err[1024];
    fuzz_write("in.pts", data, size, path, sizeof path);
    float *xy, *xy68, *back;
    int n, n68, nb;
    if (read_pts(path, 0, &xy, &n) != FM_OK)
        return 0;
    fm_status st68 = read_pts(path, 68, &xy68, &n68);
    if ((st68 == FM_OK) != (n == 68) ||
        (st68 == FM_OK && memcmp(xy, xy68, sizeof *xy * 2 * (size_t)n) != 0))
        fuzz_fail("fmio_pts_read with 68 required disagrees with the plain read (%d points)", n);
    free(xy68);
    fuzz_path(again, sizeof again, "again.pts");
    if (fmio_pts_write(again, xy, n, err, sizeof err) != FM_OK)
        fuzz_fail("fmio_pts_write: %s", err);
    if (read_pts(again, 0, &back, &nb) != FM_OK || nb != n ||
        memcmp(xy, back, sizeof *xy * 2 * (size_t)n) != 0)
        fuzz_fail("the written .pts does not read back the same %d points", n);
    free(back);
    free(xy);
    return 0;
}
