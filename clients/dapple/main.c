/* main.c - `dapple`, the command-line client of dappled: the command table,
 * the options every command shares (--server/DAPPLE_SERVER, --token/DAPPLE_TOKEN,
 * --timeout, --json, --quiet, --help), and the SIGINT flag the render loop and
 * every transfer watch. */
#include <errno.h>
#include <getopt.h>
#include <limits.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>

#include "dapple.h"

static const char USAGE[] =
    "usage: dapple [--server URL] [--token T] [--timeout S] COMMAND [ARGS]\n"
    "\n"
    "The client of dappled's HTTP API (API.md).\n"
    "\n"
    "commands:\n"
    "  scenes                         the resident scenes, as a table (--json: the server's list)\n"
    "  scene add FILE.json [--wait]   post a scene description; --wait until it is ready\n"
    "  scene show ID                  one scene's summary\n"
    "  scene rm ID                    delete a scene\n"
    "  scene pull ID -o FILE.dapple   download a ready scene as a prefiltered scene file\n"
    "  scene push FILE.dapple         install a prefiltered scene file on the server\n"
    "  render --scene ID -o OUT       render (an async job with a progress bar); OUT's extension\n"
    "                                 picks the format: png, exr, tiff, pfm\n"
    "  compare A B                    RMSE, bias, 8x8-block MAE and max error between two images\n"
    "\n"
    "options of every command:\n"
    "  --server URL    the server (default $DAPPLE_SERVER, else " DPC_DEFAULT_SERVER ")\n"
    "  --token T       bearer token for POST, PUT, DELETE (default $DAPPLE_TOKEN)\n"
    "  --timeout S     give up on one request after S seconds (default 30; 0: never)\n"
    "  --json          machine-readable output on stdout\n"
    "  --quiet         no progress and no summary; errors still go to stderr\n"
    "  --help          help (also: dapple COMMAND --help)\n"
    "\n"
    "exit status: 0 ok, 1 the server said no (its error code and message are printed),\n"
    "2 usage, 3 the server cannot be reached, 130 interrupted (a render's job is cancelled).\n";

int dpc_parse_long(const char *s, long lo, long hi, long *out)
{
    if (!s || !*s)
        return -1;
    char *end;
    errno = 0;
    long v = strtol(s, &end, 10);
    if (errno || *end || v < lo || v > hi)
        return -1;
    *out = v;
    return 0;
}

int dpc_usage_error(const char *cmd, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    fprintf(stderr, "dapple%s%s: ", cmd ? " " : "", cmd ? cmd : "");
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fprintf(stderr, "\ntry 'dapple%s%s --help'\n", cmd ? " " : "", cmd ? cmd : "");
    return DPC_EXIT_USAGE;
}

int dpc_common_option(dpc_opts *o, int c, const char *arg)
{
    switch (c) {
    case DPC_OPT_SERVER: o->server = arg; return 1;
    case DPC_OPT_TOKEN: o->token = arg; return 1;
    case DPC_OPT_TIMEOUT:
        if (dpc_parse_long(arg, 0, INT_MAX / 1000, &o->timeout_s) != 0) {
            dpc_usage_error(NULL, "--timeout takes whole seconds >= 0, not '%s'", arg);
            return -1;
        }
        return 1;
    case DPC_OPT_JSON: o->json = 1; return 1;
    case DPC_OPT_QUIET: o->quiet = 1; return 1;
    default: return 0;
    }
}

char *dpc_read_file(const char *path, size_t *len)
{
    FILE *f = fopen(path, "rb");
    if (!f) {
        fprintf(stderr, "dapple: cannot open %s: %s\n", path, strerror(errno));
        return NULL;
    }
    dpc_buf b = {0};
    char chunk[65536];
    size_t n;
    while ((n = fread(chunk, 1, sizeof chunk, f)) > 0)
        if (dpc_buf_append(&b, chunk, n) != 0) {
            fprintf(stderr, "dapple: out of memory reading %s\n", path);
            free(b.data);
            fclose(f);
            return NULL;
        }
    int bad = ferror(f);
    fclose(f);
    if (bad) {
        fprintf(stderr, "dapple: cannot read %s\n", path);
        free(b.data);
        return NULL;
    }
    if (!b.data && dpc_buf_append(&b, "", 0) != 0)
        return NULL;
    *len = b.len;
    return b.data;
}

int dpc_parse_opts(dpc_opts *o, const char *cmd, const char *help, int argc, char **argv,
                      const struct option *more, size_t nmore, const char *shortopts,
                      int (*on)(int c, const char *arg, void *ud), void *ud)
{
    struct option all[48];
    static const struct option common[] = {DPC_COMMON_OPTIONS};
    size_t k = 0;
    for (size_t i = 0; i < sizeof common / sizeof common[0]; i++)
        all[k++] = common[i];
    for (size_t i = 0; i < nmore && k < 47; i++)
        all[k++] = more[i];
    memset(&all[k], 0, sizeof all[k]);
    int c;
    opterr = 0;
    int idx = -1;
    while ((c = getopt_long(argc, argv, shortopts, all, &idx)) != -1) {
        if (c == DPC_OPT_HELP || c == 'h') {
            fputs(help, stdout);
            return 1 + DPC_EXIT_OK;
        }
        int r = dpc_common_option(o, c, optarg);
        if (r < 0)
            return 1 + DPC_EXIT_USAGE;
        if (r > 0) {
            idx = -1;
            continue;
        }
        if (c != '?' && c != ':' && on && on(c, optarg, ud) == 0) {
            idx = -1;
            continue;
        }
        if (c != '?' && c != ':' && optarg)
            dpc_usage_error(cmd, "bad value '%s' for %s%s", optarg, idx >= 0 ? "--" : "-",
                            idx >= 0 ? all[idx].name : (char[]){(char)c, 0});
        else
            dpc_usage_error(cmd, "unknown option, or one without its value: '%s'", argv[optind - 1]);
        return 1 + DPC_EXIT_USAGE;
    }
    return 0;
}

static void on_sigint(int sig)
{
    (void)sig;
    dpc_interrupted = 1;
}

int main(int argc, char **argv)
{
    dpc_opts o = {.server = getenv("DAPPLE_SERVER"), .token = getenv("DAPPLE_TOKEN"),
                  .timeout_s = DPC_DEFAULT_TIMEOUT_S};
    if (!o.server || !o.server[0])
        o.server = DPC_DEFAULT_SERVER;
    static const struct option longopts[] = {DPC_COMMON_OPTIONS, {NULL, 0, NULL, 0}};
    int c;
    opterr = 0;
    /* "+": options before the command are the common ones; the command parses the rest. */
    while ((c = getopt_long(argc, argv, "+h", longopts, NULL)) != -1) {
        if (c == 'h' || c == DPC_OPT_HELP) {
            fputs(USAGE, stdout);
            return DPC_EXIT_OK;
        }
        int r = dpc_common_option(&o, c, optarg);
        if (r < 0)
            return DPC_EXIT_USAGE;
        if (r == 0)
            return dpc_usage_error(NULL, "unknown option '%s'", argv[optind - 1]);
    }
    if (optind >= argc)
        return dpc_usage_error(NULL, "no command given");
    const char *cmd = argv[optind];
    if (!strcmp(cmd, "help")) {
        fputs(USAGE, stdout);
        return DPC_EXIT_OK;
    }
    int (*fn)(dpc_opts *, int, char **) = NULL;
    if (!strcmp(cmd, "scenes"))
        fn = dpc_cmd_scenes;
    else if (!strcmp(cmd, "scene"))
        fn = dpc_cmd_scene;
    else if (!strcmp(cmd, "render"))
        fn = dpc_cmd_render;
    else if (!strcmp(cmd, "compare"))
        fn = dpc_cmd_compare;
    else
        return dpc_usage_error(NULL, "unknown command '%s'", cmd);

    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_sigint;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, NULL); /* no SA_RESTART: a sleep between polls ends at once */
    if (dpc_http_init() != 0) {
        fprintf(stderr, "dapple: cannot initialise libcurl\n");
        return DPC_EXIT_REFUSED;
    }
    /* The command sees argv from its own name on; getopt starts over. */
    int sub_argc = argc - optind;
    char **sub_argv = argv + optind;
    optind = 0;
    int rc = fn(&o, sub_argc, sub_argv);
    dpc_http_cleanup();
    return rc;
}
