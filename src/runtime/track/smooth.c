/*
 * smooth.c - the tracker's temporal filter (smooth.h, docs/runtime.md
 * "Temporal filter").
 *
 * Each parameter p (every expression coefficient, the rotation, each
 * translation component) is an exponential average of the raw results
 *     x_t = x_{t-1} + w (raw_t - x_{t-1}),   w = 1 / (1 + tau),
 *     tau = strength / (1 + |v_t| / V0),
 * where v_t is the parameter's speed: the step raw_t - x_{t-1} converted to
 * pixels of landmark motion, averaged over frames (weight DW). At rest tau is
 * `strength` frames and the tracker's frame-to-frame noise is averaged away;
 * moving at v px/frame, an exponential average lags tau frames, that is
 * strength * v / (1 + v / V0) < strength * V0 pixels: the lag is bounded
 * whatever the speed, which is the One-Euro filter's point (its cutoff rises
 * linearly with the speed; here the time constant falls accordingly).
 *
 * Why pixels: the coefficients, radians and centimetres have no common
 * scale, and the noise that shows on an avatar (and that the jitter figures
 * measure) is landmark motion in the image. Converting every speed with the
 * model's own geometry (how far a unit of the parameter moves the landmarks,
 * at the current depth) gives one strength and one V0 for all of them.
 *
 * The rotation is filtered as a whole (one weight): the quaternion is
 * brought to the raw one's hemisphere (q and -q are one rotation), blended
 * linearly and renormalized, which for the small steps between frames is
 * the geodesic blend to first order; its speed is the rotation vector of
 * raw x^-1 (2 vec(raw x^-1), radians) times the landmarks' RMS radius.
 */
#include <float.h>
#include <math.h>
#include <string.h>

#include "../geometry.h"
#include "smooth.h"

void fm__smooth_init(fm__smooth *s, const float *b0, const float *deltas, int n_expr, int n_landmarks)
{
    memset(s, 0, sizeof *s);
    if (n_landmarks < 1)
        return;
    const double n = (double)n_landmarks;
    double cx = 0, cy = 0, r2 = 0;
    for (int k = 0; k < n_landmarks; k++) {
        const float *p = b0 + 3 * k;
        cx += p[0];
        cy += p[1];
        r2 += (double)p[0] * p[0] + (double)p[1] * p[1] + (double)p[2] * p[2];
    }
    cx /= n;
    cy /= n;
    double s2 = 0;
    for (int k = 0; k < n_landmarks; k++)
        s2 += (b0[3 * k] - cx) * (b0[3 * k] - cx) + (b0[3 * k + 1] - cy) * (b0[3 * k + 1] - cy);
    s->rot_cm = (float)sqrt(r2 / n);
    s->size_cm = (float)sqrt(s2 / n);
    for (int e = 0; e < n_expr && e < FM_MAX_EXPR; e++) {
        const float *d = deltas + (size_t)e * (size_t)n_landmarks * 3u;
        double m2 = 0;
        for (int k = 0; k < n_landmarks; k++)
            m2 += (double)d[3 * k] * d[3 * k] + (double)d[3 * k + 1] * d[3 * k + 1];
        s->expr_cm[e] = (float)sqrt(m2 / n);
    }
}

void fm__smooth_reset(fm__smooth *s)
{
    s->have = 0;
    s->have2d = 0;
}

static float weight(float strength, float speed)
{
    const float tau = strength / (1.0f + speed / FM__SMOOTH_V0);
    return 1.0f / (1.0f + tau);
}

/* Whether |f| is a finite float (NaN fails). */
static int finite_f(float f)
{
    return fabsf(f) <= FLT_MAX;
}

/* One scalar parameter: step in parameter units, px its pixels per unit.
 * A model whose finite geometry overflows in pixels (px infinite: a fuzzed
 * model, fixtures/fuzz/model/crash-smooth-*) would make the speed infinite
 * or NaN (0 x inf) and then the filtered value NaN: a speed, step or
 * average that is not finite counts as the fastest motion there is, so the
 * parameter follows the raw result (weight 1) and its average speed
 * restarts. Finite inputs take the same arithmetic as before, bit for bit. */
static float filter_scalar(float strength, float px, float raw, float *x, float *v)
{
    const float step = raw - *x;
    const float speed = step * px;
    if (!finite_f(step) || !finite_f(speed) || !finite_f(*v)) {
        *x = raw;
        *v = 0.0f;
        return 1.0f;
    }
    *v += FM__SMOOTH_DW * (speed - *v);
    const float w = weight(strength, fabsf(*v));
    *x += w * step;
    return w;
}

float fm__smooth_apply(fm__smooth *s, float strength, float focal, int n_expr, const float *raw,
                       float *out)
{
    const int ne = n_expr, dim = n_expr + 7;
    if (!s->have) {
        memcpy(s->x, raw, (size_t)dim * sizeof(float));
        memset(s->v, 0, sizeof s->v);
        s->have = 1;
        memcpy(out, raw, (size_t)dim * sizeof(float));
        return 1.0f;
    }
    /* pixels per centimetre at the face (the tracker keeps z < -1) */
    const float depth = raw[ne + 6] < -1.0f ? -raw[ne + 6] : 1.0f, px = focal / depth;
    float wsum = 0;
    for (int e = 0; e < ne; e++)
        wsum += filter_scalar(strength, s->expr_cm[e] * px, raw[e], s->x + e, s->v + e);

    /* rotation: raw in the state's hemisphere, then rel = raw x^-1 */
    float q[4], xc[4], rel[4], *xq = s->x + ne, *vq = s->v + ne;
    const float dot = raw[ne] * xq[0] + raw[ne + 1] * xq[1] + raw[ne + 2] * xq[2] + raw[ne + 3] * xq[3];
    for (int c = 0; c < 4; c++)
        q[c] = dot < 0 ? -raw[ne + c] : raw[ne + c];
    fm__quat_conj(xq, xc);
    fm__quat_mul(q, xc, rel); /* rel.w = |dot| >= 0 */
    const float rpx = s->rot_cm * px;
    for (int c = 0; c < 3; c++)
        vq[c] += FM__SMOOTH_DW * (2.0f * rel[1 + c] * rpx - vq[c]);
    const float rspeed = sqrtf(vq[0] * vq[0] + vq[1] * vq[1] + vq[2] * vq[2]);
    float wr = 1.0f; /* a speed that is not finite: as filter_scalar */
    if (finite_f(rspeed))
        wr = weight(strength, rspeed);
    else
        vq[0] = vq[1] = vq[2] = 0.0f;
    for (int c = 0; c < 4; c++)
        xq[c] += wr * (q[c] - xq[c]);
    fm__quat_normalize(xq);
    wsum += wr;

    /* translation: x and y move the face across the image, z scales it */
    const float tpx[3] = {px, px, s->size_cm * focal / (depth * depth)};
    for (int c = 0; c < 3; c++)
        wsum += filter_scalar(strength, tpx[c], raw[ne + 4 + c], s->x + ne + 4 + c, s->v + ne + 3 + c);
    memcpy(out, s->x, (size_t)dim * sizeof(float));
    return wsum / (float)(ne + 4);
}

void fm__smooth_moves(fm__smooth *s, float strength, float px, int n, const float *raw, float *out)
{
    if (!s->have2d) {
        memcpy(s->x2d, raw, (size_t)n * sizeof(float));
        memset(s->v2d, 0, (size_t)n * sizeof(float));
        s->have2d = 1;
        if (out != raw)
            memcpy(out, raw, (size_t)n * sizeof(float));
        return;
    }
    for (int i = 0; i < n; i++) {
        filter_scalar(strength, px, raw[i], s->x2d + i, s->v2d + i);
        out[i] = s->x2d[i];
    }
}
