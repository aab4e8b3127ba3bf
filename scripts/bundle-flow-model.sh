#!/usr/bin/env bash
# Makes the bundled flow model from the recipe of scripts/results.sh (FLOW_EPOCHS and FLOW_ARGS), and
# what is fitted to it, on training and VAL sets only (the test sets stay untouched):
#
#   1. trains the recipe with training seed 0 into $LILAC_RUNS/flowE-s0 (E = the recipe's epochs),
#      with --f16 for the shipping copy (resumable: run the script again to continue);
#   2. picks the f16 copy's decoding for trusted arrows on the val split of seed 4242
#      (scripts/choose-trusted-decode.sh) and copies it to assets/models/lilac-small.{safetensors,json};
#   3. chooses the arrow triage's thresholds for it on the same val split (scripts/choose-triage.sh) and
#      writes them into `TriageConfig::CHOSEN` (core/src/triage.rs);
#   4. retrains the shipped refinement decoder on its predicted flow (assets/models/detok.safetensors,
#      MLLM and trusted arrows, on the detok set of seed 5151).
#
#   scripts/bundle-flow-model.sh
#
# Environment: LILAC_BIN (a built `lilac`; default: build it), LILAC_DATA (default data/), LILAC_RUNS
# (default runs/). Each step that is done is skipped on the next run (a marker file beside the
# checkpoint in $LILAC_RUNS). On two cores, train the other seeds of the tables beside step 1 by hand:
# `scripts/results.sh --train-ablations` trains what is missing, one after the other.
#
# Then regenerate what quotes the bundled model: `scripts/results.sh --train-ablations --write`,
# `scripts/bench-labels.sh` and `scripts/offline-proposer-table.sh` (docs/labels.md,
# docs/offline-proposer.md), `UPDATE_SNAPSHOTS=1 scripts/test.sh` (the snapshots show its flow).
set -euo pipefail
cd "$(dirname "$0")/.."
DATA=${LILAC_DATA:-data}
RUNS=${LILAC_RUNS:-runs}
if [ -n "${LILAC_BIN:-}" ]; then BIN=$LILAC_BIN; else
  cargo build -q -p lilac-cli
  BIN="${CARGO_TARGET_DIR:-target}/debug/lilac"
fi
EPOCHS=$(scripts/recipe-args.sh --epochs)
mapfile -t FLOW_ARGS < <(scripts/recipe-args.sh)
FLOW_SET="$DATA/flow-train-16161"
VAL_SET="$DATA/flow-train-4242"
DETOK_SET="$DATA/detok-train-5151"
[ -f "$FLOW_SET/dataset.json" ] || "$BIN" synth --out "$FLOW_SET" --episodes 16000 --seed 16161 --val-frac 0.05 --test-frac 0 >/dev/null
[ -f "$VAL_SET/dataset.json" ] || "$BIN" synth --out "$VAL_SET" --episodes 8000 --seed 4242 --val-frac 0.1 --test-frac 0 >/dev/null
[ -f "$DETOK_SET/dataset.json" ] || "$BIN" synth --out "$DETOK_SET" --episodes 2000 --seed 5151 >/dev/null

CKPT="$RUNS/flow$EPOCHS-s0/lilac-small.safetensors"
F16="$RUNS/flow$EPOCHS-s0/lilac-small-f16.safetensors"
echo "1. training seed 0 of the recipe ($EPOCHS epochs): $CKPT" >&2
"$BIN" train --data "$FLOW_SET" --out "$CKPT" --seed 0 --epochs "$EPOCHS" "${FLOW_ARGS[@]}" --f16 >&2
[ -f "$F16" ] || { echo "no f16 copy at $F16" >&2; exit 1; }

echo "2. decoding for trusted arrows (val split of $VAL_SET)" >&2
[ -f "$F16.decode-chosen" ] || { LILAC_BIN=$BIN scripts/choose-trusted-decode.sh "$F16" "$VAL_SET" >&2 &&
  touch "$F16.decode-chosen"; }
cp "$F16" assets/models/lilac-small.safetensors
cp "${F16%.safetensors}.json" assets/models/lilac-small.json

echo "3. arrow triage thresholds (val split of $VAL_SET)" >&2
if [ ! -f "$F16.triage-chosen" ]; then
  LILAC_BIN=$BIN scripts/choose-triage.sh assets/models/lilac-small.safetensors "$VAL_SET" | tee "$F16.triage.txt" >&2
  pair=$(sed -n 's/^chosen: --triage \([0-9.]*\),\([0-9.]*\) .*/\1 \2/p' "$F16.triage.txt")
  [ -n "$pair" ] || { echo "choose-triage.sh printed no pair" >&2; exit 1; }
  read -r drop trust <<<"$pair"
  python3 - core/src/triage.rs "$drop" "$trust" <<'PY'
import re, sys
path, drop, trust = sys.argv[1:]
src = open(path).read()
new, n = re.subn(r"(pub const CHOSEN: TriageConfig = TriageConfig \{\s*drop_above: )[0-9.]+(,\s*trust_below: )[0-9.]+",
                 lambda m: m.group(1) + drop + m.group(2) + trust, src)
if n != 1:
    sys.exit("TriageConfig::CHOSEN not found in " + path)
open(path, "w").write(new)
PY
  echo "TriageConfig::CHOSEN = $drop,$trust (core/src/triage.rs; rebuild before using --triage chosen)" >&2
  touch "$F16.triage-chosen"
fi

echo "4. refinement decoder on its flow: assets/models/detok.safetensors" >&2
[ -f "$F16.detok-trained" ] || { RAYON_NUM_THREADS=1 "$BIN" train-detok --data "$DETOK_SET" \
  --out assets/models/detok.safetensors --flow-model assets/models/lilac-small.safetensors \
  --flow-prompt mllm --flow-prompt oracle >&2 && touch "$F16.detok-trained"; }
echo "done: assets/models/lilac-small.safetensors, assets/models/detok.safetensors, TriageConfig::CHOSEN" >&2
