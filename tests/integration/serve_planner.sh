#!/usr/bin/env bash
# serve_planner.sh - accuracy-targeted renders over HTTP and on the command line
# (issue 15): target_rmse and time_budget_ms give a plan (X-Dapple-Plan says
# why), statistics with estimated_rmse and predicted_rmse; an unreachable
# target is a 422 naming target_rmse with the smallest reachable error; the
# accuracy curve has both modes' points and fit; bad fields are 400s naming
# them; the pilot runs in the render job (async failure, --max-render-seconds,
# the queue, DELETE); `dappled render` and `dapple render` take the same options.
. "$(dirname "$0")/lib.sh"
DAPPLE=${DAPPLE:-$(dirname "$DAPPLED")/dapple}

start_server S --no-default-scene --workers 2 || exit 1
post_json "$S_URL/v1/scenes?wait=1" "$SCENE_SMALL"
check "planner_scene_ready" [ "$CODE" = 201 -o "$CODE" = 200 ]
Q="scene=small&effect=ao&width=64&height=48&spp=1"

req GET "$S_URL/v1/render?$Q&target_rmse=0.03&format=json"
check "target_rmse_render_200" [ "$CODE" = 200 ]
check "target_rmse_plan_header_says_why" bash -c "grep -i '^x-dapple-plan:' '$HDRS' | grep -q 'planner: target_rmse 0.03: '"
check "target_rmse_stats_estimated_rmse" grep -q '"estimated_rmse":0\.[0-9]' "$BODY"
check "target_rmse_stats_predicted_rmse" grep -q '"predicted_rmse":0\.0[0-3]' "$BODY"
check "target_rmse_stats_pilot_seconds" grep -q '"pilot_seconds":' "$BODY"
check "target_rmse_planner_names_goal" grep -q '"planner":{"goal":"target_rmse","mode":"[a-z]*","rays":[0-9]' "$BODY"
EST=$(jget estimated_rmse)
check "target_rmse_estimate_near_target" python3 -c "import sys; e=float('$EST'); sys.exit(not 0.01 < e < 0.045)"

post_json "$S_URL/v1/renders" '{"scene":"small","effect":"ao","width":64,"height":48,"spp":1,"time_budget_ms":200,"format":"json"}'
check "time_budget_render_200" [ "$CODE" = 200 ]
check "time_budget_plan_header" bash -c "grep -i '^x-dapple-plan:' '$HDRS' | grep -q 'planner: time_budget_ms 200: '"

req GET "$S_URL/v1/render?$Q&target_rmse=0.00001"
check "impossible_target_is_422_naming_target_rmse" is_error 422 unprocessable target_rmse
check "impossible_target_names_the_smallest_error" grep -q 'smallest reachable error is [0-9.e-]* (.* predicted [0-9.e-]* s CPU' "$BODY"

# Async: the pilot runs in the job, so an unreachable target is the job's
# failed state, with the same error as the sync answer's 422.
req GET "$S_URL/v1/render?$Q&target_rmse=0.00001&async=true"
check "async_impossible_target_is_accepted_202" [ "$CODE" = 202 ]
JOB=$(jget job)
for i in $(seq 1 200); do
    req GET "$S_URL/v1/jobs/$JOB"
    case "$(jget state)" in queued | running) sleep 0.05 ;; *) break ;; esac
done
check "async_impossible_target_job_failed" grep -q '"state":"failed"' "$BODY"
check "async_impossible_target_error_names_target_rmse" \
    grep -q '"error":{"code":"unprocessable","message":"target_rmse 1e-05 is out of reach: the smallest reachable error is [0-9.e-]* (.*)","field":"target_rmse"}' "$BODY"

req GET "$S_URL/v1/render?$Q&target_rmse=0.02&rays=8"
check "target_rmse_with_rays_400_naming_rays" is_error 400 bad_request rays
req GET "$S_URL/v1/render?$Q&target_rmse=0.02&time_budget_ms=100"
check "target_and_budget_400" is_error 400 bad_request time_budget_ms
req GET "$S_URL/v1/render?$Q&target_rmse=-1"
check "negative_target_400" is_error 400 bad_request target_rmse
req GET "$S_URL/v1/render?$Q&time_budget_ms=nan"
check "nan_budget_400" is_error 400 bad_request time_budget_ms
req GET "$S_URL/v1/render?$Q&mode=fastest"
check "unknown_mode_400" is_error 400 bad_request mode

req GET "$S_URL/v1/render?$Q&mode=auto&rays=8&format=json"
check "mode_auto_200" [ "$CODE" = 200 ]
check "mode_auto_plan_says_which_and_why" bash -c "grep -i '^x-dapple-plan:' '$HDRS' | grep -q 'planner: mode auto at 8 rays: \(prefiltered\|ordinary\) at [0-9]* rays'"

req GET "$S_URL/v1/render?$Q&rays=8&estimate_error=true&format=json"
check "estimate_error_alone_200" [ "$CODE" = 200 ]
check "estimate_error_alone_has_estimate_no_planner" bash -c "grep -q '\"estimated_rmse\":' '$BODY' && ! grep -q planner '$BODY'"

req GET "$S_URL/v1/scenes/small/accuracy?effect=ao&width=64&height=48&spp=1"
check "accuracy_curve_200" [ "$CODE" = 200 ]
check "accuracy_curve_has_both_modes" grep -q '"modes":{"prefiltered":{"points":\[{"rays":4,.*"fit":\[{"rays":1,.*"ordinary":{"points":' "$BODY"
req GET "$S_URL/v1/scenes/small/accuracy?rays=4"
check "accuracy_curve_refuses_rays" is_error 400 bad_request rays
req GET "$S_URL/v1/scenes/nosuch/accuracy"
check "accuracy_unknown_scene_404" is_error 404 not_found

# The pilot is bounded like a render: --max-render-seconds stops it (a 413
# naming the flag), for a planned render and for the accuracy curve alike, and
# the server goes on serving. A 1024x1024 frame: at 1024 spp a planned
# pilot's scout alone traces 256 px x 1024 x 34 = 9M rays, and the accuracy
# curve's pilot at 16 spp about 4096 px x 16 x 238 = 16M: seconds on one core.
start_server L --no-default-scene --workers 2 --max-render-seconds 0.3 || exit 1
post_json "$L_URL/v1/scenes?wait=1" "$SCENE_SMALL"
BIG="effect=ao&width=1024&height=1024"
req GET "$L_URL/v1/render?scene=small&$BIG&spp=1024&target_rmse=0.002&format=json"
check "pilot_over_max_render_seconds_is_413" is_error 413 too_large
check "pilot_over_max_render_seconds_says_pilot" grep -q "max-render-seconds) and was stopped in the planner's pilot" "$BODY"
req GET "$L_URL/v1/scenes/small/accuracy?$BIG&spp=16"
check "accuracy_over_max_render_seconds_is_413" is_error 413 too_large
check "accuracy_over_max_render_seconds_names_flag" grep -q "max-render-seconds" "$BODY"
req GET "$L_URL/v1/render?$Q&target_rmse=0.03&format=json"
check "server_plans_again_after_stopped_pilots" [ "$CODE" = 200 ]
stop_server "$L_PID"
check "server_with_stopped_pilots_exits_0" [ $? = 0 ]

# A pilot holds its place in the queue (--queue 1: a render behind it is
# busy) and DELETE cancels it: the worker comes back and the next render runs.
start_server Q --no-default-scene --workers 1 --queue 1 --queue-wait 0 || exit 1
post_json "$Q_URL/v1/scenes?wait=1" "$SCENE_SMALL"
req GET "$Q_URL/v1/render?scene=small&$BIG&spp=1024&target_rmse=0.002&async=true"
check "planned_async_job_202" [ "$CODE" = 202 ]
JOB=$(jget job)
req GET "$Q_URL/v1/render?$Q&rays=4&format=json"
check "render_behind_a_running_pilot_is_busy" is_error 503 busy
req DELETE "$Q_URL/v1/jobs/$JOB"
check "planned_job_cancelled_during_its_pilot" grep -q '"state":"cancelled"' "$BODY"
for i in $(seq 1 200); do
    req GET "$Q_URL/healthz"
    [ "$(jget workers_busy)" = 0 ] && break
    sleep 0.05
done
check "cancelled_pilot_frees_its_worker" [ "$(jget workers_busy)" = 0 ]
req GET "$Q_URL/v1/render?$Q&rays=4&format=json"
check "render_after_a_cancelled_pilot_200" [ "$CODE" = 200 ]
stop_server "$Q_PID"
check "server_after_a_cancelled_pilot_exits_0" [ $? = 0 ]
# Shutdown with a pilot running: the drain cancels it (it is in no ring) and the server exits 0.
start_server D --no-default-scene --workers 1 --drain-seconds 0 || exit 1
post_json "$D_URL/v1/scenes?wait=1" "$SCENE_SMALL"
req GET "$D_URL/v1/render?scene=small&$BIG&spp=1024&target_rmse=0.002&async=true"
check "pilot_running_at_shutdown_202" [ "$CODE" = 202 ]
stop_server "$D_PID"
check "shutdown_cancels_a_running_pilot_exit_0" [ $? = 0 ]

# dappled render: the same fields as flags.
echo "$SCENE_SMALL" >"$T_TMP/small.json"
OUT=$("$DAPPLED" render "$T_TMP/small.json" -o "$T_TMP/t.pfm" --effect ao --width 64 --height 48 --spp 1 \
    --target-rmse 0.03 --threads 2 2>&1)
check "cli_target_rmse_prints_the_plan" bash -c "echo '$OUT' | grep -q '\"planner\":{\"goal\":\"target_rmse\"'"
check "cli_target_rmse_prints_estimate" bash -c "echo '$OUT' | grep -q '\"estimated_rmse\":0\.'"
"$DAPPLED" render "$T_TMP/small.json" -o "$T_TMP/t.pfm" --effect ao --width 64 --height 48 --spp 1 \
    --target-rmse 0.00001 --threads 2 >/dev/null 2>"$T_TMP/err"
check "cli_impossible_target_exit_2" [ $? = 2 ]
check "cli_impossible_target_names_field" grep -q '^dappled render: target_rmse: target_rmse 1e-05 is out of reach' "$T_TMP/err"

# dapple render: the client passes them on and prints the plan.
if [ -x "$DAPPLE" ]; then
    OUT=$("$DAPPLE" --server "$S_URL" render --scene small -o "$T_TMP/c.png" --effect ao --width 64 --height 48 \
        --spp 1 --target-rmse 0.03 2>&1)
    check "client_target_rmse_prints_error_line" bash -c "echo \"\$1\" | grep -q '^error: estimated rmse 0\.[0-9]* (noise' " _ "$OUT"
    check "client_target_rmse_prints_planner_line" bash -c "echo \"\$1\" | grep -q '^planner: target_rmse: [a-z]* at [0-9]* rays'" _ "$OUT"
    OUT=$("$DAPPLE" --server "$S_URL" render --scene small -o "$T_TMP/c.png" --effect ao --width 64 --height 48 \
        --spp 1 --mode auto --rays 8 2>&1)
    check "client_mode_auto_prints_planner_line" bash -c "echo \"\$1\" | grep -q '^planner: mode_auto: '" _ "$OUT"
else
    fail "client_binary_missing" "$DAPPLE"
fi
stop_server "$S_PID"
check "planner_server_exits_0" [ $? = 0 ]
t_done
