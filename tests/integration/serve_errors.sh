#!/usr/bin/env bash
# serve_errors.sh - every error code of API.md with its JSON body and field:
# malformed JSON, wrong types, NaN via 1e999, out-of-range sizes, unknown
# scenes, path escapes, oversized bodies, bad media types and methods,
# impossible scenes, name conflicts, the scene budget, a full queue.
. "$(dirname "$0")/lib.sh"

ROOT="$T_TMP/root"
mkdir -p "$ROOT/models" "$T_TMP/outside"
printf 'v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n' >"$ROOT/models/tri.obj"
printf 'v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n' >"$T_TMP/outside/secret.obj"
ln -s "$T_TMP/outside" "$ROOT/escape"
start_server S --no-default-scene --workers 1 --queue 2 --scene-root "$ROOT" --max-scene-bytes 40M || exit 1
U=$S_URL
post_json "$U/v1/scenes?wait=1" "$SCENE_SMALL"
check setup_small_scene_ready [ "$CODE" = 201 ]

# Malformed and mistyped render requests.
post_json "$U/v1/renders" '{"scene":"small",'
check malformed_json_400 is_error 400 bad_request
grep -q '"field":null' "$BODY" && ok malformed_json_field_null || fail malformed_json_field_null
post_json "$U/v1/renders" '[1,2]'
check non_object_body_400 is_error 400 bad_request
post_json "$U/v1/renders" '{"scene":"small","width":"abc"}'
check wrong_type_width_400 is_error 400 bad_request width
post_json "$U/v1/renders" '{"scene":"small","width":12.5}'
check fractional_width_400 is_error 400 bad_request width
post_json "$U/v1/renders" '{"scene":"small","camera":{"fov_deg":1e999}}'
check nan_inf_1e999_names_field is_error 400 bad_request camera.fov_deg
post_json "$U/v1/renders" '{"scene":"small","camera":{"eye":[0,1e999,3]}}'
check inf_in_vector_names_field is_error 400 bad_request camera.eye
post_json "$U/v1/renders" '{"scene":"small","ao_distance":-1}'
check negative_ao_distance_400 is_error 400 bad_request ao_distance
post_json "$U/v1/renders" '{"scene":"small","width":0}'
check width_0_400 is_error 400 bad_request width
post_json "$U/v1/renders" '{"scene":"small","height":16385}'
check height_16385_400 is_error 400 bad_request height
check height_error_names_limit grep -q 16384 "$BODY"
post_json "$U/v1/renders" '{"scene":"small","spp":4097}'
check spp_4097_400 is_error 400 bad_request spp
post_json "$U/v1/renders" '{"scene":"small","rays":0}'
check rays_0_400 is_error 400 bad_request rays
post_json "$U/v1/renders" '{"scene":"small","width":16384,"height":16384,"spp":64,"rays":64}'
check total_rays_over_2_34_is_413 is_error 413 too_large rays
post_json "$U/v1/renders" '{"scene":"small","colour":"red"}'
check unknown_field_400 is_error 400 bad_request colour
post_json "$U/v1/renders" '{"scene":"small","width":8,"width":9}'
check duplicate_key_400 is_error 400 bad_request width
post_json "$U/v1/renders" '{"scene":"small","effect":"glow"}'
check bad_effect_400 is_error 400 bad_request effect
post_json "$U/v1/renders" '{"scene":"small","format":"gif"}'
check bad_format_400 is_error 400 bad_request format
post_json "$U/v1/renders" '{"scene":"small","light":7,"effect":"shadow"}'
check light_out_of_range_400 is_error 400 bad_request light
post_json "$U/v1/renders" '{"scene":"small","tile":{"x":30,"y":0,"width":10,"height":10},"width":32,"height":32}'
check tile_outside_image_400 is_error 400 bad_request tile
post_json "$U/v1/renders" '{"scene":"small","async":"yes"}'
check async_not_bool_400 is_error 400 bad_request async
req GET "$U/v1/render?scene=small&width=abc"
check query_not_a_number_400 is_error 400 bad_request width
req GET "$U/v1/render?scene=small&camera.eye=1,2"
check query_bad_vector_400 is_error 400 bad_request camera.eye
req GET "$U/v1/render?scene=small&colour=red"
check query_unknown_param_400 is_error 400 bad_request colour
req GET "$U/v1/render?scene=small&camera.fov_deg=1e999"
check query_1e999_400 is_error 400 bad_request camera.fov_deg

post_json "$U/v1/scenes?wait=1" '{"name":"aoonly","geometry":[{"procedural":"ground","size":2}],"effects":["ao"]}'
post_json "$U/v1/renders" '{"scene":"aoonly","effect":"shadow"}'
check undeclared_effect_400 is_error 400 bad_request effect
post_json "$U/v1/renders" '{"scene":"aoonly","effect":"ao","force":true,"width":8,"height":8,"spp":1,"rays":1}'
check undeclared_effect_with_force_200 [ "$CODE" = 200 ]

# Unknown things.
post_json "$U/v1/renders" '{"scene":"nosuch"}'
check unknown_scene_404 is_error 404 not_found scene
req GET "$U/v1/render?scene=nosuch"
check unknown_scene_query_404 is_error 404 not_found scene
req GET "$U/v1/scenes/nosuch"
check unknown_scene_get_404 is_error 404 not_found
req GET "$U/v1/jobs/0123456789abcdef0123456789abcdef"
check unknown_job_404 is_error 404 not_found
req GET "$U/v1/nothing"
check unknown_path_404 is_error 404 not_found
req GET "$U/v1/scenes/small/prefiltered/x"
check unknown_subpath_404 is_error 404 not_found
req PUT "$U/v1/renders"
check wrong_method_405 is_error 405 method_not_allowed
check wrong_method_allow_header [ "$(header Allow)" = POST ]

# Media type and size.
req POST "$U/v1/renders" -H 'Content-Type: image/png' --data-binary '{"scene":"small"}'
check wrong_content_type_415 is_error 415 unsupported_media_type
head -c 1100000 /dev/zero | tr '\0' ' ' >"$T_TMP/big.json"
req POST "$U/v1/renders" -H 'Content-Type: application/json' --data-binary @"$T_TMP/big.json"
check body_over_1MiB_413 is_error 413 too_large
req POST "$U/v1/renders" -H 'Content-Type: application/json' -H 'Transfer-Encoding: chunked' --data-binary @"$T_TMP/big.json"
check chunked_body_over_1MiB_413 is_error 413 too_large
req POST "$U/v1/renders" -H 'Content-Type: application/json'
check empty_body_400 is_error 400 bad_request

# Scene descriptions.
post_json "$U/v1/scenes" '{"name":"x","geometry":[{"procedural":"ground","opacity":1e999}]}'
check scene_nan_400_names_field is_error 400 bad_request 'geometry\[0\].opacity'
post_json "$U/v1/scenes" '{"name":"x","geometry":"tree"}'
check scene_wrong_type_400 is_error 400 bad_request geometry
post_json "$U/v1/scenes" '{"name":"x","geometry":[{"mesh":"../outside/secret.obj"}]}'
check mesh_dotdot_escape_400 is_error 400 bad_request 'geometry\[0\].mesh'
post_json "$U/v1/scenes" "{\"name\":\"x\",\"geometry\":[{\"mesh\":\"$T_TMP/outside/secret.obj\"}]}"
check mesh_absolute_path_400 is_error 400 bad_request 'geometry\[0\].mesh'
post_json "$U/v1/scenes" '{"name":"x","geometry":[{"mesh":"escape/secret.obj"}]}'
check mesh_symlink_escape_400 is_error 400 bad_request 'geometry\[0\].mesh'
post_json "$U/v1/scenes?wait=1" '{"name":"tri","geometry":[{"mesh":"models/tri.obj"}]}'
check mesh_inside_root_ok [ "$CODE" = 201 -a "$(jget state)" = ready ]
post_json "$U/v1/scenes" '{"name":"x","geometry":[{"triangles":[0,0,0, 1,1,1, 2,2,2]}]}'
check degenerate_only_scene_422 is_error 422 unprocessable geometry
post_json "$U/v1/scenes" '{"name":"x","geometry":[{"procedural":"ground"}],"effects":["shadow"]}'
check shadow_without_lights_422 is_error 422 unprocessable lights
post_json "$U/v1/scenes" '{"name":"small","geometry":[{"procedural":"ground","size":3}]}'
check same_name_other_content_409 is_error 409 conflict name
post_json "$U/v1/scenes" '{"name":"huge","geometry":[{"procedural":"tree","leaves":400000}]}'
check over_scene_budget_413 is_error 413 too_large
grep -q 'max-scene-bytes' "$BODY" && ok budget_error_names_flag || fail budget_error_names_flag
req GET "$U/v1/scenes/huge"
check rejected_scene_not_resident is_error 404 not_found

# A full queue: one worker, queue of two.
LONG='{"scene":"small","width":256,"height":256,"spp":16,"rays":64,"async":true}'
post_json "$U/v1/renders" "$LONG"; J1=$(jget job)
post_json "$U/v1/renders" "$LONG"; J2=$(jget job)
post_json "$U/v1/renders" "$LONG"
check full_queue_503_busy is_error 503 busy
check busy_has_retry_after [ -n "$(header Retry-After)" ]
req GET "$U/v1/jobs/$J2/image"
check image_before_done_409 is_error 409 conflict
req DELETE "$U/v1/jobs/$J1"; req DELETE "$U/v1/jobs/$J2"
check cancel_async_200_cancelled [ "$CODE" = 200 -a "$(jget state)" = cancelled ]

stop_server "$S_PID"
check sigterm_exit_0 [ $? = 0 ]

# Authentication: a second server with a token (loopback only).
start_server A --no-default-scene --token s3cret --workers 1 || exit 1
post_json "$A_URL/v1/scenes" "$SCENE_AO"
check post_without_token_401 is_error 401 unauthorized
check unauthorized_www_authenticate [ -n "$(header WWW-Authenticate)" ]
post_json "$A_URL/v1/scenes" "$SCENE_AO" -H 'Authorization: Bearer wrong'
check post_wrong_token_401 is_error 401 unauthorized
post_json "$A_URL/v1/scenes?wait=1" "$SCENE_AO" -H 'Authorization: Bearer s3cret'
check post_with_token_201 [ "$CODE" = 201 ]
req GET "$A_URL/v1/render?scene=aoonly&width=8&height=8&spp=1&rays=1"
check get_needs_no_token [ "$CODE" = 200 ]
req DELETE "$A_URL/v1/scenes/aoonly"
check delete_without_token_401 is_error 401 unauthorized
req DELETE "$A_URL/v1/scenes/aoonly" -H 'Authorization: Bearer s3cret'
check delete_with_token_204 [ "$CODE" = 204 ]
stop_server "$A_PID"

# A start-up scene that fails keeps /readyz at 503 with the reason; a missing file stops the start.
echo '{"name":"bad","geometry":[{"procedural":"tree","opacity":2}]}' >"$T_TMP/bad.json"
start_server B --no-default-scene --workers 1 --scene "$T_TMP/bad.json" || exit 1
for i in $(seq 1 100); do req GET "$B_URL/readyz"; grep -q opacity "$BODY" && break; sleep 0.05; done
check readyz_503_when_startup_scene_fails bash -c "[ $CODE = 503 ] && grep -q 'opacity' $BODY"
stop_server "$B_PID"
timeout 10 "$DAPPLED" serve --listen 127.0.0.1:1 --no-default-scene --scene "$T_TMP/nosuch.json" >/dev/null 2>&1
check missing_startup_scene_file_exit_2 [ $? = 2 ]

# Flags: a non-loopback address without a token is refused before binding.
# 192.0.2.1 (TEST-NET-1) is no address of this machine: even a broken check could not listen anywhere.
timeout 10 "$DAPPLED" serve --listen 192.0.2.1:1 --no-default-scene >/dev/null 2>"$T_TMP/nl.err"
check non_loopback_needs_token bash -c "[ $? = 2 ] && grep -q token $T_TMP/nl.err"
timeout 10 "$DAPPLED" serve --listen 127.0.0.1:1 --no-default-scene --workers 0 >/dev/null 2>&1
check bad_flag_exit_2 [ $? = 2 ]
"$DAPPLED" serve --help | grep -q -- '--drain-seconds' && ok help_documents_flags || fail help_documents_flags
t_done
