#!/usr/bin/env bash
# layering.sh - the house rules that the compiler alone does not check: api/ and
# server/ include no core header but core/dapple.h (the public API; a scene is
# an opaque handle there), and nothing outside core/ and tests/ includes the
# inside of a scene (core/scene/scene_impl.h).
set -u
root=$(cd "$(dirname "$0")/../.." && pwd)
fails=0
stray=$(grep -rnE '#include "(\.\./)*core/' "$root/api" "$root/server" --include='*.c' --include='*.h' |
    grep -v '#include "core/dapple.h"')
if [ -z "$stray" ]; then echo "ok api_and_server_include_only_core_dapple_h"; else
    echo "FAIL api_and_server_include_only_core_dapple_h: $stray"; fails=$((fails + 1)); fi
inside=$(grep -rln 'scene_impl.h' "$root" --include='*.c' --include='*.h' --include='*.cpp' |
    grep -vE "^$root/(core|tests)/")
if [ -z "$inside" ]; then echo "ok only_core_and_tests_see_a_scenes_inside"; else
    echo "FAIL only_core_and_tests_see_a_scenes_inside: $inside"; fails=$((fails + 1)); fi
[ "$fails" -eq 0 ]
