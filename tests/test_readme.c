/* Check suite: the C example in README.md really compiles, links against
 * libfm.a alone (plus libm), runs, and prints for every frame what the
 * library itself gives on the same frames (its loop replayed here). */
#include <check.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "check_main.h"
#include "fm.h"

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

/* What the README example must print for model_path and the raw frames in
 * frames_path: its loop (start from the box, track, start again on the
 * frame after a loss) replayed with the library linked into this test,
 * written to out_path. Returns the number of "tracked:" lines. */
static int expected_output(const char *model_path, const char *frames_path, const char *out_path)
{
    FILE *f = fopen(model_path, "rb");
    ck_assert(f != NULL);
    static unsigned char blob[8 << 20];
    size_t blob_size = fread(blob, 1, sizeof blob, f);
    fclose(f);
    size_t need;
    fm_model *model;
    ck_assert_int_eq(fm_model_measure(blob, blob_size, &need), FM_OK);
    void *model_mem = malloc(need);
    ck_assert_int_eq(fm_model_init(model_mem, need, blob, blob_size, &model), FM_OK);
    fm_tracker_config cfg;
    fm_tracker_config_default(&cfg);
    fm_tracker *tracker;
    ck_assert_int_eq(fm_tracker_size(model, &cfg, &need), FM_OK);
    void *tracker_mem = malloc(need);
    ck_assert_int_eq(fm_tracker_init(tracker_mem, need, model, &cfg, FM_VERSION_NUMBER, &tracker), FM_OK);
    fm_model_info info;
    ck_assert_int_eq(fm_model_info_get(model, &info), FM_OK);
    const int w = info.image_width, h = info.image_height;
    const size_t frame_bytes = (size_t)w * (size_t)h;
    unsigned char *pixels = malloc(frame_bytes);
    fm_image frame = {pixels, w, h, w, 1};
    FILE *in = fopen(frames_path, "rb"), *out = fopen(out_path, "w");
    ck_assert(in != NULL && out != NULL);
    int started = 0, tracked = 0;
    fm_status st = FM_OK;
    while (fread(pixels, 1, frame_bytes, in) == frame_bytes) {
        fm_result r;
        if (!started)
            st = fm_tracker_start_box(tracker, &frame, 0.3f * w, 0.25f * h, 0.4f * w, 0.5f * h);
        if (st == FM_OK)
            st = fm_track(tracker, &frame, &r);
        started = st == FM_OK;
        ck_assert_msg(st == FM_OK || st == FM_E_LOST, "the library gave %s", fm_status_name(st));
        if (st == FM_OK) {
            fprintf(out, "tracked: T = (%.1f, %.1f, %.1f) cm, %s = %.2f, confidence %.2f\n",
                    r.motion.trans[0], r.motion.trans[1], r.motion.trans[2], fm_model_expr_name(model, 0),
                    r.motion.expr[0], r.confidence);
            tracked++;
        } else {
            fprintf(out, "lost\n");
        }
    }
    fclose(in);
    fclose(out);
    free(pixels);
    free(tracker_mem);
    free(model_mem);
    return tracked;
}

/* The whole text of a small file, NUL-terminated, into buf. */
static void slurp(const char *path, char *buf, size_t size)
{
    FILE *f = fopen(path, "r");
    ck_assert_msg(f != NULL, "cannot open %s", path);
    size_t n = fread(buf, 1, size - 1, f);
    ck_assert_msg(feof(f), "%s is larger than %zu bytes", path, size - 1);
    buf[n] = '\0';
    fclose(f);
}

START_TEST(test_readme_example_compiles_and_runs)
{
    const char *build = check_env_or("FM_BUILD", "build");
    const char *tmp = check_env_or("FM_TMP", "/tmp");
    char src[512], exe[512], cmd[2048];
    snprintf(src, sizeof src, "%s/readme_example.c", tmp);
    snprintf(exe, sizeof exe, "%s/readme_example", tmp);
    ck_assert_int_gt(extract_example("README.md", src), 5);
    /* Only the public header and libfm.a: proves the runtime needs nothing else. */
    /* FM_EXTRA_LDFLAGS carries the sanitizer runtime under make check SANITIZE=1. */
    snprintf(cmd, sizeof cmd,
             "cc -std=c99 -pedantic -Wall -Wextra -Werror -Iinclude -o %s %s %s/lib/libfm.a -lm %s", exe,
             src, build, check_env_or("FM_EXTRA_LDFLAGS", ""));
    ck_assert_msg(system(cmd) == 0, "compiling the README example failed: %s", cmd);
    snprintf(cmd, sizeof cmd, "cd %s && ./readme_example > readme_example.out 2>&1", tmp);
    ck_assert_msg(system(cmd) == 0, "the README example exited non-zero");
    /* Without arguments it names the linked library's version. */
    static char text[1 << 16], want[1 << 16];
    snprintf(src, sizeof src, "%s/readme_example.out", tmp);
    slurp(src, text, sizeof text);
    snprintf(want, sizeof want, "libfm %s; usage: ", fm_version());
    ck_assert_msg(strncmp(text, want, strlen(want)) == 0, "the README example printed '%s'", text);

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

    /* Line for line what the library gives: one line per frame, the same
     * numbers. The pattern is not a face, but the hand-made model does lock
     * onto it (it tracks for stretches and loses it when it drifts off), so
     * both branches of the example are compared; a run with no tracked frame
     * would compare nothing of interest. */
    char expect_path[512];
    snprintf(expect_path, sizeof expect_path, "%s/readme_example_expected.out", tmp);
    int tracked = expected_output("fixtures/runtime/hand-model.bin", frames, expect_path);
    ck_assert_int_ge(tracked, 1);
    slurp(out, text, sizeof text);
    slurp(expect_path, want, sizeof want);
    ck_assert_msg(strcmp(text, want) == 0, "the README example printed\n%s\nthe library gives\n%s", text, want);
}
END_TEST

int main(void)
{
    Suite *s = suite_create("readme");
    TCase *tc = tcase_create("example");
    tcase_set_timeout(tc, 120);
    tcase_add_test(tc, test_readme_example_compiles_and_runs);
    suite_add_tcase(s, tc);
    return check_run_suite(s);
}
