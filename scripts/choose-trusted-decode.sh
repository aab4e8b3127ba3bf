#!/usr/bin/env bash
# Chooses a flow checkpoint's decoding for trusted arrows on a VAL split and writes it into the
# checkpoint (scripts/set-decode.py). Rule: of the three decodings (argmax, expected, local_expected),
# the one with the lowest ADE with error-free (trusted) arrows among those that are on no task tag worse
# than the arrow baseline by more than 0.3 px (the flow model's goal); if none is, the one with the
# smallest worst-tag excess. Only val splits: the test sets stay untouched.
#
#   scripts/choose-trusted-decode.sh CHECKPOINT [VAL_SET]    (default data/flow-train-4242, split val)
set -euo pipefail
cd "$(dirname "$0")/.."
CKPT=${1:?usage: scripts/choose-trusted-decode.sh CHECKPOINT [VAL_SET]}
SET=${2:-data/flow-train-4242}
if [ -n "${LILAC_BIN:-}" ]; then BIN=$LILAC_BIN; else
  cargo build -q -p lilac-cli
  BIN="${CARGO_TARGET_DIR:-target}/debug/lilac"
fi
[ -f "$SET/dataset.json" ] || "$BIN" synth --out "$SET" --episodes 8000 --seed 4242 --val-frac 0.1 --test-frac 0 >/dev/null
OUT=$(mktemp -d)
trap 'rm -rf "$OUT"' EXIT
export RAYON_NUM_THREADS=${RAYON_NUM_THREADS:-1}
"$BIN" eval --data "$SET" --split val --model baseline:arrow --prompt oracle --json > "$OUT/arrow.json"
for d in argmax expected local_expected; do
  "$BIN" eval --data "$SET" --split val --model "$CKPT" --prompt oracle --decode "$d" --json > "$OUT/$d.json"
done
choice=$(python3 - "$OUT" <<'PY'
import json, sys
d = sys.argv[1]
arrow = json.load(open(d + "/arrow.json"))
rows = []
for mode in ["argmax", "expected", "local_expected"]:
    r = json.load(open("%s/%s.json" % (d, mode)))
    excess = max(r["per_tag"][t]["ade_px"] - arrow["per_tag"][t]["ade_px"] for t in r["per_tag"])
    rows.append((mode, r["overall"]["ade_px"], excess))
    print("%-15s val ADE %.3f px, worst tag %+.2f px against the arrow" % (mode, r["overall"]["ade_px"], excess), file=sys.stderr)
ok = [r for r in rows if r[2] <= 0.3]
best = min(ok, key=lambda r: r[1]) if ok else min(rows, key=lambda r: r[2])
print(best[0])
PY
)
echo "chosen for trusted arrows: $choice"
python3 scripts/set-decode.py "$CKPT" --trusted "$choice"
