/* api.h - the HTTP/JSON contract of API.md as pure functions over request and
 * response values: routing, error bodies, render-request parsing, the JSON
 * views of scenes, jobs and statistics. Nothing here touches a socket or a
 * thread; server/ feeds requests in and writes responses out. */
#ifndef API_H
#define API_H

#include <stddef.h>
#include <stdint.h>

#include <cjson/cJSON.h>

#include "core/dapple.h"

/* Limits of API.md (defaults; the server's flags may change the body limits). */
#define API_MAX_JSON_BODY (1u << 20)
#define API_MAX_FILE_BODY (256u << 20)
#define API_MAX_HEADERS 8
#define API_MAX_QUERY 64
#define API_MAX_ID 128

/* Error codes of API.md, plus method_not_allowed (405), forbidden (403) and
 * misdirected_request (421). */
typedef enum api_code {
    API_BAD_REQUEST = 0,
    API_UNAUTHORIZED,
    API_NOT_FOUND,
    API_METHOD_NOT_ALLOWED,
    API_CONFLICT,
    API_TOO_LARGE,
    API_UNSUPPORTED_MEDIA_TYPE,
    API_UNPROCESSABLE,
    API_INTERNAL,
    API_BUSY,
    API_FORBIDDEN,  /* 403: a cross-origin page may not change state (extension) */
    API_MISDIRECTED,/* 421: the Host header names another server (extension) */
    API_NCODES
} api_code;

typedef struct api_kv {
    const char *key;
    const char *value; /* may be NULL ("?flag") */
} api_kv;

typedef struct api_header {
    char name[32];
    char *value; /* malloc'ed */
} api_header;

/* A response: status, content type, owned body, extra headers. */
typedef struct api_response {
    int status;
    char content_type[64];
    char *body; /* malloc'ed (or NULL), body_len bytes */
    size_t body_len;
    api_header headers[API_MAX_HEADERS];
    int nheaders;
} api_response;

/* ---- api_http.c: responses and errors ---- */

/* Zeroes r (status 500, no body). */
void api_response_init(api_response *r);

/* Frees the body and header values and re-initialises r. */
void api_response_free(api_response *r);

/* Moves src into dst (dst freed first); src is left initialised. */
void api_response_move(api_response *dst, api_response *src);

/* Adds (or replaces) a header; printf-style value. Returns 0, or -1 if the table is full. */
int api_response_header(api_response *r, const char *name, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));

/* Value of header `name` in r, or NULL. */
const char *api_response_get_header(const api_response *r, const char *name);

/* Sets status and a JSON body printed from obj, which is deleted. Returns 0, -1 out of memory (then a 500). */
int api_response_json(api_response *r, int status, cJSON *obj);

/* Sets status and a copy of text as body with the given content type. */
int api_response_text(api_response *r, int status, const char *content_type, const char *text, size_t len);

/* Sets status and takes ownership of the malloc'ed buffer buf. */
void api_response_take(api_response *r, int status, const char *content_type, void *buf, size_t len);

/* Fills r with the error body of API.md: {"error":{"code","message","field"}};
 * field may be NULL or "" (then null). */
void api_error(api_response *r, api_code code, const char *field, const char *fmt, ...)
    __attribute__((format(printf, 4, 5)));

/* The 503 busy error with Retry-After: retry_s. */
void api_error_busy(api_response *r, int retry_s, const char *fmt, ...) __attribute__((format(printf, 3, 4)));

/* Fills r from a core error (DP_ERR_INVALID -> 400, UNPROCESSABLE/IO -> 422, TOO_LARGE/NOMEM -> 413, ...). */
void api_error_from_dp(api_response *r, const dp_error *err);

/* HTTP status and stable name of a code. */
int api_code_status(api_code code);
const char *api_code_name(api_code code);

/* The API code a core status maps to. */
api_code api_code_from_dp(dp_status st);

/* ---- api_route.c: routing ---- */

typedef enum api_route_id {
    API_R_INDEX = 0,  /* GET / */
    API_R_HEALTHZ,    /* GET /healthz */
    API_R_READYZ,     /* GET /readyz */
    API_R_METRICS,    /* GET /metrics */
    API_R_SCENES,     /* GET, POST /v1/scenes */
    API_R_SCENE,      /* GET, DELETE /v1/scenes/{id} */
    API_R_RENDERS,    /* POST /v1/renders */
    API_R_RENDER_GET, /* GET /v1/render */
    API_R_JOB,        /* GET, DELETE /v1/jobs/{id} */
    API_R_JOB_IMAGE,  /* GET /v1/jobs/{id}/image */
    API_R_SCENE_FILE, /* GET, PUT /v1/scenes/{id}/prefiltered */
    API_R_ACCURACY,   /* GET /v1/scenes/{id}/accuracy: the error-vs-time curve (issue 15) */
    API_R_NROUTES
} api_route_id;

typedef struct api_route {
    api_route_id id;
    const char *name; /* template, e.g. "/v1/scenes/{id}": the metrics label */
    char arg[API_MAX_ID]; /* the {id} segment, "" if none */
    int body;         /* 1 if the route reads a JSON body */
    int file_body;    /* 1 if it reads a binary scene file (application/octet-stream) */
} api_route;

/* Matches method and (percent-decoded) path. Returns 0 with *r filled, or -1
 * with e filled: 404 not_found for an unknown path, 405 (with Allow) for a known
 * path and a wrong method. HEAD is accepted wherever GET is. */
int api_route_match(const char *method, const char *path, api_route *r, api_response *e);

/* Metrics label for a request that matched no route. */
#define API_ROUTE_UNMATCHED "unmatched"

/* Nonzero if method changes state (POST, PUT, PATCH, DELETE): those need the token. */
int api_method_mutates(const char *method);

/* Checks an Authorization header value against token (constant time).
 * Returns 1 if it is exactly "Bearer TOKEN". */
int api_auth_ok(const char *authorization, const char *token);

/* Checks a request Content-Type for a scene-file body: application/octet-stream
 * (parameters ignored). Returns 0, or -1 with a 415 naming Content-Type in e. */
int api_check_file_type(const char *content_type, api_response *e);

/* Checks a request Content-Type for a JSON body: application/json or
 * application/...+json (parameters ignored). Absent, text/plain and form types
 * are refused, since a web page can send those cross-site without asking.
 * Returns 0, or -1 with a 415 naming Content-Type in e. */
int api_check_json_type(const char *content_type, api_response *e);

/* ---- api_render.c: render requests ---- */

#define API_FMT_JSON DP_IMG_UNKNOWN /* "format": "json": statistics only */

/* Bounds of the planner's goals (extensions of API.md, issue 15). */
#define API_MIN_TARGET_RMSE 1e-6
#define API_MIN_TIME_BUDGET_MS 1e-3
#define API_MAX_TIME_BUDGET_MS 1e9

typedef struct api_render_req {
    char scene[API_MAX_ID];
    dp_render_params params; /* cancel and tiles_done are left NULL */
    dp_goal goal;            /* target_rmse, time_budget_ms or mode auto; kind NONE for a plain render */
    dp_autoplan autoplan;    /* what api_render_plan_goal chose (goal NONE until then) */
    int force;
    int async;
    dp_image_format format; /* API_FMT_JSON for statistics only */
} api_render_req;

/* Reads "scene" (default "default") from a render request object and checks that
 * every key is known. Returns DP_OK or DP_ERR_INVALID naming the field. */
dp_status api_render_scene_ref(const cJSON *req, char *scene, size_t n, dp_error *err);

/* Fills r from the request over the scene's defaults and validates it against the
 * scene and API.md's limits (dp_render_validate). Returns DP_OK, DP_ERR_INVALID or
 * DP_ERR_TOO_LARGE naming the field. */
dp_status api_render_parse(const cJSON *req, const dp_scene *s, api_render_req *r, dp_error *err);

/* Turns flat query parameters (scene=..., camera.eye=0,3,10, tile=x,y,w,h or
 * tile.x=..., force=true) into a render request object. Returns a new cJSON
 * object, or NULL with err naming the parameter. */
cJSON *api_render_query_to_json(const api_kv *q, int n, dp_error *err);

/* Parses a JSON body into an object. Returns a new cJSON (caller deletes) or NULL with a 400 in err. */
cJSON *api_parse_json_body(const char *body, size_t len, dp_error *err);

/* MIME type of a render response format. */
const char *api_render_mime(dp_image_format fmt);

/* ---- api_plan.c: target_rmse, time_budget_ms, mode auto (issue 15) ---- */

/* Plans a request whose goal is set (nothing to do for DP_GOAL_NONE): runs the
 * pilot on s, chooses into r->autoplan, and sets r->params' mode and rays
 * (estimate_error on).
 * max_total_rays bounds the plan (0: API.md's 2^34). Returns DP_OK, or
 * DP_ERR_UNPROCESSABLE naming target_rmse / time_budget_ms with the smallest
 * reachable error or time, or a validation error. */
dp_status api_render_plan_goal(const dp_scene *s, api_render_req *r, uint64_t max_total_rays, dp_error *err);

/* The "planner" object of a planned render's statistics. Returns a new object (NULL out of memory). */
cJSON *api_autoplan_json(const dp_autoplan *ap);

/* Adds predicted_rmse, pilot_seconds and plan.planner to a stats object (nothing for an unplanned render). */
void api_stats_add_plan(cJSON *stats, const dp_autoplan *ap);

/* Appends "; planner: WHY" (why the plan won) to the plan line in buf (n bytes in all). Returns buf. */
const char *api_plan_text_goal(const dp_autoplan *ap, char *buf, size_t n);

/* Turns the query of GET /v1/scenes/{id}/accuracy (the render query's fields but
 * scene, rays, target_rmse, time_budget_ms) into a render request for scene id.
 * Returns a new object, or NULL with err naming the parameter. */
cJSON *api_accuracy_query_to_json(const char *id, const api_kv *q, int n, dp_error *err);

/* The body of GET /v1/scenes/{id}/accuracy: the pilot's points and the fit, per
 * mode, for request p. Returns a new object (NULL out of memory). */
cJSON *api_accuracy_json(const dp_pilot *pilot, const dp_render_params *p);

/* ---- api_json.c: JSON views ---- */

/* What the registry knows of a scene at the moment of the view. */
typedef struct api_scene_view {
    const char *id, *name, *state; /* state: loading|prefiltering|ready|failed */
    const dp_error *error;         /* NULL unless failed */
    const dp_scene *scene;         /* NULL unless state is ready */
    uint32_t triangles;            /* known once loaded (0 before) */
    size_t bytes;
    double load_seconds, prepare_seconds;
    int renders;                   /* renders holding it now */
    const char *source;            /* built, cache, peer, upload; NULL until ready */
    double source_seconds;         /* how long getting it from there took */
} api_scene_view;

/* The scene summary of API.md. Returns a new object (NULL out of memory). */
cJSON *api_scene_summary(const api_scene_view *v);

/* Compact statistics of a finished render (X-Dapple-Stats and job "stats"). */
cJSON *api_stats_json(const dp_render_stats *st, const dp_plan *plan, const dp_render_params *p, double wall_s);

/* One-line, header-safe description of the plan (X-Dapple-Plan) into buf. */
const char *api_plan_text(const dp_plan *plan, const dp_render_params *p, char *buf, size_t n);

/* The /healthz body. */
cJSON *api_health_json(const char *version, double uptime_s);

/* v as printf's "%.*f" with `decimals` places prints it (NaN and infinities
 * unchanged), so that a cJSON number carries the value a fixed-point field had. */
double api_json_fixed(double v, int decimals);

/* Adds to o the stop rule a render used: "lambda" and "band" where its rays
 * stopped by prefilter.lambda (the one "auto" chose, or the one asked), "lambda"
 * 0 where "auto" chose to stop nowhere; nothing where no ray could stop. */
void api_json_add_stop_rule(cJSON *o, const dp_plan *plan, const dp_render_stats *st);

/* Prints obj compactly into a malloc'ed string with every byte a header may
 * carry (control characters escaped by JSON already). Returns NULL out of memory. */
char *api_json_compact(const cJSON *obj);

/* ---- api_canon.c: canonical JSON for content hashes ---- */

/* Canonical text of a JSON value: object keys sorted bytewise, no whitespace,
 * numbers as %.17g, strings escaped the same way every time. Returns a malloc'ed
 * string (*len bytes) or NULL out of memory. */
char *api_canonical_json(const cJSON *v, size_t *len);

/* ---- the web page (clients/web/, embedded by clients/web/embed.sh) ---- */

/* The HTML page served at GET / (NUL-terminated), built from clients/web/index.html. */
extern const char api_index_html[];

#endif
