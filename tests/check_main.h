/* check_main.h - what the Check suites share: the runner their main ends
 * with and the environment lookup of FM_BUILD / FM_TMP. Header-only; include
 * after <check.h>. */
#ifndef FM_TESTS_CHECK_MAIN_H
#define FM_TESTS_CHECK_MAIN_H

#include <stdlib.h>

/* getenv(name) when set and non-empty, else fallback. */
static inline const char *check_env_or(const char *name, const char *fallback)
{
    const char *v = getenv(name);
    return v && *v ? v : fallback;
}

/* Runs suite s (normal output) and frees it: main's exit status, EXIT_SUCCESS
 * when every test passed. */
static inline int check_run_suite(Suite *s)
{
    SRunner *sr = srunner_create(s);
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed == 0 ? EXIT_SUCCESS : EXIT_FAILURE;
}

#endif /* FM_TESTS_CHECK_MAIN_H */
