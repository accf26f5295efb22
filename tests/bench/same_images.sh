#!/usr/bin/env bash
# same_images.sh [BEFORE [AFTER]] - proves a restructuring changed no pixel: builds
# `dappled` at git revision BEFORE (default: the merge base with main, or HEAD~1 on
# main itself) in a temporary `git worktree` under /tmp, and AFTER (default: this
# working tree, uncommitted edits included) the same way, then renders the bench
# scenes (tests/bench/scenes, tests/data, the built-in default) with both builds at
# a fixed seed and requires every output to be byte-identical (cmp). Per scene:
# the prefiltered scene file (`dappled prefilter`), the four renders of that file
# ({shadow,ao} x {ordinary,prefiltered}) and two renders straight from the JSON
# (the in-process build and prefilter). Images are PFM: raw floats, no metadata,
# so timings stored in PNG/EXR metadata cannot differ where the pixels agree.
# Prints one "ok NAME" / "FAIL NAME" line per output; exits 1 if any failed. A
# scene file whose format version differs between the builds is not compared
# (a "format NAME" line): the four renders of each build's own file still are.
# ALL=1 adds the 2M-triangle bench bush (about a minute more per build).
# Built binaries are kept in /tmp/dapple-same-images/bin/<commit> for reruns.
set -uo pipefail
repo=$(cd "$(dirname "$0")/../.." && pwd)
cd "$repo"

resolve() { git rev-parse --verify --quiet "$1^{commit}"; }
if [ $# -ge 1 ]; then
    before=$(resolve "$1") || { echo "same_images: $1: not a revision" >&2; exit 2; }
else
    before=$(git merge-base main HEAD 2>/dev/null || true)
    [ -z "$before" ] || [ "$before" = "$(git rev-parse HEAD)" ] && before=$(resolve HEAD~1)
fi
after=""
if [ $# -ge 2 ]; then
    after=$(resolve "$2") || { echo "same_images: $2: not a revision" >&2; exit 2; }
fi

cache=/tmp/dapple-same-images
mkdir -p "$cache/bin"
work=$(mktemp -d /tmp/dapple-same-images.XXXXXX)
worktrees=()
cleanup() {
    for w in "${worktrees[@]}"; do git worktree remove --force "$w" >/dev/null 2>&1; done
    git worktree prune >/dev/null 2>&1
    rm -rf "$work"
}
trap cleanup EXIT

# build_rev SHA: prints the path of a dappled built at SHA (cached by commit).
build_rev() {
    local sha=$1 bin=$cache/bin/$1 wt=$work/src-${1:0:12}
    if [ ! -x "$bin" ]; then
        git worktree add --detach "$wt" "$sha" >/dev/null 2>&1 || { echo "same_images: cannot check out $sha" >&2; return 1; }
        worktrees+=("$wt")
        echo "same_images: building ${sha:0:12} in $wt" >&2
        make -C "$wt" --no-print-directory -j2 build/dappled >"$work/build-${sha:0:12}.log" 2>&1 ||
            { tail -20 "$work/build-${sha:0:12}.log" >&2; return 1; }
        cp "$wt/build/dappled" "$bin.tmp" && mv "$bin.tmp" "$bin"
    fi
    echo "$bin"
}

bin_before=$(build_rev "$before") || exit 2
if [ -n "$after" ]; then
    bin_after=$(build_rev "$after") || exit 2
    label_after=${after:0:12}
else
    echo "same_images: building this working tree" >&2
    make --no-print-directory -j2 build/dappled >"$work/build-tree.log" 2>&1 || { tail -20 "$work/build-tree.log" >&2; exit 2; }
    bin_after=$repo/build/dappled
    label_after="working tree"
fi
echo "same_images: ${before:0:12} against $label_after"

scenes=(default tests/bench/scenes/blob.json tests/bench/scenes/buddha.json tests/bench/scenes/bush-small.json
        tests/bench/scenes/grass.json tests/bench/scenes/hair.json tests/bench/scenes/scopia.json
        tests/data/bunny.json tests/data/bush.json)
[ "${ALL:-0}" = 1 ] && scenes+=(tests/bench/scenes/bush.json)
size=(--width 64 --height 48 --spp 2 --rays 4 --seed 7 --threads 2)

pass=0
fail=0
# check NAME: compares the two builds' outputs named NAME.
check() {
    local va vb
    if [[ $1 == *.dapple ]] && [ -s "$work/a/$1" ] && [ -s "$work/b/$1" ]; then
        # a scene file of another format version cannot be the same bytes: its renders are compared
        va=$(od -An -tu4 -j8 -N4 "$work/a/$1" | tr -d ' ')
        vb=$(od -An -tu4 -j8 -N4 "$work/b/$1" | tr -d ' ')
        if [ "$va" != "$vb" ]; then
            echo "format $1 (version $va -> $vb: not compared; its renders are)"
            return
        fi
    fi
    if [ -s "$work/a/$1" ] && cmp -s "$work/a/$1" "$work/b/$1"; then
        echo "ok $1"
        pass=$((pass + 1))
    else
        echo "FAIL $1"
        fail=$((fail + 1))
    fi
}
# run_both SUBCOMMAND OUT ARGS...: runs `dappled SUBCOMMAND ARGS... -o DIR/OUT` with each build.
run_both() {
    local cmd=$1 out=$2 side bin
    shift 2
    for side in a b; do
        [ $side = a ] && bin=$bin_before || bin=$bin_after
        "$bin" "$cmd" "$@" -o "$work/$side/$out" >/dev/null 2>"$work/$side/$out.err" || rm -f "$work/$side/$out"
    done
    check "$out"
}

mkdir -p "$work/a" "$work/b"
for s in "${scenes[@]}"; do
    case $s in
    default) name=default ;;
    tests/bench/*) name=bench-$(basename "$s" .json) ;;
    *) name=data-$(basename "$s" .json) ;;
    esac
    run_both prefilter "$name.dapple" "$s" --threads 2
    for effect in shadow ao; do
        for mode in ordinary prefiltered; do
            # each build renders its own scene file, so a difference in the file shows here too
            for side in a b; do
                [ $side = a ] && bin=$bin_before || bin=$bin_after
                "$bin" render "$work/$side/$name.dapple" -o "$work/$side/$name-$effect-$mode.pfm" \
                    --effect "$effect" --mode "$mode" "${size[@]}" >/dev/null 2>&1 ||
                    rm -f "$work/$side/$name-$effect-$mode.pfm"
            done
            check "$name-$effect-$mode.pfm"
        done
    done
    run_both render "$name-json-shadow-ordinary.pfm" "$s" --effect shadow --mode ordinary "${size[@]}"
    run_both render "$name-json-ao-prefiltered.pfm" "$s" --effect ao --mode prefiltered "${size[@]}"
done
echo "$pass passed, $fail failed"
[ "$fail" -eq 0 ]
