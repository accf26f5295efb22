/* fileio.h - reading a whole file into memory, bounded; mapping one read-only;
 * writing one so that no reader ever sees half of it. */
#ifndef DP_FILEIO_H
#define DP_FILEIO_H

#include <stddef.h>

#include "dp_error.h"

/* Reads path into a malloc'ed buffer (*buf, NUL-terminated, *len bytes without
 * the NUL). Returns DP_OK, DP_ERR_IO (unreadable; message names the path) or
 * DP_ERR_TOO_LARGE (more than max bytes); `field` names the field in errors. */
dp_status dp_read_file(const char *path, size_t max, const char *field, char **buf, size_t *len, dp_error *err);

/* Maps the regular file at path read-only and shared (MAP_SHARED: processes
 * mapping one file share its pages), *len its size (at least 1 byte, at most
 * max). Returns DP_OK, DP_ERR_IO (unopenable, not a regular file, empty, or the
 * map failed) or DP_ERR_TOO_LARGE. Undo with dp_unmap_file. */
dp_status dp_map_file(const char *path, size_t max, const char *field, void **map, size_t *len, dp_error *err);

/* Unmaps what dp_map_file mapped (NULL is allowed). */
void dp_unmap_file(void *map, size_t len);

/* Writes data to path atomically: into a new file beside it (path.tmp.PID.N),
 * fsync, rename over path, fsync of the directory; a crash at any point leaves
 * either the old file or the whole new one under path, and at worst a
 * temporary file. Returns DP_OK or DP_ERR_IO (the temporary file removed). */
dp_status dp_write_file_atomic(const char *path, const void *data, size_t len, const char *field, dp_error *err);

/* Nonzero if name is a temporary file of dp_write_file_atomic (".tmp." in it). */
int dp_is_atomic_tmp(const char *name);

#endif
