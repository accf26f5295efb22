/* fuzz_mesh.c - libFuzzer driver: mesh bytes through dp_mesh_load_memory (obj, ply, gltf, glb, stl).
 * The work and the checks are fz_mesh's (fz_entry.c), shared with the regression replay. */
#include "fz_entry.h"

/* libFuzzer's entry: one input per call; always 0. */
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) { return fz_mesh(data, size); }
