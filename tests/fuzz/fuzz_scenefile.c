/* fuzz_scenefile.c - libFuzzer driver: prefiltered scene files through dp_scenefile_decode (optionally re-sealed).
 * The work and the checks are fz_scenefile's (fz_entry.c), shared with the regression replay. */
#include "fz_entry.h"

/* libFuzzer's entry: one input per call; always 0. */
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) { return fz_scenefile(data, size); }
