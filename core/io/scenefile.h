/* scenefile.h - the prefiltered scene file that farm nodes share (API.md,
 * GET/PUT /v1/scenes/{id}/prefiltered; `dappled prefilter`; the cache of
 * `dappled serve --cache-dir`).
 *
 * Self-describing, versioned and checksummed: a 128-byte header (magic, format
 * version, endianness marker, sizes, a SHA-256 tree checksum of everything
 * after the header, the scene id), a section table, and 64-byte aligned flat
 * arrays (the wide tree, its triangle blocks, the node opacities, flags,
 * heights, stop bounds: what a render reads) that a reader maps and uses in place,
 * plus the scene's lights, camera, effects and prefilter settings as JSON in
 * the scene-description format. The layout: scenefile_format.h. */
#ifndef DP_SCENEFILE_H
#define DP_SCENEFILE_H

#include <stddef.h>

#include "core/util/dp_error.h"
#include "core/scene/scene.h"

#define DP_SCENEFILE_VERSION 5
#define DP_SCENEFILE_ID_LEN 64 /* hex digits */

/* Encodes a prepared scene (BVH and prefilter built) with the given id (up to
 * 64 characters, may be "") into a malloc'ed buffer. Returns DP_OK, DP_ERR_NOMEM,
 * or DP_ERR_INVALID if the scene is not prepared. */
dp_status dp_scenefile_encode(const dp_scene *s, const char *id, unsigned char **out, size_t *len, dp_error *err);

/* The content id (64 hex digits and a NUL) of a scene file's bytes: SHA-256
 * over the line DP_SCENEFILE_CONTENT_VERSION and the checksum of everything
 * after the file's 128-byte header (the section table, the arrays, the
 * scene's JSON), recomputed from those bytes. A function of the file's own description and triangles,
 * never of the id written in its header, in another domain than the server's
 * description ids, so an installed file never stands in for a posted scene.
 * `dappled serve` lists a PUT file under it; `dapple scene push` PUTs to it.
 * Returns 0, or -1 if libcrypto failed (out is then ""). */
#define DP_SCENEFILE_CONTENT_VERSION "dapple-scenefile-content/2"
int dp_scenefile_content_id(const void *data, size_t len, char out[DP_SCENEFILE_ID_LEN + 1]);

/* Verifies a scene file held in memory: magic, version, endianness, sizes,
 * checksum, then every index and value a traversal relies on (child, block and
 * triangle ranges of the wide tree, depth, finite coordinates, opacities in
 * [0, 1]), so a corrupted or hostile file is refused, never trusted; the scene
 * keeps one copy of the bytes and renders from it. Fills id (65 bytes: the id
 * written in the header) if non-NULL. Returns a ready scene, or NULL with err
 * (DP_ERR_INVALID, field "file"). */
dp_scene *dp_scenefile_decode(const void *data, size_t len, char *id, dp_error *err);

/* Maps the file at path read-only and verifies it as dp_scenefile_decode does;
 * the scene's arrays are the mapping's pages (no copy: daemons mapping one
 * file share them), unmapped when the scene goes. The file must not be
 * rewritten in place while mapped (writers here replace files by rename).
 * DP_ERR_IO if unreadable. */
dp_scene *dp_scenefile_map(const char *path, char *id, dp_error *err);

/* The content id (as dp_scenefile_content_id) of the file a scene was decoded
 * or mapped from, from the checksum verified then (no second pass over the
 * bytes). Returns 0, or -1 if the scene was not read from a file. */
int dp_scenefile_scene_content_id(const dp_scene *s, char out[DP_SCENEFILE_ID_LEN + 1]);

/* dp_scenefile_map. */
dp_scene *dp_scenefile_read(const char *path, char *id, dp_error *err);

/* Recomputes the checksum in the header of the file bytes buf[0, len) (for
 * tests and fuzzing, which edit files on purpose). Returns 0, or -1 if len is
 * under a header or libcrypto failed. */
int dp_scenefile_seal(unsigned char *buf, size_t len);

/* Encodes and writes to path atomically (dp_write_file_atomic: a crash never
 * leaves half a file under path). */
dp_status dp_scenefile_write(const dp_scene *s, const char *id, const char *path, dp_error *err);

/* Nonzero if the bytes start with the scene-file magic. */
int dp_scenefile_sniff(const void *data, size_t len);

#endif
