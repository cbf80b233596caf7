/* refine2d.c - the frame geometry of the 2D landmark refinement (refine2d.h). */
#include "refine2d.h"

#include <math.h>

#include "geometry.h"
#include "sample.h"

int fm__refine2d_frame_init(fm__refine2d_frame *fr, const float rot[4], const float trans[3],
                            float focal)
{
    if (!(trans[2] < -1.0f))
        return 0;
    const float s = focal / -trans[2];
    float R[9];
    fm__quat_to_mat(rot, R);
    /* the head's x axis in camera coordinates is R's first column; image v
     * grows downward, camera y upward */
    const float ex = R[0], ey = -R[3], n = sqrtf(ex * ex + ey * ey);
    if (!(n > 1e-3f) || !isfinite(s) || !(s > 0))
        return 0;
    fr->s = s;
    fr->e1x = ex / n;
    fr->e1y = ey / n;
    for (int i = 0; i < 9; i++)
        fr->R[i] = R[i];
    return 1;
}

void fm__refine2d_points(const fm__refine2d_frame *fr, const float *lm, const uint16_t *point_lm,
                         const float *off, int n, int32_t *xy)
{
    const float *R = fr->R, s = fr->s;
    for (int i = 0; i < n; i++) {
        const float *o = off + 3 * i;
        const float cx = R[0] * o[0] + R[1] * o[1] + R[2] * o[2];
        const float cy = R[3] * o[0] + R[4] * o[1] + R[5] * o[2];
        const int k = point_lm[i];
        xy[2 * i] = fm__to_fixed_inline(lm[2 * k] + s * cx);
        xy[2 * i + 1] = fm__to_fixed_inline(lm[2 * k + 1] - s * cy);
    }
}

void fm__refine2d_move(const fm__refine2d_frame *fr, const float *d, int n, float *lm)
{
    const float s = fr->s, e1x = fr->e1x, e1y = fr->e1y;
    for (int k = 0; k < n; k++) {
        const float du = d[2 * k], dv = d[2 * k + 1];
        /* e2 = (-e1y, e1x) */
        lm[2 * k] += s * (du * e1x - dv * e1y);
        lm[2 * k + 1] += s * (du * e1y + dv * e1x);
    }
}

void fm__refine2d_to_frame(const fm__refine2d_frame *fr, const float *r, int n, float *d)
{
    const float inv = 1.0f / fr->s, e1x = fr->e1x, e1y = fr->e1y;
    for (int k = 0; k < n; k++) {
        const float rx = r[2 * k], ry = r[2 * k + 1];
        d[2 * k] = (rx * e1x + ry * e1y) * inv;
        d[2 * k + 1] = (-rx * e1y + ry * e1x) * inv;
    }
}
