/* cmd_prefilter.c - `dappled prefilter SCENE.json -o FILE.dapple`: loads, builds
 * and prefilters a scene and writes the scene file farm nodes share. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "core/io/scenefile.h"
#include "cli.h"

static void usage(FILE *f)
{
    fprintf(f, "usage: dappled prefilter SCENE.json|default -o FILE.dapple [flags]\n\n"
               "  -o FILE          the prefiltered scene file to write\n"
               "  --id ID          scene id to record in the file (default: none)\n"
               "  --threads N      build threads (default: online cores)\n"
               "  --basis B --classify C --pf-method M --hc N --pf-samples K   as for `dappled render`\n");
}

int srv_cmd_prefilter(int argc, char **argv)
{
    const char *scene_path = NULL, *out = NULL, *id = "";
    int threads = (int)sysconf(_SC_NPROCESSORS_ONLN);
    const char *flags[8], *values[8];
    int nflags = 0;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
            usage(stdout);
            return 0;
        }
        if (a[0] != '-') {
            if (scene_path) {
                fprintf(stderr, "dappled prefilter: %s: unexpected argument\n", a);
                return 2;
            }
            scene_path = a;
            continue;
        }
        if (i + 1 >= argc) {
            fprintf(stderr, "dappled prefilter: %s: needs a value\n", a);
            return 2;
        }
        const char *v = argv[++i];
        if (!strcmp(a, "-o"))
            out = v;
        else if (!strcmp(a, "--id"))
            id = v;
        else if (!strcmp(a, "--threads")) {
            threads = atoi(v);
            if (threads < 1 || threads > 256) {
                fprintf(stderr, "dappled prefilter: threads: must be in 1..256\n");
                return 2;
            }
        } else if (nflags < 8) {
            flags[nflags] = a;
            values[nflags++] = v;
        } else {
            fprintf(stderr, "dappled prefilter: too many flags\n");
            return 2;
        }
    }
    if (!scene_path || !out) {
        usage(stderr);
        return 2;
    }
    if (strlen(id) > DP_SCENEFILE_ID_LEN) {
        fprintf(stderr, "dappled prefilter: id: at most %d characters\n", DP_SCENEFILE_ID_LEN);
        return 2;
    }
    dp_scene *s;
    int prepared, rc = srv_load_scene("prefilter", scene_path, &s, &prepared);
    if (rc)
        return rc;
    for (int i = 0; i < nflags && rc == 0; i++) {
        int r = srv_build_flag("prefilter", &s->prefilter, flags[i], values[i]);
        if (r == 0) {
            fprintf(stderr, "dappled prefilter: %s: unknown flag\n", flags[i]);
            rc = 2;
        } else if (r < 0) {
            rc = 2;
        }
    }
    dp_error err;
    if (rc == 0 && !prepared && dp_scene_prepare(s, threads, NULL, &err) != DP_OK) {
        fprintf(stderr, "dappled prefilter: %s\n", err.message);
        rc = 1;
    }
    if (rc == 0 && dp_scenefile_write(s, id, out, &err) != DP_OK) {
        fprintf(stderr, "dappled prefilter: %s\n", err.message);
        rc = 1;
    }
    if (rc == 0)
        printf("{\"triangles\":%u,\"bvh_nodes\":%u,\"build_seconds\":%.6f,\"prefilter_seconds\":%.6f,"
               "\"translucent_nodes\":%u,\"opaque_nodes\":%u,\"bytes\":%zu,\"file\":\"%s\"}\n",
               s->bvh.ntris, s->bvh.nnodes, s->info.build_seconds, s->info.prefilter_seconds,
               s->pf.translucent_nodes, s->pf.opaque_nodes, dp_scene_bytes(s), out);
    dp_scene_free(s);
    return rc;
}
