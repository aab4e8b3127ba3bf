#!/usr/bin/env bash
# Compares flow checkpoints on a VAL split (the test sets stay untouched) and prints one Markdown row per
# checkpoint: ADE with error-free (trusted) arrows, optionally with those arrows jittered at evaluation
# (`lilac eval --arrow-jitter`), with grey images, with MLLM arrows, with MLLM arrows and the arrow
# triage (`--triage chosen`), and the worst task tag against the arrow baseline. The arrow baseline is
# the first row. Used by scripts/jitter-study.sh and scripts/model-size.sh.
#
#   LILAC_BIN=target/debug/lilac scripts/val-table.sh LABEL=CHECKPOINT ...
#
# Environment: LILAC_BIN (required), VAL_SET (default data/flow-train-4242, split val), EVAL_JITTER_PX
# (the evaluation jitters in px, e.g. "2 4"; default none).
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${LILAC_BIN:?set LILAC_BIN to a built lilac}
VAL_SET=${VAL_SET:-data/flow-train-4242}
read -r -a EVAL_JITTERS <<< "${EVAL_JITTER_PX:-}"
[ $# -gt 0 ] || { echo "usage: scripts/val-table.sh LABEL=CHECKPOINT ..." >&2; exit 2; }
export RAYON_NUM_THREADS=${RAYON_NUM_THREADS:-1}
OUT=$(mktemp -d)
trap 'rm -rf "$OUT"' EXIT
ade() { python3 -c 'import json,sys; print("%.2f" % json.load(open(sys.argv[1]))["overall"]["ade_px"])' "$1"; }
ev() { "$BIN" eval --data "$VAL_SET" --split val "$@" --json; }
ev --model baseline:arrow --prompt oracle > "$OUT/arrow.json"
ev --model baseline:arrow --prompt mllm > "$OUT/arrow-mllm.json"
head="| checkpoint | oracle"
sep="|---|---"
for e in "${EVAL_JITTERS[@]}"; do head+=" | oracle, σ $e px"; sep+="|---"; done
head+=" | oracle, grey images | MLLM | MLLM + triage | worst tag vs arrow, oracle |"; sep+="|---|---|---|---|"
echo "$head"; echo "$sep"
row="| arrow baseline | $(ade "$OUT/arrow.json")"
for e in "${EVAL_JITTERS[@]}"; do
  ev --model baseline:arrow --prompt oracle --arrow-jitter "$e" > "$OUT/arrow-j$e.json"
  row+=" | $(ade "$OUT/arrow-j$e.json")"
done
echo "$row | | $(ade "$OUT/arrow-mllm.json") | | |"
for arg in "$@"; do
  label=${arg%%=*}; c=${arg#*=}
  [ -f "$c" ] || { echo "val-table.sh: no checkpoint $c" >&2; exit 1; }
  ev --model "$c" --prompt oracle > "$OUT/m.json"
  row="| $label | $(ade "$OUT/m.json")"
  for e in "${EVAL_JITTERS[@]}"; do
    ev --model "$c" --prompt oracle --arrow-jitter "$e" > "$OUT/mj.json"
    row+=" | $(ade "$OUT/mj.json")"
  done
  ev --model "$c" --prompt oracle --grey-images > "$OUT/mg.json"
  ev --model "$c" --prompt mllm > "$OUT/mm.json"
  ev --model "$c" --prompt mllm --triage chosen > "$OUT/mt.json"
  worst=$(python3 - "$OUT/m.json" "$OUT/arrow.json" <<'PY'
import json, sys
m, a = (json.load(open(p))["per_tag"] for p in sys.argv[1:3])
t = max(m, key=lambda k: m[k]["ade_px"] - a[k]["ade_px"])
print("%s %+.2f" % (t, m[t]["ade_px"] - a[t]["ade_px"]))
PY
)
  echo "$row | $(ade "$OUT/mg.json") | $(ade "$OUT/mm.json") | $(ade "$OUT/mt.json") | $worst |"
done
