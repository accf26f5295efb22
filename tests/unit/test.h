/* test.h - a tiny test registry. Tests register themselves; assertions are never
 * compiled out; each test runs in its own process so a crash fails one test. */
#ifndef DP_TEST_H
#define DP_TEST_H

#include <math.h>
#include <stdio.h>

typedef void (*t_fn)(void);
void t_register(const char *name, const char *file, t_fn fn);
/* A test that needs a process of its own from the start (TEST_FRESH): the
 * runner executes itself for it instead of forking, so it sees nothing the
 * runner loaded first (the OpenImageIO module, main.c). */
void t_register_fresh(const char *name, const char *file, t_fn fn);
void t_fail(const char *file, int line, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
int t_failed(void);
/* Registrations refused because the registry was full (the run fails if any). */
int t_lost(void);
/* Runs fn when the current test's process ends, passed or failed (temporary
 * files); at most 8 a test. */
void t_cleanup(t_fn fn);

/* A test function and the constructor that registers it with `reg`. */
#define T_DEFINE(name, reg)                                                  \
    static void test_##name(void);                                           \
    __attribute__((constructor)) static void register_##name(void)           \
    {                                                                        \
        reg(#name, __FILE__, test_##name);                                   \
    }                                                                        \
    static void test_##name(void)

#define TEST(name) T_DEFINE(name, t_register)
#define TEST_FRESH(name) T_DEFINE(name, t_register_fresh)

#define CHECK(cond)                                          \
    do {                                                     \
        if (!(cond)) {                                       \
            t_fail(__FILE__, __LINE__, "CHECK(%s)", #cond);  \
            return;                                          \
        }                                                    \
    } while (0)

#define CHECK_MSG(cond, ...)                        \
    do {                                            \
        if (!(cond)) {                              \
            t_fail(__FILE__, __LINE__, __VA_ARGS__); \
            return;                                 \
        }                                           \
    } while (0)

#define CHECK_NEAR(a, b, tol)                                                                       \
    do {                                                                                            \
        double a_ = (double)(a), b_ = (double)(b), t_ = (double)(tol);                              \
        if (!(fabs(a_ - b_) <= t_)) {                                                               \
            t_fail(__FILE__, __LINE__, "CHECK_NEAR(%s, %s, %s): %.9g vs %.9g (|diff| %.3g > %.3g)", \
                   #a, #b, #tol, a_, b_, fabs(a_ - b_), t_);                                        \
            return;                                                                                 \
        }                                                                                           \
    } while (0)

#endif
