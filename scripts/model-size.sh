#!/usr/bin/env bash
# What a larger flow model costs at batch 1: `lilac bench infer` (encode + 7 autoregressive decode
# steps, N = 32, 128 px, one kernel thread) for the bundled checkpoint and for freshly initialised
# models of each preset (the weights do not change the cost). Prints one Markdown row per model.
# With --train it instead trains the recipe (FLOW_ARGS of scripts/results.sh, 2 epochs, seed 0) at each
# given preset, picks its trusted decoding by the val rule (scripts/choose-trusted-decode.sh) and
# compares it with the bundled checkpoint on the VAL split of seed 4242 (scripts/val-table.sh), with
# each training's time.
#
#   scripts/model-size.sh [ITERS]                  (default 100)
#   scripts/model-size.sh --train [PRESET ...]     (default: medium)
#
# Environment: LILAC_BIN (a built `lilac`; default: build it), LILAC_DATA (default data/), LILAC_RUNS
# (default runs/), SIZE_EPOCHS (default 2), SIZE_SEED (default 0). Latency depends on the machine and
# its load: compare rows of one run only. Trainings are resumable: run it again.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ -n "${LILAC_BIN:-}" ]; then BIN=$LILAC_BIN; else
  cargo build -q -p lilac-cli
  BIN="${CARGO_TARGET_DIR:-target}/debug/lilac"
fi
if [ "${1:-}" = --train ]; then
  shift
  PRESETS=("$@"); [ ${#PRESETS[@]} -gt 0 ] || PRESETS=(medium)
  DATA=${LILAC_DATA:-data}; RUNS=${LILAC_RUNS:-runs}
  EPOCHS=${SIZE_EPOCHS:-2}; SEED=${SIZE_SEED:-0}
  mapfile -t FLOW_ARGS < <(scripts/recipe-args.sh)
  FLOW_SET="$DATA/flow-train-16161"
  VAL_SET="$DATA/flow-train-4242"
  [ -f "$FLOW_SET/dataset.json" ] || "$BIN" synth --out "$FLOW_SET" --episodes 16000 --seed 16161 --val-frac 0.05 --test-frac 0 >/dev/null
  [ -f "$VAL_SET/dataset.json" ] || "$BIN" synth --out "$VAL_SET" --episodes 8000 --seed 4242 --val-frac 0.1 --test-frac 0 >/dev/null
  ROWS=("bundled (small)=assets/models/lilac-small.safetensors")
  for p in "${PRESETS[@]}"; do
    ckpt="$RUNS/flow$EPOCHS-$p-s$SEED/lilac-$p.safetensors"
    "$BIN" train --data "$FLOW_SET" --out "$ckpt" --config "$p" --seed "$SEED" --epochs "$EPOCHS" "${FLOW_ARGS[@]}" >&2
    [ -f "$ckpt.decode-chosen" ] || { LILAC_BIN=$BIN scripts/choose-trusted-decode.sh "$ckpt" "$VAL_SET" >&2 && touch "$ckpt.decode-chosen"; }
    ROWS+=("$p, $EPOCHS epochs, seed $SEED=$ckpt")
    python3 -c 'import json,sys; print("training %s: %.0f s" % (sys.argv[1], json.load(open(sys.argv[2]))["elapsed_s"]))' \
      "$p" "${ckpt%.safetensors}.train/state.json"
  done
  LILAC_BIN=$BIN VAL_SET=$VAL_SET scripts/val-table.sh "${ROWS[@]}"
  exit 0
fi
ITERS=${1:-100}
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
