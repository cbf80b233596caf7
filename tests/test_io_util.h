/* test_io_util.h - scratch-file helpers shared by the libfmio Check suites
 * (tests/test_io_*.c). Files go to $FM_TMP (or /tmp). */
#ifndef TEST_IO_UTIL_H
#define TEST_IO_UTIL_H

#include <check.h>
#include <stdio.h>
#include <stdlib.h>
#include <sys/stat.h>

/* $FM_TMP/<prefix><name>, in a static buffer (valid until the next call). */
static inline const char *io_tmp_path(const char *prefix, const char *name)
{
    static char path[512];
    const char *t = getenv("FM_TMP");
    if (!t || !*t)
        t = "/tmp";
    mkdir(t, 0777);
    snprintf(path, sizeof path, "%s/%s%s", t, prefix, name);
    return path;
}

static inline void io_write_bytes(const char *path, const void *buf, size_t n)
{
    FILE *f = fopen(path, "wb");
    ck_assert_msg(f != NULL, "cannot create %s", path);
    ck_assert_uint_eq(fwrite(buf, 1, n, f), n);
    fclose(f);
}

static inline void io_write_text(const char *path, const char *text)
{
    size_t n = 0;
    while (text[n])
        n++;
    io_write_bytes(path, text, n);
}

#endif /* TEST_IO_UTIL_H */
