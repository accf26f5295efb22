/* hash.h - SHA-256 (FIPS 180-4) from OpenSSL's libcrypto (EVP, which runs on
 * the CPU's SHA instructions where there are some), for content-hash scene ids
 * and scene-file checksums. A thin wrapper: callers keep one small interface,
 * and a digest that could not start (out of memory) reports it at the end. */
#ifndef DP_HASH_H
#define DP_HASH_H

#include <stddef.h>
#include <stdint.h>

#define DP_SHA256_BYTES 32
#define DP_SHA256_HEX (2 * DP_SHA256_BYTES + 1)

typedef struct dp_sha256 {
    void *ctx; /* EVP_MD_CTX; NULL once it failed or was finished */
    int failed;
} dp_sha256;

/* Starts a new digest (a failure to allocate is kept for dp_sha256_final). */
void dp_sha256_init(dp_sha256 *c);

/* Adds n bytes of data (n may be 0). */
void dp_sha256_update(dp_sha256 *c, const void *data, size_t n);

/* Finishes the digest into out[32] and frees the context. Returns 0, or -1 if
 * libcrypto failed at any step (out is then zeroed). */
int dp_sha256_final(dp_sha256 *c, unsigned char out[DP_SHA256_BYTES]);

/* One-shot digest of data into out[32]. Returns 0 or -1 (as dp_sha256_final). */
int dp_sha256_digest(const void *data, size_t n, unsigned char out[DP_SHA256_BYTES]);

/* One-shot digest of data as 64 lowercase hex digits plus NUL. Returns 0 or -1. */
int dp_sha256_hex(const void *data, size_t n, char out[DP_SHA256_HEX]);

/* Writes a digest as lowercase hex plus NUL. */
void dp_hex_encode(const unsigned char *bytes, size_t n, char *out);

#endif
