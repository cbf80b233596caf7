/*
 * contour.h - the candidate surface points of silhouette (contour) landmarks
 * for model.bin's optional contour section (docs/model-format.md,
 * docs/runtime.md "Silhouette landmarks").
 */
#ifndef FM_TRAINER_CONTOUR_H
#define FM_TRAINER_CONTOUR_H

#include "face/face.h"
#include "fit.h"
#include "model.h"

#define FMT_CONTOUR_CAND 12       /* default candidates per landmark */
#define FMT_CONTOUR_FRONT_DEG 30  /* candidates from this far toward the face front ... */
#define FMT_CONTOUR_BACK_DEG 40   /* ... to this far toward the back of the jaw */
#define FMT_CONTOUR_BAND_DEG 3.0  /* least yaw bandwidth of the kernel mean of the fit's slides (docs/runtime.md) */

/*
 * The contour section of model.bin for the landmarks of face flagged
 * `silhouette`, n_cand candidate points each, stored as the user's
 * blendshapes there (fit->B0 and fit->deltas interpolated), so they follow
 * expressions.
 *
 * With the fit's slides (fit->shot_lm and fit->x, what fmtrain has): every
 * silhouette landmark, rule FM_CONTOUR_YAW_MAP. The setup shots' camera yaws
 * (the camera seen from the head, as the runtime) span [y_min, y_max];
 * candidate j is the mean of the points the fit slid the landmark to, each
 * shot weighted by a Gaussian of its yaw's distance from the knot y_min +
 * j (y_max - y_min) / (n_cand - 1), of sigma the knot spacing (at least
 * FMT_CONTOUR_BAND_DEG); the map is c1 = (n_cand - 1) / (y_max - y_min),
 * c0 = -c1 y_min (all zero when the yaws do not vary), so the runtime gives,
 * at a setup shot's yaw, what the fit slid the landmark to there and the
 * regressor was trained on. A landmark the fit never slid keeps its point.
 *
 * Without them (FM_CONTOUR_OUTERMOST, the textbook rule): for every silhouette
 * landmark off the midline (farther than 15 % of the face width), points on
 * the fitted neutral along the horizontal section through its rest point:
 * the outermost mesh crossing of rays from a vertical axis behind the face
 * (x = mean landmark x, z = mean landmark z - half the landmark width) at
 * azimuths from front_deg toward the front to back_deg toward the back of the
 * landmark's own azimuth; a ray that meets no triangle takes the landmark's
 * own point.
 *
 * Fills m->n_contour, n_cand, contour_landmark, contour_map, contour_rule,
 * cand_b0, cand_deltas (n_contour 0 when the face has no mesh or no
 * silhouette landmark). FM_OK, FM_E_ARG or FM_E_NOMEM.
 */
fm_status fmt_contour_build(const fmf_face *face, const fmt_fit_result *fit, int n_cand,
                            float front_deg, float back_deg, fmt_model *m);

#endif /* FM_TRAINER_CONTOUR_H */
