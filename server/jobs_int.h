/* jobs_int.h - the render scheduler's private state, shared by jobs.c (the
 * table and the HTTP-facing calls) and jobs_run.c (the workers). */
#ifndef SRV_JOBS_INT_H
#define SRV_JOBS_INT_H

#include "srv.h"

typedef enum srv_job_state { JOB_QUEUED = 0, JOB_RUNNING, JOB_DONE, JOB_FAILED, JOB_CANCELLED, JOB_NSTATES } srv_job_state;

/* Work per chunk, in rays: a few milliseconds on one core, so a job arriving
 * behind a long one waits at most about that long for a worker. */
#define SRV_CHUNK_RAYS 4096
#define SRV_CHUNK_MAX_SIDE 64
#define SRV_FAIR_CLIENTS 32   /* distinct clients the admission counts apart; more share one count (0) */
#define SRV_FAIR_SCAN 256     /* jobs of the ring, and waiting requests, looked at per fair choice: O(1) under the lock */
#define SRV_WAIT_TICK_MS 20   /* how often the waiting room looks for expired waits and gone clients */

typedef struct srv_job {
    char id[SRV_JOB_ID_BUF];
    int refs;               /* under the lock: the scheduler's and the table's */
    srv_scene *sc;          /* acquired (renders++) */
    api_render_req req;
    dp_plan plan;
    int wx, wy, ww, wh;     /* the window rendered */
    int chunk, ncx, nchunks;/* square chunks of `chunk` pixels, ncx per row */
    int next_chunk, done_chunks, in_flight;
    float *pixels;          /* ww*wh, freed when finished */
    size_t pixel_bytes;
    atomic_int cancel;      /* per-row check inside dp_render */
    srv_job_state state;    /* what GET /v1/jobs shows */
    int finished;           /* accounting done: no longer active */
    int in_ring, async;
    int encoding;           /* the last chunk's worker is encoding without the lock */
    char scene_id[65];      /* kept after the scene is released */
    dp_render_stats stats;
    double worker_seconds;
    uint64_t worker_mask;   /* bit (worker number % 64) of each worker that rendered a chunk */
    double t_submit, t_start, t_end;
    api_response result;    /* the answer once done (async: kept for /image) */
    dp_error err;
    srv_defer *defer;       /* sync: the connection waiting */
    uint64_t client;        /* the client address's key (srv_request.client): fairness */
    int waiting;            /* in the waiting room: not counted, no pixels, not in the ring */
    double deadline;        /* waiting: when its --queue-wait runs out */
    struct srv_job *wnext;  /* waiting room, oldest first */
    const char *cancel_why;
    struct srv_job *rnext, *rprev; /* round-robin ring of jobs with chunks left */
    struct srv_job *tnext;         /* async table */
    /* A planned render (target_rmse, time_budget_ms, mode auto) or the accuracy
     * curve: its first piece of work is the planner's pilot, run by a worker like
     * a chunk (cancel flag, --max-render-seconds, queue limits), then the chunks. */
    int planning;           /* the pilot is still to run (or running: in_flight 1, out of the ring) */
    int pilot_only;         /* GET /v1/scenes/{id}/accuracy: the pilot is the whole job, its answer the curve */
    dp_pilot pilot;         /* pilot_only: what the pilot measured */
    struct srv_job *pnext;  /* jobs whose pilot is running (shutdown cancels them) */
} srv_job;

struct srv_jobs {
    pthread_mutex_t lock;
    pthread_cond_t work, idle, wait_cv;
    srv *srv;
    srv_job *ring;          /* next job to take a chunk from */
    srv_job *table;         /* async jobs, newest first */
    srv_job *piloting;      /* jobs whose pilot a worker runs now (at most one per worker) */
    int ntable;
    int active;             /* jobs not finished */
    int busy;               /* workers rendering a chunk */
    size_t pixel_bytes;     /* of active jobs */
    int counts[JOB_NSTATES];
    int stop;
    int nworkers;
    int worker_ids;         /* numbers handed to starting workers */
    pthread_t *tids;
    /* The waiting room (sync renders that found the queue full): */
    srv_job *wait_head, *wait_tail;
    int nwaiting;
    uint64_t waited, admitted, wait_expired, rejected;
    pthread_t wait_tid;
    int wait_started;
};

/* Asserts the scheduler's counts agree (per-state counts, active jobs, busy
 * workers); caller holds the lock. */
void srv_jobs_check_locked(const srv_jobs *j);
/* Changes a job's visible state, keeping the per-state counts; caller holds the lock. */
void srv_job_set_state(srv_jobs *j, srv_job *job, srv_job_state st);
/* Drops a reference; the last one frees the job. Caller holds the lock. */
void srv_job_unref_locked(srv_jobs *j, srv_job *job);
/* Removes job from the ring; caller holds the lock. */
void srv_ring_remove(srv_jobs *j, srv_job *job);
/* Puts job first in the ring (a new job, or a planned one with its chunks now known); caller holds the lock. */
void srv_ring_push_front(srv_jobs *j, srv_job *job);
/* Sets a job's render plan and chunks from its params, and checks its rays
 * against --max-request-rays. Returns 0, or -1 with err filled (too large,
 * naming rays). */
int srv_job_layout(const srv_jobs *j, srv_job *job, dp_error *err);
/* Drops finished async jobs past their time to live, the oldest finished
 * ones beyond --max-jobs, and the oldest finished ones whose results would
 * take the kept bytes past --max-result-bytes (jobs_table.c). Caller holds the lock. */
void srv_jobs_sweep_locked(srv_jobs *j);
/* Cancels job: stops its chunks (jobs_table.c); caller holds the lock. */
void srv_job_cancel_locked(srv_jobs *j, srv_job *job, const char *why);
/* Ends a cancelled job whose chunks have all returned; caller holds the lock,
 * which is released and re-taken around answering its connection. */
void srv_job_finish_cancelled(srv_jobs *j, srv_job *job);
/* Jobs in the ring per client (the first SRV_FAIR_CLIENTS clients met; others count 0). */
typedef struct srv_client_counts {
    uint64_t key[SRV_FAIR_CLIENTS];
    int n[SRV_FAIR_CLIENTS];
    int nk;
} srv_client_counts;
/* Counts the ring's jobs per client; caller holds the lock. */
void srv_ring_count_clients(const srv_jobs *j, srv_client_counts *cc);
/* The count of key in cc (0 if absent). */
int srv_client_count(const srv_client_counts *cc, uint64_t key);
/* Starts waiting renders while the queue has room, fairest client first;
 * caller holds the lock. */
void srv_jobs_admit_locked(srv_jobs *j);
/* Worker thread body. */
void *srv_worker_main(void *arg);

#endif
