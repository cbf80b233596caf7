/*
 * motion.c - the smooth, co-articulated motion of fmsynth videos.
 *
 * Every channel is built from a few primitives, all deterministic for a seed:
 *  - curve(): a sum of sinusoids with random frequencies in a band and random
 *    phases, unit variance (smooth "wandering");
 *  - speech: talking segments with ramps; inside them a syllable oscillator
 *    (3-5.5 Hz, its rate itself wandering) opens the jaw, and several lip
 *    shapes follow faster curves at the same time (co-articulation);
 *  - events: blinks, smiles, brow raises, frowns (and in "extreme" surprise,
 *    cheek puffs, jaw shifts) placed by a Poisson process, each with a
 *    raised-cosine envelope.
 * Many blendshapes are active at once, never one at a time.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "synth.h"

#define N_SINES 4
#define TWO_PI 6.283185307179586
#define SYN_SWEEP_YAW 25.0 /* degrees, the amplitude of the sweep motion */

typedef struct curve {
    double f[N_SINES], ph[N_SINES];
} curve;

static void curve_init(curve *c, fmr_rng *g, double fmin, double fmax)
{
    for (int i = 0; i < N_SINES; i++) {
        c->f[i] = fmin + (fmax - fmin) * fmr_rng_uniform(g);
        c->ph[i] = TWO_PI * fmr_rng_uniform(g);
    }
}

/* Unit variance: each sine has variance 1/2, N_SINES of them sum to 2. */
static double curve_at(const curve *c, double t)
{
    double v = 0;
    for (int i = 0; i < N_SINES; i++)
        v += sin(TWO_PI * c->f[i] * t + c->ph[i]);
    return v * sqrt(2.0 / N_SINES);
}

#define MAX_EVENTS 256

typedef struct events {
    int n;
    double t0[MAX_EVENTS], dur[MAX_EVENTS], amp[MAX_EVENTS], asym[MAX_EVENTS];
} events;

/* Poisson events with mean gap `gap` s, durations in [dmin, dmax], amplitude
 * in [amin, amax], left/right asymmetry in [-asym, asym]. */
static void events_init(events *e, fmr_rng *g, double t_end, double gap, double dmin, double dmax,
                        double amin, double amax, double asym)
{
    e->n = 0;
    double t = -log(1.0 - fmr_rng_uniform(g)) * gap * 0.5;
    while (t < t_end && e->n < MAX_EVENTS) {
        double d = dmin + (dmax - dmin) * fmr_rng_uniform(g);
        e->t0[e->n] = t;
        e->dur[e->n] = d;
        e->amp[e->n] = amin + (amax - amin) * fmr_rng_uniform(g);
        e->asym[e->n] = asym * (2 * fmr_rng_uniform(g) - 1);
        e->n++;
        t += d - log(1.0 - fmr_rng_uniform(g)) * gap;
    }
}

/* Envelope value (max over events) with raised-cosine attack/release of
 * `ramp` s (shortened for short events); *asym gets that event's asymmetry. */
static double events_at(const events *e, double t, double ramp, double *asym)
{
    double best = 0;
    if (asym)
        *asym = 0;
    for (int i = 0; i < e->n; i++) {
        double a = t - e->t0[i], d = e->dur[i];
        if (a < 0 || a > d)
            continue;
        double r = ramp < 0.5 * d ? ramp : 0.5 * d, env = 1;
        if (a < r)
            env = 0.5 - 0.5 * cos(M_PI * a / r);
        else if (a > d - r)
            env = 0.5 - 0.5 * cos(M_PI * (d - a) / r);
        env *= e->amp[i];
        if (env > best) {
            best = env;
            if (asym)
                *asym = e->asym[i];
        }
    }
    return best;
}

/* Named channels (-1 when the model lacks the expression). */
enum {
    C_JAW, C_LOWER_L, C_LOWER_R, C_UPPER_L, C_UPPER_R, C_FUNNEL, C_PUCKER, C_CLOSE, C_STRETCH_L,
    C_STRETCH_R, C_ROLL_LO, C_PRESS_L, C_PRESS_R, C_BLINK_L, C_BLINK_R, C_SQUINT_L, C_SQUINT_R,
    C_SMILE_L, C_SMILE_R, C_CHEEK_L, C_CHEEK_R, C_BROW_IN, C_BROW_OUT_L, C_BROW_OUT_R, C_BROW_DN_L,
    C_BROW_DN_R, C_FROWN_L, C_FROWN_R, C_WIDE_L, C_WIDE_R, C_PUFF, C_JAW_L, C_JAW_R, C_MOUTH_L,
    C_MOUTH_R, C_LOOK_IN_L, C_LOOK_OUT_L, C_LOOK_IN_R, C_LOOK_OUT_R, C_LOOK_UP_L, C_LOOK_UP_R,
    C_LOOK_DN_L, C_LOOK_DN_R, C_SNEER_L, C_SNEER_R, N_CHANNELS
};

static const char *const channel_names[N_CHANNELS] = {
    "jawOpen", "mouthLowerDown_L", "mouthLowerDown_R", "mouthUpperUp_L", "mouthUpperUp_R",
    "mouthFunnel", "mouthPucker", "mouthClose", "mouthStretch_L", "mouthStretch_R",
    "mouthRollLower", "mouthPress_L", "mouthPress_R", "eyeBlink_L", "eyeBlink_R", "eyeSquint_L",
    "eyeSquint_R", "mouthSmile_L", "mouthSmile_R", "cheekSquint_L", "cheekSquint_R", "browInnerUp",
    "browOuterUp_L", "browOuterUp_R", "browDown_L", "browDown_R", "mouthFrown_L", "mouthFrown_R",
    "eyeWide_L", "eyeWide_R", "cheekPuff", "jawLeft", "jawRight", "mouthLeft", "mouthRight",
    "eyeLookIn_L", "eyeLookOut_L", "eyeLookIn_R", "eyeLookOut_R", "eyeLookUp_L", "eyeLookUp_R",
    "eyeLookDown_L", "eyeLookDown_R", "noseSneer_L", "noseSneer_R"};

int syn_motion_parse(const char *name)
{
    if (!name)
        return -1;
    if (strcmp(name, "talk") == 0)
        return SYN_MOTION_TALK;
    if (strcmp(name, "free") == 0)
        return SYN_MOTION_FREE;
    if (strcmp(name, "extreme") == 0)
        return SYN_MOTION_EXTREME;
    if (strcmp(name, "sweep") == 0)
        return SYN_MOTION_SWEEP;
    return -1;
}

typedef struct style {
    double yaw, pitch, roll;   /* head angle amplitudes, degrees (1 sigma) */
    double yaw_max, pitch_max, roll_max; /* soft limits (tanh), degrees */
    double head_f;             /* highest head-motion frequency, Hz */
    double txy_frac;           /* lateral translation (1 sigma), fraction of the half view */
    double txy_max;            /* soft limit of the head centre, fraction of the half view */
    double z0, z_amp;          /* distance (cm) and its relative amplitude (1 sigma) */
    double jaw;                /* jaw amplitude while talking */
    double expr_gain;          /* scale of emotional events */
    double talk_frac;          /* share of time talking */
} style;

static const style styles[3] = {
    /* talk: a person at a desk talking to the camera */
    {8, 5, 3, 20, 12, 8, 0.35, 0.12, 0.3, 55, 0.04, 0.45, 0.7, 0.75},
    /* free: moving around, looking sideways */
    {20, 10, 7, 45, 25, 20, 0.5, 0.3, 0.6, 55, 0.1, 0.6, 0.9, 0.6},
    /* extreme: large poses, close and far, the head partly leaving the frame */
    {28, 15, 12, 65, 38, 32, 0.6, 0.45, 0.85, 50, 0.2, 0.8, 1.0, 0.5},
};

/* Smooth saturation: about v for small v, never beyond +-lim. */
static double soft(double v, double lim) { return lim * tanh(v / lim); }

static float clamp01(double v) { return v < 0 ? 0.0f : (v > 1 ? 1.0f : (float)v); }

void syn_video_motion(const fmf_face *face, syn_motion_kind kind, uint64_t seed, int n_frames,
                      double fps, int width, int height, float focal, float *x)
{
    const style *st = &styles[kind < 0 || kind > 2 ? 0 : kind]; /* sweep: talk's */
    int ne = face->n_expr, dim = ne + 7;
    int ch[N_CHANNELS][2], n_ch[N_CHANNELS];
    for (int c = 0; c < N_CHANNELS; c++)
        n_ch[c] = fmio_protocol_find_expr(face, channel_names[c], ch[c]);
    fmr_rng g;
    fmr_rng_seed(&g, seed ^ 0x5EED0F1Cull);
    double t_end = n_frames / fps + 1;

    curve head[6], lips[8], rate, accent, gaze[2], base[64];
    double hf = st->head_f;
    curve_init(&head[0], &g, 0.03, hf);
    curve_init(&head[1], &g, 0.03, hf);
    curve_init(&head[2], &g, 0.03, hf * 0.8);
    curve_init(&head[3], &g, 0.02, hf * 0.6);
    curve_init(&head[4], &g, 0.02, hf * 0.6);
    curve_init(&head[5], &g, 0.02, hf * 0.5);
    for (int i = 0; i < 8; i++)
        curve_init(&lips[i], &g, 0.6, 2.8);
    curve_init(&rate, &g, 0.1, 0.5);
    curve_init(&accent, &g, 0.3, 1.2);
    curve_init(&gaze[0], &g, 0.05, 0.6);
    curve_init(&gaze[1], &g, 0.05, 0.6);
    int nb = ne < 64 ? ne : 64;
    for (int j = 0; j < nb; j++)
        curve_init(&base[j], &g, 0.05, 0.4);

    /* Speech segments: alternating talk / pause. */
    events talk;
    double talk_gap = 1.2 * (1 - st->talk_frac) / st->talk_frac + 0.3;
    events_init(&talk, &g, t_end, talk_gap, 1.5, 5.0, 1, 1, 0);
    events blinks, smiles, brows, frowns, surprise, puff, shift;
    events_init(&blinks, &g, t_end, 3.2, 0.18, 0.32, 0.9, 1.0, 0.08);
    events_init(&smiles, &g, t_end, 4.5, 1.2, 4.0, 0.35 * st->expr_gain, 1.0 * st->expr_gain, 0.25);
    events_init(&brows, &g, t_end, 3.5, 0.5, 1.6, 0.3 * st->expr_gain, 0.9 * st->expr_gain, 0.2);
    events_init(&frowns, &g, t_end, 9.0, 1.0, 3.0, 0.3 * st->expr_gain, 0.8 * st->expr_gain, 0.2);
    int wild = kind == SYN_MOTION_EXTREME || kind == SYN_MOTION_FREE;
    events_init(&surprise, &g, wild ? t_end : 0, 8.0, 0.8, 2.0, 0.5, 1.0, 0.1);
    events_init(&puff, &g, kind == SYN_MOTION_EXTREME ? t_end : 0, 10.0, 0.8, 1.8, 0.5, 1.0, 0);
    events_init(&shift, &g, wild ? t_end : 0, 7.0, 0.6, 2.0, 0.4, 1.0, 1.0);

    double half_w = 0.5 * width / focal * st->z0, half_h = 0.5 * height / focal * st->z0;
    double phase = fmr_rng_uniform(&g) * TWO_PI;
    for (int f = 0; f < n_frames; f++) {
        double t = f / fps;
        float *xf = x + (size_t)f * (size_t)dim;
        double e[N_CHANNELS];
        memset(e, 0, sizeof e);
        /* speech */
        double speak = events_at(&talk, t, 0.15, NULL);
        double r = 4.2 + 0.8 * curve_at(&rate, t);
        phase += TWO_PI * (r < 2.5 ? 2.5 : r) / fps;
        double syl = pow(0.5 - 0.5 * cos(phase), 1.3);
        double acc = 0.65 + 0.35 * curve_at(&accent, t);
        double jaw = speak * st->jaw * syl * (acc < 0.2 ? 0.2 : acc);
        e[C_JAW] = jaw;
        e[C_LOWER_L] = e[C_LOWER_R] = speak * 0.5 * syl * (0.5 + 0.5 * curve_at(&lips[0], t));
        double l[8];
        for (int i = 0; i < 8; i++)
            l[i] = curve_at(&lips[i], t);
        /* lip shapes of speech stay moderate (soft limit 0.6) */
        e[C_UPPER_L] = e[C_UPPER_R] = speak * soft(0.25 * fmax(0, l[1]), 0.6);
        e[C_FUNNEL] = speak * soft(0.3 * fmax(0, l[2]), 0.6);
        e[C_PUCKER] = speak * soft(0.3 * fmax(0, l[3]), 0.6);
        e[C_STRETCH_L] = speak * soft(0.25 * fmax(0, l[4]), 0.6);
        e[C_STRETCH_R] = speak * soft(0.25 * fmax(0, l[4] + 0.2 * l[5]), 0.6);
        /* mouthClose closes the lips over an open jaw: never more than it */
        e[C_CLOSE] = fmin(jaw, speak * 0.3 * fmax(0, l[5]));
        e[C_ROLL_LO] = speak * 0.3 * fmax(0, l[6] - 0.5);
        e[C_PRESS_L] = e[C_PRESS_R] = speak * 0.3 * fmax(0, l[7] - 0.5) * (1 - syl);
        /* blinks */
        double as;
        double b = events_at(&blinks, t, 0.09, &as);
        e[C_BLINK_L] = b * (1 + as);
        e[C_BLINK_R] = b * (1 - as);
        /* smiles: mouth corners, cheeks, a little eye squint */
        double s = events_at(&smiles, t, 0.4, &as);
        e[C_SMILE_L] = s * (1 + as);
        e[C_SMILE_R] = s * (1 - as);
        e[C_CHEEK_L] = 0.5 * e[C_SMILE_L];
        e[C_CHEEK_R] = 0.5 * e[C_SMILE_R];
        e[C_SQUINT_L] = 0.3 * e[C_SMILE_L];
        e[C_SQUINT_R] = 0.3 * e[C_SMILE_R];
        e[C_FUNNEL] *= 1 - s;
        e[C_PUCKER] *= 1 - s;
        /* brow raises, stronger while speaking (emphasis) */
        double br = events_at(&brows, t, 0.25, &as) * (0.6 + 0.4 * speak);
        e[C_BROW_IN] = br;
        e[C_BROW_OUT_L] = br * (1 + as);
        e[C_BROW_OUT_R] = br * (1 - as);
        /* frowns */
        double fr = events_at(&frowns, t, 0.35, &as);
        e[C_BROW_DN_L] = fr * (1 + as);
        e[C_BROW_DN_R] = fr * (1 - as);
        e[C_FROWN_L] = 0.7 * fr * (1 + as);
        e[C_FROWN_R] = 0.7 * fr * (1 - as);
        e[C_SNEER_L] = e[C_SNEER_R] = 0.3 * fr;
        /* surprise: eyes wide, brows up, jaw drop */
        double su = events_at(&surprise, t, 0.2, NULL);
        e[C_WIDE_L] = e[C_WIDE_R] = su;
        e[C_BROW_IN] = fmax(e[C_BROW_IN], 0.8 * su);
        e[C_BROW_OUT_L] = fmax(e[C_BROW_OUT_L], 0.8 * su);
        e[C_BROW_OUT_R] = fmax(e[C_BROW_OUT_R], 0.8 * su);
        e[C_JAW] = fmax(e[C_JAW], 0.6 * su);
        e[C_BLINK_L] *= 1 - su;
        e[C_BLINK_R] *= 1 - su;
        e[C_PUFF] = events_at(&puff, t, 0.3, NULL);
        if (e[C_PUFF] > 0) {
            e[C_JAW] *= 1 - e[C_PUFF];
            e[C_LOWER_L] *= 1 - e[C_PUFF];
            e[C_LOWER_R] *= 1 - e[C_PUFF];
        }
        double sh = events_at(&shift, t, 0.3, &as);
        if (as >= 0) {
            e[C_JAW_L] = 0.6 * sh;
            e[C_MOUTH_L] = sh;
        } else {
            e[C_JAW_R] = 0.6 * sh;
            e[C_MOUTH_R] = sh;
        }
        /* gaze: both eyes together */
        double gx = 0.35 * curve_at(&gaze[0], t), gy = 0.25 * curve_at(&gaze[1], t);
        e[C_LOOK_OUT_L] = e[C_LOOK_IN_R] = fmax(0, gx);
        e[C_LOOK_IN_L] = e[C_LOOK_OUT_R] = fmax(0, -gx);
        e[C_LOOK_UP_L] = e[C_LOOK_UP_R] = fmax(0, gy);
        e[C_LOOK_DN_L] = e[C_LOOK_DN_R] = fmax(0, -gy);

        /* a small wandering baseline on every expression, then the channels */
        for (int j = 0; j < ne; j++)
            xf[j] = j < nb ? clamp01(0.04 * curve_at(&base[j], t) - 0.02) : 0.0f;
        for (int c = 0; c < N_CHANNELS; c++)
            for (int i = 0; i < n_ch[c]; i++)
                xf[ch[c][i]] = clamp01(xf[ch[c][i]] + e[c]);

        /* head: wandering angles plus speech nods */
        double nod = speak * 2.0 * sin(phase / 3.0) * (kind == SYN_MOTION_TALK ? 1 : 0.5);
        float yaw = (float)soft(st->yaw * curve_at(&head[0], t), st->yaw_max);
        if (kind == SYN_MOTION_SWEEP) /* one full period of a sine, 25 degrees each way */
            yaw = (float)(SYN_SWEEP_YAW * sin(TWO_PI * f / (n_frames > 1 ? n_frames - 1 : 1)));
        float pitch = (float)soft(st->pitch * curve_at(&head[1], t) + nod, st->pitch_max);
        float roll = (float)soft(st->roll * curve_at(&head[2], t), st->roll_max);
        syn_ypr_to_quat(yaw, pitch, roll, xf + ne);
        double tz = -st->z0 * (1 + soft(st->z_amp * curve_at(&head[5], t), 0.5));
        double sc = -tz / st->z0; /* lateral motion scales with the distance */
        xf[ne + 4] = (float)(half_w * sc * soft(st->txy_frac * curve_at(&head[3], t), st->txy_max));
        xf[ne + 5] = (float)(half_h * sc * soft(st->txy_frac * curve_at(&head[4], t), st->txy_max));
        xf[ne + 6] = (float)tz;
    }
}
