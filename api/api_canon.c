/* api_canon.c - canonical JSON: the same value always prints to the same bytes
 * (keys sorted, no whitespace), so a content hash ignores formatting and key order. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "api.h"

typedef struct sbuf {
    char *p;
    size_t len, cap;
    int oom;
} sbuf;

static void put(sbuf *b, const char *s, size_t n)
{
    if (b->oom)
        return;
    if (b->len + n + 1 > b->cap) {
        size_t cap = b->cap ? b->cap : 256;
        while (cap < b->len + n + 1)
            cap *= 2;
        char *q = realloc(b->p, cap);
        if (!q) {
            b->oom = 1;
            return;
        }
        b->p = q;
        b->cap = cap;
    }
    memcpy(b->p + b->len, s, n);
    b->len += n;
    b->p[b->len] = '\0';
}

static void puts_(sbuf *b, const char *s) { put(b, s, strlen(s)); }

static void put_string(sbuf *b, const char *s)
{
    puts_(b, "\"");
    for (const unsigned char *c = (const unsigned char *)s; *c; c++) {
        char esc[8];
        if (*c == '"' || *c == '\\') {
            esc[0] = '\\';
            esc[1] = (char)*c;
            put(b, esc, 2);
        } else if (*c < 0x20) {
            snprintf(esc, sizeof esc, "\\u%04x", *c);
            puts_(b, esc);
        } else {
            put(b, (const char *)c, 1);
        }
    }
    puts_(b, "\"");
}

static int cmp_keys(const void *a, const void *b)
{
    const cJSON *x = *(const cJSON *const *)a, *y = *(const cJSON *const *)b;
    int c = strcmp(x->string ? x->string : "", y->string ? y->string : "");
    return c ? c : (x < y ? -1 : x > y); /* duplicates keep a stable, if arbitrary, order */
}

static void put_value(sbuf *b, const cJSON *v, int depth)
{
    char num[40];
    if (depth > 256) {
        b->oom = 1; /* cJSON refuses deeper nesting anyway */
        return;
    }
    if (cJSON_IsNull(v)) {
        puts_(b, "null");
    } else if (cJSON_IsTrue(v)) {
        puts_(b, "true");
    } else if (cJSON_IsFalse(v)) {
        puts_(b, "false");
    } else if (cJSON_IsNumber(v)) {
        double d = v->valuedouble;
        snprintf(num, sizeof num, "%.17g", d == 0.0 ? 0.0 : d); /* -0 and 0 hash alike */
        puts_(b, num);
    } else if (cJSON_IsString(v)) {
        put_string(b, v->valuestring ? v->valuestring : "");
    } else if (cJSON_IsArray(v)) {
        puts_(b, "[");
        for (const cJSON *c = v->child; c; c = c->next) {
            put_value(b, c, depth + 1);
            if (c->next)
                puts_(b, ",");
        }
        puts_(b, "]");
    } else if (cJSON_IsObject(v)) {
        int n = cJSON_GetArraySize(v);
        const cJSON **kids = malloc(sizeof *kids * (size_t)(n ? n : 1));
        if (!kids) {
            b->oom = 1;
            return;
        }
        int i = 0;
        for (const cJSON *c = v->child; c; c = c->next)
            kids[i++] = c;
        qsort(kids, (size_t)n, sizeof *kids, cmp_keys);
        puts_(b, "{");
        for (i = 0; i < n; i++) {
            put_string(b, kids[i]->string ? kids[i]->string : "");
            puts_(b, ":");
            put_value(b, kids[i], depth + 1);
            if (i + 1 < n)
                puts_(b, ",");
        }
        puts_(b, "}");
        free(kids);
    } else {
        puts_(b, "null");
    }
}

char *api_canonical_json(const cJSON *v, size_t *len)
{
    sbuf b = {0};
    put_value(&b, v, 0);
    if (b.oom) {
        free(b.p);
        return NULL;
    }
    if (len)
        *len = b.len;
    return b.p;
}
