/* test_runner.c - the runner itself: a filter that selects nothing and a full
 * registry fail the run instead of passing it with tests unrun. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include "test.h"

static void no_op(void) {}

TEST(filter_that_matches_no_test_fails_the_run)
{
    int fd[2];
    CHECK(pipe(fd) == 0);
    pid_t pid = fork();
    if (pid == 0) {
        dup2(fd[1], 1);
        dup2(fd[1], 2);
        close(fd[0]);
        setenv("DAPPLE_TEST_FILTER", "no_test_is_named_this_zq", 1);
        /* This very binary, even if a rebuild replaced the file since it started. */
        execl("/proc/self/exe", "dapple_tests", (char *)NULL);
        _exit(127);
    }
    close(fd[1]);
    CHECK(pid > 0);
    char out[4096];
    size_t n = 0;
    ssize_t r;
    while (n < sizeof out - 1 && (r = read(fd[0], out + n, sizeof out - 1 - n)) > 0)
        n += (size_t)r;
    out[n] = '\0';
    close(fd[0]);
    int st = 0;
    CHECK(waitpid(pid, &st, 0) == pid);
    CHECK_MSG(WIFEXITED(st) && WEXITSTATUS(st) == 1, "status %d: %s", st, out);
    CHECK_MSG(strstr(out, "FAIL no test matches the filter \"no_test_is_named_this_zq\"") &&
                  strstr(out, "0 passed, 1 failed"),
              "%s", out);
}

TEST(registry_counts_the_tests_it_cannot_hold)
{
    /* This process is a fork of the runner: filling its copy of the table is harmless. */
    CHECK(t_lost() == 0);
    for (int i = 0; i < 5000 && !t_lost(); i++)
        t_register("filler", __FILE__, no_op);
    CHECK(t_lost() == 1);
    t_register("filler", __FILE__, no_op);
    CHECK(t_lost() == 2);
}
