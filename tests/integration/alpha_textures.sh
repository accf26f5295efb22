#!/usr/bin/env bash
# alpha_textures.sh - alpha-textured cards end to end on the ez-tree oak (leaf
# cards cut out by the alpha of textures/oak_color.png, its OBJ's map_d): the
# material's texture is found and only the leaf triangles read it, every ISA
# path renders the same bytes in both modes, prefiltered agrees with ordinary
# once converged (block MAE), a scene file carries the texture and renders the
# same bytes, "alpha_texture": false ignores the material, and the server lists
# the texture in the summary and refuses bad textures naming the field.
. "$(dirname "$0")/lib.sh"

DAPPLE=${DAPPLE:-$(dirname "$DAPPLED")/dapple}
OAK="$DAPPLE_TESTDATA/oak.json"
"$DAPPLED" render "$OAK" -o "$T_TMP/probe.pfm" --width 4 --height 4 >"$T_TMP/probe.json"
check "alpha_oak_reads_one_texture_for_its_leaves" bash -c \
    "grep -q '\"alpha_textures\":1,' $T_TMP/probe.json && grep -q '\"textured_triangles\":10560,' $T_TMP/probe.json"

paths=()
for isa in scalar sse2 avx2 avx512; do
    "$DAPPLED" render "$OAK" --isa "$isa" -o "$T_TMP/p.pfm" --width 4 --height 4 >/dev/null 2>&1 && paths+=("$isa")
done
same=1
for mode in ordinary prefiltered; do
    for isa in "${paths[@]}"; do
        "$DAPPLED" render "$OAK" --isa "$isa" -o "$T_TMP/$isa-$mode.pfm" --width 40 --height 30 --spp 2 --rays 16 \
            --mode "$mode" --lambda 0.05 --effect shadow >/dev/null || same=0
        cmp -s "$T_TMP/scalar-$mode.pfm" "$T_TMP/$isa-$mode.pfm" || same=0
    done
done
check "alpha_oak_same_bytes_on_every_isa_path (${paths[*]})" [ "$same" = 1 ]

# Converged (256 shadow rays a sample), prefiltered rays stopping at nodes: within block MAE 0.01.
conv="--width 24 --height 24 --spp 4 --rays 256 --effect shadow --lambda 0.1"
"$DAPPLED" render "$OAK" $conv --mode ordinary -o "$T_TMP/ord.pfm" >/dev/null
"$DAPPLED" render "$OAK" $conv --mode prefiltered -o "$T_TMP/pf.pfm" >"$T_TMP/pf.json"
stops=$(jget terminated_at_nodes "$T_TMP/pf.json")
check "alpha_oak_prefiltered_rays_stop_at_nodes ($stops)" [ "${stops:-0}" -gt 1000 ]
mae=$("$DAPPLE" compare "$T_TMP/pf.pfm" "$T_TMP/ord.pfm" --json | jget block8_mae /dev/stdin)
check "alpha_oak_prefiltered_matches_ordinary_block_mae_below_0.01 ($mae)" \
    awk -v m="$mae" 'BEGIN { exit !(m != "" && m < 0.01) }'

"$DAPPLED" prefilter "$OAK" -o "$T_TMP/oak.dapple" >/dev/null
"$DAPPLED" render "$T_TMP/oak.dapple" -o "$T_TMP/file.pfm" --width 40 --height 30 --spp 2 --rays 16 \
    --mode prefiltered --lambda 0.05 --effect shadow >/dev/null
check "alpha_oak_scene_file_renders_the_same_bytes" cmp -s "$T_TMP/file.pfm" "$T_TMP/scalar-prefiltered.pfm"

sed 's/"alpha_mode": "mask"/"alpha_texture": false/' "$OAK" >"$T_TMP/oak-false.json"
sed -i "s#models/ez-tree-oak#$DAPPLE_TESTDATA/models/ez-tree-oak#" "$T_TMP/oak-false.json"
"$DAPPLED" render "$T_TMP/oak-false.json" -o "$T_TMP/f.pfm" --width 4 --height 4 >"$T_TMP/false.json"
check "alpha_texture_false_ignores_the_material" grep -q '"alpha_textures":0,' "$T_TMP/false.json"

start_server S --no-default-scene --workers 1 --scene-root "$DAPPLE_TESTDATA" || exit 1
post_json "$S_URL/v1/scenes?wait=1" "$(cat "$OAK")"
check "alpha_server_summary_lists_the_texture" bash -c "grep -q '\"textured_triangles\":10560' $BODY &&
    grep -q '\"source\":\"models/ez-tree-oak/textures/oak_color.png\"' $BODY && grep -q '\"mode\":\"mask\"' $BODY"
card='{"geometry":[{"triangles":[0,0,0, 1,0,0, 1,0,1],"uv":[0,0,1,0,1,1],"alpha_texture":"TEX"}],"effects":["ao"]}'
post_json "$S_URL/v1/scenes?wait=1" "${card/TEX/models/ez-tree-oak/textures/missing.png}"
check "alpha_missing_texture_is_422_naming_the_field" is_error 422 unprocessable "geometry\\[0\\].alpha_texture"
post_json "$S_URL/v1/scenes?wait=1" "${card/TEX/../oak.json}"
check "alpha_texture_leaving_the_root_is_400_naming_the_field" is_error 400 bad_request "geometry\\[0\\].alpha_texture"
post_json "$S_URL/v1/scenes?wait=1" "${card/TEX/oak.json}"
check "alpha_undecodable_texture_is_400_naming_the_field" is_error 400 bad_request "geometry\\[0\\].alpha_texture"
# The id covers the texture a mesh's material names: another texture, another id (and scene).
mkdir -p "$T_TMP/root/models"
cp -r "$DAPPLE_TESTDATA/models/ez-tree-oak" "$T_TMP/root/models/"
start_server R --no-default-scene --workers 1 --scene-root "$T_TMP/root" || exit 1
post_json "$R_URL/v1/scenes?wait=1" "$(cat "$OAK")"
id1=$(jget id)
post_json "$R_URL/v1/scenes?wait=1" "$(cat "$OAK")"
same=$(jget id)
req DELETE "$R_URL/v1/scenes/$id1"
cp "$DAPPLE_TESTDATA/../images/oak-textured-ordinary.png" "$T_TMP/root/models/ez-tree-oak/textures/oak_color.png"
post_json "$R_URL/v1/scenes?wait=1" "$(cat "$OAK")"
id2=$(jget id)
check "alpha_scene_id_covers_the_material_texture_bytes" bash -c "[ ${#id1} = 64 ] && [ '$same' = '$id1' ] &&
    [ ${#id2} = 64 ] && [ '$id1' != '$id2' ]"
t_done
