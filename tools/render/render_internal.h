/* render_internal.h - shared between the files of libfmrender (not public). */
#ifndef FM_RENDER_INTERNAL_H
#define FM_RENDER_INTERNAL_H

#include <stdint.h>

#include "render.h"

/* Draw the procedural background of the given kind into rgb (w * h * 3, row 0
 * at the top). The same seed gives the same bytes. */
void fmr__make_background(uint8_t *rgb, int w, int h, fmr_background_kind kind, uint32_t seed);

/* Round and clamp to 0..255. */
static inline uint8_t fmr__u8(float v)
{
    if (v <= 0)
        return 0;
    if (v >= 255)
        return 255;
    return (uint8_t)(v + 0.5f);
}

#endif /* FM_RENDER_INTERNAL_H */
