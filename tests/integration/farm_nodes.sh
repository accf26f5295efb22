#!/usr/bin/env bash
# farm_nodes.sh - `dapple render --nodes`: a frame rendered as tiles across
# three daemons, of which only the first holds the scene (the others get its
# file pushed), is byte-identical to a single-node render with the same seed
# (PFM: no metadata) and pixel-identical as PNG; also when one daemon is
# killed mid-frame (its tiles go to the others). `dapple assemble` refuses tiles
# that do not cover the frame exactly once.
. "$(dirname "$0")/lib.sh"
: "${DAPPLE:?set DAPPLE to the dapple client binary}"

start_server A --no-default-scene --workers 2 || exit 1
start_server B --no-default-scene --workers 1 || exit 1
start_server C --no-default-scene --workers 1 || exit 1
post_json "$A_URL/v1/scenes?wait=1" "$SCENE_SMALL"
check "scene_ready_on_the_first_node_only" [ "$CODE" = 201 ]

ARGS=(--scene small --width 96 --height 72 --seed 7 --spp 2 --rays 4)
"$DAPPLE" --server "$A_URL" --quiet render "${ARGS[@]}" -o "$T_TMP/single.pfm"
check "single_node_render" [ -s "$T_TMP/single.pfm" ]
"$DAPPLE" --quiet render --nodes "$A_URL,$B_URL,$C_URL" "${ARGS[@]}" --tile-size 32 -o "$T_TMP/multi.pfm" 2>"$T_TMP/multi.err"
check "three_node_render_is_byte_identical" cmp "$T_TMP/single.pfm" "$T_TMP/multi.pfm"
req GET "$B_URL/v1/scenes/small"
check "a_node_without_the_scene_got_its_file" grep -q '"source":"upload"' "$BODY"
check "the_pushed_scene_was_not_prefiltered_again" grep -q '"state":"ready"' "$BODY"

"$DAPPLE" --server "$A_URL" --quiet render "${ARGS[@]}" --effect ao --output shaded -o "$T_TMP/single.png"
"$DAPPLE" --quiet render --nodes "$A_URL,$B_URL,$C_URL" "${ARGS[@]}" --effect ao --output shaded --tile-size 40 \
    --in-flight 1 -o "$T_TMP/multi.png"
check "three_node_png_is_pixel_identical" "$DAPPLE" --quiet compare "$T_TMP/single.png" "$T_TMP/multi.png" --max-rmse 0

# Kill C once it has rendered a tile: the frame still comes out whole and identical.
BIG=(--scene small --width 192 --height 144 --seed 9 --spp 2 --rays 8)
"$DAPPLE" --server "$A_URL" --quiet render "${BIG[@]}" -o "$T_TMP/single-big.pfm"
"$DAPPLE" --json render --nodes "$A_URL,$B_URL,$C_URL" "${BIG[@]}" --tile-size 12 --in-flight 1 \
    -o "$T_TMP/killed.pfm" >"$T_TMP/killed.json" 2>"$T_TMP/killed.err" &
client=$!
for i in $(seq 1 400); do
    grep -q '"path":"/v1/renders","status":200' "$C_LOG" && break
    sleep 0.02
done
kill -KILL "$C_PID"
wait "$C_PID" 2>/dev/null
crc=0
wait "$client" || crc=$?
check "render_survives_a_node_killed_mid_frame" [ "$crc" = 0 ]
check "frame_with_a_node_killed_is_byte_identical" cmp "$T_TMP/single-big.pfm" "$T_TMP/killed.pfm"
check "the_killed_node_was_dropped" grep -q '"dropped":true' "$T_TMP/killed.json"

# dapple assemble: tiles from dappled render --tile, and refusals.
F="$T_TMP/small.dapple"
curl -s -o "$F" "$A_URL/v1/scenes/small/prefiltered"
for t in 0,0,48,36 48,0,48,36 0,36,48,36 48,36,48,36; do
    "$DAPPLED" render "$F" --tile "$t" --width 96 --height 72 --seed 7 --spp 2 --rays 4 \
        -o "$T_TMP/t-${t//,/_}.exr" >/dev/null
done
"$DAPPLED" render "$F" --width 96 --height 72 --seed 7 --spp 2 --rays 4 -o "$T_TMP/whole.pfm" >/dev/null
"$DAPPLE" --quiet assemble -o "$T_TMP/assembled.pfm" "$T_TMP"/t-*.exr
check "assembled_cli_tiles_are_byte_identical_to_the_whole_frame" cmp "$T_TMP/whole.pfm" "$T_TMP/assembled.pfm"
check "cli_file_render_matches_the_server_render" cmp "$T_TMP/whole.pfm" "$T_TMP/single.pfm"
rc=0
"$DAPPLE" --quiet assemble -o "$T_TMP/x.pfm" "$T_TMP"/t-0_0_*.exr 2>"$T_TMP/asm.err" || rc=$?
check "assemble_refuses_a_frame_with_a_hole" bash -c "[ $rc = 1 ] && grep -q 'in no tile' '$T_TMP/asm.err'"
rc=0
"$DAPPLE" --quiet assemble -o "$T_TMP/x.pfm" "$T_TMP"/t-*.exr "$T_TMP/t-0_0_48_36.exr" 2>"$T_TMP/asm.err" || rc=$?
check "assemble_refuses_overlapping_tiles" bash -c "[ $rc = 1 ] && grep -q 'overlaps' '$T_TMP/asm.err'"
rc=0
"$DAPPLE" --quiet assemble -o "$T_TMP/x.pfm" "$T_TMP/single.pfm" 2>"$T_TMP/asm.err" || rc=$?
check "assemble_refuses_a_tile_without_its_window" bash -c "[ $rc = 1 ] && grep -q 'names no tile window' '$T_TMP/asm.err'"

for v in A B; do
    pid_var="${v}_PID"
    check "daemon_${v}_exits_cleanly" stop_server "${!pid_var}"
done
t_done
