/*
 * track.h - fmtrack's use of the runtime: load model.bin, own one tracker,
 * and turn every frame into a result, starting and re-acquiring the face as
 * needed (the one place fmtrack calls fm_track).
 *
 * Starting: the first frame from --init-pts landmarks, else --init-box.
 * After a loss, each following frame tries, in order: the last tracked
 * landmarks (rigid fit), their bounding box, then the --init-box (or the
 * box of the --init-pts), until one start tracks again: a start counts
 * only when fm_track then reports the face tracked on that frame, else the
 * next one is tried. The frame where the loss happens already tries them.
 * With --search (auto_search), the runtime's automatic acquisition
 * (fm_tracker_start_search: the regressor run from a coarse grid of boxes)
 * finds the face on the first frame and after every loss; since a search
 * costs a few hundred ms, a failed one waits FMTK_SEARCH_EVERY frames.
 * With no start option (auto_detect, builds with dlib: tools/detect), the
 * face detector finds the face on the first frame and, after a loss, on at
 * most every redetect_every-th frame (a detection costs tens of ms): the
 * tracker starts from the detector's 68 points when the model's landmarks
 * are iBUG's (fm_tracker_start_landmarks), else, or when that does not
 * track, from their bounding box (fm_tracker_start_box).
 */
#ifndef FM_TRACK_TRACK_H
#define FM_TRACK_TRACK_H

#include <stddef.h>

#include "detect/detect.h"
#include "fm.h"

#define FMTK_SEARCH_EVERY 10 /* frames between automatic searches while lost */
#define FMTK_REDETECT_DEFAULT 5 /* frames between detections while lost (--redetect) */

typedef struct fmtk_tracker {
    void *model_mem;
    fm_model *model;
    fm_model_info info;
    void *tracker_mem;
    fm_tracker *tracker;

    int have_init_pts;
    float init_pts[2 * FM_MAX_LANDMARKS];
    int have_init_box;
    float init_box[4]; /* x, y, w, h */

    int started;   /* the tracker holds a face */
    int ever_started;
    int have_last; /* last_* hold the last tracked frame */
    float last_xy[2 * FM_MAX_LANDMARKS];
    float last_box[4];
    fm_motion last_motion;
    long n_reacquired; /* starts after a loss */
    int auto_search;   /* 1: fm_tracker_start_search when nothing else starts */
    int search_wait;   /* frames until the next automatic search */
    long n_searches;
    fmd_detector *detector; /* auto_detect: owned, closed by fmtk_close */
    int auto_detect;        /* 1: the detector starts the face (no start option) */
    int redetect_every;     /* frames between detections while lost, >= 1 */
    int detect_wait;        /* frames until the next detection */
    long n_detections;      /* detector runs */
    fmd_face det_face;      /* the last detection, while its starts are tried */
    int have_det_face;
    const char *expr_names[FM_MAX_EXPR];
    /* cropped decodes (cfg.footprint): the tracker's bytes before the last
     * fmtk_frame_crop, to undo it */
    void *undo_mem;
    size_t tracker_bytes;
    long n_cropped; /* frames tracked on a cropped decode */
    long n_refills; /* cropped frames tracked again on the whole frame */
} fmtk_tracker;

/* The margin fmtk_next_crop adds around the last footprint on each side:
 * FMTK_CROP_MARGIN_PX plus FMTK_CROP_MARGIN_FRAC of the box's larger side
 * (the face's motion between two frames; a frame that reads beyond it is
 * tracked again on its whole decode, so the margin decides speed, not
 * results). Chosen on the Talking Face frames 0-99 as MJPEG (720x576, the
 * cross-validation's fold-0 model, seed 1), fmtrack's instructions under
 * callgrind: 0 px: 75 of 99 frames decoded twice, 1.43 G in all; 4 px +
 * 1/16: none, 0.96 G; 8 px + 1/8: 0.98 G; 16 px + 1/4: 1.02 G; --no-crop
 * 1.08 G. docs/fmtrack.md */
#define FMTK_CROP_MARGIN_PX 4
#define FMTK_CROP_MARGIN_FRAC 0.0625f

/* Read and validate model.bin and build a tracker (cfg NULL: defaults).
 * FM_OK, or an error with "PATH: problem" in err. */
fm_status fmtk_open(fmtk_tracker *t, const char *model_path, const fm_tracker_config *cfg,
                    char *err, size_t err_size);
void fmtk_close(fmtk_tracker *t);

/* Load the detector (predictor NULL: the default) for the automatic start.
 * FM_OK, or an error with the message in err (FM_E_UNSUPPORTED: a build
 * without dlib). */
fm_status fmtk_open_detector(fmtk_tracker *t, const char *predictor, int redetect_every, char *err,
                             size_t err_size);

/* 1 while there is no face and the detector will look for it. */
int fmtk_searching(const fmtk_tracker *t);

/* Track one frame. Fills *res (state TRACKED or LOST; when lost, motion and
 * landmarks are the last estimate). Returns 1 when tracked, 0 when lost. */
int fmtk_frame(fmtk_tracker *t, const fm_image *image, fm_result *res);

/* Cropped decodes (the tracker opened with cfg.footprint = 1).
 * fmtk_next_crop: the box (x0, y0, x1, y1) of a w x h frame the next frame
 * needs decoded: the last call's footprint plus the margin above. 0 when the
 * next frame must be whole: no face (a start reads anywhere), or no
 * footprint. fmtk_frame_crop: fmtk_frame on a frame of which only the box
 * valid holds this frame's pixels; returns 1 when the face tracked and
 * every pixel the tracker read lies inside valid (so the result is the one
 * the whole frame gives, bit for bit: fm_tracker_footprint). Otherwise -1:
 * the tracker is back to its state before the call (its memory copied
 * back); decode the frame whole and call fmtk_frame. */
int fmtk_next_crop(const fmtk_tracker *t, int w, int h, int box[4]);
int fmtk_frame_crop(fmtk_tracker *t, const fm_image *image, const int valid[4], fm_result *res);

/* The model's expression names (n_expr pointers into the model). */
const char *const *fmtk_expr_names(const fmtk_tracker *t);

/* Bounding box (x, y, w, h) of the finite points among n (x, y) pairs;
 * returns 0 when fewer than 2 are finite. */
int fmtk_bbox(const float *xy, int n, float box[4]);

#endif /* FM_TRACK_TRACK_H */
