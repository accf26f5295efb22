#!/usr/bin/env bash
# client_cli.sh - the `dapple` command against a real dappled serve: every
# command, the bytes it writes equal to what the server sends, the progress bar
# on a pseudo-terminal (util-linux `script`) and none on a pipe, SIGINT during a
# render cancelling the server job and freeing the worker, the exit statuses
# (0 ok, 1 the server said no, 2 usage, 3 unreachable) with their messages, and
# the headers it sends (Content-Type, Host, Authorization) as a server sees them.
. "$(dirname "$0")/lib.sh"
DAPPLE=${DAPPLE:-$(dirname "$DAPPLED")/dapple}
[ -x "$DAPPLE" ] || { fail client_binary_built "$DAPPLE missing"; exit 1; }

SCN="$T_TMP/small.json"
echo "$SCENE_SMALL" >"$SCN"
start_server S --no-default-scene --workers 2 --scene "$SCN" || exit 1
wait_ready "$S_URL" 200
export DAPPLE_SERVER=$S_URL
unset DAPPLE_TOKEN
OUT="$T_TMP/out"
ERR="$T_TMP/err"
# d ARGS...: runs dapple, stdout in $OUT, stderr in $ERR, exit status in $RC.
d() {
    RC=0
    "$DAPPLE" "$@" >"$OUT" 2>"$ERR" || RC=$?
}
has() { grep -q -- "$1" "${2:-$OUT}"; }

# --help everywhere, usage errors are 2.
d --help
check help_lists_every_command bash -c "[ $RC = 0 ] && for c in scenes 'scene add' 'scene show' 'scene rm' 'scene pull' 'scene push' render compare; do grep -q \"\$c\" $OUT || exit 1; done"
helps=0
for c in scenes scene "scene add" "scene show" "scene rm" "scene pull" "scene push" render compare; do
    # shellcheck disable=SC2086
    d $c --help
    [ "$RC" = 0 ] && has usage: || { helps=1; echo "  $c --help: rc $RC" >&2; }
done
check help_on_every_command [ "$helps" = 0 ]
d
check no_command_is_usage_2 [ "$RC" = 2 ] && check usage_error_names_help has "dapple --help" "$ERR"
d frobnicate
check unknown_command_is_usage_2 [ "$RC" = 2 ]
d render --scene small
check render_without_output_is_usage_2 [ "$RC" = 2 ]
d render --scene small -o "$T_TMP/x.png" --width abc
check render_non_number_is_usage_2 [ "$RC" = 2 ]
d render --scene small -o "$T_TMP/x.jpg"
check render_unknown_extension_is_usage_2 bash -c "[ $RC = 2 ] && grep -q 'png, .exr, .tiff or .pfm' $ERR"
d render --scene small -o "$T_TMP/x.exr" --nodes http://127.0.0.1:9 --target-rmse 0.01
check render_nodes_refuses_a_planner_goal bash -c "[ $RC = 2 ] && grep -q 'no --target-rmse' $ERR"
d render --scene small -o "$T_TMP/x.exr" --nodes http://127.0.0.1:9 --mode auto
check render_nodes_refuses_mode_auto [ "$RC" = 2 ]
d scenes --timeout soon
check bad_timeout_is_usage_2 [ "$RC" = 2 ]
d scene show
check scene_show_without_id_is_usage_2 [ "$RC" = 2 ]

# Unreachable: nothing listens (a port just freed), or a listener that never answers.
d --server http://127.0.0.1:9 scenes
check server_down_is_exit_3 bash -c "[ $RC = 3 ] && grep -q 'cannot reach http://127.0.0.1:9/v1/scenes' $ERR"
DAPPLE_SERVER=http://127.0.0.1:9 d render --scene small -o "$T_TMP/x.png"
check dapple_server_env_is_used bash -c "[ $RC = 3 ] && grep -q '127.0.0.1:9' $ERR"

# Scenes.
d scenes
check scenes_table_has_small_ready bash -c "[ $RC = 0 ] && head -1 $OUT | grep -q '^NAME.*STATE.*TRIANGLES' && grep -Eq '^small +ready +[1-9][0-9]* ' $OUT"
ID=$(curl -s "$S_URL/v1/scenes/small" | grep -o '"id":"[0-9a-f]*"' | head -1 | cut -d'"' -f4)
check scenes_table_shows_full_id has "$ID"
d scenes --json
check scenes_json_is_the_server_list bash -c "[ $RC = 0 ] && grep -q '\"scenes\"' $OUT && grep -q '\"id\":[[:space:]]*\"$ID\"' $OUT"
d scene show small
check scene_show_by_name bash -c "[ $RC = 0 ] && grep -q '^id  *$ID' $OUT && grep -Eq '^triangles +[1-9]' $OUT && grep -q '^prefilter   cube3' $OUT"
d scene show "$ID" --json
check scene_show_json_by_id bash -c "[ $RC = 0 ] && grep -q '\"state\":[[:space:]]*\"ready\"' $OUT"
d scene show no-such-scene
check bad_scene_id_is_exit_1_with_code bash -c "[ $RC = 1 ] && grep -q 'server said 404 not_found' $ERR"

echo "$SCENE_OPAQUE" >"$T_TMP/opaque.json"
d scene add "$T_TMP/opaque.json" --wait
OID=$(awk '{print $1}' "$OUT")
check scene_add_wait_is_ready bash -c "[ $RC = 0 ] && grep -Eq '^[0-9a-f]{64} ready opaque$' $OUT"
d scene add "$T_TMP/opaque.json" --json
check scene_add_again_same_id bash -c "[ $RC = 0 ] && grep -q '\"id\":[[:space:]]*\"$OID\"' $OUT"
echo "$SCENE_AO" >"$T_TMP/ao.json"
d scene add "$T_TMP/ao.json"
check scene_add_without_wait_answers_at_once bash -c "[ $RC = 0 ] && grep -Eq '^[0-9a-f]{64} (loading|prefiltering|ready)( aoonly)?$' $OUT"
echo '{"name":"bad","geometry":[{"procedural":"ground","opacity":1.5}]}' >"$T_TMP/bad.json"
d scene add "$T_TMP/bad.json" --wait
check bad_scene_is_exit_1_naming_field bash -c "[ $RC = 1 ] && grep -q 'bad_request' $ERR && grep -q 'geometry\[0\].opacity' $ERR"
d scene add "$T_TMP/missing.json"
check scene_add_missing_file_is_exit_1 bash -c "[ $RC = 1 ] && grep -q 'cannot open' $ERR"

# Renders: the file holds exactly the bytes the server sends for the same request.
d render --scene small --effect shadow --width 40 --height 30 --spp 2 --rays 4 --seed 3 -o "$T_TMP/r.png"
check render_png_exit_0 [ "$RC" = 0 ] && check render_writes_png is_png "$T_TMP/r.png"
check render_summary_counts_camera_rays bash -c "grep -q '^wrote $T_TMP/r.png (png, [0-9]* bytes)' $OUT && grep -q ' 2400 camera rays' $OUT && grep -q '^plan: ran: camera rays' $OUT"
post_json "$S_URL/v1/renders" '{"scene":"small","effect":"shadow","width":40,"height":30,"spp":2,"rays":4,"seed":3,"format":"png"}'
check render_bytes_equal_server_sync_render cmp -s "$BODY" "$T_TMP/r.png"
check render_on_pipe_draws_no_progress [ ! -s "$ERR" ]
for f in exr tiff pfm; do
    d render --scene small --width 16 --height 12 --spp 1 --rays 2 -o "$T_TMP/r.$f"
    [ "$RC" = 0 ] || echo "  $f: rc $RC $(cat "$ERR")" >&2
done
check render_exr_by_extension [ "$(head -c 4 "$T_TMP/r.exr" | od -An -tx1 | tr -d ' \n')" = 762f3101 ]
check render_tiff_by_extension bash -c "head -c 2 $T_TMP/r.tiff | grep -Eq 'II|MM'"
check render_pfm_by_extension bash -c "head -c 2 $T_TMP/r.pfm | grep -q Pf"
d render --scene small --width 16 --height 12 --spp 1 --rays 2 --mode ordinary --effect ao --camera-eye 0,3,7 --camera-fov 30 --tile 4,2,8,6 -o "$T_TMP/t.pfm" --json
check render_json_summary bash -c "[ $RC = 0 ] && grep -q '\"file\":\"$T_TMP/t.pfm\"' $OUT && grep -q '\"camera_rays\":48,' $OUT && grep -q '\"mode\":\"ordinary\"' $OUT && grep -q '\"plan\":\"ran:' $OUT"
check render_tile_is_tile_sized bash -c "head -2 $T_TMP/t.pfm | tail -1 | grep -q '^8 6'"
d render --scene small --width 16 --height 12 -o "$T_TMP/q.png" --quiet
check render_quiet_prints_nothing bash -c "[ $RC = 0 ] && [ ! -s $OUT ] && [ ! -s $ERR ] && [ -s $T_TMP/q.png ]"
d render --scene small --width 0 -o "$T_TMP/z.png"
check render_bad_field_is_exit_1_naming_it bash -c "[ $RC = 1 ] && grep -q 'server said 400 bad_request' $ERR && grep -q '(field width)' $ERR && [ ! -e $T_TMP/z.png ]"
d render --scene nope -o "$T_TMP/z.png"
check render_bad_scene_is_exit_1 bash -c "[ $RC = 1 ] && grep -q 'not_found' $ERR"

# The progress bar: on a pseudo-terminal, yes (carriage returns, percent, rate, ETA); on a pipe, no.
if command -v script >/dev/null 2>&1; then
    script -qec "$DAPPLE render --scene small --width 160 --height 120 --spp 4 --rays 16 -o $T_TMP/p.png" /dev/null >"$T_TMP/pty.txt" 2>&1
    check progress_bar_on_a_terminal bash -c "tr '\r' '\n' <$T_TMP/pty.txt | grep -Eq '^\[#*-*\] +[0-9]+%  [0-9.]+ (k|M)?px/s +ETA [0-9-]+:[0-9-]+' && grep -q \$'\r' $T_TMP/pty.txt && tr '\r' '\n' <$T_TMP/pty.txt | grep -q '100%'"
    script -qec "$DAPPLE render --scene small --width 160 --height 120 --spp 4 --rays 16 -o $T_TMP/p.png --quiet" /dev/null >"$T_TMP/pty2.txt" 2>&1
    check no_progress_bar_with_quiet_on_a_terminal bash -c "! grep -q 'ETA' $T_TMP/pty2.txt"
else
    skip progress_bar_on_a_terminal "util-linux script is not installed"
fi
"$DAPPLE" render --scene small --width 160 --height 120 --spp 4 --rays 16 -o "$T_TMP/p2.png" 2>"$T_TMP/pipe.err" | cat >/dev/null
check no_progress_bar_on_a_pipe bash -c "[ ! -s $T_TMP/pipe.err ]"

# SIGINT during a render cancels the job on the server and frees the workers; exit 130.
# (4e8 rays: long enough to be running, under a server's per-request ray limit)
"$DAPPLE" render --scene small --width 1024 --height 768 --spp 16 --rays 32 -o "$T_TMP/big.png" >"$OUT" 2>"$ERR" &
DP=$!
for i in $(seq 1 100); do curl -s "$S_URL/healthz" | grep -q '"jobs_running":1' && break; sleep 0.05; done
kill -INT "$DP"
RC=0
wait "$DP" || RC=$?
JOB=$(sed -n 's/^dapple: interrupted: job \([0-9a-f]*\) .*/\1/p' "$ERR")
check sigint_exits_130 [ "$RC" = 130 ]
check sigint_names_the_cancelled_job bash -c "[ -n '$JOB' ] && grep -q 'cancelled' $ERR"
req GET "$S_URL/v1/jobs/$JOB"
check sigint_job_state_is_cancelled [ "$(jget state)" = cancelled ]
free=1
for i in $(seq 1 60); do curl -s "$S_URL/healthz" | grep -q '"workers_busy":0,' && { free=0; break; }; sleep 0.05; done
check sigint_frees_the_workers [ "$free" = 0 ]
check sigint_leaves_no_image [ ! -e "$T_TMP/big.png" -a ! -e "$T_TMP/big.png.part" ]

# compare: same image is all zeros; prefiltered against ordinary is not; sizes must match.
d render --scene small --width 48 --height 32 --spp 1 --rays 4 --mode ordinary -o "$T_TMP/o.exr" --quiet
d render --scene small --width 48 --height 32 --spp 1 --rays 4 --mode prefiltered -o "$T_TMP/f.exr" --quiet
d compare "$T_TMP/o.exr" "$T_TMP/o.exr" --json
check compare_same_image_is_zero bash -c "[ $RC = 0 ] && grep -q '\"width\":48,\"height\":32,\"channels\":1,\"rmse\":0,\"bias\":0,\"block8_mae\":0,\"max\":0}' $OUT"
d compare "$T_TMP/f.exr" "$T_TMP/o.exr"
check compare_prints_every_measure bash -c "[ $RC = 0 ] && grep -Eq '^rmse +0\.0*[1-9]' $OUT && grep -q '^bias ' $OUT && grep -q '^block8_mae ' $OUT && grep -Eq '^max +0?\.[0-9]*[1-9]' $OUT"
# The block MAE of a 2x2-block image of known values: build two PFMs by hand.
printf 'Pf\n8 8\n-1.0\n' >"$T_TMP/a.pfm"; printf 'Pf\n8 8\n-1.0\n' >"$T_TMP/b.pfm"
head -c 256 /dev/zero >>"$T_TMP/a.pfm"
# b = 0.5 in one pixel: rmse sqrt(0.25/64) = 0.0625, bias -0.5/64, block MAE 0.5/64, max 0.5.
{ head -c 4 /dev/zero | tr '\0' '\0'; printf '\x00\x00\x00\x3f'; head -c 248 /dev/zero; } >>"$T_TMP/b.pfm"
d compare "$T_TMP/a.pfm" "$T_TMP/b.pfm" --json
check compare_measures_are_exact bash -c "[ $RC = 0 ] && grep -q '\"rmse\":0.0625,\"bias\":-0.0078125,\"block8_mae\":0.0078125,\"max\":0.5}' $OUT"
d compare "$T_TMP/a.pfm" "$T_TMP/b.pfm" --max-rmse 0.01
check compare_over_max_rmse_is_exit_1 [ "$RC" = 1 ]
d compare "$T_TMP/o.exr" "$T_TMP/t.pfm"
check compare_sizes_differ_is_exit_1 bash -c "[ $RC = 1 ] && grep -q 'sizes differ' $ERR"
d compare "$T_TMP/o.exr" "$T_TMP/nothing.exr"
check compare_unreadable_is_exit_1 [ "$RC" = 1 ]

# Scene files: pull, remove, push back; the pushed scene renders the same bytes.
d render --scene small --effect shadow --width 40 --height 30 --spp 2 --rays 4 --seed 3 -o "$T_TMP/r1.pfm" --quiet
d scene pull small -o "$T_TMP/small.dapple"
check scene_pull_writes_file bash -c "[ $RC = 0 ] && [ -s $T_TMP/small.dapple ] && grep -q '^wrote $T_TMP/small.dapple ([1-9][0-9]* bytes)' $OUT"
curl -s -o "$T_TMP/small-curl.dapple" "$S_URL/v1/scenes/small/prefiltered"
check scene_pull_bytes_equal_server cmp -s "$T_TMP/small.dapple" "$T_TMP/small-curl.dapple"
d scene pull nope -o "$T_TMP/nope.dapple"
check scene_pull_bad_id_is_exit_1_no_file bash -c "[ $RC = 1 ] && [ ! -e $T_TMP/nope.dapple ] && [ ! -e $T_TMP/nope.dapple.part ]"
d scene rm small
check scene_rm bash -c "[ $RC = 0 ] && grep -q '^deleted small' $OUT"
d scene show "$ID"
check scene_rm_then_show_is_exit_1 [ "$RC" = 1 ]
d scene push "$T_TMP/small.dapple"
check scene_push_installs bash -c "[ $RC = 0 ] && grep -Eq '^[0-9a-f]{64} installed \($T_TMP/small.dapple\)$' $OUT"
d scene push "$T_TMP/small.dapple"
check scene_push_again_already_resident bash -c "[ $RC = 0 ] && grep -Eq '^[0-9a-f]{64} already resident' $OUT"
# PFM: raw floats, no metadata naming the scene's id.
d render --scene small --effect shadow --width 40 --height 30 --spp 2 --rays 4 --seed 3 -o "$T_TMP/r2.pfm" --quiet
check pushed_scene_renders_same_pixels cmp -s "$T_TMP/r1.pfm" "$T_TMP/r2.pfm"
cp "$T_TMP/small.dapple" "$T_TMP/broken.dapple"
printf 'XXXX' | dd of="$T_TMP/broken.dapple" bs=1 seek=1000 conv=notrunc 2>/dev/null
d scene push "$T_TMP/broken.dapple"
check scene_push_refuses_damaged_file_before_upload bash -c "[ $RC = 1 ] && grep -q 'not a valid prefiltered scene file' $ERR"
stop_server "$S_PID"

# A token: without it or with a wrong one the server says 401 (exit 1); with it, 0.
start_server T --no-default-scene --workers 2 --token sesame || exit 1
export DAPPLE_SERVER=$T_URL
d scene add "$T_TMP/ao.json" --wait
check no_token_is_exit_1_unauthorized bash -c "[ $RC = 1 ] && grep -q 'server said 401 unauthorized' $ERR"
d scene add "$T_TMP/ao.json" --wait --token wrong
check bad_token_is_exit_1_unauthorized bash -c "[ $RC = 1 ] && grep -q 'server said 401 unauthorized' $ERR"
DAPPLE_TOKEN=sesame d scene add "$T_TMP/ao.json" --wait
check dapple_token_env_is_sent bash -c "[ $RC = 0 ] && grep -q ' ready aoonly' $OUT"
d --token sesame render --scene aoonly --width 8 --height 8 -o "$T_TMP/tok.png" --quiet
check token_option_before_command [ "$RC" = 0 ]
stop_server "$T_PID"

# What a server sees: a listener that records requests and answers 404.
if command -v python3 >/dev/null 2>&1; then
    cat >"$T_TMP/rec.py" <<'PY'
import http.server, sys, time
class H(http.server.BaseHTTPRequestHandler):
    def handle_one(self):
        n = int(self.headers.get("Content-Length", 0))
        self.rfile.read(n)
        with open(sys.argv[2], "a") as f:
            f.write("%s %s\n%s\n" % (self.command, self.path, str(self.headers)))
        if self.path.startswith("/slow"):
            time.sleep(5)
            return
        b = b'{"error":{"code":"not_found","message":"recorded","field":null}}'
        self.send_response(404); self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(b))); self.end_headers(); self.wfile.write(b)
    do_GET = do_POST = do_PUT = do_DELETE = handle_one
    def log_message(self, *a): pass
s = http.server.HTTPServer(("127.0.0.1", 0), H)
open(sys.argv[1], "w").write(str(s.server_port))
s.serve_forever()
PY
    python3 "$T_TMP/rec.py" "$T_TMP/rec.port" "$T_TMP/rec.log" &
    T_PIDS+=($!)
    disown $! # no "Killed" line when t_cleanup ends it
    for i in $(seq 1 100); do [ -s "$T_TMP/rec.port" ] && break; sleep 0.05; done
    RP=$(cat "$T_TMP/rec.port")
    export DAPPLE_SERVER=http://127.0.0.1:$RP DAPPLE_TOKEN=tok
    d scene add "$T_TMP/ao.json"
    check client_posts_json_content_type bash -c "[ $RC = 1 ] && grep -q 'server said 404 not_found: recorded' $ERR && grep -qi '^Content-Type: application/json$' $T_TMP/rec.log"
    check client_sends_plain_host_and_token bash -c "grep -qi '^Host: 127.0.0.1:$RP$' $T_TMP/rec.log && grep -qi '^Authorization: Bearer tok$' $T_TMP/rec.log && ! grep -qi '^Origin:' $T_TMP/rec.log"
    : >"$T_TMP/rec.log"
    d scene push "$T_TMP/small.dapple"
    check client_puts_scene_file_as_octet_stream bash -c "grep -Eq '^PUT /v1/scenes/[0-9a-f]{64}/prefiltered' $T_TMP/rec.log && grep -qi '^Content-Type: application/octet-stream$' $T_TMP/rec.log"
    : >"$T_TMP/rec.log"
    d render --scene small -o "$T_TMP/rec.png"
    check client_render_posts_json bash -c "grep -q '^POST /v1/renders' $T_TMP/rec.log && grep -qi '^Content-Type: application/json$' $T_TMP/rec.log"
    t0=$SECONDS
    DAPPLE_SERVER=http://127.0.0.1:$RP/slow d scenes --timeout 1
    check timeout_is_exit_3 bash -c "[ $RC = 3 ] && [ $((SECONDS - t0)) -le 4 ] && grep -qi 'timed out\|timeout' $ERR"
    unset DAPPLE_TOKEN
else
    skip client_request_headers "python3 is not installed (the recording listener)"
fi
t_done
