/* test_model_load.h - loading a serialized model in the model suites
 * (test_model*.c): one arena per suite, and the CRC fixed after a test
 * edits the bytes. */
#ifndef TEST_MODEL_LOAD_H
#define TEST_MODEL_LOAD_H

#include <stdint.h>
#include <stdlib.h>

#include "fm.h"
#include "runtime/format/model_format.h"

static uint8_t *g_mem; /* the last loaded model's memory (the suite frees it at exit) */

/* Measure and load buf into g_mem (the previous model's memory is freed). */
static fm_status load(const uint8_t *buf, size_t n, fm_model **m)
{
    size_t need = 0;
    fm_status st = fm_model_measure(buf, n, &need);
    if (st != FM_OK)
        return st;
    free(g_mem);
    g_mem = malloc(need);
    return fm_model_init(g_mem, need, buf, n, m);
}

/* The CRC of an edited file of n bytes rewritten in its last 4. */
static void fix_crc(uint8_t *buf, size_t n)
{
    uint32_t c = fm__crc32(0, buf, n - 4);
    for (int i = 0; i < 4; i++)
        buf[n - 4 + (size_t)i] = (uint8_t)(c >> (8 * i));
}

#endif /* TEST_MODEL_LOAD_H */
