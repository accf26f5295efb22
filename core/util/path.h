/* path.h - resolving a file path named inside a scene against its folder, and
 * confining it there (a server must not read files outside its scene root). */
#ifndef DP_PATH_H
#define DP_PATH_H

#include <stddef.h>

#include "dp_error.h"

/* Joins rel to base_dir ("" or NULL: the current directory; an absolute rel stands
 * alone) into out[n]. With confine, refuses an absolute rel, any ".." component and
 * a path whose real location (symlinks followed) leaves base_dir's. Returns DP_OK,
 * DP_ERR_INVALID (empty, too long, refused or, confined, missing; `field` names it)
 * or DP_ERR_IO (base_dir itself unreadable). */
dp_status dp_path_resolve(const char *rel, const char *base_dir, int confine, const char *field, char *out, size_t n,
                          dp_error *err);

#endif
