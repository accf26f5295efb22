/* common.c - what every `dapple` program shares (dapple and dapple-compare):
 * the common options, integer parsing, usage errors, whole-file reading and
 * the growable buffer. No libcurl, no OpenImageIO here. */
#include <errno.h>
#include <getopt.h>
#include <limits.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>

#include "dapple.h"

volatile sig_atomic_t dpc_interrupted = 0;

int dpc_buf_append(dpc_buf *b, const void *p, size_t n)
{
    if (b->len + n + 1 > b->cap) {
        size_t cap = b->cap ? b->cap : 4096;
        while (cap < b->len + n + 1)
            cap *= 2;
        char *d = realloc(b->data, cap);
        if (!d)
            return -1;
        b->data = d;
        b->cap = cap;
    }
    memcpy(b->data + b->len, p, n);
    b->len += n;
    b->data[b->len] = '\0';
    return 0;
}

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
