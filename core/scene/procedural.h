/* procedural.h - seeded, deterministic generators of aggregate and test geometry.
 *
 * Each generator reads its parameters from one "geometry" item of a scene
 * description (validated, unknown keys rejected, errors naming prefix.key),
 * and appends triangles to `out` in the item's local space. */
#ifndef DP_PROCEDURAL_H
#define DP_PROCEDURAL_H

#include <cjson/cJSON.h>

#include "core/util/dp_error.h"
#include "trilist.h"

/* Appends the geometry of the generator named item["procedural"].
 * Returns DP_OK, DP_ERR_INVALID (unknown generator or bad parameter), or a list error. */
dp_status dp_procedural(const cJSON *item, const char *prefix, dp_trilist *out, dp_error *err);

#endif
