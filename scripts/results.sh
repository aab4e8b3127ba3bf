#!/usr/bin/env bash
# Regenerates every table of docs/results.md from scratch: it generates the sets, evaluates the shipped
# models and prints Markdown. With --write it also replaces the generated blocks of docs/results.md
# (between `<!-- results:NAME -->` and `<!-- /results:NAME -->`); the text around them is explanation.
#
#   scripts/results.sh [--write] [--train-ablations]
#
# --train-ablations trains the w/o VP and w/o L_sem checkpoints (about 5 minutes each on one thread,
# resumable) into $LILAC_RUNS; without it their rows are evaluated only if those checkpoints exist.
# Sets go to $LILAC_DATA (default data/, ignored by git). Timings in the tables are what this run
# measured on the machine that ran it.
set -euo pipefail
cd "$(dirname "$0")/.."
WRITE=0; TRAIN=0
for a in "$@"; do
  case "$a" in
    --write) WRITE=1 ;;
    --train-ablations) TRAIN=1 ;;
    *) echo "usage: scripts/results.sh [--write] [--train-ablations]" >&2; exit 2 ;;
  esac
done
DATA=${LILAC_DATA:-data}
RUNS=${LILAC_RUNS:-runs}
FULL=assets/models/lilac-small.safetensors
if [ -n "${LILAC_BIN:-}" ]; then BIN=$LILAC_BIN; else
  cargo build -q -p lilac-cli
  BIN="${CARGO_TARGET_DIR:-target}/debug/lilac"
fi
OUT=$(mktemp -d)
trap 'rm -rf "$OUT"' EXIT

# The flow set the bundled model was trained on (train 2400 / val 300 / test 300). Byte-identical
# for a seed, so regenerating it gives the same episodes.
FLOW_SET="$DATA/synth-3k-v2"
[ -f "$FLOW_SET/dataset.json" ] || "$BIN" synth --out "$FLOW_SET" --episodes 3000 --seed 0 >/dev/null
# The trajectory figures are measured on a set whose seed was never used for any choice (no
# threshold, no model, no hyper-parameter was looked at on it). Do not tune anything on it.
TRAJ_SEED=73331
TRAJ_SET="$DATA/traj-fresh-$TRAJ_SEED"
[ -f "$TRAJ_SET/dataset.json" ] || "$BIN" synth --out "$TRAJ_SET" --episodes 2000 --seed $TRAJ_SEED >/dev/null

NOVP="$RUNS/resid-novp/lilac-small.safetensors"
NOSEM="$RUNS/resid-nosem/lilac-small.safetensors"
if [ "$TRAIN" = 1 ]; then
  RAYON_NUM_THREADS=1 "$BIN" train --data "$FLOW_SET" --out "$NOVP" --epochs 8 --seed 0 --arrow-residual --no-vp
  RAYON_NUM_THREADS=1 "$BIN" train --data "$FLOW_SET" --out "$NOSEM" --epochs 8 --seed 0 --arrow-residual --no-sem
fi

# --- flow table ---------------------------------------------------------------------------------
{
  echo "| method | prompt | ADE↓ [px] | AUC↑ | P@5↑ [%] | P@10↑ [%] | P@20↑ [%] | points |"
  echo "|---|---|---|---|---|---|---|---|"
  rows=("zero (points stay put):baseline:zero" "arrow baseline:baseline:arrow")
  [ -f "$NOVP" ] && rows+=("LILAC w/o VP:$NOVP")
  [ -f "$NOSEM" ] && rows+=("LILAC w/o L_sem:$NOSEM")
  rows+=("LILAC (full, bundled):$FULL")
  for row in "${rows[@]}"; do
    name="${row%%:*}"; model="${row#*:}"
    for prompt in mllm oracle; do
      "$BIN" eval --data "$FLOW_SET" --split test --model "$model" --prompt "$prompt" --json | python3 -c '
import json, sys
name, prompt = sys.argv[1], sys.argv[2]
o = json.load(sys.stdin)["overall"]
cells = [name, prompt, "%.2f" % o["ade_px"], "%.3f" % o["auc"], "%.1f" % (100 * o["p_at_5"]),
         "%.1f" % (100 * o["p_at_10"]), "%.1f" % (100 * o["p_at_20"]), str(o["points"])]
print("| " + " | ".join(cells) + " |")
' "$name" "$prompt"
    done
  done
  [ -f "$NOVP" ] || echo "(w/o VP row: run with --train-ablations)"
  [ -f "$NOSEM" ] || echo "(w/o L_sem row: run with --train-ablations)"
} > "$OUT/flow"

# --- trajectory table (fresh seed) -----------------------------------------------------------------
traj_row() { # label, then extra args
  local label=$1; shift
  "$BIN" trajectory --data "$TRAJ_SET" --split test --summary --json "$@" | python3 -c '
import json, sys
label = sys.argv[1]
r = json.load(sys.stdin)
def med(k):
    s = r.get(k)
    return "–" if not s else "%.2f mm" % s["median_translation_mm"]
def rot(k):
    s = r.get(k)
    return "–" if not s else "%.2f°" % s["median_rotation_deg"]
best = "refined" if r.get("refined") else "coarse"
print("| %s | %d (%d rejected) | %s | %s | %s | %s | %.1f %% |" % (label, len(r["episodes"]),
      len(r["rejected"]), med("motion_only"), med("coarse"), med("refined"), rot(best),
      r["reachable_waypoint_percent"]))
' "$label"
}
{
  echo "| tracks | episodes | motion only | coarse | refined | rotation since step 0 | HSR waypoints reachable |"
  echo "|---|---|---|---|---|---|---|"
  traj_row "ground truth"
  traj_row "bundled flow model, MLLM arrows" --flow-model "$FULL" --prompt mllm
  traj_row "bundled flow model, oracle arrows" --flow-model "$FULL" --prompt oracle
} > "$OUT/trajectory"

# --- latency ---------------------------------------------------------------------------------------
{
  echo '```'
  "$BIN" bench infer --checkpoint "$FULL"
  echo '```'
} > "$OUT/latency"

# --- other benchmarks ------------------------------------------------------------------------------
{
  echo '```'
  "$BIN" bench unproject
  "$BIN" bench synth
  "$BIN" bench ik
  echo '```'
} > "$OUT/benchmarks"

for name in flow trajectory latency benchmarks; do
  echo "## $name"; cat "$OUT/$name"; echo
done

if [ "$WRITE" = 1 ]; then
  python3 - "$OUT" docs/results.md <<'EOF'
import re, sys, pathlib
out, doc = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2])
text = doc.read_text()
for name in ["flow", "trajectory", "latency", "benchmarks"]:
    block = (out / name).read_text().rstrip("\n")
    pattern = re.compile(r"(<!-- results:%s -->\n).*?(\n?<!-- /results:%s -->)" % (name, name), re.S)
    if not pattern.search(text):
        sys.exit("docs/results.md has no block results:%s" % name)
    text = pattern.sub(lambda m: m.group(1) + block + m.group(2), text)
doc.write_text(text)
print("docs/results.md updated")
EOF
fi
