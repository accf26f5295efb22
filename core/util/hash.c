/* hash.c - SHA-256 through libcrypto's EVP interface (hash.h). */
#include "hash.h"

#include <string.h>

#include <openssl/evp.h>

void dp_sha256_init(dp_sha256 *c)
{
    EVP_MD_CTX *x = EVP_MD_CTX_new();
    c->failed = !x || EVP_DigestInit_ex(x, EVP_sha256(), NULL) != 1;
    if (c->failed) {
        EVP_MD_CTX_free(x);
        x = NULL;
    }
    c->ctx = x;
}

void dp_sha256_update(dp_sha256 *c, const void *data, size_t n)
{
    if (c->failed || n == 0)
        return;
    if (EVP_DigestUpdate(c->ctx, data, n) != 1)
        c->failed = 1;
}

int dp_sha256_final(dp_sha256 *c, unsigned char out[DP_SHA256_BYTES])
{
    unsigned int len = 0;
    int ok = !c->failed && EVP_DigestFinal_ex(c->ctx, out, &len) == 1 && len == DP_SHA256_BYTES;
    EVP_MD_CTX_free(c->ctx);
    c->ctx = NULL;
    c->failed = 1;
    if (!ok)
        memset(out, 0, DP_SHA256_BYTES);
    return ok ? 0 : -1;
}

int dp_sha256_digest(const void *data, size_t n, unsigned char out[DP_SHA256_BYTES])
{
    unsigned int len = 0;
    if (EVP_Digest(data, n, out, &len, EVP_sha256(), NULL) == 1 && len == DP_SHA256_BYTES)
        return 0;
    memset(out, 0, DP_SHA256_BYTES);
    return -1;
}

int dp_sha256_hex(const void *data, size_t n, char out[DP_SHA256_HEX])
{
    unsigned char d[DP_SHA256_BYTES];
    int rc = dp_sha256_digest(data, n, d);
    dp_hex_encode(d, sizeof d, out);
    return rc;
}

void dp_hex_encode(const unsigned char *bytes, size_t n, char *out)
{
    static const char hex[] = "0123456789abcdef";
    for (size_t i = 0; i < n; i++) {
        out[2 * i] = hex[bytes[i] >> 4];
        out[2 * i + 1] = hex[bytes[i] & 15];
    }
    out[2 * n] = '\0';
}
