/* hash.h - SHA-256 (FIPS 180-4), for content-hash scene ids and file checksums. */
#ifndef DP_HASH_H
#define DP_HASH_H

#include <stddef.h>
#include <stdint.h>

#define DP_SHA256_BYTES 32
#define DP_SHA256_HEX (2 * DP_SHA256_BYTES + 1)

typedef struct dp_sha256 {
    uint32_t h[8];
    uint64_t len;          /* bytes hashed so far */
    unsigned char buf[64]; /* pending partial block */
    size_t nbuf;
} dp_sha256;

/* Starts a new digest. */
void dp_sha256_init(dp_sha256 *c);

/* Adds n bytes of data (n may be 0). */
void dp_sha256_update(dp_sha256 *c, const void *data, size_t n);

/* Finishes the digest into out[32]; c must be re-initialised before reuse. */
void dp_sha256_final(dp_sha256 *c, unsigned char out[DP_SHA256_BYTES]);

/* One-shot digest of data as 64 lowercase hex digits plus NUL. */
void dp_sha256_hex(const void *data, size_t n, char out[DP_SHA256_HEX]);

/* Writes a digest as lowercase hex plus NUL. */
void dp_hex_encode(const unsigned char *bytes, size_t n, char *out);

#endif
