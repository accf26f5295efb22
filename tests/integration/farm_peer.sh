#!/usr/bin/env bash
# farm_peer.sh - `dappled serve --peer URL`: a daemon asks its peers for a
# scene's prefiltered file before building it, in order, past a peer that is
# down; what comes is verified, rendered byte-identically and written to its
# cache; a peer that hangs is given up after --peer-timeout; a file over
# --max-file-bytes, or a peer that lacks the scene, means the scene is built.
. "$(dirname "$0")/lib.sh"

start_server A --no-default-scene --workers 2 || exit 1
post_json "$A_URL/v1/scenes?wait=1" "$SCENE_SMALL"
ID=$(jget id)
check "first_daemon_builds" grep -q '"source":"built"' "$BODY"

# A free port nobody listens on: a peer that is down.
DEAD="http://127.0.0.1:$((20000 + RANDOM % 40000))"
CACHE="$T_TMP/cache"
start_server B --no-default-scene --workers 2 --peer "$DEAD" --peer "$A_URL/" --cache-dir "$CACHE" || exit 1
post_json "$B_URL/v1/scenes?wait=1" "$SCENE_SMALL"
check "peer_daemon_fetches_instead_of_building" grep -q '"source":"peer"' "$BODY"
check "peer_fetch_is_the_same_id" [ "$(jget id)" = "$ID" ]
check "peer_that_is_down_is_logged_and_passed" grep -q 'peer did not provide the scene' "$B_LOG"
check "peer_fetch_is_logged" grep -q 'scene fetched from a peer' "$B_LOG"
same_renders() {
    local q ok=0
    for q in "effect=shadow&width=48&height=36&seed=5" "effect=ao&mode=ordinary&width=40&height=30&rays=4"; do
        curl -s -o "$T_TMP/r1" "$A_URL/v1/render?scene=$ID&$q"
        curl -s -o "$T_TMP/r2" "$1/v1/render?scene=$ID&$q"
        [ -s "$T_TMP/r1" ] && cmp -s "$T_TMP/r1" "$T_TMP/r2" || ok=1
    done
    return $ok
}
check "peer_fetched_scene_renders_byte_identical" same_renders "$B_URL"
wait_file() {
    local i
    for i in $(seq 1 200); do [ -s "$1" ] && return 0; sleep 0.05; done
    return 1
}
check "peer_fetched_file_goes_into_the_cache" wait_file "$CACHE/$ID.dapple"
start_server C --no-default-scene --workers 2 --cache-dir "$CACHE" || exit 1
post_json "$C_URL/v1/scenes?wait=1" "$SCENE_SMALL"
check "peer_fetched_cache_file_maps_elsewhere" grep -q '"source":"cache"' "$BODY"

# A peer that hangs (stopped: the kernel still accepts its connections, it
# never answers) is given up after --peer-timeout and the next peer asked.
start_server H --no-default-scene --workers 1 || exit 1
kill -STOP "$H_PID"
start_server E --no-default-scene --workers 2 --peer "$H_URL" --peer "$A_URL" --peer-timeout 1 || exit 1
post_json "$E_URL/v1/scenes?wait=1" "$SCENE_SMALL"
check "hanging_peer_is_given_up_and_the_next_asked" grep -q '"source":"peer"' "$BODY"
check "hanging_peer_is_logged" grep -q "peer did not provide the scene: Operation timed out" "$E_LOG"
kill -CONT "$H_PID"

# Bounded: A's file is far over 1K.
start_server D --no-default-scene --workers 2 --peer "$A_URL" --max-file-bytes 1K || exit 1
post_json "$D_URL/v1/scenes?wait=1" "$SCENE_SMALL"
check "peer_file_over_max_file_bytes_is_refused_and_built" grep -q '"source":"built"' "$BODY"
check "peer_file_over_max_file_bytes_is_logged" grep -q 'larger than --max-file-bytes' "$D_LOG"
# A peer without the scene: a 404, then built.
post_json "$B_URL/v1/scenes?wait=1" "$SCENE_AO"
check "scene_no_peer_has_is_built" grep -q '"source":"built"' "$BODY"
check "peer_without_the_scene_is_a_404" grep -q 'HTTP 404' "$B_LOG"

timeout 10 "$DAPPLED" serve --listen 127.0.0.1:0 --peer ftp://x --no-default-scene >/dev/null 2>"$T_TMP/bad.err"
check "peer_flag_must_be_http" grep -q -- '--peer: must be an http' "$T_TMP/bad.err"
for v in A B C D E H; do
    pid_var="${v}_PID"
    check "daemon_${v}_exits_cleanly" stop_server "${!pid_var}"
done
t_done
