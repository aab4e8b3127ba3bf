#!/usr/bin/env bash
# The offline proposer beside the simulated MLLM on a fresh test split (docs/offline-proposer.md):
# error categories by the rule of core/src/mllm/categorize.rs, and the arrow baseline's and the
# bundled model's ADE with each source's arrows.
# Usage: scripts/offline-proposer-table.sh [WORK_DIR] [LILAC_BIN]
set -euo pipefail
cd "$(dirname "$0")/.."
WORK="${1:-$(mktemp -d)}"
BIN="${2:-}"
if [ -z "$BIN" ]; then
  cargo build -q -p lilac-cli
  BIN="${CARGO_TARGET_DIR:-target}/debug/lilac"
fi
MODEL=assets/models/lilac-small.safetensors
"$BIN" synth --out "$WORK/set" --episodes 600 --seed 7171 > /dev/null
rm -rf "$WORK/offline" && cp -r "$WORK/set" "$WORK/offline"
"$BIN" prompt --data "$WORK/offline" --endpoint offline --split test --all --overwrite > /dev/null
echo "| category (rule vs oracle) | simulated MLLM | offline proposer |"
echo "|---|---|---|"
sim="$("$BIN" prompt-report --data "$WORK/set" --split test --json)"
off="$("$BIN" prompt-report --data "$WORK/offline" --split test --json)"
for k in ok incorrect_end_point overly_short incorrect_start_point invalid reversed_direction no_visual_prompt; do
  echo "| $k | $(echo "$sim" | jq ".by_rule.$k") | $(echo "$off" | jq ".by_rule.$k") |"
done
echo
echo "| predictor | arrows | ADE↓ [px] | AUC↑ | P@5↑ [%] | P@10↑ [%] | P@20↑ [%] |"
echo "|---|---|---|---|---|---|---|"
for m in baseline:arrow "$MODEL"; do
  for d in set offline; do
    "$BIN" eval --data "$WORK/$d" --split test --model "$m" --prompt mllm --json |
      jq -r --arg m "$m" --arg d "$d" '.overall | "| \($m) | \(if $d == "set" then "simulated MLLM" else "offline proposer" end) | \(.ade_px*100|round/100) | \(.auc*1000|round/1000) | \(.p_at_5*1000|round/10) | \(.p_at_10*1000|round/10) | \(.p_at_20*1000|round/10) |"'
  done
done
"$BIN" eval --data "$WORK/set" --split test --model "$MODEL" --prompt none --json |
  jq -r --arg m "$MODEL" '.overall | "| \($m) | none | \(.ade_px*100|round/100) | \(.auc*1000|round/1000) | \(.p_at_5*1000|round/10) | \(.p_at_10*1000|round/10) | \(.p_at_20*1000|round/10) |"'
