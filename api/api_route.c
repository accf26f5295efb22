/* api_route.c - which endpoint of API.md a method and path name, the token
 * check and the JSON content-type check. */
#include <stdio.h>
#include <string.h>
#include <strings.h>

#include "api.h"

enum { M_GET = 1, M_POST = 2, M_PUT = 4, M_DELETE = 8 };

typedef struct route_def {
    api_route_id id;
    const char *name;   /* template; "{id}" marks the captured segment */
    int methods;
    int body_methods;   /* methods for which a JSON body is read */
    int file_methods;   /* methods for which a binary scene file is read */
} route_def;

/* Order matters only for readability: templates never overlap. */
static const route_def ROUTES[] = {
    {API_R_INDEX, "/", M_GET, 0, 0},
    {API_R_HEALTHZ, "/healthz", M_GET, 0, 0},
    {API_R_READYZ, "/readyz", M_GET, 0, 0},
    {API_R_METRICS, "/metrics", M_GET, 0, 0},
    {API_R_SCENES, "/v1/scenes", M_GET | M_POST, M_POST, 0},
    {API_R_SCENE, "/v1/scenes/{id}", M_GET | M_DELETE, 0, 0},
    {API_R_RENDERS, "/v1/renders", M_POST, M_POST, 0},
    {API_R_RENDER_GET, "/v1/render", M_GET, 0, 0},
    {API_R_JOB, "/v1/jobs/{id}", M_GET | M_DELETE, 0, 0},
    {API_R_JOB_IMAGE, "/v1/jobs/{id}/image", M_GET, 0, 0},
    {API_R_SCENE_FILE, "/v1/scenes/{id}/prefiltered", M_GET | M_PUT, 0, M_PUT},
    {API_R_ACCURACY, "/v1/scenes/{id}/accuracy", M_GET, 0, 0},
};

static int method_bit(const char *m)
{
    if (!strcmp(m, "GET") || !strcmp(m, "HEAD"))
        return M_GET;
    if (!strcmp(m, "POST"))
        return M_POST;
    if (!strcmp(m, "PUT"))
        return M_PUT;
    if (!strcmp(m, "DELETE"))
        return M_DELETE;
    return 0;
}

/* A path segment that may be a scene id, scene name or job id. */
static int id_ok(const char *s, size_t n)
{
    if (n == 0 || n >= API_MAX_ID)
        return 0;
    for (size_t i = 0; i < n; i++) {
        char c = s[i];
        if (!((c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '-' || c == '_' ||
              c == '.'))
            return 0;
    }
    return 1;
}

/* Matches path against one template; fills arg for "{id}". */
static int match(const char *tmpl, const char *path, size_t plen, char *arg)
{
    const char *brace = strstr(tmpl, "{id}");
    if (!brace)
        return strlen(tmpl) == plen && strncmp(tmpl, path, plen) == 0;
    size_t pre = (size_t)(brace - tmpl);
    const char *post = brace + 4;
    size_t postlen = strlen(post);
    if (plen < pre + postlen + 1 || strncmp(path, tmpl, pre) != 0 || strncmp(path + plen - postlen, post, postlen))
        return 0;
    const char *seg = path + pre;
    size_t seglen = plen - pre - postlen;
    if (memchr(seg, '/', seglen) || !id_ok(seg, seglen))
        return 0;
    memcpy(arg, seg, seglen);
    arg[seglen] = '\0';
    return 1;
}

int api_route_match(const char *method, const char *path, api_route *r, api_response *e)
{
    memset(r, 0, sizeof *r);
    r->name = API_ROUTE_UNMATCHED;
    size_t plen = strlen(path);
    if (plen > 1 && path[plen - 1] == '/')
        plen--; /* one trailing slash is forgiven */
    int m = method_bit(method);
    for (size_t i = 0; i < sizeof ROUTES / sizeof ROUTES[0]; i++) {
        char arg[API_MAX_ID] = "";
        if (!match(ROUTES[i].name, path, plen, arg))
            continue;
        r->name = ROUTES[i].name;
        if (!(ROUTES[i].methods & m)) {
            char allow[64] = "";
            static const char *names[] = {"GET, HEAD", "POST", "PUT", "DELETE"};
            for (int b = 0; b < 4; b++)
                if (ROUTES[i].methods & (1 << b))
                    snprintf(allow + strlen(allow), sizeof allow - strlen(allow), "%s%s", allow[0] ? ", " : "",
                             names[b]);
            api_error(e, API_METHOD_NOT_ALLOWED, NULL, "%s does not accept %s (allowed: %s)", ROUTES[i].name,
                      method, allow);
            api_response_header(e, "Allow", "%s", allow);
            return -1;
        }
        r->id = ROUTES[i].id;
        r->body = (ROUTES[i].body_methods & m) != 0;
        r->file_body = (ROUTES[i].file_methods & m) != 0;
        snprintf(r->arg, sizeof r->arg, "%s", arg);
        return 0;
    }
    api_error(e, API_NOT_FOUND, NULL, "no endpoint %s %s", method, path);
    return -1;
}

int api_method_mutates(const char *method)
{
    return !strcmp(method, "POST") || !strcmp(method, "PUT") || !strcmp(method, "DELETE") ||
           !strcmp(method, "PATCH");
}

int api_auth_ok(const char *authorization, const char *token)
{
    if (!authorization || !token || strncasecmp(authorization, "Bearer ", 7) != 0)
        return 0;
    const char *given = authorization + 7;
    while (*given == ' ')
        given++;
    size_t gl = strlen(given), tl = strlen(token);
    while (gl > 0 && given[gl - 1] == ' ')
        gl--;
    /* Constant time in the token's length: no early exit on the first mismatch. */
    unsigned diff = (unsigned)(gl != tl);
    for (size_t i = 0; i < tl; i++)
        diff |= (unsigned char)token[i] ^ (unsigned char)(i < gl ? given[i] : 0);
    return diff == 0 && tl > 0;
}

/* The media type of a Content-Type value (parameters and spaces cut) into base[n]. */
static void media_type(const char *ct, char *base, size_t n)
{
    size_t len = strcspn(ct, ";");
    if (len >= n)
        len = n - 1;
    memcpy(base, ct, len);
    base[len] = '\0';
    while (len > 0 && (base[len - 1] == ' ' || base[len - 1] == '\t'))
        base[--len] = '\0';
}

int api_check_file_type(const char *ct, api_response *e)
{
    char base[128];
    media_type(ct ? ct : "", base, sizeof base);
    if (strcasecmp(base, "application/octet-stream") == 0)
        return 0;
    if (!base[0])
        api_error(e, API_UNSUPPORTED_MEDIA_TYPE, "Content-Type",
                  "a prefiltered scene file is sent with Content-Type: application/octet-stream");
    else
        api_error(e, API_UNSUPPORTED_MEDIA_TYPE, "Content-Type",
                  "a prefiltered scene file is sent as application/octet-stream, not %.100s", base);
    return -1;
}

int api_check_json_type(const char *ct, api_response *e)
{
    char base[128];
    media_type(ct ? ct : "", base, sizeof base);
    size_t n = strlen(base);
    if (strcasecmp(base, "application/json") == 0 ||
        (n > 17 && strncasecmp(base, "application/", 12) == 0 && strcasecmp(base + n - 5, "+json") == 0))
        return 0;
    if (!base[0])
        api_error(e, API_UNSUPPORTED_MEDIA_TYPE, "Content-Type",
                  "this endpoint takes a JSON body with Content-Type: application/json");
    else
        api_error(e, API_UNSUPPORTED_MEDIA_TYPE, "Content-Type", "this endpoint takes application/json, not %.100s",
                  base);
    return -1;
}
