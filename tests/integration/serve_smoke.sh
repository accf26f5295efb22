#!/usr/bin/env bash
# serve_smoke.sh - tests/smoke.sh against a fresh server, with and without a token.
. "$(dirname "$0")/lib.sh"
here=$(cd "$(dirname "$0")/.." && pwd)
start_server S --no-default-scene --workers 2 || exit 1
bash "$here/smoke.sh" "$S_URL"
check smoke_passes_against_fresh_server [ $? = 0 ]
stop_server "$S_PID"
start_server T --no-default-scene --workers 2 --token smoke-token || exit 1
DAPPLE_TOKEN=smoke-token bash "$here/smoke.sh" "$T_URL" >"$T_TMP/smoke.out"
check smoke_passes_with_token [ $? = 0 ]
DAPPLE_TOKEN= bash "$here/smoke.sh" "$T_URL" >"$T_TMP/smoke2.out"
check smoke_fails_without_token [ $? != 0 ]
stop_server "$T_PID"
t_done
