#!/usr/bin/env bash
# What a larger flow model costs at batch 1: `lilac bench infer` (encode + 7 autoregressive decode
# steps, N = 32, 128 px, one kernel thread) for the bundled checkpoint and for freshly initialised
# models of each preset (the weights do not change the cost). Prints one Markdown row per model.
#
#   scripts/model-size.sh [ITERS]        (default 100)
#
# Environment: LILAC_BIN (a built `lilac`; default: build it). Latency depends on the machine and its
# load: compare rows of one run only.
set -euo pipefail
cd "$(dirname "$0")/.."
ITERS=${1:-100}
if [ -n "${LILAC_BIN:-}" ]; then BIN=$LILAC_BIN; else
  cargo build -q -p lilac-cli
  BIN="${CARGO_TARGET_DIR:-target}/debug/lilac"
fi
row() {
  python3 -c '
import json, sys
label = sys.argv[1]
r = json.load(sys.stdin)
print("| %s | %d | %d + %d | %.2f | %.2f | %.2f |" % (label, r["d_model"], r["encoder_layers"],
      r["decoder_layers"], r["median_encode_ms"], r["p50_ms"], r["p95_ms"]))' "$1"
}
echo "| model | d | enc + dec layers | encode, median ms | encode + decode p50 ms | p95 ms |"
echo "|---|---|---|---|---|---|"
"$BIN" bench infer --checkpoint assets/models/lilac-small.safetensors --iters "$ITERS" --json | row "bundled checkpoint (small)"
for p in small medium base; do
  "$BIN" bench infer --config "$p" --iters "$ITERS" --json | row "$p, freshly initialised"
done
