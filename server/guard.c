/* guard.c - the checks that keep a server on loopback from being used by a web
 * page or a rebinding host name, and the parsing of size flags. Pure functions
 * of their arguments (tests/unit/test_guard.c tests them alone).
 *
 * A page in the operator's browser can send requests to 127.0.0.1 but cannot
 * choose their Host header (it is the page's own host name: DNS rebinding
 * points that name at 127.0.0.1) nor hide their Origin; it can send JSON only
 * with a CORS preflight, which this server never grants. Hence: Host must name
 * the server (srv_host_allowed, 421 otherwise), a state-changing request must
 * come from no origin or the server's own (srv_origin_allowed, 403), and a
 * JSON body must say application/json (api_check_json_type, 415). */
#include <arpa/inet.h>
#include <ctype.h>
#include <errno.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include "srv.h"

/* Splits a Host header value into its host part (brackets of an IPv6 literal
 * removed) in out[n]. Returns 0, or -1 if it is not host[:port]. */
static int host_part(const char *hv, char *out, size_t n)
{
    const char *end;
    const char *h = hv;
    size_t len;
    if (h[0] == '[') {
        const char *rb = strchr(h, ']');
        if (!rb)
            return -1;
        h++;
        len = (size_t)(rb - h);
        end = rb + 1;
    } else {
        len = strcspn(h, ":");
        end = h + len;
    }
    if (*end == ':') {
        const char *p = end + 1;
        if (!*p || strspn(p, "0123456789") != strlen(p) || strlen(p) > 5)
            return -1;
    } else if (*end) {
        return -1;
    }
    if (len == 0 || len >= n)
        return -1;
    memcpy(out, h, len);
    out[len] = '\0';
    if (len > 1 && out[len - 1] == '.') /* "localhost." is "localhost" */
        out[len - 1] = '\0';
    for (char *c = out; *c; c++)
        if ((unsigned char)*c <= ' ' || *c == '/' || *c == '@')
            return -1;
    return 0;
}

/* Parses a numeric address into b (16 bytes, IPv4 as ::ffff:a.b.c.d). Returns 1 if it is one. */
static int ip_bytes(const char *s, unsigned char b[16])
{
    unsigned char v4[4];
    if (inet_pton(AF_INET, s, v4) == 1) {
        memset(b, 0, 16);
        b[10] = b[11] = 0xff;
        memcpy(b + 12, v4, 4);
        return 1;
    }
    return inet_pton(AF_INET6, s, b) == 1;
}

int srv_host_is_wildcard(const char *listen_host)
{
    unsigned char b[16], any4[16] = {[10] = 0xff, [11] = 0xff}, any6[16] = {0};
    return ip_bytes(listen_host, b) && (!memcmp(b, any4, 16) || !memcmp(b, any6, 16));
}

int srv_host_allowed(const char *host_header, const char *listen_host, int loopback, const char *const *allowed,
                     int nallowed)
{
    if (!host_header)
        return 1; /* HTTP/1.0 without Host: no browser sends that */
    for (int i = 0; i < nallowed; i++)
        if (!strcmp(allowed[i], "*"))
            return 1;
    char h[256];
    if (host_part(host_header, h, sizeof h) != 0)
        return 0;
    unsigned char hb[16], lb[16];
    int wildcard = srv_host_is_wildcard(listen_host);
    if (ip_bytes(h, hb))
        /* An address literal cannot be a rebinding name. */
        return wildcard || (ip_bytes(listen_host, lb) && !memcmp(hb, lb, 16));
    if ((loopback || wildcard) && !strcasecmp(h, "localhost"))
        return 1;
    for (int i = 0; i < nallowed; i++) {
        char a[256];
        if (host_part(allowed[i], a, sizeof a) == 0 && !strcasecmp(a, h))
            return 1;
    }
    return 0;
}

int srv_origin_allowed(const char *origin, const char *host_header, const char *const *allowed, int nallowed)
{
    if (!origin)
        return 1; /* not from a browser page, or a same-origin GET */
    for (int i = 0; i < nallowed; i++)
        if (!strcasecmp(origin, allowed[i]) || !strcmp(allowed[i], "*"))
            return 1;
    if (!host_header)
        return 0;
    /* Same origin: the page was served by this very host and port. */
    static const char *const schemes[] = {"http://", "https://"};
    for (int i = 0; i < 2; i++) {
        size_t sl = strlen(schemes[i]);
        if (!strncasecmp(origin, schemes[i], sl) && !strcasecmp(origin + sl, host_header))
            return 1;
    }
    return 0;
}

int srv_parse_size(const char *s, size_t max, size_t *out)
{
    char *end;
    if (!s || !isdigit((unsigned char)s[0]))
        return -1;
    errno = 0;
    unsigned long long v = strtoull(s, &end, 10);
    if (errno || end == s)
        return -1;
    int shift = 0;
    switch (*end) {
    case 'k': case 'K': shift = 10; end++; break;
    case 'm': case 'M': shift = 20; end++; break;
    case 'g': case 'G': shift = 30; end++; break;
    case 't': case 'T': shift = 40; end++; break;
    default: break;
    }
    if (shift && end[0] == 'i' && end[1] == 'B')
        end += 2;
    else if (end[0] == 'B' || (shift && end[0] == 'i'))
        end++;
    if (*end || v > (max >> shift))
        return -1;
    *out = (size_t)(v << shift);
    return 0;
}
