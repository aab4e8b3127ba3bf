#!/usr/bin/env bash
# Suspicion-ranking benchmark: ROC AUC of the score for "the arrow is wrong", the share of wrong arrows in
# the worst 30 % of the ranking, per category found / not found, and how often the suggested correction
# lowers the flow's ADE. The report set's seed (6161) is used for nothing else and nothing is fitted or
# chosen on it: the score's models come from the training seed 7117 (scripts/fit-suspicion.py), their
# regularisation was chosen on the validation seed 5353 (`scripts/bench-labels.sh DIR 2000 5353`).
#
#   scripts/bench-labels.sh [OUT_DIR] [EPISODES] [SEED]
set -euo pipefail
out="${1:-${TMPDIR:-/tmp}/lilac-bench-labels}"
episodes="${2:-2000}"
seed="${3:-6161}"
lilac=(cargo run -q -p lilac-cli --)
"${lilac[@]}" synth --out "$out" --episodes "$episodes" --seed "$seed"
"${lilac[@]}" labels rank --data "$out" --bench --limit 10
