/* Check suite: libfm.so exports exactly the API of fm.h (no internal fm__
 * helper, no symbol of another prefix) and carries the soname
 * libfm.so.FM_VERSION_MAJOR. Reads the library with binutils' nm and readelf,
 * which come with the C toolchain the project builds with. */
#include <check.h>
#include <ctype.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "check_main.h"
#include "fm.h"

#define MAX_NAMES 256
#define NAME_LEN 64

typedef struct {
    char name[MAX_NAMES][NAME_LEN];
    int n;
} name_set;

static int set_has(const name_set *s, const char *name)
{
    for (int i = 0; i < s->n; i++)
        if (strcmp(s->name[i], name) == 0)
            return 1;
    return 0;
}

static void set_add(name_set *s, const char *name, size_t len)
{
    ck_assert_msg(len > 0 && len < NAME_LEN, "symbol name of %zu bytes", len);
    char tmp[NAME_LEN];
    memcpy(tmp, name, len);
    tmp[len] = '\0';
    if (set_has(s, tmp))
        return;
    ck_assert_int_lt(s->n, MAX_NAMES);
    memcpy(s->name[s->n++], tmp, len + 1);
}

/* The functions fm.h declares: a line that starts with a type (column 0, a
 * letter) and names fm_something followed by '('. */
static void header_functions(const char *header, name_set *out)
{
    FILE *f = fopen(header, "r");
    ck_assert_msg(f != NULL, "cannot open %s", header);
    char line[512];
    while (fgets(line, sizeof line, f)) {
        if (!isalpha((unsigned char)line[0]) || strncmp(line, "typedef", 7) == 0)
            continue;
        for (const char *p = strstr(line, "fm_"); p; p = strstr(p + 1, "fm_")) {
            if (p > line && (isalnum((unsigned char)p[-1]) || p[-1] == '_'))
                continue;
            size_t len = 0;
            while (isalnum((unsigned char)p[len]) || p[len] == '_')
                len++;
            if (p[len] == '(') {
                set_add(out, p, len);
                break;
            }
        }
    }
    fclose(f);
}

/* Runs cmd and adds the third column of each three-column line (nm's
 * "address type name"). */
static void nm_symbols(const char *cmd, name_set *out)
{
    FILE *p = popen(cmd, "r");
    ck_assert_msg(p != NULL, "cannot run %s", cmd);
    char line[512], addr[128], type[8], name[256];
    while (fgets(line, sizeof line, p))
        if (sscanf(line, "%127s %7s %255s", addr, type, name) == 3)
            set_add(out, name, strlen(name));
    ck_assert_msg(pclose(p) == 0, "%s failed", cmd);
}

START_TEST(test_exports_are_the_header_api)
{
    const char *build = check_env_or("FM_BUILD", "build");
    static name_set api, exported;
    api.n = exported.n = 0;
    header_functions("include/fm.h", &api);
    /* fm.h declares 21 functions today; a parser that found none would let anything pass. */
    ck_assert_int_ge(api.n, 20);
    char cmd[1024];
    snprintf(cmd, sizeof cmd, "nm -D --defined-only %s/lib/libfm.so", build);
    nm_symbols(cmd, &exported);
    for (int i = 0; i < exported.n; i++)
        ck_assert_msg(set_has(&api, exported.name[i]), "libfm.so exports %s, which fm.h does not declare",
                      exported.name[i]);
    for (int i = 0; i < api.n; i++)
        ck_assert_msg(set_has(&exported, api.name[i]), "libfm.so does not export %s", api.name[i]);
    ck_assert_int_eq(exported.n, api.n);

    /* The static library does define internal fm__ symbols: the version script is what hides them. */
    static name_set internal;
    internal.n = 0;
    snprintf(cmd, sizeof cmd, "nm -g --defined-only %s/lib/libfm.a | grep ' fm__'", build);
    nm_symbols(cmd, &internal);
    ck_assert_int_gt(internal.n, 0);
}
END_TEST

START_TEST(test_soname_is_the_major_version)
{
    const char *build = check_env_or("FM_BUILD", "build");
    char cmd[1024], want[64], line[512];
    snprintf(cmd, sizeof cmd, "readelf -d %s/lib/libfm.so", build);
    snprintf(want, sizeof want, "[libfm.so.%d]", FM_VERSION_MAJOR);
    FILE *p = popen(cmd, "r");
    ck_assert(p != NULL);
    int sonames = 0, found = 0, libs = 0;
    while (fgets(line, sizeof line, p)) {
        if (strstr(line, "(SONAME)")) {
            sonames++;
            found += strstr(line, want) != NULL;
        }
        /* The runtime needs libc and libm and nothing else (make SANITIZE=1 adds the sanitizers'). */
        if (strstr(line, "(NEEDED)")) {
            libs++;
            ck_assert_msg(strstr(line, "[libc.so.") || strstr(line, "[libm.so.") || strstr(line, "[libasan.") ||
                              strstr(line, "[libubsan."),
                          "libfm.so needs %s", line);
        }
    }
    ck_assert_int_eq(pclose(p), 0);
    ck_assert_int_eq(sonames, 1);
    ck_assert_msg(found == 1, "the soname is not %s", want);
    ck_assert_int_ge(libs, 1);
}
END_TEST

int main(void)
{
    Suite *s = suite_create("lib_shared");
    TCase *tc = tcase_create("exports");
    tcase_add_test(tc, test_exports_are_the_header_api);
    tcase_add_test(tc, test_soname_is_the_major_version);
    suite_add_tcase(s, tc);
    return check_run_suite(s);
}
