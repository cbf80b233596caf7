/*
 * fm_result_eq.h - bit-for-bit comparison of two fm_result, field by field
 * (not the padding, which struct copies need not preserve). Shared by the
 * thread test (tests/tsan_trackers.c) and the model fuzz target.
 */
#ifndef FM_RESULT_EQ_H
#define FM_RESULT_EQ_H

#include <string.h>

#include "fm.h"

static inline int fm_test_result_eq(const fm_result *a, const fm_result *b)
{
    return a->state == b->state && memcmp(&a->confidence, &b->confidence, sizeof a->confidence) == 0 &&
           memcmp(&a->spread_px, &b->spread_px, sizeof a->spread_px) == 0 &&
           memcmp(&a->contrast, &b->contrast, sizeof a->contrast) == 0 &&
           memcmp(&a->motion, &b->motion, sizeof a->motion) == 0 &&
           a->n_landmarks == b->n_landmarks &&
           memcmp(a->landmarks, b->landmarks, sizeof a->landmarks) == 0 &&
           memcmp(&a->raw_motion, &b->raw_motion, sizeof a->raw_motion) == 0 &&
           memcmp(&a->smooth_weight, &b->smooth_weight, sizeof a->smooth_weight) == 0 &&
           memcmp(&a->verify, &b->verify, sizeof a->verify) == 0 && a->frame == b->frame;
}

#endif /* FM_RESULT_EQ_H */
