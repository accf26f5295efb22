/* dp_error.h - error values shared by every core module.
 *
 * A function that can fail returns one of the dp_status codes and, when given a
 * non-NULL dp_error, fills it with a message and (for input errors) the field. */
#ifndef DP_ERROR_H
#define DP_ERROR_H

#ifdef __cplusplus
extern "C" {
#endif

typedef enum dp_status {
    DP_OK = 0,
    DP_ERR_INVALID = 1,      /* bad input: a field is malformed or out of range (HTTP 400) */
    DP_ERR_UNPROCESSABLE = 2,/* valid input describing an impossible scene (HTTP 422) */
    DP_ERR_IO = 3,           /* a file cannot be read or written */
    DP_ERR_NOMEM = 4,        /* allocation failed */
    DP_ERR_TOO_LARGE = 5,    /* a size limit was exceeded (HTTP 413) */
    DP_ERR_CANCELLED = 6,    /* the caller asked to stop */
    DP_ERR_INTERNAL = 7      /* a bug: never for bad input */
} dp_status;

typedef struct dp_error {
    dp_status code;
    char field[128];   /* offending field, e.g. "geometry[2].opacity"; "" if none */
    char message[256]; /* human readable, names the field and the limit */
} dp_error;

/* Fills err (if non-NULL) and returns code. fmt is printf-style. */
dp_status dp_fail(dp_error *err, dp_status code, const char *field, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;

/* err's message without a leading "field: " (for a caller that names the
 * field itself). */
const char *dp_error_reason(const dp_error *err, const char *field);

/* Returns the status of x from the calling function unless it is DP_OK. */
#define DP_TRY(x)               \
    do {                        \
        dp_status dp_try_ = (x); \
        if (dp_try_ != DP_OK)   \
            return dp_try_;     \
    } while (0)

/* Clears err to DP_OK with empty strings. */
void dp_error_clear(dp_error *err);

/* Short stable name of a status ("invalid", "io", ...). */
const char *dp_status_name(dp_status code);

#ifdef __cplusplus
}
#endif
#endif
