#!/usr/bin/env bash
# valgrind_server.sh - `dappled serve` under valgrind memcheck: a small start-up
# scene, a posted scene, GET and POST renders, an async job and its image, a
# prefiltered-file round trip, error answers and a delete, then SIGTERM; the
# server must exit 0 with no memory errors and nothing definitely or possibly
# lost (third-party library constructors and Assimp suppressed:
# tests/valgrind.supp). Skipped (no ok/FAIL lines) where valgrind is not
# installed, as on a fresh CI machine, and for ASan builds. About 10 s.
here=$(cd "$(dirname "$0")" && pwd)
source "$here/lib.sh"
if ! command -v valgrind >/dev/null 2>&1; then
    echo "# valgrind_server.sh: skipped, valgrind is not installed"
    exit 0
fi
if ldd "$DAPPLED" 2>/dev/null | grep -q libasan; then
    echo "# valgrind_server.sh: skipped, $DAPPLED is built with AddressSanitizer (make test SAN=1)"
    exit 0
fi

# valgrind 3.19 cannot emulate the RDTSCP that libhwy's constructor runs on some
# CPUs (tests/valgrind_rdtscp_shim.c); where it fails to start dappled at all for
# that reason, the shim is built and preloaded (a note says so) and the run goes on.
VG_ENV=()
if ! (valgrind -q "$DAPPLED" --version >/dev/null 2>"$T_TMP/probe.log") 2>/dev/null; then
    if grep -q 'TimerResolution' "$T_TMP/probe.log" &&
        ${CC:-cc} -shared -fPIC -o "$T_TMP/rdtscp_shim.so" "$here/../valgrind_rdtscp_shim.c"; then
        echo "# valgrind_server.sh: valgrind cannot emulate libhwy's RDTSCP here; preloading tests/valgrind_rdtscp_shim.c"
        VG_ENV=(env LD_PRELOAD="$T_TMP/rdtscp_shim.so")
    else
        sed -n '1,20p' "$T_TMP/probe.log"
    fi
fi

SCENE="$T_TMP/small.json"
cat >"$SCENE" <<'EOF'
{"name": "small", "geometry": [{"procedural": "tree", "leaves": 300, "seed": 3}, {"procedural": "ground", "size": 6}],
 "lights": [{"type": "rect", "corner": [-1, 6, -1], "u": [2, 0, 0], "v": [0, 0, 2]}],
 "effects": ["shadow", "ao"], "ao": {"distance": 0.5}}
EOF
VLOG="$T_TMP/valgrind.log"
# Port 0: the server picks a free port and prints it, so no other server is ever asked.
"${VG_ENV[@]}" valgrind --leak-check=full --errors-for-leak-kinds=definite,possible --error-exitcode=99 \
    --suppressions="$here/../valgrind.supp" --log-file="$VLOG" \
    "$DAPPLED" serve --listen 127.0.0.1:0 --no-default-scene --scene "$SCENE" --workers 1 \
    --drain-seconds 2 --quiet >"$T_TMP/out.log" 2>"$T_TMP/err.log" &
VPID=$!
T_PIDS+=("$VPID")
ready=0
U=
for _ in $(seq 1 600); do
    kill -0 "$VPID" 2>/dev/null || break
    [ -n "$U" ] || U=$(sed -n 's|^dappled: listening on \(http://[0-9.:]*\).*|\1|p' "$T_TMP/out.log")
    if [ -n "$U" ] && [ "$(curl -s -o /dev/null -w '%{http_code}' --max-time 2 "$U/readyz")" = 200 ]; then
        ready=1
        break
    fi
    sleep 0.2
done
check valgrind_server_becomes_ready_under_memcheck [ "$ready" = 1 ]

# code METHOD PATH [curl args...]: prints the HTTP status of one request.
code() {
    local m=$1 p=$2
    shift 2
    curl -s -o "$T_TMP/body" -w '%{http_code}' --max-time 120 -X "$m" "$@" "$U$p"
}
J=(-H 'Content-Type: application/json')
ok_all=$ready
expect() { # expect STATUS METHOD PATH [args]: records a mismatch
    local want=$1 got
    shift
    got=$(code "$@")
    if [ "$got" != "$want" ]; then
        echo "# $* answered $got, expected $want: $(head -c 200 "$T_TMP/body")"
        ok_all=0
    fi
}
if [ "$ready" = 1 ]; then
    expect 200 GET /healthz
    expect 200 GET /v1/scenes
    expect 200 GET "/v1/render?scene=small&width=16&height=12&spp=1&rays=2"
    expect 200 POST /v1/renders "${J[@]}" --data-binary \
        '{"scene":"small","effect":"ao","mode":"ordinary","width":12,"height":12,"spp":1,"rays":2,"format":"pfm"}'
    expect 201 POST "/v1/scenes?wait=1" "${J[@]}" --data-binary \
        '{"name":"blob","geometry":[{"procedural":"blob","resolution":8}],"effects":["ao"]}'
    expect 200 GET "/v1/render?scene=blob&width=8&height=8&spp=1&rays=2&format=json"
    job=$(curl -s "${J[@]}" --data-binary '{"scene":"small","width":16,"height":16,"spp":1,"rays":2,"async":true}' \
        "$U/v1/renders" | sed -n 's/.*"job":"\([0-9a-f]*\)".*/\1/p')
    for _ in $(seq 1 300); do
        curl -s "$U/v1/jobs/$job" | grep -qE '"state":"(done|failed|cancelled)"' && break
        sleep 0.2
    done
    expect 200 GET "/v1/jobs/$job/image"
    expect 200 GET /v1/scenes/small/prefiltered
    cp "$T_TMP/body" "$T_TMP/small.dapple"
    # A scene file is installed under the content id its export names.
    id=$(curl -s -D - -o /dev/null "$U/v1/scenes/small/prefiltered" | tr -d '\r' |
        sed -n 's/^[Xx]-[Dd]apple-[Cc]ontent-[Ii]d: *\([0-9a-f]*\)$/\1/p')
    O=(-H 'Content-Type: application/octet-stream')
    expect 200 PUT "/v1/scenes/$id/prefiltered" "${O[@]}" --data-binary "@$T_TMP/small.dapple"
    head -c 3000 "$T_TMP/small.dapple" >"$T_TMP/truncated.dapple"
    expect 400 PUT "/v1/scenes/$id/prefiltered" "${O[@]}" --data-binary "@$T_TMP/truncated.dapple"
    expect 404 GET /v1/nowhere
    expect 400 POST /v1/renders "${J[@]}" --data-binary '{"scene":'
    expect 400 GET "/v1/render?scene=small&width=0"
    expect 400 GET "/v1/render?scene=small&bogus=1"
    expect 200 GET /metrics
    expect 204 DELETE /v1/scenes/blob
fi
check valgrind_server_answers_every_request_as_documented [ "$ok_all" = 1 ]

kill -TERM "$VPID" 2>/dev/null
rc=0
wait "$VPID" || rc=$?
check valgrind_server_exits_0_on_sigterm [ "$rc" = 0 ]
summary=$(grep -E 'ERROR SUMMARY|definitely lost|possibly lost' "$VLOG" | sed 's/^==[0-9]*== *//' | tr '\n' ' ')
echo "# valgrind: $summary"
check valgrind_server_has_no_memory_errors_or_leaks grep -q 'ERROR SUMMARY: 0 errors' "$VLOG"
if [ "$T_FAILS" -gt 0 ]; then
    sed -n '/HEAP SUMMARY/,$p' "$VLOG" | head -80
    tail -20 "$T_TMP/err.log"
fi
t_done
