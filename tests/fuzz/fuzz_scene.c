/* fuzz_scene.c - libFuzzer driver: scene JSON through dp_scene_parse.
 * The work and the checks are fz_scene's (fz_entry.c), shared with the regression replay. */
#include "fz_entry.h"

/* libFuzzer's entry: one input per call; always 0. */
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) { return fz_scene(data, size); }
