/* mesh_guard.c - mesh files refused before Assimp reads them: headers that
 * Assimp 5.2 trusts to the process's harm (PLY without end_header or with
 * absurd element counts, binary glTF chunks longer than the file). Split from
 * mesh.c, which runs these checks on every file and upload it imports. */
#include "mesh_guard.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/types.h>
#include <unistd.h>

/* Assimp 5.2 trusts a PLY header: without an end_header line its reader runs
 * past the end of the buffer (SEGV) or loops forever, and it allocates every
 * declared element up front ("element vertex 2222222224" in 300 bytes asks for
 * 28 GB); tests/fuzz/regressions/mesh/ holds such files. They are refused
 * before Assimp sees them: every element takes a byte at least. */
#define DP_PLY_LINE 256

typedef struct ply_header {
    char line[DP_PLY_LINE]; /* the current line, truncated */
    size_t len;
    int done;               /* an end_header line was seen */
    uint64_t elements;      /* declared element counts, summed (saturating) */
} ply_header;

/* Nonzero if the bytes start (after whitespace) with "ply" in any case, whatever
 * follows: Assimp takes "plyterragen..." for PLY too. */
static int looks_like_ply(const unsigned char *d, size_t n)
{
    size_t i = 0;
    while (i < n && (d[i] == ' ' || d[i] == '\t' || d[i] == '\r' || d[i] == '\n'))
        i++;
    return n - i >= 3 && (d[i] | 0x20) == 'p' && (d[i + 1] | 0x20) == 'l' && (d[i + 2] | 0x20) == 'y';
}

/* Reads one header line: "end_header" ends the header, "element NAME COUNT" adds COUNT. */
static void ply_line(ply_header *h)
{
    h->line[h->len] = '\0';
    const char *p = h->line + strspn(h->line, " \t");
    if (strncmp(p, "end_header", 10) == 0 && p[10 + strspn(p + 10, " \t")] == '\0') {
        h->done = 1;
    } else if (strncmp(p, "element", 7) == 0 && (p[7] == ' ' || p[7] == '\t')) {
        p += 7 + strspn(p + 7, " \t");
        /* Assimp reads the count where the name starts when the name is none it
         * knows, so a name of digits ("element 2222...2vertex 4") is a count too
         * (found by the mesh fuzzer: 350 bytes asked for 57 GB). */
        if (*p >= '0' && *p <= '9') {
            unsigned long long d = strtoull(p, NULL, 10);
            h->elements = d > UINT64_MAX - h->elements ? UINT64_MAX : h->elements + d;
        }
        p += strcspn(p, " \t"); /* the element's name */
        unsigned long long n = strtoull(p, NULL, 10); /* ULLONG_MAX on overflow; "-1" wraps: huge */
        h->elements = n > UINT64_MAX - h->elements ? UINT64_MAX : h->elements + n;
    }
}

/* Feeds the next n bytes of the file; returns 1 once the header is complete. */
static int ply_feed(ply_header *h, const unsigned char *d, size_t n)
{
    for (size_t i = 0; i < n && !h->done; i++) {
        if (d[i] == '\n' || d[i] == '\r') {
            ply_line(h);
            h->len = 0;
        } else if (h->len < DP_PLY_LINE - 1) {
            h->line[h->len++] = (char)d[i];
        }
    }
    return h->done;
}

/* Nonzero (with the reason in why) if a fed header is one Assimp must not see. */
static int ply_refused(const ply_header *h, uint64_t size, char *why, size_t n)
{
    if (!h->done)
        snprintf(why, n, "PLY header has no end_header line");
    else if (h->elements > size)
        snprintf(why, n, "PLY header declares %llu elements in %llu bytes", (unsigned long long)h->elements,
                 (unsigned long long)size);
    return !h->done || h->elements > size;
}

/* Assimp 5.2 trusts a binary glTF's chunk lengths: it allocates what the
 * header declares before reading, so a 600-byte upload that declares a 1.9 GB
 * chunk takes the memory of the process (found by the mesh fuzzer). A GLB is
 * refused unless its declared length and every chunk fit in the file. read(off,
 * buf, n, ctx) reads n bytes at off, returning 1 if they are all there. */
typedef int (*glb_reader)(uint64_t off, unsigned char *buf, size_t n, void *ctx);

static uint32_t le32(const unsigned char *b) { return b[0] | b[1] << 8 | b[2] << 16 | (uint32_t)b[3] << 24; }

/* Nonzero (reason in why) if the bytes are a binary glTF whose lengths do not fit in size. */
static int glb_refused(glb_reader rd, void *ctx, uint64_t size, char *why, size_t n)
{
    unsigned char h[12];
    if (size < 4 || !rd(0, h, 4, ctx) || memcmp(h, "glTF", 4) != 0)
        return 0;
    if (size < 12 || !rd(0, h, 12, ctx)) {
        snprintf(why, n, "binary glTF shorter than its 12-byte header");
        return 1;
    }
    uint64_t total = le32(h + 8);
    if (total > size) {
        snprintf(why, n, "binary glTF declares %llu bytes in %llu", (unsigned long long)total,
                 (unsigned long long)size);
        return 1;
    }
    for (uint64_t off = 12; off + 8 <= total;) {
        unsigned char c[8];
        if (!rd(off, c, 8, ctx))
            break;
        uint64_t len = le32(c);
        if (len > total - off - 8) {
            snprintf(why, n, "binary glTF chunk at byte %llu declares %llu bytes past the file's end",
                     (unsigned long long)off, (unsigned long long)len);
            return 1;
        }
        off += 8 + len;
    }
    return 0;
}

typedef struct mem_span {
    const unsigned char *d;
    size_t n;
} mem_span;

static int span_read(uint64_t off, unsigned char *buf, size_t n, void *ctx)
{
    const mem_span *m = ctx;
    if (off > m->n || n > m->n - off)
        return 0;
    memcpy(buf, m->d + off, n);
    return 1;
}

/* Reads n bytes at off of fd; 1 if they are all there (mesh_guard.h). */
int mesh_pread_all(int fd, uint64_t off, unsigned char *buf, size_t n)
{
    size_t got = 0;
    while (got < n) {
        ssize_t r = pread(fd, buf + got, n - got, (off_t)(off + got));
        if (r <= 0)
            return 0;
        got += (size_t)r;
    }
    return 1;
}

static int fd_read(uint64_t off, unsigned char *buf, size_t n, void *ctx)
{
    return mesh_pread_all(*(const int *)ctx, off, buf, n);
}

/* Nonzero (reason in why) if the open file fd of size bytes is a PLY file with a header Assimp must not see. */
static int ply_fd_refused(int fd, uint64_t size, char *why, size_t whyn)
{
    unsigned char buf[4096];
    ssize_t n = pread(fd, buf, sizeof buf, 0);
    if (n <= 0 || !looks_like_ply(buf, (size_t)n))
        return 0;
    ply_header h = {{0}, 0, 0, 0};
    for (off_t off = 0; n > 0 && !ply_feed(&h, buf, (size_t)n);) {
        off += n;
        n = pread(fd, buf, sizeof buf, off);
    }
    return ply_refused(&h, size, why, whyn);
}

/* The checks for a mesh file open as fd (mesh_guard.h). */
int mesh_guard_fd(int fd, uint64_t size, char *why, size_t n)
{
    return ply_fd_refused(fd, size, why, n) || glb_refused(fd_read, &fd, size, why, n);
}

/* The checks for a mesh in memory (mesh_guard.h). */
int mesh_guard_memory(const unsigned char *d, size_t size, char *why, size_t n)
{
    ply_header ph = {{0}, 0, 0, 0};
    if (d && looks_like_ply(d, size) && (ply_feed(&ph, d, size), ply_refused(&ph, size, why, n)))
        return 1;
    mem_span span = {d, d ? size : 0};
    return glb_refused(span_read, &span, span.n, why, n);
}
