/* jobs_run.c - the render workers. Every job is cut into small square chunks
 * (about SRV_CHUNK_RAYS rays each) rendered as tile windows, which the core
 * guarantees are identical to the same pixels of a full render; workers take
 * one chunk at a time from the jobs in round-robin order, so a long render
 * shares the workers with every job behind it instead of blocking them, and one
 * job alone still uses every worker. */
#include <assert.h>
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "core/dapple.h"
#include "jobs_int.h"

/* Workers yield to the HTTP threads: SCHED_BATCH and a higher nice value keep
 * /healthz answering in milliseconds while every core renders. */
#define SRV_WORKER_NICE 5

/* The settings a job rendered with: the "settings" of a JSON answer and, with
 * exact_seed, the "dapple:settings" of an image (deterministic, so the same
 * request gives the same bytes; the seed as its exact decimal digits, which a
 * cJSON number loses past 15). Returns a new object, or NULL out of memory. */
static cJSON *settings_json(const srv_job *job, int exact_seed)
{
    char seed[24];
    snprintf(seed, sizeof seed, "%llu", (unsigned long long)job->req.params.seed);
    const dp_render_params *p = &job->req.params;
    int win[4] = {job->wx, job->wy, job->ww, job->wh};
    cJSON *o = cJSON_CreateObject();
    cJSON_AddStringToObject(o, "scene", job->sc->id);
    cJSON_AddStringToObject(o, "effect", dp_effect_name(p->effect));
    cJSON_AddStringToObject(o, "mode", p->mode == DP_MODE_ORDINARY ? "ordinary" : "prefiltered");
    cJSON_AddNumberToObject(o, "width", p->width);
    cJSON_AddNumberToObject(o, "height", p->height);
    cJSON_AddNumberToObject(o, "spp", p->spp);
    cJSON_AddNumberToObject(o, "rays", p->rays);
    cJSON_AddNumberToObject(o, "light", p->light);
    if (exact_seed)
        cJSON_AddRawToObject(o, "seed", seed);
    else
        cJSON_AddNumberToObject(o, "seed", (double)p->seed);
    cJSON_AddStringToObject(o, "output", p->output == DP_OUT_SHADED ? "shaded" : "visibility");
    if (p->estimate_error) /* other ray patterns: part of what reproduces the image */
        cJSON_AddTrueToObject(o, "estimate_error");
    if (!cJSON_AddItemToObject(o, "tile", cJSON_CreateIntArray(win, 4))) {
        cJSON_Delete(o);
        return NULL;
    }
    return o;
}

/* Builds the image (or statistics) response of a finished job. Runs without the lock. */
static void build_result(srv_job *job, double wall, api_response *res)
{
    if (job->pilot_only) {
        cJSON *o = api_accuracy_json(&job->pilot, &job->req.params);
        if (o)
            api_response_json(res, 200, o);
        else
            api_error(res, API_INTERNAL, NULL, "out of memory for the answer");
        return;
    }
    char plan[1024];
    const dp_render_params *p = &job->req.params;
    cJSON *st = api_stats_json(&job->stats, &job->plan, p, wall);
    cJSON_AddNumberToObject(st, "worker_seconds", round(job->worker_seconds * 1e6) / 1e6);
    cJSON_AddNumberToObject(st, "workers", __builtin_popcountll(job->worker_mask));
    api_stats_add_plan(st, &job->req.autoplan);
    char *stats = api_json_compact(st);
    api_plan_text(&job->plan, p, plan, sizeof plan);
    api_plan_text_goal(&job->req.autoplan, plan, sizeof plan);
    cJSON *settings = settings_json(job, job->req.format != API_FMT_JSON);
    char *settings_text = job->req.format == API_FMT_JSON || !settings ? NULL : cJSON_PrintUnformatted(settings);
    if (!settings || (job->req.format != API_FMT_JSON && !settings_text)) {
        api_error(res, API_INTERNAL, NULL, "out of memory for the answer");
    } else if (job->req.format == API_FMT_JSON) {
        cJSON *o = cJSON_CreateObject();
        cJSON_AddItemToObject(o, "stats", st);
        st = NULL;
        cJSON_AddItemToObject(o, "settings", settings);
        settings = NULL;
        cJSON_AddStringToObject(o, "plan", plan);
        api_response_json(res, 200, o);
    } else {
        /* Only deterministic metadata goes into the file (timings would break "same
         * request, same bytes"); the statistics travel in X-Dapple-Stats. */
        dp_kv meta[] = {{"dapple:settings", settings_text}, {"Software", "dapple " DAPPLE_VERSION}};
        unsigned char *buf = NULL;
        size_t len = 0;
        dp_error err;
        dp_error_clear(&err);
        if (dp_image_encode(job->req.format, job->ww, job->wh, 1, job->pixels, meta, 2, &buf, &len, &err) == DP_OK)
            api_response_take(res, 200, dp_image_mime(job->req.format), buf, len);
        else
            api_error(res, API_INTERNAL, "format", "encoding the image failed: %s", err.message);
    }
    cJSON_Delete(st);
    cJSON_Delete(settings);
    free(settings_text);
    if (stats)
        api_response_header(res, "X-Dapple-Stats", "%s", stats);
    api_response_header(res, "X-Dapple-Plan", "%s", plan);
    api_response_header(res, "X-Dapple-Scene", "%s", job->sc->id);
    if (job->async)
        api_response_header(res, "X-Dapple-Job", "%s", job->id);
    free(stats);
}

/* Accounting shared by every way a job ends; answers a sync request with res
 * (moved). Caller holds the lock. */
static void finish_locked(srv_jobs *j, srv_job *job, api_response *res)
{
    assert(!job->finished && !job->in_ring && job->in_flight == 0);
    job->finished = 1;
    job->t_end = dp_now_seconds();
    j->active--;
    j->pixel_bytes -= job->pixel_bytes;
    free(job->pixels);
    job->pixels = NULL;
    srv_scene_unacquire(job->sc); /* the registry lock comes after ours, never before */
    job->sc = NULL;
    if (job->defer) {
        srv_defer_complete(job->defer, res);
        srv_defer_release(job->defer);
        job->defer = NULL;
    } else {
        api_response_move(&job->result, res);
    }
    api_response_free(res);
    srv_jobs_check_locked(j);
    pthread_cond_broadcast(&j->idle);
    srv_job_unref_locked(j, job); /* the scheduler's reference */
    srv_jobs_admit_locked(j);
}

void srv_job_finish_cancelled(srv_jobs *j, srv_job *job)
{
    if (job->finished)
        return;
    if (job->state != JOB_CANCELLED)
        srv_job_set_state(j, job, JOB_CANCELLED);
    api_response res;
    api_response_init(&res);
    if (atomic_load(&j->srv->stopping))
        api_error_busy(&res, j->srv->cfg.retry_after_s, "render cancelled: the server is shutting down");
    else
        api_error(&res, API_CONFLICT, NULL, "render cancelled%s%s", job->cancel_why ? ": " : "",
                  job->cancel_why ? job->cancel_why : " (the client went away)");
    finish_locked(j, job, &res);
}

/* Renders chunk c of job into buf and copies it into the job's pixels. */
static dp_status render_chunk(srv_job *job, int c, float *buf, dp_render_stats *st, dp_error *err)
{
    dp_render_params p = job->req.params;
    int cx = c % job->ncx, cy = c / job->ncx;
    int x0 = job->wx + cx * job->chunk, y0 = job->wy + cy * job->chunk;
    int w = job->wx + job->ww - x0 < job->chunk ? job->wx + job->ww - x0 : job->chunk;
    int h = job->wy + job->wh - y0 < job->chunk ? job->wy + job->wh - y0 : job->chunk;
    p.tile_x = x0;
    p.tile_y = y0;
    p.tile_w = w;
    p.tile_h = h;
    p.tile_size = job->chunk;
    p.threads = 1;
    dp_status rc = dp_render(job->sc->scene, &p, buf, st, err);
    if (rc != DP_OK)
        return rc;
    for (int y = 0; y < h; y++)
        memcpy(job->pixels + (size_t)(y0 - job->wy + y) * (size_t)job->ww + (size_t)(x0 - job->wx),
               buf + (size_t)y * (size_t)w, (size_t)w * sizeof(float));
    return DP_OK;
}

/* Called after a chunk returns: ends the job if that was its last one. Caller holds the lock. */
static void after_chunk(srv_jobs *j, srv_job *job)
{
    if (job->finished)
        return;
    int stopped = atomic_load(&job->cancel) || job->state == JOB_FAILED;
    if (stopped) {
        if (!job->in_ring && job->in_flight == 0) {
            if (job->state == JOB_FAILED) {
                api_response res;
                api_response_init(&res);
                api_error_from_dp(&res, &job->err);
                finish_locked(j, job, &res);
            } else {
                srv_job_finish_cancelled(j, job);
            }
        }
        return;
    }
    if (job->done_chunks < job->nchunks)
        return;
    /* The last chunk: encode without the lock (the job is out of the ring and
     * nothing else touches its pixels now). */
    double wall = dp_now_seconds() - job->t_start;
    job->refs++;
    job->encoding = 1;
    pthread_mutex_unlock(&j->lock);
    api_response res;
    api_response_init(&res);
    build_result(job, wall, &res);
    pthread_mutex_lock(&j->lock);
    job->encoding = 0;
    size_t max_result = j->srv->cfg.max_result_bytes;
    if (job->async && res.status == 200 && res.body_len > max_result) {
        /* It could never be kept: say so instead of dropping it unseen. */
        size_t n = res.body_len;
        api_response_free(&res);
        dp_fail(&job->err, DP_ERR_TOO_LARGE, "width", "the image is %zu bytes; finished async results are kept up to "
                "%zu bytes (--max-result-bytes)", n, max_result);
        api_error_from_dp(&res, &job->err);
    }
    if (job->state == JOB_CANCELLED) {
        api_response_free(&res);
        srv_job_finish_cancelled(j, job);
    } else {
        srv_job_set_state(j, job, res.status == 200 ? JOB_DONE : JOB_FAILED);
        if (res.status != 200 && job->err.code == DP_OK)
            dp_fail(&job->err, DP_ERR_INTERNAL, "format", "encoding the image failed");
        if (!job->pilot_only)
            srv_metrics_render(&j->srv->metrics, wall, job->stats.camera_rays, job->stats.occlusion_rays,
                               job->req.params.effect);
        job->t_end = dp_now_seconds();
        finish_locked(j, job, &res);
    }
    srv_job_unref_locked(j, job);
}

/* Runs the pilot of job (a copy of its request, r) and plans it: r's mode and
 * rays, or job->pilot for the accuracy curve. The renders stop on the job's
 * cancel flag and at deadline (0: none). Runs without the lock; returns the
 * planner's status with err filled. */
static dp_status run_pilot(srv_job *job, api_render_req *r, double deadline, uint64_t max_rays, dp_error *err)
{
    r->params.deadline = deadline;
    dp_status rc = job->pilot_only ? dp_pilot_run(job->sc->scene, &r->params, NULL, max_rays, &job->pilot, err)
                                   : api_render_plan_goal(job->sc->scene, r, max_rays, err);
    r->params.deadline = 0.0;
    return rc;
}

/* The worker's piece of a planning job: takes it out of the ring, runs its
 * pilot without the lock, then queues its chunks (or, for the accuracy curve,
 * ends it). A pilot stopped by the deadline fails the job as an over-long
 * chunk does; a goal out of reach fails it with the planner's error (a sync
 * request's answer; an async job's error). Caller holds the lock, which is
 * released and re-taken. */
static void plan_job(srv_jobs *j, srv_job *job, uint64_t me)
{
    job->planning = 0;
    job->in_flight++;
    job->worker_mask |= me;
    srv_ring_remove(j, job);
    job->pnext = j->piloting;
    j->piloting = job;
    if (job->state == JOB_QUEUED) {
        srv_job_set_state(j, job, JOB_RUNNING);
        job->t_start = dp_now_seconds();
    }
    j->busy++;
    const double limit = j->srv->cfg.max_render_seconds;
    const uint64_t max_rays = j->srv->cfg.max_request_rays;
    api_render_req r = job->req;
    pthread_mutex_unlock(&j->lock);

    dp_error err;
    dp_error_clear(&err);
    double t0 = dp_now_seconds();
    dp_status rc = run_pilot(job, &r, limit > 0 ? job->t_start + limit : 0.0, max_rays, &err);
    double dt = dp_now_seconds() - t0;

    pthread_mutex_lock(&j->lock);
    for (srv_job **pp = &j->piloting; *pp; pp = &(*pp)->pnext)
        if (*pp == job) {
            *pp = job->pnext;
            break;
        }
    job->pnext = NULL;
    j->busy--;
    job->in_flight--;
    job->worker_seconds += dt;
    int live = !atomic_load(&job->cancel) && job->state == JOB_RUNNING;
    if (live && rc == DP_ERR_CANCELLED) {
        dp_fail(&err, DP_ERR_TOO_LARGE, "", "the %s ran longer than %g s (--max-render-seconds) and was stopped "
                "in the planner's pilot", job->pilot_only ? "accuracy curve" : "render", limit);
        rc = DP_ERR_TOO_LARGE;
    }
    if (live && rc == DP_OK) {
        job->req = r;
        if (job->pilot_only) {
            job->nchunks = 0; /* done: after_chunk answers the curve */
        } else if (srv_job_layout(j, job, &err) != 0) {
            rc = err.code;
        } else {
            srv_ring_push_front(j, job);
            pthread_cond_signal(&j->work);
        }
    }
    if (live && rc != DP_OK) {
        job->err = err;
        atomic_store(&job->cancel, 1);
        srv_job_set_state(j, job, JOB_FAILED);
    }
    after_chunk(j, job);
}

/* The job the next chunk goes to: in ring order from j->ring (round robin),
 * the first of a client with the fewest jobs in the ring. A client with one
 * render beside another's sixty-three gets it done about as fast as on an idle
 * server instead of a sixty-fourth of the workers; the one with many loses
 * only the little work the others bring. Caller holds the lock. */
static srv_job *pick_job(srv_jobs *j)
{
    if (j->ring->rnext == j->ring)
        return j->ring;
    srv_client_counts cc;
    srv_ring_count_clients(j, &cc);
    if (cc.nk < 2)
        return j->ring;
    srv_job *best = j->ring;
    int best_n = srv_client_count(&cc, best->client);
    int seen = 1;
    for (srv_job *r = j->ring->rnext; r != j->ring && best_n > 1 && seen < SRV_FAIR_SCAN; r = r->rnext, seen++) {
        int n = srv_client_count(&cc, r->client);
        if (n < best_n) {
            best = r;
            best_n = n;
        }
    }
    return best;
}

void *srv_worker_main(void *arg)
{
    srv_jobs *j = arg;
    dp_thread_background(SRV_WORKER_NICE);
    float *buf = malloc(sizeof(float) * SRV_CHUNK_MAX_SIDE * SRV_CHUNK_MAX_SIDE);
    pthread_mutex_lock(&j->lock);
    const uint64_t me = 1ull << (j->worker_ids++ % 64);
    for (;;) {
        while (!j->stop && !j->ring)
            pthread_cond_wait(&j->work, &j->lock);
        if (!j->ring)
            break;
        srv_job *job = pick_job(j);
        double limit = j->srv->cfg.max_render_seconds;
        if (limit > 0 && job->t_start > 0 && dp_now_seconds() - job->t_start > limit && !atomic_load(&job->cancel)) {
            /* Over its time: the chunks in flight stop (within a row), no new one starts. */
            dp_fail(&job->err, DP_ERR_TOO_LARGE, "", "the render ran longer than %g s (--max-render-seconds) and was "
                    "stopped after %d of %d chunks", limit, job->done_chunks, job->nchunks);
            atomic_store(&job->cancel, 1);
            srv_job_set_state(j, job, JOB_FAILED);
            srv_ring_remove(j, job);
            after_chunk(j, job);
            continue;
        }
        if (atomic_load(&job->cancel) || !buf) {
            if (!buf) {
                dp_fail(&job->err, DP_ERR_NOMEM, "", "out of memory for a worker buffer");
                srv_job_set_state(j, job, JOB_FAILED);
            }
            srv_ring_remove(j, job);
            after_chunk(j, job);
            continue;
        }
        if (job->planning) {
            plan_job(j, job, me);
            continue;
        }
        assert(job->next_chunk < job->nchunks);
        int c = job->next_chunk++;
        job->in_flight++;
        job->worker_mask |= me;
        if (job->next_chunk >= job->nchunks)
            srv_ring_remove(j, job);
        else
            j->ring = job->rnext; /* round robin: the next job gets the next chunk */
        /* A submit wakes one worker; each worker that takes a chunk while more
         * are left wakes the next, so one render spreads over every idle worker. */
        if (j->ring && j->busy + 1 < j->nworkers)
            pthread_cond_signal(&j->work);
        if (job->state == JOB_QUEUED) {
            srv_job_set_state(j, job, JOB_RUNNING);
            job->t_start = dp_now_seconds();
        }
        j->busy++;
        pthread_mutex_unlock(&j->lock);

        dp_render_stats st;
        memset(&st, 0, sizeof st);
        dp_error err;
        dp_error_clear(&err);
        double t0 = dp_now_seconds();
        dp_status rc = render_chunk(job, c, buf, &st, &err);
        double dt = dp_now_seconds() - t0;

        pthread_mutex_lock(&j->lock);
        j->busy--;
        job->in_flight--;
        assert(j->busy >= 0 && job->in_flight >= 0 && job->done_chunks < job->nchunks);
        job->worker_seconds += dt;
        dp_render_stats_add(&job->stats, &st);
        if (rc == DP_OK) {
            job->done_chunks++;
        } else if (rc != DP_ERR_CANCELLED && job->state != JOB_CANCELLED && job->state != JOB_FAILED) {
            job->err = err;
            srv_job_set_state(j, job, JOB_FAILED);
            srv_ring_remove(j, job);
        }
        after_chunk(j, job);
    }
    pthread_mutex_unlock(&j->lock);
    free(buf);
    return NULL;
}
