/* dp_error.c - filling dp_error values. */
#include "dp_error.h"

#include <stdarg.h>
#include <stdio.h>
#include <string.h>

dp_status dp_fail(dp_error *err, dp_status code, const char *field, const char *fmt, ...)
{
    if (!err)
        return code;
    err->code = code;
    snprintf(err->field, sizeof err->field, "%s", field ? field : "");
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(err->message, sizeof err->message, fmt, ap);
    va_end(ap);
    return code;
}

const char *dp_error_reason(const dp_error *err, const char *field)
{
    size_t fl = strlen(field);
    return strncmp(err->message, field, fl) == 0 && err->message[fl] == ':' ? err->message + fl + 2 : err->message;
}

void dp_error_clear(dp_error *err)
{
    if (!err)
        return;
    err->code = DP_OK;
    err->field[0] = '\0';
    err->message[0] = '\0';
}

const char *dp_status_name(dp_status code)
{
    switch (code) {
    case DP_OK: return "ok";
    case DP_ERR_INVALID: return "invalid";
    case DP_ERR_UNPROCESSABLE: return "unprocessable";
    case DP_ERR_IO: return "io";
    case DP_ERR_NOMEM: return "nomem";
    case DP_ERR_TOO_LARGE: return "too_large";
    case DP_ERR_CANCELLED: return "cancelled";
    case DP_ERR_INTERNAL: return "internal";
    }
    return "unknown";
}
