/* peer.c - `dappled serve --peer URL`: before building a scene, ask the farm's
 * other daemons for its prefiltered file (GET /v1/scenes/{id}/prefiltered, the
 * route they already serve), in the order the peers were given. A peer is
 * asked with a short connect timeout and a bound on the whole transfer
 * (--peer-timeout) and on its size (--max-file-bytes, as for a PUT); what comes
 * is verified as any scene file is (core's dp_scenefile_decode) and must name
 * this scene's id in its header, else the next peer is asked and, last, the
 * scene is built. Peers only answer for scenes they hold ready, and never ask
 * their own peers on another's behalf, so a ring of peers cannot loop. The
 * one file in dappled that speaks HTTP as a client (libcurl). */
#include <curl/curl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/dapple.h"
#include "srv.h"

#define SRV_PEER_CONNECT_TIMEOUT_MS 2000L

typedef struct peer_buf {
    unsigned char *data;
    size_t len, cap, max;
    int too_large;
} peer_buf;

static size_t on_data(char *p, size_t sz, size_t n, void *arg)
{
    peer_buf *b = arg;
    size_t k = sz * n;
    if (k > b->max - b->len) {
        b->too_large = 1;
        return 0; /* aborts the transfer */
    }
    if (b->len + k > b->cap) {
        size_t cap = b->cap ? b->cap : 1 << 20;
        while (cap < b->len + k)
            cap *= 2;
        if (cap > b->max)
            cap = b->max;
        unsigned char *nd = realloc(b->data, cap);
        if (!nd)
            return 0;
        b->data = nd;
        b->cap = cap;
    }
    memcpy(b->data + b->len, p, k);
    b->len += k;
    return k;
}

int srv_peer_init(void) { return curl_global_init(CURL_GLOBAL_DEFAULT) == CURLE_OK ? 0 : -1; }

void srv_peer_cleanup(void) { curl_global_cleanup(); }

/* GETs url into b. Returns the HTTP status (0: no answer), why filled when not 200. */
static long fetch(const srv *s, const char *url, peer_buf *b, char *why, size_t nwhy)
{
    CURL *c = curl_easy_init();
    if (!c) {
        snprintf(why, nwhy, "out of memory");
        return 0;
    }
    char errbuf[CURL_ERROR_SIZE] = "";
    curl_easy_setopt(c, CURLOPT_URL, url);
    curl_easy_setopt(c, CURLOPT_NOSIGNAL, 1L);
    curl_easy_setopt(c, CURLOPT_CONNECTTIMEOUT_MS, SRV_PEER_CONNECT_TIMEOUT_MS);
    curl_easy_setopt(c, CURLOPT_TIMEOUT_MS, (long)(s->cfg.peer_timeout_s * 1000));
    curl_easy_setopt(c, CURLOPT_MAXFILESIZE_LARGE, (curl_off_t)b->max);
    curl_easy_setopt(c, CURLOPT_PROTOCOLS_STR, "http,https");
    curl_easy_setopt(c, CURLOPT_WRITEFUNCTION, on_data);
    curl_easy_setopt(c, CURLOPT_WRITEDATA, b);
    curl_easy_setopt(c, CURLOPT_ERRORBUFFER, errbuf);
    curl_easy_setopt(c, CURLOPT_USERAGENT, "dappled/" DAPPLE_VERSION " (peer)");
    CURLcode rc = curl_easy_perform(c);
    long status = 0;
    curl_easy_getinfo(c, CURLINFO_RESPONSE_CODE, &status);
    curl_easy_cleanup(c);
    if (b->too_large || rc == CURLE_FILESIZE_EXCEEDED)
        snprintf(why, nwhy, "the file is larger than --max-file-bytes (%zu)", b->max);
    else if (rc != CURLE_OK)
        snprintf(why, nwhy, "%s", errbuf[0] ? errbuf : curl_easy_strerror(rc));
    else if (status != 200)
        snprintf(why, nwhy, "HTTP %ld", status);
    return rc == CURLE_OK ? status : 0;
}

dp_scene *srv_peer_get(srv *s, const char *id, unsigned char **bytes, size_t *len)
{
    *bytes = NULL;
    *len = 0;
    for (int i = 0; i < s->cfg.npeers; i++) {
        char url[1024], why[256] = "";
        const char *base = s->cfg.peers[i];
        size_t bl = strlen(base);
        while (bl > 0 && base[bl - 1] == '/')
            bl--;
        if (snprintf(url, sizeof url, "%.*s/v1/scenes/%s/prefiltered", (int)bl, base, id) >= (int)sizeof url)
            continue;
        peer_buf b = {NULL, 0, 0, s->cfg.max_file_bytes, 0};
        double t0 = dp_now_seconds();
        long status = fetch(s, url, &b, why, sizeof why);
        dp_scene *sc = NULL;
        if (status == 200) {
            dp_error err;
            dp_error_clear(&err);
            char fid[DP_SCENEFILE_ID_LEN + 1];
            sc = dp_scenefile_decode(b.data, b.len, fid, &err);
            if (!sc)
                snprintf(why, sizeof why, "%s", err.message);
            else if (strcmp(fid, id) != 0) {
                snprintf(why, sizeof why, "the file holds scene %.64s", fid);
                dp_scene_release(sc);
                sc = NULL;
            }
        }
        cJSON *extra = cJSON_CreateObject();
        cJSON_AddStringToObject(extra, "scene", id);
        cJSON_AddStringToObject(extra, "peer", base);
        cJSON_AddNumberToObject(extra, "seconds", api_json_fixed(dp_now_seconds() - t0, 3));
        if (sc) {
            cJSON_AddNumberToObject(extra, "bytes", (double)b.len);
            srv_log("info", extra, "scene fetched from a peer");
            *bytes = b.data;
            *len = b.len;
            return sc;
        }
        /* a peer without the scene is the common case: not a warning */
        srv_log(status == 404 ? "info" : "warn", extra, "peer did not provide the scene: %s", why);
        free(b.data);
    }
    return NULL;
}
