#!/usr/bin/env bash
# farm_haproxy.sh - clients/haproxy/dapple.cfg in front of three dappled on
# loopback (Debian's haproxy, installed by `make test` as root): every tile of
# a frame goes to the one node the scene hashes to; async jobs come back to the
# node that runs them (--job-prefix); the tiled frame through the balancer is
# byte-identical to a single-node render, also when the scene's node is killed
# mid-frame (health checks take it out, the others take over from the shared
# cache).
. "$(dirname "$0")/lib.sh"
: "${DAPPLE:?set DAPPLE to the dapple client binary}"
CFG="$(cd "$(dirname "$0")/../.." && pwd)/clients/haproxy/dapple.cfg"
if ! command -v haproxy >/dev/null 2>&1; then
    skip "haproxy_farm" "haproxy is not installed (make test installs it as root)"
    exit 0
fi

CACHE="$T_TMP/cache"
start_server N1 --no-default-scene --workers 1 --job-prefix node1 --cache-dir "$CACHE" || exit 1
start_server N2 --no-default-scene --workers 1 --job-prefix node2 --cache-dir "$CACHE" || exit 1
start_server N3 --no-default-scene --workers 1 --job-prefix node3 --cache-dir "$CACHE" || exit 1
# One prefilter: the first node builds, the others map its cache file.
for n in N1 N2 N3; do
    url_var="${n}_URL"
    post_json "${!url_var}/v1/scenes?wait=1" "$SCENE_SMALL"
done
check "other_nodes_map_the_first_ones_file" grep -q '"source":"cache"' "$BODY"

haproxy_up() {
    local try port
    for try in 1 2 3 4 5; do
        port=$((20000 + RANDOM % 40000))
        DAPPLE_LB_BIND="127.0.0.1:$port" DAPPLE_NODE1="${N1_URL#http://}" DAPPLE_NODE2="${N2_URL#http://}" \
            DAPPLE_NODE3="${N3_URL#http://}" haproxy -db -f "$CFG" >"$T_TMP/haproxy.log" 2>&1 &
        LB_PID=$!
        T_PIDS+=("$LB_PID")
        LB="http://127.0.0.1:$port"
        local i
        for i in $(seq 1 100); do
            [ "$(curl -s -o /dev/null -w '%{http_code}' "$LB/readyz")" = 200 ] && return 0
            kill -0 "$LB_PID" 2>/dev/null || break
            sleep 0.05
        done
        kill -KILL "$LB_PID" 2>/dev/null
    done
    cat "$T_TMP/haproxy.log" >&2
    return 1
}
check "haproxy_starts_with_the_config" haproxy_up || exit 1

ARGS=(--scene small --width 96 --height 72 --seed 4 --spp 2 --rays 4)
"$DAPPLE" --server "$N1_URL" --quiet render "${ARGS[@]}" -o "$T_TMP/single.pfm"
before() { grep -c '"path":"/v1/renders","status":200' "$1"; }
r1=$(before "$N1_LOG") r2=$(before "$N2_LOG") r3=$(before "$N3_LOG")
"$DAPPLE" --quiet render --nodes "$LB" "${ARGS[@]}" --tile-size 24 --in-flight 3 -o "$T_TMP/lb.pfm"
check "tiled_frame_through_haproxy_is_byte_identical" cmp "$T_TMP/single.pfm" "$T_TMP/lb.pfm"
served=0
[ "$(before "$N1_LOG")" -gt "$r1" ] && served=$((served + 1))
[ "$(before "$N2_LOG")" -gt "$r2" ] && served=$((served + 1))
[ "$(before "$N3_LOG")" -gt "$r3" ] && served=$((served + 1))
check "every_tile_of_a_scene_goes_to_one_node" [ "$served" = 1 ]

# An async job (dapple render polls GET /v1/jobs/ID, fetches its image) through the balancer.
"$DAPPLE" --server "$LB" --quiet render "${ARGS[@]}" -o "$T_TMP/async.pfm"
check "async_job_through_haproxy_finds_its_node" cmp "$T_TMP/single.pfm" "$T_TMP/async.pfm"
check "job_ids_carry_the_node_prefix" grep -qE '"path":"/v1/jobs/node[123]-[0-9a-f]{32}/image","status":200' \
    "$N1_LOG" "$N2_LOG" "$N3_LOG"

# A scene posted through the balancer lands on the node its name hashes to
# (the body's "name"), and is found there again by name.
post_json "$LB/v1/scenes?wait=1" "$SCENE_AO"
check "scene_posted_through_haproxy_is_ready" [ "$CODE" = 201 ]
req GET "$LB/v1/scenes/aoonly"
check "scene_posted_through_haproxy_is_found_by_name" grep -q '"state":"ready"' "$BODY"
curl -s -o "$T_TMP/ao.png" -w '%{http_code}' "$LB/v1/render?scene=aoonly&width=32&height=24" >"$T_TMP/ao.code"
check "render_by_name_through_haproxy_finds_the_node" [ "$(cat "$T_TMP/ao.code")" = 200 ]

# Kill the scene's node mid-frame: the one whose log shows this frame's first tile.
BIG=(--scene small --width 160 --height 120 --seed 8 --spp 2 --rays 8)
"$DAPPLE" --server "$N1_URL" --quiet render "${BIG[@]}" -o "$T_TMP/single-big.pfm"
declare -A seen
for n in N1 N2 N3; do
    log_var="${n}_LOG"
    seen[$n]=$(before "${!log_var}")
done
"$DAPPLE" --quiet render --nodes "$LB" "${BIG[@]}" --tile-size 10 --in-flight 2 -o "$T_TMP/killed.pfm" \
    2>"$T_TMP/killed.err" &
client=$!
victim=""
for i in $(seq 1 500); do
    for n in N1 N2 N3; do
        log_var="${n}_LOG"
        [ "$(before "${!log_var}")" -gt "${seen[$n]}" ] && victim=$n
    done
    [ -n "$victim" ] && break
    sleep 0.02
done
check "the_frame_reached_a_node" [ -n "$victim" ]
pid_var="${victim:-N1}_PID"
kill -KILL "${!pid_var}"
wait "${!pid_var}" 2>/dev/null
crc=0
wait "$client" || crc=$?
took_over=0
for n in N1 N2 N3; do
    log_var="${n}_LOG"
    [ "$n" != "$victim" ] && [ "$(before "${!log_var}")" -gt "${seen[$n]}" ] && took_over=1
done
check "another_node_took_over_the_scenes_tiles" [ "$took_over" = 1 ]
check "frame_through_haproxy_survives_its_node_killed" [ "$crc" = 0 ]
check "frame_through_haproxy_with_its_node_killed_is_byte_identical" cmp "$T_TMP/single-big.pfm" "$T_TMP/killed.pfm"
[ "$crc" = 0 ] || cat "$T_TMP/killed.err" >&2
for n in N1 N2 N3; do
    pid_var="${n}_PID"
    [ "$n" != "$victim" ] && stop_server "${!pid_var}"
done
stop_server "$LB_PID"
t_done
