/*
 * protocol.c - fmsynth's helpers around the setup protocol (the shot list
 * itself is tools/io/protocol.h, shared with fmsetup capture): head angles
 * as quaternions, identity weights, the mixed backgrounds.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "runtime/geometry.h"
#include "synth.h"

void syn_ypr_to_quat(float yaw, float pitch, float roll, float q[4])
{
    const float d2r = 3.14159265358979f / 180.0f;
    static const float ax_y[3] = {0, 1, 0}, ax_x[3] = {1, 0, 0}, ax_z[3] = {0, 0, 1};
    float qy[4], qx[4], qz[4], t[4];
    fm__quat_from_axis_angle(ax_y, yaw * d2r, qy);
    fm__quat_from_axis_angle(ax_x, pitch * d2r, qx);
    fm__quat_from_axis_angle(ax_z, roll * d2r, qz);
    fm__quat_mul(qy, qx, t);
    fm__quat_mul(t, qz, q);
    fm__quat_normalize(q);
}

void syn_identity(const fmf_face *face, int random, uint64_t seed, float *w_id)
{
    if (face->n_id <= 0)
        return;
    memset(w_id, 0, (size_t)face->n_id * sizeof *w_id);
    if (!random)
        return;
    fmr_rng g;
    fmr_rng_seed(&g, seed ^ 0x1D1D1Dull);
    for (int i = 0; i < face->n_id; i++) {
        float s = face->id_sigma ? face->id_sigma[i] : 1.0f;
        float v = (float)fmr_rng_normal(&g);
        if (v > 2.5f)
            v = 2.5f;
        if (v < -2.5f)
            v = -2.5f;
        w_id[i] = v * s;
    }
}

fmr_background_kind syn_mixed_background(uint64_t seed, int row, uint32_t *bg_seed)
{
    fmr_rng g;
    fmr_rng_seed(&g, seed ^ 0xBA5E0000ull);
    int offset = (int)(fmr_rng_u64(&g) % 3u);
    fmr_rng_seed(&g, (seed ^ 0xBA5E0000ull) * 1000003ull + (uint64_t)row + 1u);
    *bg_seed = 0x80000000u | (uint32_t)(fmr_rng_u64(&g) >> 33);
    return (fmr_background_kind)((row + offset) % 3);
}
