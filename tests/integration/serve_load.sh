#!/usr/bin/env bash
# serve_load.sh - the scheduler under load: 32 concurrent renders while
# /healthz keeps answering fast; a small render is not stuck behind a long one;
# cancel (DELETE or a client hanging up) frees the worker; DELETE of a scene
# during a render lets the render finish.
. "$(dirname "$0")/lib.sh"

busy_workers() { curl -s --max-time 2 "$1/healthz" | grep -o '"workers_busy":[0-9]*' | cut -d: -f2; }
ms() { date +%s%3N; }

start_server S --no-default-scene --workers 2 || exit 1
U=$S_URL
post_json "$U/v1/scenes?wait=1" "$SCENE_SMALL"
check setup_scene_ready [ "$CODE" = 201 ]

# 32 concurrent renders, /healthz polled meanwhile.
CURLS=()
R='{"scene":"small","width":128,"height":128,"spp":2,"rays":12,"seed":3}'
for i in $(seq 1 32); do
    curl -s -o "$T_TMP/c$i.png" -w '%{http_code}\n' --max-time 120 -H 'Content-Type: application/json' \
        --data-binary "$R" "$U/v1/renders" >"$T_TMP/c$i.code" &
    CURLS+=($!)
done
sleep 0.1
: >"$T_TMP/hz"
BUSY_DURING=$(busy_workers "$U")
running() { for p in "${CURLS[@]}"; do kill -0 "$p" 2>/dev/null && return 0; done; return 1; }
t0=$(ms)
while running && [ "$(wc -l <"$T_TMP/hz")" -lt 400 ]; do
    curl -s -o /dev/null -w '%{time_total} %{http_code}\n' --max-time 5 "$U/healthz" >>"$T_TMP/hz"
    sleep 0.02
done
wait "${CURLS[@]}"
t1=$(ms)
N=$(wc -l <"$T_TMP/hz")
check all_32_renders_200 [ "$(cat "$T_TMP"/c*.code | grep -c '^200$')" = 32 ]
check all_32_images_identical bash -c "for i in \$(seq 2 32); do cmp -s $T_TMP/c1.png $T_TMP/c\$i.png || exit 1; done"
check healthz_all_200_under_load [ "$(grep -c ' 200$' "$T_TMP/hz")" = "$N" -a "$N" -ge 10 ]
P50=$(sort -n "$T_TMP/hz" | awk -v n="$N" 'NR==int((n+1)/2){printf "%d", $1*1e6}')
P99=$(sort -n "$T_TMP/hz" | awk -v n="$N" 'NR==int(n*0.99+0.999){printf "%d", $1*1e6}')
MAX=$(sort -n "$T_TMP/hz" | awk 'END{printf "%d", $1*1e6}')
echo "# 32 concurrent 128x128 renders in $((t1 - t0)) ms (workers busy: ${BUSY_DURING:-?}); /healthz x$N meanwhile: median ${P50} us, p99 ${P99} us, max ${MAX} us"
check workers_busy_during_load [ "${BUSY_DURING:-0}" -ge 1 ]
check healthz_median_under_20ms [ "$P50" -lt 20000 ]
check healthz_max_under_250ms [ "$MAX" -lt 250000 ]
stop_server "$S_PID"

# One worker from here on: the scheduler, not spare cores, must keep things moving.
start_server W --no-default-scene --workers 1 || exit 1
U=$W_URL
post_json "$U/v1/scenes?wait=1" "$SCENE_SMALL"
LONG='{"scene":"small","width":400,"height":400,"spp":16,"rays":64,"async":true}'

post_json "$U/v1/renders" "$LONG"
J=$(jget job)
sleep 0.3
t0=$(ms)
post_json "$U/v1/renders" '{"scene":"small","width":16,"height":16,"spp":1,"rays":4}'
t1=$(ms)
echo "# small render behind a long one on one worker: $((t1 - t0)) ms"
check small_render_not_stuck_behind_long [ "$CODE" = 200 -a $((t1 - t0)) -lt 1000 ]
req GET "$U/v1/jobs/$J"
check long_job_running_with_progress bash -c "grep -q '\"state\":\"running\"' $BODY && grep -q '\"progress\":0\.[0-9]*' $BODY"
t0=$(ms)
req DELETE "$U/v1/jobs/$J"
check delete_running_job_cancelled [ "$CODE" = 200 -a "$(jget state)" = cancelled ]
for i in $(seq 1 100); do [ "$(busy_workers "$U")" = 0 ] && break; sleep 0.01; done
t1=$(ms)
echo "# worker free $((t1 - t0)) ms after DELETE"
check cancel_frees_worker_within_200ms [ "$(busy_workers "$U")" = 0 -a $((t1 - t0)) -lt 200 ]
req GET "$U/v1/jobs/$J"
check cancelled_job_stays_cancelled [ "$(jget state)" = cancelled ]

# A client hanging up cancels its render.
curl -s -o /dev/null --max-time 0.4 -H 'Content-Type: application/json' \
    --data-binary '{"scene":"small","width":400,"height":400,"spp":16,"rays":64}' "$U/v1/renders"
t0=$(ms)
for i in $(seq 1 100); do [ "$(busy_workers "$U")" = 0 ] && break; sleep 0.01; done
t1=$(ms)
echo "# worker free $((t1 - t0)) ms after the client hung up"
check disconnect_cancels_render [ "$(busy_workers "$U")" = 0 -a $((t1 - t0)) -lt 300 ]
req GET "$U/metrics"
check disconnect_counted_cancelled grep -q '^dapple_jobs{state="running"} 0$' "$BODY"

# DELETE a scene while a render uses it: the render finishes, the scene is gone.
curl -s -o "$T_TMP/d.png" -w '%{http_code}' --max-time 60 -H 'Content-Type: application/json' \
    --data-binary '{"scene":"small","width":128,"height":128,"spp":4,"rays":16}' "$U/v1/renders" >"$T_TMP/d.code" &
BG=$!
sleep 0.3
req DELETE "$U/v1/scenes/small"
check delete_during_render_204 [ "$CODE" = 204 ]
req GET "$U/v1/scenes/small"
check deleted_scene_gone_at_once is_error 404 not_found
wait $BG
check render_on_deleted_scene_finishes bash -c "[ \$(cat $T_TMP/d.code) = 200 ] && head -c 4 $T_TMP/d.png | grep -q PNG"
for i in $(seq 1 50); do req GET "$U/metrics"; grep -q '^dapple_scene_bytes 0$' "$BODY" && break; sleep 0.02; done
check scene_memory_freed_after_last_render grep -q '^dapple_scene_bytes 0$' "$BODY"
stop_server "$W_PID"
check sigterm_exit_0 [ $? = 0 ]
t_done
