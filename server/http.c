/* http.c - libmicrohttpd glue: an internal epoll thread pool parses requests
 * and writes responses; it never renders. A request whose answer comes from a
 * render worker or a scene loader is parked with MHD_suspend_connection and
 * resumed when the answer is ready (defer.c), so the polling threads stay free
 * for /healthz and everything else. */
#include <arpa/inet.h>
#include <pthread.h>
#include <netinet/in.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

#include <microhttpd.h>

#include "core/dapple.h"
#include "srv.h"

#define SRV_CONN_MEMORY (256u * 1024u) /* per connection: headers, long query strings */
#define SRV_PROBE_RESERVE 8            /* connections an address may open beyond --max-connections-per-ip,
                                          for /healthz, /readyz and /metrics alone */
#define SRV_DISCARD_FACTOR 4           /* a body over its limit that MHD will not let us answer early is
                                          drained up to this many limits, then cut */

typedef struct conn_req {
    srv *s;
    double t0;
    char method[16];
    char *path;
    api_route route;
    int routed;
    char *body;
    size_t len, cap, limit, discarded;
    int too_large;
    int has_body;     /* the request declares a body (Content-Length > 0, or chunked) */
    int drain;        /* answered before its body was read: close gracefully (drain.c) */
    int close;        /* close the connection after this answer */
    int authorized, origin_ok;
    int transfer;     /* holds one of --max-transfers until completed */
    srv_defer *defer;
    int responded;
    int status;
    size_t bytes;
} conn_req;

static MHD_socket g_quiesced = MHD_INVALID_SOCKET;

/* Connections open per client address. MHD's own per-address limit is set
 * SRV_PROBE_RESERVE above --max-connections-per-ip; the connections past the
 * flag's value are "probe only": a load balancer or monitoring agent on a host
 * whose clients hold their whole share still gets /healthz and /metrics
 * answered, and anything else on them a 503 that closes the connection. */
typedef struct ip_count {
    uint64_t key;
    int n;
} ip_count;
static struct {
    pthread_mutex_t lock;
    ip_count *v;
    int n, cap;
} g_ips = {PTHREAD_MUTEX_INITIALIZER, NULL, 0, 0};

/* What a connection knows of itself (MHD's socket context). */
typedef struct conn_sock {
    uint64_t key;
    int probe_only;
} conn_sock;

/* Hands r to MHD (its body moves into the MHD response). Returns MHD's verdict. */
static enum MHD_Result send_response(struct MHD_Connection *c, conn_req *rq, api_response *r)
{
    static char empty[1];
    struct MHD_Response *mr =
        r->body && r->body_len ? MHD_create_response_from_buffer(r->body_len, r->body, MHD_RESPMEM_MUST_FREE)
                               : MHD_create_response_from_buffer(0, empty, MHD_RESPMEM_PERSISTENT);
    if (!mr) {
        api_response_free(r);
        return MHD_NO;
    }
    if (r->body && r->body_len)
        r->body = NULL; /* MHD frees it now */
    if (r->content_type[0] && r->status != 204)
        MHD_add_response_header(mr, MHD_HTTP_HEADER_CONTENT_TYPE, r->content_type);
    for (int i = 0; i < r->nheaders; i++)
        MHD_add_response_header(mr, r->headers[i].name, r->headers[i].value);
    MHD_add_response_header(mr, MHD_HTTP_HEADER_CACHE_CONTROL, "no-store");
    if (atomic_load(&rq->s->stopping) || rq->drain || rq->close)
        MHD_add_response_header(mr, MHD_HTTP_HEADER_CONNECTION, "close");
    enum MHD_Result ok = MHD_queue_response(c, (unsigned)r->status, mr);
    if (ok == MHD_YES) {
        rq->status = r->status;
        rq->bytes = r->body_len;
        rq->responded = 1;
    }
    MHD_destroy_response(mr);
    api_response_free(r);
    return ok;
}

typedef struct query_ctx {
    api_kv kv[API_MAX_QUERY];
    int n, overflow;
} query_ctx;

static enum MHD_Result collect_arg(void *cls, enum MHD_ValueKind kind, const char *key, const char *value)
{
    (void)kind;
    query_ctx *q = cls;
    if (q->n >= API_MAX_QUERY) {
        q->overflow = 1;
        return MHD_NO;
    }
    q->kv[q->n].key = key;
    q->kv[q->n].value = value;
    q->n++;
    return MHD_YES;
}

/* A key of the client's address (FNV-1a of its bytes; 0 if unknown): requests
 * from one address share one fair share of the queue and the workers. */
static uint64_t client_key(struct MHD_Connection *c)
{
    const union MHD_ConnectionInfo *ci = MHD_get_connection_info(c, MHD_CONNECTION_INFO_CLIENT_ADDRESS);
    if (!ci || !ci->client_addr)
        return 0;
    const unsigned char *b;
    size_t n;
    if (ci->client_addr->sa_family == AF_INET) {
        b = (const unsigned char *)&((const struct sockaddr_in *)ci->client_addr)->sin_addr;
        n = 4;
    } else if (ci->client_addr->sa_family == AF_INET6) {
        b = (const unsigned char *)&((const struct sockaddr_in6 *)ci->client_addr)->sin6_addr;
        n = 16;
    } else {
        return 0;
    }
    uint64_t h = 1469598103934665603ull;
    for (size_t i = 0; i < n; i++)
        h = (h ^ b[i]) * 1099511628211ull;
    return h ? h : 1;
}

static const char *header(struct MHD_Connection *c, const char *name)
{
    return MHD_lookup_connection_value(c, MHD_HEADER_KIND, name);
}

/* The 413 of a body over the limit of its route. */
static void too_large(conn_req *rq, const char *declared, api_response *e)
{
    if (!rq->route.body && !rq->route.file_body)
        api_error(e, API_TOO_LARGE, "body", "%s %s takes no body", rq->method, rq->route.name);
    else if (declared)
        api_error(e, API_TOO_LARGE, "body", "the body is %.30s bytes; the limit for %s is %zu (%s)", declared,
                  rq->route.file_body ? "scene files" : "JSON bodies", rq->limit,
                  rq->route.file_body ? "--max-file-bytes" : "--max-json-bytes");
    else
        api_error(e, API_TOO_LARGE, "body", "the body is over the limit of %zu bytes for %s (%s)", rq->limit,
                  rq->route.file_body ? "scene files" : "JSON", rq->route.file_body ? "--max-file-bytes" : "--max-json-bytes");
}

/* Checks done as soon as the headers are in: shutdown, Host, route, Origin,
 * token, body type and size. Returns 1 and fills e when the request is answered already. */
static int early_checks(srv *s, struct MHD_Connection *c, conn_req *rq, const char *url, api_response *e)
{
    const srv_config *cfg = &s->cfg;
    if (atomic_load(&s->stopping)) {
        api_error_busy(e, cfg->retry_after_s, "the server is shutting down");
        return 1;
    }
    const char *host = header(c, MHD_HTTP_HEADER_HOST);
    if (!srv_host_allowed(host, cfg->host, cfg->loopback, cfg->allowed_hosts, cfg->nallowed_hosts)) {
        api_error(e, API_MISDIRECTED, "Host",
                  "Host \"%.100s\" does not name this server; name it by its address (or localhost), or start it "
                  "with --allowed-host NAME", host);
        return 1;
    }
    if (api_route_match(rq->method, url, &rq->route, e) != 0)
        return 1;
    rq->routed = 1;
    const union MHD_ConnectionInfo *si = MHD_get_connection_info(c, MHD_CONNECTION_INFO_SOCKET_CONTEXT);
    const conn_sock *cs = si ? si->socket_context : NULL;
    if (cs && cs->probe_only && rq->route.id != API_R_HEALTHZ && rq->route.id != API_R_READYZ &&
        rq->route.id != API_R_METRICS) {
        rq->close = 1;
        api_error_busy(e, cfg->retry_after_s, "this address holds its %d connections (--max-connections-per-ip); "
                       "beyond them only /healthz, /readyz and /metrics are answered", cfg->max_per_ip);
        return 1;
    }
    rq->authorized = !cfg->token || api_auth_ok(header(c, MHD_HTTP_HEADER_AUTHORIZATION), cfg->token);
    const char *origin = header(c, "Origin");
    rq->origin_ok = srv_origin_allowed(origin, host, cfg->allowed_origins, cfg->nallowed_origins);
    int mutates = api_method_mutates(rq->method);
    if (mutates && !rq->origin_ok) {
        api_error(e, API_FORBIDDEN, "Origin",
                  "%s from a page of origin \"%.100s\" is refused; start the server with --allowed-origin to allow it",
                  rq->method, origin);
        return 1;
    }
    /* An async job's id is its only key: with a token, every route of a job needs it. */
    int needs_token = mutates || rq->route.id == API_R_JOB || rq->route.id == API_R_JOB_IMAGE;
    if (needs_token && !rq->authorized) {
        api_error(e, API_UNAUTHORIZED, "Authorization", "%s %s needs the header \"Authorization: Bearer TOKEN\"",
                  rq->method, rq->route.name);
        api_response_header(e, "WWW-Authenticate", "Bearer realm=\"dapple\"");
        return 1;
    }
    rq->limit = rq->route.file_body ? cfg->max_file_bytes : rq->route.body ? cfg->max_json_bytes : 0;
    const char *ct = header(c, MHD_HTTP_HEADER_CONTENT_TYPE);
    if (rq->route.body && api_check_json_type(ct, e))
        return 1;
    if (rq->route.file_body && api_check_file_type(ct, e))
        return 1;
    const char *cl = header(c, MHD_HTTP_HEADER_CONTENT_LENGTH);
    if (cl && strtoull(cl, NULL, 10) > rq->limit) {
        too_large(rq, cl, e);
        return 1;
    }
    /* A scene file in either direction is up to --max-file-bytes in memory for as
     * long as its client takes to send or read it: a few at a time. */
    if (rq->route.id == API_R_SCENE_FILE) {
        if (atomic_fetch_add(&s->transfers, 1) >= cfg->max_transfers) {
            atomic_fetch_sub(&s->transfers, 1);
            api_error_busy(e, cfg->retry_after_s, "%d scene-file transfers are in progress (--max-transfers); retry "
                           "later", cfg->max_transfers);
            return 1;
        }
        rq->transfer = 1;
    }
    return 0;
}

/* Appends upload data; past the limit it sets too_large and keeps nothing.
 * Returns 0, or -1 out of memory. */
static int take_body(conn_req *rq, const char *data, size_t n)
{
    if (rq->too_large || n > rq->limit - rq->len) {
        rq->too_large = 1;
        return 0;
    }
    if (rq->len + n + 1 > rq->cap) {
        size_t cap = rq->cap ? rq->cap : 4096;
        while (cap < rq->len + n + 1)
            cap *= 2;
        char *b = realloc(rq->body, cap);
        if (!b)
            return -1;
        rq->body = b;
        rq->cap = cap;
    }
    memcpy(rq->body + rq->len, data, n);
    rq->len += n;
    rq->body[rq->len] = '\0';
    return 0;
}

static enum MHD_Result on_request(void *cls, struct MHD_Connection *c, const char *url, const char *method,
                                  const char *version, const char *upload_data, size_t *upload_data_size,
                                  void **con_cls)
{
    (void)version;
    srv *s = cls;
    conn_req *rq = *con_cls;
    api_response r;
    api_response_init(&r);
    if (!rq) {
        rq = calloc(1, sizeof *rq);
        if (!rq)
            return MHD_NO;
        rq->s = s;
        rq->t0 = dp_now_seconds();
        snprintf(rq->method, sizeof rq->method, "%s", method);
        rq->path = strdup(url);
        rq->route.name = API_ROUTE_UNMATCHED;
        *con_cls = rq;
        atomic_fetch_add(&s->active_requests, 1);
        const char *cl = header(c, MHD_HTTP_HEADER_CONTENT_LENGTH);
        rq->has_body = (cl && strtoull(cl, NULL, 10) > 0) || header(c, MHD_HTTP_HEADER_TRANSFER_ENCODING);
        if (!rq->path || early_checks(s, c, rq, url, &r)) {
            if (!rq->path)
                api_error_busy(&r, s->cfg.retry_after_s, "out of memory");
            /* The body is never read: answer, then close gracefully so a client still sending sees it. */
            rq->drain = rq->has_body;
            return send_response(c, rq, &r);
        }
        return MHD_YES;
    }
    if (*upload_data_size) {
        size_t n = *upload_data_size;
        *upload_data_size = 0;
        if (rq->responded || rq->too_large) {
            /* Answered already, or to be answered at the end: what still comes is discarded, up to a bound. */
            rq->discarded += n;
            return rq->discarded > SRV_DISCARD_FACTOR * (rq->limit + 1) ? MHD_NO : MHD_YES;
        }
        if (take_body(rq, upload_data, n) != 0)
            return MHD_NO;
        if (rq->too_large) {
            /* Answer at once (a chunked body has no Content-Length to refuse it by). */
            rq->drain = 1;
            too_large(rq, NULL, &r);
            free(rq->body);
            rq->body = NULL;
            rq->len = rq->cap = 0;
            if (send_response(c, rq, &r) != MHD_YES)
                rq->drain = 0; /* MHD wants the body first: it is discarded, and answered at its end */
        }
        return MHD_YES;
    }
    if (rq->responded)
        return MHD_YES;
    if (rq->defer) {
        /* Resumed: the answer is ready (or, spuriously, not yet: park again). */
        if (srv_defer_take(rq->defer, &r))
            return send_response(c, rq, &r);
        const union MHD_ConnectionInfo *ci = MHD_get_connection_info(c, MHD_CONNECTION_INFO_CONNECTION_FD);
        if (srv_defer_suspend(rq->defer, c, ci ? ci->connect_fd : -1, s->watch))
            return MHD_YES;
        srv_defer_take(rq->defer, &r);
        return send_response(c, rq, &r);
    }
    if (rq->too_large) {
        too_large(rq, NULL, &r);
        return send_response(c, rq, &r);
    }
    query_ctx q = {.n = 0};
    MHD_get_connection_values(c, MHD_GET_ARGUMENT_KIND, collect_arg, &q);
    if (q.overflow) {
        api_error(&r, API_BAD_REQUEST, "query", "more than %d query parameters", API_MAX_QUERY);
        return send_response(c, rq, &r);
    }
    srv_request req = {rq->method, rq->path, q.kv, q.n, rq->body, rq->len, &rq->body, rq->authorized, rq->origin_ok,
                       client_key(c)};
    srv_defer *d = NULL;
    srv_handle(s, &rq->route, &req, &r, &d);
    if (!d)
        return send_response(c, rq, &r);
    api_response_free(&r);
    rq->defer = d;
    const union MHD_ConnectionInfo *ci = MHD_get_connection_info(c, MHD_CONNECTION_INFO_CONNECTION_FD);
    if (srv_defer_suspend(d, c, ci ? ci->connect_fd : -1, s->watch))
        return MHD_YES;
    srv_defer_take(d, &r);
    return send_response(c, rq, &r);
}

/* The first n - 1 bytes at most of a request path, each byte read as one code
 * point (Latin-1) and written as UTF-8, into buf: a path of any bytes logs as
 * valid UTF-8, and cJSON escapes the rest. */
static void path_text(char *buf, size_t n, const char *s)
{
    size_t w = 0;
    for (; s && *s && w + 3 < n; s++) {
        unsigned char ch = (unsigned char)*s;
        if (ch < 0x80) {
            buf[w++] = (char)ch;
        } else {
            buf[w++] = (char)(0xc0 | (ch >> 6));
            buf[w++] = (char)(0x80 | (ch & 0x3f));
        }
    }
    buf[w] = '\0';
}

static void on_completed(void *cls, struct MHD_Connection *c, void **con_cls, enum MHD_RequestTerminationCode toe)
{
    srv *s = cls;
    conn_req *rq = *con_cls;
    if (!rq)
        return;
    *con_cls = NULL;
    /* Only after a complete answer: then MHD has not closed the socket yet, and is about to. */
    if (rq->drain && s->drain && toe == MHD_REQUEST_TERMINATED_COMPLETED_OK) {
        const union MHD_ConnectionInfo *ci = MHD_get_connection_info(c, MHD_CONNECTION_INFO_CONNECTION_FD);
        if (ci)
            srv_drain_add(s->drain, ci->connect_fd);
    }
    double ms = (dp_now_seconds() - rq->t0) * 1e3;
    if (rq->responded)
        srv_metrics_request(&s->metrics, rq->route.name, rq->status);
    if (!s->cfg.quiet) {
        char path[512];
        path_text(path, sizeof path, rq->path);
        cJSON *extra = cJSON_CreateObject();
        cJSON_AddStringToObject(extra, "method", rq->method);
        cJSON_AddStringToObject(extra, "path", path);
        cJSON_AddNumberToObject(extra, "status", rq->responded ? rq->status : 0);
        cJSON_AddNumberToObject(extra, "ms", api_json_fixed(ms, 3));
        cJSON_AddNumberToObject(extra, "bytes", (double)rq->bytes);
        if (toe != MHD_REQUEST_TERMINATED_COMPLETED_OK)
            cJSON_AddTrueToObject(extra, "aborted");
        srv_log("info", extra, "request");
    }
    if (rq->transfer)
        atomic_fetch_sub(&s->transfers, 1);
    if (rq->defer)
        srv_defer_release(rq->defer);
    free(rq->body);
    free(rq->path);
    free(rq);
    atomic_fetch_sub(&s->active_requests, 1);
}

/* Counts the connections of each client address and marks those past
 * --max-connections-per-ip probe only (MHD_OPTION_NOTIFY_CONNECTION). */
static void on_connection(void *cls, struct MHD_Connection *c, void **socket_context,
                          enum MHD_ConnectionNotificationCode code)
{
    srv *s = cls;
    conn_sock *cs = *socket_context;
    if (code == MHD_CONNECTION_NOTIFY_STARTED) {
        cs = calloc(1, sizeof *cs);
        if (!cs)
            return; /* uncounted: served like any other */
        cs->key = client_key(c);
        pthread_mutex_lock(&g_ips.lock);
        int i = 0;
        while (i < g_ips.n && g_ips.v[i].key != cs->key)
            i++;
        if (i == g_ips.n) {
            if (g_ips.n == g_ips.cap) {
                int cap = g_ips.cap ? 2 * g_ips.cap : 64;
                ip_count *v = realloc(g_ips.v, (size_t)cap * sizeof *v);
                if (!v) {
                    pthread_mutex_unlock(&g_ips.lock);
                    free(cs);
                    return;
                }
                g_ips.v = v;
                g_ips.cap = cap;
            }
            g_ips.v[g_ips.n++] = (ip_count){cs->key, 0};
        }
        cs->probe_only = ++g_ips.v[i].n > s->cfg.max_per_ip;
        pthread_mutex_unlock(&g_ips.lock);
        *socket_context = cs;
    } else if (code == MHD_CONNECTION_NOTIFY_CLOSED && cs) {
        pthread_mutex_lock(&g_ips.lock);
        for (int i = 0; i < g_ips.n; i++)
            if (g_ips.v[i].key == cs->key) {
                if (--g_ips.v[i].n == 0)
                    g_ips.v[i] = g_ips.v[--g_ips.n];
                break;
            }
        pthread_mutex_unlock(&g_ips.lock);
        free(cs);
        *socket_context = NULL;
    }
}

static void mhd_log(void *cls, const char *fmt, va_list ap)
{
    (void)cls;
    char msg[512];
    vsnprintf(msg, sizeof msg, fmt, ap);
    size_t n = strlen(msg);
    while (n && (msg[n - 1] == '\n' || msg[n - 1] == '\r'))
        msg[--n] = '\0';
    cJSON *extra = cJSON_CreateObject();
    cJSON_AddStringToObject(extra, "source", "libmicrohttpd");
    srv_log("warn", extra, "%s", msg);
}

int srv_http_start(srv *s, char *why, size_t n)
{
    struct sockaddr_storage ss;
    memset(&ss, 0, sizeof ss);
    unsigned flags = MHD_USE_INTERNAL_POLLING_THREAD | MHD_USE_EPOLL | MHD_ALLOW_SUSPEND_RESUME | MHD_USE_ERROR_LOG;
    struct sockaddr_in *a4 = (struct sockaddr_in *)&ss;
    struct sockaddr_in6 *a6 = (struct sockaddr_in6 *)&ss;
    if (inet_pton(AF_INET, s->cfg.host, &a4->sin_addr) == 1) {
        a4->sin_family = AF_INET;
        a4->sin_port = htons((uint16_t)s->cfg.port);
    } else if (inet_pton(AF_INET6, s->cfg.host, &a6->sin6_addr) == 1) {
        a6->sin6_family = AF_INET6;
        a6->sin6_port = htons((uint16_t)s->cfg.port);
        flags |= MHD_USE_IPv6;
    } else {
        snprintf(why, n, "--listen: %s is not a numeric IPv4 or IPv6 address", s->cfg.host);
        return -1;
    }
    struct MHD_Daemon *d = MHD_start_daemon(
        flags, (uint16_t)s->cfg.port, NULL, NULL, on_request, s, MHD_OPTION_EXTERNAL_LOGGER, mhd_log, NULL, MHD_OPTION_SOCK_ADDR, (struct sockaddr *)&ss,
        MHD_OPTION_THREAD_POOL_SIZE, (unsigned)s->cfg.http_threads, MHD_OPTION_CONNECTION_LIMIT,
        (unsigned)s->cfg.max_connections, MHD_OPTION_PER_IP_CONNECTION_LIMIT, (unsigned)(s->cfg.max_per_ip + SRV_PROBE_RESERVE),
        MHD_OPTION_CONNECTION_TIMEOUT, (unsigned)s->cfg.timeout_s, MHD_OPTION_CONNECTION_MEMORY_LIMIT,
        (size_t)SRV_CONN_MEMORY, MHD_OPTION_LISTEN_BACKLOG_SIZE, 512u, MHD_OPTION_NOTIFY_COMPLETED, on_completed, s,
        MHD_OPTION_NOTIFY_CONNECTION, on_connection, s, MHD_OPTION_END);
    if (!d) {
        snprintf(why, n, "cannot listen on %s:%d (in use, or not an address of this machine)", s->cfg.host,
                 s->cfg.port);
        return -1;
    }
    const union MHD_DaemonInfo *di = MHD_get_daemon_info(d, MHD_DAEMON_INFO_BIND_PORT);
    s->port = di && di->port ? di->port : s->cfg.port;
    s->mhd = d;
    return 0;
}

void srv_http_quiesce(srv *s)
{
    if (s->mhd && g_quiesced == MHD_INVALID_SOCKET) {
        g_quiesced = MHD_quiesce_daemon(s->mhd);
        /* MHD no longer polls it; on Linux shutdown() makes the socket stop
         * listening, so new clients are refused at once instead of waiting in
         * the backlog. It is closed only after MHD_stop_daemon, as MHD asks. */
        if (g_quiesced != MHD_INVALID_SOCKET)
            shutdown(g_quiesced, SHUT_RDWR);
    }
}

void srv_http_stop(srv *s)
{
    if (!s->mhd)
        return;
    MHD_stop_daemon(s->mhd);
    s->mhd = NULL;
    pthread_mutex_lock(&g_ips.lock);
    free(g_ips.v);
    g_ips.v = NULL;
    g_ips.n = g_ips.cap = 0;
    pthread_mutex_unlock(&g_ips.lock);
    if (g_quiesced != MHD_INVALID_SOCKET) {
        close(g_quiesced);
        g_quiesced = MHD_INVALID_SOCKET;
    }
}
