#!/usr/bin/env bash
# run.sh - the `make bench` driver: what accuracy costs in time.
#
#   make bench            full run (< 30 min on 2 cores) into build/bench/
#   make bench QUICK=1    small run (< 3 min) into build/bench/quick/
#
# 1. accuracy/time sweep per scene (dapple_bench sweep): ordinary, prefiltered
#    cube3/sh6/dc and Embree on the same rays, RMSE against cached references
#    (build/bench/ref/, shared by both runs, keyed by a fingerprint of the
#    scene and of core's output). Ray counts and spp are squares, whose CMJ
#    grids are full (best stratified; before c817bab other counts were biased);
# 1b. prefilter settings (stage `settings`): the bush again, cube3 with lambda,
#    band and h_c moved one at a time, against the bush's own reference;
# 2. scaling over tree sizes (dapple_bench scale);
# 2b. the same renders on every ISA path the machine runs (scalar, sse2, avx2, avx512);
# 3. server overhead and throughput through `dappled serve` on 127.0.0.1
#    (dapple_httpload), skipped with a note if the server does not start;
# 4. report: results.md, results.json, accuracy.png, scaling.png (gnuplot).
# Never part of `make test`. Embree and gnuplot are optional: without them the
# Embree columns and the plots are left out. BENCH_ONLY=sweep,settings,scale,server
# reruns only those stages, keeping the other stages' results, then reports.
set -euo pipefail

root=$(cd "$(dirname "$0")/../.." && pwd)
cd "$root"
: "${BENCH:=$root/build/dapple_bench}" "${DAPPLED:=$root/build/dappled}" "${HTTPLOAD:=$root/build/dapple_httpload}"
: "${BENCH_OUT:=$root/build/bench}"
QUICK=${QUICK:-}
[ "$QUICK" = 0 ] && QUICK=
threads=${BENCH_THREADS:-$(nproc)}
base=$BENCH_OUT
out=$base
[ -n "$QUICK" ] && out=$base/quick
ref=$base/ref
mkdir -p "$out/img" "$ref"
only=${BENCH_ONLY:-sweep,settings,scale,isa,server,planner}
stage() { [[ ",$only," == *",$1,"* ]]; }
for st in sweep settings scale isa server planner; do stage $st && rm -f "$out/$st.jsonl"; done
rm -f "$out"/*.dat "$out"/*.png
exec > >(tee "$out/bench.log") 2>&1
t_start=$(date +%s)
say() { printf '[bench %4ds] %s\n' $(( $(date +%s) - t_start )) "$*"; }

# --- meta: where these numbers come from ---
model=$(lscpu 2>/dev/null | sed -n 's/^Model name: *//p' | head -1)
mem=$(awk '/MemTotal/ {printf "%.0f", $2 / 1048576}' /proc/meminfo)
commit=$(git rev-parse --short HEAD 2>/dev/null || echo unknown)
if [ -n "$(git status --porcelain --untracked-files=no 2>/dev/null)" ]; then
    commit="$commit (+ uncommitted changes in the working tree)"
fi
cat > "$out/meta.json" <<EOF
{"machine": "${model:-unknown CPU}, $(nproc) cores, ${mem} GiB RAM, Debian $(cat /etc/debian_version 2>/dev/null || echo '?')",
 "date": "$(date -u +%Y-%m-%dT%H:%MZ)", "commit": "$commit",
 "command": "make bench${QUICK:+ QUICK=1}", "quick": $([ -n "$QUICK" ] && echo true || echo false),
 "threads": "$threads", "embree": "$("$BENCH" embree 2>/dev/null || true)"}
EOF
say "machine: $model, $(nproc) cores; commit $commit; Embree: $("$BENCH" embree || true)"
# Each stage's results carry the commit and date they came from (BENCH_ONLY can mix runs).
stamp() {
    printf '{"kind":"stage","stage":"%s","commit":"%s","date":"%s"}\n' "$1" "$commit" "$(date -u +%Y-%m-%dT%H:%MZ)" \
        >> "$out/$1.jsonl"
}

# --- 1. accuracy against time ---
# sweep NAME FILE EFFECT WIDTH HEIGHT RAYS REF_RAYS MODES [REF_NAME [OUT]]
sweep() {
    say "sweep $1 ($3, $4x$5, rays $6, reference 2 x $7)"
    "$BENCH" sweep --name "$1" --scene "tests/bench/scenes/$2" --effect "$3" --width "$4" --height "$5" \
        --spp 25 --rays "$6" --ref-rays "$7" --modes "$8" --threads "$threads" --seed 1 --ref-name "${9:-$1}" \
        --ref-dir "$ref" --images "$out/img" --out "$out/${10:-sweep}.jsonl"
}
all=ordinary,cube3,cube3-flat,sh6,dc,cube3-lambda=auto,embree
closed=ordinary,cube3,cube3-flat,sh6,dc,cube3-translucent,cube3-lambda=auto,embree
# stacked cards: the default per-node method (auto) against the estimate and measurement everywhere
methods=ordinary,cube3,cube3-estimate,cube3-measure,cube3-lambda=auto,embree
if ! stage sweep; then
    say "sweep: kept from the last run"
elif [ -n "$QUICK" ]; then
    stamp sweep
    R=1,4,9,16
    sweep bush-200k bush-small.json shadow 32 24 $R 64 $all
    sweep grass grass.json ao 32 24 $R 64 $all
    sweep hairball hair.json ao 32 24 $R 64 $all
    sweep scopia-bush scopia.json shadow 32 24 $R 64 $closed
    sweep scopia-textured scopia-textured.json shadow 32 24 $R 64 $closed
    sweep oak-textured oak-textured.json shadow 32 24 $R 64 $closed
    sweep blob blob.json shadow 32 24 $R 64 $closed
    sweep tube-hair tube-hair.json shadow 32 24 $R 64 $closed
    sweep stacked-cards cards.json shadow 32 24 $R 64 $methods
else
    stamp sweep
    R=1,4,9,16,25,49,100
    sweep bush bush.json shadow 64 48 $R 576 $all
    sweep grass grass.json ao 64 48 $R 576 $all
    sweep hairball hair.json ao 64 48 $R 576 $all
    sweep scopia-bush scopia.json shadow 64 48 $R 576 $closed
    sweep scopia-textured scopia-textured.json shadow 64 48 $R 576 $closed
    sweep oak-textured oak-textured.json shadow 64 48 $R 576 $closed
    sweep blob blob.json shadow 64 48 $R 576 $closed
    sweep buddha buddha.json shadow 64 48 $R 576 $closed
    sweep tube-hair tube-hair.json shadow 64 48 $R 576 $closed,cube3-wide
    sweep stacked-cards cards.json shadow 64 48 $R 576 $methods
fi

# --- 1b. prefilter settings: each of lambda, band and h_c moved from its default ---
settings=ordinary,cube3,cube3-chord,cube3-lambda=auto,cube3-lambda=0.7,cube3-lambda=0.5,cube3-lambda=2,cube3-band=0,cube3-band=0.9,cube3-hc=1,cube3-hc=4,cube3-wide
if ! stage settings; then
    say "settings: kept from the last run"
elif [ -n "$QUICK" ]; then
    stamp settings
    sweep bush-200k-settings bush-small.json shadow 32 24 4,9,16 64 $settings bush-200k settings
else
    stamp settings
    sweep bush-settings bush.json shadow 64 48 4,9,16,25,49,100 576 $settings bush settings
fi

# --- 2. scaling: the same canopy in 100k .. 10M triangles ---
if ! stage scale; then
    say "scaling: kept from the last run"
elif [ -n "$QUICK" ]; then
    stamp scale
    say "scaling: 100k, 316k, 1M triangles"
    "$BENCH" scale --out "$out/scale.jsonl" --leaves 50000,158114,500000 --width 32 --height 32 --spp 4 \
        --rays 16 --threads "$threads"
else
    stamp scale
    say "scaling: 100k .. 10M triangles"
    "$BENCH" scale --out "$out/scale.jsonl" --leaves 50000,158114,500000,1581139,5000000 --width 64 --height 64 \
        --spp 4 --rays 16 --threads "$threads"
fi

# --- 2b. ISA paths: the same renders on every SIMD path this machine runs (one thread) ---
isa_stage() {
    local scene=tests/bench/scenes/bush.json w=96 h=72
    [ -n "$QUICK" ] && { scene=tests/bench/scenes/bush-small.json; w=48; h=36; }
    local isa mode line
    for isa in scalar sse2 avx2 avx512; do
        for mode in ordinary prefiltered; do
            if ! line=$("$DAPPLED" render "$scene" --isa "$isa" -o "$out/isa.exr" --threads 1 \
                --width $w --height $h --spp 4 --rays 16 --effect shadow --mode $mode --seed 1 2>/dev/null); then
                say "isa: $isa not available here"
                break
            fi
            printf '{"kind":"isa","isa":"%s","scene":"%s","mode":"%s","stats":%s}\n' "$isa" "$(basename "$scene" .json)" \
                "$mode" "$line" >> "$out/isa.jsonl"
            say "isa $isa $mode: $(grep -oE '"rays_per_second":[0-9.e+-]+' <<<"$line" | cut -d: -f2) rays/s"
        done
    done
}
if stage isa; then stamp isa; isa_stage; else say "isa: kept from the last run"; fi

# --- 3. server overhead (loopback only, bounded loops) ---
server() {
    local srv_out=$out/serve.out srv_err=$out/serve.err scene=$out/server-scene.json body=$out/server-render.json
    local nlat=200 rpc1=100 rpc8=25 rpc64=5
    [ -n "$QUICK" ] && { nlat=40; rpc1=40; rpc8=10; rpc64=2; }
    cat > "$scene" <<'EOF'
{"name": "bench-tree", "geometry": [{"procedural": "tree", "leaves": 50000, "seed": 5, "opacity": 0.85},
  {"procedural": "ground", "size": 12, "opacity": 1.0}],
 "lights": [{"type": "rect", "corner": [-3, 8, 1], "u": [1.5, 0, 0], "v": [0, 0, 1.5]}],
 "camera": {"eye": [0, 2.6, 5.6], "look_at": [0, 2.4, 0], "fov_deg": 34},
 "effects": ["ao", "shadow"], "ao": {"distance": 1.0}}
EOF
    local render='64x64, 1 spp, 4 AO rays, prefiltered, PNG; 100k-triangle tree'
    echo '{"scene": "bench-tree", "effect": "ao", "mode": "prefiltered", "width": 64, "height": 64, "spp": 1, "rays": 4, "format": "png"}' > "$body"
    skip() { say "server skipped: $1"; printf '{"kind":"server_skipped","why":"%s"}\n' "$1" >> "$out/server.jsonl"; }
    if ! "$DAPPLED" serve --help >/dev/null 2>&1; then skip "dappled serve is not available"; return; fi
    "$DAPPLED" serve --listen 127.0.0.1:0 --no-default-scene --workers "$threads" --quiet > "$srv_out" 2> "$srv_err" &
    local pid=$! port=""
    trap 'kill '$pid' 2>/dev/null || true' EXIT
    for _ in $(seq 100); do
        port=$(sed -n 's|.*listening on http://127\.0\.0\.1:\([0-9]*\).*|\1|p' "$srv_out" | head -1)
        [ -n "$port" ] && break
        kill -0 $pid 2>/dev/null || break
        sleep 0.1
    done
    if [ -z "$port" ]; then kill $pid 2>/dev/null || true; wait $pid 2>/dev/null || true; skip "dappled serve did not start"; return; fi
    say "server on 127.0.0.1:$port (pid $pid, $threads workers)"
    local posted
    posted=$(curl -s --max-time 300 -H 'Content-Type: application/json' --data-binary @"$scene" \
        "http://127.0.0.1:$port/v1/scenes?wait=1" || true)
    if ! grep -q '"ready"' <<<"$posted"; then
        kill $pid; wait $pid 2>/dev/null || true; skip "posting the scene failed: ${posted//\"/\'}"; return
    fi
    "$HTTPLOAD" --port "$port" --body "$body" --clients 1 --requests 10 > /dev/null # warm-up
    # Interleaved rounds, so that load from other processes hits both sides alike:
    # HTTP (1 client), in process with the server's thread count, in process on 1 thread.
    local rounds=4 per=$((nlat / 4)) r
    rm -f "$out"/lat-*.txt
    for r in $(seq $rounds); do
        "$HTTPLOAD" --port "$port" --body "$body" --clients 1 --requests $per --max-seconds 60 \
            --dump "$out/lat-http.txt" > /dev/null
        for t in "$threads" 1; do
            "$BENCH" latency --scene "$scene" --effect ao --mode prefiltered --width 64 --height 64 --spp 1 \
                --rays 4 --threads $t --requests $per --dump "$out/lat-inproc$t.txt" > /dev/null
        done
    done
    pct() { sort -n "$1" | awk -v q="$2" '{v[NR] = $1} END {k = int(q * NR + 0.999999); if (k < 1) k = 1; printf "%.3f", v[k]}'; }
    local h50 h99 i50 i99 s50 s99
    h50=$(pct "$out/lat-http.txt" 0.5); h99=$(pct "$out/lat-http.txt" 0.99)
    i50=$(pct "$out/lat-inproc$threads.txt" 0.5); i99=$(pct "$out/lat-inproc$threads.txt" 0.99)
    s50=$(pct "$out/lat-inproc1.txt" 0.5); s99=$(pct "$out/lat-inproc1.txt" 0.99)
    printf '{"kind":"server_overhead","render":"%s","requests":%s,"threads":%s,"http_p50_ms":%s,"http_p99_ms":%s,"inprocess_p50_ms":%s,"inprocess_p99_ms":%s,"inprocess1_p50_ms":%s,"inprocess1_p99_ms":%s}\n' \
        "$render" $((rounds * per)) "$threads" "$h50" "$h99" "$i50" "$i99" "$s50" "$s99" >> "$out/server.jsonl"
    say "latency p50: HTTP $h50 ms, in process $i50 ms ($threads threads), $s50 ms (1 thread)"
    field() { grep -oE "\"$1\":[0-9.e+-]+" <<<"$2" | head -1 | cut -d: -f2; }
    for c in 1 8 64; do
        local rpc=$rpc1
        [ $c = 8 ] && rpc=$rpc8
        [ $c = 64 ] && rpc=$rpc64
        local line
        line=$("$HTTPLOAD" --port "$port" --body "$body" --clients $c --requests $rpc --max-seconds 60)
        echo "$line" | sed "s|^{|{\"kind\":\"server_load\",\"render\":\"$render\",|" >> "$out/server.jsonl"
        say "$c clients: $(field requests_per_second "$line") requests/s, p99 $(field p99_ms "$line") ms, errors $(field errors "$line")"
    done
    # Overload (issue 18): clients that ignore Retry-After and retry at once, at 1x, 2x and 3x
    # the queue bound (64 connections each), then a polite client from 127.0.0.2 (it honours
    # Retry-After) beside the 3x load, against the same client on the idle server.
    local q=64 osec=8 m idle beside
    [ -n "$QUICK" ] && osec=3
    idle=$("$HTTPLOAD" --port "$port" --body "$body" --clients 1 --requests 100000 --max-seconds "$osec" --source 127.0.0.2)
    for m in 1 2 3; do
        line=$("$HTTPLOAD" --port "$port" --body "$body" --clients $((m * q)) --requests 100000 --max-seconds "$osec" \
            --retry-at-once)
        echo "$line" | sed "s|^{|{\"kind\":\"server_overload\",\"render\":\"$render\",\"queue\":$q,\"multiple\":$m,|" >> "$out/server.jsonl"
        say "overload ${m}x ($((m * q)) connections, retry at once): $(field ok_per_second "$line") renders/s, $(field busy_per_second "$line") 503/s"
    done
    "$HTTPLOAD" --port "$port" --body "$body" --clients 1 --requests 100000 --max-seconds $((osec - 1)) \
        --source 127.0.0.2 --honor-retry-after > "$out/polite.json" &
    local polite=$!
    "$HTTPLOAD" --port "$port" --body "$body" --clients $((3 * q)) --requests 100000 --max-seconds "$osec" \
        --retry-at-once > /dev/null
    wait $polite || true
    beside=$(cat "$out/polite.json")
    printf '{"kind":"server_fairness","render":"%s","queue":%s,"hammer_connections":%s,"idle_p50_ms":%s,"idle_ok":%s,"beside_p50_ms":%s,"beside_p90_ms":%s,"beside_ok":%s,"beside_busy":%s}\n' \
        "$render" $q $((3 * q)) "$(field p50_ms "$idle")" "$(field ok "$idle")" "$(field p50_ms "$beside")" \
        "$(field p90_ms "$beside")" "$(field ok "$beside")" "$(field busy "$beside")" >> "$out/server.jsonl"
    say "polite client p50: $(field p50_ms "$idle") ms idle, $(field p50_ms "$beside") ms beside 3x overload ($(field busy "$beside") 503s)"
    kill $pid
    wait $pid 2>/dev/null || true
}
if stage server; then stamp server; server; else say "server: kept from the last run"; fi

# The planner (issue 15): targets -> plan, achieved/predicted/estimated RMSE, CPU
# seconds, and the cheapest fixed setting that meets each target.
planner() {
    say "planner $1 ($3, $4x$5, targets $6)"
    "$BENCH" planner --name "$1" --scene "tests/bench/scenes/$2" --effect "$3" --width "$4" --height "$5" --spp 1 \
        --targets "$6" --ref-rays "$7" --max-rays 256 --auto-rays 4,16,64 --threads "$threads" \
        --out "$out/planner.jsonl"
}
if ! stage planner; then
    say "planner: kept from the last run"
elif [ -n "$QUICK" ]; then
    stamp planner
    planner bush-200k bush-small.json ao 64 48 0.04,0.025,0.015 512
    planner hairball hair.json shadow 64 48 0.04,0.025,0.015 512
else
    stamp planner
    planner bush bush.json ao 128 96 0.04,0.025,0.015,0.01 1024
    planner hairball hair.json shadow 128 96 0.04,0.025,0.015,0.01 1024
    planner scopia-bush scopia.json shadow 128 96 0.04,0.025,0.015,0.01 1024
fi

# --- 4. report and plots ---
"$BENCH" report "$out"
if command -v gnuplot >/dev/null 2>&1; then
    (cd "$out" && gnuplot plots.gp) && say "plots: $out/accuracy.png, $out/scaling.png"
else
    say "gnuplot not found: plots skipped (install gnuplot-nox)"
fi
say "done: $out/results.md, $out/results.json"
