/* jobs.c - the bounded render queue: accepting jobs (a sync render finding it
 * full waits up to --queue-wait in a waiting room, then 503 busy), the queue's
 * counters and its lifetime. The async job table (status, image, cancel) is in
 * jobs_table.c, the workers in jobs_run.c. */
#include <assert.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/random.h>
#include <time.h>

#include "core/dapple.h"
#include "jobs_int.h"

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

/* A new job gets a worker within one chunk's time. */
void srv_ring_push_front(srv_jobs *j, srv_job *job)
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

static void *wait_main(void *arg);

srv_jobs *srv_jobs_start(srv *s, int workers)
{
    srv_jobs *j = calloc(1, sizeof *j);
    if (!j)
        return NULL;
    pthread_mutex_init(&j->lock, NULL);
    pthread_cond_init(&j->work, NULL);
    pthread_cond_init(&j->idle, NULL);
    pthread_cond_init(&j->wait_cv, NULL);
    j->srv = s;
    j->tids = calloc((size_t)workers, sizeof *j->tids);
    for (int i = 0; j->tids && i < workers; i++) {
        if (pthread_create(&j->tids[i], NULL, srv_worker_main, j) != 0)
            break;
        j->nworkers++;
    }
    if (j->nworkers == 0 || pthread_create(&j->wait_tid, NULL, wait_main, j) != 0) {
        srv_jobs_stop(j);
        return NULL;
    }
    j->wait_started = 1;
    return j;
}

/* Random 128-bit job id as hex, after "PREFIX-" with --job-prefix (a load
 * balancer routes GET /v1/jobs/PREFIX-... back to this node). */
static void new_job_id(const char *prefix, char id[SRV_JOB_ID_BUF])
{
    unsigned char b[16];
    char hex[33];
    if (getrandom(b, sizeof b, 0) != (ssize_t)sizeof b) {
        static atomic_ulong ctr;
        unsigned long c = atomic_fetch_add(&ctr, 1) + 1;
        struct timespec ts;
        clock_gettime(CLOCK_REALTIME, &ts);
        snprintf(hex, sizeof hex, "%016lx%016lx", (unsigned long)ts.tv_nsec ^ (unsigned long)ts.tv_sec << 30, c);
    } else {
        dp_hex_encode(b, sizeof b, hex);
    }
    snprintf(id, SRV_JOB_ID_BUF, "%s%s%s", prefix ? prefix : "", prefix ? "-" : "", hex);
}

/* Why a job of px pixel bytes cannot start now, or NULL if it can; caller holds the lock. */
static const char *full_locked(const srv_jobs *j, size_t px)
{
    const srv_config *cfg = &j->srv->cfg;
    if (j->active >= cfg->queue)
        return "the render queue is full";
    if (j->pixel_bytes + px > cfg->max_render_bytes)
        return "the renders in progress use the pixel memory budget";
    return NULL;
}

/* Puts a prepared job (waiting or new) into the queue with its pixel buffer;
 * caller holds the lock. */
static void start_locked(srv_jobs *j, srv_job *job, float *pixels)
{
    job->pixels = pixels;
    job->waiting = 0;
    job->state = JOB_QUEUED;
    j->counts[JOB_QUEUED]++;
    job->t_submit = dp_now_seconds();
    if (job->async) {
        job->tnext = j->table;
        j->table = job;
        j->ntable++;
        srv_jobs_sweep_locked(j);
    }
    j->active++;
    j->pixel_bytes += job->pixel_bytes;
    srv_ring_push_front(j, job);
    srv_jobs_check_locked(j);
    pthread_cond_signal(&j->work);
}

/* Ends a job that never started (its wait ran out, its client left, or the
 * server stops) with res, which is consumed; caller holds the lock. */
static void drop_waiting_locked(srv_jobs *j, srv_job *job, api_response *res)
{
    assert(job->waiting);
    srv_scene_unacquire(job->sc); /* the registry lock comes after ours, never before */
    srv_defer_complete(job->defer, res);
    srv_defer_release(job->defer);
    api_response_free(res);
    free(job);
    (void)j;
}

/* Unlinks the waiting job after prev (NULL: the head); caller holds the lock. */
static void unlink_waiting(srv_jobs *j, srv_job *prev, srv_job *job)
{
    if (prev)
        prev->wnext = job->wnext;
    else
        j->wait_head = job->wnext;
    if (j->wait_tail == job)
        j->wait_tail = prev;
    job->wnext = NULL;
    j->nwaiting--;
    assert(j->nwaiting >= 0);
}

void srv_ring_count_clients(const srv_jobs *j, srv_client_counts *cc)
{
    cc->nk = 0;
    const srv_job *r = j->ring;
    for (int guard = 0; r && guard < SRV_FAIR_SCAN; guard++) {
        int k = 0;
        while (k < cc->nk && cc->key[k] != r->client)
            k++;
        if (k == cc->nk && cc->nk < SRV_FAIR_CLIENTS) {
            cc->key[cc->nk] = r->client;
            cc->n[cc->nk++] = 0;
        }
        if (k < cc->nk)
            cc->n[k]++;
        r = r->rnext;
        if (r == j->ring)
            break;
    }
}

int srv_client_count(const srv_client_counts *cc, uint64_t key)
{
    for (int k = 0; k < cc->nk; k++)
        if (cc->key[k] == key)
            return cc->n[k];
    return 0;
}

/* The waiting job to admit next: of the clients waiting, the one with the
 * fewest jobs in the ring (max-min fairness: a client hammering the server
 * takes the slots nobody else wants), its oldest request first. Sets *prev to
 * the job before it in the list. Caller holds the lock. */
static srv_job *fairest_waiting(const srv_jobs *j, srv_job **prev)
{
    srv_client_counts cc;
    srv_ring_count_clients(j, &cc);
    srv_job *best = NULL, *best_prev = NULL, *p = NULL;
    int best_n = INT32_MAX;
    int seen = 0;
    for (srv_job *w = j->wait_head; w && seen < SRV_FAIR_SCAN; p = w, w = w->wnext, seen++) {
        int c = srv_client_count(&cc, w->client);
        if (c < best_n) {
            best = w;
            best_prev = p;
            best_n = c;
            if (c == 0)
                break;
        }
    }
    *prev = best_prev;
    return best;
}

void srv_jobs_admit_locked(srv_jobs *j)
{
    while (j->wait_head && !j->stop) {
        srv_job *prev, *job = fairest_waiting(j, &prev);
        if (atomic_load(&job->cancel)) {
            unlink_waiting(j, prev, job);
            api_response res;
            api_response_init(&res);
            api_error(&res, API_CONFLICT, NULL, "render cancelled (the client went away)");
            drop_waiting_locked(j, job, &res);
            continue;
        }
        if (full_locked(j, job->pixel_bytes))
            return;
        float *pixels = job->pixel_bytes ? malloc(job->pixel_bytes) : NULL;
        if (job->pixel_bytes && !pixels)
            return; /* its wait runs out, or memory comes back with the next finished job */
        unlink_waiting(j, prev, job);
        j->admitted++;
        start_locked(j, job, pixels);
    }
}

/* The waiting room's clock: answers 503 to requests whose --queue-wait ran
 * out and 409 to those whose client went away, every SRV_WAIT_TICK_MS. */
static void *wait_main(void *arg)
{
    srv_jobs *j = arg;
    pthread_mutex_lock(&j->lock);
    while (!j->stop) {
        double now = dp_now_seconds();
        srv_job *prev = NULL;
        for (srv_job *w = j->wait_head; w;) {
            srv_job *next = w->wnext;
            int gone = atomic_load(&w->cancel);
            if (!gone && now < w->deadline) {
                prev = w;
                w = next;
                continue;
            }
            unlink_waiting(j, prev, w);
            api_response res;
            api_response_init(&res);
            if (gone)
                api_error(&res, API_CONFLICT, NULL, "render cancelled (the client went away)");
            else {
                j->wait_expired++;
                api_error_busy(&res, j->srv->cfg.retry_after_s, "the render queue is full (%d of %d jobs queued or "
                               "running) and the request waited %g s (--queue-wait); retry later", j->active,
                               j->srv->cfg.queue, j->srv->cfg.queue_wait_s);
            }
            drop_waiting_locked(j, w, &res);
            w = next;
        }
        if (!j->wait_head) {
            pthread_cond_wait(&j->wait_cv, &j->lock); /* idle: a request that parks wakes us */
            continue;
        }
        struct timespec ts;
        clock_gettime(CLOCK_REALTIME, &ts);
        ts.tv_nsec += SRV_WAIT_TICK_MS * 1000000L;
        if (ts.tv_nsec >= 1000000000L) {
            ts.tv_sec++;
            ts.tv_nsec -= 1000000000L;
        }
        pthread_cond_timedwait(&j->wait_cv, &j->lock, &ts);
    }
    pthread_mutex_unlock(&j->lock);
    return NULL;
}

int srv_job_layout(const srv_jobs *j, srv_job *job, dp_error *err)
{
    const dp_render_params *p = &job->req.params;
    dp_render_plan(job->sc->scene, p, &job->plan);
    /* What the request may cost: every camera ray and every occlusion ray it plans. */
    uint64_t rays = (uint64_t)job->ww * (uint64_t)job->wh * (uint64_t)p->spp * (uint64_t)(1 + job->plan.rays_per_sample);
    if (rays > j->srv->cfg.max_request_rays) {
        dp_fail(err, DP_ERR_TOO_LARGE, "rays",
                "the render traces up to %llu camera and occlusion rays (%dx%d pixels x %d spp x (1 + %d)); the "
                "limit per request (--max-request-rays) is %llu", (unsigned long long)rays, job->ww, job->wh, p->spp,
                job->plan.rays_per_sample, (unsigned long long)j->srv->cfg.max_request_rays);
        return -1;
    }
    long per_pixel = (long)p->spp * (1 + job->plan.rays_per_sample);
    int side = 1;
    while (side < SRV_CHUNK_MAX_SIDE && (long)(side + 1) * (side + 1) * per_pixel <= SRV_CHUNK_RAYS)
        side++;
    job->chunk = side;
    job->ncx = (job->ww + side - 1) / side;
    job->nchunks = job->ncx * ((job->wh + side - 1) / side);
    return 0;
}

/* Submits a render, or with pilot_only the accuracy curve's pilot (no pixels). */
static int submit(srv_jobs *j, srv_scene *sc, const api_render_req *req, srv_defer *defer, uint64_t client,
                  char id[SRV_JOB_ID_BUF], api_response *e, int pilot_only)
{
    const srv_config *cfg = &j->srv->cfg;
    int wx, wy, ww, wh;
    dp_render_window(&req->params, &wx, &wy, &ww, &wh);
    /* A planned job's rays are known once its pilot has run (srv_job_layout then);
     * the pilot keeps to the same limit. */
    int planning = pilot_only || req->goal.kind != DP_GOAL_NONE;
    size_t px = pilot_only ? 0 : (size_t)ww * (size_t)wh * sizeof(float);
    srv_job probe;
    memset(&probe, 0, sizeof probe);
    probe.sc = sc;
    probe.req = *req;
    probe.ww = ww;
    probe.wh = wh;
    dp_error err;
    if (!planning && srv_job_layout(j, &probe, &err) != 0) {
        srv_scene_unacquire(sc);
        api_error_from_dp(e, &err);
        return -1;
    }
    if (px > cfg->max_render_bytes) {
        srv_scene_unacquire(sc);
        api_error(e, API_TOO_LARGE, "width", "a %dx%d image needs %zu MiB of pixels; the limit (--max-render-bytes) is "
                  "%zu MiB", ww, wh, px >> 20, cfg->max_render_bytes >> 20);
        return -1;
    }
    srv_job *job = calloc(1, sizeof *job);
    pthread_mutex_lock(&j->lock);
    const char *busy = NULL;
    if (atomic_load(&j->srv->stopping) || j->stop)
        busy = "the server is shutting down";
    else if (!job)
        busy = "out of memory for the job";
    else
        busy = full_locked(j, px);
    float *pixels = busy || px == 0 ? NULL : malloc(px);
    if (!busy && px && !pixels)
        busy = "out of memory for the image";
    /* A sync render finds a full queue: it waits, suspended, for a slot
     * (srv_jobs_admit_locked) rather than have its client retry at once. */
    int wait = busy && job && defer && cfg->queue_wait_s > 0 && !atomic_load(&j->srv->stopping) && !j->stop;
    if (busy && !wait) {
        int active = j->active;
        j->rejected++;
        pthread_mutex_unlock(&j->lock);
        free(job);
        srv_scene_unacquire(sc);
        api_error_busy(e, cfg->retry_after_s, "%s (%d of %d jobs queued or running); retry later", busy, active,
                       cfg->queue);
        return -1;
    }
    new_job_id(j->srv->cfg.job_prefix, job->id);
    snprintf(id, SRV_JOB_ID_BUF, "%s", job->id);
    job->sc = sc;
    job->client = client;
    snprintf(job->scene_id, sizeof job->scene_id, "%s", sc->id);
    job->req = *req;
    job->req.params.threads = 1;
    job->req.params.cancel = &job->cancel;
    job->req.params.tiles_done = NULL;
    atomic_init(&job->cancel, 0);
    job->wx = wx;
    job->wy = wy;
    job->ww = ww;
    job->wh = wh;
    job->plan = probe.plan;
    job->chunk = probe.chunk;
    job->ncx = probe.ncx;
    job->nchunks = probe.nchunks; /* 0 while planning: progress 0 until the pilot has run */
    job->planning = planning;
    job->pilot_only = pilot_only;
    job->pixel_bytes = px;
    job->async = defer == NULL;
    job->refs = job->async ? 2 : 1;
    api_response_init(&job->result);
    if (defer) {
        srv_defer_retain(defer);
        job->defer = defer;
        defer->cancel = &job->cancel; /* not suspended yet: the watcher cannot see it */
    }
    if (wait) {
        job->waiting = 1;
        job->deadline = dp_now_seconds() + cfg->queue_wait_s;
        if (j->wait_tail)
            j->wait_tail->wnext = job;
        else
            j->wait_head = job;
        j->wait_tail = job;
        j->nwaiting++;
        j->waited++;
        if (j->nwaiting == 1)
            pthread_cond_signal(&j->wait_cv);
    } else {
        start_locked(j, job, pixels);
    }
    pthread_mutex_unlock(&j->lock);
    return 0;
}

int srv_jobs_submit(srv_jobs *j, srv_scene *sc, const api_render_req *req, srv_defer *defer, uint64_t client,
                    char id[SRV_JOB_ID_BUF], api_response *e)
{
    return submit(j, sc, req, defer, client, id, e, 0);
}

int srv_jobs_submit_accuracy(srv_jobs *j, srv_scene *sc, const api_render_req *req, srv_defer *defer, uint64_t client,
                             api_response *e)
{
    char id[SRV_JOB_ID_BUF];
    return submit(j, sc, req, defer, client, id, e, 1);
}

/* The async job with this id; caller holds the lock. */
void srv_jobs_cancel_all(srv_jobs *j)
{
    pthread_mutex_lock(&j->lock);
    while (j->wait_head) {
        srv_job *w = j->wait_head;
        unlink_waiting(j, NULL, w);
        api_response res;
        api_response_init(&res);
        api_error_busy(&res, j->srv->cfg.retry_after_s, "render cancelled: the server is shutting down");
        drop_waiting_locked(j, w, &res);
    }
    while (j->ring)
        srv_job_cancel_locked(j, j->ring, "cancelled: the server is shutting down");
    /* Jobs whose last chunks are in flight, or whose pilot runs, are no longer in the ring. */
    for (srv_job *job = j->table; job; job = job->tnext)
        srv_job_cancel_locked(j, job, "cancelled: the server is shutting down");
    for (srv_job *job = j->piloting; job; job = job->pnext)
        srv_job_cancel_locked(j, job, "cancelled: the server is shutting down");
    pthread_mutex_unlock(&j->lock);
}

int srv_jobs_active(srv_jobs *j)
{
    pthread_mutex_lock(&j->lock);
    int n = j->active;
    pthread_mutex_unlock(&j->lock);
    return n;
}

void srv_jobs_wait_stats(srv_jobs *j, srv_wait_stats *w)
{
    pthread_mutex_lock(&j->lock);
    w->waiting = j->nwaiting;
    w->waited = j->waited;
    w->admitted = j->admitted;
    w->expired = j->wait_expired;
    w->rejected = j->rejected;
    pthread_mutex_unlock(&j->lock);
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
    pthread_cond_broadcast(&j->wait_cv);
    pthread_mutex_unlock(&j->lock);
    for (int i = 0; i < j->nworkers; i++)
        pthread_join(j->tids[i], NULL);
    if (j->wait_started)
        pthread_join(j->wait_tid, NULL);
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
    assert(j->active == 0 && j->busy == 0 && !j->ring && !j->wait_head && j->nwaiting == 0);
    pthread_mutex_unlock(&j->lock);
    pthread_cond_destroy(&j->work);
    pthread_cond_destroy(&j->idle);
    pthread_cond_destroy(&j->wait_cv);
    pthread_mutex_destroy(&j->lock);
    free(j->tids);
    free(j);
}
