/* Check suite: every tool built from this tree answers --version with
 * "TOOL (libfm) X.Y.Z", the version of the runtime it links, and exits 0;
 * its man page (man/TOOL.1) carries that version and names every option
 * its --help names. */
#include <check.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "check_main.h"
#include "fm.h"

static const char *const tools[] = {"fmtrain", "fmtrack", "fmface", "fmsynth", "fmeval", "fmbench",
                                    "fmsetup"};

START_TEST(test_tool_version)
{
    const char *build = check_env_or("FM_BUILD", "build");
    const char *tool = tools[_i];
    char cmd[1024], want[128], line[256];
    snprintf(cmd, sizeof cmd, "%s/bin/%s --version", build, tool);
    snprintf(want, sizeof want, "%s (libfm) %s\n", tool, fm_version());
    FILE *p = popen(cmd, "r");
    ck_assert(p != NULL);
    int lines = 0, matched = 0;
    while (fgets(line, sizeof line, p)) {
        matched += lines == 0 && strcmp(line, want) == 0;
        lines++;
    }
    int rc = pclose(p);
    ck_assert_msg(rc == 0, "%s exited with status %d", cmd, rc);
    ck_assert_msg(matched == 1, "%s: the first line is not '%s (libfm) %s'", cmd, tool, fm_version());
    ck_assert_msg(lines == 1, "%s printed %d lines, not one", cmd, lines);
}
END_TEST

/* The --help of every command of a tool, one after the other. */
static const char *const help_args[][4] = {
    {"--help", NULL},                                                   /* fmtrain */
    {"--help", NULL},                                                   /* fmtrack */
    {"--help", "import --help", "info --help", "synth --help"},         /* fmface */
    {"--help", NULL},                                                   /* fmsynth */
    {"--help", "plot --help", "face --help", "pts-csv --help"},         /* fmeval */
    {"--help", NULL},                                                   /* fmbench */
    {"--help", NULL},                                                   /* fmsetup */
};

/* The whole of a file or a command's stdout, NUL-terminated (malloc). */
static char *slurp_stream(FILE *f)
{
    size_t n = 0, cap = 1 << 16;
    char *buf = malloc(cap);
    ck_assert(buf != NULL);
    size_t got;
    while ((got = fread(buf + n, 1, cap - 1 - n, f)) > 0) {
        n += got;
        if (n + 1 == cap) {
            cap *= 2;
            buf = realloc(buf, cap);
            ck_assert(buf != NULL);
        }
    }
    buf[n] = 0;
    return buf;
}

/* The man page's text with roff's escaped minus "\-" as '-' and the font
 * escapes (\fB, \fI, \fR, \fP) dropped, so that "\fB\-\-seed\fR" reads
 * "--seed". */
static char *man_text(const char *path)
{
    FILE *f = fopen(path, "r");
    ck_assert_msg(f != NULL, "%s: cannot open", path);
    char *src = slurp_stream(f);
    fclose(f);
    char *out = src, *q = src;
    for (const char *p = src; *p; p++) {
        if (p[0] == '\\' && p[1] == '-') {
            *q++ = '-';
            p++;
        } else if (p[0] == '\\' && p[1] == 'f' && p[2]) {
            p += 2;
        } else {
            *q++ = *p;
        }
    }
    *q = 0;
    return out;
}

/* Whether opt ("--name") occurs in text as a whole option name. */
static int names_option(const char *text, const char *opt, size_t len)
{
    for (const char *p = strstr(text, opt); p; p = strstr(p + 1, opt)) {
        const char e = p[len];
        const int word_end = !((e >= 'a' && e <= 'z') || (e >= '0' && e <= '9') || e == '-');
        if (word_end && (p == text || p[-1] != '-'))
            return 1;
    }
    return 0;
}

START_TEST(test_man_page)
{
    const char *build = check_env_or("FM_BUILD", "build");
    const char *tool = tools[_i];
    char path[256], cmd[1024];
    snprintf(path, sizeof path, "man/%s.1", tool);
    char *man = man_text(path);
    /* .TH TOOL 1 DATE "libfm X.Y.Z" ... */
    char want[64];
    snprintf(want, sizeof want, "\"libfm %s\"", fm_version());
    const char *th = strstr(man, ".TH ");
    ck_assert_msg(th != NULL, "%s: no .TH line", path);
    const char *eol = strchr(th, '\n');
    const char *ver = strstr(th, want);
    ck_assert_msg(ver && (!eol || ver < eol), "%s: the .TH line does not say %s", path, want);
    for (int k = 0; k < 4 && help_args[_i][k]; k++) {
        snprintf(cmd, sizeof cmd, "%s/bin/%s %s", build, tool, help_args[_i][k]);
        FILE *p = popen(cmd, "r");
        ck_assert(p != NULL);
        char *help = slurp_stream(p);
        ck_assert_msg(pclose(p) == 0, "%s failed", cmd);
        int n_opts = 0;
        for (const char *h = strstr(help, "--"); h; h = strstr(h + 2, "--")) {
            if (h > help && h[-1] == '-')
                continue;
            size_t len = 2;
            while ((h[len] >= 'a' && h[len] <= 'z') || (h[len] >= '0' && h[len] <= '9') || h[len] == '-' ||
                   h[len] == '.')
                len++;
            while (len > 2 && (h[len - 1] == '-' || h[len - 1] == '.')) /* "--refine2d-*", "--x." */
                len--;
            if (len < 3)
                continue;
            char opt[64];
            ck_assert(len < sizeof opt);
            memcpy(opt, h, len);
            opt[len] = 0;
            ck_assert_msg(names_option(man, opt, len), "%s names %s, %s does not", cmd, opt, path);
            n_opts++;
        }
        ck_assert_msg(n_opts > 0 || k > 0, "%s names no option", cmd);
        free(help);
    }
    free(man);
}
END_TEST

int main(void)
{
    Suite *s = suite_create("tools_version");
    TCase *tc = tcase_create("version");
    tcase_add_loop_test(tc, test_tool_version, 0, (int)(sizeof tools / sizeof tools[0]));
    tcase_add_loop_test(tc, test_man_page, 0, (int)(sizeof tools / sizeof tools[0]));
    suite_add_tcase(s, tc);
    return check_run_suite(s);
}
