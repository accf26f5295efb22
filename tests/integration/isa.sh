#!/usr/bin/env bash
# isa.sh - the SIMD path is chosen, forced and reported: `dappled render --isa`
# on every path this machine runs gives the same PFM bytes in both modes, the
# statistics line names the path, DAPPLE_ISA does what --isa does, an unknown
# path is a usage error naming isa, and `dappled serve --isa` reports its path
# in /healthz and in a render's X-Dapple-Stats.
. "$(dirname "$0")/lib.sh"

SCENE="$T_TMP/small.json"
printf '%s\n' "$SCENE_SMALL" >"$SCENE"
paths=()
for isa in scalar sse2 avx2 avx512; do
    "$DAPPLED" render "$SCENE" --isa "$isa" -o "$T_TMP/probe.pfm" --width 4 --height 4 >/dev/null 2>&1 &&
        paths+=("$isa")
done
echo "# isa paths here: ${paths[*]}"
check "isa_scalar_path_always_runs" [ "${paths[0]:-}" = scalar ]

same=1 named=1
for mode in ordinary prefiltered; do
    for isa in "${paths[@]}"; do
        "$DAPPLED" render "$SCENE" --isa="$isa" -o "$T_TMP/$isa-$mode.pfm" --width 48 --height 36 --spp 2 \
            --rays 9 --mode "$mode" --seed 3 >"$T_TMP/$isa-$mode.json" || same=0
        grep -q "\"isa\":\"$isa\"" "$T_TMP/$isa-$mode.json" || named=0
        cmp -s "$T_TMP/scalar-$mode.pfm" "$T_TMP/$isa-$mode.pfm" || {
            echo "  $isa $mode differs from scalar" >&2
            same=0
        }
    done
done
check "isa_every_path_renders_the_same_bytes" [ "$same" = 1 ]
check "isa_statistics_name_the_path" [ "$named" = 1 ]

env_isa=$(DAPPLE_ISA=scalar "$DAPPLED" render "$SCENE" -o "$T_TMP/env.pfm" --width 8 --height 8 | jget isa /dev/stdin)
check "isa_environment_variable_forces_the_path" [ "$env_isa" = scalar ]

rc=0
"$DAPPLED" render "$SCENE" --isa avx9000 -o "$T_TMP/never.pfm" 2>"$T_TMP/bad.err" >/dev/null || rc=$?
grep -q '^dappled render: isa: ' "$T_TMP/bad.err" || rc="$rc, message: $(head -c 200 "$T_TMP/bad.err")"
check "isa_unknown_path_is_usage_error_naming_isa" [ "$rc" = 2 ]

rc=0
"$DAPPLED" serve --listen 127.0.0.1:0 --isa avx9000 >/dev/null 2>"$T_TMP/serve.err" || rc=$?
check "isa_serve_refuses_unknown_path" [ "$rc" = 2 ]

start_server S --no-default-scene --workers 1 --isa scalar --scene "$SCENE" || exit 1
req GET "$S_URL/healthz"
check "isa_healthz_reports_the_path" [ "$(jget isa)" = scalar ]
wait_ready "$S_URL" 200
req GET "$S_URL/v1/render?scene=small&width=8&height=8&spp=1&rays=2"
check "isa_render_stats_report_the_path" grep -qi '^X-Dapple-Stats:.*"isa":"scalar"' "$HDRS"
t_done
