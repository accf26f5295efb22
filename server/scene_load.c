/* scene_load.c - loading a scene in the background: content-hash id, dedup
 * against resident scenes, parse (geometry), budget check, prepare (BVH and
 * prefilter), with the states loading -> prefiltering -> ready | failed. */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/dapple.h"
#include "srv.h"

/* Bytes a prepared scene adds per triangle beyond the parsed ones (BVH copy of
 * the triangles, nodes, node opacities): measured ~74 on the default tree
 * without prefilter; rounded up so the budget check errs on the safe side. */
#define SRV_PREPARED_BYTES_PER_TRI 120
/* Bytes of one loaded triangle (dp_tri: nine floats and an opacity). */
#define SRV_LOADED_BYTES_PER_TRI 40

typedef struct load_job {
    srv_registry *reg;
    srv_load ld;
} load_job;

/* Answers a deferral (if any) with resp and drops our reference to it. */
static void answer(srv_defer *d, api_response *resp)
{
    if (d) {
        srv_defer_complete(d, resp);
        srv_defer_release(d);
    }
    api_response_free(resp);
}

static void answer_error(srv_defer *d, const dp_error *err)
{
    api_response r;
    api_response_init(&r);
    api_error_from_dp(&r, err);
    answer(d, &r);
}

/* The summary response of sc with a Location header; caller holds the lock. */
static void summary_response(const srv_scene *sc, int status, api_response *r)
{
    api_response_json(r, status, srv_scene_summary_locked(sc));
    api_response_header(r, "Location", "/v1/scenes/%s", sc->id);
}

/* Answers every ?wait=1 poster of sc now that it is final; caller holds the lock. */
static void answer_waiters_locked(srv_scene *sc)
{
    srv_waiter *w = sc->waiters;
    sc->waiters = NULL;
    while (w) {
        srv_waiter *next = w->next;
        api_response r;
        api_response_init(&r);
        if (sc->state == SC_READY)
            summary_response(sc, w->created ? 201 : 200, &r);
        else
            api_error_from_dp(&r, &sc->err);
        answer(w->defer, &r);
        free(w);
        w = next;
    }
}

static int add_waiter_locked(srv_scene *sc, srv_defer *d, int created)
{
    srv_waiter *w = calloc(1, sizeof *w);
    if (!w)
        return -1;
    w->defer = d;
    w->created = created;
    w->next = sc->waiters;
    sc->waiters = w;
    return 0;
}

/* Unlists sc, dropping the registry's reference (the caller holds another); caller holds the lock. */
static void unlist_locked(srv_scene *sc)
{
    if (sc->listed) {
        sc->listed = 0;
        atomic_fetch_sub(&sc->refs, 1);
    }
}

/* Marks sc failed with err and answers its waiters; caller holds the lock. A
 * scene whose input was refused is unlisted (its POST got the error); one whose
 * preparation failed stays listed as "failed", without its geometry, until it is
 * deleted or posted again. */
static void fail_locked(srv_scene *sc, const dp_error *err, int unlist)
{
    sc->state = SC_FAILED;
    sc->err = *err;
    if (unlist)
        unlist_locked(sc);
    if (sc->scene) {
        dp_scene_release(sc->scene);
        sc->scene = NULL;
        sc->reg->bytes -= sc->bytes;
        sc->bytes = 0;
    }
    answer_waiters_locked(sc);
}

/* Registers (or finds) the scene of root under id. Returns the new scene with two
 * references (registry + loader), or NULL when the request was answered here
 * (deduplicated, conflict, shutting down). */
static srv_scene *register_scene(srv_registry *r, const srv_load *ld, const cJSON *root, const char *id)
{
    char name[64] = "";
    const cJSON *nm = cJSON_GetObjectItemCaseSensitive(root, "name");
    if (cJSON_IsString(nm) && strlen(nm->valuestring) < sizeof name)
        snprintf(name, sizeof name, "%s", nm->valuestring);
    api_response resp;
    api_response_init(&resp);
    /* A failed scene with this id or name gives way to a new try. */
    srv_scene *drop[2];
    int ndrop = 0;
    pthread_mutex_lock(&r->lock);
    for (srv_scene *sc = r->list; sc && ndrop < 2; sc = sc->next)
        if (sc->listed && sc->state == SC_FAILED &&
            (strcmp(sc->id, id) == 0 || (name[0] && strcmp(sc->name, name) == 0))) {
            sc->listed = 0;
            drop[ndrop++] = sc;
        }
    pthread_mutex_unlock(&r->lock);
    for (int i = 0; i < ndrop; i++)
        srv_scene_release(drop[i]); /* the registry's reference */
    pthread_mutex_lock(&r->lock);
    srv_scene *old = NULL, *clash = NULL;
    for (srv_scene *sc = r->list; sc; sc = sc->next) {
        if (sc->listed && strcmp(sc->id, id) == 0)
            old = sc;
        else if (sc->listed && name[0] && strcmp(sc->name, name) == 0)
            clash = sc;
    }
    if (old) {
        /* Same content: no second load or prefilter. */
        if (ld->startup)
            old->startup = 1;
        if (ld->wait && ld->defer && (old->state == SC_LOADING || old->state == SC_PREFILTERING) &&
            add_waiter_locked(old, ld->defer, 0) == 0) {
            pthread_mutex_unlock(&r->lock);
            return NULL;
        }
        summary_response(old, 200, &resp);
    } else if (clash) {
        api_error(&resp, API_CONFLICT, "name",
                  "a different scene named \"%s\" is resident (id %s); delete it or choose another name", name,
                  clash->id);
    } else if (atomic_load(&r->srv->stopping)) {
        api_error_busy(&resp, r->srv->cfg.retry_after_s, "the server is shutting down");
    } else {
        srv_scene *sc = calloc(1, sizeof *sc);
        if (sc && (!ld->wait || !ld->defer || add_waiter_locked(sc, ld->defer, 1) == 0)) {
            snprintf(sc->id, sizeof sc->id, "%s", id);
            snprintf(sc->name, sizeof sc->name, "%s", name);
            atomic_init(&sc->refs, 2);
            atomic_init(&sc->cancel, 0);
            sc->reg = r;
            sc->state = SC_LOADING;
            sc->listed = 1;
            sc->startup = ld->startup;
            sc->next = r->list;
            r->list = sc;
            r->alive++;
            pthread_mutex_unlock(&r->lock);
            return sc;
        }
        free(sc);
        api_error(&resp, API_INTERNAL, NULL, "out of memory");
    }
    if (ld->startup && !old) {
        r->startup_failed++;
        snprintf(r->startup_error, sizeof r->startup_error, "%.200s: %s", ld->label, "could not be registered");
    }
    pthread_mutex_unlock(&r->lock);
    answer(ld->defer, &resp);
    return NULL;
}

/* Parses, budgets and prepares sc; answers the POST when parsed and waiters when final. */
static void load_scene(srv_registry *r, srv_load *ld, srv_scene *sc)
{
    dp_error err;
    dp_error_clear(&err);
    double t0 = dp_now_seconds();
    /* The budget bounds the load itself: it may not allocate more triangles
     * than the budget has room for now (checked again once parsed, for loads
     * running side by side). */
    size_t max = r->srv->cfg.max_scene_bytes;
    pthread_mutex_lock(&r->lock);
    size_t room = max ? (max > r->bytes ? max - r->bytes : 0) : 0, resident = r->bytes;
    pthread_mutex_unlock(&r->lock);
    size_t room_tris = room / (SRV_LOADED_BYTES_PER_TRI + SRV_PREPARED_BYTES_PER_TRI);
    uint32_t limit = !max ? 0 : room_tris >= UINT32_MAX ? UINT32_MAX : room_tris ? (uint32_t)room_tris : 1;
    dp_load_opts opts = {ld->base_dir[0] ? ld->base_dir : NULL, ld->confine, limit};
    /* A farm's prefiltered file of this very scene, if one is there: ready as
     * soon as it is mapped and verified, no parse, no prefilter. */
    const char *source = "cache";
    dp_scene *s = srv_cache_get(r->srv, sc->id);
    unsigned char *peer_bytes = NULL; /* the file a peer sent, for the cache */
    size_t peer_len = 0;
    if (!s && r->srv->cfg.npeers && (s = srv_peer_get(r->srv, sc->id, &peer_bytes, &peer_len)))
        source = "peer";
    if (!s) {
        source = "built";
        s = dp_scene_parse(ld->json, ld->len, &opts, &err);
    }
    int from_file = strcmp(source, "built") != 0;
    if (!s && err.code == DP_ERR_TOO_LARGE && max && limit < DP_MAX_TRIANGLES) {
        dp_error was = err;
        dp_fail(&err, DP_ERR_TOO_LARGE, was.field, "%.200s: the budget (--max-scene-bytes, %.1f MiB, %.1f MiB "
                "resident) has room for %u triangles", was.message, max / 1048576.0, resident / 1048576.0,
                (unsigned)room_tris);
    }
    double t_load = dp_now_seconds() - t0;
    pthread_mutex_lock(&r->lock);
    if (s && !sc->listed)
        dp_fail(&err, DP_ERR_CANCELLED, "", "scene %s was deleted while it loaded", sc->id);
    dp_scene_stats ss = {0};
    if (s)
        dp_scene_get_stats(s, &ss);
    size_t est = !s ? 0 : from_file ? dp_scene_bytes(s) : dp_scene_bytes(s) + (size_t)ss.triangles * SRV_PREPARED_BYTES_PER_TRI;
    if (s && err.code == DP_OK && max && r->bytes + est > max)
        dp_fail(&err, DP_ERR_TOO_LARGE, "", "scene %s needs about %.1f MiB; the budget (--max-scene-bytes) is "
                "%.1f MiB and %.1f MiB are resident", sc->id, est / 1048576.0, max / 1048576.0,
                r->bytes / 1048576.0);
    if (err.code != DP_OK) {
        fail_locked(sc, &err, 1);
        pthread_mutex_unlock(&r->lock);
        dp_scene_release(s);
        if (!ld->wait)
            answer_error(ld->defer, &err);
        srv_log("warn", NULL, "scene load failed (%s): %s%s%s", ld->label, err.field, err.field[0] ? ": " : "",
                err.message);
        free(peer_bytes);
        return;
    }
    sc->scene = s;
    sc->triangles = ss.triangles;
    sc->bytes = est;
    r->bytes += est;
    sc->load_seconds = t_load;
    if (!ld->wait && ld->defer) {
        api_response resp;
        api_response_init(&resp);
        cJSON *o = cJSON_CreateObject();
        cJSON_AddStringToObject(o, "id", sc->id);
        cJSON_AddStringToObject(o, "name", sc->name);
        cJSON_AddStringToObject(o, "state", "loading");
        char url[96];
        snprintf(url, sizeof url, "/v1/scenes/%s", sc->id);
        cJSON_AddStringToObject(o, "status_url", url);
        api_response_json(&resp, 202, o);
        api_response_header(&resp, "Location", "/v1/scenes/%s", sc->id);
        pthread_mutex_unlock(&r->lock);
        answer(ld->defer, &resp);
        ld->defer = NULL;
        pthread_mutex_lock(&r->lock);
    }
    sc->state = SC_PREFILTERING;
    pthread_mutex_unlock(&r->lock);

    double t1 = dp_now_seconds();
    dp_status st = from_file ? DP_OK : dp_scene_prepare(s, r->srv->cfg.workers, &sc->cancel, &err);
    /* prefilter.lambda "auto" (the default): each declared effect's calibration
     * is part of preparing, so that no render waits for one */
    double t2 = dp_now_seconds();
    int calibrated = st == DP_OK ? dp_lambda_auto_prepare(s, r->srv->cfg.workers) : 0;
    double t_lambda = dp_now_seconds() - t2, t_prep = dp_now_seconds() - t1;

    pthread_mutex_lock(&r->lock);
    sc->prepare_seconds = t_prep;
    if (st == DP_OK && !sc->listed)
        st = dp_fail(&err, DP_ERR_CANCELLED, "", "scene %s was deleted while it was prepared", sc->id);
    if (st == DP_OK) {
        size_t real = dp_scene_bytes(s);
        r->bytes = r->bytes - sc->bytes + real;
        sc->bytes = real;
        sc->state = SC_READY;
        snprintf(sc->source, sizeof sc->source, "%s", source);
        sc->source_seconds = t_load + t_prep;
        answer_waiters_locked(sc);
        dp_scene_retain(s); /* for the cache write below, after the lock */
    } else {
        fail_locked(sc, &err, 0);
    }
    pthread_mutex_unlock(&r->lock);
    if (st == DP_OK) {
        dp_scene_get_stats(s, &ss);
        srv_metrics_prepare(&r->srv->metrics, ss.prepare.prefilter_seconds, t_prep);
        cJSON *extra = cJSON_CreateObject();
        cJSON_AddStringToObject(extra, "scene", sc->id);
        cJSON_AddStringToObject(extra, "name", sc->name);
        cJSON_AddNumberToObject(extra, "triangles", ss.triangles);
        cJSON_AddNumberToObject(extra, "load_s", api_json_fixed(t_load, 3));
        cJSON_AddNumberToObject(extra, "prepare_s", api_json_fixed(t_prep, 3));
        if (calibrated > 0)
            cJSON_AddNumberToObject(extra, "lambda_calibration_s", api_json_fixed(t_lambda, 3));
        cJSON_AddStringToObject(extra, "source", source);
        srv_log("info", extra, "scene ready (%s)", ld->label);
        if (!from_file || peer_bytes)
            srv_cache_put(r->srv, sc->id, s, peer_bytes, peer_len);
        dp_scene_release(s);
    } else {
        srv_log("warn", NULL, "scene preparation failed (%s): %s", ld->label, err.message);
    }
    free(peer_bytes);
}

static void *load_main(void *arg)
{
    load_job *lj = arg;
    srv_registry *r = lj->reg;
    srv_load *ld = &lj->ld;
    dp_error err;
    dp_error_clear(&err);
    cJSON *root = api_parse_json_body(ld->json, ld->len, &err);
    char id[65];
    srv_scene *sc = NULL;
    if (!root) {
        answer_error(ld->defer, &err);
    } else if (srv_scene_id(root, ld->base_dir, ld->confine, id) != 0) {
        dp_fail(&err, DP_ERR_NOMEM, "", "out of memory hashing the scene");
        answer_error(ld->defer, &err);
    } else {
        sc = register_scene(r, ld, root, id);
    }
    cJSON_Delete(root);
    if (ld->startup && !sc && err.code != DP_OK) {
        pthread_mutex_lock(&r->lock);
        r->startup_failed++;
        snprintf(r->startup_error, sizeof r->startup_error, "%.200s: %.250s", ld->label, err.message);
        pthread_mutex_unlock(&r->lock);
        srv_log("error", NULL, "start-up scene %s: %s", ld->label, err.message);
    }
    if (sc) {
        if (ld->wait)
            ld->defer = NULL; /* the waiter list owns that reference now */
        load_scene(r, ld, sc);
        if (ld->startup && sc->state == SC_FAILED) {
            pthread_mutex_lock(&r->lock);
            r->startup_failed++;
            snprintf(r->startup_error, sizeof r->startup_error, "%.200s: %.250s", ld->label, sc->err.message);
            pthread_mutex_unlock(&r->lock);
        }
        srv_scene_release(sc);
    }
    free(ld->json);
    pthread_mutex_lock(&r->lock);
    if (ld->startup)
        r->startup_pending--;
    r->loads--;
    pthread_cond_broadcast(&r->loads_done);
    pthread_mutex_unlock(&r->lock);
    free(lj);
    return NULL;
}

int srv_registry_load(srv_registry *r, srv_load *ld, api_response *e)
{
    load_job *lj = calloc(1, sizeof *lj);
    if (!lj) {
        free(ld->json);
        api_error_busy(e, r->srv->cfg.retry_after_s, "out of memory");
        return -1;
    }
    lj->reg = r;
    lj->ld = *ld;
    pthread_mutex_lock(&r->lock);
    if (!ld->startup && r->loads >= r->srv->cfg.max_loads) {
        pthread_mutex_unlock(&r->lock);
        free(ld->json);
        free(lj);
        api_error_busy(e, r->srv->cfg.retry_after_s, "%d scene loads are in progress (--max-loads); retry later",
                       r->srv->cfg.max_loads);
        return -1;
    }
    r->loads++;
    if (ld->startup)
        r->startup_pending++;
    pthread_mutex_unlock(&r->lock);
    pthread_attr_t at;
    pthread_attr_init(&at);
    pthread_attr_setdetachstate(&at, PTHREAD_CREATE_DETACHED);
    pthread_t tid;
    int rc = pthread_create(&tid, &at, load_main, lj);
    pthread_attr_destroy(&at);
    if (rc != 0) {
        pthread_mutex_lock(&r->lock);
        r->loads--;
        if (ld->startup)
            r->startup_pending--;
        pthread_mutex_unlock(&r->lock);
        free(ld->json);
        free(lj);
        api_error_busy(e, r->srv->cfg.retry_after_s, "cannot start a loader thread");
        return -1;
    }
    return 0;
}
