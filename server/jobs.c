/* jobs.c - the bounded render queue: accepting jobs (503 busy when full), the
 * async job table, status, image, cancel. The workers are in jobs_run.c. */
#include <assert.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/random.h>
#include <time.h>

#include "core/dapple.h"
#include "jobs_int.h"

static const char *const JOB_STATE_NAMES[JOB_NSTATES] = {"queued", "running", "done", "failed", "cancelled"};

void srv_jobs_check_locked(const srv_jobs *j)
{
    int live = 0;
    for (int i = 0; i < JOB_NSTATES; i++) {
        assert(j->counts[i] >= 0);
        live += j->counts[i];
    }
    /* A queued or running job is unfinished; a finished one may still be referenced. */
    assert(j->active >= 0 && j->counts[JOB_QUEUED] + j->counts[JOB_RUNNING] <= j->active && j->active <= live);
    assert(j->busy >= 0 && j->busy <= j->nworkers);
    (void)live;
}

void srv_job_set_state(srv_jobs *j, srv_job *job, srv_job_state st)
{
    assert(job->state < JOB_NSTATES && st < JOB_NSTATES && j->counts[job->state] > 0);
    j->counts[job->state]--;
    job->state = st;
    j->counts[st]++;
    srv_jobs_check_locked(j);
}

void srv_job_unref_locked(srv_jobs *j, srv_job *job)
{
    assert(job->refs > 0);
    if (--job->refs > 0)
        return;
    assert(job->finished); /* the scheduler lets go of its reference only in finish_locked */
    assert(j->counts[job->state] > 0);
    j->counts[job->state]--;
    api_response_free(&job->result);
    free(job->pixels);
    free(job);
}

void srv_ring_remove(srv_jobs *j, srv_job *job)
{
    if (!job->in_ring)
        return;
    if (job->rnext == job) {
        j->ring = NULL;
    } else {
        job->rprev->rnext = job->rnext;
        job->rnext->rprev = job->rprev;
        if (j->ring == job)
            j->ring = job->rnext;
    }
    job->rnext = job->rprev = NULL;
    job->in_ring = 0;
}

/* Puts job first in the ring: a new job gets a worker within one chunk's time. */
static void ring_push_front(srv_jobs *j, srv_job *job)
{
    if (!j->ring) {
        job->rnext = job->rprev = job;
    } else {
        job->rnext = j->ring;
        job->rprev = j->ring->rprev;
        j->ring->rprev->rnext = job;
        j->ring->rprev = job;
    }
    j->ring = job;
    job->in_ring = 1;
}

srv_jobs *srv_jobs_start(srv *s, int workers)
{
    srv_jobs *j = calloc(1, sizeof *j);
    if (!j)
        return NULL;
    pthread_mutex_init(&j->lock, NULL);
    pthread_cond_init(&j->work, NULL);
    pthread_cond_init(&j->idle, NULL);
    j->srv = s;
    j->tids = calloc((size_t)workers, sizeof *j->tids);
    for (int i = 0; j->tids && i < workers; i++) {
        if (pthread_create(&j->tids[i], NULL, srv_worker_main, j) != 0)
            break;
        j->nworkers++;
    }
    if (j->nworkers == 0) {
        srv_jobs_stop(j);
        return NULL;
    }
    return j;
}

/* Random 128-bit job id as hex. */
static void new_job_id(char id[33])
{
    unsigned char b[16];
    if (getrandom(b, sizeof b, 0) != (ssize_t)sizeof b) {
        static atomic_ulong ctr;
        unsigned long c = atomic_fetch_add(&ctr, 1) + 1;
        struct timespec ts;
        clock_gettime(CLOCK_REALTIME, &ts);
        snprintf(id, 33, "%016lx%016lx", (unsigned long)ts.tv_nsec ^ (unsigned long)ts.tv_sec << 30, c);
        return;
    }
    dp_hex_encode(b, sizeof b, id);
}

/* Drops finished async jobs past their time to live, the oldest finished
 * ones beyond --max-jobs, and the oldest finished ones whose results would
 * take the kept bytes past --max-result-bytes. Caller holds the lock. */
static void sweep_table(srv_jobs *j)
{
    double now = dp_now_seconds(), ttl = j->srv->cfg.job_ttl_s;
    int keep = j->srv->cfg.max_jobs, seen = 0;
    size_t bytes = 0, max_bytes = j->srv->cfg.max_result_bytes;
    /* The table is newest first: what is over a limit is the oldest. */
    for (srv_job **pp = &j->table; *pp;) {
        srv_job *job = *pp;
        seen++;
        size_t rb = job->finished ? job->result.body_len : 0;
        if (job->finished && (now - job->t_end > ttl || seen > keep || rb > max_bytes - bytes)) {
            *pp = job->tnext;
            j->ntable--;
            seen--;
            srv_job_unref_locked(j, job);
        } else {
            bytes += rb;
            pp = &job->tnext;
        }
    }
}

int srv_jobs_submit(srv_jobs *j, srv_scene *sc, const api_render_req *req, srv_defer *defer, char id[33],
                    api_response *e)
{
    const srv_config *cfg = &j->srv->cfg;
    int wx, wy, ww, wh;
    dp_render_window(&req->params, &wx, &wy, &ww, &wh);
    size_t px = (size_t)ww * (size_t)wh * sizeof(float);
    /* What the request may cost: every camera ray and every occlusion ray it plans. */
    dp_plan plan;
    dp_render_plan(sc->scene, &req->params, &plan);
    uint64_t rays = (uint64_t)ww * (uint64_t)wh * (uint64_t)req->params.spp * (uint64_t)(1 + plan.rays_per_sample);
    if (rays > cfg->max_request_rays) {
        srv_scene_unacquire(sc);
        api_error(e, API_TOO_LARGE, "rays",
                  "the render traces up to %llu camera and occlusion rays (%dx%d pixels x %d spp x (1 + %d)); the "
                  "limit per request (--max-request-rays) is %llu", (unsigned long long)rays, ww, wh,
                  req->params.spp, plan.rays_per_sample, (unsigned long long)cfg->max_request_rays);
        return -1;
    }
    pthread_mutex_lock(&j->lock);
    const char *busy = NULL;
    if (atomic_load(&j->srv->stopping) || j->stop)
        busy = "the server is shutting down";
    else if (j->active >= cfg->queue)
        busy = "the render queue is full";
    else if (px > cfg->max_render_bytes) {
        pthread_mutex_unlock(&j->lock);
        srv_scene_unacquire(sc);
        api_error(e, API_TOO_LARGE, "width", "a %dx%d image needs %zu MiB of pixels; the limit (--max-render-bytes) is "
                  "%zu MiB", ww, wh, px >> 20, cfg->max_render_bytes >> 20);
        return -1;
    } else if (j->pixel_bytes + px > cfg->max_render_bytes)
        busy = "the renders in progress use the pixel memory budget";
    srv_job *job = busy ? NULL : calloc(1, sizeof *job);
    float *pixels = job ? malloc(px) : NULL;
    if (!pixels) {
        int active = j->active;
        pthread_mutex_unlock(&j->lock);
        free(job);
        srv_scene_unacquire(sc);
        api_error_busy(e, cfg->retry_after_s, "%s (%d of %d jobs queued or running); retry later",
                       busy ? busy : "out of memory for the image", active, cfg->queue);
        return -1;
    }
    new_job_id(job->id);
    snprintf(id, 33, "%s", job->id);
    job->sc = sc;
    snprintf(job->scene_id, sizeof job->scene_id, "%s", sc->id);
    job->req = *req;
    job->req.params.threads = 1;
    job->req.params.cancel = &job->cancel;
    job->req.params.tiles_done = NULL;
    atomic_init(&job->cancel, 0);
    dp_render_plan(sc->scene, &job->req.params, &job->plan);
    job->wx = wx;
    job->wy = wy;
    job->ww = ww;
    job->wh = wh;
    long per_pixel = (long)req->params.spp * (1 + job->plan.rays_per_sample);
    int side = 1;
    while (side < SRV_CHUNK_MAX_SIDE && (long)(side + 1) * (side + 1) * per_pixel <= SRV_CHUNK_RAYS)
        side++;
    job->chunk = side;
    job->ncx = (ww + side - 1) / side;
    job->nchunks = job->ncx * ((wh + side - 1) / side);
    job->pixels = pixels;
    job->pixel_bytes = px;
    job->async = defer == NULL;
    job->refs = job->async ? 2 : 1;
    job->state = JOB_QUEUED;
    j->counts[JOB_QUEUED]++;
    job->t_submit = dp_now_seconds();
    api_response_init(&job->result);
    if (defer) {
        srv_defer_retain(defer);
        job->defer = defer;
        defer->cancel = &job->cancel; /* not suspended yet: the watcher cannot see it */
    } else {
        job->tnext = j->table;
        j->table = job;
        j->ntable++;
        sweep_table(j);
    }
    j->active++;
    j->pixel_bytes += px;
    ring_push_front(j, job);
    srv_jobs_check_locked(j);
    pthread_cond_signal(&j->work);
    pthread_mutex_unlock(&j->lock);
    return 0;
}

/* The async job with this id; caller holds the lock. */
static srv_job *find_locked(srv_jobs *j, const char *id)
{
    sweep_table(j);
    for (srv_job *job = j->table; job; job = job->tnext)
        if (strcmp(job->id, id) == 0)
            return job;
    return NULL;
}

/* GET /v1/jobs/{id} body; caller holds the lock. */
static cJSON *status_json(const srv_job *job)
{
    char url[96];
    cJSON *o = cJSON_CreateObject();
    cJSON_AddStringToObject(o, "job", job->id);
    cJSON_AddStringToObject(o, "state", JOB_STATE_NAMES[job->state]);
    cJSON_AddNumberToObject(o, "progress", job->nchunks ? round(1e4 * job->done_chunks / job->nchunks) / 1e4 : 0.0);
    cJSON_AddStringToObject(o, "scene", job->scene_id);
    snprintf(url, sizeof url, "/v1/jobs/%s", job->id);
    cJSON_AddStringToObject(o, "status_url", url);
    if (job->state == JOB_DONE) {
        snprintf(url, sizeof url, "/v1/jobs/%s/image", job->id);
        cJSON_AddStringToObject(o, "image_url", url);
    }
    double end = job->finished ? job->t_end : dp_now_seconds();
    cJSON_AddNumberToObject(o, "queued_seconds", round(1e6 * ((job->t_start > 0 ? job->t_start : end) - job->t_submit)) / 1e6);
    if (job->state == JOB_DONE)
        cJSON_AddItemToObject(o, "stats",
                              api_stats_json(&job->stats, &job->plan, &job->req.params, job->t_end - job->t_start));
    else
        cJSON_AddNullToObject(o, "stats");
    if (job->state == JOB_FAILED || job->state == JOB_CANCELLED) {
        cJSON *e = cJSON_AddObjectToObject(o, "error");
        cJSON_AddStringToObject(e, "code", job->state == JOB_FAILED ? api_code_name(api_code_from_dp(job->err.code))
                                                                    : "conflict");
        cJSON_AddStringToObject(e, "message", job->state == JOB_FAILED ? job->err.message
                                              : job->cancel_why       ? job->cancel_why
                                                                      : "cancelled");
        cJSON_AddNullToObject(e, "field");
    } else {
        cJSON_AddNullToObject(o, "error");
    }
    return o;
}

void srv_jobs_status(srv_jobs *j, const char *id, api_response *resp)
{
    pthread_mutex_lock(&j->lock);
    srv_job *job = find_locked(j, id);
    cJSON *o = job ? status_json(job) : NULL;
    pthread_mutex_unlock(&j->lock);
    if (!job)
        api_error(resp, API_NOT_FOUND, NULL, "no job %s (finished jobs are kept for --job-ttl seconds)", id);
    else
        api_response_json(resp, 200, o);
}

void srv_jobs_image(srv_jobs *j, const char *id, api_response *resp)
{
    pthread_mutex_lock(&j->lock);
    srv_job *job = find_locked(j, id);
    if (!job) {
        pthread_mutex_unlock(&j->lock);
        api_error(resp, API_NOT_FOUND, NULL, "no job %s", id);
        return;
    }
    if (job->state != JOB_DONE) {
        int pct = job->nchunks ? 100 * job->done_chunks / job->nchunks : 0;
        api_error(resp, API_CONFLICT, NULL, "job %s is %s (%d%%); its image exists once it is done", id,
                  JOB_STATE_NAMES[job->state], pct);
        pthread_mutex_unlock(&j->lock);
        return;
    }
    const api_response *r = &job->result;
    char *copy = malloc(r->body_len ? r->body_len : 1);
    if (copy) {
        memcpy(copy, r->body, r->body_len);
        api_response_take(resp, r->status, r->content_type, copy, r->body_len);
        for (int i = 0; i < r->nheaders; i++)
            api_response_header(resp, r->headers[i].name, "%s", r->headers[i].value);
    }
    pthread_mutex_unlock(&j->lock);
    if (!copy)
        api_error_busy(resp, 1, "out of memory copying the image");
}

/* Cancels job: stops its chunks; caller holds the lock. */
static void cancel_locked(srv_jobs *j, srv_job *job, const char *why)
{
    if (job->finished || job->state == JOB_CANCELLED)
        return;
    atomic_store(&job->cancel, 1);
    job->cancel_why = why;
    srv_job_set_state(j, job, JOB_CANCELLED);
    srv_ring_remove(j, job);
    if (job->in_flight == 0 && !job->encoding)
        srv_job_finish_cancelled(j, job);
}

void srv_jobs_cancel(srv_jobs *j, const char *id, api_response *resp)
{
    pthread_mutex_lock(&j->lock);
    srv_job *job = find_locked(j, id);
    cJSON *o = NULL;
    if (job) {
        cancel_locked(j, job, "cancelled by DELETE /v1/jobs");
        o = status_json(job);
    }
    pthread_mutex_unlock(&j->lock);
    if (!job)
        api_error(resp, API_NOT_FOUND, NULL, "no job %s", id);
    else
        api_response_json(resp, 200, o);
}

void srv_jobs_cancel_all(srv_jobs *j)
{
    pthread_mutex_lock(&j->lock);
    while (j->ring)
        cancel_locked(j, j->ring, "cancelled: the server is shutting down");
    /* Jobs whose last chunks are in flight are no longer in the ring. */
    for (srv_job *job = j->table; job; job = job->tnext)
        cancel_locked(j, job, "cancelled: the server is shutting down");
    pthread_mutex_unlock(&j->lock);
}

int srv_jobs_active(srv_jobs *j)
{
    pthread_mutex_lock(&j->lock);
    int n = j->active;
    pthread_mutex_unlock(&j->lock);
    return n;
}

void srv_jobs_counts(srv_jobs *j, int counts[5], int *busy)
{
    pthread_mutex_lock(&j->lock);
    for (int i = 0; i < JOB_NSTATES; i++)
        counts[i] = j->counts[i];
    *busy = j->busy;
    pthread_mutex_unlock(&j->lock);
}

void srv_jobs_stop(srv_jobs *j)
{
    if (!j)
        return;
    srv_jobs_cancel_all(j);
    pthread_mutex_lock(&j->lock);
    j->stop = 1;
    pthread_cond_broadcast(&j->work);
    pthread_mutex_unlock(&j->lock);
    for (int i = 0; i < j->nworkers; i++)
        pthread_join(j->tids[i], NULL);
    pthread_mutex_lock(&j->lock);
    /* Sync jobs whose chunks were all in flight finish as the workers exit;
     * what is left is the async table. */
    while (j->table) {
        srv_job *job = j->table;
        j->table = job->tnext;
        srv_job_unref_locked(j, job);
    }
    /* Every job finished with the workers, and every reference is gone. */
    for (int i = 0; i < JOB_NSTATES; i++)
        assert(j->counts[i] == 0);
    assert(j->active == 0 && j->busy == 0 && !j->ring);
    pthread_mutex_unlock(&j->lock);
    pthread_cond_destroy(&j->work);
    pthread_cond_destroy(&j->idle);
    pthread_mutex_destroy(&j->lock);
    free(j->tids);
    free(j);
}
