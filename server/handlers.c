/* handlers.c - one function per endpoint of API.md: api/ parses and formats,
 * the registry and the scheduler do the work. Runs on the HTTP threads, so
 * nothing here may take long: renders, planners' pilots and scene loads are
 * handed off. */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "core/dapple.h"
#include "srv.h"

double srv_uptime(const srv *s) { return dp_now_seconds() - s->t_start; }

void srv_log(const char *level, cJSON *extra, const char *fmt, ...)
{
    char msg[512], ts[40];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    struct timespec now;
    clock_gettime(CLOCK_REALTIME, &now);
    struct tm tm;
    gmtime_r(&now.tv_sec, &tm);
    size_t tl = strftime(ts, sizeof ts, "%Y-%m-%dT%H:%M:%S", &tm);
    snprintf(ts + tl, sizeof ts - tl, ".%03ldZ", now.tv_nsec / 1000000L);
    cJSON *line = cJSON_CreateObject();
    int ok = line && cJSON_AddStringToObject(line, "ts", ts) && cJSON_AddStringToObject(line, "level", level) &&
             cJSON_AddStringToObject(line, "msg", msg);
    /* extra's members move over in order: key order is part of what a log reader sees. */
    for (cJSON *it = extra ? extra->child : NULL, *next; ok && it; it = next) {
        next = it->next;
        char *key = it->string ? strdup(it->string) : NULL;
        cJSON_DetachItemViaPointer(extra, it);
        ok = key && cJSON_AddItemToObject(line, key, it);
        if (!ok)
            cJSON_Delete(it);
        free(key);
    }
    cJSON_Delete(extra);
    char *text = ok ? cJSON_PrintUnformatted(line) : NULL;
    cJSON_Delete(line);
    /* One call per line: lines from many threads never interleave. */
    if (text)
        fprintf(stderr, "%s\n", text);
    else
        fprintf(stderr, "{\"ts\":\"%s\",\"level\":\"%s\",\"msg\":\"(out of memory for a log line)\"}\n", ts,
                level);
    free(text);
}

/* Value of query parameter key, or NULL. */
static const char *query_get(const srv_request *rq, const char *key)
{
    for (int i = 0; i < rq->nquery; i++)
        if (strcmp(rq->query[i].key, key) == 0)
            return rq->query[i].value ? rq->query[i].value : "";
    return NULL;
}

static int truthy(const char *v) { return v && (!v[0] || !strcmp(v, "1") || !strcmp(v, "true") || !strcmp(v, "yes")); }

static void h_health(srv *s, api_response *resp)
{
    cJSON *o = api_health_json(DAPPLE_VERSION, srv_uptime(s));
    int counts[5], busy;
    srv_jobs_counts(s->jobs, counts, &busy);
    cJSON_AddNumberToObject(o, "workers", s->cfg.workers);
    cJSON_AddStringToObject(o, "isa", dp_isa_name(dp_isa_active()));
    cJSON_AddNumberToObject(o, "workers_busy", busy);
    cJSON_AddNumberToObject(o, "jobs_queued", counts[0]);
    cJSON_AddNumberToObject(o, "jobs_running", counts[1]);
    api_response_json(resp, 200, o);
}

static void h_ready(srv *s, api_response *resp)
{
    char why[512];
    if (srv_registry_ready(s->reg, why, sizeof why)) {
        cJSON *o = cJSON_CreateObject();
        cJSON_AddBoolToObject(o, "ready", 1);
        api_response_json(resp, 200, o);
        return;
    }
    api_error_busy(resp, 1, "not ready: %s", why);
}

static void h_metrics(srv *s, api_response *resp)
{
    size_t n = 0;
    char *text = srv_metrics_text(s, &n);
    if (!text) {
        api_error(resp, API_INTERNAL, NULL, "out of memory");
        return;
    }
    api_response_take(resp, 200, "text/plain; version=0.0.4; charset=utf-8", text, n);
}

/* POST /v1/scenes: the load runs on its own thread; the answer comes when the
 * scene is parsed (202), found (200), rejected (4xx), or with ?wait=1 final. */
static void h_scene_post(srv *s, const srv_request *rq, api_response *resp, srv_defer **defer)
{
    if (!rq->body || rq->body_len == 0) {
        api_error(resp, API_BAD_REQUEST, NULL, "POST /v1/scenes needs a scene description as its JSON body");
        return;
    }
    srv_load ld;
    memset(&ld, 0, sizeof ld);
    srv_defer *d = srv_defer_new(NULL);
    if (!d) {
        api_error_busy(resp, s->cfg.retry_after_s, "out of memory");
        return;
    }
    /* The loader takes the request's buffer (NUL-terminated), not a copy. */
    ld.json = *rq->body_owner;
    *rq->body_owner = NULL;
    ld.len = rq->body_len;
    snprintf(ld.base_dir, sizeof ld.base_dir, "%s", s->cfg.scene_root);
    ld.confine = 1;
    ld.wait = truthy(query_get(rq, "wait"));
    snprintf(ld.label, sizeof ld.label, "POST /v1/scenes");
    srv_defer_retain(d);
    ld.defer = d;
    if (srv_registry_load(s->reg, &ld, resp) != 0) {
        srv_defer_release(d);
        srv_defer_release(d);
        return;
    }
    *defer = d;
}

/* Queues req on sc (its reference taken over) as a job whose answer goes to
 * this connection, a render or (accuracy) the curve's pilot; sets *defer, or
 * fills resp (503, 413) with sc released. */
static void submit_sync(srv *s, srv_scene *sc, const api_render_req *req, const srv_request *rq, int accuracy,
                        api_response *resp, srv_defer **defer)
{
    srv_defer *d = srv_defer_new(NULL);
    if (!d) {
        srv_scene_unacquire(sc);
        api_error_busy(resp, s->cfg.retry_after_s, "out of memory");
        return;
    }
    char id[SRV_JOB_ID_BUF];
    int rc = accuracy ? srv_jobs_submit_accuracy(s->jobs, sc, req, d, rq->client, resp)
                      : srv_jobs_submit(s->jobs, sc, req, d, rq->client, id, resp);
    if (rc != 0) {
        srv_defer_release(d);
        return;
    }
    *defer = d;
}

/* Checks the scene, parses and validates the request, queues the job. */
static void do_render(srv *s, const srv_request *rq, const cJSON *root, api_response *resp, srv_defer **defer)
{
    dp_error err;
    dp_error_clear(&err);
    char scene[API_MAX_ID];
    if (api_render_scene_ref(root, scene, sizeof scene, &err) != DP_OK) {
        api_error_from_dp(resp, &err);
        return;
    }
    srv_scene *sc = srv_scene_acquire(s->reg, scene, resp);
    if (!sc)
        return;
    api_render_req req;
    if (api_render_parse(root, sc->scene, &req, &err) != DP_OK) {
        srv_scene_unacquire(sc);
        api_error_from_dp(resp, &err);
        return;
    }
    /* A planner goal's pilot is the job's first piece of work (jobs_run.c):
     * an unreachable target is the sync answer's 422, or the async job's error. */
    char id[SRV_JOB_ID_BUF];
    /* An async job outlives its request: creating one is a change of state,
     * even by GET (the POST route was checked before its body was read). */
    if (req.async && !rq->origin_ok) {
        srv_scene_unacquire(sc);
        api_error(resp, API_FORBIDDEN, "Origin", "an async render from a cross-origin page is refused; start the "
                  "server with --allowed-origin to allow it");
        return;
    }
    if (req.async && !rq->authorized) {
        srv_scene_unacquire(sc);
        api_error(resp, API_UNAUTHORIZED, "Authorization",
                  "an async render needs the header \"Authorization: Bearer TOKEN\"");
        api_response_header(resp, "WWW-Authenticate", "Bearer realm=\"dapple\"");
        return;
    }
    if (req.async) {
        if (srv_jobs_submit(s->jobs, sc, &req, NULL, rq->client, id, resp) != 0)
            return;
        char url[96];
        snprintf(url, sizeof url, "/v1/jobs/%s", id);
        cJSON *o = cJSON_CreateObject();
        cJSON_AddStringToObject(o, "job", id);
        cJSON_AddStringToObject(o, "status_url", url);
        cJSON_AddStringToObject(o, "state", "queued");
        api_response_json(resp, 202, o);
        api_response_header(resp, "Location", "%s", url);
        return;
    }
    submit_sync(s, sc, &req, rq, 0, resp, defer);
}

static void h_render_post(srv *s, const srv_request *rq, api_response *resp, srv_defer **defer)
{
    dp_error err;
    dp_error_clear(&err);
    cJSON *root = api_parse_json_body(rq->body, rq->body_len, &err);
    if (!root) {
        api_error_from_dp(resp, &err);
        return;
    }
    do_render(s, rq, root, resp, defer);
    cJSON_Delete(root);
}

static void h_render_get(srv *s, const srv_request *rq, api_response *resp, srv_defer **defer)
{
    dp_error err;
    dp_error_clear(&err);
    cJSON *root = api_render_query_to_json(rq->query, rq->nquery, &err);
    if (!root) {
        api_error_from_dp(resp, &err);
        return;
    }
    do_render(s, rq, root, resp, defer);
    cJSON_Delete(root);
}

/* GET /v1/scenes/{id}/accuracy: a pilot for the query's frame, answered with
 * its points and fit. The pilot runs as a job on the workers, under the
 * render limits (queue, --max-render-seconds, cancelled when the client goes). */
static void h_accuracy(srv *s, const api_route *rt, const srv_request *rq, api_response *resp, srv_defer **defer)
{
    dp_error err;
    dp_error_clear(&err);
    cJSON *root = api_accuracy_query_to_json(rt->arg, rq->query, rq->nquery, &err);
    if (!root) {
        api_error_from_dp(resp, &err);
        return;
    }
    srv_scene *sc = srv_scene_acquire(s->reg, rt->arg, resp);
    if (!sc) {
        cJSON_Delete(root);
        return;
    }
    api_render_req req;
    dp_status st = api_render_parse(root, sc->scene, &req, &err);
    cJSON_Delete(root);
    if (st != DP_OK) {
        srv_scene_unacquire(sc);
        api_error_from_dp(resp, &err);
        return;
    }
    submit_sync(s, sc, &req, rq, 1, resp, defer);
}

void srv_handle(srv *s, const api_route *rt, const srv_request *rq, api_response *resp, srv_defer **defer)
{
    *defer = NULL;
    int del = strcmp(rq->method, "DELETE") == 0, post = strcmp(rq->method, "POST") == 0;
    switch (rt->id) {
    case API_R_INDEX:
        api_response_text(resp, 200, "text/html; charset=utf-8", api_index_html, strlen(api_index_html));
        break;
    case API_R_HEALTHZ: h_health(s, resp); break;
    case API_R_READYZ: h_ready(s, resp); break;
    case API_R_METRICS: h_metrics(s, resp); break;
    case API_R_SCENES:
        if (post)
            h_scene_post(s, rq, resp, defer);
        else
            srv_registry_list(s->reg, resp);
        break;
    case API_R_SCENE:
        if (del)
            srv_registry_delete(s->reg, rt->arg, resp);
        else
            srv_registry_get(s->reg, rt->arg, resp);
        break;
    case API_R_RENDERS: h_render_post(s, rq, resp, defer); break;
    case API_R_RENDER_GET: h_render_get(s, rq, resp, defer); break;
    case API_R_JOB:
        if (del)
            srv_jobs_cancel(s->jobs, rt->arg, resp);
        else
            srv_jobs_status(s->jobs, rt->arg, resp);
        break;
    case API_R_JOB_IMAGE: srv_jobs_image(s->jobs, rt->arg, resp); break;
    case API_R_ACCURACY: h_accuracy(s, rt, rq, resp, defer); break;
    case API_R_SCENE_FILE:
        if (strcmp(rq->method, "PUT") == 0)
            srv_scene_file_put(s, rt->arg, rq->body_owner, rq->body_len, resp, defer);
        else
            srv_scene_file_get(s, rt->arg, resp, defer);
        break;
    default: api_error(resp, API_NOT_FOUND, NULL, "no endpoint %s %s", rq->method, rq->path); break;
    }
}
