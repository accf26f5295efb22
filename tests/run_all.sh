#!/usr/bin/env bash
# run_all.sh - runs the unit-test runner and every tests/integration/*.sh script,
# streams their output, and closes with one summary line "N passed, N failed"
# (", N skipped: NAME ..." appended when a check could not run here, e.g. the
# browser test without Chromium). Each runner prints "ok NAME" / "FAIL NAME" /
# "SKIP NAME: why" lines; a runner that exits non-zero without printing a FAIL
# line counts as one failure.
set -u
here=$(cd "$(dirname "$0")" && pwd)
: "${DAPPLED:?set DAPPLED to the dappled binary}"
: "${DAPPLE_TESTBIN:?set DAPPLE_TESTBIN to the unit-test runner}"
export DAPPLED DAPPLE_TESTDATA="${DAPPLE_TESTDATA:-$here/data}"
pass=0
fail=0
skip=0
skipped=""
log=$(mktemp)
trap 'rm -f "$log"' EXIT
run() {
    "$@" 2>&1 | grep -Ev '^[0-9]+ passed, [0-9]+ failed(, [0-9]+ skipped.*)?$' | tee "$log"
    local rc=${PIPESTATUS[0]} p f s
    p=$(grep -c '^ok ' "$log" || true)
    f=$(grep -c '^FAIL ' "$log" || true)
    s=$(grep -c '^SKIP ' "$log" || true)
    skip=$((skip + s))
    [ "$s" -gt 0 ] && skipped="$skipped $(sed -n 's/^SKIP \([^:]*\).*/\1/p' "$log" | tr '\n' ' ')"
    if [ "$rc" -ne 0 ] && [ "$f" -eq 0 ]; then
        echo "FAIL $* (exit $rc)"
        f=1
    fi
    pass=$((pass + p))
    fail=$((fail + f))
}
run "$DAPPLE_TESTBIN" ${DAPPLE_TEST_FILTER:-}
if [ -z "${DAPPLE_TEST_FILTER:-}" ]; then
    # The hard cases and the traversal tests again on every other path this
    # machine runs, each forced by DAPPLE_ISA: every ISA path keeps every
    # property. The run above took the best path (the default) or the one
    # DAPPLE_ISA named, so that one is not run again.
    paths=""
    for isa in scalar sse2 avx2 avx512; do
        # `dappled render --isa` refuses (exit 2) a path this build or CPU cannot run
        rc=0
        "$DAPPLED" render /nonexistent.json --isa "$isa" -o /nonexistent/probe.pfm >/dev/null 2>&1 || rc=$?
        if [ "$rc" -eq 2 ]; then
            echo "# $isa: not available here"
            continue
        fi
        paths="$paths $isa"
    done
    taken=${DAPPLE_ISA:-${paths##* }}
    for isa in $paths; do
        if [ "$isa" = "$taken" ]; then
            echo "# $isa: the path of the run above"
            continue
        fi
        for f in test_hardcases.c test_trace.c test_alpha.c; do
            echo "# $f with DAPPLE_ISA=$isa"
            DAPPLE_ISA=$isa run "$DAPPLE_TESTBIN" "$f"
        done
    done
fi
if [ -z "${DAPPLE_TEST_FILTER:-}" ]; then
    # A script that hangs (a daemon that never comes up) fails after 15 minutes
    # instead of holding the run: exit 124 counts as its failure.
    for t in "$here"/integration/*.sh; do
        [ -e "$t" ] || continue
        t0=$SECONDS
        run timeout -k 10 900 bash "$t"
        echo "# $(basename "$t"): $((SECONDS - t0)) s"
    done
fi
if [ "$skip" -gt 0 ]; then
    echo "$pass passed, $fail failed, $skip skipped:${skipped% }"
else
    echo "$pass passed, $fail failed"
fi
[ "$fail" -eq 0 ]
