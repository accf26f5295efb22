#!/usr/bin/env bash
# valgrind_client.sh - the `dapple` client under valgrind memcheck: a scene
# posted and waited for, a listing, a server error, a usage error, an
# unreachable server, a scene file pulled, a render (its async job, polling,
# image and summary), a compare (dapple-compare, OpenImageIO) and a scene-file
# push (the local scene-file check, the PUT). Each must end with its
# documented exit status, no memory
# error and nothing definitely or possibly lost (tests/valgrind.supp). Skipped
# (no ok/FAIL lines) where valgrind is missing and for ASan builds, as
# valgrind_server.sh is (make test SAN=1 checks leaks with LeakSanitizer there).
here=$(cd "$(dirname "$0")" && pwd)
source "$here/lib.sh"
DAPPLE=${DAPPLE:-$(dirname "$DAPPLED")/dapple}
if ! command -v valgrind >/dev/null 2>&1; then
    echo "# valgrind_client.sh: skipped, valgrind is not installed"
    exit 0
fi
if ldd "$DAPPLE" 2>/dev/null | grep -q libasan; then
    echo "# valgrind_client.sh: skipped, $DAPPLE is built with AddressSanitizer (make test SAN=1)"
    exit 0
fi
# The RDTSCP that libhwy's constructor (through OpenImageIO) runs on some CPUs: as in valgrind_server.sh.
VG_ENV=()
if ! (valgrind -q "$DAPPLE" --help >/dev/null 2>"$T_TMP/probe.log") 2>/dev/null; then
    if grep -q 'TimerResolution' "$T_TMP/probe.log" &&
        ${CC:-cc} -shared -fPIC -o "$T_TMP/rdtscp_shim.so" "$here/../valgrind_rdtscp_shim.c"; then
        echo "# valgrind_client.sh: preloading tests/valgrind_rdtscp_shim.c"
        VG_ENV=(env LD_PRELOAD="$T_TMP/rdtscp_shim.so")
    fi
fi
SCN="$T_TMP/small.json"
echo "$SCENE_SMALL" >"$SCN"
start_server S --no-default-scene --workers 2 --scene "$SCN" || exit 1
wait_ready "$S_URL" 200
export DAPPLE_SERVER=$S_URL
n=0
# vg NAME WANT_STATUS ARGS...: dapple ARGS under memcheck exits WANT_STATUS, log clean.
vg() {
    local name=$1 want=$2 rc=0
    shift 2
    n=$((n + 1))
    "${VG_ENV[@]}" valgrind -q --trace-children=yes --leak-check=full --errors-for-leak-kinds=definite,possible --error-exitcode=99 \
        --suppressions="$here/../valgrind.supp" --log-file="$T_TMP/vg.$n.log" "$DAPPLE" "$@" \
        >"$T_TMP/vg.$n.out" 2>"$T_TMP/vg.$n.err" || rc=$?
    if [ "$rc" = "$want" ] && ! grep -q 'ERROR SUMMARY: [1-9]\|definitely lost\|possibly lost' "$T_TMP/vg.$n.log"; then
        ok "$name"
    else
        fail "$name" "exit $rc (wanted $want); $(head -c 600 "$T_TMP/vg.$n.log") $(head -c 200 "$T_TMP/vg.$n.err")"
    fi
}
# dapple starts in milliseconds under valgrind too; `compare` execs dapple-compare,
# which loads OpenImageIO (valgrind follows the exec: --trace-children).
vg memcheck_client_scene_add_wait 0 scene add "$SCN" --wait
vg memcheck_client_scenes_table 0 scenes
vg memcheck_client_server_error 1 scene show no-such-scene
vg memcheck_client_usage_error 2 render --scene small --width nine -o "$T_TMP/c.png"
vg memcheck_client_unreachable 3 --server http://127.0.0.1:9 scenes
vg memcheck_client_scene_pull 0 scene pull small -o "$T_TMP/pulled.dapple"
vg memcheck_client_render_json 0 render --scene small --width 32 --height 24 --spp 1 --rays 2 -o "$T_TMP/a.png" --json
curl -s -o "$T_TMP/b.png" "$S_URL/v1/render?scene=small&width=32&height=24&spp=1&rays=2&mode=ordinary"
vg memcheck_client_compare 0 compare "$T_TMP/a.png" "$T_TMP/b.png"
curl -s -o "$T_TMP/small.dapple" "$S_URL/v1/scenes/small/prefiltered"
vg memcheck_client_scene_push 0 scene push "$T_TMP/small.dapple"
t_done
