/* fuzz_render_request.c - libFuzzer driver: render requests (JSON body and query string) through the api/ parsers.
 * The work and the checks are fz_render_request's (fz_entry.c), shared with the regression replay. */
#include "fz_entry.h"

/* libFuzzer's entry: one input per call; always 0. */
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) { return fz_render_request(data, size); }
