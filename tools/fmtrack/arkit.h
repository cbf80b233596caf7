/*
 * arkit.h - mapping a model's expression names to Apple ARKit's 52
 * blendshape names (the names VMC "perfect sync" receivers expect).
 *
 * Accepted model names (compared case-insensitively):
 *  - ARKit names themselves (eyeBlinkLeft, jawOpen, ...);
 *  - ICT FaceKit / Face Cap / libfm procedural names: ARKit with Left/Right
 *    written _L/_R (eyeBlink_L -> eyeBlinkLeft). A side-split name whose
 *    base is a sideless ARKit name feeds that name with the mean of both
 *    sides (ICT's browInnerUp_L/_R -> browInnerUp, cheekPuff_L/_R ->
 *    cheekPuff);
 *  - Faceshift / FaceWarehouse-style FACS names (EyeBlink_L, BrowsU_C,
 *    LipsPucker, JawFwd, Puff, Sneer, ...), by the table in arkit.c. A name
 *    without an ARKit counterpart (JawChew, LipsUpperOpen, LipsLowerOpen, and
 *    anything not recognised) is unmapped and not sent.
 */
#ifndef FM_TRACK_ARKIT_H
#define FM_TRACK_ARKIT_H

#define FMK_N_ARKIT 52
#define FMK_MAX_SRC 4

/* ARKit's 52 names, in Apple's ARFaceAnchor.BlendShapeLocation order. */
extern const char *const fmk_arkit_names[FMK_N_ARKIT];

typedef struct fmk_map {
    int n_src[FMK_N_ARKIT];            /* 0: this ARKit name is not driven */
    int src[FMK_N_ARKIT][FMK_MAX_SRC]; /* model expression indices, averaged */
    int n_mapped;                      /* ARKit names with n_src > 0 */
} fmk_map;

/* Build the map from n model expression names. Returns n_mapped. */
int fmk_map_build(fmk_map *m, const char *const *names, int n);

/*
 * Apply the map to one frame's coefficients: writes the mapped ARKit names
 * (in ARKit order) and their values (clamped to [0, 1]) into out_names /
 * out_values (capacity FMK_N_ARKIT). Returns the count written.
 */
int fmk_map_apply(const fmk_map *m, const float *expr, const char **out_names, float *out_values);

/* The ARKit indices one model name drives (at most 2, e.g. Faceshift's
 * Sneer -> noseSneerLeft and noseSneerRight) into targets; returns the count
 * (0: unmapped). Exposed for tests. */
int fmk_lookup(const char *name, int targets[2]);

#endif /* FM_TRACK_ARKIT_H */
