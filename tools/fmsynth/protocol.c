/*
 * protocol.c - the 60-shot setup protocol of fmsynth (docs/fmsynth.md).
 *
 * Following Cao et al. 2013 (the capture the paper builds on): first the
 * neutral face under a sweep of head rotations, which pins down identity,
 * focal length and the rigid pose without expression ambiguity; then the
 * standard expressions, each at three head angles, so that every blendshape
 * is seen with some depth parallax. Names are ARKit's (the procedural head,
 * ICT and Face Cap all use them).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "runtime/geometry.h"
#include "synth.h"

#define T1(a, wa) 1, {a}, {wa}
#define T2(a, wa, b, wb) 2, {a, b}, {wa, wb}
#define T3(a, wa, b, wb, c, wc) 3, {a, b, c}, {wa, wb, wc}
#define NOALT , 0, {NULL}, {0}

/* The 15 expressions (each shot at 3 head angles). */
typedef struct expr_def {
    const char *label;
    int n_terms;
    const char *names[SYN_MAX_TERMS];
    float weights[SYN_MAX_TERMS];
    int n_alt;
    const char *alt_names[SYN_MAX_TERMS];
    float alt_weights[SYN_MAX_TERMS];
} expr_def;

static const expr_def expressions[15] = {
    {"mouth_open", T1("jawOpen", 1.0f) NOALT},
    {"smile", T2("mouthSmile_L", 1.0f, "mouthSmile_R", 1.0f) NOALT},
    {"laugh", 5, {"mouthSmile_L", "mouthSmile_R", "jawOpen", "cheekSquint_L", "cheekSquint_R"},
     {0.8f, 0.8f, 0.5f, 0.5f, 0.5f} NOALT},
    {"kiss", T1("mouthPucker", 1.0f) NOALT},
    {"oo", T2("mouthFunnel", 1.0f, "jawOpen", 0.2f) NOALT},
    {"brows_up", T3("browInnerUp", 1.0f, "browOuterUp_L", 1.0f, "browOuterUp_R", 1.0f) NOALT},
    {"brows_down", T2("browDown_L", 1.0f, "browDown_R", 1.0f) NOALT},
    {"eyes_closed", T2("eyeBlink_L", 1.0f, "eyeBlink_R", 1.0f) NOALT},
    {"surprise", 6, {"eyeWide_L", "eyeWide_R", "browInnerUp", "browOuterUp_L", "browOuterUp_R", "jawOpen"},
     {1.0f, 1.0f, 0.8f, 0.8f, 0.8f, 0.6f} NOALT},
    {"sad", T3("mouthFrown_L", 1.0f, "mouthFrown_R", 1.0f, "browInnerUp", 0.6f) NOALT},
    {"ee", T3("mouthStretch_L", 1.0f, "mouthStretch_R", 1.0f, "jawOpen", 0.15f) NOALT},
    {"cheek_puff", T1("cheekPuff", 1.0f) NOALT},
    {"mouth_left", T2("mouthLeft", 1.0f, "jawLeft", 0.5f) NOALT},
    {"lips_in", T2("mouthRollLower", 1.0f, "mouthRollUpper", 1.0f),
     T2("mouthPress_L", 1.0f, "mouthPress_R", 1.0f)}, /* models without lip rolls */
    {"wink", T2("eyeBlink_L", 1.0f, "mouthSmile_L", 0.6f) NOALT},
};

/* The neutral rotation sweep: frontal, yaw, pitch, roll, two diagonals. */
static const float neutral_angles[15][3] = {
    {0, 0, 0},    {-30, 0, 0}, {-20, 0, 0}, {-10, 0, 0}, {10, 0, 0},
    {20, 0, 0},   {30, 0, 0},  {0, -20, 0}, {0, -10, 0}, {0, 10, 0},
    {0, 20, 0},   {0, 0, -15}, {0, 0, 15},  {20, -10, 0}, {-20, 10, 0},
};

/* The three head angles of the expression shots. */
static const float expr_angles[3][3] = {{0, 0, 0}, {-20, 5, -3}, {20, -5, 3}};

static syn_shot_def protocol[SYN_SETUP_SHOTS];
static int protocol_ready;

const syn_shot_def *syn_setup_protocol(void)
{
    if (protocol_ready)
        return protocol;
    for (int i = 0; i < 15; i++) {
        memset(&protocol[i], 0, sizeof protocol[i]);
        protocol[i].label = "neutral";
        protocol[i].yaw = neutral_angles[i][0];
        protocol[i].pitch = neutral_angles[i][1];
        protocol[i].roll = neutral_angles[i][2];
    }
    for (int a = 0; a < 3; a++)
        for (int e = 0; e < 15; e++) {
            syn_shot_def *d = &protocol[15 + a * 15 + e];
            d->label = expressions[e].label;
            d->yaw = expr_angles[a][0];
            d->pitch = expr_angles[a][1];
            d->roll = expr_angles[a][2];
            const expr_def *x = &expressions[e];
            d->n_terms = x->n_terms;
            d->n_alt = x->n_alt;
            for (int t = 0; t < SYN_MAX_TERMS; t++) {
                d->names[t] = x->names[t];
                d->weights[t] = x->weights[t];
                d->alt_names[t] = x->alt_names[t];
                d->alt_weights[t] = x->alt_weights[t];
            }
        }
    protocol_ready = 1;
    return protocol;
}

int syn_find_expr(const fmf_face *face, const char *name, int idx[2])
{
    idx[0] = fmf_face_find_expr(face, name);
    if (idx[0] >= 0)
        return 1;
    char side[FMF_NAME_MAX + 2];
    int n = 0;
    for (int s = 0; s < 2; s++) {
        snprintf(side, sizeof side, "%s_%c", name, s ? 'R' : 'L');
        int j = fmf_face_find_expr(face, side);
        if (j >= 0)
            idx[n++] = j;
    }
    return n;
}

/* Set the terms that exist in the model; returns how many weights were set. */
static int apply_terms(const fmf_face *face, int n_terms, const char *const *names,
                       const float *weights, float *w_ex)
{
    int n = 0;
    for (int t = 0; t < n_terms; t++) {
        int idx[2], m = syn_find_expr(face, names[t], idx);
        for (int i = 0; i < m; i++)
            if (w_ex[idx[i]] == 0.0f && weights[t] != 0.0f) {
                w_ex[idx[i]] = weights[t];
                n++;
            }
    }
    return n;
}

int syn_shot_weights(const fmf_face *face, const syn_shot_def *d, int fallback_index, float *w_ex)
{
    if (face->n_expr <= 0)
        return 0;
    memset(w_ex, 0, (size_t)face->n_expr * sizeof *w_ex);
    if (d->n_terms == 0)
        return 0;
    int n = apply_terms(face, d->n_terms, d->names, d->weights, w_ex);
    if (n == 0 && d->n_alt > 0)
        n = apply_terms(face, d->n_alt, d->alt_names, d->alt_weights, w_ex);
    if (n > 0)
        return n;
    /* The model's expressions no shot asks for. */
    const syn_shot_def *proto = syn_setup_protocol();
    int *named = calloc((size_t)face->n_expr, sizeof *named);
    int n_unused = 0, pick = -1;
    if (named) {
        for (int s = 0; s < SYN_SETUP_SHOTS; s++)
            for (int t = 0; t < proto[s].n_terms + proto[s].n_alt; t++) {
                const char *nm = t < proto[s].n_terms ? proto[s].names[t] : proto[s].alt_names[t - proto[s].n_terms];
                int idx[2], m = syn_find_expr(face, nm, idx);
                for (int i = 0; i < m; i++)
                    named[idx[i]] = 1;
            }
        for (int j = 0; j < face->n_expr; j++)
            n_unused += !named[j];
        int want = n_unused ? (fallback_index % n_unused + n_unused) % n_unused : -1;
        for (int j = 0, seen = 0; j < face->n_expr && pick < 0; j++)
            if (!named[j] && seen++ == want)
                pick = j;
        free(named);
    }
    if (pick < 0)
        pick = (fallback_index % face->n_expr + face->n_expr) % face->n_expr;
    w_ex[pick] = 1.0f;
    return 1;
}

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
