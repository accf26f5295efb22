/* main.c - the test runner: runs every registered test (or those whose name
 * or source file contains argv[1], else $DAPPLE_TEST_FILTER) each in a forked
 * child, prints one line per test and closes with "N passed, N failed". A
 * filter that matches no test, or a test that did not fit in the registry,
 * fails the run: a typo or a full table must not pass for a green suite.
 * The OpenImageIO module is loaded once before the forks (each child would
 * otherwise load it again: 0.45 s a test that touches an image); a TEST_FRESH
 * test runs in the runner executed anew ($DAPPLE_TEST_FRESH names it), which
 * loads nothing first. A test that runs past $DAPPLE_TEST_TIMEOUT seconds
 * (default 600; the slowest takes about 20 s in a sanitized build) is killed
 * with its own children and fails: a hang must not hold the run. */
#include <errno.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "core/io/image.h"
#include "test.h"

#define MAX_TESTS 1024

static struct {
    const char *name, *file;
    t_fn fn;
    int fresh; /* TEST_FRESH */
} tests[MAX_TESTS];
static int ntests;
static int nlost; /* registrations past MAX_TESTS */
static int failed_here;

void t_register(const char *name, const char *file, t_fn fn)
{
    if (ntests == MAX_TESTS) {
        nlost++;
        return;
    }
    tests[ntests].name = name;
    tests[ntests].file = file;
    tests[ntests].fn = fn;
    tests[ntests].fresh = 0;
    ntests++;
}

void t_register_fresh(const char *name, const char *file, t_fn fn)
{
    t_register(name, file, fn);
    if (ntests > 0 && tests[ntests - 1].fn == fn)
        tests[ntests - 1].fresh = 1;
}

int t_failed(void) { return failed_here; }

int t_lost(void) { return nlost; }

static t_fn cleanups[8];
static int ncleanups;

void t_cleanup(t_fn fn)
{
    if (ncleanups < 8)
        cleanups[ncleanups++] = fn;
}


/* Waits for child pid (SIGCHLD blocked by the caller) at most limit_s
 * seconds; past that kills its process group. Its wait status; *timed_out. */
static int wait_child(pid_t pid, double limit_s, const sigset_t *chld, int *timed_out)
{
    struct timespec t0, now;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    *timed_out = 0;
    for (;;) {
        int status = 0;
        pid_t w = waitpid(pid, &status, WNOHANG);
        if (w == pid)
            return status;
        if (w < 0 && errno != EINTR)
            return -1;
        clock_gettime(CLOCK_MONOTONIC, &now);
        double left = limit_s - ((double)(now.tv_sec - t0.tv_sec) + (double)(now.tv_nsec - t0.tv_nsec) * 1e-9);
        if (left <= 0.0) {
            *timed_out = 1;
            kill(-pid, SIGKILL);
            kill(pid, SIGKILL);
            while (waitpid(pid, &status, 0) < 0 && errno == EINTR)
                ;
            return status;
        }
        /* The child's SIGCHLD wakes the wait at once; else the clock is
         * looked at again within a second. */
        struct timespec ts = {.tv_sec = left < 1.0 ? 0 : 1, .tv_nsec = left < 1.0 ? (long)(left * 1e9) : 0};
        (void)sigtimedwait(chld, NULL, &ts);
    }
}

/* Runs test i in this process; its exit status. */
static int run_here(int i)
{
    failed_here = 0;
    tests[i].fn();
    while (ncleanups > 0)
        cleanups[--ncleanups]();
    fflush(stdout);
    fflush(stderr);
    return failed_here ? 1 : 0;
}

void t_fail(const char *file, int line, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    fprintf(stderr, "    %s:%d: ", file, line);
    vfprintf(stderr, fmt, ap);
    fprintf(stderr, "\n");
    va_end(ap);
    failed_here = 1;
}

int main(int argc, char **argv)
{
    const char *fresh = getenv("DAPPLE_TEST_FRESH");
    if (fresh) { /* the runner executed anew for one TEST_FRESH test */
        for (int i = 0; i < ntests; i++)
            if (tests[i].fresh && !strcmp(tests[i].name, fresh))
                return run_here(i);
        fprintf(stderr, "no TEST_FRESH test named \"%s\"\n", fresh);
        return 1;
    }
    const char *filter = argc > 1 ? argv[1] : getenv("DAPPLE_TEST_FILTER");
    if (filter && !filter[0])
        filter = NULL;
    int passed = 0, failed = 0, matched = 0;
    setvbuf(stdout, NULL, _IOLBF, 0);
    const char *lim = getenv("DAPPLE_TEST_TIMEOUT");
    const double limit_s = lim && atof(lim) > 0.0 ? atof(lim) : 600.0;
    sigset_t chld, old_mask;
    sigemptyset(&chld);
    sigaddset(&chld, SIGCHLD);
    (void)dp_image_preload(); /* a failure shows in the tests that need it */
    if (nlost) {
        printf("FAIL registry: %d tests past MAX_TESTS (%d) were not registered\n", nlost, MAX_TESTS);
        failed++;
    }
    for (int i = 0; i < ntests; i++) {
        if (filter && !strstr(tests[i].name, filter) && !strstr(tests[i].file, filter))
            continue;
        matched++;
        struct timespec t0, t1;
        clock_gettime(CLOCK_MONOTONIC, &t0);
        fflush(stdout);
        fflush(stderr);
        sigprocmask(SIG_BLOCK, &chld, &old_mask);
        pid_t pid = fork();
        const int fork_errno = errno;
        if (pid == 0) {
            sigprocmask(SIG_SETMASK, &old_mask, NULL);
            setpgid(0, 0); /* its own group: a timeout kills what it started too */
            if (tests[i].fresh) {
                setenv("DAPPLE_TEST_FRESH", tests[i].name, 1);
                execv("/proc/self/exe", argv);
                fprintf(stderr, "    cannot execute the runner again for %s\n", tests[i].name);
                _exit(1);
            }
            _exit(run_here(i));
        }
        int timed_out = 0, status = pid < 0 ? -1 : wait_child(pid, limit_s, &chld, &timed_out);
        sigprocmask(SIG_SETMASK, &old_mask, NULL);
        clock_gettime(CLOCK_MONOTONIC, &t1);
        double ms = (double)(t1.tv_sec - t0.tv_sec) * 1e3 + (double)(t1.tv_nsec - t0.tv_nsec) * 1e-6;
        int ok = WIFEXITED(status) && WEXITSTATUS(status) == 0;
        if (ok) {
            passed++;
            printf("ok   %-60s %8.1f ms\n", tests[i].name, ms);
        } else {
            failed++;
            if (timed_out)
                printf("FAIL %-60s (timed out after %.0f s)\n", tests[i].name, limit_s);
            else if (pid < 0)
                printf("FAIL %-60s (fork: %s)\n", tests[i].name, strerror(fork_errno));
            else if (WIFSIGNALED(status))
                printf("FAIL %-60s (signal %d)\n", tests[i].name, WTERMSIG(status));
            else
                printf("FAIL %-60s\n", tests[i].name);
        }
    }
    if (filter && !matched) {
        printf("FAIL no test matches the filter \"%s\"\n", filter);
        failed++;
    }
    printf("%d passed, %d failed\n", passed, failed);
    return failed ? 1 : 0;
}
