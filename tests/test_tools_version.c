/* Check suite: every tool built from this tree answers --version with
 * "TOOL (libfm) X.Y.Z", the version of the runtime it links, and exits 0. */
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

int main(void)
{
    Suite *s = suite_create("tools_version");
    TCase *tc = tcase_create("version");
    tcase_add_loop_test(tc, test_tool_version, 0, (int)(sizeof tools / sizeof tools[0]));
    suite_add_tcase(s, tc);
    return check_run_suite(s);
}
