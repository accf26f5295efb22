/* cmd_nodes.c - `dapple render --nodes URL1,URL2,...`: one frame rendered as
 * tiles across several servers, put together by `dapple assemble`.
 *
 * First every node is made to hold the scene: a node that lacks it gets the
 * prefiltered file of the first node that has it (GET .../prefiltered, PUT
 * under its content id: no node prefilters again). Then the frame's tiles
 * (--tile-size square, row by row) go out as synchronous renders with a
 * "tile" window, at most --in-flight at once per node, all on one thread
 * (libcurl's multi interface). A tile that fails or outlives --timeout is
 * given to another node; a node that fails three tiles in a row is dropped.
 * Tiles come back as EXR (float pixels and their window in the metadata); a
 * tile is the same window of the full render with the same seed, bit for bit
 * (the renderer seeds each pixel from its own coordinates, API.md "tile"), so
 * the assembled frame is the single-node frame. */
#include <curl/curl.h>
#include <errno.h>
#include <limits.h>
#include <spawn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include "core/dapple.h"
#include "dapple.h"

#define DPC_MAX_NODES 32
#define DPC_NODE_STRIKES 3 /* tiles failed in a row before a node is dropped */

extern char **environ;

typedef struct node {
    char url[512];
    char scene[160]; /* the key the scene has there (escaped for a path) */
    int in_flight, strikes, dead, tiles;
} node;

typedef struct tile {
    long x, y, w, h;
    int state; /* 0 to do, 1 in flight, 2 done */
    int attempts;
    unsigned tried; /* nodes that failed it */
    char path[PATH_MAX];
} tile;

typedef struct xfer {
    CURL *h;
    int tile, node;
    FILE *f;
    struct curl_slist *hdrs;
    char *body;
    char err[CURL_ERROR_SIZE];
} xfer;

static size_t to_buf(char *p, size_t sz, size_t n, void *ud) { return dpc_buf_append(ud, p, sz * n) == 0 ? sz * n : 0; }

/* GET url into b without printing anything. Returns the status, 0 if no answer. */
static long quiet_get(const dpc_opts *o, const char *url, dpc_buf *b)
{
    CURL *h = curl_easy_init();
    if (!h)
        return 0;
    curl_easy_setopt(h, CURLOPT_URL, url);
    curl_easy_setopt(h, CURLOPT_NOSIGNAL, 1L);
    curl_easy_setopt(h, CURLOPT_CONNECTTIMEOUT, 5L);
    curl_easy_setopt(h, CURLOPT_TIMEOUT, o->timeout_s > 0 ? o->timeout_s : 0L);
    curl_easy_setopt(h, CURLOPT_WRITEFUNCTION, to_buf);
    curl_easy_setopt(h, CURLOPT_WRITEDATA, b);
    long st = 0;
    if (curl_easy_perform(h) == CURLE_OK)
        curl_easy_getinfo(h, CURLINFO_RESPONSE_CODE, &st);
    curl_easy_cleanup(h);
    return st;
}

/* 1 if the node lists the scene ready (waiting while it loads), 0 if not, -1 if unreachable. */
static int has_scene(const dpc_opts *o, const node *n, const char *esc)
{
    char url[DPC_MAX_URL];
    snprintf(url, sizeof url, "%s/v1/scenes/%s", n->url, esc);
    for (double t0 = dp_now_seconds();;) {
        dpc_buf b = {0};
        long st = quiet_get(o, url, &b);
        cJSON *j = st == 200 && b.data ? cJSON_Parse(b.data) : NULL;
        const char *state = j ? dpc_json_str(j, "state") : "";
        int r = st == 0 ? -1 : !strcmp(state, "ready") ? 1 : (!strcmp(state, "loading") || !strcmp(state, "prefiltering")) ? 2 : 0;
        cJSON_Delete(j);
        free(b.data);
        if (r != 2)
            return r;
        if (dpc_interrupted || (o->timeout_s > 0 && dp_now_seconds() - t0 > o->timeout_s))
            return 0;
        usleep(100000);
    }
}

/* Makes every live node hold the scene; a node that cannot is dropped. Returns 0, or -1 (none can). */
static int place_scene(const dpc_opts *o, node *nodes, int nn, const char *scene)
{
    char esc[160];
    if (dpc_escape(scene, esc, sizeof esc) != 0)
        return -1;
    int have[DPC_MAX_NODES], src = -1;
    for (int i = 0; i < nn; i++) {
        have[i] = has_scene(o, &nodes[i], esc);
        if (have[i] < 0) {
            fprintf(stderr, "dapple: node %s does not answer; rendering without it\n", nodes[i].url);
            nodes[i].dead = 1;
        }
        snprintf(nodes[i].scene, sizeof nodes[i].scene, "%s", scene);
        if (have[i] == 1 && src < 0)
            src = i;
    }
    if (src < 0) {
        fprintf(stderr, "dapple: no node holds scene %s ready\n", scene);
        return -1;
    }
    dpc_buf file = {0};
    char cid[DP_SCENEFILE_ID_LEN + 1] = "";
    for (int i = 0; i < nn; i++) {
        if (have[i] != 0)
            continue;
        if (!file.data) {
            char url[DPC_MAX_URL];
            snprintf(url, sizeof url, "%s/v1/scenes/%s/prefiltered", nodes[src].url, esc);
            if (quiet_get(o, url, &file) != 200 || dp_scenefile_content_id(file.data, file.len, cid) != 0) {
                fprintf(stderr, "dapple: cannot fetch scene %s's file from %s\n", scene, nodes[src].url);
                free(file.data);
                return -1;
            }
        }
        dpc_opts on = *o;
        on.server = nodes[i].url;
        char path[256];
        snprintf(path, sizeof path, "/v1/scenes/%s/prefiltered", cid);
        dpc_resp r;
        int rc = dpc_request(&on, "PUT", path, "application/octet-stream", file.data, file.len, NULL, 0, &r);
        dpc_resp_free(&r);
        if (rc != DPC_EXIT_OK) {
            fprintf(stderr, "dapple: node %s refused scene %s's file; rendering without it\n", nodes[i].url, scene);
            nodes[i].dead = 1;
        } else {
            snprintf(nodes[i].scene, sizeof nodes[i].scene, "%s", cid);
            if (!o->quiet)
                fprintf(stderr, "dapple: scene %s pushed from %s to %s\n", scene, nodes[src].url, nodes[i].url);
        }
    }
    free(file.data);
    return 0;
}

/* The node for tile t: live, with room, not one that failed it if any other is left. -1 if none now. */
static int pick_node(node *nodes, int nn, const tile *t, long in_flight)
{
    int best = -1;
    for (int pass = 0; pass < 2 && best < 0; pass++)
        for (int i = 0; i < nn; i++) {
            if (nodes[i].dead || nodes[i].in_flight >= in_flight || (pass == 0 && (t->tried & (1u << i))))
                continue;
            if (best < 0 || nodes[i].in_flight < nodes[best].in_flight)
                best = i;
        }
    return best;
}

/* Starts tile ti on node ni. Returns 0, or -1. */
static int start_tile(CURLM *m, const dpc_opts *o, const cJSON *base, node *nodes, tile *tiles, int ti, int ni,
                      xfer *x)
{
    tile *t = &tiles[ti];
    cJSON *b = cJSON_Duplicate(base, 1);
    if (!b)
        return -1;
    cJSON_DeleteItemFromObjectCaseSensitive(b, "scene");
    cJSON_AddStringToObject(b, "scene", nodes[ni].scene);
    cJSON *tw = cJSON_AddObjectToObject(b, "tile");
    cJSON_AddNumberToObject(tw, "x", (double)t->x);
    cJSON_AddNumberToObject(tw, "y", (double)t->y);
    cJSON_AddNumberToObject(tw, "width", (double)t->w);
    cJSON_AddNumberToObject(tw, "height", (double)t->h);
    memset(x, 0, sizeof *x);
    x->body = cJSON_PrintUnformatted(b);
    cJSON_Delete(b);
    x->f = fopen(t->path, "wb");
    x->h = curl_easy_init();
    if (!x->body || !x->f || !x->h)
        return -1;
    char url[DPC_MAX_URL], auth[600];
    snprintf(url, sizeof url, "%s/v1/renders", nodes[ni].url);
    x->hdrs = curl_slist_append(NULL, "Content-Type: application/json");
    if (o->token) {
        snprintf(auth, sizeof auth, "Authorization: Bearer %s", o->token);
        x->hdrs = curl_slist_append(x->hdrs, auth);
    }
    curl_easy_setopt(x->h, CURLOPT_URL, url);
    curl_easy_setopt(x->h, CURLOPT_NOSIGNAL, 1L);
    curl_easy_setopt(x->h, CURLOPT_HTTPHEADER, x->hdrs);
    curl_easy_setopt(x->h, CURLOPT_POSTFIELDS, x->body);
    curl_easy_setopt(x->h, CURLOPT_CONNECTTIMEOUT, 5L);
    curl_easy_setopt(x->h, CURLOPT_TIMEOUT, o->timeout_s > 0 ? o->timeout_s : 0L);
    curl_easy_setopt(x->h, CURLOPT_WRITEDATA, x->f);
    curl_easy_setopt(x->h, CURLOPT_ERRORBUFFER, x->err);
    curl_easy_setopt(x->h, CURLOPT_PRIVATE, x);
    x->tile = ti;
    x->node = ni;
    if (curl_multi_add_handle(m, x->h) != CURLM_OK)
        return -1;
    t->state = 1;
    t->attempts++;
    nodes[ni].in_flight++;
    return 0;
}

static void end_xfer(CURLM *m, xfer *x)
{
    if (x->h) {
        curl_multi_remove_handle(m, x->h);
        curl_easy_cleanup(x->h);
    }
    if (x->f)
        fclose(x->f);
    curl_slist_free_all(x->hdrs);
    free(x->body);
    memset(x, 0, sizeof *x);
}

/* Runs dapple assemble on the tiles into out. Returns an exit status. */
static int assemble(const char *out, tile *tiles, long nt)
{
    char helper[PATH_MAX + 32];
    if (dpc_helper_path(helper, sizeof helper) != 0)
        return DPC_EXIT_REFUSED;
    char **av = calloc((size_t)nt + 6, sizeof *av);
    if (!av)
        return DPC_EXIT_REFUSED;
    int k = 0;
    av[k++] = "dapple-compare";
    av[k++] = "assemble";
    av[k++] = "--quiet";
    av[k++] = "-o";
    av[k++] = (char *)out;
    for (long i = 0; i < nt; i++)
        av[k++] = tiles[i].path;
    av[k] = NULL;
    pid_t pid;
    int st = 0, rc = posix_spawn(&pid, helper, NULL, NULL, av, environ);
    free(av);
    if (rc != 0) {
        fprintf(stderr, "dapple: cannot start %s: %s\n", helper, strerror(rc));
        return DPC_EXIT_REFUSED;
    }
    while (waitpid(pid, &st, 0) < 0 && errno == EINTR)
        ;
    return WIFEXITED(st) && WEXITSTATUS(st) == 0 ? DPC_EXIT_OK : DPC_EXIT_REFUSED;
}

int dpc_render_nodes(const dpc_opts *o, const char *list, cJSON *body, const char *scene, const char *out,
                     long width, long height, long tile_size, long in_flight)
{
    node nodes[DPC_MAX_NODES];
    int nn = 0;
    for (const char *p = list; *p && nn < DPC_MAX_NODES;) {
        size_t n = strcspn(p, ",");
        if (n > 0 && n < sizeof nodes[0].url) {
            memset(&nodes[nn], 0, sizeof nodes[nn]);
            snprintf(nodes[nn].url, sizeof nodes[nn].url, "%.*s", (int)n, p);
            size_t l = strlen(nodes[nn].url);
            while (l > 0 && nodes[nn].url[l - 1] == '/')
                nodes[nn].url[--l] = '\0';
            nn++;
        }
        p += n + (p[n] == ',');
    }
    if (nn == 0)
        return dpc_usage_error("render", "--nodes needs at least one URL");
    if (place_scene(o, nodes, nn, scene) != 0)
        return DPC_EXIT_REFUSED;
    long tx = (width + tile_size - 1) / tile_size, ty = (height + tile_size - 1) / tile_size, nt = tx * ty;
    char dir[] = "/tmp/dapple-tiles-XXXXXX";
    tile *tiles = calloc((size_t)nt, sizeof *tiles);
    xfer *xs = calloc((size_t)nn * (size_t)in_flight, sizeof *xs);
    if (!tiles || !xs || !mkdtemp(dir)) {
        free(tiles);
        free(xs);
        fprintf(stderr, "dapple: cannot set up %ld tiles: %s\n", nt, strerror(errno));
        return DPC_EXIT_REFUSED;
    }
    for (long i = 0; i < nt; i++) {
        tile *t = &tiles[i];
        t->x = (i % tx) * tile_size;
        t->y = (i / tx) * tile_size;
        t->w = t->x + tile_size <= width ? tile_size : width - t->x;
        t->h = t->y + tile_size <= height ? tile_size : height - t->y;
        snprintf(t->path, sizeof t->path, "%s/tile-%06ld.exr", dir, i);
    }
    cJSON_DeleteItemFromObjectCaseSensitive(body, "format");
    cJSON_AddStringToObject(body, "format", "exr");
    CURLM *m = curl_multi_init();
    int tty = !o->quiet && isatty(STDERR_FILENO), rc = DPC_EXIT_OK;
    long done = 0, retries = 0;
    const int max_attempts = 2 * nn + 2;
    double t0 = dp_now_seconds();
    while (done < nt && rc == DPC_EXIT_OK) {
        if (dpc_interrupted) {
            rc = DPC_EXIT_INTERRUPTED;
            break;
        }
        int alive = 0;
        for (int i = 0; i < nn; i++)
            alive += !nodes[i].dead;
        if (!alive) {
            fprintf(stderr, "\ndapple: every node failed; %ld of %ld tiles done\n", done, nt);
            rc = DPC_EXIT_UNREACHABLE;
            break;
        }
        for (long i = 0; i < nt; i++) {
            if (tiles[i].state != 0)
                continue;
            if (tiles[i].attempts >= max_attempts) {
                fprintf(stderr, "\ndapple: tile %ld,%ld failed %d times\n", tiles[i].x, tiles[i].y, tiles[i].attempts);
                rc = DPC_EXIT_REFUSED;
                break;
            }
            int ni = pick_node(nodes, nn, &tiles[i], in_flight);
            if (ni < 0)
                break;
            xfer *x = NULL;
            for (long k = 0; k < nn * in_flight && !x; k++)
                if (!xs[k].h)
                    x = &xs[k];
            if (!x || start_tile(m, o, body, nodes, tiles, (int)i, ni, x) != 0) {
                if (x)
                    end_xfer(m, x);
                rc = DPC_EXIT_REFUSED;
                break;
            }
        }
        int running;
        curl_multi_perform(m, &running);
        curl_multi_poll(m, NULL, 0, 100, NULL);
        curl_multi_perform(m, &running);
        CURLMsg *msg;
        int left;
        while ((msg = curl_multi_info_read(m, &left))) {
            if (msg->msg != CURLMSG_DONE)
                continue;
            xfer *x;
            curl_easy_getinfo(msg->easy_handle, CURLINFO_PRIVATE, (char **)&x);
            long st = 0;
            curl_easy_getinfo(x->h, CURLINFO_RESPONSE_CODE, &st);
            int okay = msg->data.result == CURLE_OK && st == 200;
            tile *t = &tiles[x->tile];
            node *n = &nodes[x->node];
            n->in_flight--;
            if (okay) {
                t->state = 2;
                n->strikes = 0;
                n->tiles++;
                done++;
            } else {
                t->state = 0;
                t->tried |= 1u << x->node;
                retries++;
                if (++n->strikes >= DPC_NODE_STRIKES && !n->dead) {
                    n->dead = 1;
                    fprintf(stderr, "%sdapple: node %s dropped after %d failed tiles (%s)\n", tty ? "\n" : "",
                            n->url, n->strikes, msg->data.result != CURLE_OK ? x->err : "HTTP error");
                }
            }
            end_xfer(m, x);
        }
        if (tty) {
            fprintf(stderr, "\r[tiles %ld/%ld] %3.0f%%  %.1f s  retries %ld", done, nt, 100.0 * done / nt,
                    dp_now_seconds() - t0, retries);
            fflush(stderr);
        }
    }
    for (long k = 0; k < nn * in_flight; k++)
        if (xs[k].h)
            end_xfer(m, &xs[k]);
    curl_multi_cleanup(m);
    if (tty)
        fputc('\n', stderr);
    if (rc == DPC_EXIT_OK)
        rc = assemble(out, tiles, nt);
    if (rc == DPC_EXIT_OK && o->json) {
        printf("{\"file\":\"%s\",\"width\":%ld,\"height\":%ld,\"tiles\":%ld,\"retries\":%ld,\"seconds\":%.3f,\"nodes\":[",
               out, width, height, nt, retries, dp_now_seconds() - t0);
        for (int i = 0; i < nn; i++)
            printf("%s{\"url\":\"%s\",\"tiles\":%d,\"dropped\":%s}", i ? "," : "", nodes[i].url, nodes[i].tiles,
                   nodes[i].dead ? "true" : "false");
        printf("]}\n");
    } else if (rc == DPC_EXIT_OK && !o->quiet) {
        printf("wrote %s (%ldx%ld, %ld tiles on %d nodes, %ld retried, %.2f s)\n", out, width, height, nt, nn, retries,
               dp_now_seconds() - t0);
    }
    for (long i = 0; i < nt; i++)
        unlink(tiles[i].path);
    rmdir(dir);
    free(tiles);
    free(xs);
    return rc;
}
