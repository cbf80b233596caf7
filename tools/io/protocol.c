/*
 * protocol.c - the 60-shot setup protocol (protocol.h).
 *
 * Following Cao et al. 2013 (the capture the paper builds on): first the
 * neutral face under a sweep of head rotations, which pins down identity,
 * focal length and the rigid pose without expression ambiguity; then the
 * standard expressions, each at three head angles, so that every blendshape
 * is seen with some depth parallax. Names are ARKit's (the procedural head,
 * ICT and Face Cap all use them).
 */
#include "protocol.h"

#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define T1(a, wa) 1, {a}, {wa}
#define T2(a, wa, b, wb) 2, {a, b}, {wa, wb}
#define T3(a, wa, b, wb, c, wc) 3, {a, b, c}, {wa, wb, wc}
#define NOALT , 0, {NULL}, {0}

/* The 15 expressions (each shot at 3 head angles, set when the list is
 * built); the instruction here is the expression's alone, said to the
 * person (left and right are theirs). */
#define X(label, instruction) label, instruction, 0, 0, 0
static const fmio_protocol_shot expressions[15] = {
    {X("mouth_open", "open your mouth wide"), T1("jawOpen", 1.0f) NOALT},
    {X("smile", "smile broadly with your lips closed"), T2("mouthSmile_L", 1.0f, "mouthSmile_R", 1.0f) NOALT},
    {X("laugh", "laugh: a big smile with the mouth open and the cheeks raised"), 5,
     {"mouthSmile_L", "mouthSmile_R", "jawOpen", "cheekSquint_L", "cheekSquint_R"},
     {0.8f, 0.8f, 0.5f, 0.5f, 0.5f} NOALT},
    {X("kiss", "pucker your lips as for a kiss"), T1("mouthPucker", 1.0f) NOALT},
    {X("oo", "say 'oo': round the lips, the jaw a little open"), T2("mouthFunnel", 1.0f, "jawOpen", 0.2f) NOALT},
    {X("brows_up", "raise both eyebrows as high as you can"),
     T3("browInnerUp", 1.0f, "browOuterUp_L", 1.0f, "browOuterUp_R", 1.0f) NOALT},
    {X("brows_down", "frown: pull both eyebrows down"), T2("browDown_L", 1.0f, "browDown_R", 1.0f) NOALT},
    {X("eyes_closed", "close both eyes gently"), T2("eyeBlink_L", 1.0f, "eyeBlink_R", 1.0f) NOALT},
    {X("surprise", "look surprised: eyes wide, eyebrows up, mouth open"), 6,
     {"eyeWide_L", "eyeWide_R", "browInnerUp", "browOuterUp_L", "browOuterUp_R", "jawOpen"},
     {1.0f, 1.0f, 0.8f, 0.8f, 0.8f, 0.6f} NOALT},
    {X("sad", "look sad: the mouth corners down, the inner eyebrows up"),
     T3("mouthFrown_L", 1.0f, "mouthFrown_R", 1.0f, "browInnerUp", 0.6f) NOALT},
    {X("ee", "say 'ee': stretch the lips sideways, the jaw nearly closed"),
     T3("mouthStretch_L", 1.0f, "mouthStretch_R", 1.0f, "jawOpen", 0.15f) NOALT},
    {X("cheek_puff", "puff out both cheeks with your mouth closed"), T1("cheekPuff", 1.0f) NOALT},
    {X("mouth_left", "push your mouth and jaw to your left"), T2("mouthLeft", 1.0f, "jawLeft", 0.5f) NOALT},
    {X("lips_in", "press your lips together and roll them in over your teeth"),
     T2("mouthRollLower", 1.0f, "mouthRollUpper", 1.0f),
     T2("mouthPress_L", 1.0f, "mouthPress_R", 1.0f)}, /* models without lip rolls */
    {X("wink", "wink: close your left eye and half-smile on that side"),
     T2("eyeBlink_L", 1.0f, "mouthSmile_L", 0.6f) NOALT},
};

/* The neutral rotation sweep: frontal, yaw, pitch, roll, two diagonals. */
static const float neutral_angles[15][3] = {
    {0, 0, 0},    {-30, 0, 0}, {-20, 0, 0}, {-10, 0, 0}, {10, 0, 0},
    {20, 0, 0},   {30, 0, 0},  {0, -20, 0}, {0, -10, 0}, {0, 10, 0},
    {0, 20, 0},   {0, 0, -15}, {0, 0, 15},  {20, -10, 0}, {-20, 10, 0},
};

/* The three head angles of the expression shots. */
static const float expr_angles[3][3] = {{0, 0, 0}, {-20, 5, -3}, {20, -5, 3}};

static fmio_protocol_shot protocol[FMIO_PROTOCOL_SHOTS];
static char instructions[FMIO_PROTOCOL_SHOTS][320];
static pthread_once_t protocol_once = PTHREAD_ONCE_INIT;

/* The head pose in words, from the person's point of view (motion_csv.h:
 * yaw > 0 turns the face toward image right, the subject's left; pitch > 0
 * looks down; roll > 0 tilts toward the subject's right shoulder). */
static void pose_words(float yaw, float pitch, float roll, char *out, size_t n)
{
    char part[3][64];
    int k = 0;
    if (yaw != 0)
        snprintf(part[k++], sizeof part[0], "turn your head about %.0f degrees to your %s",
                 (double)(yaw > 0 ? yaw : -yaw), yaw > 0 ? "left" : "right");
    if (pitch != 0)
        snprintf(part[k++], sizeof part[0], "%s about %.0f degrees",
                 pitch > 0 ? "tip your chin down" : "tip your chin up",
                 (double)(pitch > 0 ? pitch : -pitch));
    if (roll != 0)
        snprintf(part[k++], sizeof part[0], "tilt your head about %.0f degrees toward your %s shoulder",
                 (double)(roll > 0 ? roll : -roll), roll > 0 ? "right" : "left");
    if (k == 0)
        snprintf(out, n, "look straight into the camera");
    else if (k == 1)
        snprintf(out, n, "%s", part[0]);
    else if (k == 2)
        snprintf(out, n, "%s and %s", part[0], part[1]);
    else
        snprintf(out, n, "%s, %s and %s", part[0], part[1], part[2]);
}

static void build_protocol(void)
{
    char pose[224];
    for (int i = 0; i < 15; i++) {
        fmio_protocol_shot *d = &protocol[i];
        memset(d, 0, sizeof *d);
        d->label = "neutral";
        d->yaw = neutral_angles[i][0];
        d->pitch = neutral_angles[i][1];
        d->roll = neutral_angles[i][2];
        pose_words(d->yaw, d->pitch, d->roll, pose, sizeof pose);
        snprintf(instructions[i], sizeof instructions[i], "Relaxed, neutral face; %s.", pose);
        d->instruction = instructions[i];
    }
    for (int a = 0; a < 3; a++)
        for (int e = 0; e < 15; e++) {
            int s = 15 + a * 15 + e;
            fmio_protocol_shot *d = &protocol[s];
            const fmio_protocol_shot *x = &expressions[e];
            *d = *x;
            d->yaw = expr_angles[a][0];
            d->pitch = expr_angles[a][1];
            d->roll = expr_angles[a][2];
            if (a == 0)
                snprintf(pose, sizeof pose, "look straight into the camera");
            else
                pose_words(d->yaw, d->pitch, d->roll, pose, sizeof pose);
            snprintf(instructions[s], sizeof instructions[s], "%c%s; %s.",
                     x->instruction[0] - 'a' + 'A', x->instruction + 1, pose);
            d->instruction = instructions[s];
        }
}

const fmio_protocol_shot *fmio_protocol(void)
{
    pthread_once(&protocol_once, build_protocol);
    return protocol;
}

int fmio_protocol_fallback(int shot)
{
    return shot < 15 ? shot : 7 * ((shot - 15) / 15) + (shot - 15) % 15;
}

int fmio_protocol_find_expr(const fmf_face *face, const char *name, int idx[2])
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
        int idx[2], m = fmio_protocol_find_expr(face, names[t], idx);
        for (int i = 0; i < m; i++)
            if (w_ex[idx[i]] == 0.0f && weights[t] != 0.0f) {
                w_ex[idx[i]] = weights[t];
                n++;
            }
    }
    return n;
}

int fmio_protocol_weights(const fmf_face *face, const fmio_protocol_shot *d, int fallback_index,
                          float *w_ex)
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
    const fmio_protocol_shot *proto = fmio_protocol();
    int *named = calloc((size_t)face->n_expr, sizeof *named);
    int n_unused = 0, pick = -1;
    if (named) {
        for (int s = 0; s < FMIO_PROTOCOL_SHOTS; s++)
            for (int t = 0; t < proto[s].n_terms + proto[s].n_alt; t++) {
                const char *nm = t < proto[s].n_terms ? proto[s].names[t]
                                                      : proto[s].alt_names[t - proto[s].n_terms];
                int idx[2], m = fmio_protocol_find_expr(face, nm, idx);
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
