/* test_model_rig.h - a model and a tracker in malloc'ed memory from an
 * fmt_model, for the tracker suites (test_model_track.c, test_model_smooth.c). */
#ifndef TEST_MODEL_RIG_H
#define TEST_MODEL_RIG_H

#include <check.h>
#include <stdlib.h>

#include "fm.h"
#include "trainer/model.h"

typedef struct {
    void *model_mem, *tracker_mem;
    fm_model *model;
    fm_tracker *tracker;
} rig;

/* fm serialized with bits-bit bins, loaded, and a tracker with cfg on it. */
static inline void rig_open_bits(rig *r, const fmt_model *fm, const fm_tracker_config *cfg, int bits)
{
    uint8_t *buf;
    size_t n, need;
    ck_assert_int_eq(fmt_model_serialize_ex(fm, bits, &buf, &n), FM_OK);
    ck_assert_int_eq(fm_model_measure(buf, n, &need), FM_OK);
    r->model_mem = malloc(need);
    ck_assert_int_eq(fm_model_init(r->model_mem, need, buf, n, &r->model), FM_OK);
    free(buf);
    ck_assert_int_eq(fm_tracker_size(r->model, cfg, &need), FM_OK);
    ck_assert(need <= 64 * 1024);
    r->tracker_mem = malloc(need);
    ck_assert_int_eq(fm_tracker_init(r->tracker_mem, need, r->model, cfg, FM_VERSION_NUMBER, &r->tracker),
                     FM_OK);
}

static inline void rig_open(rig *r, const fmt_model *fm, const fm_tracker_config *cfg)
{
    rig_open_bits(r, fm, cfg, 8);
}

static inline void rig_close(rig *r)
{
    free(r->tracker_mem);
    free(r->model_mem);
}

#endif /* TEST_MODEL_RIG_H */
