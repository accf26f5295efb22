#!/usr/bin/env bash
# run.sh - runs each named libFuzzer target (build/fuzz/fuzz_NAME) for
# FUZZ_SECONDS, one at a time, from its committed seeds (tests/fuzz/corpus/NAME)
# plus a working corpus in build/fuzz/corpus/NAME; crashers land in
# build/fuzz/artifacts/NAME/. Prints one "fuzz NAME: N execs ..." line per
# target and exits non-zero if any target found something. FUZZ_SEED fixes
# libFuzzer's seed (the CI smoke), FUZZ_RSS_MB and FUZZ_TIMEOUT its limits.
set -u
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
secs=${FUZZ_SECONDS:-60}
rss=${FUZZ_RSS_MB:-2048}
timeout=${FUZZ_TIMEOUT:-10}
cd "$root"
# Assimp leaks on some malformed files (its bug; see lsan.supp); our leaks still fail a run.
export LSAN_OPTIONS="suppressions=$here/lsan.supp${LSAN_OPTIONS:+:$LSAN_OPTIONS}"
status=0
summary=()
for t in "$@"; do
    bin=build/fuzz/fuzz_$t
    work=build/fuzz/corpus/$t
    art=build/fuzz/artifacts/$t
    mkdir -p "$work" "$art"
    case $t in
    mesh) maxlen=16384 ;;
    scenefile) maxlen=65536 ;;
    *) maxlen=8192 ;;
    esac
    seed=()
    [ -n "${FUZZ_SEED:-}" ] && seed=(-seed="$FUZZ_SEED")
    dict=()
    [ -f "$here/$t.dict" ] && dict=(-dict="$here/$t.dict")
    log=build/fuzz/$t.log
    echo "fuzz $t: ${secs}s (rss ${rss} MB, timeout ${timeout}s per input, max_len $maxlen)"
    t0=$SECONDS
    "$bin" -max_total_time="$secs" -rss_limit_mb="$rss" -timeout="$timeout" -max_len="$maxlen" \
        -artifact_prefix="$art/" -print_final_stats=1 "${seed[@]}" "${dict[@]}" "$work" "$here/corpus/$t" >"$log" 2>&1
    rc=$?
    took=$((SECONDS - t0))
    execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' | tail -1)
    cov=$(grep -Eo 'cov: [0-9]+' "$log" | tail -1)
    line="fuzz $t: ${execs:-?} execs in ${took}s, ${cov:-cov: ?}, $(ls "$work" | wc -l) corpus files"
    if [ "$rc" -ne 0 ]; then
        status=1
        line="$line: FOUND SOMETHING (exit $rc), see $log and $art/"
        grep -E 'ERROR:|SUMMARY:|broken invariant|Test unit written' "$log" | head -8
    fi
    echo "$line"
    summary+=("$line")
done
printf '%s\n' "${summary[@]}"
exit $status
