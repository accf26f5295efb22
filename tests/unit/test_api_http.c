/* test_api_http.c - the api/ layer without sockets: SHA-256 (libcrypto, against FIPS 180 vectors), canonical JSON,
 * routing, the token and content-type checks, error bodies. */
#include <stdlib.h>
#include <string.h>

#include "../../api/api.h"
#include "core/util/hash.h"
#include "test.h"

TEST(sha256_matches_fips_180_vectors)
{
    char hex[DP_SHA256_HEX];
    dp_sha256_hex("", 0, hex);
    CHECK(!strcmp(hex, "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855"));
    dp_sha256_hex("abc", 3, hex);
    CHECK(!strcmp(hex, "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"));
    const char *m = "abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq";
    dp_sha256_hex(m, strlen(m), hex);
    CHECK(!strcmp(hex, "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1"));
    /* A million 'a', fed in odd-sized pieces so every buffering path runs. */
    dp_sha256 c;
    dp_sha256_init(&c);
    char a[997];
    memset(a, 'a', sizeof a);
    size_t left = 1000000;
    while (left) {
        size_t n = left < sizeof a ? left : (left % 61) + 1;
        dp_sha256_update(&c, a, n);
        left -= n;
    }
    unsigned char d[32];
    dp_sha256_final(&c, d);
    dp_hex_encode(d, 32, hex);
    CHECK(!strcmp(hex, "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0"));
}

/* Canonical text of a JSON string, freed by the caller. */
static char *canon(const char *json)
{
    cJSON *v = cJSON_Parse(json);
    char *s = v ? api_canonical_json(v, NULL) : NULL;
    cJSON_Delete(v);
    return s;
}

TEST(canonical_json_ignores_key_order_and_whitespace)
{
    char *a = canon("{\"b\": [1, 2.5, {\"y\":1,\"x\":null}], \"a\": \"q\\\"\", \"c\": true}");
    char *b = canon("{\"c\":true,\"a\":\"q\\\"\",\n  \"b\":[1,2.5,{\"x\":null,\"y\":1}]}");
    CHECK(a && b);
    CHECK_MSG(!strcmp(a, b), "%s vs %s", a, b);
    CHECK(!strcmp(a, "{\"a\":\"q\\\"\",\"b\":[1,2.5,{\"x\":null,\"y\":1}],\"c\":true}"));
    free(a);
    free(b);
    a = canon("{\"v\":[-0.0, 1e2, 0.1]}");
    b = canon("{\"v\":[0, 100, 0.10000000000000001]}");
    CHECK(a && b && !strcmp(a, b));
    free(a);
    free(b);
    a = canon("{\"v\":[1,2]}");
    b = canon("{\"v\":[2,1]}");
    CHECK(a && b && strcmp(a, b)); /* arrays keep their order */
    free(a);
    free(b);
}

TEST(router_matches_every_endpoint_and_captures_ids)
{
    api_route r;
    api_response e;
    api_response_init(&e);
    struct {
        const char *m, *p;
        api_route_id id;
        const char *arg;
        int body;
    } ok[] = {
        {"GET", "/", API_R_INDEX, "", 0},
        {"GET", "/healthz", API_R_HEALTHZ, "", 0},
        {"HEAD", "/healthz", API_R_HEALTHZ, "", 0},
        {"GET", "/readyz", API_R_READYZ, "", 0},
        {"GET", "/metrics", API_R_METRICS, "", 0},
        {"GET", "/v1/scenes", API_R_SCENES, "", 0},
        {"POST", "/v1/scenes", API_R_SCENES, "", 1},
        {"GET", "/v1/scenes/default", API_R_SCENE, "default", 0},
        {"DELETE", "/v1/scenes/ab12", API_R_SCENE, "ab12", 0},
        {"GET", "/v1/scenes/bush.v2/", API_R_SCENE, "bush.v2", 0},
        {"POST", "/v1/renders", API_R_RENDERS, "", 1},
        {"GET", "/v1/render", API_R_RENDER_GET, "", 0},
        {"GET", "/v1/jobs/0af3", API_R_JOB, "0af3", 0},
        {"DELETE", "/v1/jobs/0af3", API_R_JOB, "0af3", 0},
        {"GET", "/v1/jobs/0af3/image", API_R_JOB_IMAGE, "0af3", 0},
    };
    for (size_t i = 0; i < sizeof ok / sizeof ok[0]; i++) {
        CHECK_MSG(api_route_match(ok[i].m, ok[i].p, &r, &e) == 0, "%s %s", ok[i].m, ok[i].p);
        CHECK_MSG(r.id == ok[i].id && !strcmp(r.arg, ok[i].arg) && r.body == ok[i].body, "%s %s", ok[i].m, ok[i].p);
    }
    api_response_free(&e);
}

TEST(router_answers_404_and_405_with_error_bodies)
{
    api_route r;
    api_response e;
    const char *missing[] = {"/v2/scenes", "/v1/scenes/a/b", "/v1/scenes/", "/v1/scenes/a%2fb", "/v1/jobs/x y",
                             "/v1/scenes/../etc", "//healthz", "/v1/scenes/" };
    for (size_t i = 0; i < sizeof missing / sizeof missing[0]; i++) {
        api_response_init(&e);
        int rc = api_route_match("GET", missing[i], &r, &e);
        if (!strcmp(missing[i], "/v1/scenes/")) {
            CHECK(rc == 0 && r.id == API_R_SCENES); /* one trailing slash is forgiven */
        } else {
            CHECK_MSG(rc == -1 && e.status == 404, "%s", missing[i]);
            CHECK(strstr(e.body, "\"code\":\"not_found\""));
        }
        api_response_free(&e);
    }
    api_response_init(&e);
    CHECK(api_route_match("PUT", "/v1/scenes", &r, &e) == -1);
    CHECK(e.status == 405 && strstr(e.body, "\"code\":\"method_not_allowed\""));
    CHECK(!strcmp(api_response_get_header(&e, "Allow"), "GET, HEAD, POST"));
    CHECK(!strcmp(r.name, "/v1/scenes")); /* the metrics label is still the template */
    api_response_free(&e);
}

TEST(token_check_is_exact_bearer)
{
    CHECK(api_auth_ok("Bearer s3cret", "s3cret"));
    CHECK(api_auth_ok("bearer  s3cret ", "s3cret"));
    CHECK(!api_auth_ok("Bearer s3cre", "s3cret"));
    CHECK(!api_auth_ok("Bearer s3crett", "s3cret"));
    CHECK(!api_auth_ok("Basic s3cret", "s3cret"));
    CHECK(!api_auth_ok(NULL, "s3cret"));
    CHECK(!api_auth_ok("Bearer ", ""));
    CHECK(api_method_mutates("POST") && api_method_mutates("PUT") && api_method_mutates("DELETE"));
    CHECK(!api_method_mutates("GET") && !api_method_mutates("HEAD"));
}

TEST(json_content_types_pass_others_are_415)
{
    api_response e;
    api_response_init(&e);
    const char *pass[] = {"application/json", "application/json; charset=utf-8", "Application/JSON",
                          "application/problem+json", "application/json ;charset=utf-8"};
    for (size_t i = 0; i < sizeof pass / sizeof pass[0]; i++)
        CHECK_MSG(api_check_json_type(pass[i], &e) == 0, "%s", pass[i]);
    /* What a web page may send cross-site without a preflight, and no type at all, are refused. */
    const char *refuse[] = {NULL, "", "text/plain", "application/x-www-form-urlencoded", "multipart/form-data; b=x",
                            "image/png", "text/json", "application/jsonp", "+json"};
    for (size_t i = 0; i < sizeof refuse / sizeof refuse[0]; i++) {
        CHECK_MSG(api_check_json_type(refuse[i], &e) == -1, "%s", refuse[i] ? refuse[i] : "(null)");
        CHECK(e.status == 415 && strstr(e.body, "\"code\":\"unsupported_media_type\"") &&
              strstr(e.body, "\"field\":\"Content-Type\""));
        api_response_free(&e);
    }
    CHECK(api_check_file_type("application/octet-stream", &e) == 0);
    CHECK(api_check_file_type("Application/Octet-Stream; x=1", &e) == 0);
    CHECK(api_check_file_type(NULL, &e) == -1 && e.status == 415);
    api_response_free(&e);
    CHECK(api_check_file_type("application/x-www-form-urlencoded", &e) == -1 && e.status == 415);
    api_response_free(&e);
}

TEST(forbidden_and_misdirected_have_their_codes)
{
    CHECK(api_code_status(API_FORBIDDEN) == 403 && !strcmp(api_code_name(API_FORBIDDEN), "forbidden"));
    CHECK(api_code_status(API_MISDIRECTED) == 421 && !strcmp(api_code_name(API_MISDIRECTED), "misdirected_request"));
    for (int c = 0; c < API_NCODES; c++)
        CHECK(api_code_status((api_code)c) >= 400 && api_code_name((api_code)c)[0]);
}

TEST(error_body_has_code_message_and_field)
{
    api_response e;
    api_response_init(&e);
    api_error(&e, API_BAD_REQUEST, "camera.fov_deg", "camera.fov_deg must be in (0, 180)");
    CHECK(e.status == 400 && !strcmp(e.content_type, "application/json"));
    CHECK_MSG(!strcmp(e.body, "{\"error\":{\"code\":\"bad_request\",\"message\":\"camera.fov_deg must be in (0, "
                              "180)\",\"field\":\"camera.fov_deg\"}}\n"),
              "%s", e.body);
    api_response_free(&e);
    api_error_busy(&e, 3, "queue full");
    CHECK(e.status == 503 && !strcmp(api_response_get_header(&e, "Retry-After"), "3"));
    CHECK(strstr(e.body, "\"field\":null"));
    api_response_free(&e);
    struct {
        dp_status st;
        int http;
    } map[] = {{DP_ERR_INVALID, 400}, {DP_ERR_UNPROCESSABLE, 422}, {DP_ERR_TOO_LARGE, 413},
               {DP_ERR_IO, 422},      {DP_ERR_INTERNAL, 500},      {DP_ERR_NOMEM, 413}};
    for (size_t i = 0; i < sizeof map / sizeof map[0]; i++) {
        dp_error err;
        dp_fail(&err, map[i].st, "f", "m");
        api_error_from_dp(&e, &err);
        CHECK(e.status == map[i].http);
        api_response_free(&e);
    }
    /* Header values never carry a line break, whatever they are built from. */
    api_response_header(&e, "X-Test", "a\r\nInjected: yes");
    CHECK(!strchr(api_response_get_header(&e, "X-Test"), '\n'));
    api_response_free(&e);
}
