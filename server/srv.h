/* srv.h - the `dappled serve` process: configuration, deferred responses,
 * the scene registry, the render job scheduler, metrics and the HTTP glue.
 * Prefix srv_ throughout. */
#ifndef SRV_H
#define SRV_H

#include <pthread.h>
#include <stdatomic.h>
#include <stddef.h>
#include <stdint.h>

#include "../api/api.h"
#include "core/dapple.h"

#ifndef DAPPLE_VERSION
#define DAPPLE_VERSION "0.1.0"
#endif

#define SRV_MAX_STARTUP_SCENES 64
#define SRV_MAX_PEERS 32
#define SRV_JOB_PREFIX_MAX 16 /* --job-prefix characters */
#define SRV_JOB_ID_BUF (SRV_JOB_PREFIX_MAX + 1 + 32 + 1) /* PREFIX-, 32 hex, NUL */
#define SRV_PEER_TIMEOUT_S 30.0
#define SRV_MAX_ALLOWED 32            /* --allowed-host, --allowed-origin: times each may be given */
#define SRV_MAX_REQUEST_RAYS 1000000000ull /* --max-request-rays default */
#define SRV_MAX_RENDER_SECONDS 300.0  /* --max-render-seconds default */
#define SRV_MAX_RESULT_BYTES ((size_t)256 << 20) /* --max-result-bytes default */
#define SRV_MAX_TRANSFERS 4           /* --max-transfers default */
#define SRV_QUEUE_WAIT_S 2.0          /* --queue-wait default */

typedef struct srv_config {
    char host[64];          /* numeric IPv4 or IPv6 address */
    int port;               /* 0: any free port */
    const char *token;      /* bearer token for POST/PUT/DELETE, or NULL */
    int insecure_no_auth;
    int loopback;           /* host is a loopback address */
    const char *scene_root; /* mesh paths of posted scenes are confined here */
    int workers;            /* render threads */
    int http_threads;       /* libmicrohttpd polling threads */
    int queue;              /* render jobs queued or running at most */
    int max_loads;          /* scene loads in flight at most */
    size_t max_scene_bytes; /* resident scene budget; 0: unlimited */
    size_t max_render_bytes;/* pixel buffers of jobs in flight */
    size_t max_json_bytes;
    size_t max_file_bytes;  /* PUT /v1/scenes/{id}/prefiltered bodies */
    const char *scenes[SRV_MAX_STARTUP_SCENES];
    int nscenes;
    int no_default_scene;
    double drain_seconds;
    int max_connections, max_per_ip, timeout_s;
    int job_ttl_s, max_jobs;
    int quiet;              /* no request log lines */
    int retry_after_s;
    double queue_wait_s;    /* a sync render finding the queue full waits this long for a slot; 0: 503 at once */
    /* Who may send what (guard.c): */
    const char *allowed_hosts[SRV_MAX_ALLOWED];   /* --allowed-host: Host names beyond the listening address */
    int nallowed_hosts;
    const char *allowed_origins[SRV_MAX_ALLOWED]; /* --allowed-origin: cross-origin pages that may change state */
    int nallowed_origins;
    char *token_owned;      /* --token-file: the token read from the file (token points here) */
    /* What one request may cost: */
    uint64_t max_request_rays;  /* camera plus occlusion rays of one render */
    double max_render_seconds;  /* a render running longer is stopped; 0: no limit */
    size_t max_result_bytes;    /* finished async images kept, in bytes */
    int max_transfers;          /* scene-file uploads (PUT) and exports (GET) in progress at most */
    /* Farm (cache.c): */
    const char *cache_dir;      /* --cache-dir: prefiltered scene files shared by daemons, or NULL */
    size_t cache_max_bytes;     /* --cache-max-bytes: least recently used files go beyond it; 0: no limit */
    const char *peers[SRV_MAX_PEERS]; /* --peer: daemons asked for a scene's file before it is built (peer.c) */
    int npeers;
    double peer_timeout_s;      /* --peer-timeout: one peer's whole transfer at most */
    const char *job_prefix;     /* --job-prefix: async job ids start "PREFIX-" (a balancer routes on it), or NULL */
} srv_config;

typedef struct srv srv;
typedef struct srv_registry srv_registry;
typedef struct srv_jobs srv_jobs;
typedef struct srv_watch srv_watch;

/* ---- defer.c: a response produced later, on another thread ---- */

typedef struct srv_defer {
    pthread_mutex_t lock;
    atomic_int refs;
    int done;       /* resp is final */
    int suspended;  /* the connection waits in MHD_suspend_connection */
    void *conn;     /* struct MHD_Connection * */
    int fd;         /* the client socket while suspended, for disconnect checks */
    api_response resp;
    atomic_int *cancel; /* set to 1 when the client disconnects; may be NULL */
    srv_watch *watch;
    struct srv_defer *wnext, *wprev;
} srv_defer;

/* New deferral with one reference; cancel (optional) is raised on client disconnect. NULL out of memory. */
srv_defer *srv_defer_new(atomic_int *cancel);
void srv_defer_retain(srv_defer *d);
/* Drops a reference; the last one frees d and its response. */
void srv_defer_release(srv_defer *d);
/* Makes resp (moved out) the answer and resumes the waiting connection. Later calls are ignored. */
void srv_defer_complete(srv_defer *d, api_response *resp);
/* Parks the connection until completion. Returns 1 if suspended, 0 if already done. */
int srv_defer_suspend(srv_defer *d, void *conn, int fd, srv_watch *w);
/* Moves the final response into out. Returns 1 if there was one, 0 if not done yet. */
int srv_defer_take(srv_defer *d, api_response *out);

/* The watcher thread: notices clients that hang up while their connection is suspended. */
srv_watch *srv_watch_start(void);
/* Stops and frees the watcher (no deferral may still be suspended). */
void srv_watch_stop(srv_watch *w);
/* Number of connections suspended now. */
int srv_watch_count(srv_watch *w);

/* ---- drain.c: a graceful close for connections answered before their body was read ---- */

#define SRV_DRAIN_MAX 64          /* sockets draining at once; beyond, one is closed at once */
#define SRV_DRAIN_SECONDS 2.0     /* how long a closing socket is read and discarded at most */
#define SRV_DRAIN_BYTES ((size_t)64 << 20) /* and how many bytes */

typedef struct srv_drain srv_drain;
/* Starts the drain thread. NULL on failure. */
srv_drain *srv_drain_start(void);
/* Takes a dup of the connection socket fd (whose answer is written): shuts its
 * write side down and reads and discards until the client closes, up to
 * SRV_DRAIN_SECONDS and SRV_DRAIN_BYTES, then closes it. */
void srv_drain_add(srv_drain *d, int fd);
/* Closes whatever is still draining and frees d. */
void srv_drain_stop(srv_drain *d);

/* ---- metrics.c ---- */

#define SRV_HIST_BUCKETS 14
typedef struct srv_metrics {
    pthread_mutex_t lock;
    struct {
        const char *route;
        int code;
        uint64_t n;
    } req[160];
    int nreq;
    uint64_t hist[SRV_HIST_BUCKETS + 1];
    double hist_sum;
    uint64_t hist_count;
    uint64_t rays_camera, rays_shadow, rays_ao;
    double prefilter_seconds, prepare_seconds;
    uint64_t busy_rejections;
} srv_metrics;

void srv_metrics_init(srv_metrics *m);
void srv_metrics_destroy(srv_metrics *m);
/* Counts one answered request (route template, status). */
void srv_metrics_request(srv_metrics *m, const char *route, int code);
/* Records a finished render. */
void srv_metrics_render(srv_metrics *m, double seconds, uint64_t camera_rays, uint64_t occlusion_rays, int effect);
/* Records a finished scene preparation. */
void srv_metrics_prepare(srv_metrics *m, double prefilter_s, double prepare_s);
/* Prometheus text exposition of every metric into a malloc'ed string. */
char *srv_metrics_text(srv *s, size_t *len);

/* ---- registry.c, scene_load.c, scene_id.c ---- */

typedef enum srv_scene_state { SC_LOADING = 0, SC_PREFILTERING, SC_READY, SC_FAILED } srv_scene_state;

typedef struct srv_waiter {
    srv_defer *defer;
    int created; /* the POST that created the scene: 201 rather than 200 */
    struct srv_waiter *next;
} srv_waiter;

typedef struct srv_scene {
    char id[65];
    char name[64];
    char content_id[65]; /* under the registry lock: the content id of its scene file, once exported or installed ("" before) */
    atomic_int refs;     /* holders of the entry (registry, loader, jobs): its id, state and budget share */
    srv_registry *reg;
    /* Under the registry lock: */
    srv_scene_state state;
    dp_error err;
    dp_scene *scene;     /* the entry's reference (released with the entry); immutable once READY */
    uint32_t triangles;
    size_t bytes;        /* resident, or the reservation while loading */
    double load_seconds, prepare_seconds;
    char source[8];      /* where the ready scene came from: built, cache, peer, upload ("" before) */
    double source_seconds; /* how long getting it from there took (built: load + prepare) */
    int listed;          /* addressable; 0 once deleted */
    int startup;         /* given at start-up: /readyz waits for it */
    int renders;         /* jobs holding it */
    srv_waiter *waiters; /* ?wait=1 posts */
    atomic_int cancel;   /* asks dp_scene_prepare to stop (DELETE, shutdown) */
    struct srv_scene *next;
} srv_scene;

struct srv_registry {
    pthread_mutex_t lock;
    pthread_cond_t loads_done;
    srv *srv;
    srv_scene *list;
    size_t bytes;         /* every scene not yet freed, listed or not */
    int alive;            /* scenes not yet freed */
    int loads;            /* load threads running */
    int startup_pending;  /* start-up loads not yet registered or failed */
    int startup_open;     /* the start-up scenes are still being handed to loaders (srv_registry_startup_given) */
    int startup_failed;
    char startup_error[512];
};

/* A scene load: parse, register, prepare; on its own thread. */
typedef struct srv_load {
    char *json;
    size_t len;
    char base_dir[4096];
    int confine;
    int startup;
    int wait;
    srv_defer *defer; /* the POST waiting for its answer; NULL at start-up */
    char label[256];  /* for the log: a file name, or "POST /v1/scenes" */
} srv_load;

srv_registry *srv_registry_new(srv *s);
/* Waits up to timeout_s for load threads, then frees every scene nobody holds.
 * Returns how many loads are still running: then the registry (and whatever
 * else they use) must be left to the process exit. */
int srv_registry_free(srv_registry *r, double timeout_s);
/* Starts a load (json is taken over). Returns 0, or -1 with e filled (busy, out of memory). */
int srv_registry_load(srv_registry *r, srv_load *ld, api_response *e);
/* Finds a listed scene by id or unique name and retains it. NULL if none. */
srv_scene *srv_scene_find(srv_registry *r, const char *id_or_name);
/* Retains a READY scene for a render (renders++). Returns NULL with e filled (404 / 409). */
srv_scene *srv_scene_acquire(srv_registry *r, const char *id_or_name, api_response *e);
/* Undoes srv_scene_acquire. */
void srv_scene_unacquire(srv_scene *sc);
void srv_scene_retain(srv_scene *sc);
/* Drops a reference; the last one frees the scene and returns its bytes to the budget. */
void srv_scene_release(srv_scene *sc);
/* The summary of API.md; the caller holds the registry lock. */
cJSON *srv_scene_summary_locked(const srv_scene *sc);
/* Fills resp with 200 {"scenes": [...]}. */
void srv_registry_list(srv_registry *r, api_response *resp);
/* Fills resp with the summary of one scene, or 404. */
void srv_registry_get(srv_registry *r, const char *id_or_name, api_response *resp);
/* Unlists a scene (renders holding it finish first) and fills resp: 204 or 404. */
void srv_registry_delete(srv_registry *r, const char *id_or_name, api_response *resp);
/* 1 when every start-up scene is ready; else 0 with a reason in why. */
int srv_registry_ready(srv_registry *r, char *why, size_t n);
/* Every start-up scene has been handed to a loader: until then (from
 * srv_registry_new on; the server listens before it loads them) not ready. */
void srv_registry_startup_given(srv_registry *r);
/* Counts for /metrics: scenes listed, resident bytes. */
void srv_registry_stats(srv_registry *r, int *scenes, size_t *bytes, int *by_state);
/* Asks every preparation in progress to stop. */
void srv_registry_cancel_all(srv_registry *r);

/* Lists the ready scene s (a scene file's, reference taken over) under id,
 * from `source` (upload, file), t0 when getting it began: 201 with the summary
 * in resp, 200 if id is resident already (s released), or an error (409 name
 * or id clash, 413 over --max-scene-bytes; s released). Returns 0 when listed
 * or resident, else -1. */
int srv_registry_install(srv_registry *r, dp_scene *s, const char *id, const char *source, double t0,
                         api_response *resp);

/* ---- cache.c: --cache-dir ---- */

/* The scene with description id `id` from the cache directory, mapped and
 * verified (its header naming this id), or NULL: no cache, no file, or a file
 * refused (logged and moved aside). */
dp_scene *srv_cache_get(srv *s, const char *id);
/* Writes the prepared scene to the cache directory under id, atomically, unless
 * a file is there: bytes[0, len) if given (a verified file received from a
 * peer), else scene encoded; then evicts least recently used files over
 * --cache-max-bytes. Failures are logged, never fatal. */
void srv_cache_put(srv *s, const char *id, const dp_scene *scene, const void *bytes, size_t len);

/* ---- peer.c: --peer ---- */

/* libcurl's global set-up and tear-down (once, before any thread asks a peer). */
int srv_peer_init(void);
void srv_peer_cleanup(void);
/* Asks each --peer in turn for scene id's file; returns the first verified one
 * naming id (its bytes in *bytes, malloc'ed, *len long, for the cache), or NULL
 * (every refusal and miss logged). */
dp_scene *srv_peer_get(srv *s, const char *id, unsigned char **bytes, size_t *len);

/* GET /v1/scenes/{id}/prefiltered: the ready scene as a scene file, encoded on its own thread. */
void srv_scene_file_get(srv *s, const char *key, api_response *resp, srv_defer **defer);
/* PUT /v1/scenes/{id}/prefiltered: takes the malloc'ed *body (set to NULL) and
 * verifies it (magic, version, checksum, structure, and {id} equal to the
 * content id re-derived from the file, dp_scenefile_content_id) and lists
 * the scene ready: 201 (200 if that id is resident already); a bad file is a 400 and changes nothing. */
void srv_scene_file_put(srv *s, const char *id, char **body, size_t len, api_response *resp,
                        srv_defer **defer);


/* The content-hash id (64 hex) of a scene description: canonical JSON, the bytes of
 * every mesh it names (resolved like the loader does), and the id version. */
int srv_scene_id(const cJSON *root, const char *base_dir, int confine, char out[65]);
#define SRV_SCENE_ID_VERSION "dapple-scene-id/2" /* 2: mesh material textures are loaded */

/* ---- jobs.c, jobs_run.c ---- */

/* Starts the scheduler and its worker threads. NULL on failure. */
srv_jobs *srv_jobs_start(srv *s, int workers);
/* Accepts a render of sc (a reference taken by srv_scene_acquire, now owned by the job).
 * defer: the sync request waiting for the image, or NULL for async. On success returns 0
 * and writes the job id; else -1 with e filled (503 busy, 413) and sc released. */
int srv_jobs_submit(srv_jobs *j, srv_scene *sc, const api_render_req *req, srv_defer *defer, uint64_t client,
                    char id[SRV_JOB_ID_BUF], api_response *e);
/* Accepts the accuracy curve's pilot for req on sc (GET /v1/scenes/{id}/accuracy):
 * a job like a render (queue, waiting room, cancel, --max-render-seconds) whose
 * answer to defer is the curve's JSON. Returns 0, or -1 with e filled and sc released. */
int srv_jobs_submit_accuracy(srv_jobs *j, srv_scene *sc, const api_render_req *req, srv_defer *defer, uint64_t client,
                             api_response *e);
/* The waiting room of sync renders that found the queue full (--queue-wait). */
typedef struct srv_wait_stats {
    int waiting;          /* now */
    uint64_t waited;      /* requests that ever waited */
    uint64_t admitted;    /* of those, started */
    uint64_t expired;     /* of those, answered 503 when their wait ran out */
    uint64_t rejected;    /* renders answered 503 busy without waiting */
} srv_wait_stats;
void srv_jobs_wait_stats(srv_jobs *j, srv_wait_stats *w);
/* GET /v1/jobs/{id}. */
void srv_jobs_status(srv_jobs *j, const char *id, api_response *resp);
/* GET /v1/jobs/{id}/image. */
void srv_jobs_image(srv_jobs *j, const char *id, api_response *resp);
/* DELETE /v1/jobs/{id}: cancels a queued or running job. */
void srv_jobs_cancel(srv_jobs *j, const char *id, api_response *resp);
/* Cancels every unfinished job (shutdown). */
void srv_jobs_cancel_all(srv_jobs *j);
/* Jobs queued or running. */
int srv_jobs_active(srv_jobs *j);
/* Counts per state (queued, running, done, failed, cancelled) and workers busy. */
void srv_jobs_counts(srv_jobs *j, int counts[5], int *busy);
/* Stops the workers (after cancelling what is left) and frees everything. */
void srv_jobs_stop(srv_jobs *j);

/* ---- the process ---- */

struct srv {
    srv_config cfg;
    double t_start;
    void *mhd; /* struct MHD_Daemon * */
    int port;  /* bound */
    srv_registry *reg;
    srv_jobs *jobs;
    srv_watch *watch;
    srv_drain *drain;
    srv_metrics metrics;
    atomic_int stopping;
    atomic_int active_requests;
    atomic_int transfers; /* scene-file requests from their headers to their last byte sent */
};

/* ---- guard.c: Host, Origin and size checks (pure functions) ---- */

/* The largest value a size flag takes: far above any real limit, and small
 * enough that sums and small multiples of a limit never overflow a size_t. */
#define SRV_SIZE_CEILING ((size_t)1 << 50)

/* 1 if listen_host (numeric) is 0.0.0.0 or ::. */
int srv_host_is_wildcard(const char *listen_host);
/* 1 if a request whose Host header is host_header (NULL: none, as HTTP/1.0 may
 * send) may reach a server listening on listen_host: the listening address
 * itself, any address literal on a wildcard listener, "localhost" on a
 * loopback or wildcard one, or a name in allowed[] ("*": any). Port ignored,
 * one trailing dot ignored, names case-insensitive. Else 0 (a 421). */
int srv_host_allowed(const char *host_header, const char *listen_host, int loopback, const char *const *allowed,
                     int nallowed);
/* 1 if a state-changing request may proceed given its Origin header (NULL:
 * none): no Origin, the server's own origin (http:// or https:// plus the Host
 * header), or one of allowed[] exactly, case-insensitive ("*": any). Else 0 (a 403). */
int srv_origin_allowed(const char *origin, const char *host_header, const char *const *allowed, int nallowed);
/* Parses a size: decimal digits with an optional K/M/G/T suffix (powers of
 * 1024; "KiB", "KB", "K" alike) into *out. Returns 0, or -1 if malformed or
 * above max (so that no later arithmetic on it overflows). */
int srv_parse_size(const char *s, size_t max, size_t *out);

/* ---- http.c ---- */

/* Starts libmicrohttpd on cfg's address. Returns 0, or -1 with a message in why. */
int srv_http_start(srv *s, char *why, size_t n);
/* Stops accepting new connections (existing ones are served). */
void srv_http_quiesce(srv *s);
/* Stops the daemon; every suspended connection must have been resumed. */
void srv_http_stop(srv *s);

/* ---- handlers.c ---- */

typedef struct srv_request {
    const char *method;
    const char *path;
    const api_kv *query;
    int nquery;
    const char *body;
    size_t body_len;
    char **body_owner;  /* where body's malloc'ed buffer is owned: a handler may take it (and NULL it) */
    int authorized;     /* no token is configured, or the request carries it */
    int origin_ok;      /* no Origin, the server's own, or an --allowed-origin */
    uint64_t client;    /* a key of the client's address (0: unknown): fair shares of the queue and workers */
} srv_request;

/* Answers one routed request: fills resp now, or returns a deferral (*defer,
 * with a reference for the caller) that another thread completes. */
void srv_handle(srv *s, const api_route *rt, const srv_request *rq, api_response *resp, srv_defer **defer);

/* Seconds since the server started. */
double srv_uptime(const srv *s);

/* One JSON log line on stderr, {"ts":..,"level":..,"msg":..} and then the members
 * of extra (an object, taken over and deleted; may be NULL), printed by cJSON.
 * Out of memory, the line carries the message alone. */
void srv_log(const char *level, cJSON *extra, const char *fmt, ...) __attribute__((format(printf, 3, 4)));

#endif
