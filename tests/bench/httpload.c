/* httpload.c - dapple_httpload: a small, bounded HTTP/1.1 load client for the
 * server benchmark (loopback only; no libcurl needed).
 *
 *   dapple_httpload --port P --path /v1/renders --body FILE.json --clients N
 *                   --requests R [--max-seconds S] [--dump FILE]
 *                   [--source 127.0.0.X] [--retry-at-once | --honor-retry-after]
 *
 * N threads each send R POSTs of the same JSON body over one keep-alive
 * connection (reconnecting if the server closes it), one at a time, and stop
 * early after S seconds. Prints one JSON line: requests, errors (non-2xx or
 * broken responses), requests per second, latency percentiles in ms; --dump
 * appends every successful request's latency (ms, one per line) to FILE.
 *
 * --retry-at-once is the client that overloads a server: it runs for
 * --max-seconds whatever --requests says, sends the next request the moment
 * an answer (503 included) is in, and ignores Retry-After, like wrk and many
 * real clients. --honor-retry-after is the polite one: after a 503 it sleeps
 * the seconds its Retry-After says. Either way "ok" and "ok_per_second" count
 * the 2xx answers (the goodput) and "busy" the 503s. --source binds the
 * clients to another loopback address, so that a server tells two clients
 * apart by address. */
#define _GNU_SOURCE
#include <arpa/inet.h>
#include <errno.h>
#include <math.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <time.h>
#include <unistd.h>

#define HL_MAX_CLIENTS 256
#define HL_MAX_REQUESTS 100000 /* per client */
#define HL_HEAD_MAX 16384
#define HL_TIMEOUT_S 60
#define HL_MAX_LATENCIES 100000 /* latencies kept per client; later ones are counted, not kept */

typedef struct hl_conf {
    int port, clients, requests;
    double max_seconds;
    int at_once, polite;
    struct in_addr source;
    const char *path;
    char *body;
    size_t body_len;
    double t_start;
} hl_conf;

typedef struct hl_client {
    const hl_conf *c;
    double *lat_ms;
    int done, errors, last_status, nlat;
    long busy, sent;
    size_t bytes;
} hl_client;

/* Monotonic seconds. */
static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* Connects to 127.0.0.1:port from source (0: any) with a receive timeout. Returns the socket or -1. */
static int connect_loopback(int port, struct in_addr source)
{
    int fd = socket(AF_INET, SOCK_STREAM, 0);
    if (fd < 0)
        return -1;
    struct sockaddr_in a;
    memset(&a, 0, sizeof a);
    a.sin_family = AF_INET;
    a.sin_port = htons((uint16_t)port);
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    struct timeval tv = {HL_TIMEOUT_S, 0};
    int one = 1;
    setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
    setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
    if (source.s_addr) {
        struct sockaddr_in b = {.sin_family = AF_INET, .sin_addr = source};
        if (bind(fd, (struct sockaddr *)&b, sizeof b) != 0) {
            close(fd);
            return -1;
        }
    }
    if (connect(fd, (struct sockaddr *)&a, sizeof a) != 0) {
        close(fd);
        return -1;
    }
    return fd;
}

/* Writes all n bytes. Returns 0 or -1. */
static int write_all(int fd, const char *p, size_t n)
{
    while (n > 0) {
        ssize_t w = send(fd, p, n, MSG_NOSIGNAL);
        if (w <= 0) {
            if (w < 0 && errno == EINTR)
                continue;
            return -1;
        }
        p += w;
        n -= (size_t)w;
    }
    return 0;
}

/* Buffered reader over a socket. */
typedef struct rd {
    int fd;
    char buf[HL_HEAD_MAX];
    size_t pos, len;
} rd;

/* Refills an empty buffer from the socket. Returns 0, or -1 on EOF/error. */
static int rd_fill(rd *r)
{
    if (r->pos < r->len)
        return 0;
    ssize_t n = recv(r->fd, r->buf, sizeof r->buf, 0);
    if (n <= 0)
        return -1;
    r->pos = 0;
    r->len = (size_t)n;
    return 0;
}

/* Next byte, or -1 on EOF/error. */
static int rd_byte(rd *r)
{
    if (rd_fill(r) < 0)
        return -1;
    return (unsigned char)r->buf[r->pos++];
}

/* Reads a CRLF-terminated line into out (NUL-terminated, CRLF stripped). Returns its length or -1. */
static int rd_line(rd *r, char *out, size_t max)
{
    size_t n = 0;
    for (;;) {
        int ch = rd_byte(r);
        if (ch < 0)
            return -1;
        if (ch == '\n')
            break;
        if (ch != '\r' && n + 1 < max)
            out[n++] = (char)ch;
    }
    out[n] = 0;
    return (int)n;
}

/* Skips n body bytes. Returns 0 or -1. */
static int rd_skip(rd *r, size_t n)
{
    while (n > 0) {
        if (rd_fill(r) < 0)
            return -1;
        size_t k = r->len - r->pos < n ? r->len - r->pos : n;
        r->pos += k;
        n -= k;
    }
    return 0;
}

/* Reads one response: status code in *status, body bytes in *bytes; *close set
 * when the server will close. Returns 0, or -1 if the response is broken. */
static int read_response(rd *r, int *status, size_t *bytes, int *close_after, int *retry_after)
{
    *retry_after = 0;
    char line[HL_HEAD_MAX];
    if (rd_line(r, line, sizeof line) < 0 || sscanf(line, "HTTP/1.%*d %d", status) != 1)
        return -1;
    long long clen = -1;
    int chunked = 0;
    *close_after = 0;
    for (;;) {
        int n = rd_line(r, line, sizeof line);
        if (n < 0)
            return -1;
        if (n == 0)
            break;
        if (!strncasecmp(line, "Content-Length:", 15))
            clen = atoll(line + 15);
        else if (!strncasecmp(line, "Transfer-Encoding:", 18) && strcasestr(line, "chunked"))
            chunked = 1;
        else if (!strncasecmp(line, "Connection:", 11) && strcasestr(line, "close"))
            *close_after = 1;
        else if (!strncasecmp(line, "Retry-After:", 12))
            *retry_after = atoi(line + 12);
    }
    *bytes = 0;
    if (chunked) {
        for (;;) {
            if (rd_line(r, line, sizeof line) < 0)
                return -1;
            size_t k = (size_t)strtoull(line, NULL, 16);
            if (k == 0) {
                while (rd_line(r, line, sizeof line) > 0) /* trailers */
                    ;
                return 0;
            }
            if (rd_skip(r, k) < 0 || rd_line(r, line, sizeof line) < 0)
                return -1;
            *bytes += k;
        }
    }
    if (clen < 0)
        return -1; /* we only speak keep-alive with known lengths or chunks */
    *bytes = (size_t)clen;
    return rd_skip(r, (size_t)clen);
}

/* One client: R requests in turn over a keep-alive connection; records latencies and errors. */
static void *client_main(void *arg)
{
    hl_client *cl = arg;
    const hl_conf *c = cl->c;
    char head[512];
    int hn = snprintf(head, sizeof head,
                      "POST %s HTTP/1.1\r\nHost: 127.0.0.1:%d\r\nContent-Type: application/json\r\n"
                      "Content-Length: %zu\r\n\r\n",
                      c->path, c->port, c->body_len);
    rd *r = malloc(sizeof *r);
    if (!r)
        return NULL;
    r->fd = -1;
    for (int i = 0; c->at_once || i < c->requests; i++) {
        if (c->max_seconds > 0 && now_s() - c->t_start > c->max_seconds)
            break;
        if (r->fd < 0) {
            r->fd = connect_loopback(c->port, c->source);
            r->pos = r->len = 0;
            if (r->fd < 0) {
                cl->errors++;
                cl->last_status = -1;
                usleep(10000);
                continue;
            }
        }
        double t0 = now_s();
        int status = 0, close_after = 0, retry_after = 0;
        size_t bytes = 0;
        cl->sent++;
        int ok = write_all(r->fd, head, (size_t)hn) == 0 && write_all(r->fd, c->body, c->body_len) == 0 &&
                 read_response(r, &status, &bytes, &close_after, &retry_after) == 0;
        double ms = 1e3 * (now_s() - t0);
        if (!ok || close_after) {
            close(r->fd);
            r->fd = -1;
        }
        if (!ok || status < 200 || status > 299) {
            if (ok && status == 503)
                cl->busy++;
            cl->errors++;
            cl->last_status = ok ? status : -1;
            if (ok && status == 503 && c->polite && retry_after > 0) {
                double left = c->max_seconds > 0 ? c->max_seconds - (now_s() - c->t_start) : retry_after;
                double nap = retry_after < left ? retry_after : left;
                if (nap > 0)
                    usleep((useconds_t)(nap * 1e6));
            }
            continue;
        }
        if (cl->nlat < HL_MAX_LATENCIES && cl->nlat < c->requests)
            cl->lat_ms[cl->nlat++] = ms;
        cl->done++;
        cl->bytes += bytes;
    }
    if (r->fd >= 0)
        close(r->fd);
    free(r);
    return NULL;
}

/* qsort order for doubles, ascending. */
static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* The q-quantile of sorted v[0..n) (nearest rank). */
static double quantile(const double *v, int n, double q)
{
    if (n == 0)
        return NAN;
    int k = (int)ceil(q * n) - 1;
    return v[k < 0 ? 0 : (k >= n ? n - 1 : k)];
}

/* Parses flags, runs the clients and prints the JSON summary. Returns 0, 1 on failure, 2 on usage. */
int main(int argc, char **argv)
{
    hl_conf c;
    memset(&c, 0, sizeof c);
    c.clients = 1, c.requests = 10, c.path = "/v1/renders";
    const char *body_path = NULL, *dump = NULL;
    for (int i = 1; i < argc; i += 2) {
        int flag = !strcmp(argv[i], "--retry-at-once") || !strcmp(argv[i], "--honor-retry-after");
        if (!flag && i + 1 >= argc) {
            c.port = -1; /* a value flag without its value */
            break;
        }
        if (!strcmp(argv[i], "--port")) c.port = atoi(argv[i + 1]);
        else if (!strcmp(argv[i], "--path")) c.path = argv[i + 1];
        else if (!strcmp(argv[i], "--body")) body_path = argv[i + 1];
        else if (!strcmp(argv[i], "--clients")) c.clients = atoi(argv[i + 1]);
        else if (!strcmp(argv[i], "--requests")) c.requests = atoi(argv[i + 1]);
        else if (!strcmp(argv[i], "--max-seconds")) c.max_seconds = atof(argv[i + 1]);
        else if (!strcmp(argv[i], "--dump")) dump = argv[i + 1];
        else if (!strcmp(argv[i], "--source")) {
            if (inet_pton(AF_INET, argv[i + 1], &c.source) != 1 || (ntohl(c.source.s_addr) >> 24) != 127)
                c.port = -1; /* usage */
        } else if (!strcmp(argv[i], "--retry-at-once") || !strcmp(argv[i], "--honor-retry-after")) {
            *(argv[i][2] == 'r' ? &c.at_once : &c.polite) = 1;
            i--; /* no value */
        } else
            c.port = -1;
    }
    if (c.at_once && c.max_seconds <= 0)
        c.port = -1; /* it runs until --max-seconds */
    if (c.port < 1 || c.port > 65535 || !body_path || c.clients < 1 || c.clients > HL_MAX_CLIENTS ||
        c.requests < 1 || c.requests > HL_MAX_REQUESTS || c.path[0] != '/') {
        fprintf(stderr, "usage: dapple_httpload --port P --body FILE.json [--path /v1/renders] [--clients N<=%d] "
                        "[--requests R] [--max-seconds S] [--dump FILE] [--source 127.0.0.X] "
                        "[--retry-at-once (needs --max-seconds) | --honor-retry-after]   (127.0.0.1 only)\n",
                HL_MAX_CLIENTS);
        return 2;
    }
    FILE *f = fopen(body_path, "rb");
    if (!f) {
        fprintf(stderr, "httpload: cannot read %s\n", body_path);
        return 1;
    }
    static char body[1 << 16];
    c.body_len = fread(body, 1, sizeof body, f);
    fclose(f);
    c.body = body;
    hl_client *cl = calloc((size_t)c.clients, sizeof *cl);
    pthread_t *tid = calloc((size_t)c.clients, sizeof *tid);
    if (!cl || !tid)
        return 1;
    c.t_start = now_s();
    for (int i = 0; i < c.clients; i++) {
        cl[i].c = &c;
        cl[i].lat_ms = malloc((size_t)(c.requests < HL_MAX_LATENCIES ? c.requests : HL_MAX_LATENCIES) * sizeof(double));
        if (!cl[i].lat_ms || pthread_create(&tid[i], NULL, client_main, &cl[i]) != 0)
            return 1;
    }
    for (int i = 0; i < c.clients; i++)
        pthread_join(tid[i], NULL);
    double secs = now_s() - c.t_start;
    int total = 0, errors = 0, last = 0;
    long ok = 0, busy = 0, sent = 0;
    size_t bytes = 0;
    for (int i = 0; i < c.clients; i++) {
        ok += cl[i].done;
        busy += cl[i].busy;
        sent += cl[i].sent;
        total += cl[i].nlat;
        errors += cl[i].errors;
        bytes += cl[i].bytes;
        if (cl[i].errors)
            last = cl[i].last_status;
    }
    double *all = malloc((size_t)(total > 0 ? total : 1) * sizeof *all), sum = 0;
    int k = 0;
    for (int i = 0; i < c.clients; i++)
        for (int j = 0; j < cl[i].nlat; j++) {
            all[k++] = cl[i].lat_ms[j];
            sum += cl[i].lat_ms[j];
        }
    FILE *df = dump ? fopen(dump, "a") : NULL;
    for (int i = 0; df && i < total; i++)
        fprintf(df, "%.4f\n", all[i]);
    if (df)
        fclose(df);
    qsort(all, (size_t)total, sizeof *all, cmp_double);
    printf("{\"clients\":%d,\"requests\":%d,\"errors\":%d,\"last_error_status\":%d,\"seconds\":%.4f,"
           "\"requests_per_second\":%.2f,\"mean_ms\":%.3f,\"p50_ms\":%.3f,\"p90_ms\":%.3f,\"p99_ms\":%.3f,"
           "\"max_ms\":%.3f,\"mean_bytes\":%.0f,\"sent\":%ld,\"ok\":%ld,\"busy\":%ld,\"ok_per_second\":%.2f,"
           "\"busy_per_second\":%.2f}\n",
           c.clients, (int)ok, errors, last, secs, ok / secs, total ? sum / total : NAN, quantile(all, total, 0.5),
           quantile(all, total, 0.9), quantile(all, total, 0.99), total ? all[total - 1] : NAN,
           ok ? (double)bytes / (double)ok : NAN, sent, ok, busy, ok / secs, busy / secs);
    for (int i = 0; i < c.clients; i++)
        free(cl[i].lat_ms);
    free(cl);
    free(tid);
    free(all);
    return ok > 0 ? 0 : 1;
}
