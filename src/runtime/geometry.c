/* The geometry core shared by runtime and trainer; see geometry.h. */
#include "geometry.h"

#include <math.h>
#include <stddef.h>

void fm__quat_mul(const float a[4], const float b[4], float out[4])
{
    float w = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3];
    float x = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2];
    float y = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1];
    float z = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0];
    out[0] = w;
    out[1] = x;
    out[2] = y;
    out[3] = z;
}

void fm__quat_conj(const float q[4], float out[4])
{
    out[0] = q[0];
    out[1] = -q[1];
    out[2] = -q[2];
    out[3] = -q[3];
}

float fm__quat_normalize(float q[4])
{
    float n = sqrtf(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    if (!(n > 1e-20f)) { /* also catches NaN */
        q[0] = 1.0f;
        q[1] = q[2] = q[3] = 0.0f;
        return n;
    }
    float s = (q[0] < 0.0f ? -1.0f : 1.0f) / n;
    for (int i = 0; i < 4; i++)
        q[i] *= s;
    return n;
}

void fm__quat_from_axis_angle(const float axis[3], float angle_rad, float out[4])
{
    float n = sqrtf(axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]);
    if (!(n > 1e-20f)) {
        out[0] = 1.0f;
        out[1] = out[2] = out[3] = 0.0f;
        return;
    }
    float s = sinf(0.5f * angle_rad) / n;
    out[0] = cosf(0.5f * angle_rad);
    out[1] = axis[0] * s;
    out[2] = axis[1] * s;
    out[3] = axis[2] * s;
}

float fm__quat_angle(const float q[4])
{
    float v = sqrtf(q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    /* atan2 is accurate for small angles, where acos(w) is not. */
    return 2.0f * atan2f(v, fabsf(q[0]));
}

void fm__quat_to_mat(const float q[4], float m[9])
{
    float w = q[0], x = q[1], y = q[2], z = q[3];
    m[0] = 1.0f - 2.0f * (y * y + z * z);
    m[1] = 2.0f * (x * y - z * w);
    m[2] = 2.0f * (x * z + y * w);
    m[3] = 2.0f * (x * y + z * w);
    m[4] = 1.0f - 2.0f * (x * x + z * z);
    m[5] = 2.0f * (y * z - x * w);
    m[6] = 2.0f * (x * z - y * w);
    m[7] = 2.0f * (y * z + x * w);
    m[8] = 1.0f - 2.0f * (x * x + y * y);
}

void fm__mat_to_quat(const float m[9], float q[4])
{
    float tr = m[0] + m[4] + m[8];
    if (tr > 0.0f) {
        float s = 2.0f * sqrtf(1.0f + tr);
        q[0] = 0.25f * s;
        q[1] = (m[7] - m[5]) / s;
        q[2] = (m[2] - m[6]) / s;
        q[3] = (m[3] - m[1]) / s;
    } else if (m[0] > m[4] && m[0] > m[8]) {
        float s = 2.0f * sqrtf(1.0f + m[0] - m[4] - m[8]);
        q[0] = (m[7] - m[5]) / s;
        q[1] = 0.25f * s;
        q[2] = (m[1] + m[3]) / s;
        q[3] = (m[2] + m[6]) / s;
    } else if (m[4] > m[8]) {
        float s = 2.0f * sqrtf(1.0f + m[4] - m[0] - m[8]);
        q[0] = (m[2] - m[6]) / s;
        q[1] = (m[1] + m[3]) / s;
        q[2] = 0.25f * s;
        q[3] = (m[5] + m[7]) / s;
    } else {
        float s = 2.0f * sqrtf(1.0f + m[8] - m[0] - m[4]);
        q[0] = (m[3] - m[1]) / s;
        q[1] = (m[2] + m[6]) / s;
        q[2] = (m[5] + m[7]) / s;
        q[3] = 0.25f * s;
    }
    fm__quat_normalize(q);
}

void fm__quat_rotate(const float q[4], const float p[3], float out[3])
{
    /* p' = p + 2w (v x p) + 2 v x (v x p), with v the vector part of q. */
    float vx = q[1], vy = q[2], vz = q[3], w = q[0];
    float cx = vy * p[2] - vz * p[1];
    float cy = vz * p[0] - vx * p[2];
    float cz = vx * p[1] - vy * p[0];
    float ccx = vy * cz - vz * cy;
    float ccy = vz * cx - vx * cz;
    float ccz = vx * cy - vy * cx;
    float x = p[0] + 2.0f * (w * cx + ccx);
    float y = p[1] + 2.0f * (w * cy + ccy);
    float z = p[2] + 2.0f * (w * cz + ccz);
    out[0] = x;
    out[1] = y;
    out[2] = z;
}

void fm__rigid_apply(const fm__rigid *x, const float p[3], float out[3])
{
    fm__quat_rotate(x->rot, p, out);
    out[0] += x->trans[0];
    out[1] += x->trans[1];
    out[2] += x->trans[2];
}

void fm__rigid_compose(const fm__rigid *a, const fm__rigid *b, fm__rigid *out)
{
    /* a(b(p)) = Ra (Rb p + Tb) + Ta = (Ra Rb) p + (Ra Tb + Ta) */
    float t[3], q[4];
    fm__quat_rotate(a->rot, b->trans, t);
    fm__quat_mul(a->rot, b->rot, q);
    fm__quat_normalize(q);
    for (int i = 0; i < 4; i++)
        out->rot[i] = q[i];
    for (int i = 0; i < 3; i++)
        out->trans[i] = t[i] + a->trans[i];
}

void fm__rigid_invert(const fm__rigid *x, fm__rigid *out)
{
    /* x^-1(p) = R^T (p - T) = R^T p - R^T T */
    float qi[4], t[3];
    fm__quat_conj(x->rot, qi);
    fm__quat_rotate(qi, x->trans, t);
    for (int i = 0; i < 4; i++)
        out->rot[i] = qi[i];
    for (int i = 0; i < 3; i++)
        out->trans[i] = -t[i];
}

void fm__camera_init(fm__camera *cam, float focal, int width, int height)
{
    cam->focal = focal;
    cam->cx = 0.5f * (float)(width - 1);
    cam->cy = 0.5f * (float)(height - 1);
}

int fm__project(const fm__camera *cam, const float p[3], float uv[2])
{
    if (!(p[2] < -1e-6f))
        return 0;
    float s = cam->focal / -p[2];
    uv[0] = cam->cx + s * p[0];
    uv[1] = cam->cy - s * p[1];
    return 1;
}

void fm__blend_points(const float *b0, const float *deltas, int n_expr, int n_points,
                      const float *coef, float *out)
{
    int n = 3 * n_points;
    for (int i = 0; i < n; i++)
        out[i] = b0[i];
    for (int j = 0; j < n_expr; j++) {
        float c = coef[j];
        if (c == 0.0f)
            continue;
        const float *d = deltas + (size_t)j * (size_t)n;
        for (int i = 0; i < n; i++)
            out[i] += c * d[i];
    }
}

void fm__reconstruct_rotated(const float *b0, const float *deltas, int n_expr, int n_points,
                             const float *coef, const float rot[4], float *out)
{
    fm__blend_points(b0, deltas, n_expr, n_points, coef, out);
    float m[9];
    fm__quat_to_mat(rot, m);
    for (int k = 0; k < n_points; k++) {
        float *p = out + 3 * k;
        float x = p[0], y = p[1], z = p[2];
        p[0] = m[0] * x + m[1] * y + m[2] * z;
        p[1] = m[3] * x + m[4] * y + m[5] * z;
        p[2] = m[6] * x + m[7] * y + m[8] * z;
    }
}

float fm__face_size(const float *pts, int n)
{
    float s = 0;
    for (int a = 0; a < 3; a++) {
        float lo = pts[a], hi = pts[a];
        for (int k = 1; k < n; k++) {
            const float v = pts[3 * k + a];
            lo = v < lo ? v : lo;
            hi = v > hi ? v : hi;
        }
        s = hi - lo > s ? hi - lo : s;
    }
    return s;
}
