/* jsonutil.h - typed, validating reads of cJSON values that name the field on error. */
#ifndef DP_JSONUTIL_H
#define DP_JSONUTIL_H

#include <cjson/cJSON.h>
#include <stddef.h>
#include <stdint.h>

#include "dp_error.h"
#include "vec.h"

/* Builds "prefix.key" (or "key" if prefix is empty) into buf. */
const char *dp_json_path(char *buf, size_t n, const char *prefix, const char *key);

/* Fails with DP_ERR_INVALID naming the first member of obj whose key is not in
 * the NULL-terminated list `allowed`. */
dp_status dp_json_check_keys(const cJSON *obj, const char *const *allowed, const char *prefix, dp_error *err);

/* Reads obj[key] as a finite number in [lo, hi] into *out; *out = def if absent.
 * Fails (naming prefix.key) on a wrong type, NaN/Inf or out of range. */
dp_status dp_json_num(const cJSON *obj, const char *key, double def, double lo, double hi, double *out,
                      const char *prefix, dp_error *err);

/* Same for an integer (a number with no fractional part). */
dp_status dp_json_int(const cJSON *obj, const char *key, int64_t def, int64_t lo, int64_t hi, int64_t *out,
                      const char *prefix, dp_error *err);

/* Reads obj[key] as an array of 3 finite numbers; *present says if it was there. */
dp_status dp_json_vec3(const cJSON *obj, const char *key, dp_vec3 def, dp_vec3 *out, const char *prefix,
                       dp_error *err);

/* Reads obj[key] as a string of at most n-1 bytes into buf; def if absent. */
dp_status dp_json_str(const cJSON *obj, const char *key, const char *def, char *buf, size_t n,
                      const char *prefix, dp_error *err);

/* Reads obj[key] as a boolean; def if absent. */
dp_status dp_json_bool(const cJSON *obj, const char *key, int def, int *out, const char *prefix, dp_error *err);

#endif
