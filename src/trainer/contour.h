/*
 * contour.h - the candidate surface points of silhouette (contour) landmarks
 * for model.bin's optional contour section (docs/model-format.md,
 * docs/runtime.md "Silhouette landmarks").
 */
#ifndef FM_TRAINER_CONTOUR_H
#define FM_TRAINER_CONTOUR_H

#include "face.h"
#include "fit.h"
#include "model.h"

#define FMT_CONTOUR_CAND 12       /* default candidates per landmark */
#define FMT_CONTOUR_FRONT_DEG 30  /* candidates from this far toward the face front ... */
#define FMT_CONTOUR_BACK_DEG 40   /* ... to this far toward the back of the jaw */
#define FMT_CONTOUR_MARGIN_DEG 3  /* beyond the azimuths the fit slid the landmark to */
#define FMT_CONTOUR_RIDGE_DEG 4   /* yaw spread at which the data and the prior slope weigh equal */

/*
 * For every landmark of face flagged `silhouette` (except those within 15 %
 * of the face width of the midline, whose horizontal section is not a side
 * contour), n_cand points on the fitted user's neutral surface along the
 * horizontal section through the landmark's rest point: the outermost mesh
 * crossing of rays from a vertical axis behind the face (x = mean landmark
 * x, z = mean landmark z - half the landmark width) at azimuths from
 * front_deg toward the front to back_deg toward the back of the landmark's
 * own azimuth. Each candidate is stored as the user's blendshapes at that
 * point (fit->B0 and fit->deltas interpolated), so it follows expressions.
 * A ray that meets no triangle takes the landmark's own point. Fills
 * m->n_contour, n_cand, contour_landmark, cand_b0, cand_deltas (n_contour 0
 * when the face has no mesh or no silhouette landmark). FM_OK, FM_E_ARG or
 * FM_E_NOMEM.
 */
fm_status fmt_contour_build(const fmf_face *face, const fmt_fit_result *fit, int n_cand,
                            float front_deg, float back_deg, fmt_model *m);

#endif /* FM_TRAINER_CONTOUR_H */
