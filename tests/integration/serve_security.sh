#!/usr/bin/env bash
# serve_security.sh - the doors a hostile mesh, a web page in the operator's
# browser or a client on the network would try (README "Security"): files a
# mesh names outside the scene root, FIFOs and devices, work without the
# token, requests that cost too much, cross-site requests and DNS rebinding,
# a 413 that a client still sending must be able to read, the token kept out
# of ps. Each check fails without its fix.
. "$(dirname "$0")/lib.sh"

ROOT="$T_TMP/root"
mkdir -p "$ROOT/m" "$T_TMP/outside"
# One triangle as nine little-endian floats, in and outside the root.
printf '\0\0\0\0\0\0\0\0\0\0\0\0\0\0\x80\x3f\0\0\0\0\0\0\0\0\0\0\0\0\0\0\x80\x3f\0\0\0\0' >"$T_TMP/secret.bin"
cp "$T_TMP/secret.bin" "$ROOT/m/inside.bin"
gltf() { # URI: a glTF of one triangle whose buffer is URI
    printf '{"asset":{"version":"2.0"},"scene":0,"scenes":[{"nodes":[0]}],"nodes":[{"mesh":0}],'
    printf '"meshes":[{"primitives":[{"attributes":{"POSITION":0}}]}],"accessors":[{"bufferView":0,'
    printf '"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],"max":[1,1,0]}],'
    printf '"bufferViews":[{"buffer":0,"byteLength":36}],"buffers":[{"uri":"%s","byteLength":36}]}' "$1"
}
gltf inside.bin >"$ROOT/m/good.gltf"
gltf ../../secret.bin >"$ROOT/m/dotdot.gltf"
ln -s "$T_TMP/secret.bin" "$ROOT/m/link.bin"
gltf link.bin >"$ROOT/m/symlink.gltf"
obj() { printf 'mtllib %s\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n' "$1"; }
mkfifo "$T_TMP/outside/fifo" "$ROOT/m/in.fifo"
ln -s "$T_TMP/outside/fifo" "$ROOT/m/fifo-link.mtl"
obj ../../outside/fifo >"$ROOT/m/fifo-dotdot.obj"
obj fifo-link.mtl >"$ROOT/m/fifo-link.obj"
obj in.fifo >"$ROOT/m/fifo-inside.obj"
obj missing.mtl >"$ROOT/m/missing-mtl.obj"

start_server S --no-default-scene --workers 2 --scene-root "$ROOT" --max-scene-bytes 40M || exit 1
U=$S_URL
scene() { echo "{\"geometry\":[{\"mesh\":\"$1\"}],\"effects\":[\"ao\"]}"; }
# post_prompt NAME MESH: posts a scene of MESH; its answer must come within 5 s.
post_prompt() {
    local t0=$SECONDS
    post_json "$U/v1/scenes?wait=1" "$(scene "$2")" --max-time 10
    [ $((SECONDS - t0)) -le 5 ] || { echo "  $1 took $((SECONDS - t0)) s" >&2; return 1; }
}

# 1. Files a mesh names are confined like the mesh itself.
post_prompt good m/good.gltf
check gltf_buffer_inside_root_loads [ "$CODE" = 201 -a "$(jget triangles)" = 1 ]
post_prompt dotdot m/dotdot.gltf
check gltf_buffer_dotdot_is_refused is_error 400 bad_request 'geometry\[0\].mesh'
check gltf_refusal_names_the_file grep -q "names a file that is refused.*\.\./\.\./secret.bin" "$BODY"
post_prompt symlink m/symlink.gltf
check gltf_buffer_symlink_out_of_root_is_refused is_error 400 bad_request 'geometry\[0\].mesh'
post_prompt fifo1 m/fifo-dotdot.obj
check obj_mtllib_fifo_outside_root_answers_promptly is_error 400 bad_request 'geometry\[0\].mesh'
post_prompt fifo2 m/fifo-link.obj
check obj_mtllib_symlink_to_fifo_answers_promptly is_error 400 bad_request 'geometry\[0\].mesh'
post_prompt fifo3 m/fifo-inside.obj
check obj_mtllib_fifo_inside_root_is_not_a_regular_file is_error 400 bad_request 'geometry\[0\].mesh'
grep -q 'not a regular file' "$BODY" && ok fifo_refusal_says_why || fail fifo_refusal_says_why
post_prompt missing m/missing-mtl.obj
check obj_with_a_missing_mtllib_still_loads [ "$CODE" = 201 ]
# The command line confines a mesh's files to the mesh's folder too.
printf '{"geometry":[{"mesh":"root/m/dotdot.gltf"}],"effects":["ao"]}' >"$T_TMP/cli.json"
"$DAPPLED" render "$T_TMP/cli.json" -o "$T_TMP/cli.pfm" --width 8 --height 8 >/dev/null 2>"$T_TMP/cli.err"
check cli_refuses_a_mesh_file_outside_its_folder bash -c "[ $? = 2 ] && grep -q refused '$T_TMP/cli.err'"

# 4. The mesh itself: a FIFO in the root is refused at once, never blocks a load slot.
post_prompt fifo4 m/in.fifo
check mesh_that_is_a_fifo_is_refused_promptly is_error 400 bad_request 'geometry\[0\].mesh'
ln -s /dev/zero "$ROOT/m/zero.obj"
post_prompt zero m/zero.obj
check mesh_symlink_to_a_device_is_refused is_error 400 bad_request 'geometry\[0\].mesh'

# 5. The budget bounds the load, not only its result: 16M leaves (32M triangles,
# gigabytes) are refused at the budget's room within seconds and little memory.
t0=$(date +%s%3N)
post_json "$U/v1/scenes?wait=1" '{"name":"huge","geometry":[{"procedural":"tree","leaves":16000000}]}' --max-time 60
t1=$(date +%s%3N)
echo "# the 32M-triangle scene refused in $((t1 - t0)) ms"
check scene_over_budget_is_refused_while_loading is_error 413 too_large
check budget_refusal_says_how_many_triangles_fit grep -q 'has room for [0-9]* triangles' "$BODY"
check budget_refusal_is_prompt [ $((t1 - t0)) -lt 3000 ]
hwm=$(awk '/VmHWM/ {print $2}' "/proc/$S_PID/status")
check budget_refusal_allocated_little [ "${hwm:-999999}" -lt 400000 ]

# 3. Content types, Host and Origin.
post_json "$U/v1/scenes?wait=1" "$SCENE_SMALL"
check setup_small_ready [ "$CODE" = 201 ]
R='{"scene":"small","width":8,"height":8,"spp":1,"rays":1,"format":"json"}'
req POST "$U/v1/renders" -H 'Content-Type: text/plain' --data-binary "$R"
check text_plain_body_is_415 is_error 415 unsupported_media_type Content-Type
req POST "$U/v1/renders" --data-binary "$R"
check form_body_is_415 is_error 415 unsupported_media_type Content-Type
req POST "$U/v1/renders" -H 'Content-Type:' --data-binary "$R"
check body_without_content_type_is_415 is_error 415 unsupported_media_type Content-Type
req PUT "$U/v1/scenes/small/prefiltered" --data-binary 'x'
check scene_file_without_octet_stream_is_415 is_error 415 unsupported_media_type Content-Type
req GET "$U/healthz" -H 'Host: rebind.example:80'
check rebinding_host_is_421 is_error 421 misdirected_request Host
req GET "$U/v1/scenes" -H 'Host: rebind.example'
check rebinding_host_cannot_list_scenes is_error 421 misdirected_request Host
req GET "$U/healthz" -H "Host: localhost:${U##*:}"
check localhost_host_is_allowed_on_loopback [ "$CODE" = 200 ]
post_json "$U/v1/renders" "$R" -H 'Origin: http://evil.example'
check cross_origin_post_is_403 is_error 403 forbidden Origin
req DELETE "$U/v1/scenes/small" -H 'Origin: null'
check cross_origin_delete_is_403 is_error 403 forbidden Origin
post_json "$U/v1/renders" "$R" -H "Origin: $U"
check same_origin_post_passes [ "$CODE" = 200 ]
req GET "$U/v1/render?scene=small&width=8&height=8&spp=1&rays=1&async=true" -H 'Origin: http://evil.example'
check cross_origin_async_get_is_403 is_error 403 forbidden Origin
req GET "$U/v1/render?scene=small&width=8&height=8&spp=1&rays=1&format=json" -H 'Origin: http://evil.example'
check cross_origin_sync_get_is_answered [ "$CODE" = 200 ]

# 2. What one request may cost: 1024x1024 x 64 spp x (1 + 64) rays is under 2^34 but over 10^9.
post_json "$U/v1/renders" '{"scene":"small","width":1024,"height":1024,"spp":64,"rays":64,"async":true}'
check over_max_request_rays_is_413 is_error 413 too_large rays
grep -q 'max-request-rays' "$BODY" && ok request_rays_error_names_flag || fail request_rays_error_names_flag
[ "$CODE" = 202 ] && req DELETE "$U/v1/jobs/$(jget job)"

# 8. A 3 MiB body on a 1 MiB limit, sent whole by a client that reads only
# afterwards: the 413 arrives (no reset before the client reads it).
big413() { # PATH CONTENT-TYPE BYTES
    local port=${U##*:}
    exec 3<>"/dev/tcp/127.0.0.1/$port" || return 1
    # In a subshell: a write on a reset socket is a SIGPIPE, which must not end the script.
    (
        trap '' PIPE
        printf 'POST %s HTTP/1.1\r\nHost: 127.0.0.1:%s\r\nContent-Type: %s\r\nContent-Length: %s\r\n\r\n' \
            "$1" "$port" "$2" "$3" && head -c "$3" /dev/zero
    ) >&3 2>/dev/null
    local wrc=$?
    timeout 10 cat <&3 >"$T_TMP/413.txt" 2>/dev/null
    exec 3<&- 3>&-
    [ "$wrc" = 0 ] || { echo "  sending the body failed (status $wrc): the server reset the connection" >&2; return 1; }
    head -1 "$T_TMP/413.txt" | grep -q '^HTTP/1.1 413' && grep -q '"code":"too_large"' "$T_TMP/413.txt"
}
check oversized_json_body_gets_a_readable_413 big413 /v1/renders application/json 3145728
check oversized_body_twice_the_limit_again big413 /v1/scenes application/json 8388608

stop_server "$S_PID"
check sigterm_exit_0 [ $? = 0 ]

# 2. Limits on time and on kept results; the token on every route of a job.
printf 'tok3n-%s\n' "$RANDOM$RANDOM" >"$T_TMP/token"
TOKEN=$(head -1 "$T_TMP/token")
start_server T --no-default-scene --workers 2 --token-file "$T_TMP/token" --max-render-seconds 1 \
    --max-result-bytes 10K --max-request-rays 2e8 || exit 1
U=$T_URL
AUTH=(-H "Authorization: Bearer $TOKEN")
check token_file_keeps_the_token_out_of_ps bash -c "! tr '\0' ' ' </proc/$T_PID/cmdline | grep -q '$TOKEN'"
post_json "$U/v1/scenes?wait=1" "$SCENE_SMALL"
check token_file_token_is_required is_error 401 unauthorized Authorization
post_json "$U/v1/scenes?wait=1" "$SCENE_SMALL" "${AUTH[@]}"
check token_file_token_is_accepted [ "$CODE" = 201 ]
req GET "$U/v1/render?scene=small&width=32&height=32&spp=1&rays=1&format=pfm&async=true"
check async_get_without_token_is_401 is_error 401 unauthorized Authorization
req GET "$U/v1/render?scene=small&width=32&height=32&spp=1&rays=1&format=pfm&async=true" "${AUTH[@]}"
check async_get_with_token_202 [ "$CODE" = 202 ]
J1=$(jget job)
req GET "$U/v1/jobs/$J1"
check job_status_without_token_is_401 is_error 401 unauthorized Authorization
req GET "$U/v1/jobs/$J1/image"
check job_image_without_token_is_401 is_error 401 unauthorized Authorization
req GET "$U/v1/render?scene=small&width=8&height=8&spp=1&rays=1&format=json"
check sync_get_needs_no_token [ "$CODE" = 200 ]
# wait_done JOB: polls until the job is no longer queued or running.
wait_done() {
    local i
    for i in $(seq 1 200); do
        req GET "$U/v1/jobs/$1" "${AUTH[@]}"
        case "$(jget state)" in queued | running) sleep 0.05 ;; *) return 0 ;; esac
    done
    return 1
}
wait_done "$J1"
A='{"scene":"small","width":32,"height":32,"spp":1,"rays":1,"format":"pfm","async":true}'
post_json "$U/v1/renders" "$A" "${AUTH[@]}"; J2=$(jget job); wait_done "$J2"
post_json "$U/v1/renders" "$A" "${AUTH[@]}"; J3=$(jget job); wait_done "$J3"
# Three images of 4 KiB and more each, 10K kept: the oldest goes.
req GET "$U/v1/jobs/$J1/image" "${AUTH[@]}"
check oldest_result_dropped_over_max_result_bytes is_error 404 not_found
req GET "$U/v1/jobs/$J3/image" "${AUTH[@]}"
check newest_result_kept [ "$CODE" = 200 ]
post_json "$U/v1/renders" '{"scene":"small","width":64,"height":64,"spp":1,"rays":1,"format":"pfm","async":true}' "${AUTH[@]}"
J4=$(jget job)
wait_done "$J4"
check result_larger_than_the_limit_fails_clearly bash -c "grep -q '\"state\":\"failed\"' '$BODY' && grep -q 'max-result-bytes' '$BODY'"
# A render of 1.6e8 rays runs for more than a second on two cores: stopped, with the reason.
t0=$SECONDS
post_json "$U/v1/renders" '{"scene":"small","width":400,"height":400,"spp":16,"rays":64,"format":"json"}' "${AUTH[@]}"
check render_over_max_render_seconds_is_stopped is_error 413 too_large
grep -q 'max-render-seconds' "$BODY" && ok render_time_error_names_flag || fail render_time_error_names_flag
check render_time_limit_is_prompt [ $((SECONDS - t0)) -le 5 ]
post_json "$U/v1/renders" '{"scene":"small","width":4096,"height":4096,"spp":8,"rays":1}' "${AUTH[@]}"
check lowered_max_request_rays_is_413 is_error 413 too_large rays
stop_server "$T_PID"
check token_server_sigterm_exit_0 [ $? = 0 ]

# 9. Flags: sizes have a ceiling; a token file must hold a token.
"$DAPPLED" serve --max-json-bytes 99999999T 2>"$T_TMP/f.err"
check size_flag_over_ceiling_is_refused bash -c "[ $? = 2 ] && grep -q max-json-bytes '$T_TMP/f.err'"
: >"$T_TMP/empty-token"
"$DAPPLED" serve --token-file "$T_TMP/empty-token" 2>"$T_TMP/f.err"
check empty_token_file_is_refused bash -c "[ $? = 2 ] && grep -q token-file '$T_TMP/f.err'"
"$DAPPLED" serve --max-request-rays 0 2>"$T_TMP/f.err"
check max_request_rays_0_is_refused bash -c "[ $? = 2 ] && grep -q max-request-rays '$T_TMP/f.err'"

# 6. Scene files travel a few at a time, each holding its slot until its last
# byte: a reader taking minutes over a 35 MB export holds the only one.
start_server X --no-default-scene --workers 2 --max-transfers 1 || exit 1
post_json "$X_URL/v1/scenes?wait=1" '{"name":"big","geometry":[{"procedural":"tree","leaves":100000}]}'
check setup_big_scene_ready [ "$CODE" = 201 ]
BIG=$(jget id)
curl -s -o /dev/null --limit-rate 100K --max-time 120 "$X_URL/v1/scenes/big/prefiltered" &
SLOW=$!
sleep 1
req GET "$X_URL/v1/scenes/big/prefiltered" -o /dev/null
check export_while_a_slow_reader_holds_the_slot_is_503 [ "$CODE" = 503 ]
req PUT "$X_URL/v1/scenes/$BIG/prefiltered" -H 'Content-Type: application/octet-stream' --data-binary 'x'
check upload_while_the_slot_is_held_is_503 is_error 503 busy
kill "$SLOW" 2>/dev/null
wait "$SLOW" 2>/dev/null
for _ in $(seq 1 60); do
    CODE=$(curl -s -o /dev/null -w '%{http_code}' --max-time 30 "$X_URL/v1/scenes/big/prefiltered")
    [ "$CODE" = 200 ] && break
    sleep 0.1
done
check slot_is_free_once_the_reader_is_gone [ "$CODE" = 200 ]
check transfer_server_sigterm_exit_0 stop_server "$X_PID"

# --allowed-host and --allowed-origin open what they name, and nothing else.
start_server H --no-default-scene --workers 1 --allowed-host render.example --allowed-origin http://tools.example:3000 || exit 1
req GET "$H_URL/healthz" -H 'Host: render.example:8080'
check allowed_host_is_answered [ "$CODE" = 200 ]
req GET "$H_URL/healthz" -H 'Host: other.example'
check other_host_still_421 is_error 421 misdirected_request Host
post_json "$H_URL/v1/renders" '{"scene":"nosuch"}' -H 'Origin: http://tools.example:3000'
check allowed_origin_may_post is_error 404 not_found scene
post_json "$H_URL/v1/renders" '{"scene":"nosuch"}' -H 'Origin: http://tools.example:3001'
check other_origin_still_403 is_error 403 forbidden Origin
check allow_server_sigterm_exit_0 stop_server "$H_PID"
t_done
