/* valgrind_rdtscp_shim.c - preloaded under valgrind only, where it must be.
 *
 * libhwy (Highway, which OpenImageIO's JPEG XL support links in) measures its
 * timer resolution in a load-time constructor with RDTSCP, unconditionally.
 * valgrind 3.19 (Debian 12) cannot emulate RDTSCP on a CPU whose CPUID does not
 * advertise it (seen on AMD EPYC virtual machines), so every process linking
 * OpenImageIO dies with SIGILL before main. dapple never uses Highway's timers;
 * this definition takes the place of the one constructor call, through the PLT,
 * so memcheck can run the real server. tests/integration/valgrind_server.sh
 * builds and preloads it only when valgrind fails to start dappled without it. */
#include <stdint.h>

uint64_t _ZN3hwy8platform15TimerResolutionEv(void);

/* hwy::platform::TimerResolution(): one tick. */
uint64_t _ZN3hwy8platform15TimerResolutionEv(void) { return 1; }
