/* cmd_prefilter.c - `dappled prefilter SCENE.json -o FILE.dapple`: loads, builds
 * and prefilters a scene and writes the scene file farm nodes share. */
#include <getopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "api/api.h"
#include "core/dapple.h"
#include "cli.h"

/* Prints the flags of `dappled prefilter` to f. */
static void usage(FILE *f)
{
    fprintf(f, "usage: dappled prefilter SCENE.json|default -o FILE.dapple [flags]\n\n"
               "  -o FILE          the prefiltered scene file to write\n"
               "  --id ID          scene id to record in the file (default: none)\n"
               "  --threads N      build threads (default: online cores)\n"
               "  --basis B --classify C --pf-method M --hc N --pf-samples K   as for `dappled render`\n");
}

/* The prefilter build flags, as srv_build_flag names them. */
static const char *const BUILD_FLAGS[] = {"--basis", "--classify", "--pf-method", "--hc", "--pf-samples"};
#define NBUILD ((int)(sizeof BUILD_FLAGS / sizeof BUILD_FLAGS[0]))

int srv_cmd_prefilter(int argc, char **argv)
{
    enum { O_ID = NBUILD, O_THREADS };
    static const struct option opts[] = {
        {"basis", required_argument, NULL, 0},   {"classify", required_argument, NULL, 1},
        {"pf-method", required_argument, NULL, 2}, {"hc", required_argument, NULL, 3},
        {"pf-samples", required_argument, NULL, 4}, {"id", required_argument, NULL, O_ID},
        {"threads", required_argument, NULL, O_THREADS}, {"help", no_argument, NULL, 'h'},
        {NULL, 0, NULL, 0},
    };
    const char *scene_path = NULL, *out = NULL, *id = "";
    const char *build[NBUILD] = {NULL};
    int threads = (int)sysconf(_SC_NPROCESSORS_ONLN);
    opterr = 0;
    int c;
    while ((c = getopt_long(argc, argv, ":ho:", opts, NULL)) != -1) {
        if (c == 'h') {
            usage(stdout);
            return 0;
        } else if (c == 'o') {
            out = optarg;
        } else if (c == O_ID) {
            id = optarg;
        } else if (c == O_THREADS) {
            char *end;
            long t = strtol(optarg, &end, 10);
            if (end == optarg || *end || t < 1 || t > 256) {
                fprintf(stderr, "dappled prefilter: threads: must be in 1..256\n");
                return 2;
            }
            threads = (int)t;
        } else if (c >= 0 && c < NBUILD) {
            build[c] = optarg;
        } else {
            return srv_opt_fail("prefilter", c, argv);
        }
    }
    if (optind < argc)
        scene_path = argv[optind++];
    if (optind < argc) {
        fprintf(stderr, "dappled prefilter: %s: unexpected argument\n", argv[optind]);
        return 2;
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
    for (int i = 0; i < NBUILD && rc == 0; i++)
        if (build[i] && srv_build_flag("prefilter", dp_scene_prefilter_settings(s), BUILD_FLAGS[i], build[i]) < 0)
            rc = 2;
    dp_error err;
    if (rc == 0 && !prepared && dp_scene_prepare(s, threads, NULL, &err) != DP_OK) {
        fprintf(stderr, "dappled prefilter: %s\n", err.message);
        rc = 1;
    }
    if (rc == 0 && dp_scenefile_write(s, id, out, &err) != DP_OK) {
        fprintf(stderr, "dappled prefilter: %s\n", err.message);
        rc = 1;
    }
    if (rc == 0) {
        dp_scene_stats ss;
        dp_scene_get_stats(s, &ss);
        cJSON *o = cJSON_CreateObject();
        cJSON_AddNumberToObject(o, "triangles", ss.bvh_triangles);
        cJSON_AddNumberToObject(o, "bvh_nodes", ss.bvh_nodes);
        cJSON_AddNumberToObject(o, "build_seconds", api_json_fixed(ss.prepare.build_seconds, 6));
        cJSON_AddNumberToObject(o, "prefilter_seconds", api_json_fixed(ss.prepare.prefilter_seconds, 6));
        cJSON_AddNumberToObject(o, "translucent_nodes", ss.pf_translucent_nodes);
        cJSON_AddNumberToObject(o, "opaque_nodes", ss.pf_opaque_nodes);
        cJSON_AddNumberToObject(o, "bytes", (double)dp_scene_bytes(s));
        cJSON_AddStringToObject(o, "file", out);
        char *text = o ? cJSON_PrintUnformatted(o) : NULL;
        cJSON_Delete(o);
        if (text)
            printf("%s\n", text);
        else
            fprintf(stderr, "dappled prefilter: out of memory\n");
        rc = text ? 0 : 1;
        free(text);
    }
    dp_scene_release(s);
    return rc;
}
