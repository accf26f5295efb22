/* scenefile.h - the prefiltered scene file that farm nodes share (API.md,
 * GET/PUT /v1/scenes/{id}/prefiltered; `dappled prefilter`).
 *
 * Self-describing, versioned and checksummed: a 128-byte header (magic, format
 * version, endianness marker, sizes, SHA-256 of everything after the header,
 * the scene id), a section table, and 64-byte aligned flat arrays (triangles
 * in BVH order, nodes, node opacities, flags, heights, diagonals) that a reader
 * could map in place, plus the scene's lights, camera, effects and prefilter
 * settings as JSON in the scene-description format. */
#ifndef DP_SCENEFILE_H
#define DP_SCENEFILE_H

#include <stddef.h>

#include "core/util/dp_error.h"
#include "core/scene/scene.h"

#define DP_SCENEFILE_VERSION 2 /* 2: alpha-texture sections (UVs, coverage maps) */
#define DP_SCENEFILE_ID_LEN 64 /* hex digits */

/* Encodes a prepared scene (BVH and prefilter built) with the given id (up to
 * 64 characters, may be "") into a malloc'ed buffer. Returns DP_OK, DP_ERR_NOMEM,
 * or DP_ERR_INVALID if the scene is not prepared. */
dp_status dp_scenefile_encode(const dp_scene *s, const char *id, unsigned char **out, size_t *len, dp_error *err);

/* The content id (64 hex digits and a NUL) of a scene file's bytes: SHA-256
 * over the line DP_SCENEFILE_CONTENT_VERSION and everything after the file's
 * 128-byte header (what its checksum covers: the section table, the arrays,
 * the scene's JSON). A function of the file's own description and triangles,
 * never of the id written in its header, in another domain than the server's
 * description ids, so an installed file never stands in for a posted scene.
 * `dappled serve` lists a PUT file under it; `dapple scene push` PUTs to it. */
#define DP_SCENEFILE_CONTENT_VERSION "dapple-scenefile-content/2"
void dp_scenefile_content_id(const void *data, size_t len, char out[DP_SCENEFILE_ID_LEN + 1]);

/* Decodes and verifies a scene file: magic, version, endianness, sizes,
 * checksum, then every index and value a traversal relies on (child and
 * triangle ranges, depth, finite coordinates, opacities in [0, 1]), so a
 * corrupted or hostile file is refused, never trusted. Fills id (65 bytes) if
 * non-NULL. Returns a ready scene, or NULL with err (DP_ERR_INVALID, field "file"). */
dp_scene *dp_scenefile_decode(const void *data, size_t len, char *id, dp_error *err);

/* Reads path into memory and decodes it. DP_ERR_IO if unreadable. */
dp_scene *dp_scenefile_read(const char *path, char *id, dp_error *err);

/* Encodes and writes to path (removed again on failure). */
dp_status dp_scenefile_write(const dp_scene *s, const char *id, const char *path, dp_error *err);

/* Nonzero if the bytes start with the scene-file magic. */
int dp_scenefile_sniff(const void *data, size_t len);

#endif
