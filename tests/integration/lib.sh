# lib.sh - shared helpers for the integration scripts: start a real
# `$DAPPLED serve` on a free loopback port, drive it with curl, print one
# "ok NAME" / "FAIL NAME" (or "SKIP NAME: why") line per check. Sourced, never run.
set -u
: "${DAPPLED:?set DAPPLED to the dappled binary}"
DAPPLE_TESTDATA=${DAPPLE_TESTDATA:-$(cd "$(dirname "${BASH_SOURCE[0]}")/../data" && pwd)}
T_FAILS=0
T_PIDS=()
T_TMP=$(mktemp -d)

# Kills every server this script started, removes the scratch folder.
t_cleanup() {
    for p in "${T_PIDS[@]:-}"; do
        [ -n "$p" ] && kill -KILL "$p" 2>/dev/null
    done
    rm -rf "$T_TMP"
}
trap t_cleanup EXIT

ok() { echo "ok $1"; }
fail() {
    echo "FAIL $1${2:+: $2}"
    T_FAILS=$((T_FAILS + 1))
}
# skip NAME WHY: a check that could not run here (a tool missing); run_all.sh
# counts it in the summary, neither passed nor failed.
skip() { echo "SKIP $1${2:+: $2}"; }
# check NAME CMD...: ok if CMD succeeds.
check() {
    local name=$1
    shift
    if "$@"; then ok "$name"; else fail "$name" "$*"; fi
}
# t_done: the script's exit status.
t_done() { [ "$T_FAILS" -eq 0 ]; }

# start_server VAR ARGS...: starts `dappled serve --listen 127.0.0.1:PORT ARGS` on a
# random free port (retrying on a clash), waits for /healthz; sets VAR_URL, VAR_PID, VAR_LOG.
start_server() {
    local var=$1
    shift
    local try port pid log
    for try in 1 2 3 4 5 6 7 8; do
        port=$((20000 + RANDOM % 40000))
        log="$T_TMP/$var.$port.log"
        "$DAPPLED" serve --listen "127.0.0.1:$port" "$@" >"$log.out" 2>"$log" &
        pid=$!
        local i
        for i in $(seq 1 100); do
            if ! kill -0 "$pid" 2>/dev/null; then break; fi
            if curl -s -o /dev/null --max-time 1 "http://127.0.0.1:$port/healthz"; then
                T_PIDS+=("$pid")
                printf -v "${var}_URL" '%s' "http://127.0.0.1:$port"
                printf -v "${var}_PID" '%s' "$pid"
                printf -v "${var}_LOG" '%s' "$log"
                return 0
            fi
            sleep 0.05
        done
        kill -KILL "$pid" 2>/dev/null
        wait "$pid" 2>/dev/null
    done
    echo "could not start dappled serve $*" >&2
    cat "$log" >&2
    return 1
}

# stop_server PID [SIGNAL]: signals the server and waits for it; returns its exit status.
stop_server() {
    local pid=$1 sig=${2:-TERM}
    kill "-$sig" "$pid" 2>/dev/null
    local rc=0
    wait "$pid" 2>/dev/null || rc=$?
    return $rc
}

# wait_ready URL TRIES [SECONDS]: asks URL/readyz up to TRIES times, SECONDS
# (default 0.05) apart, until it answers 200 (its start-up scenes are loaded:
# /healthz answers before); CODE holds the last answer.
wait_ready() {
    local u=$1 n=$2 pause=${3:-0.05} _
    for _ in $(seq 1 "$n"); do
        req GET "$u/readyz"
        [ "$CODE" = 200 ] && return 0
        sleep "$pause"
    done
    return 1
}

# req METHOD URL [curl args...]: sets CODE; body in $BODY, headers in $HDRS.
BODY="$T_TMP/body"
HDRS="$T_TMP/headers"
req() {
    local m=$1 u=$2
    shift 2
    CODE=$(curl -s -X "$m" -o "$BODY" -D "$HDRS" -w '%{http_code}' --max-time 60 "$@" "$u")
}
# post_json URL JSON [curl args...]
post_json() {
    local u=$1 j=$2
    shift 2
    req POST "$u" -H 'Content-Type: application/json' --data-binary "$j" "$@"
}
# jget KEY [FILE]: the first value of "KEY": in a JSON file (string unquoted), flat grep.
jget() {
    local f=${2:-$BODY}
    grep -o "\"$1\":\(\"[^\"]*\"\|[^,}]*\)" "$f" | head -1 | sed -e "s/^\"$1\"://" -e 's/^"//' -e 's/"$//'
}
# header NAME: value of a response header of the last req.
header() { grep -i "^$1:" "$HDRS" | head -1 | sed -e "s/^[^:]*: *//" -e 's/\r$//'; }
# is_error STATUS CODE [FIELD]: last response has that status and the error body of API.md.
is_error() {
    [ "$CODE" = "$1" ] || { echo "  status $CODE, wanted $1: $(head -c 300 "$BODY")" >&2; return 1; }
    grep -q "^{\"error\":{\"code\":\"$2\",\"message\":\"[^\"]" "$BODY" || {
        echo "  body: $(head -c 300 "$BODY")" >&2
        return 1
    }
    if [ $# -ge 3 ]; then
        grep -q "\"field\":\"$3\"" "$BODY" || { echo "  field: $(head -c 300 "$BODY")" >&2; return 1; }
    fi
    return 0
}
# is_png FILE
is_png() { [ "$(head -c 8 "$1" | od -An -tx1 | tr -d ' \n')" = "89504e470d0a1a0a" ]; }

# Small scenes: fast to load and render.
SCENE_SMALL='{"name":"small","geometry":[{"procedural":"tree","leaves":1500,"seed":3,"height":2},{"procedural":"ground","size":6}],"lights":[{"type":"rect","corner":[-1,5,-1],"u":[2,0,0],"v":[0,0,2]},{"type":"point","position":[1,5,1]}],"camera":{"eye":[0,2,6],"look_at":[0,1,0]},"effects":["shadow","ao"],"ao":{"distance":1.0}}'
SCENE_OPAQUE='{"name":"opaque","geometry":[{"procedural":"blob","resolution":16},{"procedural":"ground","size":6,"y":-1.3}],"lights":[{"type":"point","position":[0,5,0]}],"effects":["shadow"]}'
SCENE_AO='{"name":"aoonly","geometry":[{"procedural":"grass","blades":500,"size":2}],"effects":["ao"]}'
