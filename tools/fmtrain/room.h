/*
 * room.h - fmtrain --room-video / --room-track (room.c).
 */
#ifndef FMTRAIN_ROOM_H
#define FMTRAIN_ROOM_H

#include "trainer/model.h"
#include "trainer/relight.h"

/* Frames of the room clip whose light is read: spread evenly over its tracked
 * frames. */
#define FMTRAIN_ROOM_FRAMES 8

/*
 * The lights of up to FMTRAIN_ROOM_FRAMES frames of video (any fmtrack
 * source: Y4M, MJPEG, an image folder) tracked in track (fmtrack --csv: the
 * motion columns tx..qz and the expressions named as expr_names, mesh->n_expr
 * of them; frames reported lost are skipped), each fitted on mesh posed by its
 * tracked motion with the model's focal. lights: room for FMTRAIN_ROOM_FRAMES.
 * Returns 1 with *n_lights >= 1, or 0 after a message naming the file.
 */
int fmtrain_room_lights(const char *video, const char *track, const fmt_relight_mesh *mesh,
                        const char (*expr_names)[FMT_NAME_MAX], float focal, int verbose, fmt_light *lights,
                        int *n_lights);

#endif /* FMTRAIN_ROOM_H */
