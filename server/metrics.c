/* metrics.c - counters and the Prometheus text exposition of GET /metrics. */
#define _GNU_SOURCE /* open_memstream */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "srv.h"

static const double BUCKETS[SRV_HIST_BUCKETS] = {0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5,
                                                 1,     2.5,  5,     10,   30,  60,  300};

void srv_metrics_init(srv_metrics *m)
{
    memset(m, 0, sizeof *m);
    pthread_mutex_init(&m->lock, NULL);
}

void srv_metrics_destroy(srv_metrics *m) { pthread_mutex_destroy(&m->lock); }

void srv_metrics_request(srv_metrics *m, const char *route, int code)
{
    pthread_mutex_lock(&m->lock);
    int i;
    for (i = 0; i < m->nreq; i++)
        if (m->req[i].code == code && strcmp(m->req[i].route, route) == 0)
            break;
    if (i == m->nreq && m->nreq < (int)(sizeof m->req / sizeof m->req[0])) {
        m->req[i].route = route; /* route templates are static strings */
        m->req[i].code = code;
        m->req[i].n = 0;
        m->nreq++;
    }
    if (i < m->nreq)
        m->req[i].n++;
    if (code == 503)
        m->busy_rejections++;
    pthread_mutex_unlock(&m->lock);
}

void srv_metrics_render(srv_metrics *m, double seconds, uint64_t camera_rays, uint64_t occlusion_rays, int effect)
{
    pthread_mutex_lock(&m->lock);
    int b = 0;
    while (b < SRV_HIST_BUCKETS && seconds > BUCKETS[b])
        b++;
    m->hist[b]++;
    m->hist_sum += seconds;
    m->hist_count++;
    m->rays_camera += camera_rays;
    if (effect == DP_AO)
        m->rays_ao += occlusion_rays;
    else
        m->rays_shadow += occlusion_rays;
    pthread_mutex_unlock(&m->lock);
}

void srv_metrics_prepare(srv_metrics *m, double prefilter_s, double prepare_s)
{
    pthread_mutex_lock(&m->lock);
    m->prefilter_seconds += prefilter_s;
    m->prepare_seconds += prepare_s;
    pthread_mutex_unlock(&m->lock);
}

char *srv_metrics_text(srv *s, size_t *len)
{
    char *buf = NULL;
    size_t n = 0;
    FILE *f = open_memstream(&buf, &n);
    if (!f)
        return NULL;
    int scenes = 0, by_state[4] = {0}, jobs[5] = {0}, busy = 0;
    size_t bytes = 0;
    srv_registry_stats(s->reg, &scenes, &bytes, by_state);
    srv_jobs_counts(s->jobs, jobs, &busy);
    srv_metrics *m = &s->metrics;
    pthread_mutex_lock(&m->lock);
    fprintf(f, "# HELP dapple_requests_total HTTP requests answered, by route template and status.\n"
               "# TYPE dapple_requests_total counter\n");
    for (int i = 0; i < m->nreq; i++)
        fprintf(f, "dapple_requests_total{route=\"%s\",code=\"%d\"} %llu\n", m->req[i].route, m->req[i].code,
                (unsigned long long)m->req[i].n);
    fprintf(f, "# HELP dapple_render_seconds Wall time of finished renders.\n# TYPE dapple_render_seconds histogram\n");
    uint64_t cum = 0;
    for (int b = 0; b < SRV_HIST_BUCKETS; b++) {
        cum += m->hist[b];
        fprintf(f, "dapple_render_seconds_bucket{le=\"%g\"} %llu\n", BUCKETS[b], (unsigned long long)cum);
    }
    cum += m->hist[SRV_HIST_BUCKETS];
    fprintf(f, "dapple_render_seconds_bucket{le=\"+Inf\"} %llu\n", (unsigned long long)cum);
    fprintf(f, "dapple_render_seconds_sum %.6f\ndapple_render_seconds_count %llu\n", m->hist_sum,
            (unsigned long long)m->hist_count);
    fprintf(f, "# HELP dapple_rays_total Rays traced by finished renders, by kind.\n# TYPE dapple_rays_total counter\n");
    fprintf(f, "dapple_rays_total{kind=\"camera\"} %llu\n", (unsigned long long)m->rays_camera);
    fprintf(f, "dapple_rays_total{kind=\"shadow\"} %llu\n", (unsigned long long)m->rays_shadow);
    fprintf(f, "dapple_rays_total{kind=\"ao\"} %llu\n", (unsigned long long)m->rays_ao);
    fprintf(f, "# HELP dapple_prefilter_seconds_total Time spent prefiltering scenes.\n"
               "# TYPE dapple_prefilter_seconds_total counter\ndapple_prefilter_seconds_total %.6f\n",
            m->prefilter_seconds);
    fprintf(f, "# HELP dapple_prepare_seconds_total Time spent preparing scenes (BVH build and prefilter).\n"
               "# TYPE dapple_prepare_seconds_total counter\ndapple_prepare_seconds_total %.6f\n",
            m->prepare_seconds);
    pthread_mutex_unlock(&m->lock);
    static const char *sstates[] = {"loading", "prefiltering", "ready", "failed"};
    fprintf(f, "# HELP dapple_scenes_resident Scenes in the registry.\n# TYPE dapple_scenes_resident gauge\n"
               "dapple_scenes_resident %d\n", scenes);
    fprintf(f, "# HELP dapple_scenes Scenes in the registry, by state.\n# TYPE dapple_scenes gauge\n");
    for (int i = 0; i < 4; i++)
        fprintf(f, "dapple_scenes{state=\"%s\"} %d\n", sstates[i], by_state[i]);
    fprintf(f, "# HELP dapple_scene_bytes Resident bytes of all scenes (deleted ones still held by renders too).\n"
               "# TYPE dapple_scene_bytes gauge\ndapple_scene_bytes %zu\n", bytes);
    fprintf(f, "# HELP dapple_scene_bytes_budget The --max-scene-bytes budget (0: none).\n"
               "# TYPE dapple_scene_bytes_budget gauge\ndapple_scene_bytes_budget %zu\n", s->cfg.max_scene_bytes);
    static const char *jstates[] = {"queued", "running", "done", "failed", "cancelled"};
    fprintf(f, "# HELP dapple_jobs Render jobs known now, by state.\n# TYPE dapple_jobs gauge\n");
    for (int i = 0; i < 5; i++)
        fprintf(f, "dapple_jobs{state=\"%s\"} %d\n", jstates[i], jobs[i]);
    fprintf(f, "# HELP dapple_queue_capacity Jobs that may be queued or running at once (--queue).\n"
               "# TYPE dapple_queue_capacity gauge\ndapple_queue_capacity %d\n", s->cfg.queue);
    srv_wait_stats ws;
    srv_jobs_wait_stats(s->jobs, &ws);
    fprintf(f, "# HELP dapple_queue_waiting Renders waiting for a slot of the full queue now (--queue-wait).\n"
               "# TYPE dapple_queue_waiting gauge\ndapple_queue_waiting %d\n", ws.waiting);
    fprintf(f, "# HELP dapple_queue_waits_total Renders that found the queue full and waited, by outcome.\n"
               "# TYPE dapple_queue_waits_total counter\ndapple_queue_waits_total{outcome=\"admitted\"} %llu\n"
               "dapple_queue_waits_total{outcome=\"expired\"} %llu\n", (unsigned long long)ws.admitted,
            (unsigned long long)ws.expired);
    fprintf(f, "# HELP dapple_queue_rejected_total Renders answered 503 busy without waiting.\n"
               "# TYPE dapple_queue_rejected_total counter\ndapple_queue_rejected_total %llu\n",
            (unsigned long long)ws.rejected);
    fprintf(f, "# HELP dapple_workers Render worker threads, and how many are busy.\n# TYPE dapple_workers gauge\n"
               "dapple_workers{state=\"total\"} %d\ndapple_workers{state=\"busy\"} %d\n", s->cfg.workers, busy);
    fprintf(f, "# HELP dapple_http_requests_in_flight Requests being answered now (parked ones included).\n"
               "# TYPE dapple_http_requests_in_flight gauge\ndapple_http_requests_in_flight %d\n",
            atomic_load(&s->active_requests));
    fprintf(f, "# HELP dapple_uptime_seconds Seconds since start.\n# TYPE dapple_uptime_seconds gauge\n"
               "dapple_uptime_seconds %.3f\n", srv_uptime(s));
    if (fclose(f) != 0) {
        free(buf);
        return NULL;
    }
    *len = n;
    return buf;
}
