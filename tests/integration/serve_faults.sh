#!/usr/bin/env bash
# serve_faults.sh - server faults: malformed HTTP, a slow client trickling its
# body, 1000 rapid connections (memory bounded), SIGTERM during a prefilter, mesh files that vanish or are truncated
# before their scene loads. The server keeps answering other requests.
# Loopback only; every loop is bounded.
. "$(dirname "$0")/lib.sh"

ROOT="$T_TMP/root"
mkdir -p "$ROOT"
start_server S --no-default-scene --workers 2 --scene-root "$ROOT" --timeout 3 || exit 1
HOSTPORT=${S_URL#http://}
HOST=${HOSTPORT%:*}
PORT=${HOSTPORT##*:}
healthy() { [ "$(curl -s -o /dev/null -w '%{http_code}' --max-time 2 "$S_URL/healthz")" = 200 ]; }

# Malformed HTTP: garbage, a bad request line, an absurd header; each on its own connection.
for junk in 'GARBAGE\r\n\r\n' 'GET\r\n\r\n' 'GET /healthz HTTP/9.9\r\n\r\n' "GET /healthz HTTP/1.1\r\nHost: x\r\nX: $(head -c 300000 /dev/zero | tr '\0' a)\r\n\r\n"; do
    exec 3<>"/dev/tcp/$HOST/$PORT"
    printf "$junk" >&3 2>/dev/null
    timeout 5 cat <&3 >/dev/null 2>&1
    exec 3>&-
done
check "malformed_http_then_healthy" healthy

# A slow client: opens a POST and sends one byte a second; others are served meanwhile.
(
    exec 4<>"/dev/tcp/$HOST/$PORT"
    printf 'POST /v1/scenes HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: 100\r\n\r\n' >&4
    for i in 1 2 3 4; do printf '{' >&4 2>/dev/null || break; sleep 1; done
    exec 4>&-
) &
SLOW=$!
sleep 0.5
t0=$(date +%s%N)
check "healthy_while_a_client_trickles" healthy
ms=$((($(date +%s%N) - t0) / 1000000))
check "healthz_fast_beside_slow_client" [ "$ms" -lt 1000 ]
wait "$SLOW" 2>/dev/null

# 1000 rapid connections (bounded: 10 parallel loops of 100 sequential curls).
rss_kb() { awk '/VmRSS/ {print $2}' "/proc/$S_PID/status"; }
rss0=$(rss_kb)
loops=()
for b in $(seq 1 10); do
    (for i in $(seq 1 100); do curl -s -o /dev/null --max-time 5 "$S_URL/healthz"; done) &
    loops+=($!)
done
wait "${loops[@]}" # not a bare wait: that would wait for the server too
check "healthy_after_1000_connections" healthy
rss1=$(rss_kb)
check "memory_bounded_after_1000_connections" [ "$rss1" -lt $((rss0 + 65536)) ]

# A mesh file that vanishes before its scene is loaded: a clear 400, nothing resident.
printf 'v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n' >"$ROOT/gone.obj"
rm -f "$ROOT/gone.obj"
post_json "$S_URL/v1/scenes" '{"name":"gone","geometry":[{"mesh":"gone.obj"}],"effects":["ao"]}'
check "vanished_mesh_400_names_field" is_error 400 bad_request "geometry\\[0\\].mesh"
# A mesh file truncated on disk: a clear error, the server lives on.
printf 'ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n' >"$ROOT/cut.ply"
post_json "$S_URL/v1/scenes" '{"name":"cut","geometry":[{"mesh":"cut.ply"}],"effects":["ao"]}'
check "truncated_mesh_is_4xx" [ "${CODE:0:1}" = 4 ]
check "healthy_after_bad_meshes" healthy

# SIGTERM during a prefilter: exits 0 promptly.
post_json "$S_URL/v1/scenes" '{"name":"big","geometry":[{"procedural":"tree","leaves":400000}],"effects":["ao"]}'
check "big_scene_accepted" [ "$CODE" = 202 ]
sleep 0.3
t0=$(date +%s%N)
# stop_logged PID SIGNAL LOG: stop_server, and on a non-zero exit the status and the log's tail.
stop_logged() {
    stop_server "$1" "$2" && return 0
    local rc=$?
    echo "# exit status $rc; the server's last log lines:"
    tail -8 "$3" | sed 's/^/#   /'
    return 1
}
check "sigterm_during_prefilter_exit_0" stop_logged "$S_PID" TERM "$S_LOG"
ms=$((($(date +%s%N) - t0) / 1000000))
check "sigterm_during_prefilter_within_15s" [ "$ms" -lt 15000 ]
t_done
