#!/usr/bin/env bash
# serve_shutdown.sh - SIGTERM during a render: the listening socket closes at
# once, the render in flight finishes and is answered, the process exits 0;
# with a short --drain-seconds a long render is cancelled (503) instead.
. "$(dirname "$0")/lib.sh"

# jobs_at URL N: waits (5 s at most) until the server holds N jobs, queued or
# running: the requests sent in the background have arrived, so a signal
# cannot beat them to the listening socket.
jobs_at() {
    local i q r
    for i in $(seq 1 100); do
        req GET "$1/healthz" --max-time 2
        q=$(jget jobs_queued) r=$(jget jobs_running)
        [ $((${q:-0} + ${r:-0})) -ge "$2" ] && return 0
        sleep 0.05
    done
    return 1
}

start_server S --no-default-scene --workers 2 --drain-seconds 20 || exit 1
U=$S_URL
post_json "$U/v1/scenes?wait=1" "$SCENE_SMALL"
check setup_scene_ready [ "$CODE" = 201 ]
curl -s -o "$T_TMP/r.png" -w '%{http_code}' --max-time 60 -H 'Content-Type: application/json' \
    --data-binary '{"scene":"small","width":256,"height":256,"spp":4,"rays":32}' "$U/v1/renders" >"$T_TMP/r.code" &
BG=$!
check render_in_flight_before_the_signal jobs_at "$U" 1
kill -TERM "$S_PID"
# The listener closes at once: within a second, a connection is refused (curl's 7).
for i in $(seq 1 20); do
    sleep 0.05
    rc=0; curl -s -o /dev/null --max-time 2 "$U/healthz" || rc=$?
    [ "$rc" = 7 ] && break
done
check new_connections_refused_while_draining [ "$rc" = 7 ]
wait "$BG"
check render_in_flight_finishes_200 bash -c "[ \$(cat $T_TMP/r.code) = 200 ] && head -c 4 $T_TMP/r.png | grep -q PNG"
rc=0; wait "$S_PID" || rc=$?
check graceful_exit_0 [ "$rc" = 0 ]
check shutdown_logged grep -q '"msg":"stopped"' "$S_LOG"

start_server D --no-default-scene --workers 1 --drain-seconds 0.3 || exit 1
U=$D_URL
post_json "$U/v1/scenes?wait=1" "$SCENE_SMALL"
post_json "$U/v1/renders" '{"scene":"small","width":1024,"height":1024,"spp":16,"rays":32,"async":true}'
J=$(jget job)
curl -s -o "$T_TMP/l.json" -w '%{http_code}' --max-time 60 -H 'Content-Type: application/json' \
    --data-binary '{"scene":"small","width":1024,"height":1024,"spp":16,"rays":32}' "$U/v1/renders" >"$T_TMP/l.code" &
BG=$!
check both_renders_in_before_the_signal jobs_at "$U" 2
t0=$(date +%s%3N)
kill -TERM "$D_PID"
rc=0; wait "$D_PID" || rc=$?
t1=$(date +%s%3N)
wait "$BG"
echo "# exit $((t1 - t0)) ms after SIGTERM with --drain-seconds 0.3"
check drain_timeout_exit_0 [ "$rc" = 0 ]
check drain_timeout_within_3s [ $((t1 - t0)) -lt 3000 ]
check cancelled_sync_render_answered_503 bash -c "[ \$(cat $T_TMP/l.code) = 503 ] && grep -q '\"code\":\"busy\"' $T_TMP/l.json"

# SIGINT works the same way.
start_server I --no-default-scene --workers 1 || exit 1
rc=0; stop_server "$I_PID" INT || rc=$?
check sigint_exit_0 [ "$rc" = 0 ]
t_done
