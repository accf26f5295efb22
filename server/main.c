/* main.c - dappled: dispatches to the subcommands. */
#include <stdio.h>
#include <string.h>

#include "server/cli/cli.h"

#ifndef DAPPLE_VERSION
#define DAPPLE_VERSION "0.1.0"
#endif

static void usage(FILE *f)
{
    fprintf(f, "dappled %s - prefiltered occlusion render server\n\n"
               "usage:\n"
               "  dappled serve [--listen HOST:PORT] [--scene-root DIR] [--workers N] [--scene FILE.json]... [flags]\n"
               "                                                                       the HTTP/JSON render server\n"
               "  dappled render SCENE.json|FILE.dapple|default -o OUT.{png,exr,tiff,pfm} [flags]   render locally\n"
               "  dappled prefilter SCENE.json|default -o FILE.dapple [flags]           write the prefiltered scene file\n"
               "  dappled version\n\n"
               "run `dappled serve --help` or `dappled render --help` for their flags\n",
            DAPPLE_VERSION);
}

int main(int argc, char **argv)
{
    if (argc < 2) {
        usage(stderr);
        return 2;
    }
    if (strcmp(argv[1], "serve") == 0)
        return srv_cmd_serve(argc - 1, argv + 1);
    if (strcmp(argv[1], "render") == 0)
        return srv_cmd_render(argc - 1, argv + 1);
    if (strcmp(argv[1], "prefilter") == 0)
        return srv_cmd_prefilter(argc - 1, argv + 1);
    if (strcmp(argv[1], "version") == 0 || strcmp(argv[1], "--version") == 0) {
        printf("dappled %s\n", DAPPLE_VERSION);
        return 0;
    }
    if (strcmp(argv[1], "--help") == 0 || strcmp(argv[1], "-h") == 0 || strcmp(argv[1], "help") == 0) {
        usage(stdout);
        return 0;
    }
    fprintf(stderr, "dappled: unknown command \"%s\"\n", argv[1]);
    usage(stderr);
    return 2;
}
