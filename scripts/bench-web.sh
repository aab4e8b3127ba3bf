#!/usr/bin/env bash
# Time to the first frame (and to the first flow) of the web build already in web/dist, in headless
# Chromium from a local server, over LOADS fresh loads (default 5), each without HTTP or code cache.
# Extra arguments go to web/test/first-frame.mjs (e.g. --query '?kiosk').
#
#   DIST=DIR   serve another build (default web/dist)
set -euo pipefail
cd "$(dirname "$0")/.."
dist=${DIST:-web/dist}
[ -f "$dist/index.html" ] || { echo "$dist is missing: run scripts/build-web.sh"; exit 1; }
browser=${CHROMIUM:-$(command -v chromium || command -v chromium-browser || true)}
[ -n "$browser" ] || { echo "no chromium (apt-get install chromium, or set CHROMIUM)"; exit 1; }
[ -d web/test/node_modules/puppeteer-core ] || (cd web/test && npm ci --no-audit --no-fund --ignore-scripts)
log=$(mktemp)
python3 -u scripts/serve-web.py --dir "$dist" --port 0 >"$log" 2>&1 &
server=$!
trap 'kill $server 2>/dev/null || true; rm -f "$log"' EXIT
for _ in $(seq 100); do grep -q '^serving ' "$log" && break; sleep 0.1; done
url=$(sed -n 's/^serving //p' "$log")
[ -n "$url" ] || { cat "$log"; echo "the static server did not start"; exit 1; }
node web/test/first-frame.mjs --url "$url" --chromium "$browser" --loads "${LOADS:-5}" "$@"
