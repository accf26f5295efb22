#!/usr/bin/env bash
# smoke.sh URL - a curl-driven smoke test of a running dappled server: health,
# readiness, metrics, the page, scenes, a sync and an async render, an error
# body, and clean-up. Prints one "ok"/"FAIL" line per check; exits non-zero if
# any failed. Set DAPPLE_TOKEN for a server started with --token.
#   bash tests/smoke.sh http://127.0.0.1:8080
set -u
U=${1:-http://127.0.0.1:8080}
U=${U%/}
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT
fails=0
AUTH=()
[ -n "${DAPPLE_TOKEN:-}" ] && AUTH=(-H "Authorization: Bearer $DAPPLE_TOKEN")
ok() { echo "ok $1"; }
fail() { echo "FAIL $1${2:+: $2}"; fails=$((fails + 1)); }
# call NAME WANT METHOD PATH [curl args]: checks the status; body in $TMP/b, headers in $TMP/h.
call() {
    local name=$1 want=$2 m=$3 p=$4
    shift 4
    local code
    code=$(curl -s -X "$m" -o "$TMP/b" -D "$TMP/h" -w '%{http_code}' --max-time 120 "${AUTH[@]}" "$@" "$U$p")
    if [[ " $want " == *" $code "* ]]; then ok "$name ($m $p -> $code)"; CODE=$code; return 0; fi
    fail "$name ($m $p)" "status $code, wanted $want: $(head -c 200 "$TMP/b")"
    CODE=$code
    return 1
}
has() { grep -q "$2" "$TMP/$1"; }
get() { grep -o "\"$1\":\"[^\"]*\"" "$TMP/b" | head -1 | cut -d'"' -f4; }

call healthz 200 GET /healthz && { has b '"status":"ok"' && ok "healthz says ok" || fail "healthz says ok"; }
call readyz "200 503" GET /readyz
call metrics 200 GET /metrics && { has b '^dapple_requests_total' && ok "metrics in Prometheus text" || fail "metrics in Prometheus text"; }
call page 200 GET / && { has b '<html' && ok "page is HTML" || fail "page is HTML"; }
call scene_list 200 GET /v1/scenes && { has b '^{"scenes":\[' && ok "scene list is JSON" || fail "scene list is JSON"; }

SCENE='{"name":"smoke","geometry":[{"procedural":"tree","leaves":1000,"seed":1,"height":2},{"procedural":"ground","size":6}],"lights":[{"type":"rect","corner":[-1,5,-1],"u":[2,0,0],"v":[0,0,2]}],"effects":["shadow","ao"]}'
created=0
if call scene_post "200 201" POST '/v1/scenes?wait=1' -H 'Content-Type: application/json' --data-binary "$SCENE"; then
    [ "$CODE" = 201 ] && created=1
    [ "$(get state)" = ready ] && ok "scene ready" || fail "scene ready" "$(head -c 200 "$TMP/b")"
fi
call scene_get 200 GET /v1/scenes/smoke && { has b '"triangles":[1-9]' && ok "scene summary has triangles" || fail "scene summary has triangles"; }

R='{"scene":"smoke","effect":"shadow","width":48,"height":32,"spp":1,"rays":4}'
if call render_png 200 POST /v1/renders -H 'Content-Type: application/json' --data-binary "$R"; then
    [ "$(head -c 4 "$TMP/b" | tail -c 3)" = PNG ] && ok "render is a PNG" || fail "render is a PNG"
    grep -qi '^X-Dapple-Stats: {"render_seconds"' "$TMP/h" && ok "X-Dapple-Stats header" || fail "X-Dapple-Stats header"
    grep -qi '^X-Dapple-Plan: ' "$TMP/h" && ok "X-Dapple-Plan header" || fail "X-Dapple-Plan header"
    cp "$TMP/b" "$TMP/first.png"
    call render_again 200 POST /v1/renders -H 'Content-Type: application/json' --data-binary "$R" &&
        { cmp -s "$TMP/b" "$TMP/first.png" && ok "same request, same bytes" || fail "same request, same bytes"; }
fi
call render_get_json 200 GET '/v1/render?scene=smoke&effect=ao&width=16&height=16&spp=1&rays=2&format=json' &&
    { has b '"shadow_rays":0,' && ok "ao render traced no shadow rays" || fail "ao render traced no shadow rays"; }
if call render_async 202 POST /v1/renders -H 'Content-Type: application/json' \
    --data-binary '{"scene":"smoke","width":32,"height":32,"spp":1,"rays":4,"async":true}'; then
    job=$(get job)
    state=
    for _ in $(seq 1 600); do
        curl -s -o "$TMP/b" --max-time 10 "${AUTH[@]}" "$U/v1/jobs/$job"
        state=$(get state)
        [ "$state" = done ] || [ "$state" = failed ] || [ "$state" = cancelled ] && break
        sleep 0.05
    done
    [ "$state" = done ] && ok "async job done" || fail "async job done" "state $state"
    call job_image 200 GET "/v1/jobs/$job/image" &&
        { [ "$(head -c 4 "$TMP/b" | tail -c 3)" = PNG ] && ok "job image is a PNG" || fail "job image is a PNG"; }
fi
call unknown_scene 404 POST /v1/renders -H 'Content-Type: application/json' --data-binary '{"scene":"no-such-scene-smoke"}' &&
    { has b '^{"error":{"code":"not_found","message":' && ok "error body of API.md" || fail "error body of API.md"; }
call bad_width 400 GET '/v1/render?scene=smoke&width=0' && { has b '"field":"width"' && ok "error names the field" || fail "error names the field"; }
if [ "$created" = 1 ]; then
    call scene_delete 204 DELETE /v1/scenes/smoke
fi
if [ "$fails" -eq 0 ]; then echo "smoke: all checks passed against $U"; else echo "smoke: $fails check(s) failed against $U"; fi
[ "$fails" -eq 0 ]
