#!/usr/bin/env bash
# curl-examples.sh [URL] - the API of API.md by example, with curl only. Runs
# each example against a server (default http://127.0.0.1:8080) and writes
# images into ./dapple-examples/. Read it as documentation or run it:
#   make run &                  # or: build/dappled serve
#   bash clients/curl-examples.sh
# With a server started with --token, export DAPPLE_TOKEN=... first.
set -eu
U=${1:-http://127.0.0.1:8080}
OUT=${OUT:-dapple-examples}
mkdir -p "$OUT"
AUTH=()
[ -n "${DAPPLE_TOKEN:-}" ] && AUTH=(-H "Authorization: Bearer $DAPPLE_TOKEN")
say() { printf '\n# %s\n' "$*"; }

say "health, readiness (503 until the start-up scenes are ready), metrics"
curl -s "$U/healthz"
curl -s "$U/readyz"
curl -s "$U/metrics" | grep -E '^dapple_(scenes_resident|scene_bytes|jobs)' || true

say "the resident scenes, and one of them by name"
curl -s "$U/v1/scenes" | head -c 400; echo
curl -s "$U/v1/scenes/default" | head -c 400; echo

say "post a scene and wait until it is prefiltered (201 new, 200 if already resident)"
curl -s "${AUTH[@]}" -H 'Content-Type: application/json' "$U/v1/scenes?wait=1" --data-binary '{
  "name": "bush",
  "geometry": [
    {"procedural": "tree", "leaves": 20000, "seed": 7, "opacity": 0.85},
    {"procedural": "ground", "size": 20}
  ],
  "lights": [{"type": "rect", "corner": [-1, 8, -1], "u": [2, 0, 0], "v": [0, 0, 2]}],
  "camera": {"eye": [0, 3, 10], "look_at": [0, 2, 0], "fov_deg": 40},
  "effects": ["shadow", "ao"],
  "ao": {"distance": 2.0}
}' | head -c 300; echo

say "render it (POST): a PNG, with X-Dapple-Stats and X-Dapple-Plan headers"
curl -s "${AUTH[@]}" -D "$OUT/headers.txt" -o "$OUT/bush-shadow.png" -H 'Content-Type: application/json' "$U/v1/renders" \
  --data-binary '{"scene": "bush", "effect": "shadow", "output": "shaded", "width": 320, "height": 240, "spp": 4, "rays": 16}'
grep -i '^x-dapple' "$OUT/headers.txt"

say "the same with GET and flat query names (for curl and browsers)"
curl -s -o "$OUT/bush-ao.png" "$U/v1/render?scene=bush&effect=ao&output=shaded&width=320&height=240&camera.eye=4,3,8"

say "statistics only, no image"
curl -s "$U/v1/render?scene=bush&effect=ao&width=64&height=64&format=json"

say "a tile: the same pixels as that window of the full image; float formats: exr, tiff, pfm"
curl -s -o "$OUT/tile.exr" "$U/v1/render?scene=bush&width=320&height=240&tile=160,120,80,60&format=exr"

say "an accuracy instead of a ray count: the planner picks mode and rays (X-Dapple-Plan says why)"
curl -s -D - -o "$OUT/bush-target.png" "$U/v1/render?scene=bush&effect=ao&width=128&height=96&target_rmse=0.02" \
    | grep -i '^x-dapple-plan'
say "a CPU-time budget (ms, pilot included), mode auto, and a render's own noise estimate"
curl -s "$U/v1/render?scene=bush&effect=ao&width=128&height=96&time_budget_ms=300&format=json"
curl -s "$U/v1/render?scene=bush&effect=ao&width=128&height=96&mode=auto&rays=8&format=json"
curl -s "$U/v1/render?scene=bush&effect=ao&width=128&height=96&rays=8&estimate_error=true&format=json"
say "the measured error-vs-time curve of both modes"
curl -s "$U/v1/scenes/bush/accuracy?effect=ao&width=128&height=96"

say "an async job: 202, poll its progress, fetch the image"
JOB=$(curl -s "${AUTH[@]}" -H 'Content-Type: application/json' "$U/v1/renders" \
  --data-binary '{"scene": "bush", "width": 640, "height": 480, "spp": 8, "rays": 32, "async": true}' |
  sed -n 's/.*"job":"\([0-9a-f]*\)".*/\1/p')
until curl -s "${AUTH[@]}" "$U/v1/jobs/$JOB" | tee "$OUT/job.json" | grep -qE '"state":"(done|failed|cancelled)"'; do
  sed -n 's/.*"progress":\([0-9.]*\).*/progress \1/p' "$OUT/job.json"; sleep 0.5
done
curl -s "${AUTH[@]}" -o "$OUT/bush-big.png" "$U/v1/jobs/$JOB/image"

say "cancel a job (workers stop within 100 ms)"
JOB=$(curl -s "${AUTH[@]}" -H 'Content-Type: application/json' "$U/v1/renders" \
  --data-binary '{"scene": "bush", "width": 2048, "height": 2048, "spp": 4, "rays": 32, "async": true}' |
  sed -n 's/.*"job":"\([0-9a-f]*\)".*/\1/p')
curl -s "${AUTH[@]}" -X DELETE "$U/v1/jobs/$JOB"

say "errors are JSON naming the field"
curl -s "$U/v1/render?scene=bush&width=0"
curl -s "$U/v1/render?scene=bush&camera.fov_deg=1e999"

say "delete the scene (renders already running on it finish first)"
curl -s "${AUTH[@]}" -X DELETE -o /dev/null -w '%{http_code}\n' "$U/v1/scenes/bush"
echo "images in $OUT/"
