#!/usr/bin/env bash
# serve_scenefile.sh - farm nodes share prefiltered scenes: GET
# /v1/scenes/{id}/prefiltered from one server, PUT it into another, and the
# second renders byte-identical images without loading or prefiltering again;
# corrupted, truncated, mislabelled, oversized and wrongly typed files are
# refused with the documented errors and change nothing. A file is installed
# under the content id re-derived from it (X-Dapple-Content-Id of the GET),
# never under the id its sender wrote in it.
. "$(dirname "$0")/lib.sh"

start_server A --no-default-scene --workers 2 || exit 1
start_server B --no-default-scene --workers 2 --max-file-bytes 1M || exit 1
start_server C --no-default-scene --workers 2 --token secret || exit 1

post_json "$A_URL/v1/scenes?wait=1" "$SCENE_SMALL"
ID=$(jget id)
check "scene_ready_on_first_node" [ "$CODE" = 201 -o "$CODE" = 200 ]

FILE="$T_TMP/small.dapple"
CODE=$(curl -s -o "$FILE" -D "$HDRS" -w '%{http_code}' "$A_URL/v1/scenes/$ID/prefiltered")
check "get_prefiltered_is_octet_stream" [ "$CODE" = 200 ]
check "get_prefiltered_content_type" grep -qi '^content-type: application/octet-stream' "$HDRS"
CID=$(header X-Dapple-Content-Id)
check "get_prefiltered_names_its_content_id" bash -c "[ ${#CID} = 64 ] && [ '$CID' != '$ID' ]"
check "get_prefiltered_by_name_too" [ "$(curl -s -o /dev/null -w '%{http_code}' "$A_URL/v1/scenes/small/prefiltered")" = 200 ]
req GET "$A_URL/v1/scenes/nosuchscene/prefiltered"
check "get_prefiltered_unknown_scene_404" is_error 404 not_found scene

put_file() { # URL FILE [curl args]
    local u=$1 f=$2
    shift 2
    req PUT "$u" -H 'Content-Type: application/octet-stream' --data-binary "@$f" "$@"
}
# Refusals first: the second node must stay empty.
head -c 4000 "$FILE" >"$T_TMP/truncated"
put_file "$B_URL/v1/scenes/$ID/prefiltered" "$T_TMP/truncated"
check "put_truncated_file_400" is_error 400 bad_request file
cp "$FILE" "$T_TMP/flipped"
printf '\336\255\276\357' | dd of="$T_TMP/flipped" bs=1 seek=3000 conv=notrunc 2>/dev/null
put_file "$B_URL/v1/scenes/$ID/prefiltered" "$T_TMP/flipped"
check "put_corrupted_file_names_the_checksum" grep -q checksum "$BODY"
check "put_corrupted_file_is_bad_request" is_error 400 bad_request file
put_file "$B_URL/v1/scenes/0123456789abcdef/prefiltered" "$FILE"
check "put_file_under_another_id_400" is_error 400 bad_request id
# The id written in the file is the sender's word: a peer could label any
# triangles with the id of a description this node will be sent later.
put_file "$B_URL/v1/scenes/$ID/prefiltered" "$FILE"
check "put_under_the_id_written_in_the_file_is_400" is_error 400 bad_request id
check "put_under_the_written_id_names_the_content_id" grep -q "$CID" "$BODY"
req PUT "$B_URL/v1/scenes/$ID/prefiltered" -H 'Content-Type: application/json' --data-binary "@$FILE"
check "put_wrong_content_type_415" is_error 415 unsupported_media_type Content-Type
head -c 1100000 /dev/zero >"$T_TMP/big"
put_file "$B_URL/v1/scenes/$ID/prefiltered" "$T_TMP/big"
check "put_over_max_file_bytes_413" is_error 413 too_large body
# A file of format version 3, the one before (the version sits in the header, outside the checksum).
cp "$FILE" "$T_TMP/v3"
printf '\003' | dd of="$T_TMP/v3" bs=1 seek=8 conv=notrunc 2>/dev/null
put_file "$B_URL/v1/scenes/$CID/prefiltered" "$T_TMP/v3"
check "put_version_3_file_400" is_error 400 bad_request file
check "put_version_3_file_names_the_version" grep -q 'scene file version 3 is not supported (this build reads version 5' "$BODY"
req GET "$B_URL/v1/scenes"
check "refused_files_changed_nothing" grep -q '"scenes":\[\]' "$BODY"

put_file "$B_URL/v1/scenes/$CID/prefiltered" "$FILE"
check "put_valid_file_201" [ "$CODE" = 201 ]
check "installed_scene_is_ready" grep -q '"state":"ready"' "$BODY"
check "installed_scene_is_listed_under_its_content_id" [ "$(jget id)" = "$CID" ]
put_file "$B_URL/v1/scenes/$CID/prefiltered" "$FILE"
check "put_same_file_again_200" [ "$CODE" = 200 ]
put_file "$A_URL/v1/scenes/$CID/prefiltered" "$FILE"
check "put_back_to_the_exporting_node_200" [ "$CODE" = 200 -a "$(jget id)" = "$ID" ]

R='"effect":"shadow","width":48,"height":40,"spp":2,"rays":8,"format":"pfm"}'
post_json "$A_URL/v1/renders" '{"scene":"'$ID'",'"$R"
cp "$BODY" "$T_TMP/a.pfm"
post_json "$B_URL/v1/renders" '{"scene":"'$CID'",'"$R"
check "installed_scene_renders_byte_identical" cmp -s "$BODY" "$T_TMP/a.pfm"
post_json "$B_URL/v1/renders" '{"scene":"small",'"$R"
check "installed_scene_renders_by_name_too" cmp -s "$BODY" "$T_TMP/a.pfm"

put_file "$C_URL/v1/scenes/$CID/prefiltered" "$FILE"
check "put_without_token_401" is_error 401 unauthorized Authorization
put_file "$C_URL/v1/scenes/$CID/prefiltered" "$FILE" -H 'Authorization: Bearer secret'
check "put_with_token_201" [ "$CODE" = 201 ]

check "servers_exit_cleanly" stop_server "$A_PID"
check "second_server_exits_cleanly" stop_server "$B_PID"
stop_server "$C_PID"
t_done
