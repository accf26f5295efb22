/* isa.c - choosing the SIMD path (isa.h). */
#include "isa.h"
#include "tracew.h"

#include <stdatomic.h>
#include <stdlib.h>
#include <string.h>

static const char *const isa_names[DP_ISA_COUNT] = {"scalar", "sse2", "avx2", "avx512"};

/* -1 until chosen. */
static atomic_int active_isa = -1;

int dp_isa_available(dp_isa isa)
{
    switch (isa) {
    case DP_ISA_SCALAR:
        return 1;
    case DP_ISA_SSE2:
#if defined(__SSE2__)
        return 1;
#else
        return 0;
#endif
    case DP_ISA_AVX2:
#if defined(__x86_64__)
        return dp_tracew_avx2_built && __builtin_cpu_supports("avx2");
#else
        return 0;
#endif
    case DP_ISA_AVX512:
#if defined(__x86_64__)
        return dp_tracew_avx512_built && __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512vl");
#else
        return 0;
#endif
    default:
        return 0;
    }
}

const char *dp_isa_name(dp_isa isa) { return isa >= 0 && isa < DP_ISA_COUNT ? isa_names[isa] : "unknown"; }

static dp_isa best_isa(void)
{
    for (int i = DP_ISA_COUNT - 1; i > 0; i--)
        if (dp_isa_available((dp_isa)i))
            return (dp_isa)i;
    return DP_ISA_SCALAR;
}

/* The path a name asks for, or -1. */
static int isa_from_name(const char *name)
{
    if (!strcmp(name, "auto"))
        return best_isa();
    for (int i = 0; i < DP_ISA_COUNT; i++)
        if (!strcmp(name, isa_names[i]))
            return dp_isa_available((dp_isa)i) ? i : -1;
    return -1;
}

dp_status dp_isa_select(const char *name, dp_error *err)
{
    int i = name ? isa_from_name(name) : -1;
    if (i < 0) {
        char here[64] = "";
        for (int k = 0; k < DP_ISA_COUNT; k++)
            if (dp_isa_available((dp_isa)k)) {
                strcat(here, isa_names[k]);
                strcat(here, ", ");
            }
        return dp_fail(err, DP_ERR_INVALID, "isa", "unknown or unavailable ISA path '%s' (here: %sauto)",
                       name ? name : "", here);
    }
    atomic_store(&active_isa, i);
    return DP_OK;
}

dp_isa dp_isa_active(void)
{
    int i = atomic_load_explicit(&active_isa, memory_order_relaxed);
    if (i >= 0)
        return (dp_isa)i;
    const char *env = getenv("DAPPLE_ISA");
    i = env && *env ? isa_from_name(env) : -1;
    if (i < 0)
        i = best_isa(); /* an unusable DAPPLE_ISA falls back to the best path; dappled reports it at start */
    int expected = -1;
    atomic_compare_exchange_strong(&active_isa, &expected, i);
    return (dp_isa)atomic_load(&active_isa);
}
