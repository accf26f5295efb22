/* http.c - the client's one way to talk to dappled: a libcurl easy handle per
 * request, a bearer token when given, the body's Content-Type always said
 * (application/json for JSON, application/octet-stream for scene files), and
 * the API's error body turned into a message and an exit status. */
#include <curl/curl.h>
#include <errno.h>
#include <stdio.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include "dapple.h"

#define DPC_CONNECT_TIMEOUT_S 10L

typedef struct xfer {
    dpc_resp *r;
    FILE *sink;
    int sink_failed;
    int ignore_interrupt;
} xfer;

int dpc_http_init(void) { return curl_global_init(CURL_GLOBAL_DEFAULT) == CURLE_OK ? 0 : -1; }

void dpc_http_cleanup(void) { curl_global_cleanup(); }

void dpc_resp_free(dpc_resp *r)
{
    free(r->body.data);
    free(r->stats);
    free(r->plan);
    free(r->location);
    memset(r, 0, sizeof *r);
}

int dpc_escape(const char *s, char *out, size_t n)
{
    static const char hex[] = "0123456789ABCDEF";
    size_t k = 0;
    for (; *s; s++) {
        unsigned char c = (unsigned char)*s;
        int plain = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '-' ||
                    c == '_' || c == '.' || c == '~';
        if (k + (plain ? 1 : 3) >= n)
            return -1;
        if (plain) {
            out[k++] = (char)c;
        } else {
            out[k++] = '%';
            out[k++] = hex[c >> 4];
            out[k++] = hex[c & 15];
        }
    }
    out[k] = '\0';
    return 0;
}

/* A 2xx body goes to the sink (when there is one); every other body to memory,
 * where dpc_print_server_error reads it. */
static size_t on_body(char *p, size_t size, size_t n, void *ud)
{
    xfer *x = ud;
    size_t bytes = size * n;
    if (x->sink && x->r->status >= 200 && x->r->status < 300) {
        if (fwrite(p, 1, bytes, x->sink) != bytes) {
            x->sink_failed = 1;
            return 0;
        }
        x->r->sink_bytes += bytes;
        return bytes;
    }
    return dpc_buf_append(&x->r->body, p, bytes) == 0 ? bytes : 0;
}

/* Copies value of header line "Name: value\r\n" into *dst when the name matches. */
static void keep_header(const char *line, size_t n, const char *name, char **dst)
{
    size_t nl = strlen(name);
    if (n <= nl + 1 || strncasecmp(line, name, nl) != 0 || line[nl] != ':')
        return;
    const char *v = line + nl + 1;
    const char *end = line + n;
    while (v < end && (*v == ' ' || *v == '\t'))
        v++;
    while (end > v && (end[-1] == '\r' || end[-1] == '\n' || end[-1] == ' '))
        end--;
    free(*dst);
    *dst = strndup(v, (size_t)(end - v));
}

static size_t on_header(char *p, size_t size, size_t n, void *ud)
{
    xfer *x = ud;
    size_t bytes = size * n;
    if (bytes > 5 && strncmp(p, "HTTP/", 5) == 0) {
        /* A new status line (after a 100 Continue, say): the status it names. */
        const char *sp = memchr(p, ' ', bytes);
        x->r->status = sp ? strtol(sp + 1, NULL, 10) : 0;
    }
    keep_header(p, bytes, "X-Dapple-Stats", &x->r->stats);
    keep_header(p, bytes, "X-Dapple-Plan", &x->r->plan);
    keep_header(p, bytes, "Location", &x->r->location);
    return bytes;
}

static int on_progress(void *ud, curl_off_t dt, curl_off_t dn, curl_off_t ut, curl_off_t un)
{
    (void)dt, (void)dn, (void)ut, (void)un;
    const xfer *x = ud;
    return dpc_interrupted && !x->ignore_interrupt;
}

void dpc_print_server_error(const dpc_resp *r)
{
    cJSON *j = r->body.data ? cJSON_ParseWithLength(r->body.data, r->body.len) : NULL;
    const cJSON *e = cJSON_GetObjectItemCaseSensitive(j, "error");
    const cJSON *code = cJSON_GetObjectItemCaseSensitive(e, "code");
    const cJSON *msg = cJSON_GetObjectItemCaseSensitive(e, "message");
    const cJSON *field = cJSON_GetObjectItemCaseSensitive(e, "field");
    if (cJSON_IsString(code) && cJSON_IsString(msg)) {
        fprintf(stderr, "dapple: server said %ld %s: %s", r->status, code->valuestring, msg->valuestring);
        if (cJSON_IsString(field))
            fprintf(stderr, " (field %s)", field->valuestring);
        fputc('\n', stderr);
    } else {
        fprintf(stderr, "dapple: server said %ld: %.200s\n", r->status, r->body.data ? r->body.data : "(no body)");
    }
    cJSON_Delete(j);
}

int dpc_request(const dpc_opts *o, const char *method, const char *path, const char *content_type,
                const void *body, size_t len, FILE *sink, int ignore_interrupt, dpc_resp *r)
{
    memset(r, 0, sizeof *r);
    if (dpc_interrupted && !ignore_interrupt)
        return DPC_EXIT_INTERRUPTED;
    if (o->token && strpbrk(o->token, "\r\n")) {
        fprintf(stderr, "dapple: the token holds a line break\n");
        return DPC_EXIT_USAGE;
    }
    char url[DPC_MAX_URL];
    size_t sl = strlen(o->server);
    while (sl > 0 && o->server[sl - 1] == '/')
        sl--;
    if ((size_t)snprintf(url, sizeof url, "%.*s%s", (int)sl, o->server, path) >= sizeof url) {
        fprintf(stderr, "dapple: URL too long\n");
        return DPC_EXIT_USAGE;
    }
    CURL *c = curl_easy_init();
    if (!c) {
        fprintf(stderr, "dapple: cannot start libcurl\n");
        return DPC_EXIT_REFUSED;
    }
    xfer x = {.r = r, .sink = sink, .ignore_interrupt = ignore_interrupt};
    struct curl_slist *hdrs = NULL;
    char auth[1024];
    if (o->token && o->token[0]) {
        snprintf(auth, sizeof auth, "Authorization: Bearer %s", o->token);
        hdrs = curl_slist_append(hdrs, auth);
    }
    char ctype[128];
    if (body) {
        snprintf(ctype, sizeof ctype, "Content-Type: %s", content_type ? content_type : "application/json");
        hdrs = curl_slist_append(hdrs, ctype);
        /* No "Expect: 100-continue" pause before large scene files. */
        hdrs = curl_slist_append(hdrs, "Expect:");
    }
    hdrs = curl_slist_append(hdrs, "Accept: application/json, image/*, application/octet-stream");
    curl_easy_setopt(c, CURLOPT_URL, url);
    curl_easy_setopt(c, CURLOPT_CUSTOMREQUEST, method);
    if (!strcmp(method, "HEAD"))
        curl_easy_setopt(c, CURLOPT_NOBODY, 1L);
    if (body) {
        curl_easy_setopt(c, CURLOPT_POSTFIELDS, body);
        curl_easy_setopt(c, CURLOPT_POSTFIELDSIZE_LARGE, (curl_off_t)len);
    }
    curl_easy_setopt(c, CURLOPT_HTTPHEADER, hdrs);
    curl_easy_setopt(c, CURLOPT_USERAGENT, "dapple/1 (libcurl)");
    curl_easy_setopt(c, CURLOPT_WRITEFUNCTION, on_body);
    curl_easy_setopt(c, CURLOPT_WRITEDATA, &x);
    curl_easy_setopt(c, CURLOPT_HEADERFUNCTION, on_header);
    curl_easy_setopt(c, CURLOPT_HEADERDATA, &x);
    curl_easy_setopt(c, CURLOPT_XFERINFOFUNCTION, on_progress);
    curl_easy_setopt(c, CURLOPT_XFERINFODATA, &x);
    curl_easy_setopt(c, CURLOPT_NOPROGRESS, 0L);
    curl_easy_setopt(c, CURLOPT_NOSIGNAL, 1L);
    curl_easy_setopt(c, CURLOPT_TIMEOUT, o->timeout_s);
    curl_easy_setopt(c, CURLOPT_CONNECTTIMEOUT,
                     o->timeout_s > 0 && o->timeout_s < DPC_CONNECT_TIMEOUT_S ? o->timeout_s : DPC_CONNECT_TIMEOUT_S);
    curl_easy_setopt(c, CURLOPT_PROTOCOLS_STR, "http,https");
    char errbuf[CURL_ERROR_SIZE] = "";
    curl_easy_setopt(c, CURLOPT_ERRORBUFFER, errbuf);
    CURLcode cc = curl_easy_perform(c);
    int rc;
    if (cc == CURLE_ABORTED_BY_CALLBACK && dpc_interrupted && !ignore_interrupt) {
        rc = DPC_EXIT_INTERRUPTED;
    } else if (x.sink_failed) {
        fprintf(stderr, "dapple: cannot write the answer to its file\n");
        rc = DPC_EXIT_REFUSED;
    } else if (cc != CURLE_OK) {
        fprintf(stderr, "dapple: cannot reach %s: %s\n", url, errbuf[0] ? errbuf : curl_easy_strerror(cc));
        rc = DPC_EXIT_UNREACHABLE;
    } else {
        curl_easy_getinfo(c, CURLINFO_RESPONSE_CODE, &r->status);
        if (r->status >= 200 && r->status < 300) {
            rc = DPC_EXIT_OK;
        } else {
            dpc_print_server_error(r);
            rc = DPC_EXIT_REFUSED;
        }
    }
    curl_slist_free_all(hdrs);
    curl_easy_cleanup(c);
    return rc;
}

int dpc_request_json(const dpc_opts *o, const char *method, const char *path, const cJSON *body, cJSON **out,
                     dpc_resp *r)
{
    *out = NULL;
    char *text = body ? cJSON_PrintUnformatted(body) : NULL;
    if (body && !text) {
        fprintf(stderr, "dapple: out of memory\n");
        return DPC_EXIT_REFUSED;
    }
    int rc = dpc_request(o, method, path, "application/json", text, text ? strlen(text) : 0, NULL, 0, r);
    free(text);
    if (rc != DPC_EXIT_OK || r->status == 204)
        return rc;
    *out = r->body.data ? cJSON_ParseWithLength(r->body.data, r->body.len) : NULL;
    if (!*out) {
        fprintf(stderr, "dapple: the server's answer to %s %s is not JSON\n", method, path);
        return DPC_EXIT_REFUSED;
    }
    return DPC_EXIT_OK;
}

double dpc_json_num(const cJSON *o, const char *k)
{
    const cJSON *v = cJSON_GetObjectItemCaseSensitive(o, k);
    return cJSON_IsNumber(v) ? v->valuedouble : 0.0;
}

const char *dpc_json_str(const cJSON *o, const char *k)
{
    const cJSON *v = cJSON_GetObjectItemCaseSensitive(o, k);
    return cJSON_IsString(v) ? v->valuestring : "";
}

int dpc_get_to_file(const dpc_opts *o, const char *cmd, const char *path, const char *out, dpc_resp *r)
{
    char tmp[4096];
    memset(r, 0, sizeof *r);
    if ((size_t)snprintf(tmp, sizeof tmp, "%s.part", out) >= sizeof tmp)
        return dpc_usage_error(cmd, "output path too long");
    FILE *f = fopen(tmp, "wb");
    if (!f) {
        fprintf(stderr, "dapple: cannot create %s: %s\n", tmp, strerror(errno));
        return DPC_EXIT_REFUSED;
    }
    int rc = dpc_request(o, "GET", path, NULL, NULL, 0, f, 0, r);
    if (fclose(f) != 0 && rc == DPC_EXIT_OK) {
        fprintf(stderr, "dapple: cannot write %s\n", tmp);
        rc = DPC_EXIT_REFUSED;
    }
    if (rc == DPC_EXIT_OK && rename(tmp, out) != 0) {
        fprintf(stderr, "dapple: cannot rename %s to %s: %s\n", tmp, out, strerror(errno));
        rc = DPC_EXIT_REFUSED;
    }
    if (rc != DPC_EXIT_OK)
        remove(tmp);
    return rc;
}
