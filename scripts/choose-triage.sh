#!/usr/bin/env bash
# Chooses the arrow-triage thresholds (lilac_core::triage) on a validation split: measures the grid of
# `lilac eval --triage-sweep` with the MLLM arrows and prints the pair with the lowest ADE, and the
# untriaged ADE for comparison. Choose on a val split only, never on a set you report on.
#
#   scripts/choose-triage.sh CHECKPOINT VAL_SET [EVAL ARGS...]
#
# VAL_SET e.g. data/flow-train-4242 (lilac synth --episodes 8000 --seed 4242 --val-frac 0.1 --test-frac 0);
# further arguments go to `lilac eval`, e.g. --snap-start.
set -euo pipefail
CKPT=$(realpath "${1:?usage: scripts/choose-triage.sh CHECKPOINT VAL_SET}")
VAL=$(realpath "${2:?usage: scripts/choose-triage.sh CHECKPOINT VAL_SET}")
cd "$(dirname "$0")/.."
if [ -n "${LILAC_BIN:-}" ]; then BIN=$LILAC_BIN; else
  cargo build -q -p lilac-cli
  BIN="${CARGO_TARGET_DIR:-target}/debug/lilac"
fi
shift 2
[ -f "$VAL/dataset.json" ] || { echo "choose-triage.sh: $VAL is not a Robot Flow set (no dataset.json)" >&2; exit 2; }
OUT=$(mktemp)
trap 'rm -f "$OUT"' EXIT
"$BIN" eval --data "$VAL" --split val --model "$CKPT" --triage-sweep --json "$@" >"$OUT"
python3 - "$OUT" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
rows = [r for r in s["rows"] if r["overall"]["ade_px"] == r["overall"]["ade_px"]]
off = next(r for r in rows if r["triage"]["drop_above"] > 1 and r["triage"]["trust_below"] < 0)
best = min(rows, key=lambda r: (r["overall"]["ade_px"], -r["triage"]["drop_above"], r["triage"]["trust_below"]))
d = best["decisions"]
print("val episodes %d; untriaged ADE %.3f px" % (s["episodes"], off["overall"]["ade_px"]))
print("chosen: --triage %s,%s  ADE %.3f px (dropped %d, trusted %d, as given %d)" % (
    best["triage"]["drop_above"], best["triage"]["trust_below"], best["overall"]["ade_px"],
    d.get("dropped", 0), d.get("trusted", 0), d.get("as_given", 0)))
PY
