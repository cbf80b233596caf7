/* detect_none.c - detect.h in a build without dlib (pkg-config found no
 * dlib-1): every call fails with FM_E_UNSUPPORTED and says how to get the
 * detector, so the tools still build and work with hand labels. */
#include "detect.h"

#include <stdio.h>

static fm_status no_dlib(char *err, size_t err_size)
{
    if (err && err_size)
        snprintf(err, err_size, "this build has no face detector: libfm was built without dlib "
                                "(install libdlib-dev libdlib-data and rebuild)");
    return FM_E_UNSUPPORTED;
}

int fmd_available(void) { return 0; }

fm_status fmd_open(const char *predictor, fmd_detector **out, char *err, size_t err_size)
{
    (void)predictor;
    if (out)
        *out = NULL;
    return no_dlib(err, err_size);
}

void fmd_close(fmd_detector *d) { (void)d; }

fm_status fmd_find(fmd_detector *d, const fm_image *image, int upsample_below, fmd_face *face,
                   int *found, char *err, size_t err_size)
{
    (void)d;
    (void)image;
    (void)upsample_below;
    (void)face;
    if (found)
        *found = 0;
    return no_dlib(err, err_size);
}

fm_status fmd_set_refine(fmd_detector *d, int mirror, int boxes)
{
    (void)d;
    (void)mirror;
    (void)boxes;
    return FM_E_UNSUPPORTED;
}
