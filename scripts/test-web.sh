#!/usr/bin/env bash
# The web build's browser test: builds web/dist (scripts/build-web.sh, incremental), serves it on
# 127.0.0.1 with scripts/serve-web.py and drives Debian's headless Chromium through puppeteer-core
# (web/test/test-web.mjs): first frame, a non-blank screenshot, mouse and touch drags of the arrow's
# handle that regenerate the flow, the renderer override, kiosk mode, and no console error or 404.
#
#   SKIP_BUILD=1          test the web/dist already there
#   CHROMIUM=PATH         the browser (default: chromium on PATH)
#   LILAC_WEB_SHOTS=DIR   keep the screenshots there
#   LILAC_WEB_BUDGET_BYTES=N  the transfer budget checked (default 8000000, the booth's 8 MB)
#   extra arguments go to test-web.mjs (e.g. --bench 20 for flow timings over 20 more drags)
#
# Needs node (>= 18), npm (once: puppeteer-core and binaryen into web/test/node_modules; the lock
# file pins them) and chromium.
set -euo pipefail
cd "$(dirname "$0")/.."
start_s=$(date +%s)
if [ ! -d web/test/node_modules/puppeteer-core ] || [ ! -d web/test/node_modules/binaryen ]; then
  (cd web/test && npm ci --no-audit --no-fund --ignore-scripts)
fi
if [ "${SKIP_BUILD:-0}" != 1 ]; then
  scripts/build-web.sh
fi
[ -f web/dist/index.html ] || { echo "FAIL: web/dist is missing (run scripts/build-web.sh)"; exit 1; }
# The booth's transfer budget: what a browser downloads (the brotli files), at most 8 MB.
budget_bytes=${LILAC_WEB_BUDGET_BYTES:-8000000}
transfer_bytes=$(find web/dist -type f -name '*.br' -printf '%s\n' | awk '{s += $1} END {print s + 0}')
if [ "$transfer_bytes" -gt "$budget_bytes" ]; then
  echo "FAIL: the web build downloads $transfer_bytes bytes (brotli), over the budget of $budget_bytes"
  exit 1
fi
echo "transfer size: $transfer_bytes bytes brotli (budget $budget_bytes)"
browser=${CHROMIUM:-$(command -v chromium || command -v chromium-browser || true)}
[ -n "$browser" ] || { echo "FAIL: no chromium (apt-get install chromium, or set CHROMIUM)"; exit 1; }
log=$(mktemp)
python3 -u scripts/serve-web.py --dir web/dist --port 0 >"$log" 2>&1 &
server=$!
trap 'kill $server 2>/dev/null || true; rm -f "$log"' EXIT
for _ in $(seq 100); do
  grep -q '^serving ' "$log" && break
  kill -0 $server 2>/dev/null || { cat "$log"; echo "FAIL: the static server did not start"; exit 1; }
  sleep 0.1
done
url=$(sed -n 's/^serving //p' "$log")
[ -n "$url" ] || { cat "$log"; echo "FAIL: the static server did not say where it listens"; exit 1; }
test_start_s=$(date +%s)
timeout 660 node web/test/test-web.mjs --url "$url" --chromium "$browser" "$@"
echo "web test: $(( $(date +%s) - test_start_s )) s browser test, $(( $(date +%s) - start_s )) s with the build"
