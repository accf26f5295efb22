#!/usr/bin/env bash
# serve_api.sh - every endpoint of API.md against a real dappled serve: health,
# readiness, metrics, the page, scenes (post, dedup, wait, get, list, delete),
# renders (POST, GET query, formats, tiles, determinism, plan and statistics),
# async jobs.
. "$(dirname "$0")/lib.sh"

SCN="$T_TMP/small.json"
echo "$SCENE_SMALL" >"$SCN"
start_server S --no-default-scene --workers 2 --scene "$SCN" || exit 1
U=$S_URL

req GET "$U/healthz"
check healthz_200_with_status_version_uptime [ "$CODE" = 200 -a "$(jget status)" = ok -a -n "$(jget version)" -a -n "$(jget uptime_s)" ]
wait_ready "$U" 100
check readyz_200_once_startup_scene_ready [ "$CODE" = 200 ]

req GET "$U/"
check index_page_is_html [ "$CODE" = 200 ] && grep -q '<form' "$BODY" && check index_page_content_type grep -qi '^content-type: text/html' "$HDRS"

# Scenes.
req GET "$U/v1/scenes/small"
ID=$(jget id)
check scene_by_name_has_summary_fields bash -c "grep -q '\"state\":\"ready\"' $BODY && grep -q '\"triangles\":[1-9]' $BODY && grep -q '\"bvh_nodes\":[1-9]' $BODY && grep -q '\"bounds\":{\"min\":\[' $BODY && grep -q '\"prefilter\":{\"basis\":\"cube3\",\"classify\":\"auto\",\"seconds\"' $BODY && grep -q '\"translucent_nodes\"' $BODY && grep -q '\"transmittance\":\"gradient\"' $BODY && grep -q '\"load_seconds\"' $BODY && grep -q '\"build_seconds\"' $BODY && grep -q '\"lights\":\[{\"type\":\"rect\"' $BODY && grep -q '\"effects\":\[\"shadow\",\"ao\"\]' $BODY && grep -q '\"camera\":{\"eye\"' $BODY"
check scene_id_is_sha256_hex bash -c "[[ '$ID' =~ ^[0-9a-f]{64}$ ]]"
req GET "$U/v1/scenes/$ID"
check scene_by_id [ "$CODE" = 200 -a "$(jget name)" = small ]

post_json "$U/v1/scenes" "$SCENE_SMALL"
check post_same_scene_again_is_200_same_id [ "$CODE" = 200 -a "$(jget id)" = "$ID" ]
# Same content, other formatting and key order: same id.
post_json "$U/v1/scenes" "$(echo "$SCENE_SMALL" | sed 's/"name":"small",//; s/^{/{\n  "name" : "small" ,/')"
check reformatted_scene_same_id [ "$CODE" = 200 -a "$(jget id)" = "$ID" ]

post_json "$U/v1/scenes" "$SCENE_OPAQUE"
OID=$(jget id)
check post_new_scene_is_202_loading [ "$CODE" = 202 -a "$(jget state)" = loading ]
check post_new_scene_location [ "$(header Location)" = "/v1/scenes/$OID" ]
post_json "$U/v1/scenes?wait=1" "$SCENE_OPAQUE"
check post_wait_answers_when_ready [ "$CODE" = 200 -a "$(jget state)" = ready ]
post_json "$U/v1/scenes?wait=1" "$SCENE_AO"
check post_wait_new_scene_201_ready [ "$CODE" = 201 -a "$(jget state)" = ready ]

req GET "$U/v1/scenes"
check list_has_three_scenes [ "$CODE" = 200 -a "$(grep -o '"state":"ready"' "$BODY" | wc -l)" = 3 ]

# Renders. The daemon loads OpenImageIO's module (and its libraries) in the
# background once it listens, with no request asking (README, Set-up).
for i in $(seq 1 200); do grep -q libdapple_oiio.so /proc/$S_PID/maps && break; sleep 0.05; done
check daemon_loads_the_openimageio_module_by_itself bash -c "grep -q libdapple_oiio.so /proc/$S_PID/maps && grep -q libOpenImageIO /proc/$S_PID/maps"
post_json "$U/v1/renders" '{"scene":"small","effect":"shadow","width":32,"height":24,"spp":1,"rays":4}'
check render_post_png [ "$CODE" = 200 ] && check render_png_magic is_png "$BODY"
check render_content_type_png grep -qi '^content-type: image/png' "$HDRS"
STATS=$(header X-Dapple-Stats)
check stats_header_fields bash -c "for k in render_seconds camera_rays shadow_rays node_visits triangle_tests terminated_at_nodes plan; do echo '$STATS' | grep -q \"\\\"\$k\\\":\" || exit 1; done"
check stats_camera_rays_is_w_h_spp [ "$(echo "$STATS" | grep -o '"camera_rays":[0-9]*' | cut -d: -f2)" = 768 ]
check plan_header_present [ -n "$(header X-Dapple-Plan)" ]
cp "$BODY" "$T_TMP/a.png"
post_json "$U/v1/renders" '{"scene":"small","effect":"shadow","width":32,"height":24,"spp":1,"rays":4}'
check same_request_twice_byte_identical cmp -s "$BODY" "$T_TMP/a.png"
req GET "$U/v1/render?scene=small&effect=shadow&width=32&height=24&spp=1&rays=4"
check get_render_query_same_image cmp -s "$BODY" "$T_TMP/a.png"
# One render alone spreads over both workers (361 chunks of 7x7 pixels).
post_json "$U/v1/renders" '{"scene":"small","effect":"ao","width":128,"height":128,"spp":4,"rays":16}'
check lone_render_uses_every_worker [ "$CODE" = 200 -a "$(header X-Dapple-Stats | grep -o '"workers":[0-9]*' | cut -d: -f2)" = 2 ]
req GET "$U/v1/render?scene=$ID&effect=ao&width=16&height=16&spp=1&rays=2&camera.eye=0,3,7&camera.fov_deg=30&seed=9"
check get_render_by_id_camera_query [ "$CODE" = 200 ] && is_png "$BODY"

# Simulate only what the scene calls for: read the statistics.
post_json "$U/v1/renders" '{"scene":"small","effect":"ao","width":16,"height":16,"spp":1,"rays":4,"format":"json"}'
check ao_render_traces_no_shadow_rays bash -c "grep -q '\"shadow_rays\":0,' $BODY && grep -q '\"ao_rays\":[1-9]' $BODY"
post_json "$U/v1/renders" '{"scene":"small","effect":"shadow","light":1,"width":16,"height":16,"spp":2,"rays":16,"format":"json"}'
check point_light_one_ray_per_sample bash -c "grep -q '\"rays_per_sample\":1,' $BODY && grep -q '\"light\":\"point\"' $BODY"
CAM=$(jget camera_rays); SH=$(jget shadow_rays)
check point_light_shadow_rays_at_most_camera_rays [ "$SH" -le "$CAM" ]
post_json "$U/v1/renders" '{"scene":"opaque","width":16,"height":16,"spp":1,"rays":4,"format":"json"}'
check opaque_scene_uses_any_hit grep -q '"any_hit":true' "$BODY"
post_json "$U/v1/renders" '{"scene":"small","mode":"ordinary","width":16,"height":16,"spp":1,"rays":4,"format":"json"}'
check ordinary_mode_stops_at_no_node bash -c "grep -q '\"terminated_at_nodes\":0,' $BODY && grep -q '\"mode\":\"ordinary\"' $BODY"

# Formats.
for f in exr tiff pfm; do
    post_json "$U/v1/renders" "{\"scene\":\"small\",\"width\":8,\"height\":8,\"spp\":1,\"rays\":1,\"format\":\"$f\"}"
    check "format_${f}_200_nonempty" [ "$CODE" = 200 -a -s "$BODY" ]
done
check format_pfm_header bash -c "head -c 2 $BODY | grep -q Pf"

# Tiles: the tile is the same window of the full image (PFM rows are bottom-up).
post_json "$U/v1/renders" '{"scene":"small","width":24,"height":16,"spp":1,"rays":2,"format":"pfm","seed":5}'
cp "$BODY" "$T_TMP/full.pfm"
post_json "$U/v1/renders" '{"scene":"small","width":24,"height":16,"spp":1,"rays":2,"format":"pfm","seed":5,"tile":{"x":5,"y":3,"width":10,"height":7}}'
cp "$BODY" "$T_TMP/tile.pfm"
tile_matches() {
    local fh th r y
    fh=$(head -c 64 "$T_TMP/full.pfm" | head -3 | wc -c)
    th=$(head -c 64 "$T_TMP/tile.pfm" | head -3 | wc -c)
    for r in $(seq 0 6); do
        y=$((3 + r))
        cmp -s <(dd if="$T_TMP/full.pfm" bs=1 skip=$((fh + ((15 - y) * 24 + 5) * 4)) count=40 2>/dev/null) \
            <(dd if="$T_TMP/tile.pfm" bs=1 skip=$((th + (6 - r) * 40)) count=40 2>/dev/null) || return 1
    done
}
check tile_equals_window_of_full_render tile_matches
req GET "$U/v1/render?scene=small&width=24&height=16&spp=1&rays=2&format=pfm&seed=5&tile=5,3,10,7"
check tile_via_query_same cmp -s "$BODY" "$T_TMP/tile.pfm"

# Async jobs.
post_json "$U/v1/renders" '{"scene":"small","width":64,"height":64,"spp":2,"rays":8,"async":true}'
JOB=$(jget job)
check async_202_with_job_and_status_url [ "$CODE" = 202 -a -n "$JOB" -a "$(jget status_url)" = "/v1/jobs/$JOB" ]
for i in $(seq 1 200); do req GET "$U/v1/jobs/$JOB"; [ "$(jget state)" = done ] && break; sleep 0.05; done
check async_job_reaches_done bash -c "grep -q '\"state\":\"done\",\"progress\":1,' $BODY && grep -q '\"stats\":{\"render_seconds\"' $BODY"
req GET "$U/v1/jobs/$JOB/image"
check async_job_image_png [ "$CODE" = 200 ] && is_png "$BODY" && check async_job_image_stats_header [ -n "$(header X-Dapple-Stats)" ]
req DELETE "$U/v1/jobs/$JOB"
check delete_done_job_keeps_done [ "$CODE" = 200 -a "$(jget state)" = done ]

# Metrics after traffic.
req GET "$U/metrics"
check metrics_names bash -c "for m in 'dapple_requests_total{route=\"/v1/renders\",code=\"200\"}' 'dapple_render_seconds_bucket{le=' dapple_render_seconds_count 'dapple_rays_total{kind=\"camera\"}' 'dapple_rays_total{kind=\"shadow\"}' dapple_scenes_resident dapple_scene_bytes dapple_prefilter_seconds_total 'dapple_jobs{state=\"done\"}'; do grep -qF \"\$m\" $BODY || { echo missing \$m; exit 1; }; done"
check metrics_scenes_resident_3 grep -q '^dapple_scenes_resident 3$' "$BODY"

# Delete.
req DELETE "$U/v1/scenes/opaque"
check delete_scene_204 [ "$CODE" = 204 ]
req GET "$U/v1/scenes/$OID"
check deleted_scene_404 is_error 404 not_found
req DELETE "$U/v1/scenes/opaque"
check delete_again_404 is_error 404 not_found

# prefilter.lambda "auto": the summary keeps "auto", and once ready names what
# each declared effect's calibration (part of preparing) chose at the scene's
# default spp and rays; a render's statistics name the lambda the calibration
# chose (1, 0.7 or 0.5, or 0 where stops do not pay), the same again. A scene
# that names no lambda is "auto".
AUTO=$(echo "$SCENE_SMALL" | sed 's/"name":"small"/"name":"auto","prefilter":{"lambda":"auto"}/')
post_json "$U/v1/scenes?wait=1" "$AUTO"
check lambda_auto_scene_ready_summary_says_auto [ "$CODE" = 201 ] && grep -q '"lambda":"auto"' "$BODY"
check lambda_auto_ready_scene_names_the_chosen_lambdas grep -Eq '"lambda_chosen":\{"shadow":(1|0\.7|0\.5|0),"ao":(1|0\.7|0\.5|0)\}' "$BODY"
check lambda_auto_calibration_logged grep -q '"msg":"scene ready.*"lambda_calibration_s":[0-9.]*' "$S_LOG"
DEF=$(echo "$SCENE_SMALL" | sed 's/"name":"small"/"name":"default-lambda"/')
post_json "$U/v1/scenes?wait=1" "$DEF"
check lambda_default_is_auto bash -c "[ '$CODE' = 201 ] && grep -q '\"lambda\":\"auto\",\"lambda_chosen\":{' '$BODY'"
post_json "$U/v1/renders" '{"scene":"auto","effect":"shadow","width":32,"height":24,"spp":2,"rays":9,"format":"json"}'
L1=$(header X-Dapple-Stats | grep -o '"lambda":[0-9.]*' | cut -d: -f2)
check lambda_auto_render_names_its_lambda bash -c "[ '$CODE' = 200 ] && case '$L1' in 1|0.7|0.5|0) exit 0;; *) exit 1;; esac"
post_json "$U/v1/renders" '{"scene":"auto","effect":"shadow","width":32,"height":24,"spp":2,"rays":9,"format":"json"}'
check lambda_auto_second_render_same_lambda [ "$(header X-Dapple-Stats | grep -o '"lambda":[0-9.]*' | cut -d: -f2)" = "$L1" ]

# Request log: one JSON line per request.
check log_line_per_request grep -q '"msg":"request","method":"GET","path":"/healthz","status":200,"ms":[0-9.]*,"bytes":[0-9]*' "$S_LOG"
stop_server "$S_PID"
check sigterm_exit_0 [ $? = 0 ]
t_done
