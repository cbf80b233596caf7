/* test_e2e_util.h - helpers of the end-to-end suites (test_model_e2e.c,
 * test_model_jaw.c), which run the tools on rendered fixtures under $FM_TMP. */
#ifndef TEST_E2E_UTIL_H
#define TEST_E2E_UTIL_H

#include <check.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

#include "fm.h"

/* Runs cmd with its output in dir/log.txt; fails the test when it fails. */
static void e2e_run(const char *dir, const char *cmd)
{
    char full[4096];
    snprintf(full, sizeof full, "%s > %s/log.txt 2>&1", cmd, dir);
    int rc = system(full);
    ck_assert_msg(rc == 0, "command failed (%d): %s (see %s/log.txt)", rc, cmd, dir);
}

/* The whole file (malloc'd), its size in *n; fails the test when unreadable. */
static uint8_t *e2e_read_file(const char *path, size_t *n)
{
    FILE *f = fopen(path, "rb");
    ck_assert_msg(f != NULL, "cannot open %s", path);
    fseek(f, 0, SEEK_END);
    long len = ftell(f);
    fseek(f, 0, SEEK_SET);
    uint8_t *b = malloc((size_t)len);
    ck_assert_uint_eq(fread(b, 1, (size_t)len, f), (size_t)len);
    fclose(f);
    *n = (size_t)len;
    return b;
}

/* model.bin at path, initialized in malloc'd memory (*mem, the caller frees
 * it); fails the test when it does not load. */
static fm_model *e2e_load_model(const char *path, void **mem)
{
    size_t n, need;
    uint8_t *blob = e2e_read_file(path, &n);
    ck_assert_int_eq(fm_model_measure(blob, n, &need), FM_OK);
    *mem = malloc(need);
    fm_model *m;
    ck_assert_int_eq(fm_model_init(*mem, need, blob, n, &m), FM_OK);
    free(blob);
    return m;
}

#endif /* TEST_E2E_UTIL_H */
