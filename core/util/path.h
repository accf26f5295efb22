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

/* Opens the file rel beneath the folder root ("" or NULL: the current
 * directory) for reading, with the confinement rules of dp_path_resolve applied
 * to the open itself, so nothing can change between a check and the open: an
 * empty or absolute rel or a ".." component is refused, symlinks are followed
 * only while they stay beneath root (openat2 RESOLVE_BENEATH, or a walk of the
 * real path with O_NOFOLLOW), and only a regular file is accepted (a FIFO or
 * device never blocks: it is opened non-blocking and refused). Returns DP_OK
 * with *fd (the caller closes it); DP_ERR_INVALID if refused, DP_ERR_IO if
 * missing or unreadable; the message names `field` and rel, never root. */
dp_status dp_path_open_beneath(const char *root, const char *rel, const char *field, int *fd, dp_error *err);

#endif
