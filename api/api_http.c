/* api_http.c - response values and the error bodies of API.md. */
#define _GNU_SOURCE /* vasprintf */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include "api.h"

static const struct {
    const char *name;
    int status;
} CODES[API_NCODES] = {
    [API_BAD_REQUEST] = {"bad_request", 400},
    [API_UNAUTHORIZED] = {"unauthorized", 401},
    [API_NOT_FOUND] = {"not_found", 404},
    [API_METHOD_NOT_ALLOWED] = {"method_not_allowed", 405},
    [API_CONFLICT] = {"conflict", 409},
    [API_TOO_LARGE] = {"too_large", 413},
    [API_UNSUPPORTED_MEDIA_TYPE] = {"unsupported_media_type", 415},
    [API_UNPROCESSABLE] = {"unprocessable", 422},
    [API_INTERNAL] = {"internal", 500},
    [API_BUSY] = {"busy", 503},
    [API_FORBIDDEN] = {"forbidden", 403},
    [API_MISDIRECTED] = {"misdirected_request", 421},
};

int api_code_status(api_code code) { return code < API_NCODES ? CODES[code].status : 500; }

const char *api_code_name(api_code code) { return code < API_NCODES ? CODES[code].name : "internal"; }

api_code api_code_from_dp(dp_status st)
{
    switch (st) {
    case DP_ERR_INVALID: return API_BAD_REQUEST;
    case DP_ERR_UNPROCESSABLE:
    case DP_ERR_IO: return API_UNPROCESSABLE;
    case DP_ERR_TOO_LARGE:
    case DP_ERR_NOMEM: return API_TOO_LARGE;
    case DP_ERR_CANCELLED: return API_CONFLICT;
    default: return API_INTERNAL;
    }
}

void api_response_init(api_response *r)
{
    memset(r, 0, sizeof *r);
    r->status = 500;
}

void api_response_free(api_response *r)
{
    free(r->body);
    for (int i = 0; i < r->nheaders; i++)
        free(r->headers[i].value);
    api_response_init(r);
}

void api_response_move(api_response *dst, api_response *src)
{
    if (dst == src)
        return;
    api_response_free(dst);
    *dst = *src;
    api_response_init(src);
}

int api_response_header(api_response *r, const char *name, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    char *v = NULL;
    int n = vasprintf(&v, fmt, ap);
    va_end(ap);
    if (n < 0)
        return -1;
    /* Header values never carry CR or LF, whatever they were built from. */
    for (char *c = v; *c; c++)
        if (*c == '\r' || *c == '\n')
            *c = ' ';
    for (int i = 0; i < r->nheaders; i++)
        if (strcasecmp(r->headers[i].name, name) == 0) {
            free(r->headers[i].value);
            r->headers[i].value = v;
            return 0;
        }
    if (r->nheaders >= API_MAX_HEADERS) {
        free(v);
        return -1;
    }
    snprintf(r->headers[r->nheaders].name, sizeof r->headers[0].name, "%s", name);
    r->headers[r->nheaders++].value = v;
    return 0;
}

const char *api_response_get_header(const api_response *r, const char *name)
{
    for (int i = 0; i < r->nheaders; i++)
        if (strcasecmp(r->headers[i].name, name) == 0)
            return r->headers[i].value;
    return NULL;
}

int api_response_text(api_response *r, int status, const char *content_type, const char *text, size_t len)
{
    char *b = malloc(len + 1);
    if (!b) {
        r->status = 500;
        return -1;
    }
    memcpy(b, text, len);
    b[len] = '\0';
    api_response_take(r, status, content_type, b, len);
    return 0;
}

void api_response_take(api_response *r, int status, const char *content_type, void *buf, size_t len)
{
    free(r->body);
    r->body = buf;
    r->body_len = len;
    r->status = status;
    snprintf(r->content_type, sizeof r->content_type, "%s", content_type);
}

int api_response_json(api_response *r, int status, cJSON *obj)
{
    char *s = obj ? cJSON_PrintUnformatted(obj) : NULL;
    cJSON_Delete(obj);
    if (!s) {
        static const char oom[] = "{\"error\":{\"code\":\"internal\",\"message\":\"out of memory\",\"field\":null}}";
        api_response_text(r, 500, "application/json", oom, sizeof oom - 1);
        return -1;
    }
    size_t n = strlen(s);
    /* A trailing newline makes curl output readable; JSON does not mind. */
    char *t = realloc(s, n + 2);
    if (t) {
        t[n++] = '\n';
        t[n] = '\0';
        s = t;
    }
    api_response_take(r, status, "application/json", s, n);
    return 0;
}

/* Builds the error body; shared by the variadic front ends. */
static void verror(api_response *r, api_code code, const char *field, const char *fmt, va_list ap)
{
    char msg[512];
    vsnprintf(msg, sizeof msg, fmt, ap);
    cJSON *root = cJSON_CreateObject(), *e = cJSON_AddObjectToObject(root, "error");
    if (e) {
        cJSON_AddStringToObject(e, "code", api_code_name(code));
        cJSON_AddStringToObject(e, "message", msg);
        if (field && field[0])
            cJSON_AddStringToObject(e, "field", field);
        else
            cJSON_AddNullToObject(e, "field");
    }
    api_response_json(r, api_code_status(code), root);
}

void api_error(api_response *r, api_code code, const char *field, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    verror(r, code, field, fmt, ap);
    va_end(ap);
}

void api_error_busy(api_response *r, int retry_s, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    verror(r, API_BUSY, NULL, fmt, ap);
    va_end(ap);
    api_response_header(r, "Retry-After", "%d", retry_s > 0 ? retry_s : 1);
}

void api_error_from_dp(api_response *r, const dp_error *err)
{
    api_error(r, api_code_from_dp(err->code), err->field, "%s", err->message[0] ? err->message : "error");
}
