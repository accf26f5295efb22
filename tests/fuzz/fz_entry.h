/* fz_entry.h - one entry per fuzz target: feeds bytes to the code under test
 * and abort()s when a promise of its contract is broken (a crash, a leak or UB
 * is caught by the sanitizers; a broken invariant by the checks here).
 *
 * Shared by the libFuzzer drivers (tests/fuzz/fuzz_*.c, clang) and by the
 * regression replay (tests/unit/test_fuzz_regressions.c, the gcc `make test`),
 * so a saved crasher is replayed through exactly the code that found it. */
#ifndef FZ_ENTRY_H
#define FZ_ENTRY_H

#include <stddef.h>
#include <stdint.h>

/* Work caps: the scene and mesh targets load into lists limited to
 * FZ_MAX_TRIANGLES; scenes this small or smaller are also built, prefiltered
 * and rendered; requests tracing at most FZ_RENDER_MAX_RAYS rays are rendered. */
#define FZ_MAX_TRIANGLES 200000u
#define FZ_RENDER_MAX_TRIS 2048u
#define FZ_RENDER_MAX_RAYS 4096u

/* Scene JSON through dp_scene_parse (confined to a scratch folder that holds
 * tri.obj), then, if small, prepare, a 4x4 render and a scene-file round trip. Returns 0. */
int fz_scene(const uint8_t *data, size_t size);

/* A render request: byte 0 even, the rest is a POST /v1/renders JSON body;
 * odd, a GET /v1/render query string (split at '&' and '=', percent-decoded).
 * Parsed against a small prepared scene; rendered when cheap. Returns 0. */
int fz_render_request(const uint8_t *data, size_t size);

/* Mesh bytes through dp_mesh_load_memory; byte 0 % 5 picks the hint obj, ply,
 * gltf, glb, stl; the rest is the file. Returns 0. */
int fz_mesh(const uint8_t *data, size_t size);

/* Prefiltered scene file through dp_scenefile_decode. Byte 0 bit 0: re-seal
 * the SHA-256 checksum first, bit 1: set the header's file size to the real
 * one, so mutations reach the structural checks behind them. A file that
 * decodes is rendered (4x4, both modes) and re-encoded. Returns 0. */
int fz_scenefile(const uint8_t *data, size_t size);

typedef int (*fz_fn)(const uint8_t *data, size_t size);

/* The entry named "scene", "render_request", "mesh" or "scenefile"; NULL otherwise. */
fz_fn fz_target(const char *name);

/* Removes the scratch folder fz_scene made (if any); safe to call twice. */
void fz_cleanup(void);

#endif
