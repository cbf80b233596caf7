/* fuzz.c - the fuzz targets' scratch folder and failure report
 * (fuzz.h). */
#include <dirent.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "fuzz.h"
#include "runtime/format/byteorder.h"
#include "runtime/format/model_format.h"

static char g_dir[512];
int fuzz_verbose;

void fuzz_note(const char *fmt, ...)
{
    if (!fuzz_verbose)
        return;
    va_list ap;
    va_start(ap, fmt);
    fputs("  ", stderr);
    vfprintf(stderr, fmt, ap);
    fputc('\n', stderr);
    va_end(ap);
}

void fuzz_fail(const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    fputs("fuzz: ", stderr);
    vfprintf(stderr, fmt, ap);
    fputc('\n', stderr);
    va_end(ap);
    abort();
}

uint8_t *fuzz_fixed_copy(const uint8_t *data, size_t size, size_t size_at, int size_bytes,
                         size_t min)
{
    uint8_t *b = malloc(size ? size : 1);
    if (!b)
        fuzz_fail("out of memory for a %zu-byte input", size);
    if (size)
        memcpy(b, data, size);
    if (size < min || size < size_at + (size_t)size_bytes + 4 || (size_bytes == 4 && size > UINT32_MAX))
        return b;
    if (size_bytes == 4)
        fm__put_le32(b + size_at, (uint32_t)size);
    else
        fm__put_le64(b + size_at, (uint64_t)size);
    fm__put_le32(b + size - 4, fm__crc32(0, b, size - 4));
    return b;
}

void fuzz_clear(void)
{
    if (!g_dir[0])
        return;
    DIR *d = opendir(g_dir);
    if (!d)
        return;
    struct dirent *e;
    char p[1024];
    while ((e = readdir(d)) != NULL) {
        if (strcmp(e->d_name, ".") == 0 || strcmp(e->d_name, "..") == 0)
            continue;
        snprintf(p, sizeof p, "%s/%s", g_dir, e->d_name);
        unlink(p);
    }
    closedir(d);
}

static void remove_dir(void)
{
    fuzz_clear();
    rmdir(g_dir);
}

const char *fuzz_dir(void)
{
    if (g_dir[0])
        return g_dir;
    const char *tmp = getenv("TMPDIR");
    if (!tmp || !*tmp)
        tmp = "/tmp";
    if ((size_t)snprintf(g_dir, sizeof g_dir, "%s/fmfuzz.XXXXXX", tmp) >= sizeof g_dir)
        fuzz_fail("TMPDIR too long");
    if (!mkdtemp(g_dir))
        fuzz_fail("cannot make a scratch folder under %s", tmp);
    atexit(remove_dir);
    return g_dir;
}

void fuzz_path(char *path, size_t cap, const char *name)
{
    if ((size_t)snprintf(path, cap, "%s/%s", fuzz_dir(), name) >= cap)
        fuzz_fail("path of %s too long", name);
}

void fuzz_write(const char *name, const uint8_t *data, size_t size, char *path, size_t cap)
{
    fuzz_path(path, cap, name);
    FILE *f = fopen(path, "wb");
    if (!f)
        fuzz_fail("cannot write %s", path);
    int bad = size && fwrite(data, 1, size, f) != size;
    if (fclose(f) != 0 || bad)
        fuzz_fail("write error on %s", path);
}

void fuzz_check_err(const char *err, const char *what)
{
    if (!strstr(err, what))
        fuzz_fail("the message \"%s\" does not name %s", err, what);
}
