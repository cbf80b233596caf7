/* test_tool_util.h - for the suites that run the tools (fmsynth, fmtrain)
 * on fixtures under $FM_TMP and load what they wrote: test_model_e2e.c,
 * test_model_jaw.c, test_verify.c, test_fmsetup.c, test_fmtrack.c. */
#ifndef TEST_TOOL_UTIL_H
#define TEST_TOOL_UTIL_H

#include <check.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

#include "detect/detect.h"
#include "face/face.h"
#include "face/procedural.h"
#include "fm.h"

/* Runs cmd with its output in dir/log.txt; fails the test if it fails. */
static inline void tt_run(const char *dir, const char *cmd)
{
    char full[8192];
    ck_assert(snprintf(full, sizeof full, "%s > %s/log.txt 2>&1", cmd, dir) < (int)sizeof full);
    int rc = system(full);
    ck_assert_msg(rc == 0, "command failed (%d): %s (see %s/log.txt)", rc, cmd, dir);
}

/* The whole file in malloc'd memory (*n bytes); fails the test if unreadable. */
static inline uint8_t *tt_read_file(const char *path, size_t *n)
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

/* The whole text file, NUL-terminated, in malloc'd memory; NULL when it
 * cannot be read (for outputs a test inspects, which may be missing). */
static inline char *tt_slurp(const char *path)
{
    FILE *f = fopen(path, "rb");
    if (!f)
        return NULL;
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    char *s = n >= 0 ? malloc((size_t)n + 1) : NULL;
    if (s && fread(s, 1, (size_t)n, f) != (size_t)n) {
        free(s);
        s = NULL;
    }
    if (s)
        s[n] = 0;
    fclose(f);
    return s;
}

/* 1 when this build has the face detector (dlib, tools/detect); else prints
 * that the named test is skipped, for the tests that need it. */
static inline int tt_have_detector(const char *test)
{
    if (fmd_available())
        return 1;
    fprintf(stderr, "  %s: skipped: built without dlib (no face detector)\n", test);
    return 0;
}

/* model.bin at path, initialized in malloc'd memory (*mem, the caller frees
 * it); fails the test when it does not load. */
static inline fm_model *tt_load_model(const char *path, void **mem)
{
    size_t n, need;
    uint8_t *blob = tt_read_file(path, &n);
    ck_assert_int_eq(fm_model_measure(blob, n, &need), FM_OK);
    *mem = malloc(need);
    fm_model *m;
    ck_assert_int_eq(fm_model_init(*mem, need, blob, n, &m), FM_OK);
    free(blob);
    return m;
}

/* Empties dir (rm -rf, mkdir -p) and writes the procedural head (zero
 * identity seed 1) as dir/face.fmf. */
static inline void tt_fresh_face(const char *dir)
{
    char cmd[4096], path[1024], err[512];
    ck_assert(snprintf(cmd, sizeof cmd, "rm -rf '%s' && mkdir -p '%s'", dir, dir) < (int)sizeof cmd);
    ck_assert_int_eq(system(cmd), 0);
    fmf_face face;
    fmf_face_init(&face);
    ck_assert_int_eq(fmf_face_synth(&face, 1, err, sizeof err), FM_OK);
    snprintf(path, sizeof path, "%s/face.fmf", dir);
    ck_assert_int_eq(fmf_face_write(&face, path, err, sizeof err), FM_OK);
    fmf_face_free(&face);
}

#endif /* TEST_TOOL_UTIL_H */
