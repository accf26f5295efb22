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
#include <unistd.h>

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
    "  assemble -o OUT TILE...        one frame from tiles rendered with --tile (EXR or TIFF)\n"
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


int dpc_helper_path(char *out, size_t n)
{
    char self[PATH_MAX];
    ssize_t k = readlink("/proc/self/exe", self, sizeof self - 1);
    if (k <= 0) {
        fprintf(stderr, "dapple: cannot find my own folder: %s\n", strerror(errno));
        return -1;
    }
    self[k] = '\0';
    char *slash = strrchr(self, '/');
    snprintf(out, n, "%.*s/dapple-compare", slash ? (int)(slash - self) : 1, slash ? self : ".");
    return 0;
}

/* `dapple compare` and `dapple assemble` run dapple-compare from dapple's own
 * folder, so that OpenImageIO and the two hundred libraries it brings load for
 * those only and every other command starts in milliseconds. argv[0] is the
 * command. Returns only on failure. */
static int run_helper(const dpc_opts *o, int argc, char **argv)
{
    char path[PATH_MAX + 32];
    if (dpc_helper_path(path, sizeof path) != 0)
        return DPC_EXIT_REFUSED;
    char **av = calloc((size_t)argc + 4, sizeof *av);
    if (!av)
        return DPC_EXIT_REFUSED;
    int k = 0;
    av[k++] = "dapple-compare";
    if (!strcmp(argv[0], "assemble"))
        av[k++] = "assemble";
    if (o->json)
        av[k++] = "--json";
    if (o->quiet)
        av[k++] = "--quiet";
    for (int i = 1; i < argc; i++)
        av[k++] = argv[i];
    av[k] = NULL;
    execv(path, av);
    fprintf(stderr, "dapple: %s runs %s, which cannot start: %s\n", argv[0], path, strerror(errno));
    free(av);
    return DPC_EXIT_REFUSED;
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
    else if (!strcmp(cmd, "compare") || !strcmp(cmd, "assemble"))
        return run_helper(&o, argc - optind, argv + optind);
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
