/* scene_file.c - GET and PUT /v1/scenes/{id}/prefiltered: sharing prepared
 * scenes between farm nodes. Both run on their own thread (encoding or
 * verifying a scene file of tens of megabytes takes a while), counted among the
 * registry's loads so shutdown waits for them. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/dapple.h"
#include "srv.h"

typedef struct file_job {
    srv_registry *reg;
    srv_scene *sc;     /* export: the scene, acquired */
    char id[65];       /* install: the id in the URL */
    char *body;        /* install: the file */
    size_t len;
    srv_defer *defer;
} file_job;

/* Counts a file job among the registry's loads. Returns 0, or -1 with a 503 in e. */
static int begin_job(srv_registry *r, api_response *e)
{
    pthread_mutex_lock(&r->lock);
    if (r->loads >= r->srv->cfg.max_loads || atomic_load(&r->srv->stopping)) {
        pthread_mutex_unlock(&r->lock);
        api_error_busy(e, r->srv->cfg.retry_after_s, "%d scene loads are in progress (--max-loads); retry later",
                       r->srv->cfg.max_loads);
        return -1;
    }
    r->loads++;
    pthread_mutex_unlock(&r->lock);
    return 0;
}

static void end_job(srv_registry *r)
{
    pthread_mutex_lock(&r->lock);
    r->loads--;
    pthread_cond_broadcast(&r->loads_done);
    pthread_mutex_unlock(&r->lock);
}

static void *export_main(void *arg)
{
    file_job *j = arg;
    api_response resp;
    api_response_init(&resp);
    unsigned char *buf;
    size_t len;
    dp_error err;
    if (dp_scenefile_encode(j->sc->scene, j->sc->id, &buf, &len, &err) == DP_OK) {
        /* A peer installs it under its content id (PUT /v1/scenes/{content id}/prefiltered). */
        char cid[65];
        dp_scenefile_content_id(buf, len, cid);
        pthread_mutex_lock(&j->reg->lock);
        snprintf(j->sc->content_id, sizeof j->sc->content_id, "%s", cid);
        pthread_mutex_unlock(&j->reg->lock);
        api_response_take(&resp, 200, "application/octet-stream", buf, len);
        api_response_header(&resp, "Content-Disposition", "attachment; filename=\"%s.dapple\"", j->sc->id);
        api_response_header(&resp, "X-Dapple-Content-Id", "%s", cid);
    } else {
        api_error_from_dp(&resp, &err);
    }
    srv_scene_unacquire(j->sc);
    srv_defer_complete(j->defer, &resp);
    srv_defer_release(j->defer);
    end_job(j->reg);
    free(j);
    return NULL;
}

int srv_registry_install(srv_registry *r, dp_scene *s, const char *id, const char *source, double t0,
                         api_response *resp)
{
    size_t bytes = dp_scene_bytes(s);
    pthread_mutex_lock(&r->lock);
    srv_scene *old = NULL, *clash = NULL;
    for (srv_scene *sc = r->list; sc; sc = sc->next) {
        if (sc->listed && (strcmp(sc->id, id) == 0 || strcmp(sc->content_id, id) == 0))
            old = sc;
        else if (sc->listed && dp_scene_name(s)[0] && strcmp(sc->name, dp_scene_name(s)) == 0)
            clash = sc;
    }
    size_t max = r->srv->cfg.max_scene_bytes;
    if (old && old->state != SC_FAILED) {
        cJSON *o = srv_scene_summary_locked(old);
        pthread_mutex_unlock(&r->lock);
        dp_scene_release(s);
        api_response_json(resp, 200, o);
        return 0;
    }
    if (clash || (max && r->bytes + bytes > max) || old) {
        if (old)
            api_error(resp, API_CONFLICT, "id", "scene %s failed to load here; delete it before installing it", id);
        else if (clash)
            api_error(resp, API_CONFLICT, "name", "a different scene named \"%s\" is resident (id %s)", dp_scene_name(s),
                      clash->id);
        else
            api_error(resp, API_TOO_LARGE, "body", "the scene needs %.1f MiB; the budget (--max-scene-bytes) is "
                      "%.1f MiB and %.1f MiB are resident", bytes / 1048576.0, max / 1048576.0, r->bytes / 1048576.0);
        pthread_mutex_unlock(&r->lock);
        dp_scene_release(s);
        return -1;
    }
    srv_scene *sc = calloc(1, sizeof *sc);
    if (!sc) {
        pthread_mutex_unlock(&r->lock);
        dp_scene_release(s);
        api_error(resp, API_INTERNAL, NULL, "out of memory");
        return -1;
    }
    snprintf(sc->id, sizeof sc->id, "%s", id);
    snprintf(sc->content_id, sizeof sc->content_id, "%s", id);
    snprintf(sc->name, sizeof sc->name, "%s", dp_scene_name(s));
    snprintf(sc->source, sizeof sc->source, "%s", source);
    atomic_init(&sc->refs, 1); /* the registry's */
    atomic_init(&sc->cancel, 0);
    sc->reg = r;
    sc->scene = s;
    dp_scene_stats ss;
    dp_scene_get_stats(s, &ss);
    sc->triangles = ss.triangles;
    sc->bytes = bytes;
    sc->load_seconds = dp_now_seconds() - t0;
    sc->source_seconds = sc->load_seconds;
    sc->state = SC_READY;
    sc->listed = 1;
    sc->next = r->list;
    r->list = sc;
    r->alive++;
    r->bytes += bytes;
    cJSON *o = srv_scene_summary_locked(sc);
    pthread_mutex_unlock(&r->lock);
    api_response_json(resp, 201, o);
    api_response_header(resp, "Location", "/v1/scenes/%s", sc->id);
    cJSON *extra = cJSON_CreateObject();
    cJSON_AddStringToObject(extra, "scene", sc->id);
    cJSON_AddNumberToObject(extra, "triangles", sc->triangles);
    cJSON_AddStringToObject(extra, "source", source);
    srv_log("info", extra, "scene installed from a prefiltered file");
    return 0;
}

/* Verifies the file, checks its id, and lists it ready. */
static void install(file_job *j, api_response *resp)
{
    dp_error err;
    dp_error_clear(&err);
    char fid[DP_SCENEFILE_ID_LEN + 1];
    double t0 = dp_now_seconds();
    dp_scene *s = dp_scenefile_decode(j->body, j->len, fid, &err);
    free(j->body); /* the scene keeps its own aligned copy */
    j->body = NULL;
    if (!s) {
        api_error_from_dp(resp, &err);
        return;
    }
    /* The id written in the file is its sender's word; the id it is listed
     * under is the one its content hashes to. */
    char cid[65];
    if (dp_scenefile_scene_content_id(s, cid) != 0) {
        dp_scene_release(s);
        api_error(resp, API_INTERNAL, "id", "cannot compute the file's content id (libcrypto)");
        return;
    }
    if (strcmp(cid, j->id) != 0) {
        dp_scene_release(s);
        api_error(resp, API_BAD_REQUEST, "id", "the file's content id is %s, not \"%.64s\" (it was exported as "
                  "scene \"%.64s\"); PUT it to /v1/scenes/%s/prefiltered", cid, j->id, fid, cid);
        return;
    }
    srv_registry_install(j->reg, s, j->id, "upload", t0, resp);
}

static void *install_main(void *arg)
{
    file_job *j = arg;
    api_response resp;
    api_response_init(&resp);
    install(j, &resp);
    free(j->body);
    srv_defer_complete(j->defer, &resp);
    srv_defer_release(j->defer);
    end_job(j->reg);
    free(j);
    return NULL;
}

/* Starts fn on a detached thread for j. Returns 0, or -1 (then the caller cleans up). */
static int spawn(void *(*fn)(void *), file_job *j)
{
    pthread_attr_t at;
    pthread_attr_init(&at);
    pthread_attr_setdetachstate(&at, PTHREAD_CREATE_DETACHED);
    pthread_t tid;
    int rc = pthread_create(&tid, &at, fn, j);
    pthread_attr_destroy(&at);
    return rc == 0 ? 0 : -1;
}

void srv_scene_file_get(srv *s, const char *key, api_response *resp, srv_defer **defer)
{
    srv_scene *sc = srv_scene_acquire(s->reg, key, resp);
    if (!sc)
        return;
    file_job *j = calloc(1, sizeof *j);
    srv_defer *d = srv_defer_new(NULL);
    if (!j || !d || begin_job(s->reg, resp) != 0) {
        if (!j || !d)
            api_error_busy(resp, s->cfg.retry_after_s, "out of memory");
        free(j);
        srv_defer_release(d);
        srv_scene_unacquire(sc);
        return;
    }
    j->reg = s->reg;
    j->sc = sc;
    j->defer = d;
    srv_defer_retain(d);
    if (spawn(export_main, j) != 0) {
        srv_defer_release(d);
        srv_defer_release(d);
        srv_scene_unacquire(sc);
        end_job(s->reg);
        free(j);
        api_error_busy(resp, s->cfg.retry_after_s, "cannot start a thread");
        return;
    }
    *defer = d;
}

void srv_scene_file_put(srv *s, const char *id, char **body, size_t len, api_response *resp, srv_defer **defer)
{
    if (!*body || len == 0) {
        api_error(resp, API_BAD_REQUEST, "body", "PUT /v1/scenes/{id}/prefiltered needs a prefiltered scene file");
        return;
    }
    file_job *j = calloc(1, sizeof *j);
    srv_defer *d = srv_defer_new(NULL);
    if (!j || !d || begin_job(s->reg, resp) != 0) {
        if (!j || !d)
            api_error_busy(resp, s->cfg.retry_after_s, "out of memory");
        free(j);
        srv_defer_release(d);
        return;
    }
    /* The request's buffer moves to the installer: one copy of the file in memory. */
    char *copy = *body;
    *body = NULL;
    j->reg = s->reg;
    snprintf(j->id, sizeof j->id, "%s", id);
    j->body = copy;
    j->len = len;
    j->defer = d;
    srv_defer_retain(d);
    if (spawn(install_main, j) != 0) {
        srv_defer_release(d);
        srv_defer_release(d);
        end_job(s->reg);
        free(copy);
        free(j);
        api_error_busy(resp, s->cfg.retry_after_s, "cannot start a thread");
        return;
    }
    *defer = d;
}
