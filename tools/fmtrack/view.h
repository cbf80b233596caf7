/*
 * view.h - fmtrack's rendered outputs:
 *  - overlay: the input frame in colour with the tracked mesh (from --face,
 *    the user's .fmf: front-facing triangle edges) and the tracked landmarks
 *    (green when tracked, red when lost; the iBUG-68 contours joined when
 *    the model says its landmarks are iBUG's, fm_model_landmark_layout,
 *    else points only);
 *  - avatar: an .fmf head rendered with OSMesa (tools/render), driven by the
 *    tracked coefficients (matched by name, or through the ARKit mapping of
 *    arkit.h) and the tracked head rotation, centred in the frame; a credit
 *    line is drawn in the corner ("model by Face Cap" for a Face Cap head);
 *  - side by side (overlay | avatar) when both paths are the same file;
 *  - PNG snapshots of the view every N frames.
 * Videos are Y4M (C420jpeg) at the source's frame rate.
 */
#ifndef FM_TRACK_VIEW_H
#define FM_TRACK_VIEW_H

#include <stddef.h>

#include "face/face.h"
#include "fm.h"
#include "io/image.h"
#include "track.h"

typedef struct fmtk_view_opts {
    const char *overlay_path; /* NULL: none */
    const char *avatar_path;  /* NULL: none */
    const char *face_path;    /* the user's .fmf for the overlay mesh (NULL: landmarks only) */
    const char *avatar_model; /* .fmf of the avatar (NULL: face_path) */
    const char *credit;       /* NULL: automatic */
    const char *snapshot_dir; /* NULL: none */
    int snapshot_every;
    double fps;
} fmtk_view_opts;

typedef struct fmtk_view fmtk_view;

/* Loads the face files and checks that the videos and the snapshot folder
 * can be written (the folder is created; the videos and renderers are made
 * at the first frame, when the size is known). FM_OK or an error naming
 * the option and the file. */
fm_status fmtk_view_open(fmtk_view **out, const fmtk_view_opts *opt, const fmtk_tracker *trk,
                         char *err, size_t err_size);
/* gray: the input frame (1 channel) the tracker read; colour: the same frame
 * in RGB for the overlay and snapshots, or NULL (or empty) to draw on gray. */
fm_status fmtk_view_frame(fmtk_view *v, const fmio_image *gray, const fmio_image *colour, long frame,
                          const fm_result *res, char *err, size_t err_size);
/* Closes the videos (renamed into place, outfile.h) and frees v (NULL: FM_OK);
 * the first error. */
fm_status fmtk_view_close(fmtk_view *v, char *err, size_t err_size);
/* The same without keeping the videos: existing files stay as they were. */
void fmtk_view_discard(fmtk_view *v);

/* For tests and the avatar: out[j] = value for expression j of `to` from the
 * coefficients of `from` (names equal, case-insensitively, else the same
 * ARKit target; averaged over matches; 0 when none). Returns the number of
 * `to` expressions driven. */
int fmtk_match_expr(const char *const *from, int n_from, const float *from_w,
                    const char (*to)[FMF_NAME_MAX], int n_to, float *out);

/* Draw text (a small built-in 5x7 font, scale s) into packed RGB. */
void fmtk_draw_text(unsigned char *rgb, int w, int h, int x, int y, int s, const char *text,
                    const unsigned char col[3]);

#endif /* FM_TRACK_VIEW_H */
