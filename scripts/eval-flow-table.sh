#!/usr/bin/env bash
# Evaluates the baselines and the three LILAC checkpoints with MLLM and oracle arrows on a split and
# prints a Markdown table (the docs/results.md table). Usage:
#   scripts/eval-flow-table.sh DATA FULL_CKPT NO_VP_CKPT NO_SEM_CKPT [SPLIT] [LILAC_BIN]
set -euo pipefail
DATA="$1"; FULL="$2"; NOVP="$3"; NOSEM="$4"; SPLIT="${5:-test}"; BIN="${6:-cargo run -q -p lilac-cli --}"
echo "| method | prompt | ADE↓ [px] | AUC↑ | P@5↑ [%] | P@10↑ [%] | P@20↑ [%] | points |"
echo "|---|---|---|---|---|---|---|---|"
for row in "zero:baseline:zero" "arrow baseline:baseline:arrow" "LILAC w/o VP:$NOVP" "LILAC w/o L_sem:$NOSEM" "LILAC (full):$FULL"; do
  name="${row%%:*}"; model="${row#*:}"
  for prompt in mllm oracle; do
    $BIN eval --data "$DATA" --split "$SPLIT" --model "$model" --prompt "$prompt" --json | python3 -c '
import json, sys
name, prompt = sys.argv[1], sys.argv[2]
o = json.load(sys.stdin)["overall"]
cells = [name, prompt, "%.2f" % o["ade_px"], "%.3f" % o["auc"], "%.1f" % (100 * o["p_at_5"]),
         "%.1f" % (100 * o["p_at_10"]), "%.1f" % (100 * o["p_at_20"]), str(o["points"])]
print("| " + " | ".join(cells) + " |")
' "$name" "$prompt"
  done
done
