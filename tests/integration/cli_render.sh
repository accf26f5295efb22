#!/usr/bin/env bash
# cli_render.sh - `dappled render` is the render request of API.md on the
# command line: a bad flag fails naming the same field as the same bad value
# in a POST /v1/renders; "--flag=value" and "--flag value" are one request; a
# render through the command line equals the same request through HTTP, pixel
# for pixel (PFM carries no metadata, so the files compare byte for byte); the
# other subcommands parse "--flag=value" too.
. "$(dirname "$0")/lib.sh"

SCENE="$T_TMP/small.json"
printf '%s\n' "$SCENE_SMALL" >"$SCENE"
start_server S --no-default-scene --workers=2 --scene="$SCENE" || exit 1
wait_ready "$S_URL" 200
check "serve_takes_flag_equals_value" [ "$CODE" = 200 ]

# cli_field FLAGS...: the field named by `dappled render` refusing FLAGS (exit 2).
cli_field() {
    local rc=0
    "$DAPPLED" render "$SCENE" -o "$T_TMP/never.png" --threads=1 "$@" 2>"$T_TMP/cli.err" >/dev/null || rc=$?
    [ "$rc" = 2 ] || { echo "  exit $rc for $*: $(head -c 300 "$T_TMP/cli.err")" >&2; return 1; }
    sed -n 's/^dappled render: \([^:]*\): .*/\1/p' "$T_TMP/cli.err" | head -1
}
# same_field NAME JSON FLAGS...: the API refuses JSON (fields of a render of
# "small") and the command line refuses FLAGS, both naming the same field.
same_field() {
    local name=$1 json=$2
    shift 2
    post_json "$S_URL/v1/renders" "{\"scene\":\"small\",$json}"
    local api cli
    api=$(jget field)
    cli=$(cli_field "$@")
    if [ "${CODE:0:1}" = 4 ] && [ -n "$api" ] && [ "$api" = "$cli" ]; then
        ok "$name"
    else
        fail "$name" "API $CODE field '$api', CLI field '$cli' ($(head -c 200 "$T_TMP/cli.err"))"
    fi
}
same_field cli_zero_width_names_width_as_api '"width":0' --width=0
same_field cli_height_over_limit_names_height '"height":20000' --height 20000
same_field cli_zero_spp_names_spp '"spp":0' --spp=0
same_field cli_too_many_rays_names_rays '"rays":5000' --rays=5000
same_field cli_unknown_effect_names_effect '"effect":"glow"' --effect=glow
same_field cli_unknown_mode_names_mode '"mode":"fast"' --mode fast
same_field cli_unknown_output_names_output '"output":"x"' --output=x
same_field cli_light_out_of_range_names_light '"light":9' --light=9
same_field cli_negative_ao_distance_names_ao_distance '"effect":"ao","ao_distance":-1' --effect=ao --ao-distance=-1
same_field cli_fov_out_of_range_names_camera_fov '"camera":{"fov_deg":200}' --camera-fov=200
same_field cli_eye_at_look_at_names_camera '"camera":{"eye":[0,1,0],"look_at":[0,1,0]}' \
    --camera-eye=0,1,0 --camera-look-at 0,1,0
same_field cli_tile_outside_image_names_tile '"tile":{"x":0,"y":0,"width":999,"height":10}' --tile=0,0,999,10
same_field cli_negative_seed_names_seed '"seed":-1' --seed=-1
same_field cli_over_ray_budget_names_rays '"width":16384,"height":16384,"spp":4096' \
    --width=16384 --height=16384 --spp=4096
check "cli_bad_number_names_width" [ "$(cli_field --width=12abc)" = width ]
check "cli_own_flags_keep_their_fields" [ "$(cli_field --lambda=70)" = prefilter.lambda ]
check "cli_near_out_of_range_names_prefilter_near" [ "$(cli_field --near=17)" = prefilter.near ]
check "cli_flag_without_value_is_usage_error" [ "$(cli_field --width)" = --width ]
check "cli_unknown_flag_is_usage_error" [ "$(cli_field --no-such-flag=1)" = --no-such-flag ]

# The same shadow render three ways: --flag=value, --flag value, POST /v1/renders.
R='"effect":"shadow","width":40,"height":30,"spp":2,"rays":4,"seed":7,"light":0'
"$DAPPLED" render "$SCENE" -o "$T_TMP/eq.pfm" --effect=shadow --width=40 --height=30 --spp=2 --rays=4 \
    --seed=7 --light=0 --threads=2 >/dev/null 2>"$T_TMP/cli.err"
check "cli_render_with_equals_succeeds" [ -s "$T_TMP/eq.pfm" ]
"$DAPPLED" render "$SCENE" --output-file "$T_TMP/sp.pfm" --effect shadow --width 40 --height 30 --spp 2 \
    --rays 4 --seed 7 --light 0 --threads 1 >/dev/null 2>>"$T_TMP/cli.err"
check "cli_equals_and_space_forms_render_the_same" cmp -s "$T_TMP/eq.pfm" "$T_TMP/sp.pfm"
# OpenImageIO's module and its ~260 libraries load only for an image that
# needs them (README, Set-up): the loader's own log (LD_DEBUG) says which.
LD_DEBUG=files "$DAPPLED" render "$SCENE" -o "$T_TMP/ld.pfm" --width=8 --height=8 --spp=1 --rays=1 \
    >/dev/null 2>"$T_TMP/ld-pfm.err"
check "pfm_render_loads_no_openimageio" bash -c "[ -s '$T_TMP/ld.pfm' ] && ! grep -q 'file=libOpenImageIO' '$T_TMP/ld-pfm.err'"
LD_DEBUG=files "$DAPPLED" prefilter "$SCENE" -o "$T_TMP/ld.dapple" >/dev/null 2>"$T_TMP/ld-pf.err"
check "prefilter_loads_no_openimageio" bash -c "[ -s '$T_TMP/ld.dapple' ] && ! grep -q 'file=libOpenImageIO' '$T_TMP/ld-pf.err'"
LD_DEBUG=files "$DAPPLED" render "$SCENE" -o "$T_TMP/ld.png" --width=8 --height=8 --spp=1 --rays=1 \
    >/dev/null 2>"$T_TMP/ld-png.err"
check "png_render_loads_the_module_beside_dappled" bash -c "grep -q 'file=/.*/libdapple_oiio.so .*dynamically loaded by' '$T_TMP/ld-png.err' && grep -q 'file=libOpenImageIO' '$T_TMP/ld-png.err'"
rc=0
DAPPLE_IMAGE_MODULE=/nonexistent/libdapple_oiio.so "$DAPPLED" render "$SCENE" -o "$T_TMP/nomod.png" --width=8 \
    --height=8 --spp=1 --rays=1 >/dev/null 2>"$T_TMP/nomod.err" || rc=$?
check "png_without_the_module_exits_1_naming_it" bash -c "[ $rc = 1 ] && grep -q 'OpenImageIO) is not available: /nonexistent/libdapple_oiio.so' '$T_TMP/nomod.err' && [ ! -e '$T_TMP/nomod.png' ]"
CODE=$(curl -s -o "$T_TMP/http.pfm" -w '%{http_code}' -H 'Content-Type: application/json' \
    --data-binary "{\"scene\":\"small\",$R,\"format\":\"pfm\"}" "$S_URL/v1/renders")
check "http_pfm_render_200" [ "$CODE" = 200 ]
check "cli_render_equals_http_render_bit_for_bit" cmp -s "$T_TMP/eq.pfm" "$T_TMP/http.pfm"

# An AO tile of an ordinary render from another camera, forced and shaded.
R='"effect":"ao","mode":"ordinary","output":"shaded","width":64,"height":48,"spp":1,"rays":3,"seed":3,'
R+='"ao_distance":0.5,"camera":{"eye":[1,2,5],"fov_deg":50},"tile":{"x":8,"y":4,"width":20,"height":16}'
"$DAPPLED" render "$SCENE" -o "$T_TMP/ao.pfm" --effect=ao --mode=ordinary --output=shaded --width=64 \
    --height=48 --spp=1 --rays=3 --seed=3 --ao-distance=0.5 --camera-eye=1,2,5 --camera-fov=50 \
    --tile=8,4,20,16 --tile-size=8 >/dev/null 2>>"$T_TMP/cli.err"
CODE=$(curl -s -o "$T_TMP/ao-http.pfm" -w '%{http_code}' -H 'Content-Type: application/json' \
    --data-binary "{\"scene\":\"small\",$R,\"format\":\"pfm\"}" "$S_URL/v1/renders")
check "http_ao_tile_200" [ "$CODE" = 200 ]
check "cli_ao_tile_equals_http_bit_for_bit" cmp -s "$T_TMP/ao.pfm" "$T_TMP/ao-http.pfm"

# Image metadata keeps a seed of 16 digits exactly (a JSON number printer keeps 15).
SEED=9007199254740991
"$DAPPLED" render "$SCENE" -o "$T_TMP/seed.png" --width=8 --height=8 --spp=1 --rays=1 --seed=$SEED >/dev/null \
    2>>"$T_TMP/cli.err"
check "cli_image_settings_keep_the_exact_seed" grep -aq "\"seed\":$SEED," "$T_TMP/seed.png"
CODE=$(curl -s -o "$T_TMP/seed-http.png" -w '%{http_code}' -H 'Content-Type: application/json' \
    --data-binary "{\"scene\":\"small\",\"width\":8,\"height\":8,\"spp\":1,\"rays\":1,\"seed\":$SEED}" "$S_URL/v1/renders")
check "http_image_settings_keep_the_exact_seed" grep -aq "\"seed\":$SEED," "$T_TMP/seed-http.png"

# prefilter parses --flag=value; its file renders like the JSON it came from.
"$DAPPLED" prefilter "$SCENE" --threads=2 --basis=cube3 -o "$T_TMP/small.dapple" >/dev/null 2>>"$T_TMP/cli.err"
"$DAPPLED" render "$T_TMP/small.dapple" -o "$T_TMP/file.pfm" --effect=shadow --width=40 --height=30 \
    --spp=2 --rays=4 --seed=7 >/dev/null 2>>"$T_TMP/cli.err"
check "prefiltered_file_renders_like_its_json" cmp -s "$T_TMP/eq.pfm" "$T_TMP/file.pfm"
rc=0
"$DAPPLED" prefilter "$SCENE" -o "$T_TMP/x.dapple" --hc=99 2>/dev/null >/dev/null || rc=$?
check "prefilter_bad_flag_value_exit_2" [ "$rc" = 2 ]
[ "$T_FAILS" -eq 0 ] || cat "$T_TMP/cli.err" >&2

stop_server "$S_PID"
check "server_stops_cleanly" [ $? = 0 ]
t_done
