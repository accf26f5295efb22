/* registry.c - the resident scenes: lookup by id or name, reference counts,
 * the memory budget, listing and deletion. Scenes are immutable once ready; a
 * render holds a reference, so DELETE only unlists and the last holder frees. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "srv.h"

static const char *const STATE_NAMES[] = {"loading", "prefiltering", "ready", "failed"};

srv_registry *srv_registry_new(srv *s)
{
    srv_registry *r = calloc(1, sizeof *r);
    if (!r)
        return NULL;
    pthread_mutex_init(&r->lock, NULL);
    pthread_cond_init(&r->loads_done, NULL);
    r->srv = s;
    r->startup_open = 1;
    return r;
}

void srv_registry_startup_given(srv_registry *r)
{
    pthread_mutex_lock(&r->lock);
    r->startup_open = 0;
    pthread_mutex_unlock(&r->lock);
}

int srv_registry_free(srv_registry *r, double timeout_s)
{
    if (!r)
        return 0;
    srv_registry_cancel_all(r);
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    ts.tv_sec += (time_t)timeout_s + 1;
    pthread_mutex_lock(&r->lock);
    while (r->loads > 0 && pthread_cond_timedwait(&r->loads_done, &r->lock, &ts) == 0)
        ;
    int stuck = r->loads;
    /* Drop the registry's own reference of every listed scene; unlisted ones
     * are held by someone else, who frees them. */
    for (;;) {
        srv_scene *sc = r->list;
        while (sc && !sc->listed)
            sc = sc->next;
        if (!sc)
            break;
        sc->listed = 0;
        pthread_mutex_unlock(&r->lock);
        srv_scene_release(sc);
        pthread_mutex_lock(&r->lock);
    }
    pthread_mutex_unlock(&r->lock);
    if (stuck) {
        /* A loader still inside the mesh parser cannot be stopped; it holds the
         * registry, so leave it to the process exit rather than free under it. */
        srv_log("warn", NULL, "%d scene load(s) still running at exit", stuck);
        return stuck;
    }
    pthread_cond_destroy(&r->loads_done);
    pthread_mutex_destroy(&r->lock);
    free(r);
    return 0;
}

/* The listed scene with this id, else with this name; caller holds the lock. */
static srv_scene *find_locked(srv_registry *r, const char *key)
{
    for (srv_scene *sc = r->list; sc; sc = sc->next)
        if (sc->listed && strcmp(sc->id, key) == 0)
            return sc;
    for (srv_scene *sc = r->list; sc; sc = sc->next)
        if (sc->listed && sc->name[0] && strcmp(sc->name, key) == 0)
            return sc;
    return NULL;
}

void srv_scene_retain(srv_scene *sc) { atomic_fetch_add(&sc->refs, 1); }

void srv_scene_release(srv_scene *sc)
{
    if (!sc || atomic_fetch_sub(&sc->refs, 1) != 1)
        return;
    srv_registry *r = sc->reg;
    pthread_mutex_lock(&r->lock);
    r->bytes -= sc->bytes;
    r->alive--;
    /* Unlink if still on the list (it is only there while listed or being loaded). */
    for (srv_scene **pp = &r->list; *pp; pp = &(*pp)->next)
        if (*pp == sc) {
            *pp = sc->next;
            break;
        }
    pthread_mutex_unlock(&r->lock);
    dp_scene_release(sc->scene);
    free(sc);
}

srv_scene *srv_scene_find(srv_registry *r, const char *key)
{
    pthread_mutex_lock(&r->lock);
    srv_scene *sc = find_locked(r, key);
    if (sc)
        srv_scene_retain(sc);
    pthread_mutex_unlock(&r->lock);
    return sc;
}

srv_scene *srv_scene_acquire(srv_registry *r, const char *key, api_response *e)
{
    pthread_mutex_lock(&r->lock);
    srv_scene *sc = find_locked(r, key);
    if (!sc) {
        pthread_mutex_unlock(&r->lock);
        api_error(e, API_NOT_FOUND, "scene", "no resident scene has id or name \"%s\"", key);
        return NULL;
    }
    if (sc->state != SC_READY) {
        if (sc->state == SC_FAILED)
            api_error(e, API_CONFLICT, "scene", "scene %s failed to load: %s", key, sc->err.message);
        else
            api_error(e, API_CONFLICT, "scene", "scene %s is %s; retry when it is ready (GET /v1/scenes/%s)", key,
                      STATE_NAMES[sc->state], sc->id);
        pthread_mutex_unlock(&r->lock);
        return NULL;
    }
    srv_scene_retain(sc);
    sc->renders++;
    pthread_mutex_unlock(&r->lock);
    return sc;
}

void srv_scene_unacquire(srv_scene *sc)
{
    pthread_mutex_lock(&sc->reg->lock);
    sc->renders--;
    pthread_mutex_unlock(&sc->reg->lock);
    srv_scene_release(sc);
}

cJSON *srv_scene_summary_locked(const srv_scene *sc)
{
    api_scene_view v = {
        .id = sc->id,
        .name = sc->name,
        .state = STATE_NAMES[sc->state],
        .error = sc->state == SC_FAILED ? &sc->err : NULL,
        .scene = sc->state == SC_READY ? sc->scene : NULL,
        .triangles = sc->triangles,
        .bytes = sc->bytes,
        .load_seconds = sc->load_seconds,
        .prepare_seconds = sc->prepare_seconds,
        .renders = sc->renders,
        .source = sc->state == SC_READY && sc->source[0] ? sc->source : NULL,
        .source_seconds = sc->source_seconds,
    };
    return api_scene_summary(&v);
}

void srv_registry_list(srv_registry *r, api_response *resp)
{
    cJSON *root = cJSON_CreateObject(), *arr = cJSON_AddArrayToObject(root, "scenes");
    pthread_mutex_lock(&r->lock);
    for (srv_scene *sc = r->list; sc; sc = sc->next)
        if (sc->listed)
            cJSON_AddItemToArray(arr, srv_scene_summary_locked(sc));
    pthread_mutex_unlock(&r->lock);
    api_response_json(resp, 200, root);
}

void srv_registry_get(srv_registry *r, const char *key, api_response *resp)
{
    pthread_mutex_lock(&r->lock);
    srv_scene *sc = find_locked(r, key);
    cJSON *o = sc ? srv_scene_summary_locked(sc) : NULL;
    pthread_mutex_unlock(&r->lock);
    if (!sc)
        api_error(resp, API_NOT_FOUND, NULL, "no resident scene has id or name \"%s\"", key);
    else
        api_response_json(resp, 200, o);
}

void srv_registry_delete(srv_registry *r, const char *key, api_response *resp)
{
    pthread_mutex_lock(&r->lock);
    srv_scene *sc = find_locked(r, key);
    if (!sc) {
        pthread_mutex_unlock(&r->lock);
        api_error(resp, API_NOT_FOUND, NULL, "no resident scene has id or name \"%s\"", key);
        return;
    }
    sc->listed = 0;
    atomic_store(&sc->cancel, 1); /* a preparation in progress stops; renders are not touched */
    int renders = sc->renders;
    char id[65];
    snprintf(id, sizeof id, "%s", sc->id);
    pthread_mutex_unlock(&r->lock);
    srv_log("info", NULL, "scene %s deleted (%d render(s) still hold it)", id, renders);
    srv_scene_release(sc); /* the registry's own reference */
    api_response_text(resp, 204, "application/json", "", 0);
}

int srv_registry_ready(srv_registry *r, char *why, size_t n)
{
    pthread_mutex_lock(&r->lock);
    int ready = 1;
    why[0] = '\0';
    if (r->startup_failed) {
        ready = 0;
        snprintf(why, n, "%s", r->startup_error);
    } else if (r->startup_pending) {
        ready = 0;
        snprintf(why, n, "%d start-up scene(s) still loading", r->startup_pending);
    } else if (r->startup_open) {
        ready = 0;
        snprintf(why, n, "start-up scenes not yet loading");
    }
    for (srv_scene *sc = r->list; sc && ready; sc = sc->next)
        if (sc->listed && sc->startup && sc->state != SC_READY) {
            ready = 0;
            snprintf(why, n, "scene %s is %s%s%s", sc->name[0] ? sc->name : sc->id, STATE_NAMES[sc->state],
                     sc->state == SC_FAILED ? ": " : "", sc->state == SC_FAILED ? sc->err.message : "");
        }
    pthread_mutex_unlock(&r->lock);
    return ready;
}

void srv_registry_stats(srv_registry *r, int *scenes, size_t *bytes, int *by_state)
{
    pthread_mutex_lock(&r->lock);
    *scenes = 0;
    for (srv_scene *sc = r->list; sc; sc = sc->next)
        if (sc->listed) {
            (*scenes)++;
            by_state[sc->state]++;
        }
    *bytes = r->bytes;
    pthread_mutex_unlock(&r->lock);
}

void srv_registry_cancel_all(srv_registry *r)
{
    pthread_mutex_lock(&r->lock);
    for (srv_scene *sc = r->list; sc; sc = sc->next)
        atomic_store(&sc->cancel, 1);
    pthread_mutex_unlock(&r->lock);
}
