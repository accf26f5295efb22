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

#define DP_SCENEFILE_VERSION 1
#define DP_SCENEFILE_ID_LEN 64 /* hex digits */

/* Encodes a prepared scene (BVH and prefilter built) with the given id (up to
 * 64 characters, may be "") into a malloc'ed buffer. Returns DP_OK, DP_ERR_NOMEM,
 * or DP_ERR_INVALID if the scene is not prepared. */
dp_status dp_scenefile_encode(const dp_scene *s, const char *id, unsigned char **out, size_t *len, dp_error *err);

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
