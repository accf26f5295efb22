#!/usr/bin/env bash
# rays.sh - occlusion-ray throughput of `dappled render` on the default tree at
# about 100k and 1M triangles, 2 threads, ordinary and prefiltered modes.
# Usage: DAPPLED=build/dappled bash tests/bench/rays.sh   (prints a Markdown table)
set -euo pipefail
: "${DAPPLED:=build/dappled}"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
field() { grep -oE "\"$1\":[0-9.e+-]+" <<<"$2" | head -1 | cut -d: -f2; }
echo "| triangles | effect | mode | occlusion rays/s | node visits / ray | build s | prefilter s |"
echo "|---|---|---|---|---|---|---|"
for leaves in 50000 500000; do
    cat >"$tmp/tree.json" <<EOT
{"geometry":[{"procedural":"tree","leaves":$leaves,"seed":7},{"procedural":"ground","size":20}],
 "lights":[{"type":"rect","corner":[-3,9,-1],"u":[2,0,0],"v":[0,0,2]}],
 "camera":{"eye":[0,3,10],"look_at":[0,2,0],"fov_deg":40},"effects":["shadow","ao"],"ao":{"distance":2}}
EOT
    for effect in shadow ao; do
        for mode in ordinary prefiltered; do
            out=$("$DAPPLED" render "$tmp/tree.json" -o "$tmp/out.exr" --threads 2 --width 128 --height 128 \
                --spp 4 --rays 16 --effect "$effect" --mode "$mode")
            rays=$(field occlusion_rays "$out")
            visits=$(field occlusion_node_visits "$out")
            printf "| %s | %s | %s | %.0f | %.1f | %s | %s |\n" "$(field triangles "$out")" "$effect" "$mode" \
                "$(field occlusion_rays_per_second "$out")" "$(awk -v v="$visits" -v r="$rays" 'BEGIN{print v/r}')" \
                "$(field build_seconds "$out")" "$(field prefilter_seconds "$out")"
        done
    done
done
