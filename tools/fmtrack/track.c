/* track.c - model loading and the per-frame tracking step (see track.h). */
#include "track.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "io/file.h"

#define FMTK_MAX_MODEL_BYTES ((size_t)1 << 31)

fm_status fmtk_open(fmtk_tracker *t, const char *model_path, const fm_tracker_config *cfg,
                    char *err, size_t err_size)
{
    memset(t, 0, sizeof *t);
    uint8_t *data = NULL;
    size_t size = 0, need = 0;
    fm_status st = fmio_read_file(model_path, FMTK_MAX_MODEL_BYTES, &data, &size, err, err_size);
    if (st)
        return st;
    st = fm_model_measure(data, size, &need);
    if (st == FM_OK && !(t->model_mem = malloc(need)))
        st = FM_E_NOMEM;
    if (st == FM_OK)
        st = fm_model_init(t->model_mem, need, data, size, &t->model);
    free(data);
    if (st == FM_OK)
        st = fm_model_info_get(t->model, &t->info);
    if (st) {
        snprintf(err, err_size, "%s: not a usable model: %s (%s)", model_path, fm_strerror(st),
                 fm_status_name(st));
        fmtk_close(t);
        return st;
    }
    st = fm_tracker_size(t->model, cfg, &need);
    if (st == FM_OK && !(t->tracker_mem = malloc(need)))
        st = FM_E_NOMEM;
    if (st == FM_OK && cfg && cfg->footprint && !(t->undo_mem = malloc(need)))
        st = FM_E_NOMEM;
    t->tracker_bytes = need;
    if (st == FM_OK)
        st = fm_tracker_init(t->tracker_mem, need, t->model, cfg, FM_VERSION_NUMBER, &t->tracker);
    if (st) {
        snprintf(err, err_size, "%s: cannot create a tracker: %s", model_path, fm_strerror(st));
        fmtk_close(t);
        return st;
    }
    for (int i = 0; i < t->info.n_expr && i < FM_MAX_EXPR; i++)
        t->expr_names[i] = fm_model_expr_name(t->model, i);
    t->last_motion.n_expr = t->info.n_expr;
    t->last_motion.rot[0] = 1;
    t->last_motion.trans[2] = -60;
    return FM_OK;
}

const char *const *fmtk_expr_names(const fmtk_tracker *t) { return t->expr_names; }

fm_status fmtk_open_detector(fmtk_tracker *t, const char *predictor, int redetect_every, char *err,
                             size_t err_size)
{
    fm_status st = fmd_open(predictor, &t->detector, err, err_size);
    if (st != FM_OK)
        return st;
    t->auto_detect = 1;
    t->redetect_every = redetect_every > 0 ? redetect_every : FMTK_REDETECT_DEFAULT;
    t->detect_wait = 0;
    return FM_OK;
}

int fmtk_searching(const fmtk_tracker *t) { return t->auto_detect && !t->started; }

void fmtk_close(fmtk_tracker *t)
{
    fmd_close(t->detector);
    t->detector = NULL;
    free(t->tracker_mem);
    free(t->model_mem);
    free(t->undo_mem);
    t->tracker_mem = t->model_mem = t->undo_mem = NULL;
    t->tracker = NULL;
    t->model = NULL;
}

int fmtk_bbox(const float *xy, int n, float box[4])
{
    float x0 = INFINITY, y0 = INFINITY, x1 = -INFINITY, y1 = -INFINITY;
    int c = 0;
    for (int i = 0; i < n; i++) {
        float x = xy[2 * i], y = xy[2 * i + 1];
        if (!isfinite(x) || !isfinite(y))
            continue;
        x0 = fminf(x0, x);
        x1 = fmaxf(x1, x);
        y0 = fminf(y0, y);
        y1 = fmaxf(y1, y);
        c++;
    }
    if (c < 2)
        return 0;
    box[0] = x0;
    box[1] = y0;
    box[2] = x1 - x0;
    box[3] = y1 - y0;
    return box[2] > 0 && box[3] > 0;
}

/* The detector's start on image (candidate 4): FM_E_ARG when it does not
 * run on this frame or finds no face; else the start's status, the face
 * kept in t->det_face for candidate 5 (the box of its points). */
static fm_status fmtk_start_detect(fmtk_tracker *t, const fm_image *image)
{
    fmd_face *face = &t->det_face;
    t->have_det_face = 0;
    if (!t->auto_detect || t->detect_wait > 0)
        return FM_E_ARG;
    t->detect_wait = t->redetect_every;
    t->n_detections++;
    char err[256];
    int found = 0;
    if (fmd_find(t->detector, image, FMD_UPSAMPLE_BELOW, face, &found, err, sizeof err) != FM_OK ||
        !found)
        return FM_E_ARG;
    t->have_det_face = 1;
    /* The 68 points are the model's own landmarks only in iBUG's layout. */
    if (fm_model_landmark_layout(t->model) != FM_LAYOUT_IBUG68 ||
        t->info.n_landmarks != FMD_N_POINTS)
        return FM_E_ARG;
    return fm_tracker_start_landmarks(t->tracker, image, face->pts, FMD_N_POINTS);
}

/* Start candidate i (in the order of track.h) on image; FM_E_ARG when it
 * does not apply. */
static fm_status fmtk_start_one(fmtk_tracker *t, const fm_image *image, int i)
{
    float box[4];
    int n = t->info.n_landmarks;
    switch (i) {
    case 0:
        return !t->ever_started && t->have_init_pts
                   ? fm_tracker_start_landmarks(t->tracker, image, t->init_pts, n)
                   : FM_E_ARG;
    case 1:
        return t->have_last ? fm_tracker_start_landmarks(t->tracker, image, t->last_xy, n)
                            : FM_E_ARG;
    case 2:
        return t->have_last ? fm_tracker_start_box(t->tracker, image, t->last_box[0],
                                                   t->last_box[1], t->last_box[2],
                                                   t->last_box[3])
                            : FM_E_ARG;
    case 3:
        return t->have_init_box ? fm_tracker_start_box(t->tracker, image, t->init_box[0],
                                                       t->init_box[1], t->init_box[2],
                                                       t->init_box[3])
                                : FM_E_ARG;
    case 4: return fmtk_start_detect(t, image);
    case 5:
        /* The box of the detector's points spans brow to chin and ear to
         * ear, as fm_tracker_start_box wants (the detector's own box is
         * tighter and higher). */
        if (!t->have_det_face || !fmtk_bbox(t->det_face.pts, FMD_N_POINTS, box))
            return FM_E_ARG;
        t->have_det_face = 0;
        return fm_tracker_start_box(t->tracker, image, box[0], box[1], box[2], box[3]);
    case 6:
        if (!t->auto_search || t->search_wait > 0)
            return FM_E_ARG;
        t->n_searches++;
        t->search_wait = FMTK_SEARCH_EVERY;
        return fm_tracker_start_search(t->tracker, image);
    default: return FM_E_ARG;
    }
}

static void fmtk_keep(fmtk_tracker *t, const fm_result *res)
{
    int n = res->n_landmarks < FM_MAX_LANDMARKS ? res->n_landmarks : FM_MAX_LANDMARKS;
    memcpy(t->last_xy, res->landmarks, sizeof(float) * 2 * (size_t)n);
    t->last_motion = res->motion;
    t->have_last = fmtk_bbox(res->landmarks, n, t->last_box);
}

int fmtk_frame(fmtk_tracker *t, const fm_image *image, fm_result *res)
{
    fm_status st = FM_E_NOT_STARTED;
    if (t->started) {
        st = fm_track(t->tracker, image, res);
        if (st == FM_OK && res->state == FM_STATE_TRACKED) {
            fmtk_keep(t, res);
            return 1;
        }
        t->started = 0;
    }
    /* Not started, or lost just now: a start counts only when the frame then
     * tracks, otherwise the next candidate is tried on the same frame. */
    int had_face = t->ever_started;
    if (t->search_wait > 0)
        t->search_wait--;
    if (t->detect_wait > 0)
        t->detect_wait--;
    for (int i = 0; i < 7; i++) {
        if (fmtk_start_one(t, image, i) != FM_OK)
            continue;
        st = fm_track(t->tracker, image, res);
        if (st == FM_OK && res->state == FM_STATE_TRACKED) {
            t->started = t->ever_started = 1;
            t->search_wait = 0;
            t->detect_wait = 0;
            t->n_reacquired += had_face;
            fmtk_keep(t, res);
            return 1;
        }
    }
    fm_reset(t->tracker);
    /* Lost (or never started): report the last estimate. */
    memset(res, 0, sizeof *res);
    res->motion = t->last_motion;
    res->n_landmarks = t->info.n_landmarks;
    if (t->have_last)
        memcpy(res->landmarks, t->last_xy, sizeof(float) * 2 * (size_t)res->n_landmarks);
    else
        for (int i = 0; i < 2 * res->n_landmarks; i++)
            res->landmarks[i] = NAN;
    res->state = FM_STATE_LOST;
    return 0;
}

int fmtk_next_crop(const fmtk_tracker *t, int w, int h, int box[4])
{
    int fp[4];
    if (!t->undo_mem || !t->started || fm_tracker_footprint(t->tracker, fp) != FM_OK)
        return 0;
    const int side = fp[2] - fp[0] > fp[3] - fp[1] ? fp[2] - fp[0] : fp[3] - fp[1];
    const int m = FMTK_CROP_MARGIN_PX + (int)(FMTK_CROP_MARGIN_FRAC * (float)side);
    box[0] = fp[0] - m > 0 ? fp[0] - m : 0;
    box[1] = fp[1] - m > 0 ? fp[1] - m : 0;
    box[2] = fp[2] + m < w - 1 ? fp[2] + m : w - 1;
    box[3] = fp[3] + m < h - 1 ? fp[3] + m : h - 1;
    return 1;
}

int fmtk_frame_crop(fmtk_tracker *t, const fm_image *image, const int valid[4], fm_result *res)
{
    if (!t->undo_mem || !t->started)
        return -1;
    memcpy(t->undo_mem, t->tracker_mem, t->tracker_bytes);
    int fp[4];
    fm_status st = fm_track(t->tracker, image, res);
    if (st == FM_OK && res->state == FM_STATE_TRACKED &&
        fm_tracker_footprint(t->tracker, fp) == FM_OK && fp[0] >= valid[0] &&
        fp[1] >= valid[1] && fp[2] <= valid[2] && fp[3] <= valid[3]) {
        fmtk_keep(t, res);
        t->n_cropped++;
        return 1;
    }
    /* a loss too: the starts that follow read anywhere */
    memcpy(t->tracker_mem, t->undo_mem, t->tracker_bytes);
    t->n_refills++;
    return -1;
}
