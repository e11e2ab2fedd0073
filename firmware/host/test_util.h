/*
 * test_util.h - a plain C test runner: no framework, no dependencies.
 *
 * CHECK(cond) records a failure with its line and goes on; a test passes when
 * none of its checks failed. run_tests() runs lists of tests and prints the
 * failures and, as its last line, "N passed, N failed" (the format every test
 * runner of the project prints), and returns the process exit status.
 * Tests may live in several files of one program: exactly one of them (the
 * one with main) defines TEST_UTIL_MAIN before including this header.
 */
#ifndef TEST_UTIL_H
#define TEST_UTIL_H

#include <stdio.h>

struct test_case {
    const char *name;
    void (*fn)(void);
};

#ifdef TEST_UTIL_MAIN
int test_failed_checks;
const char *test_current;
#else
extern int test_failed_checks;
extern const char *test_current;
#endif

#define CHECK(cond) check_at((cond) ? 1 : 0, #cond, __FILE__, __LINE__)
#define CHECK_EQ(a, b) check_eq_at((long)(a), (long)(b), #a " == " #b, __FILE__, __LINE__)

static void check_at(int ok, const char *what, const char *file, int line)
{
    if (!ok) {
        test_failed_checks++;
        printf("FAIL %s: %s:%d: %s\n", test_current, file, line, what);
    }
}

static void check_eq_at(long a, long b, const char *what, const char *file, int line)
{
    if (a != b) {
        test_failed_checks++;
        printf("FAIL %s: %s:%d: %s (%ld != %ld)\n", test_current, file, line, what, a, b);
    }
}

#ifdef TEST_UTIL_MAIN
/* Runs nlists lists of tests (lists[i] has counts[i] tests), prints the summary. */
static int run_tests(const struct test_case *const *lists, const int *counts, int nlists)
{
    int l, i, passed = 0, failed = 0;
    for (l = 0; l < nlists; l++)
        for (i = 0; i < counts[l]; i++) {
            int before = test_failed_checks;
            test_current = lists[l][i].name;
            lists[l][i].fn();
            if (test_failed_checks == before)
                passed++;
            else
                failed++;
        }
    printf("%d passed, %d failed\n", passed, failed);
    return failed ? 1 : 0;
}
#endif

#endif
