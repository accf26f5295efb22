/* dapple.h - the `dapple` command-line client's shared declarations: options
 * every command takes, exit statuses, the HTTP layer (http.c, on libcurl), and
 * the commands (cmd_*.c). The client speaks only the HTTP API of API.md; it
 * links core for two local file readers, never to render: scene files (dapple,
 * for `scene push`) and images (dapple-compare, the program behind `compare`). */
#ifndef DAPPLE_CLIENT_H
#define DAPPLE_CLIENT_H

#include <signal.h>
#include <stddef.h>
#include <stdio.h>

#include <cjson/cJSON.h>

/* Exit statuses (README "dapple"). */
enum {
    DPC_EXIT_OK = 0,
    DPC_EXIT_REFUSED = 1,     /* the server said no (its code and message printed), or a local failure */
    DPC_EXIT_USAGE = 2,       /* bad command line */
    DPC_EXIT_UNREACHABLE = 3, /* no answer from the server: refused, unresolved, timed out, cut off */
    DPC_EXIT_INTERRUPTED = 130 /* SIGINT; a render's server job was cancelled first */
};

#define DPC_DEFAULT_SERVER "http://127.0.0.1:8080"
#define DPC_DEFAULT_TIMEOUT_S 30L
#define DPC_MAX_URL 2048

/* What every command takes: --server, --token, --timeout, --json, --quiet. */
typedef struct dpc_opts {
    const char *server; /* base URL, no trailing slash needed */
    const char *token;  /* NULL: no Authorization header */
    long timeout_s;     /* per request; 0: none */
    int json;           /* machine output on stdout */
    int quiet;          /* no progress, no human summary */
} dpc_opts;

/* A growable byte buffer, always NUL-terminated when data != NULL. */
typedef struct dpc_buf {
    char *data;
    size_t len, cap;
} dpc_buf;

/* One answer. Headers of interest are copied (malloc'ed, NULL if absent). */
typedef struct dpc_resp {
    long status;
    dpc_buf body;       /* the body, unless it went to a sink file */
    char *stats;        /* X-Dapple-Stats */
    char *plan;         /* X-Dapple-Plan */
    char *location;     /* Location */
    size_t sink_bytes;  /* bytes written to the sink */
} dpc_resp;

/* Set by the SIGINT handler; a transfer in flight is aborted when it is set. */
extern volatile sig_atomic_t dpc_interrupted;

/* ---- http.c ---- */

/* Global libcurl set-up and tear-down (main only). Returns 0, or -1. */
int dpc_http_init(void);
void dpc_http_cleanup(void);

/* Sends METHOD server+path with an optional body of the given content type
 * (NULL: no body). A 2xx answer's body goes to sink when sink is non-NULL, else
 * into r->body. Returns DPC_EXIT_OK for a 2xx; DPC_EXIT_REFUSED for any other
 * status, with the error body's code and message printed on stderr;
 * DPC_EXIT_UNREACHABLE with curl's reason printed when no answer came;
 * DPC_EXIT_INTERRUPTED when SIGINT aborted it (unless ignore_interrupt).
 * r is always filled as far as it got; free it with dpc_resp_free. */
int dpc_request(const dpc_opts *o, const char *method, const char *path, const char *content_type,
                const void *body, size_t len, FILE *sink, int ignore_interrupt, dpc_resp *r);

/* The same, for a JSON answer: parses r's body into *out (caller deletes).
 * Returns as dpc_request, or DPC_EXIT_REFUSED if a 2xx body is not JSON. */
int dpc_request_json(const dpc_opts *o, const char *method, const char *path, const cJSON *body, cJSON **out,
                     dpc_resp *r);

/* Prints the server's error body ({"error":{"code","message","field"}}) of r. */
void dpc_print_server_error(const dpc_resp *r);

/* GET path into the file out, through out.part renamed into place only when
 * the whole answer arrived (removed otherwise); *r holds the answer (zeroed if
 * nothing was sent). cmd names the command in a usage error. Returns an exit
 * status. */
int dpc_get_to_file(const dpc_opts *o, const char *cmd, const char *path, const char *out, dpc_resp *r);

/* A member of a JSON answer: the number (0 if absent or not a number), the
 * string ("" if absent or not a string). */
double dpc_json_num(const cJSON *o, const char *k);
const char *dpc_json_str(const cJSON *o, const char *k);

void dpc_resp_free(dpc_resp *r);

/* Appends n bytes to b. Returns 0, or -1 out of memory. */
int dpc_buf_append(dpc_buf *b, const void *p, size_t n);

/* path segment s percent-escaped into out (size n). Returns 0, or -1 if it does not fit. */
int dpc_escape(const char *s, char *out, size_t n);

/* ---- the commands: each returns an exit status ---- */
int dpc_cmd_scenes(dpc_opts *o, int argc, char **argv);
int dpc_cmd_scene(dpc_opts *o, int argc, char **argv);
int dpc_cmd_render(dpc_opts *o, int argc, char **argv);
int dpc_cmd_compare(dpc_opts *o, int argc, char **argv);
int dpc_cmd_assemble(dpc_opts *o, int argc, char **argv);
/* dapple render --nodes (cmd_nodes.c): the frame's tiles across several servers. */
int dpc_render_nodes(const dpc_opts *o, const char *nodes, cJSON *body, const char *scene, const char *out,
                     long width, long height, long tile_size, long in_flight);
/* The path of dapple-compare, beside this program, into out. Returns 0, or -1 (message printed). */
int dpc_helper_path(char *out, size_t n);

/* ---- main.c: option handling shared by the commands ---- */

/* Long-option values of the common options; commands put DPC_COMMON_OPTIONS in their tables. */
enum { DPC_OPT_SERVER = 1000, DPC_OPT_TOKEN, DPC_OPT_TIMEOUT, DPC_OPT_JSON, DPC_OPT_QUIET, DPC_OPT_HELP };
#define DPC_COMMON_OPTIONS                                                                                      \
    {"server", required_argument, NULL, DPC_OPT_SERVER}, {"token", required_argument, NULL, DPC_OPT_TOKEN},     \
        {"timeout", required_argument, NULL, DPC_OPT_TIMEOUT}, {"json", no_argument, NULL, DPC_OPT_JSON},       \
        {"quiet", no_argument, NULL, DPC_OPT_QUIET}, {"help", no_argument, NULL, DPC_OPT_HELP}

/* Handles one common option c (getopt_long's value). Returns 1 if c was one,
 * 0 if not, -1 (message printed) on a bad value. */
int dpc_common_option(dpc_opts *o, int c, const char *arg);

/* Parses a command's options: the common ones, plus `more` (and `shortopts`),
 * each handed to on(c, optarg, ud), which returns 0 if it took it, -1 if not.
 * --help prints help. Returns 0 to go on, else 1 + the exit status to return
 * (help printed: 1 + DPC_EXIT_OK; a usage error, printed: 1 + DPC_EXIT_USAGE).
 * Options and arguments may come in any order; optind is the first argument after. */
struct option;
int dpc_parse_opts(dpc_opts *o, const char *cmd, const char *help, int argc, char **argv,
                   const struct option *more, size_t nmore, const char *shortopts,
                   int (*on)(int c, const char *arg, void *ud), void *ud);

/* Parses a decimal integer in [lo, hi] (the whole string). Returns 0, or -1. */
int dpc_parse_long(const char *s, long lo, long hi, long *out);

/* Prints "dapple CMD: MESSAGE" and the hint to run --help on stderr. Returns DPC_EXIT_USAGE. */
int dpc_usage_error(const char *cmd, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

/* Reads a whole file into a malloc'ed buffer (NUL-terminated). Returns it, or NULL with errno's message printed. */
char *dpc_read_file(const char *path, size_t *len);

#endif
