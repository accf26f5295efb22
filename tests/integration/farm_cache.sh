#!/usr/bin/env bash
# farm_cache.sh - daemons sharing `--cache-dir`: the first builds a scene and
# writes DIR/ID.dapple, a second on the same directory maps it (its summary
# says "source":"cache") and renders byte-identical images; a flipped byte, a
# truncated file, another scene's file under this id and a file of another
# format version are each refused, moved aside, rebuilt and written again;
# `kill -9` while a daemon writes leaves no file under the real name; the
# least recently used file goes over --cache-max-bytes; `serve --scene
# FILE.dapple` maps a file and renders as the daemon that built it.
. "$(dirname "$0")/lib.sh"

CACHE="$T_TMP/cache"
start_server A --no-default-scene --workers 2 --cache-dir "$CACHE" || exit 1
post_json "$A_URL/v1/scenes?wait=1" "$SCENE_SMALL"
ID=$(jget id)
check "first_daemon_builds" grep -q '"source":"built"' "$BODY"
wait_file() { # FILE: the cache write follows the answer
    local i
    for i in $(seq 1 200); do [ -s "$1" ] && return 0; sleep 0.05; done
    return 1
}
check "built_scene_is_written_to_the_cache" wait_file "$CACHE/$ID.dapple"
check "no_temporary_file_is_left" bash -c "! ls '$CACHE' | grep -q '\.tmp\.'"
cp "$CACHE/$ID.dapple" "$T_TMP/good.dapple"

start_server B --no-default-scene --workers 2 --cache-dir "$CACHE" || exit 1
post_json "$B_URL/v1/scenes?wait=1" "$SCENE_SMALL"
check "second_daemon_maps_the_cache_file" grep -q '"source":"cache"' "$BODY"
check "cache_hit_is_the_same_id" [ "$(jget id)" = "$ID" ]
check "cache_hit_names_its_seconds" grep -q '"source_seconds":[0-9]' "$BODY"
check "cache_hit_logged_no_prefilter" bash -c "grep -q '\"source\":\"cache\"' '$B_LOG'"

# same_renders URL1 URL2 NAME: byte-identical images for a few settings.
same_renders() {
    local q ok=0
    for q in "effect=shadow&width=48&height=36&seed=3" "effect=ao&mode=ordinary&width=40&height=30&rays=4" \
        "effect=shadow&mode=prefiltered&light=1&format=exr&width=32&height=24&spp=2"; do
        curl -s -o "$T_TMP/r1" "$1/v1/render?scene=$ID&$q"
        curl -s -o "$T_TMP/r2" "$2/v1/render?scene=$ID&$q"
        [ -s "$T_TMP/r1" ] && cmp -s "$T_TMP/r1" "$T_TMP/r2" || ok=1
    done
    return $ok
}
check "cache_hit_renders_byte_identical" same_renders "$A_URL" "$B_URL"

# Another scene's file, to put under this id.
post_json "$A_URL/v1/scenes?wait=1" "$SCENE_AO"
OTHER=$(jget id)
wait_file "$CACHE/$OTHER.dapple"

# refused_and_rebuilt NAME: with a bad $CACHE/$ID.dapple in place, a re-post on B
# builds, the bad file is moved aside and logged, and a good file is written again.
refused_and_rebuilt() {
    local name=$1 logged
    logged=$(grep -c 'cache file refused' "$B_LOG")
    req DELETE "$B_URL/v1/scenes/$ID"
    rm -f "$CACHE/$ID.dapple.bad-"*
    post_json "$B_URL/v1/scenes?wait=1" "$SCENE_SMALL"
    check "${name}_is_rebuilt" grep -q '"source":"built"' "$BODY"
    check "${name}_is_moved_aside" bash -c "ls '$CACHE' | grep -q '^$ID.dapple.bad-'"
    check "${name}_is_logged" [ "$(grep -c 'cache file refused' "$B_LOG")" -gt "$logged" ]
    check "${name}_good_file_written_again" wait_file "$CACHE/$ID.dapple"
    check "${name}_rewritten_file_is_whole" cmp -s "$CACHE/$ID.dapple" "$T_TMP/good.dapple"
    check "${name}_renders_byte_identical" same_renders "$A_URL" "$B_URL"
}
size=$(stat -c %s "$T_TMP/good.dapple")
cp "$T_TMP/good.dapple" "$CACHE/$ID.dapple"
byte=$(od -An -tu1 -j $((size / 2)) -N1 "$CACHE/$ID.dapple" | tr -d ' ')
printf "\\$(printf '%03o' $(((byte + 1) % 256)))" | dd of="$CACHE/$ID.dapple" bs=1 seek=$((size / 2)) conv=notrunc 2>/dev/null
refused_and_rebuilt flipped_byte
head -c $((size / 3)) "$T_TMP/good.dapple" >"$CACHE/$ID.dapple"
refused_and_rebuilt truncated_file
cp "$CACHE/$OTHER.dapple" "$CACHE/$ID.dapple"
refused_and_rebuilt other_scenes_file
cp "$T_TMP/good.dapple" "$CACHE/$ID.dapple"
printf '\001' | dd of="$CACHE/$ID.dapple" bs=1 seek=8 conv=notrunc 2>/dev/null # format version 1
refused_and_rebuilt other_format_version
check "the_other_scenes_file_is_untouched" bash -c "[ -s '$CACHE/$OTHER.dapple' ]"

# serve --scene FILE.dapple: mapped at start-up, listed under its content id.
start_server F --no-default-scene --workers 2 --scene "$T_TMP/good.dapple" || exit 1
# /healthz answers before a start-up scene is loaded; /readyz once it is (a
# slow machine or a sanitizer build may still be verifying the file here)
wait_ready "$F_URL" 600
req GET "$F_URL/v1/scenes/small"
check "scene_file_at_start_up_is_ready" grep -q '"state":"ready"' "$BODY"
check "scene_file_at_start_up_source_is_file" grep -q '"source":"file"' "$BODY"
# as PFM, which has no metadata: a PNG's names the scene's id, and the two ids differ
render_pair() {
    curl -s -o "$T_TMP/f1" "$A_URL/v1/render?scene=small&effect=shadow&width=48&height=36&format=pfm"
    curl -s -o "$T_TMP/f2" "$F_URL/v1/render?scene=small&effect=shadow&width=48&height=36&format=pfm"
    [ -s "$T_TMP/f1" ] && cmp -s "$T_TMP/f1" "$T_TMP/f2"
}
check "scene_file_at_start_up_renders_byte_identical" render_pair

# kill -9 while writing: stop the writer the moment its temporary file shows,
# so the kill lands mid-write; a writer that got to rename first is let go
# and the next scene tried. Whatever was killed left no file under the real name.
KCACHE="$T_TMP/kcache"
start_server K --no-default-scene --workers 2 --cache-dir "$KCACHE" || exit 1
caught=""
tries=0
for seed in 11 12 13 14 15 16; do
    tries=$((tries + 1))
    scene='{"name":"kill'$seed'","geometry":[{"procedural":"tree","leaves":40000,"seed":'$seed'}],"effects":["ao"]}'
    post_json "$K_URL/v1/scenes" "$scene"
    kid=$(jget id)
    for i in $(seq 1 4000); do
        if ls "$KCACHE" 2>/dev/null | grep -q "^$kid.dapple.tmp."; then
            kill -STOP "$K_PID"
            break
        fi
        [ -e "$KCACHE/$kid.dapple" ] && break
    done
    if ls "$KCACHE" | grep -q "^$kid.dapple.tmp." && [ ! -e "$KCACHE/$kid.dapple" ]; then
        caught=$kid
        kill -KILL "$K_PID"
        wait "$K_PID" 2>/dev/null
        break
    fi
    kill -CONT "$K_PID" 2>/dev/null
done
if [ -z "$caught" ]; then
    fail "kill_9_caught_mid_write" "no write was caught in progress in 6 tries"
else
    echo "# a write caught in progress on try $tries of 6"
    ok "kill_9_caught_mid_write"
    check "kill_9_mid_write_leaves_no_file_under_the_real_name" bash -c "[ ! -e '$KCACHE/$caught.dapple' ]"
    start_server K2 --no-default-scene --workers 2 --cache-dir "$KCACHE" || exit 1
    post_json "$K2_URL/v1/scenes?wait=1" "$scene"
    check "after_kill_9_the_scene_is_built_not_read_half" grep -q '"source":"built"' "$BODY"
    check "after_kill_9_a_whole_file_is_written" wait_file "$KCACHE/$caught.dapple"
    stop_server "$K2_PID"
fi

# --cache-max-bytes: room for one file of SCENE_SMALL's size; the older file goes.
ECACHE="$T_TMP/ecache"
mkdir -p "$ECACHE"
cp "$CACHE/$OTHER.dapple" "$ECACHE/"
touch -d '2 hours ago' "$ECACHE/$OTHER.dapple"
start_server E --no-default-scene --workers 2 --cache-dir "$ECACHE" --cache-max-bytes $((size + 1024)) || exit 1
post_json "$E_URL/v1/scenes?wait=1" "$SCENE_SMALL"
wait_file "$ECACHE/$ID.dapple"
gone() { local i; for i in $(seq 1 100); do [ ! -e "$1" ] && return 0; sleep 0.05; done; return 1; }
check "least_recently_used_file_is_evicted" gone "$ECACHE/$OTHER.dapple"
check "the_file_just_written_stays" [ -s "$ECACHE/$ID.dapple" ]
check "eviction_is_logged" grep -q 'cache file evicted' "$E_LOG"

req GET "$A_URL/v1/scenes/$ID"
check "summary_of_a_built_scene_says_built" grep -q '"source":"built","source_seconds":[0-9]' "$BODY"
for v in A B F E; do
    pid_var="${v}_PID"
    check "daemon_${v}_exits_cleanly" stop_server "${!pid_var}"
done
t_done
