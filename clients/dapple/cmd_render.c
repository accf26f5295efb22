/* cmd_render.c - `dapple render`: the flags become the JSON body of
 * POST /v1/renders with "async": true; the job is polled (GET /v1/jobs/{id}),
 * its progress drawn on a terminal, its image fetched (GET /v1/jobs/{id}/image)
 * byte for byte into the output file, and its statistics and plan printed.
 * SIGINT cancels the job on the server (DELETE /v1/jobs/{id}) before exiting. */
#include <errno.h>
#include <getopt.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <time.h>
#include <unistd.h>

#include "core/dapple.h"
#include "dapple.h"

#define DPC_POLL_S 0.1          /* between job polls: progress moves visibly, the server hardly notices */
#define DPC_DEFAULT_SIDE 256    /* width and height when not given (core's default too) */
#define DPC_BAR_WIDTH 30

static const char RENDER_HELP[] =
    "usage: dapple render --scene ID -o OUT.{png,exr,tiff,pfm} [flags]\n"
    "\n"
    "Renders on the server as an async job and writes the image the server sent, byte for byte.\n"
    "On a terminal, stderr shows a progress bar with the rate and the time left (not with\n"
    "--quiet, nor when stderr is not a terminal). Ctrl-C cancels the job on the server and exits 130.\n"
    "At the end the render statistics and plan are printed (--json: one JSON object on stdout).\n"
    "\n"
    "  --scene ID             scene id or name (required)\n"
    "  -o, --out FILE         output image; its extension picks the format unless --format\n"
    "  --format F             png, exr, tiff, pfm\n"
    "  --effect E             shadow | ao (default: the scene's first)\n"
    "  --mode M               prefiltered (default) | ordinary | auto (the server's pilot picks the mode\n"
    "                         with the lower predicted error in the time of the rays asked)\n"
    "  --output O             visibility (default) | shaded\n"
    "  --width W, --height H  image size (default 256 x 256)\n"
    "  --spp N                camera samples per pixel\n"
    "  --rays N               shadow or AO rays per camera sample\n"
    "  --target-rmse E        instead of --rays: the server picks mode and rays that reach RMSE E at least cost\n"
    "  --time-budget-ms T     instead of --rays: the least error within T ms of CPU time (pilot included)\n"
    "  --estimate-error       render two interleaved halves of the rays and report estimated_rmse\n"
    "  --seed S               random seed (same request, same seed: the same image)\n"
    "  --light N              which of the scene's lights\n"
    "  --ao-distance D        AO ray length\n"
    "  --camera-eye X,Y,Z  --camera-look-at X,Y,Z  --camera-up X,Y,Z  --camera-fov DEG\n"
    "  --tile X,Y,W,H         render only that window of the image\n"
    "  --force                allow an effect the scene does not declare\n"
    "  --nodes URL1,URL2,...  render the frame as tiles across these servers (not --server): a node\n"
    "                         lacking the scene gets the file of one that has it; a tile that fails or\n"
    "                         outlives --timeout is given to another node; the tiles are assembled\n"
    "                         (dapple assemble) into the image a single server would render\n"
    "  --tile-size N          with --nodes: square tiles of N pixels (default 64)\n"
    "  --in-flight N          with --nodes: tiles rendering at once on each node (default 2)\n"
    "Common options: dapple --help.\n";

enum {
    O_SCENE = 1, O_OUT, O_FORMAT, O_EFFECT, O_MODE, O_OUTPUT, O_WIDTH, O_HEIGHT, O_SPP, O_RAYS, O_SEED,
    O_LIGHT, O_AO, O_EYE, O_LOOK, O_UP, O_FOV, O_TILE, O_FORCE, O_TARGET, O_BUDGET, O_ESTIMATE, O_NODES,
    O_TILE_SIZE, O_IN_FLIGHT
};

typedef struct render_args {
    cJSON *body; /* the request being built */
    cJSON *camera;
    const char *out, *format, *scene;
    long width, height, tile[4];
    int has_tile;
    const char *nodes;         /* --nodes: comma-separated server URLs */
    long tile_size, in_flight; /* with --nodes */
} render_args;

/* The image format a name ("exr") or, with is_path, a path's extension names
 * (png, exr, tiff or tif, pfm; any case), as the server spells it; NULL if none. */
static const char *format_named(const char *s, int is_path)
{
    if (is_path) {
        const char *dot = strrchr(s, '.');
        if (!dot || strchr(dot, '/'))
            return NULL;
        s = dot + 1;
    }
    static const char *const names[][2] = {{"png", "png"}, {"exr", "exr"}, {"tiff", "tiff"}, {"tif", "tiff"},
                                           {"pfm", "pfm"}};
    for (size_t i = 0; i < sizeof names / sizeof names[0]; i++)
        if (strcasecmp(s, names[i][0]) == 0)
            return names[i][1];
    return NULL;
}

/* Parses "a,b,c" (n numbers) into v. Returns 0, or -1. */
static int parse_numbers(const char *s, double *v, int n)
{
    for (int i = 0; i < n; i++) {
        char *end;
        errno = 0;
        v[i] = strtod(s, &end);
        if (errno || end == s || !isfinite(v[i]))
            return -1;
        s = end;
        if (i < n - 1) {
            if (*s != ',')
                return -1;
            s++;
        }
    }
    return *s ? -1 : 0;
}

static cJSON *camera(render_args *a)
{
    if (!a->camera)
        a->camera = cJSON_AddObjectToObject(a->body, "camera");
    return a->camera;
}

static int add_long(render_args *a, const char *key, const char *arg, long *keep)
{
    long v;
    if (dpc_parse_long(arg, -2147483647L, 2147483647L, &v) != 0)
        return -1;
    if (keep)
        *keep = v;
    cJSON_DeleteItemFromObjectCaseSensitive(a->body, key);
    cJSON_AddNumberToObject(a->body, key, (double)v);
    return 0;
}

static void set_str(render_args *a, const char *key, const char *arg)
{
    cJSON_DeleteItemFromObjectCaseSensitive(a->body, key);
    cJSON_AddStringToObject(a->body, key, arg);
}

static int add_vec(render_args *a, const char *key, const char *arg)
{
    double v[3];
    if (parse_numbers(arg, v, 3) != 0)
        return -1;
    cJSON_DeleteItemFromObjectCaseSensitive(camera(a), key);
    cJSON_AddItemToObject(camera(a), key, cJSON_CreateDoubleArray(v, 3));
    return 0;
}

static int on_render_opt(int c, const char *arg, void *ud)
{
    render_args *a = ud;
    double d[4];
    int rc = 0;
    switch (c) {
    case 'o': /* fall through */
    case O_OUT: a->out = arg; break;
    case O_SCENE: a->scene = arg; break;
    case O_FORMAT: a->format = arg; break;
    case O_EFFECT: set_str(a, "effect", arg); break;
    case O_MODE: set_str(a, "mode", arg); break;
    case O_OUTPUT: set_str(a, "output", arg); break;
    case O_WIDTH: rc = add_long(a, "width", arg, &a->width); break;
    case O_HEIGHT: rc = add_long(a, "height", arg, &a->height); break;
    case O_SPP: rc = add_long(a, "spp", arg, NULL); break;
    case O_RAYS: rc = add_long(a, "rays", arg, NULL); break;
    case O_SEED: rc = add_long(a, "seed", arg, NULL); break;
    case O_LIGHT: rc = add_long(a, "light", arg, NULL); break;
    case O_AO:
        rc = parse_numbers(arg, d, 1);
        if (rc == 0)
            cJSON_AddNumberToObject(a->body, "ao_distance", d[0]);
        break;
    case O_EYE: rc = add_vec(a, "eye", arg); break;
    case O_LOOK: rc = add_vec(a, "look_at", arg); break;
    case O_UP: rc = add_vec(a, "up", arg); break;
    case O_FOV:
        rc = parse_numbers(arg, d, 1);
        if (rc == 0)
            cJSON_AddNumberToObject(camera(a), "fov_deg", d[0]);
        break;
    case O_TILE:
        rc = parse_numbers(arg, d, 4);
        for (int i = 0; rc == 0 && i < 4; i++) {
            if (d[i] != floor(d[i]) || fabs(d[i]) > 1e9)
                rc = -1;
            else
                a->tile[i] = (long)d[i];
        }
        a->has_tile = rc == 0;
        break;
    case O_FORCE: cJSON_AddBoolToObject(a->body, "force", 1); break;
    case O_TARGET: /* fall through */
    case O_BUDGET:
        rc = parse_numbers(arg, d, 1);
        if (rc == 0) {
            const char *key = c == O_TARGET ? "target_rmse" : "time_budget_ms";
            cJSON_DeleteItemFromObjectCaseSensitive(a->body, key);
            cJSON_AddNumberToObject(a->body, key, d[0]);
        }
        break;
    case O_ESTIMATE: cJSON_AddBoolToObject(a->body, "estimate_error", 1); break;
    case O_NODES: a->nodes = arg; break;
    case O_TILE_SIZE: rc = dpc_parse_long(arg, 8, 16384, &a->tile_size); break;
    case O_IN_FLIGHT: rc = dpc_parse_long(arg, 1, 64, &a->in_flight); break;
    default: return -1;
    }
    return rc;
}

/* Sleeps s seconds, or less when a signal comes. */
static void nap(double s)
{
    struct timespec ts = {(time_t)s, (long)((s - (double)(time_t)s) * 1e9)};
    nanosleep(&ts, NULL);
}

/* "1:05" / "2:03:04". */
static void fmt_duration(double s, char *out, size_t n)
{
    if (!isfinite(s) || s < 0 || s > 359999) {
        snprintf(out, n, "--:--");
        return;
    }
    long t = lround(s);
    if (t >= 3600)
        snprintf(out, n, "%ld:%02ld:%02ld", t / 3600, t / 60 % 60, t % 60);
    else
        snprintf(out, n, "%ld:%02ld", t / 60, t % 60);
}

/* One line of progress on stderr: bar, percent, pixel rate, time left. */
static void draw_bar(double p, double pixels, double elapsed, const char *state)
{
    int fill = (int)(p * DPC_BAR_WIDTH + 0.5);
    char bar[DPC_BAR_WIDTH + 1];
    for (int i = 0; i < DPC_BAR_WIDTH; i++)
        bar[i] = i < fill ? '#' : '-';
    bar[DPC_BAR_WIDTH] = '\0';
    char eta[32], rate[32];
    double r = elapsed > 0 ? p * pixels / elapsed : 0;
    if (r >= 1e6)
        snprintf(rate, sizeof rate, "%.2f Mpx/s", r / 1e6);
    else if (r >= 1e3)
        snprintf(rate, sizeof rate, "%.1f kpx/s", r / 1e3);
    else
        snprintf(rate, sizeof rate, "%.0f px/s", r);
    fmt_duration(p > 0 ? elapsed * (1 - p) / p : NAN, eta, sizeof eta);
    fprintf(stderr, "\r[%s] %3.0f%%  %-12s ETA %-8s %-9s", bar, 100 * p, rate, eta, state);
    fflush(stderr);
}


/* DELETE /v1/jobs/{job} after SIGINT, whatever the flag says. Returns DPC_EXIT_INTERRUPTED. */
static int cancel_job(const dpc_opts *o, const char *path, int tty)
{
    if (tty)
        fputc('\n', stderr);
    dpc_resp r;
    int rc = dpc_request(o, "DELETE", path, NULL, NULL, 0, NULL, 1, &r);
    cJSON *j = rc == DPC_EXIT_OK && r.body.data ? cJSON_ParseWithLength(r.body.data, r.body.len) : NULL;
    fprintf(stderr, "dapple: interrupted: job %s %s\n", path + strlen("/v1/jobs/"),
            rc != DPC_EXIT_OK ? "could not be cancelled" : j ? dpc_json_str(j, "state") : "cancelled");
    cJSON_Delete(j);
    dpc_resp_free(&r);
    return DPC_EXIT_INTERRUPTED;
}

/* The accuracy lines of an estimate_error or planned render's statistics (nothing otherwise). */
static void print_accuracy(const cJSON *stats)
{
    const cJSON *pl = cJSON_GetObjectItemCaseSensitive(cJSON_GetObjectItemCaseSensitive(stats, "plan"), "planner");
    if (cJSON_GetObjectItemCaseSensitive(stats, "estimated_rmse")) {
        printf("error: estimated rmse %.5g (noise, from the halves of each pixel's rays)",
               dpc_json_num(stats, "estimated_rmse"));
        if (pl)
            printf(", predicted rmse %.5g", dpc_json_num(pl, "predicted_rmse"));
        printf("; cpu %.3f s\n", dpc_json_num(stats, "cpu_seconds"));
    }
    if (pl)
        printf("planner: %s: %s at %.0f rays, predicted %.3f s CPU, pilot %.3f s CPU on %.0f px\n",
               dpc_json_str(pl, "goal"), dpc_json_str(pl, "mode"), dpc_json_num(pl, "rays"),
               dpc_json_num(pl, "predicted_cpu_seconds"), dpc_json_num(pl, "pilot_cpu_seconds"),
               dpc_json_num(pl, "pilot_pixels"));
}

/* Prints the end-of-render summary: human lines, or one JSON object with --json. */
static void print_summary(const dpc_opts *o, const char *job, const char *out, const char *format, size_t bytes,
                          const dpc_resp *img)
{
    cJSON *stats = img->stats ? cJSON_Parse(img->stats) : NULL;
    if (o->json) {
        cJSON *j = cJSON_CreateObject();
        cJSON_AddStringToObject(j, "job", job);
        cJSON_AddStringToObject(j, "file", out);
        cJSON_AddStringToObject(j, "format", format);
        cJSON_AddNumberToObject(j, "bytes", (double)bytes);
        cJSON_AddItemToObject(j, "stats", stats ? stats : cJSON_CreateNull());
        if (img->plan)
            cJSON_AddStringToObject(j, "plan", img->plan);
        else
            cJSON_AddNullToObject(j, "plan");
        char *t = cJSON_PrintUnformatted(j);
        if (t)
            puts(t);
        free(t);
        cJSON_Delete(j);
        return;
    }
    if (!o->quiet) {
        printf("wrote %s (%s, %zu bytes)\n", out, format, bytes);
        if (stats) {
            printf("render %.3f s: %.0f camera rays, %.0f shadow rays, %.0f AO rays, %.3g rays/s\n",
                   dpc_json_num(stats, "render_seconds"), dpc_json_num(stats, "camera_rays"), dpc_json_num(stats, "shadow_rays"),
                   dpc_json_num(stats, "ao_rays"), dpc_json_num(stats, "rays_per_second"));
            printf("node visits %.0f, triangle tests %.0f, stops at nodes %.0f\n", dpc_json_num(stats, "node_visits"),
                   dpc_json_num(stats, "triangle_tests"), dpc_json_num(stats, "terminated_at_nodes"));
        }
        print_accuracy(stats);
        if (img->plan)
            printf("plan: %s\n", img->plan);
    }
    cJSON_Delete(stats);
}

/* Polls the job to an end; rate and time left count from t0, the submission
 * (the job's own start is not in its status). Returns DPC_EXIT_OK once done, else an
 * exit status (message printed). */
static int follow_job(const dpc_opts *o, const char *path, double pixels, double t0, int tty)
{
    for (;;) {
        if (dpc_interrupted)
            return cancel_job(o, path, tty);
        dpc_resp r;
        cJSON *j;
        int rc = dpc_request_json(o, "GET", path, NULL, &j, &r);
        dpc_resp_free(&r);
        if (rc == DPC_EXIT_INTERRUPTED)
            return cancel_job(o, path, tty);
        if (rc != DPC_EXIT_OK)
            return rc;
        const char *state = dpc_json_str(j, "state");
        double p = dpc_json_num(j, "progress");
        if (tty)
            draw_bar(p, pixels, dp_now_seconds() - t0, state);
        if (!strcmp(state, "done")) {
            if (tty)
                fputc('\n', stderr);
            cJSON_Delete(j);
            return DPC_EXIT_OK;
        }
        if (!strcmp(state, "failed") || !strcmp(state, "cancelled")) {
            if (tty)
                fputc('\n', stderr);
            const cJSON *e = cJSON_GetObjectItemCaseSensitive(j, "error");
            fprintf(stderr, "dapple: job %s %s: %s %s\n", dpc_json_str(j, "job"), state, dpc_json_str(e, "code"), dpc_json_str(e, "message"));
            cJSON_Delete(j);
            return DPC_EXIT_REFUSED;
        }
        cJSON_Delete(j);
        nap(DPC_POLL_S);
    }
}

/* GET the job's image into out (through out.part). Returns an exit status; *bytes written. */
static int fetch_image(const dpc_opts *o, const char *job_path, const char *out, dpc_resp *r, size_t *bytes)
{
    char path[256];
    snprintf(path, sizeof path, "%s/image", job_path);
    int rc = dpc_get_to_file(o, "render", path, out, r);
    *bytes = r->sink_bytes;
    return rc;
}

int dpc_cmd_render(dpc_opts *o, int argc, char **argv)
{
    static const struct option more[] = {
        {"scene", required_argument, NULL, O_SCENE},   {"out", required_argument, NULL, O_OUT},
        {"format", required_argument, NULL, O_FORMAT}, {"effect", required_argument, NULL, O_EFFECT},
        {"mode", required_argument, NULL, O_MODE},     {"output", required_argument, NULL, O_OUTPUT},
        {"width", required_argument, NULL, O_WIDTH},   {"height", required_argument, NULL, O_HEIGHT},
        {"spp", required_argument, NULL, O_SPP},       {"rays", required_argument, NULL, O_RAYS},
        {"seed", required_argument, NULL, O_SEED},     {"light", required_argument, NULL, O_LIGHT},
        {"ao-distance", required_argument, NULL, O_AO}, {"camera-eye", required_argument, NULL, O_EYE},
        {"camera-look-at", required_argument, NULL, O_LOOK}, {"camera-up", required_argument, NULL, O_UP},
        {"camera-fov", required_argument, NULL, O_FOV}, {"tile", required_argument, NULL, O_TILE},
        {"force", no_argument, NULL, O_FORCE},         {"target-rmse", required_argument, NULL, O_TARGET},
        {"time-budget-ms", required_argument, NULL, O_BUDGET}, {"estimate-error", no_argument, NULL, O_ESTIMATE},
        {"nodes", required_argument, NULL, O_NODES},
        {"tile-size", required_argument, NULL, O_TILE_SIZE}, {"in-flight", required_argument, NULL, O_IN_FLIGHT},
    };
    render_args a = {.body = cJSON_CreateObject(), .width = DPC_DEFAULT_SIDE, .height = DPC_DEFAULT_SIDE,
                     .tile_size = 64, .in_flight = 2};
    if (!a.body)
        return DPC_EXIT_REFUSED;
    int pr = dpc_parse_opts(o, "render", RENDER_HELP, argc, argv, more, sizeof more / sizeof more[0], "ho:",
                            on_render_opt, &a);
    int rc = DPC_EXIT_OK;
    if (pr) {
        rc = pr - 1;
        goto done;
    }
    if (optind < argc) {
        rc = dpc_usage_error("render", "unexpected argument '%s'", argv[optind]);
        goto done;
    }
    if (!a.scene || !a.out) {
        rc = dpc_usage_error("render", "--scene ID and -o FILE are required");
        goto done;
    }
    const char *format = a.format ? format_named(a.format, 0) : format_named(a.out, 1);
    if (!format) {
        rc = dpc_usage_error("render", "cannot tell the format of '%s': use .png, .exr, .tiff or .pfm, or --format",
                             a.format ? a.format : a.out);
        goto done;
    }
    cJSON_AddStringToObject(a.body, "scene", a.scene);
    if (!cJSON_GetObjectItemCaseSensitive(a.body, "width"))
        cJSON_AddNumberToObject(a.body, "width", (double)a.width);
    if (!cJSON_GetObjectItemCaseSensitive(a.body, "height"))
        cJSON_AddNumberToObject(a.body, "height", (double)a.height);
    if (a.has_tile) {
        cJSON *t = cJSON_AddObjectToObject(a.body, "tile");
        cJSON_AddNumberToObject(t, "x", (double)a.tile[0]);
        cJSON_AddNumberToObject(t, "y", (double)a.tile[1]);
        cJSON_AddNumberToObject(t, "width", (double)a.tile[2]);
        cJSON_AddNumberToObject(t, "height", (double)a.tile[3]);
    }
    cJSON_AddStringToObject(a.body, "format", format);
    if (a.nodes) {
        const cJSON *mode = cJSON_GetObjectItemCaseSensitive(a.body, "mode");
        if (a.has_tile)
            rc = dpc_usage_error("render", "--nodes renders the whole frame: no --tile");
        else if (cJSON_GetObjectItemCaseSensitive(a.body, "target_rmse") ||
                 cJSON_GetObjectItemCaseSensitive(a.body, "time_budget_ms") ||
                 (cJSON_IsString(mode) && !strcmp(mode->valuestring, "auto")))
            /* each node's pilot would plan its own tiles: not the single-server image */
            rc = dpc_usage_error("render", "--nodes renders fixed rays and mode: no --target-rmse, --time-budget-ms or "
                                           "--mode auto (plan on one node, then render with its mode and rays)");
        else
            rc = dpc_render_nodes(o, a.nodes, a.body, a.scene, a.out, a.width, a.height, a.tile_size, a.in_flight);
        goto done;
    }
    cJSON_AddBoolToObject(a.body, "async", 1);

    int tty = !o->quiet && isatty(STDERR_FILENO);
    dpc_resp r;
    cJSON *ans;
    double t0 = dp_now_seconds();
    rc = dpc_request_json(o, "POST", "/v1/renders", a.body, &ans, &r);
    dpc_resp_free(&r);
    if (rc != DPC_EXIT_OK)
        goto done;
    char job[128], job_path[192];
    snprintf(job, sizeof job, "%s", dpc_json_str(ans, "job"));
    cJSON_Delete(ans);
    char esc[160];
    if (!job[0] || dpc_escape(job, esc, sizeof esc) != 0) {
        fprintf(stderr, "dapple: the server's answer names no job\n");
        rc = DPC_EXIT_REFUSED;
        goto done;
    }
    snprintf(job_path, sizeof job_path, "/v1/jobs/%s", esc);
    double pixels = a.has_tile ? (double)a.tile[2] * (double)a.tile[3] : (double)a.width * (double)a.height;
    rc = follow_job(o, job_path, pixels, t0, tty);
    if (rc != DPC_EXIT_OK)
        goto done;
    size_t bytes = 0;
    rc = fetch_image(o, job_path, a.out, &r, &bytes);
    if (rc == DPC_EXIT_OK)
        print_summary(o, job, a.out, format, bytes, &r);
    dpc_resp_free(&r);
done:
    cJSON_Delete(a.body);
    return rc;
}
