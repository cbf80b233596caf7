/* arkit.c - model expression names -> ARKit's 52 (see arkit.h). */
#include "arkit.h"

#include <ctype.h>
#include <stddef.h>
#include <string.h>
#include <strings.h>

const char *const fmk_arkit_names[FMK_N_ARKIT] = {
    "eyeBlinkLeft",     "eyeLookDownLeft",   "eyeLookInLeft",     "eyeLookOutLeft",
    "eyeLookUpLeft",    "eyeSquintLeft",     "eyeWideLeft",       "eyeBlinkRight",
    "eyeLookDownRight", "eyeLookInRight",    "eyeLookOutRight",   "eyeLookUpRight",
    "eyeSquintRight",   "eyeWideRight",      "jawForward",        "jawLeft",
    "jawRight",         "jawOpen",           "mouthClose",        "mouthFunnel",
    "mouthPucker",      "mouthLeft",         "mouthRight",        "mouthSmileLeft",
    "mouthSmileRight",  "mouthFrownLeft",    "mouthFrownRight",   "mouthDimpleLeft",
    "mouthDimpleRight", "mouthStretchLeft",  "mouthStretchRight", "mouthRollLower",
    "mouthRollUpper",   "mouthShrugLower",   "mouthShrugUpper",   "mouthPressLeft",
    "mouthPressRight",  "mouthLowerDownLeft", "mouthLowerDownRight", "mouthUpperUpLeft",
    "mouthUpperUpRight", "browDownLeft",     "browDownRight",     "browInnerUp",
    "browOuterUpLeft",  "browOuterUpRight",  "cheekPuff",         "cheekSquintLeft",
    "cheekSquintRight", "noseSneerLeft",     "noseSneerRight",    "tongueOut",
};

/* Faceshift-style FACS names (the 46-48 blendshape sets FaceWarehouse-era
 * rigs use). Sided entries give the _L name; _R is derived. "" = none. */
static const struct {
    const char *name;
    const char *arkit;
    const char *arkit2;
} fmk_fs_table[] = {
    {"EyeDown_L", "eyeLookDownLeft", ""},     {"EyeDown_R", "eyeLookDownRight", ""},
    {"EyeIn_L", "eyeLookInLeft", ""},         {"EyeIn_R", "eyeLookInRight", ""},
    {"EyeOut_L", "eyeLookOutLeft", ""},       {"EyeOut_R", "eyeLookOutRight", ""},
    {"EyeUp_L", "eyeLookUpLeft", ""},         {"EyeUp_R", "eyeLookUpRight", ""},
    {"EyeOpen_L", "eyeWideLeft", ""},         {"EyeOpen_R", "eyeWideRight", ""},
    {"BrowsD_L", "browDownLeft", ""},         {"BrowsD_R", "browDownRight", ""},
    {"BrowsU_L", "browOuterUpLeft", ""},      {"BrowsU_R", "browOuterUpRight", ""},
    {"BrowsU_C", "browInnerUp", ""},          {"JawFwd", "jawForward", ""},
    {"LipsStretch_L", "mouthStretchLeft", ""}, {"LipsStretch_R", "mouthStretchRight", ""},
    {"LipsUpperClose", "mouthRollUpper", ""}, {"LipsLowerClose", "mouthRollLower", ""},
    {"LipsUpperUp", "mouthUpperUpLeft", "mouthUpperUpRight"},
    {"LipsLowerDown", "mouthLowerDownLeft", "mouthLowerDownRight"},
    {"LipsFunnel", "mouthFunnel", ""},        {"LipsPucker", "mouthPucker", ""},
    {"ChinLowerRaise", "mouthShrugLower", ""}, {"ChinUpperRaise", "mouthShrugUpper", ""},
    {"Sneer", "noseSneerLeft", "noseSneerRight"},
    {"Puff", "cheekPuff", ""},
};

static int fmk_find(const char *name)
{
    for (int i = 0; i < FMK_N_ARKIT; i++)
        if (strcasecmp(name, fmk_arkit_names[i]) == 0)
            return i;
    return -1;
}

int fmk_lookup(const char *name, int targets[2])
{
    int k = fmk_find(name);
    if (k >= 0) {
        targets[0] = k;
        return 1;
    }
    size_t n = strlen(name);
    if (n >= 3 && n < 60 && (name[n - 2] == '_' || name[n - 2] == '.') &&
        (toupper((unsigned char)name[n - 1]) == 'L' || toupper((unsigned char)name[n - 1]) == 'R')) {
        char buf[72];
        memcpy(buf, name, n - 2);
        strcpy(buf + n - 2, toupper((unsigned char)name[n - 1]) == 'L' ? "Left" : "Right");
        k = fmk_find(buf);
        if (k < 0) { /* one side of a sideless shape: browInnerUp_L -> browInnerUp */
            buf[n - 2] = 0;
            k = fmk_find(buf);
        }
        if (k >= 0) {
            targets[0] = k;
            return 1;
        }
    }
    for (size_t i = 0; i < sizeof fmk_fs_table / sizeof fmk_fs_table[0]; i++) {
        if (strcasecmp(name, fmk_fs_table[i].name) != 0)
            continue;
        int c = 0;
        targets[c++] = fmk_find(fmk_fs_table[i].arkit);
        if (fmk_fs_table[i].arkit2[0])
            targets[c++] = fmk_find(fmk_fs_table[i].arkit2);
        return c;
    }
    return 0;
}

int fmk_map_build(fmk_map *m, const char *const *names, int n)
{
    memset(m, 0, sizeof *m);
    for (int i = 0; i < n; i++) {
        int t[2];
        int c = fmk_lookup(names[i], t);
        for (int j = 0; j < c; j++)
            if (m->n_src[t[j]] < FMK_MAX_SRC)
                m->src[t[j]][m->n_src[t[j]]++] = i;
    }
    for (int k = 0; k < FMK_N_ARKIT; k++)
        m->n_mapped += m->n_src[k] > 0;
    return m->n_mapped;
}

int fmk_map_apply(const fmk_map *m, const float *expr, const char **out_names, float *out_values)
{
    int c = 0;
    for (int k = 0; k < FMK_N_ARKIT; k++) {
        if (!m->n_src[k])
            continue;
        float s = 0;
        for (int j = 0; j < m->n_src[k]; j++)
            s += expr[m->src[k][j]];
        s /= (float)m->n_src[k];
        out_names[c] = fmk_arkit_names[k];
        out_values[c] = s < 0 ? 0 : s > 1 ? 1 : s;
        c++;
    }
    return c;
}
