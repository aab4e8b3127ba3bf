#!/usr/bin/env bash
# The imprecise-arrow study, on VAL splits only (the test sets stay untouched): trains the default
# recipe (FLOW_ARGS of scripts/results.sh) with its trusted arrows jittered in training
# (`lilac train --trusted-arrow-jitter PX`), picks each checkpoint's decoding for trusted arrows by
# the val rule (scripts/choose-trusted-decode.sh) and prints one Markdown row per checkpoint: val ADE
# with error-free arrows, with arrows jittered at evaluation (`lilac eval --arrow-jitter`), with grey
# images, with MLLM arrows, with MLLM arrows and the arrow triage, and the worst task tag against the
# arrow baseline (scripts/val-table.sh). The bundled checkpoint is the first row (training jitter 0).
#
#   scripts/jitter-study.sh [TRAIN_JITTER_PX ...]          (default: 2 4)
#
# Environment: LILAC_BIN (a built `lilac`; default: build it), LILAC_DATA (default data/), LILAC_RUNS
# (default runs/), JITTER_EPOCHS (default 2, the recipe's), JITTER_SEED (training seed, default 0),
# EVAL_JITTER_PX (the evaluation jitters, default "2 4"). Trainings are resumable: run it again.
# Trainings run one after the other with all cores; with two cores two trainings side by side are
# quicker (start them by hand with RAYON_NUM_THREADS=1, then run this script to evaluate).
set -euo pipefail
cd "$(dirname "$0")/.."
JITTERS=("$@"); [ ${#JITTERS[@]} -gt 0 ] || JITTERS=(2 4)
DATA=${LILAC_DATA:-data}
RUNS=${LILAC_RUNS:-runs}
EPOCHS=${JITTER_EPOCHS:-2}
SEED=${JITTER_SEED:-0}
if [ -n "${LILAC_BIN:-}" ]; then BIN=$LILAC_BIN; else
  cargo build -q -p lilac-cli
  BIN="${CARGO_TARGET_DIR:-target}/debug/lilac"
fi
# The recipe's flags, read from scripts/results.sh so the two cannot drift apart (the epochs are ours).
mapfile -t FLOW_ARGS < <(scripts/recipe-args.sh)
FLOW_SET="$DATA/flow-train-16161"
VAL_SET="$DATA/flow-train-4242"
[ -f "$FLOW_SET/dataset.json" ] || "$BIN" synth --out "$FLOW_SET" --episodes 16000 --seed 16161 --val-frac 0.05 --test-frac 0 >/dev/null
[ -f "$VAL_SET/dataset.json" ] || "$BIN" synth --out "$VAL_SET" --episodes 8000 --seed 4242 --val-frac 0.1 --test-frac 0 >/dev/null

CKPTS=(assets/models/lilac-small.safetensors)
LABELS=("bundled (training jitter 0)")
for j in "${JITTERS[@]}"; do
  ckpt="$RUNS/flow$EPOCHS-jitter$j-s$SEED/lilac-small.safetensors"
  "$BIN" train --data "$FLOW_SET" --out "$ckpt" --seed "$SEED" --epochs "$EPOCHS" "${FLOW_ARGS[@]}" \
    --trusted-arrow-jitter "$j" >&2
  # The val rule's decoding for trusted arrows, once (the choice is stored in the checkpoint).
  [ -f "$ckpt.decode-chosen" ] || { LILAC_BIN=$BIN scripts/choose-trusted-decode.sh "$ckpt" "$VAL_SET" >&2 && touch "$ckpt.decode-chosen"; }
  CKPTS+=("$ckpt"); LABELS+=("training jitter $j px, $EPOCHS epochs, seed $SEED")
done

ROWS=()
for i in "${!CKPTS[@]}"; do ROWS+=("${LABELS[$i]}=${CKPTS[$i]}"); done
LILAC_BIN=$BIN VAL_SET=$VAL_SET EVAL_JITTER_PX="${EVAL_JITTER_PX:-2 4}" scripts/val-table.sh "${ROWS[@]}"
