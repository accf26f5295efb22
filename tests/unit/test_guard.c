/* test_guard.c - server/guard.c alone: which Host headers reach the server
 * (DNS rebinding), which Origins may change state (cross-site requests), and
 * size flags with their ceiling. */
#include <stdint.h>
#include <string.h>

#include "../../server/srv.h"
#include "test.h"

TEST(host_must_name_the_listening_address_or_localhost_on_loopback)
{
    CHECK(srv_host_allowed("127.0.0.1:8080", "127.0.0.1", 1, NULL, 0));
    CHECK(srv_host_allowed("127.0.0.1", "127.0.0.1", 1, NULL, 0));
    CHECK(srv_host_allowed("localhost:8080", "127.0.0.1", 1, NULL, 0));
    CHECK(srv_host_allowed("LocalHost.:8080", "127.0.0.1", 1, NULL, 0));
    CHECK(srv_host_allowed("[::1]:8080", "::1", 1, NULL, 0));
    CHECK(srv_host_allowed(NULL, "127.0.0.1", 1, NULL, 0)); /* HTTP/1.0 */
    /* A rebinding name resolves to 127.0.0.1 but its Host is the attacker's. */
    CHECK(!srv_host_allowed("evil.example:8080", "127.0.0.1", 1, NULL, 0));
    CHECK(!srv_host_allowed("127.0.0.2:8080", "127.0.0.1", 1, NULL, 0));
    CHECK(!srv_host_allowed("localhost.evil.example", "127.0.0.1", 1, NULL, 0));
    CHECK(!srv_host_allowed("", "127.0.0.1", 1, NULL, 0));
    CHECK(!srv_host_allowed("127.0.0.1:80x", "127.0.0.1", 1, NULL, 0));
    CHECK(!srv_host_allowed("127.0.0.1:8080/x", "127.0.0.1", 1, NULL, 0));
    CHECK(!srv_host_allowed("[::1", "::1", 1, NULL, 0));
    CHECK(!srv_host_allowed("user@127.0.0.1", "127.0.0.1", 1, NULL, 0));
    /* localhost is no name of a server on a public address. */
    CHECK(!srv_host_allowed("localhost:8080", "192.0.2.7", 0, NULL, 0));
    CHECK(srv_host_allowed("192.0.2.7:8080", "192.0.2.7", 0, NULL, 0));
}

TEST(allowed_host_names_and_wildcard_listeners)
{
    const char *names[] = {"render.example.org", "Farm-7"};
    CHECK(srv_host_allowed("render.example.org:8080", "192.0.2.7", 0, names, 2));
    CHECK(srv_host_allowed("RENDER.example.org.", "192.0.2.7", 0, names, 2));
    CHECK(srv_host_allowed("farm-7", "192.0.2.7", 0, names, 2));
    CHECK(!srv_host_allowed("example.org", "192.0.2.7", 0, names, 2));
    const char *any[] = {"*"};
    CHECK(srv_host_allowed("whatever.example", "127.0.0.1", 1, any, 1));
    /* On 0.0.0.0 any address literal and localhost, but no unlisted name. */
    CHECK(srv_host_is_wildcard("0.0.0.0") && srv_host_is_wildcard("::") && !srv_host_is_wildcard("127.0.0.1"));
    CHECK(srv_host_allowed("10.1.2.3:8080", "0.0.0.0", 0, NULL, 0));
    CHECK(srv_host_allowed("[fe80::1]:8080", "::", 0, NULL, 0));
    CHECK(srv_host_allowed("localhost", "0.0.0.0", 0, NULL, 0));
    CHECK(!srv_host_allowed("evil.example", "0.0.0.0", 0, NULL, 0));
}

TEST(cross_origin_state_changes_need_an_allowed_origin)
{
    CHECK(srv_origin_allowed(NULL, "127.0.0.1:8080", NULL, 0));
    CHECK(srv_origin_allowed("http://127.0.0.1:8080", "127.0.0.1:8080", NULL, 0));
    CHECK(srv_origin_allowed("https://render.example.org", "render.example.org", NULL, 0));
    CHECK(!srv_origin_allowed("http://evil.example", "127.0.0.1:8080", NULL, 0));
    CHECK(!srv_origin_allowed("null", "127.0.0.1:8080", NULL, 0));
    CHECK(!srv_origin_allowed("http://127.0.0.1:9999", "127.0.0.1:8080", NULL, 0));
    CHECK(!srv_origin_allowed("http://127.0.0.1:8080", NULL, NULL, 0));
    const char *ok[] = {"http://tools.example:3000"};
    CHECK(srv_origin_allowed("http://tools.example:3000", "127.0.0.1:8080", ok, 1));
    CHECK(srv_origin_allowed("HTTP://TOOLS.example:3000", "127.0.0.1:8080", ok, 1));
    CHECK(!srv_origin_allowed("http://tools.example:3001", "127.0.0.1:8080", ok, 1));
}

TEST(size_flags_parse_suffixes_and_refuse_overflow)
{
    size_t z = 0;
    CHECK(srv_parse_size("0", SRV_SIZE_CEILING, &z) == 0 && z == 0);
    CHECK(srv_parse_size("1024", SRV_SIZE_CEILING, &z) == 0 && z == 1024);
    CHECK(srv_parse_size("4K", SRV_SIZE_CEILING, &z) == 0 && z == 4096);
    CHECK(srv_parse_size("3MiB", SRV_SIZE_CEILING, &z) == 0 && z == (size_t)3 << 20);
    CHECK(srv_parse_size("2Gi", SRV_SIZE_CEILING, &z) == 0 && z == (size_t)2 << 30);
    CHECK(srv_parse_size("1T", SRV_SIZE_CEILING, &z) == 0 && z == (size_t)1 << 40);
    CHECK(srv_parse_size("1024T", SRV_SIZE_CEILING, &z) == 0 && z == SRV_SIZE_CEILING);
    CHECK(srv_parse_size("100B", SRV_SIZE_CEILING, &z) == 0 && z == 100);
    /* Over the ceiling, whether by the number or the shift, and malformed values. */
    z = 7;
    CHECK(srv_parse_size("1025T", SRV_SIZE_CEILING, &z) == -1);
    CHECK(srv_parse_size("18446744073709551615", SRV_SIZE_CEILING, &z) == -1);
    CHECK(srv_parse_size("18446744073709551616", SRV_SIZE_CEILING, &z) == -1);
    CHECK(srv_parse_size("16777216T", SRV_SIZE_CEILING, &z) == -1);
    const char *bad[] = {"", "-1", " 5", "+5", "5X", "5KK", "5 K", "K", "0x10", "5iB", NULL};
    for (int i = 0; i < 11; i++)
        CHECK_MSG(srv_parse_size(bad[i], SRV_SIZE_CEILING, &z) == -1, "%s", bad[i] ? bad[i] : "(null)");
    CHECK(z == 7);
    /* The ceiling keeps a small multiple of any limit in range. */
    CHECK(SRV_SIZE_CEILING <= SIZE_MAX / 8);
}
