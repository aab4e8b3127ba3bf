#!/usr/bin/env bash
# The booth soak: kiosk mode in headless Chromium for 30 minutes (MINUTES=...), the attract loop sped
# up to a cycle every 10 s, a scripted visitor every 150 s; samples the wasm memory and the JS heap
# every minute and prints the series (first, max, last). Tests the web/dist already built
# (scripts/build-web.sh). Extra arguments go to web/test/soak-web.mjs.
set -euo pipefail
cd "$(dirname "$0")/.."
[ -f web/dist/index.html ] || { echo "web/dist is missing: run scripts/build-web.sh"; exit 1; }
browser=${CHROMIUM:-$(command -v chromium || command -v chromium-browser || true)}
[ -n "$browser" ] || { echo "no chromium (apt-get install chromium, or set CHROMIUM)"; exit 1; }
[ -d web/test/node_modules/puppeteer-core ] || (cd web/test && npm ci --no-audit --no-fund --ignore-scripts)
log=$(mktemp)
python3 -u scripts/serve-web.py --dir web/dist --port 0 >"$log" 2>&1 &
server=$!
trap 'kill $server 2>/dev/null || true; rm -f "$log"' EXIT
for _ in $(seq 100); do grep -q '^serving ' "$log" && break; sleep 0.1; done
url=$(sed -n 's/^serving //p' "$log")
minutes=${MINUTES:-30}
timeout $(( minutes * 60 + 300 )) node web/test/soak-web.mjs --url "$url" --chromium "$browser" \
  --minutes "$minutes" --cycle-s 10 --idle-s 10 "$@"
