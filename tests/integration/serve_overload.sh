#!/usr/bin/env bash
# serve_overload.sh - a full queue does not starve the renders (issue 18):
# clients that ignore Retry-After and retry at once (dapple_httpload
# --retry-at-once) at three times the queue bound keep the server finishing
# renders (counted from /metrics) at a good share of its rate at the bound,
# a polite second client from another address is not shut out, /healthz stays
# fast, and the server is idle again as soon as the load stops. Also: the
# waiting room's 503 after --queue-wait, --queue-wait 0's immediate 503, and
# the probe-only connections past --max-connections-per-ip. Bounds are
# generous and relative to the same run's baseline: the machine may be shared.
. "$(dirname "$0")/lib.sh"

HL=${HTTPLOAD:-$(dirname "$DAPPLED")/dapple_httpload}
if [ ! -x "$HL" ]; then
    skip overload_tests "no dapple_httpload at $HL (make build/dapple_httpload)"
    exit 0
fi
ms() { date +%s%3N; }
metric() { curl -s --max-time 5 "$1/metrics" | awk -v k="$2" '$1 == k {print $2}'; }
field() { grep -oE "\"$1\":[0-9.]+" "$2" | head -1 | cut -d: -f2; }

Q=8
start_server S --no-default-scene --workers 2 --queue $Q --quiet || exit 1
U=$S_URL
PORT=${U##*:}
post_json "$U/v1/scenes?wait=1" "$SCENE_SMALL"
check setup_scene_ready [ "$CODE" = 201 ]
echo '{"scene":"small","effect":"ao","width":48,"height":48,"spp":1,"rays":4,"format":"png"}' >"$T_TMP/r.json"
"$HL" --port "$PORT" --body "$T_TMP/r.json" --clients 2 --requests 20 >/dev/null # warm-up

# Baseline: as many hammering clients as the queue holds.
n0=$(metric "$U" dapple_render_seconds_count)
"$HL" --port "$PORT" --body "$T_TMP/r.json" --clients $Q --requests 100000 --max-seconds 3 --retry-at-once >"$T_TMP/base.json"
n1=$(metric "$U" dapple_render_seconds_count)
BASE=$(( (n1 - n0) / 3 ))

# Three times the queue bound, a polite client on 127.0.0.2, /healthz polled.
"$HL" --port "$PORT" --body "$T_TMP/r.json" --clients 1 --requests 100000 --max-seconds 3 --source 127.0.0.2 \
    --honor-retry-after >"$T_TMP/polite.json" &
POLITE=$!
: >"$T_TMP/hz"
( for i in $(seq 1 30); do curl -s -o /dev/null -w '%{time_total} %{http_code}\n' --max-time 5 "$U/healthz"; sleep 0.1; done >"$T_TMP/hz" ) &
HZ=$!
n0=$(metric "$U" dapple_render_seconds_count)
"$HL" --port "$PORT" --body "$T_TMP/r.json" --clients $((3 * Q)) --requests 100000 --max-seconds 4 --retry-at-once \
    >"$T_TMP/over.json"
n1=$(metric "$U" dapple_render_seconds_count)
t_stop=$(ms)
wait $POLITE $HZ
OVER=$(( (n1 - n0) / 4 ))
echo "# renders/s from /metrics: $BASE at $Q connections, $OVER at $((3 * Q)) (+1 polite); 503/s at 3x: $(field busy_per_second "$T_TMP/over.json")"
check overload_keeps_finishing_renders [ "$OVER" -gt 0 -a $((OVER * 2)) -ge "$BASE" ]
check overload_503s_do_not_spin [ "$(field busy "$T_TMP/over.json")" -lt $((20 * 3 * Q)) ]
PO=$(field ok "$T_TMP/polite.json")
PB=$(field busy "$T_TMP/polite.json")
echo "# polite client beside the overload: $PO renders, $PB 503s, p50 $(field p50_ms "$T_TMP/polite.json") ms"
check polite_client_not_shut_out [ "${PO:-0}" -ge 5 -a "${PB:-1}" = 0 ]
N=$(wc -l <"$T_TMP/hz")
MAXHZ=$(sort -n "$T_TMP/hz" | awk 'END{printf "%d", $1*1e3}')
MEDHZ=$(sort -n "$T_TMP/hz" | awk -v n="$N" 'NR==int((n+1)/2){printf "%d", $1*1e3}')
echo "# /healthz x$N under overload: median $MEDHZ ms, max $MAXHZ ms"
check healthz_200_under_overload [ "$N" -ge 10 -a "$(grep -c ' 200$' "$T_TMP/hz")" = "$N" ]
check healthz_fast_under_overload [ "$MEDHZ" -lt 50 -a "$MAXHZ" -lt 1000 ]
# Recovery: the waiting room and the queue empty at once, and a render is answered.
for i in $(seq 1 50); do
    [ "$(metric "$U" dapple_queue_waiting)" = 0 ] && [ "$(metric "$U" 'dapple_jobs{state="queued"}')" = 0 ] && break
    sleep 0.05
done
t_idle=$(ms)
echo "# queue and waiting room empty $((t_idle - t_stop)) ms after the load stopped"
check recovers_when_load_stops [ "$(metric "$U" dapple_queue_waiting)" = 0 -a $((t_idle - t_stop)) -lt 2500 ]
t0=$(ms)
post_json "$U/v1/renders" '{"scene":"small","width":16,"height":16,"spp":1,"rays":4}'
echo "# a render right after: $(( $(ms) - t0 )) ms"
check render_answered_after_overload [ "$CODE" = 200 -a $(( $(ms) - t0 )) -lt 2000 ]
req GET "$U/metrics"
check metrics_count_queue_waits grep -q '^dapple_queue_waits_total{outcome="admitted"} [1-9]' "$BODY"
stop_server "$S_PID"
rc=$?
check overload_server_exits_0 [ $rc = 0 ]
[ $rc = 0 ] || sed -n '1,60p' "$S_LOG" | sed 's/^/# server: /' # a sanitizer's report, if any

# The waiting room: a sync render waits its --queue-wait for the one slot, then 503.
start_server W --no-default-scene --workers 1 --queue 1 --queue-wait 0.4 || exit 1
U=$W_URL
post_json "$U/v1/scenes?wait=1" "$SCENE_SMALL"
post_json "$U/v1/renders" '{"scene":"small","width":400,"height":400,"spp":16,"rays":64,"async":true}'
J=$(jget job)
t0=$(ms)
post_json "$U/v1/renders" '{"scene":"small","width":16,"height":16,"spp":1,"rays":4}'
t1=$(ms)
echo "# render behind a full queue: $CODE after $((t1 - t0)) ms (--queue-wait 0.4)"
check queue_wait_then_503 is_error 503 busy
check queue_wait_503_has_retry_after [ -n "$(header Retry-After)" ]
check queue_wait_waited [ $((t1 - t0)) -ge 350 -a $((t1 - t0)) -lt 3000 ]
check queue_wait_message_names_flag grep -q -- '--queue-wait' "$BODY"
post_json "$U/v1/renders" '{"scene":"small","width":16,"height":16,"spp":1,"rays":4,"async":true}'
check async_render_503_at_once_when_full is_error 503 busy
# A waiting render gets the slot when it frees.
curl -s -o "$T_TMP/w.png" -w '%{http_code}' --max-time 30 -H 'Content-Type: application/json' \
    --data-binary '{"scene":"small","width":16,"height":16,"spp":1,"rays":4}' "$U/v1/renders" >"$T_TMP/w.code" &
BG=$!
sleep 0.1
req DELETE "$U/v1/jobs/$J"
wait $BG
check waiting_render_admitted_when_slot_frees [ "$(cat "$T_TMP/w.code")" = 200 ]
req GET "$U/metrics"
check metrics_count_expired_wait grep -q '^dapple_queue_waits_total{outcome="expired"} 1$' "$BODY"
stop_server "$W_PID"

# --queue-wait 0: the 503 comes at once, as before the waiting room.
start_server Z --no-default-scene --workers 1 --queue 1 --queue-wait 0 || exit 1
U=$Z_URL
post_json "$U/v1/scenes?wait=1" "$SCENE_SMALL"
post_json "$U/v1/renders" '{"scene":"small","width":400,"height":400,"spp":16,"rays":64,"async":true}'
t0=$(ms)
post_json "$U/v1/renders" '{"scene":"small","width":16,"height":16,"spp":1,"rays":4}'
check queue_wait_0_503_at_once bash -c "[ $CODE = 503 ] && [ $(( $(ms) - t0 )) -lt 300 ]"
stop_server "$Z_PID"

# Probe-only connections: an address holding its --max-connections-per-ip share
# still gets /healthz and /metrics; anything else gets a 503 that closes.
start_server P --no-default-scene --max-connections-per-ip 4 || exit 1
U=$P_URL
PORT=${U##*:}
FDS=()
for i in 1 2 3 4; do exec {fd}<>"/dev/tcp/127.0.0.1/$PORT" && FDS+=("$fd"); done
sleep 0.1
req GET "$U/healthz"
check healthz_answered_past_per_ip_limit [ "$CODE" = 200 ]
req GET "$U/metrics"
check metrics_answered_past_per_ip_limit [ "$CODE" = 200 ]
req GET "$U/v1/scenes"
check other_route_past_per_ip_limit_503 is_error 503 busy
check past_per_ip_limit_503_closes bash -c "grep -qi '^connection: close' $HDRS"
for fd in "${FDS[@]}"; do exec {fd}>&-; done
sleep 0.1
req GET "$U/v1/scenes"
check per_ip_share_back_after_close [ "$CODE" = 200 ]
stop_server "$P_PID"

# Bad flag values name the flag.
"$DAPPLED" serve --queue-wait -1 2>"$T_TMP/err" >/dev/null
check queue_wait_negative_refused bash -c "[ $? = 2 ] && grep -q -- '--queue-wait' $T_TMP/err"
"$DAPPLED" serve --queue-wait abc 2>"$T_TMP/err" >/dev/null
check queue_wait_garbage_refused grep -q -- '--queue-wait' "$T_TMP/err"
t_done
