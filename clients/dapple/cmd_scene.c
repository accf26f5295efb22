/* cmd_scene.c - `dapple scenes` and `dapple scene add|show|rm|pull|push`: the
 * scene endpoints of API.md. A pushed scene file is verified here first (the
 * same reader the server uses), so a damaged file is refused before upload. */
#include <errno.h>
#include <getopt.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "core/dapple.h"
#include "dapple.h"

#define DPC_SCENE_POLL_S 0.2

static const char SCENES_HELP[] =
    "usage: dapple scenes [--json]\n"
    "The resident scenes: name, state, triangles, BVH nodes, resident MiB, effects, prefilter\n"
    "seconds and id. --json prints the server's {\"scenes\": [...]} instead.\n";

static const char SCENE_HELP[] =
    "usage: dapple scene add FILE.json [--wait] [--json]\n"
    "       dapple scene show ID [--json]\n"
    "       dapple scene rm ID\n"
    "       dapple scene pull ID -o FILE.dapple\n"
    "       dapple scene push FILE.dapple [--id ID] [--json]\n"
    "\n"
    "add   posts a scene description (API.md); prints its id and state. --wait polls until it is\n"
    "      ready (exit 0) or failed (exit 1, with the reason). Mesh paths are relative to the\n"
    "      server's --scene-root.\n"
    "show  one scene by id or name: state, sizes, bounds, effects, lights, prefilter, timings.\n"
    "rm    deletes a scene (renders already running on it finish first).\n"
    "pull  downloads a ready scene as a prefiltered scene file.\n"
    "push  installs a prefiltered scene file (from `pull` or `dappled prefilter`); the file is\n"
    "      verified here first and PUT under its content id (dp_scenefile_content_id: what the\n"
    "      server lists it under), or under --id.\n"
    "ID is a scene id or a unique name. Common options: dapple --help.\n";


/* Prints a JSON value as one pretty document on stdout. */
static void print_json(const cJSON *j)
{
    char *t = cJSON_Print(j);
    if (t) {
        puts(t);
        free(t);
    }
}

/* The effects array as "shadow,ao". */
static void join_strings(const cJSON *arr, char *out, size_t n)
{
    out[0] = '\0';
    const cJSON *e;
    cJSON_ArrayForEach(e, arr)
    {
        if (cJSON_IsString(e))
            snprintf(out + strlen(out), n - strlen(out), "%s%s", out[0] ? "," : "", e->valuestring);
    }
    if (!out[0])
        snprintf(out, n, "-");
}

int dpc_cmd_scenes(dpc_opts *o, int argc, char **argv)
{
    int pr = dpc_parse_opts(o, "scenes", SCENES_HELP, argc, argv, NULL, 0, "h", NULL, NULL);
    if (pr)
        return pr - 1;
    if (optind < argc)
        return dpc_usage_error("scenes", "takes no arguments ('%s')", argv[optind]);
    dpc_resp r;
    cJSON *j;
    int rc = dpc_request_json(o, "GET", "/v1/scenes", NULL, &j, &r);
    dpc_resp_free(&r);
    if (rc != DPC_EXIT_OK)
        return rc;
    const cJSON *list = cJSON_GetObjectItemCaseSensitive(j, "scenes");
    if (o->json) {
        print_json(j);
    } else if (!o->quiet) {
        printf("%-16s %-12s %10s %9s %8s %-10s %11s  %s\n", "NAME", "STATE", "TRIANGLES", "NODES", "MIB",
               "EFFECTS", "PREFILTER_S", "ID");
        const cJSON *s;
        cJSON_ArrayForEach(s, list)
        {
            char eff[64];
            join_strings(cJSON_GetObjectItemCaseSensitive(s, "effects"), eff, sizeof eff);
            const cJSON *pf = cJSON_GetObjectItemCaseSensitive(s, "prefilter");
            printf("%-16s %-12s %10.0f %9.0f %8.1f %-10s %11.3f  %.64s\n", dpc_json_str(s, "name")[0] ? dpc_json_str(s, "name") : "-",
                   dpc_json_str(s, "state"), dpc_json_num(s, "triangles"), dpc_json_num(s, "bvh_nodes"), dpc_json_num(s, "bytes") / 1048576.0, eff,
                   dpc_json_num(pf, "seconds"), dpc_json_str(s, "id"));
        }
    }
    cJSON_Delete(j);
    return DPC_EXIT_OK;
}

/* GET /v1/scenes/{id}: *out the summary. */
static int get_scene(const dpc_opts *o, const char *id, cJSON **out)
{
    char esc[512], path[640];
    if (dpc_escape(id, esc, sizeof esc) != 0)
        return dpc_usage_error("scene", "scene id too long");
    snprintf(path, sizeof path, "/v1/scenes/%s", esc);
    dpc_resp r;
    int rc = dpc_request_json(o, "GET", path, NULL, out, &r);
    dpc_resp_free(&r);
    return rc;
}

static void print_scene(const cJSON *s)
{
    char eff[64];
    join_strings(cJSON_GetObjectItemCaseSensitive(s, "effects"), eff, sizeof eff);
    printf("id          %s\nname        %s\nstate       %s\n", dpc_json_str(s, "id"), dpc_json_str(s, "name"), dpc_json_str(s, "state"));
    if (dpc_json_str(s, "error")[0])
        printf("error       %s\n", dpc_json_str(s, "error"));
    printf("triangles   %.0f\nbvh_nodes   %.0f\nbytes       %.0f (%.1f MiB)\neffects     %s\n", dpc_json_num(s, "triangles"),
           dpc_json_num(s, "bvh_nodes"), dpc_json_num(s, "bytes"), dpc_json_num(s, "bytes") / 1048576.0, eff);
    const cJSON *lights = cJSON_GetObjectItemCaseSensitive(s, "lights"), *l;
    int i = 0;
    cJSON_ArrayForEach(l, lights) printf("light %-5d %s\n", i++, dpc_json_str(l, "type"));
    const cJSON *b = cJSON_GetObjectItemCaseSensitive(s, "bounds");
    const cJSON *mn = cJSON_GetObjectItemCaseSensitive(b, "min"), *mx = cJSON_GetObjectItemCaseSensitive(b, "max");
    if (cJSON_GetArraySize(mn) == 3 && cJSON_GetArraySize(mx) == 3)
        printf("bounds      [%g, %g, %g] .. [%g, %g, %g]\n", cJSON_GetArrayItem(mn, 0)->valuedouble,
               cJSON_GetArrayItem(mn, 1)->valuedouble, cJSON_GetArrayItem(mn, 2)->valuedouble,
               cJSON_GetArrayItem(mx, 0)->valuedouble, cJSON_GetArrayItem(mx, 1)->valuedouble,
               cJSON_GetArrayItem(mx, 2)->valuedouble);
    const cJSON *pf = cJSON_GetObjectItemCaseSensitive(s, "prefilter");
    if (pf)
        printf("prefilter   %s, classify %s, %.3f s, %.0f translucent / %.0f opaque nodes\n", dpc_json_str(pf, "basis"),
               dpc_json_str(pf, "classify"), dpc_json_num(pf, "seconds"), dpc_json_num(pf, "translucent_nodes"), dpc_json_num(pf, "opaque_nodes"));
    printf("load_s      %.3f\nbuild_s     %.3f\n", dpc_json_num(s, "load_seconds"), dpc_json_num(s, "build_seconds"));
}

/* Sleeps s seconds, or less when SIGINT comes. */
static void nap(double s)
{
    struct timespec ts = {(time_t)s, (long)((s - (double)(time_t)s) * 1e9)};
    nanosleep(&ts, NULL);
}

static int on_add(int c, const char *arg, void *ud)
{
    (void)arg;
    if (c != 'w')
        return -1;
    *(int *)ud = 1;
    return 0;
}

static int scene_add(dpc_opts *o, int argc, char **argv)
{
    int wait = 0;
    static const struct option more[] = {{"wait", no_argument, NULL, 'w'}};
    int pr = dpc_parse_opts(o, "scene add", SCENE_HELP, argc, argv, more, 1, "h", on_add, &wait);
    if (pr)
        return pr - 1;
    if (argc - optind != 1)
        return dpc_usage_error("scene add", "takes one FILE.json");
    size_t len;
    char *text = dpc_read_file(argv[optind], &len);
    if (!text)
        return DPC_EXIT_REFUSED;
    dpc_resp r;
    int rc = dpc_request(o, "POST", "/v1/scenes", "application/json", text, len, NULL, 0, &r);
    free(text);
    cJSON *j = rc == DPC_EXIT_OK ? cJSON_ParseWithLength(r.body.data ? r.body.data : "", r.body.len) : NULL;
    dpc_resp_free(&r);
    if (rc != DPC_EXIT_OK)
        return rc;
    if (!j || !dpc_json_str(j, "id")[0]) {
        fprintf(stderr, "dapple: the server's answer has no scene id\n");
        cJSON_Delete(j);
        return DPC_EXIT_REFUSED;
    }
    char id[128];
    snprintf(id, sizeof id, "%s", dpc_json_str(j, "id"));
    int tty = isatty(STDERR_FILENO) && !o->quiet && !o->json;
    while (wait && strcmp(dpc_json_str(j, "state"), "ready") != 0 && strcmp(dpc_json_str(j, "state"), "failed") != 0) {
        if (tty)
            fprintf(stderr, "\r%.12s %-12s", id, dpc_json_str(j, "state"));
        nap(DPC_SCENE_POLL_S);
        if (dpc_interrupted) {
            if (tty)
                fputc('\n', stderr);
            fprintf(stderr, "dapple: interrupted; scene %s goes on loading on the server\n", id);
            cJSON_Delete(j);
            return DPC_EXIT_INTERRUPTED;
        }
        cJSON_Delete(j);
        rc = get_scene(o, id, &j);
        if (rc != DPC_EXIT_OK)
            return rc;
    }
    if (tty && wait)
        fprintf(stderr, "\r%30s\r", "");
    if (o->json)
        print_json(j);
    else if (!o->quiet)
        printf("%s %s%s%s\n", id, dpc_json_str(j, "state"), dpc_json_str(j, "name")[0] ? " " : "", dpc_json_str(j, "name"));
    if (!strcmp(dpc_json_str(j, "state"), "failed")) {
        fprintf(stderr, "dapple: scene %s failed: %s\n", id, dpc_json_str(j, "error"));
        rc = DPC_EXIT_REFUSED;
    }
    cJSON_Delete(j);
    return rc;
}

static int scene_show(dpc_opts *o, int argc, char **argv)
{
    int pr = dpc_parse_opts(o, "scene show", SCENE_HELP, argc, argv, NULL, 0, "h", NULL, NULL);
    if (pr)
        return pr - 1;
    if (argc - optind != 1)
        return dpc_usage_error("scene show", "takes one scene ID");
    cJSON *j;
    int rc = get_scene(o, argv[optind], &j);
    if (rc != DPC_EXIT_OK)
        return rc;
    if (o->json)
        print_json(j);
    else if (!o->quiet)
        print_scene(j);
    cJSON_Delete(j);
    return DPC_EXIT_OK;
}

static int scene_rm(dpc_opts *o, int argc, char **argv)
{
    int pr = dpc_parse_opts(o, "scene rm", SCENE_HELP, argc, argv, NULL, 0, "h", NULL, NULL);
    if (pr)
        return pr - 1;
    if (argc - optind != 1)
        return dpc_usage_error("scene rm", "takes one scene ID");
    char esc[512], path[640];
    if (dpc_escape(argv[optind], esc, sizeof esc) != 0)
        return dpc_usage_error("scene rm", "scene id too long");
    snprintf(path, sizeof path, "/v1/scenes/%s", esc);
    dpc_resp r;
    int rc = dpc_request(o, "DELETE", path, NULL, NULL, 0, NULL, 0, &r);
    dpc_resp_free(&r);
    if (rc == DPC_EXIT_OK && !o->quiet)
        printf("deleted %s\n", argv[optind]);
    return rc;
}

static int on_out(int c, const char *arg, void *ud)
{
    if (c != 'o')
        return -1;
    *(const char **)ud = arg;
    return 0;
}

static int scene_pull(dpc_opts *o, int argc, char **argv)
{
    const char *out = NULL;
    static const struct option more[] = {{"output-file", required_argument, NULL, 'o'}};
    int pr = dpc_parse_opts(o, "scene pull", SCENE_HELP, argc, argv, more, 1, "ho:", on_out, &out);
    if (pr)
        return pr - 1;
    if (argc - optind != 1)
        return dpc_usage_error("scene pull", "takes one scene ID");
    if (!out)
        return dpc_usage_error("scene pull", "-o FILE.dapple is required");
    char esc[512], path[640];
    if (dpc_escape(argv[optind], esc, sizeof esc) != 0)
        return dpc_usage_error("scene pull", "scene id too long");
    snprintf(path, sizeof path, "/v1/scenes/%s/prefiltered", esc);
    dpc_resp r;
    int rc = dpc_get_to_file(o, "scene pull", path, out, &r);
    if (rc == DPC_EXIT_OK && o->json)
        printf("{\"scene\":\"%s\",\"file\":\"%s\",\"bytes\":%zu}\n", esc, out, r.sink_bytes);
    else if (rc == DPC_EXIT_OK && !o->quiet)
        printf("wrote %s (%zu bytes)\n", out, r.sink_bytes);
    dpc_resp_free(&r);
    return rc;
}

static int on_id(int c, const char *arg, void *ud)
{
    if (c != 'i')
        return -1;
    *(const char **)ud = arg;
    return 0;
}

static int scene_push(dpc_opts *o, int argc, char **argv)
{
    const char *given_id = NULL;
    static const struct option more[] = {{"id", required_argument, NULL, 'i'}};
    int pr = dpc_parse_opts(o, "scene push", SCENE_HELP, argc, argv, more, 1, "h", on_id, &given_id);
    if (pr)
        return pr - 1;
    if (argc - optind != 1)
        return dpc_usage_error("scene push", "takes one FILE.dapple");
    const char *file = argv[optind];
    size_t len;
    char *data = dpc_read_file(file, &len);
    if (!data)
        return DPC_EXIT_REFUSED;
    char id[DP_SCENEFILE_ID_LEN + 1] = "";
    dp_error err;
    dp_error_clear(&err);
    dp_scene *s = dp_scenefile_decode(data, len, id, &err);
    if (!s) {
        fprintf(stderr, "dapple: %s is not a valid prefiltered scene file: %s\n", file, err.message);
        free(data);
        return DPC_EXIT_REFUSED;
    }
    dp_scene_release(s);
    /* The server lists a pushed file under the id re-derived from its content
     * (API.md: the id must match the content), not the one written in it. */
    if (dp_scenefile_content_id(data, len, id) != 0) {
        fprintf(stderr, "dapple: cannot hash %s (libcrypto failed)\n", file);
        free(data);
        return DPC_EXIT_REFUSED;
    }
    char esc[512], path[640];
    if (dpc_escape(given_id ? given_id : id, esc, sizeof esc) != 0) {
        free(data);
        return dpc_usage_error("scene push", "scene id too long");
    }
    snprintf(path, sizeof path, "/v1/scenes/%s/prefiltered", esc);
    dpc_resp r;
    int rc = dpc_request(o, "PUT", path, "application/octet-stream", data, len, NULL, 0, &r);
    free(data);
    if (rc == DPC_EXIT_OK) {
        /* The id the server lists it under is its answer's, not necessarily the URL's. */
        cJSON *j = r.body.data ? cJSON_ParseWithLength(r.body.data, r.body.len) : NULL;
        if (o->json)
            print_json(j);
        else if (!o->quiet)
            printf("%s %s (%s)\n", dpc_json_str(j, "id")[0] ? dpc_json_str(j, "id") : esc,
                   r.status == 201 ? "installed" : "already resident", file);
        cJSON_Delete(j);
    }
    dpc_resp_free(&r);
    return rc;
}

int dpc_cmd_scene(dpc_opts *o, int argc, char **argv)
{
    if (argc < 2 || !strcmp(argv[1], "--help") || !strcmp(argv[1], "-h") || !strcmp(argv[1], "help")) {
        if (argc < 2)
            return dpc_usage_error("scene", "which: add, show, rm, pull or push?");
        fputs(SCENE_HELP, stdout);
        return DPC_EXIT_OK;
    }
    const char *sub = argv[1];
    argc--, argv++;
    optind = 0;
    if (!strcmp(sub, "add"))
        return scene_add(o, argc, argv);
    if (!strcmp(sub, "show"))
        return scene_show(o, argc, argv);
    if (!strcmp(sub, "rm"))
        return scene_rm(o, argc, argv);
    if (!strcmp(sub, "pull"))
        return scene_pull(o, argc, argv);
    if (!strcmp(sub, "push"))
        return scene_push(o, argc, argv);
    return dpc_usage_error("scene", "unknown subcommand '%s' (add, show, rm, pull, push)", sub);
}
