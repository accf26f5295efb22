/* fileio.h - reading a whole file into memory, bounded. */
#ifndef DP_FILEIO_H
#define DP_FILEIO_H

#include <stddef.h>

#include "dp_error.h"

/* Reads path into a malloc'ed buffer (*buf, NUL-terminated, *len bytes without
 * the NUL). Returns DP_OK, DP_ERR_IO (unreadable; message names the path) or
 * DP_ERR_TOO_LARGE (more than max bytes); `field` names the field in errors. */
dp_status dp_read_file(const char *path, size_t max, const char *field, char **buf, size_t *len, dp_error *err);

#endif
