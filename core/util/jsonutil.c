/* jsonutil.c - validating cJSON accessors. cJSON parses "nan"/"inf" as
 * invalid JSON, but 1e999 becomes inf: the finiteness checks catch it. */
#include "jsonutil.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

const char *dp_json_path(char *buf, size_t n, const char *prefix, const char *key)
{
    if (prefix && prefix[0])
        snprintf(buf, n, "%s.%s", prefix, key);
    else
        snprintf(buf, n, "%s", key);
    return buf;
}

dp_status dp_json_check_keys(const cJSON *obj, const char *const *allowed, const char *prefix, dp_error *err)
{
    char path[160];
    for (const cJSON *it = obj ? obj->child : NULL; it; it = it->next) {
        int ok = 0;
        for (const char *const *a = allowed; *a; a++)
            if (it->string && strcmp(it->string, *a) == 0)
                ok = 1;
        if (!ok)
            return dp_fail(err, DP_ERR_INVALID, dp_json_path(path, sizeof path, prefix, it->string ? it->string : "?"),
                           "unknown field %s", path);
    }
    return DP_OK;
}

dp_status dp_json_num(const cJSON *obj, const char *key, double def, double lo, double hi, double *out,
                      const char *prefix, dp_error *err)
{
    char path[160];
    const cJSON *it = cJSON_GetObjectItemCaseSensitive(obj, key);
    if (!it) {
        *out = def;
        return DP_OK;
    }
    dp_json_path(path, sizeof path, prefix, key);
    if (!cJSON_IsNumber(it))
        return dp_fail(err, DP_ERR_INVALID, path, "%s must be a number", path);
    double v = it->valuedouble;
    if (!isfinite(v))
        return dp_fail(err, DP_ERR_INVALID, path, "%s must be finite", path);
    if (v < lo || v > hi)
        return dp_fail(err, DP_ERR_INVALID, path, "%s must be in [%g, %g]", path, lo, hi);
    *out = v;
    return DP_OK;
}

dp_status dp_json_int(const cJSON *obj, const char *key, int64_t def, int64_t lo, int64_t hi, int64_t *out,
                      const char *prefix, dp_error *err)
{
    char path[160];
    double v;
    dp_status st = dp_json_num(obj, key, (double)def, (double)lo, (double)hi, &v, prefix, err);
    if (st != DP_OK)
        return st;
    if (v != floor(v))
        return dp_fail(err, DP_ERR_INVALID, dp_json_path(path, sizeof path, prefix, key), "%s must be an integer",
                       path);
    *out = (int64_t)v;
    return DP_OK;
}

dp_status dp_json_vec3(const cJSON *obj, const char *key, dp_vec3 def, dp_vec3 *out, const char *prefix,
                       dp_error *err)
{
    char path[160];
    const cJSON *it = cJSON_GetObjectItemCaseSensitive(obj, key);
    if (!it) {
        *out = def;
        return DP_OK;
    }
    dp_json_path(path, sizeof path, prefix, key);
    if (!cJSON_IsArray(it) || cJSON_GetArraySize(it) != 3)
        return dp_fail(err, DP_ERR_INVALID, path, "%s must be an array of 3 numbers", path);
    float c[3];
    for (int i = 0; i < 3; i++) {
        const cJSON *e = cJSON_GetArrayItem(it, i);
        if (!cJSON_IsNumber(e))
            return dp_fail(err, DP_ERR_INVALID, path, "%s must be an array of 3 numbers", path);
        /* Bounded as the float it becomes: 3e38 rounds to a float just above
         * 3e38, which a scene file would write and then refuse. */
        double v = e->valuedouble;
        if (!isfinite(v) || fabs(v) > 3.0e38 * 1.001 || fabsf((float)v) > 3.0e38f)
            return dp_fail(err, DP_ERR_INVALID, path, "%s must be finite", path);
        c[i] = (float)v;
    }
    *out = v3(c[0], c[1], c[2]);
    return DP_OK;
}

dp_status dp_json_str(const cJSON *obj, const char *key, const char *def, char *buf, size_t n,
                      const char *prefix, dp_error *err)
{
    char path[160];
    const cJSON *it = cJSON_GetObjectItemCaseSensitive(obj, key);
    if (!it) {
        snprintf(buf, n, "%s", def ? def : "");
        return DP_OK;
    }
    dp_json_path(path, sizeof path, prefix, key);
    if (!cJSON_IsString(it) || !it->valuestring)
        return dp_fail(err, DP_ERR_INVALID, path, "%s must be a string", path);
    if (strlen(it->valuestring) >= n)
        return dp_fail(err, DP_ERR_INVALID, path, "%s is longer than %zu bytes", path, n - 1);
    snprintf(buf, n, "%s", it->valuestring);
    return DP_OK;
}

dp_status dp_json_bool(const cJSON *obj, const char *key, int def, int *out, const char *prefix, dp_error *err)
{
    char path[160];
    const cJSON *it = cJSON_GetObjectItemCaseSensitive(obj, key);
    if (!it) {
        *out = def;
        return DP_OK;
    }
    if (!cJSON_IsBool(it))
        return dp_fail(err, DP_ERR_INVALID, dp_json_path(path, sizeof path, prefix, key), "%s must be true or false",
                       path);
    *out = cJSON_IsTrue(it);
    return DP_OK;
}
