/* cmd_serve.c - `dappled serve`: flags, start-up scenes, the signal wait and
 * the graceful shutdown (stop accepting, finish or cancel jobs within
 * --drain-seconds, free everything, exit 0). */
#include <arpa/inet.h>
#include <errno.h>
#include <getopt.h>
#include <limits.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "core/dapple.h"
#include "server/cli/cli.h"
#include "srv.h"

#define SCENE_FILE_MAX (256u << 20)

static void serve_usage(FILE *f)
{
    fprintf(f,
        "usage: dappled serve [flags]\n\n"
        "Serves the HTTP/JSON API of API.md: resident scenes, renders, async jobs.\n\n"
        "  --listen HOST:PORT          address to listen on (default 127.0.0.1:8080; numeric IPv4, [IPv6],\n"
        "                              or localhost; port 0 picks a free port). A non-loopback address needs\n"
        "                              --token or --insecure-no-auth\n"
        "  --token TOKEN               require \"Authorization: Bearer TOKEN\" on POST, PUT and DELETE and on\n"
        "                              every route of an async job (also read from $DAPPLE_TOKEN)\n"
        "  --token-file FILE           read the token from FILE's first line (it does not show in ps)\n"
        "  --allowed-host NAME         a Host name requests may use besides the listening address (and\n"
        "                              localhost on loopback); repeatable; '*' allows any. Else 421\n"
        "  --allowed-origin ORIGIN     a web page origin (http://host:port) that may POST, PUT and DELETE;\n"
        "                              repeatable; '*' allows any. Other cross-origin requests: 403\n"
        "  --insecure-no-auth          allow a non-loopback --listen without a token\n"
        "  --scene-root DIR            mesh paths of posted scenes are relative to DIR and may not leave it\n"
        "                              (default: the working directory)\n"
        "  --scene FILE.json           load this scene at start-up (repeatable; mesh paths relative to the\n"
        "                              file); /readyz answers 503 until every start-up scene is ready; a\n"
        "                              prefiltered FILE.dapple is mapped and listed under its content id\n"
        "  --no-default-scene          do not load the built-in `default` scene (a ~500k-triangle tree)\n"
        "  --workers N                 render worker threads (default: one per online core)\n"
        "  --isa PATH                  scalar | sse2 | avx2 | avx512 | auto: the traversal kernels' SIMD path\n"
        "                              (default: $DAPPLE_ISA, else the best this CPU runs)\n"
        "  --http-threads N            libmicrohttpd polling threads (default 2)\n"
        "  --queue N                   render jobs queued or running at most; beyond: 503 busy (default 64)\n"
        "  --max-loads N               scene loads in progress at most; beyond: 503 busy (default 4)\n"
        "  --max-scene-bytes N         budget for resident scenes, with K/M/G suffixes; 0: none\n"
        "                              (default: half the physical memory)\n"
        "  --max-render-bytes N        pixel memory of the renders in flight (default 2G)\n"
        "  --max-json-bytes N          largest JSON request body (default 1M)\n"
        "  --max-file-bytes N          largest prefiltered scene file a PUT may send (default 256M)\n"
        "  --max-request-rays N        camera plus occlusion rays one render may trace (default 1e9)\n"
        "  --max-render-seconds S      a render running longer is stopped with an error; 0: no limit\n"
        "                              (default 300)\n"
        "  --max-result-bytes N        bytes of finished async images kept; the oldest go first (default 256M)\n"
        "  --max-transfers N           prefiltered scene files sent (GET) or received (PUT) at once, each\n"
        "                              held until its last byte is through; beyond: 503 busy (default 4)\n"
        "  --max-connections N         connections at once (default 1024)\n"
        "  --max-connections-per-ip N  connections at once from one address (default 256); 8 more are\n"
        "                              allowed for /healthz, /readyz and /metrics alone\n"
        "  --timeout S                 idle connection timeout in seconds (default 60)\n"
        "  --drain-seconds S           on SIGTERM/SIGINT, time for jobs to finish before they are\n"
        "                              cancelled (default 10)\n"
        "  --job-ttl S                 seconds a finished async job (and its image) is kept (default 600)\n"
        "  --max-jobs N                finished async jobs kept at most (default 1000)\n"
        "  --retry-after S             Retry-After of 503 answers (default 1)\n"
        "  --queue-wait S              a render (not async) finding the queue full waits up to S seconds,\n"
        "                              suspended, for a slot before its 503; the client with the fewest\n"
        "                              jobs queued gets the next slot; 0: 503 at once (default 2)\n"
        "  --cache-dir DIR             prefiltered scene files shared with other daemons (NFS is fine): a\n"
        "                              scene is looked up as DIR/ID.dapple and mapped before it is built,\n"
        "                              and written there (atomically) once built; a bad file is moved aside\n"
        "  --cache-max-bytes N         size of DIR at most; the least recently used files go (default: no limit)\n"
        "  --peer URL                  another daemon (http://host:port) asked for a scene's prefiltered file\n"
        "                              before it is built; repeatable, asked in order; what comes is verified\n"
        "  --peer-timeout S            one peer's whole transfer at most, in seconds (default 30)\n"
        "  --job-prefix NAME           async job ids start with NAME- (letters, digits, at most 16), so a\n"
        "                              load balancer can route /v1/jobs/NAME-... back to this node\n"
        "  --quiet                     no request log lines (start-up and errors are still logged)\n"
        "  -h, --help                  this text\n\n"
        "Logs are JSON lines on stderr, one per request: method, path, status, ms, bytes.\n");
}

/* Splits HOST:PORT ([v6]:PORT, localhost:PORT) into cfg. Returns 0 or -1. */
static int parse_listen(const char *arg, srv_config *cfg)
{
    char host[64];
    const char *colon;
    if (arg[0] == '[') {
        const char *rb = strchr(arg, ']');
        if (!rb || rb[1] != ':' || (size_t)(rb - arg - 1) >= sizeof host)
            return -1;
        memcpy(host, arg + 1, (size_t)(rb - arg - 1));
        host[rb - arg - 1] = '\0';
        colon = rb + 1;
    } else {
        colon = strrchr(arg, ':');
        if (!colon || (size_t)(colon - arg) >= sizeof host)
            return -1;
        memcpy(host, arg, (size_t)(colon - arg));
        host[colon - arg] = '\0';
    }
    long port;
    if (srv_parse_long(colon + 1, 0, 65535, &port))
        return -1;
    if (!host[0] || !strcmp(host, "localhost"))
        snprintf(host, sizeof host, "127.0.0.1");
    unsigned char buf[16];
    if (inet_pton(AF_INET, host, buf) != 1 && inet_pton(AF_INET6, host, buf) != 1)
        return -1;
    snprintf(cfg->host, sizeof cfg->host, "%s", host);
    cfg->port = (int)port;
    return 0;
}

/* 127.0.0.0/8, ::1 and ::ffff:127.x.y.z. */
static int is_loopback(const char *host)
{
    unsigned char b[16];
    if (inet_pton(AF_INET, host, b) == 1)
        return b[0] == 127;
    if (inet_pton(AF_INET6, host, b) != 1)
        return 0;
    static const unsigned char one[16] = {[15] = 1}, v4[12] = {[10] = 0xff, [11] = 0xff};
    return memcmp(b, one, 16) == 0 || (memcmp(b, v4, 12) == 0 && b[12] == 127);
}

static void config_defaults(srv_config *c)
{
    memset(c, 0, sizeof *c);
    snprintf(c->host, sizeof c->host, "127.0.0.1");
    c->port = 8080;
    c->scene_root = ".";
    long cores = sysconf(_SC_NPROCESSORS_ONLN);
    c->workers = cores > 0 ? (int)(cores > 256 ? 256 : cores) : 1;
    c->http_threads = 2;
    c->queue = 64;
    c->max_loads = 4;
    long pages = sysconf(_SC_PHYS_PAGES), psz = sysconf(_SC_PAGESIZE);
    c->max_scene_bytes = pages > 0 && psz > 0 ? (size_t)pages * (size_t)psz / 2 : (size_t)8 << 30;
    c->max_render_bytes = (size_t)2 << 30;
    c->max_json_bytes = API_MAX_JSON_BODY;
    c->max_file_bytes = API_MAX_FILE_BODY;
    c->drain_seconds = 10;
    c->max_connections = 1024;
    c->max_per_ip = 256;
    c->timeout_s = 60;
    c->job_ttl_s = 600;
    c->max_jobs = 1000;
    c->retry_after_s = 1;
    c->queue_wait_s = SRV_QUEUE_WAIT_S;
    c->max_request_rays = SRV_MAX_REQUEST_RAYS;
    c->max_render_seconds = SRV_MAX_RENDER_SECONDS;
    c->max_result_bytes = SRV_MAX_RESULT_BYTES;
    c->max_transfers = SRV_MAX_TRANSFERS;
    c->peer_timeout_s = SRV_PEER_TIMEOUT_S;
    c->token = getenv("DAPPLE_TOKEN") && getenv("DAPPLE_TOKEN")[0] ? getenv("DAPPLE_TOKEN") : NULL;
}

static int bad(const char *flag, const char *msg)
{
    fprintf(stderr, "dappled serve: %s: %s\n", flag, msg);
    return 2;
}

/* --token-file: the token is the file's first line, trailing white space cut.
 * Returns -1 to go on, or an exit status. */
static int read_token_file(const char *path, srv_config *c)
{
    char *text;
    size_t len;
    dp_error err;
    if (dp_read_file(path, 4096, "--token-file", &text, &len, &err) != DP_OK) {
        fprintf(stderr, "dappled serve: --token-file %s: %s\n", path, err.message);
        return 2;
    }
    text[strcspn(text, "\r\n")] = '\0';
    len = strlen(text);
    while (len > 0 && (text[len - 1] == ' ' || text[len - 1] == '\t'))
        text[--len] = '\0';
    if (!len) {
        free(text);
        return bad("--token-file", "the file's first line is empty");
    }
    free(c->token_owned);
    c->token_owned = text;
    c->token = text;
    return -1;
}

/* A number of seconds in [lo, hi] into *out (left alone otherwise). Returns 0, or -1. */
static int parse_seconds(const char *v, double lo, double hi, double *out)
{
    char *end;
    errno = 0;
    double d = strtod(v, &end);
    if (end == v || *end || errno || !(d >= lo && d <= hi))
        return -1;
    *out = d;
    return 0;
}

/* The flags of `dappled serve`; those with a value share one case, told apart by name. */
enum { O_NO_DEFAULT_SCENE = 1, O_INSECURE_NO_AUTH, O_QUIET, O_VALUE };
static const struct option SERVE_OPTS[] = {
    {"help", no_argument, NULL, 'h'},
    {"no-default-scene", no_argument, NULL, O_NO_DEFAULT_SCENE},
    {"insecure-no-auth", no_argument, NULL, O_INSECURE_NO_AUTH},
    {"quiet", no_argument, NULL, O_QUIET},
    {"listen", required_argument, NULL, O_VALUE},
    {"token", required_argument, NULL, O_VALUE},
    {"scene-root", required_argument, NULL, O_VALUE},
    {"scene", required_argument, NULL, O_VALUE},
    {"workers", required_argument, NULL, O_VALUE},
    {"http-threads", required_argument, NULL, O_VALUE},
    {"queue", required_argument, NULL, O_VALUE},
    {"max-loads", required_argument, NULL, O_VALUE},
    {"max-scene-bytes", required_argument, NULL, O_VALUE},
    {"max-render-bytes", required_argument, NULL, O_VALUE},
    {"max-json-bytes", required_argument, NULL, O_VALUE},
    {"max-file-bytes", required_argument, NULL, O_VALUE},
    {"max-connections", required_argument, NULL, O_VALUE},
    {"max-connections-per-ip", required_argument, NULL, O_VALUE},
    {"timeout", required_argument, NULL, O_VALUE},
    {"drain-seconds", required_argument, NULL, O_VALUE},
    {"job-ttl", required_argument, NULL, O_VALUE},
    {"max-jobs", required_argument, NULL, O_VALUE},
    {"retry-after", required_argument, NULL, O_VALUE},
    {"queue-wait", required_argument, NULL, O_VALUE},
    {"isa", required_argument, NULL, O_VALUE},
    {"token-file", required_argument, NULL, O_VALUE},
    {"allowed-host", required_argument, NULL, O_VALUE},
    {"allowed-origin", required_argument, NULL, O_VALUE},
    {"max-request-rays", required_argument, NULL, O_VALUE},
    {"max-render-seconds", required_argument, NULL, O_VALUE},
    {"max-result-bytes", required_argument, NULL, O_VALUE},
    {"max-transfers", required_argument, NULL, O_VALUE},
    {"cache-dir", required_argument, NULL, O_VALUE},
    {"cache-max-bytes", required_argument, NULL, O_VALUE},
    {"peer", required_argument, NULL, O_VALUE},
    {"peer-timeout", required_argument, NULL, O_VALUE},
    {"job-prefix", required_argument, NULL, O_VALUE},
    {NULL, 0, NULL, 0},
};

/* Parses argv into c (getopt_long: "--flag value" or "--flag=value"). Returns -1
 * to go on, or an exit status. */
static int parse_flags(int argc, char **argv, srv_config *c)
{
    int opt, li;
    opterr = 0;
    while ((opt = getopt_long(argc, argv, ":h", SERVE_OPTS, &li)) != -1) {
        char a[48];
        const char *v = optarg;
        long n;
        size_t z;
        if (opt == 'h') {
            serve_usage(stdout);
            return 0;
        }
        if (opt == O_NO_DEFAULT_SCENE) { c->no_default_scene = 1; continue; }
        if (opt == O_INSECURE_NO_AUTH) { c->insecure_no_auth = 1; continue; }
        if (opt == O_QUIET) { c->quiet = 1; continue; }
        if (opt != O_VALUE) {
            if (opt == '?')
                serve_usage(stderr);
            return srv_opt_fail("serve", opt, argv);
        }
        snprintf(a, sizeof a, "--%s", SERVE_OPTS[li].name);
        struct { const char *flag; int *dst; long lo, hi; } ints[] = {
            {"--workers", &c->workers, 1, 256},          {"--http-threads", &c->http_threads, 1, 64},
            {"--queue", &c->queue, 1, 100000},           {"--max-loads", &c->max_loads, 1, 1024},
            {"--max-connections", &c->max_connections, 1, 100000},
            {"--max-connections-per-ip", &c->max_per_ip, 1, 100000},
            {"--timeout", &c->timeout_s, 1, 86400},      {"--job-ttl", &c->job_ttl_s, 1, 7 * 86400},
            {"--max-jobs", &c->max_jobs, 1, 1000000},    {"--retry-after", &c->retry_after_s, 1, 3600},
            {"--max-transfers", &c->max_transfers, 1, 1024},
        };
        int done = 0;
        for (size_t k = 0; k < sizeof ints / sizeof ints[0] && !done; k++)
            if (!strcmp(a, ints[k].flag)) {
                if (srv_parse_long(v, ints[k].lo, ints[k].hi, &n)) {
                    fprintf(stderr, "dappled serve: %s: must be an integer in %ld..%ld\n", a, ints[k].lo, ints[k].hi);
                    return 2;
                }
                *ints[k].dst = (int)n;
                done = 1;
            }
        if (done)
            continue;
        if (!strcmp(a, "--isa")) {
            dp_error e;
            if (dp_isa_select(v, &e) != DP_OK)
                return bad(a, e.message);
        } else if (!strcmp(a, "--listen")) {
            if (parse_listen(v, c))
                return bad(a, "must be HOST:PORT with a numeric address, [IPv6]:PORT or localhost:PORT");
        } else if (!strcmp(a, "--token")) {
            if (!v[0])
                return bad(a, "must not be empty");
            c->token = v;
        } else if (!strcmp(a, "--token-file")) {
            int rc = read_token_file(v, c);
            if (rc >= 0)
                return rc;
        } else if (!strcmp(a, "--allowed-host") || !strcmp(a, "--allowed-origin")) {
            int host = !strcmp(a, "--allowed-host");
            int *n = host ? &c->nallowed_hosts : &c->nallowed_origins;
            if (!v[0] || strlen(v) > 255)
                return bad(a, "must be a name of 1..255 characters");
            if (*n >= SRV_MAX_ALLOWED)
                return bad(a, "given too many times");
            (host ? c->allowed_hosts : c->allowed_origins)[(*n)++] = v;
        } else if (!strcmp(a, "--max-request-rays") || !strcmp(a, "--max-render-seconds")) {
            int rays = !strcmp(a, "--max-request-rays");
            char *end;
            errno = 0;
            double d = strtod(v, &end);
            if (end == v || *end || errno || !(rays ? d >= 1 && d <= 0x1p62 : d >= 0 && d <= 7 * 86400.0))
                return bad(a, rays ? "must be a number of rays in 1..2^62 (e.g. 1e9)"
                                   : "must be a number of seconds in 0..604800 (0: no limit)");
            if (rays)
                c->max_request_rays = (uint64_t)d;
            else
                c->max_render_seconds = d;
        } else if (!strcmp(a, "--cache-dir")) {
            if (mkdir(v, 0755) != 0 && errno != EEXIST)
                return bad(a, "cannot be created");
            /* absolute: the daemon's working directory is not the caller's (--scene-root) */
            static char cache_abs[PATH_MAX];
            if (access(v, R_OK | W_OK | X_OK) != 0 || !realpath(v, cache_abs))
                return bad(a, "is not a readable and writable directory");
            c->cache_dir = cache_abs;
        } else if (!strcmp(a, "--peer")) {
            if (c->npeers >= SRV_MAX_PEERS)
                return bad(a, "given too many times");
            if (strncmp(v, "http://", 7) != 0 && strncmp(v, "https://", 8) != 0)
                return bad(a, "must be an http:// or https:// URL");
            c->peers[c->npeers++] = v;
        } else if (!strcmp(a, "--job-prefix")) {
            size_t n = strlen(v);
            if (n == 0 || n > SRV_JOB_PREFIX_MAX ||
                strspn(v, "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789") != n)
                return bad(a, "must be 1 to 16 letters and digits");
            c->job_prefix = v;
        } else if (!strcmp(a, "--peer-timeout")) {
            if (parse_seconds(v, 0.1, 3600, &c->peer_timeout_s))
                return bad(a, "must be a number of seconds in 0.1..3600");
        } else if (!strcmp(a, "--cache-max-bytes")) {
            if (srv_parse_size(v, SRV_SIZE_CEILING, &z))
                return bad(a, "must be a size in bytes up to 1024T, e.g. 512M or 4G");
            c->cache_max_bytes = z;
        } else if (!strcmp(a, "--scene-root")) {
            if (access(v, R_OK | X_OK) != 0)
                return bad(a, "is not a readable directory");
            c->scene_root = v;
        } else if (!strcmp(a, "--scene")) {
            if (c->nscenes >= SRV_MAX_STARTUP_SCENES)
                return bad(a, "given too many times");
            if (access(v, R_OK) != 0) {
                fprintf(stderr, "dappled serve: --scene %s: %s\n", v, strerror(errno));
                return 2;
            }
            c->scenes[c->nscenes++] = v;
        } else if (!strcmp(a, "--max-scene-bytes") || !strcmp(a, "--max-render-bytes") ||
                   !strcmp(a, "--max-json-bytes") || !strcmp(a, "--max-file-bytes") ||
                   !strcmp(a, "--max-result-bytes")) {
            if (srv_parse_size(v, SRV_SIZE_CEILING, &z))
                return bad(a, "must be a size in bytes up to 1024T, e.g. 512M or 4G");
            if (!strcmp(a, "--max-result-bytes")) {
                if (z < 1024)
                    return bad(a, "must be at least 1K");
                c->max_result_bytes = z;
            } else if (!strcmp(a, "--max-scene-bytes"))
                c->max_scene_bytes = z;
            else if (!strcmp(a, "--max-render-bytes"))
                c->max_render_bytes = z ? z : SRV_SIZE_CEILING;
            else if (!strcmp(a, "--max-file-bytes"))
                c->max_file_bytes = z < 1024 ? 1024 : z;
            else if (z < 1024)
                return bad(a, "must be at least 1K");
            else
                c->max_json_bytes = z;
        } else if (!strcmp(a, "--queue-wait")) {
            if (parse_seconds(v, 0, 600, &c->queue_wait_s))
                return bad(a, "must be a number of seconds in 0..600 (0: answer 503 at once)");
        } else if (!strcmp(a, "--drain-seconds")) {
            if (parse_seconds(v, 0, 3600, &c->drain_seconds))
                return bad(a, "must be a number of seconds in 0..3600");
        }
    }
    if (optind < argc) {
        serve_usage(stderr);
        return bad(argv[optind], "unexpected argument");
    }
    c->loopback = is_loopback(c->host);
    if (!c->loopback && !c->token && !c->insecure_no_auth)
        return bad("--listen", "a non-loopback address needs --token TOKEN (or --insecure-no-auth)");
    return -1;
}

/* The image module's load, off the threads that answer requests (and joined
 * at exit, so that no load is under way while the process ends). */
static void *preload_images(void *arg)
{
    (void)arg;
    dp_thread_background(10);
    if (!dp_image_preload())
        srv_log("warn", NULL, "image support (OpenImageIO) is not available: PNG, EXR and TIFF answers and "
                              "textures will fail; PFM and JSON work");
    return NULL;
}

/* Maps a start-up prefiltered scene file and lists it ready under its content
 * id (as a PUT would). Returns 0 or -1 (logged). */
static int load_prefiltered(srv *s, const char *path)
{
    double t0 = dp_now_seconds();
    dp_error err;
    dp_error_clear(&err);
    dp_scene *sc = dp_scenefile_map(path, NULL, &err);
    char cid[DP_SCENEFILE_ID_LEN + 1];
    if (!sc || dp_scenefile_scene_content_id(sc, cid) != 0) {
        fprintf(stderr, "dappled serve: --scene %s: %s\n", path, sc ? "cannot hash it" : err.message);
        dp_scene_release(sc);
        return -1;
    }
    api_response e;
    api_response_init(&e);
    int rc = srv_registry_install(s->reg, sc, cid, "file", t0, &e);
    if (rc != 0)
        fprintf(stderr, "dappled serve: --scene %s: %.*s\n", path, (int)e.body_len, e.body ? e.body : "");
    api_response_free(&e);
    return rc;
}

/* Reads a start-up scene file and queues its load (mesh paths relative to its
 * folder); a prefiltered scene file is mapped instead. */
static int load_file(srv *s, const char *path)
{
    FILE *f = fopen(path, "rb");
    char magic[8];
    size_t nm = f ? fread(magic, 1, sizeof magic, f) : 0;
    if (f)
        fclose(f);
    if (dp_scenefile_sniff(magic, nm))
        return load_prefiltered(s, path);
    srv_load ld;
    memset(&ld, 0, sizeof ld);
    dp_error err;
    if (dp_read_file(path, SCENE_FILE_MAX, "--scene", &ld.json, &ld.len, &err) != DP_OK) {
        fprintf(stderr, "dappled serve: --scene %s: %s\n", path, err.message);
        return -1;
    }
    char full[PATH_MAX];
    if (!realpath(path, full))
        snprintf(full, sizeof full, "%s", path);
    char *slash = strrchr(full, '/');
    if (slash)
        *slash = '\0';
    snprintf(ld.base_dir, sizeof ld.base_dir, "%s", slash ? full : ".");
    ld.startup = 1;
    snprintf(ld.label, sizeof ld.label, "--scene %s", path);
    api_response e;
    api_response_init(&e);
    int rc = srv_registry_load(s->reg, &ld, &e);
    api_response_free(&e);
    return rc;
}

static int load_default(srv *s)
{
    srv_load ld;
    memset(&ld, 0, sizeof ld);
    ld.len = strlen(dp_default_scene_json);
    ld.json = malloc(ld.len + 1);
    if (!ld.json)
        return -1;
    memcpy(ld.json, dp_default_scene_json, ld.len + 1);
    ld.startup = 1;
    snprintf(ld.label, sizeof ld.label, "default scene");
    api_response e;
    api_response_init(&e);
    int rc = srv_registry_load(s->reg, &ld, &e);
    api_response_free(&e);
    return rc;
}

static void sleep_ms(int ms)
{
    struct timespec ts = {ms / 1000, (long)(ms % 1000) * 1000000L};
    nanosleep(&ts, NULL);
}

/* Stops accepting, lets jobs finish for up to drain seconds, then cancels the
 * rest and waits until every parked connection has had its answer. */
static void drain(srv *s, const sigset_t *sigs)
{
    atomic_store(&s->stopping, 1);
    srv_http_quiesce(s);
    srv_registry_cancel_all(s->reg);
    double deadline = dp_now_seconds() + s->cfg.drain_seconds;
    struct timespec zero = {0, 0};
    int cancelled = 0;
    while (srv_jobs_active(s->jobs) > 0 || atomic_load(&s->active_requests) > 0) {
        /* A second signal cuts the drain short. */
        if (!cancelled && (dp_now_seconds() >= deadline || sigtimedwait(sigs, NULL, &zero) > 0)) {
            srv_log("info", NULL, "drain: cancelling %d job(s)", srv_jobs_active(s->jobs));
            srv_jobs_cancel_all(s->jobs);
            cancelled = 1;
            deadline = dp_now_seconds() + 2.0; /* for the cancelled answers to go out */
        } else if (cancelled && dp_now_seconds() >= deadline) {
            break;
        }
        sleep_ms(5);
    }
}

int srv_cmd_serve(int argc, char **argv)
{
    srv *s = calloc(1, sizeof *s);
    if (!s)
        return 1;
    config_defaults(&s->cfg);
    int rc = parse_flags(argc, argv, &s->cfg);
    if (rc >= 0) {
        free(s->cfg.token_owned);
        free(s);
        return rc;
    }
    /* Every thread inherits this mask; only the main thread takes the signals, with sigwait. */
    sigset_t sigs;
    sigemptyset(&sigs);
    sigaddset(&sigs, SIGINT);
    sigaddset(&sigs, SIGTERM);
    pthread_sigmask(SIG_BLOCK, &sigs, NULL);
    signal(SIGPIPE, SIG_IGN);

    s->t_start = dp_now_seconds();
    if (s->cfg.npeers && srv_peer_init() != 0) {
        fprintf(stderr, "dappled serve: --peer: libcurl would not start\n");
        free(s);
        return 1;
    }
    srv_metrics_init(&s->metrics);
    s->watch = srv_watch_start();
    s->drain = srv_drain_start();
    s->reg = srv_registry_new(s);
    s->jobs = s->reg ? srv_jobs_start(s, s->cfg.workers) : NULL;
    char why[256] = "out of memory or threads";
    rc = 1;
    if (!s->watch || !s->drain || !s->reg || !s->jobs || srv_http_start(s, why, sizeof why) != 0) {
        fprintf(stderr, "dappled serve: %s\n", why);
        goto out;
    }
    char listen[96];
    snprintf(listen, sizeof listen, "%s:%d", s->cfg.host, s->port);
    cJSON *extra = cJSON_CreateObject();
    cJSON_AddStringToObject(extra, "listen", listen);
    cJSON_AddNumberToObject(extra, "workers", s->cfg.workers);
    cJSON_AddStringToObject(extra, "isa", dp_isa_name(dp_isa_active()));
    cJSON_AddNumberToObject(extra, "http_threads", s->cfg.http_threads);
    cJSON_AddNumberToObject(extra, "queue", s->cfg.queue);
    cJSON_AddNumberToObject(extra, "queue_wait_s", s->cfg.queue_wait_s);
    cJSON_AddBoolToObject(extra, "auth", s->cfg.token != NULL);
    cJSON_AddStringToObject(extra, "scene_root", s->cfg.scene_root);
    srv_log("info", extra, "dappled %s serving", DAPPLE_VERSION);
    int v6 = strchr(s->cfg.host, ':') != NULL;
    printf("dappled: listening on http://%s%s%s:%d\n", v6 ? "[" : "", s->cfg.host, v6 ? "]" : "", s->port);
    fflush(stdout);
    pthread_t preload;
    const int preloading = pthread_create(&preload, NULL, preload_images, NULL) == 0;
    if (!s->cfg.no_default_scene)
        load_default(s);
    for (int i = 0; i < s->cfg.nscenes; i++)
        load_file(s, s->cfg.scenes[i]);
    srv_registry_startup_given(s->reg);

    int sig = 0;
    while (sigwait(&sigs, &sig) != 0)
        ;
    srv_log("info", NULL, "signal %d: shutting down (drain %.1f s)", sig, s->cfg.drain_seconds);
    drain(s, &sigs);
    if (preloading)
        pthread_join(preload, NULL);
    rc = 0;
out:
    if (s->watch && srv_watch_count(s->watch) > 0) {
        /* MHD may not be stopped with parked connections: leave it to the exit. */
        srv_log("warn", NULL, "%d connection(s) still parked at exit", srv_watch_count(s->watch));
        return rc;
    }
    srv_http_stop(s);
    srv_jobs_stop(s->jobs);
    /* Loads are cancelled; one still building (the BVH does not stop midway)
     * gets the drain time to finish. One still running after that holds the
     * server state (metrics, configuration), so that is left to the process
     * exit too instead of freed under it, where the load would use it after free. */
    if (srv_registry_free(s->reg, s->cfg.drain_seconds > 2.0 ? s->cfg.drain_seconds : 2.0) > 0)
        return rc;
    srv_watch_stop(s->watch);
    srv_drain_stop(s->drain);
    srv_metrics_destroy(&s->metrics);
    free(s->cfg.token_owned);
    if (s->cfg.npeers)
        srv_peer_cleanup();
    srv_log("info", NULL, "stopped");
    free(s);
    return rc;
}
