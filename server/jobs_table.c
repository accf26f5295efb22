/* jobs_table.c - the async job table: finished jobs kept for --job-ttl
 * (within --max-jobs and --max-result-bytes), and what GET and DELETE
 * /v1/jobs/{id} answer: status, image, cancel. Split from jobs.c, which
 * accepts and queues the jobs. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/dapple.h"
#include "jobs_int.h"

static const char *const JOB_STATE_NAMES[JOB_NSTATES] = {"queued", "running", "done", "failed", "cancelled"};

/* The table is swept before each lookup and each start (jobs_int.h). */
void srv_jobs_sweep_locked(srv_jobs *j)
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

static srv_job *find_locked(srv_jobs *j, const char *id)
{
    srv_jobs_sweep_locked(j);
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
    if (job->state == JOB_DONE) {
        cJSON *st = api_stats_json(&job->stats, &job->plan, &job->req.params, job->t_end - job->t_start);
        api_stats_add_plan(st, &job->req.autoplan);
        cJSON_AddItemToObject(o, "stats", st);
    } else
        cJSON_AddNullToObject(o, "stats");
    if (job->state == JOB_FAILED || job->state == JOB_CANCELLED) {
        cJSON *e = cJSON_AddObjectToObject(o, "error");
        cJSON_AddStringToObject(e, "code", job->state == JOB_FAILED ? api_code_name(api_code_from_dp(job->err.code))
                                                                    : "conflict");
        cJSON_AddStringToObject(e, "message", job->state == JOB_FAILED ? job->err.message
                                              : job->cancel_why       ? job->cancel_why
                                                                      : "cancelled");
        if (job->state == JOB_FAILED && job->err.field[0])
            cJSON_AddStringToObject(e, "field", job->err.field);
        else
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

void srv_job_cancel_locked(srv_jobs *j, srv_job *job, const char *why)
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
        srv_job_cancel_locked(j, job, "cancelled by DELETE /v1/jobs");
        o = status_json(job);
    }
    pthread_mutex_unlock(&j->lock);
    if (!job)
        api_error(resp, API_NOT_FOUND, NULL, "no job %s", id);
    else
        api_response_json(resp, 200, o);
}

