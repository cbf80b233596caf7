/* Check suite: the C example in README.md really compiles, links against
 * libfm.a alone (plus libm) and runs. */
#include <check.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const char *env_or(const char *name, const char *fallback)
{
    const char *v = getenv(name);
    return v && *v ? v : fallback;
}

/* Copy the first ```c fenced block of README.md into path; returns its line count. */
static int extract_example(const char *readme, const char *path)
{
    FILE *in = fopen(readme, "r");
    ck_assert_msg(in != NULL, "cannot open %s", readme);
    FILE *out = fopen(path, "w");
    ck_assert_msg(out != NULL, "cannot create %s", path);
    char line[1024];
    int inside = 0, lines = 0, done = 0;
    while (!done && fgets(line, sizeof line, in)) {
        if (!inside && strncmp(line, "```c", 4) == 0 && (line[4] == '\n' || line[4] == '\r')) {
            inside = 1;
        } else if (inside && strncmp(line, "```", 3) == 0) {
            done = 1;
        } else if (inside) {
            fputs(line, out);
            lines++;
        }
    }
    fclose(in);
    fclose(out);
    ck_assert_msg(done, "README.md has no complete ```c block");
    return lines;
}

START_TEST(test_readme_example_compiles_and_runs)
{
    const char *build = env_or("FM_BUILD", "build");
    const char *tmp = env_or("FM_TMP", "/tmp");
    char src[512], exe[512], cmd[2048];
    snprintf(src, sizeof src, "%s/readme_example.c", tmp);
    snprintf(exe, sizeof exe, "%s/readme_example", tmp);
    ck_assert_int_gt(extract_example("README.md", src), 5);
    /* Only the public header and libfm.a: proves the runtime needs nothing else. */
    /* FM_EXTRA_LDFLAGS carries the sanitizer runtime under make check SANITIZE=1. */
    snprintf(cmd, sizeof cmd,
             "cc -std=c99 -pedantic -Wall -Wextra -Werror -Iinclude -o %s %s %s/lib/libfm.a -lm %s", exe,
             src, build, env_or("FM_EXTRA_LDFLAGS", ""));
    ck_assert_msg(system(cmd) == 0, "compiling the README example failed: %s", cmd);
    snprintf(cmd, sizeof cmd, "cd %s && ./readme_example > readme_example.out 2>&1", tmp);
    ck_assert_msg(system(cmd) == 0, "the README example exited non-zero");

    /* With the committed test model and 4 frames of a deterministic pattern
     * (whatever the model's training size is, 2 MB covers 4 frames of it). */
    char frames[512], out[512];
    snprintf(frames, sizeof frames, "%s/readme_frames.gray", tmp);
    snprintf(out, sizeof out, "%s/readme_example_track.out", tmp);
    FILE *f = fopen(frames, "wb");
    ck_assert(f != NULL);
    unsigned state = 12345u;
    for (long i = 0; i < 2000000; i++) {
        state = state * 1103515245u + 12345u;
        fputc((int)((i / 7 + (state >> 28)) & 0xff), f);
    }
    fclose(f);
    snprintf(cmd, sizeof cmd, "%s/readme_example fixtures/runtime/hand-model.bin < %s > %s 2>&1", tmp,
             frames, out);
    ck_assert_msg(system(cmd) == 0, "the README example failed on fixtures/runtime/hand-model.bin");
    f = fopen(out, "r");
    ck_assert(f != NULL);
    char line[512];
    int lines = 0;
    while (fgets(line, sizeof line, f))
        if (strncmp(line, "tracked:", 8) == 0 || strncmp(line, "lost", 4) == 0)
            lines++;
    fclose(f);
    ck_assert_msg(lines >= 1, "the README example printed no frame result");
}
END_TEST

int main(void)
{
    Suite *s = suite_create("readme");
    TCase *tc = tcase_create("example");
    tcase_set_timeout(tc, 120);
    tcase_add_test(tc, test_readme_example_compiles_and_runs);
    suite_add_tcase(s, tc);
    SRunner *sr = srunner_create(s);
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed == 0 ? EXIT_SUCCESS : EXIT_FAILURE;
}
