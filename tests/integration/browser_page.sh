#!/usr/bin/env bash
# browser_page.sh - the web page of GET / in headless Debian Chromium against a
# real dappled serve with its default scene (tests/browser/page.test.js, with
# playwright-core from tests/browser/node_modules, which `make test` installs).
# Saves the screenshot the README shows into build/page.png (beside dappled).
# Without Chromium, Node.js or the npm packages it prints SKIP, which the
# summary counts: never a silent pass.
. "$(dirname "$0")/lib.sh"
here=$(cd "$(dirname "$0")/.." && pwd)
CHROMIUM=${CHROMIUM:-/usr/bin/chromium}
if [ ! -x "$CHROMIUM" ]; then
    skip browser_page "Chromium is not installed ($CHROMIUM; as root: make test-deps, or apt-get install chromium)"
    exit 0
fi
if ! command -v node >/dev/null 2>&1 || [ ! -d "$here/browser/node_modules/playwright-core" ]; then
    skip browser_page "node or tests/browser/node_modules/playwright-core missing (make test-deps installs them)"
    exit 0
fi
SCN="$T_TMP/small.json"
echo "$SCENE_SMALL" >"$SCN"
start_server S --workers 2 || exit 1
wait_ready "$S_URL" 600 0.1
check default_scene_ready_for_the_browser [ "$CODE" = 200 ]
SHOT="$(dirname "$DAPPLED")/page.png"
CHROMIUM=$CHROMIUM timeout 180 node "$here/browser/page.test.js" "$S_URL" "$SCN" "$SHOT"
rc=$?
check browser_screenshot_saved bash -c "[ -s '$SHOT' ] && [ \"\$(head -c 4 '$SHOT' | od -An -tx1 | tr -d ' \n')\" = 89504e47 ]"
[ "$rc" = 0 ] && t_done
