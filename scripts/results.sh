#!/usr/bin/env bash
# Regenerates every table of docs/results.md from scratch: it generates the sets, evaluates the shipped
# models and prints Markdown. With --write it also replaces the generated blocks of docs/results.md
# (between `<!-- results:NAME -->` and `<!-- /results:NAME -->`); the text around them is explanation.
#
#   scripts/results.sh [--write] [--train-ablations] [--only NAME[,NAME...]]
#
# --only runs just the named blocks (flow, trajectory, other-renderer, latency, benchmarks); with
# --write only those blocks of docs/results.md are replaced.
# --train-ablations trains the w/o VP and w/o L_sem checkpoints (about 5 minutes each on one thread,
# resumable) into $LILAC_RUNS; without it their rows are evaluated only if those checkpoints exist.
# Sets go to $LILAC_DATA (default data/, ignored by git). Timings in the tables are what this run
# measured on the machine that ran it.
set -euo pipefail
cd "$(dirname "$0")/.."
WRITE=0; TRAIN=0; ONLY=""
BLOCKS="flow trajectory other-renderer latency benchmarks"
usage() { echo "usage: scripts/results.sh [--write] [--train-ablations] [--only NAME[,NAME...]] (names: $BLOCKS)" >&2; exit 2; }
while [ $# -gt 0 ]; do
  case "$1" in
    --write) WRITE=1 ;;
    --train-ablations) TRAIN=1 ;;
    --only) [ $# -ge 2 ] || usage; ONLY=$2; shift ;;
    *) usage ;;
  esac
  shift
done
for b in ${ONLY//,/ }; do [[ " $BLOCKS " == *" $b "* ]] || usage; done
want() { [ -z "$ONLY" ] || [[ ",$ONLY," == *",$1,"* ]]; }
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
want flow && { [ -f "$FLOW_SET/dataset.json" ] || "$BIN" synth --out "$FLOW_SET" --episodes 3000 --seed 0 >/dev/null; }
# The trajectory figures are measured on a set whose seed was never used for any choice (no
# threshold, no model, no hyper-parameter was looked at on it). Do not tune anything on it.
TRAJ_SEED=73331
TRAJ_SET="$DATA/traj-fresh-$TRAJ_SEED"
want trajectory && { [ -f "$TRAJ_SET/dataset.json" ] || "$BIN" synth --out "$TRAJ_SET" --episodes 2000 --seed $TRAJ_SEED >/dev/null; }

NOVP="$RUNS/resid-novp/lilac-small.safetensors"
NOSEM="$RUNS/resid-nosem/lilac-small.safetensors"
if [ "$TRAIN" = 1 ] && want flow; then
  RAYON_NUM_THREADS=1 "$BIN" train --data "$FLOW_SET" --out "$NOVP" --epochs 8 --seed 0 --arrow-residual --no-vp
  RAYON_NUM_THREADS=1 "$BIN" train --data "$FLOW_SET" --out "$NOSEM" --epochs 8 --seed 0 --arrow-residual --no-sem
fi

# --- flow table ---------------------------------------------------------------------------------
want flow && {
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
want trajectory && {
  echo "| tracks | episodes | motion only | coarse | refined | rotation since step 0 | HSR waypoints reachable |"
  echo "|---|---|---|---|---|---|---|"
  traj_row "ground truth"
  traj_row "bundled flow model, MLLM arrows" --flow-model "$FULL" --prompt mllm
  traj_row "bundled flow model, oracle arrows" --flow-model "$FULL" --prompt oracle
} > "$OUT/trajectory"

# --- other renderer (MuJoCo) -----------------------------------------------------------------------
# A set rendered by MuJoCo instead of the project's raycaster (scripts/mujoco-set.sh; val seed 24601,
# test seed 61379, each used for nothing else). Only its test split is reported; nothing was chosen on it.
# Building it needs Python 3 and a headless OpenGL (EGL or OSMesa); the first run installs MuJoCo.
MJ_SET="$DATA/mujoco-v1"
if want other-renderer; then
[ -f "$MJ_SET/dataset.json" ] || scripts/mujoco-set.sh "$MJ_SET" >/dev/null
"$BIN" eval --data "$MJ_SET" --split test --model baseline:zero --prompt oracle --json > "$OUT/mj-zero.json"
"$BIN" eval --data "$MJ_SET" --split test --model baseline:arrow --prompt oracle --json > "$OUT/mj-arrow.json"
"$BIN" eval --data "$MJ_SET" --split test --model "$FULL" --prompt oracle --json > "$OUT/mj-model.json"
python3 - "$OUT" > "$OUT/other-renderer" <<'PY'
import json, sys, pathlib
out = pathlib.Path(sys.argv[1])
rows = [("zero (points stay put)", "zero"), ("arrow baseline", "arrow"), ("LILAC (full, bundled)", "model")]
reps = {key: json.loads((out / ("mj-%s.json" % key)).read_text()) for _, key in rows}
arrow = reps["arrow"]
print("| method | prompt | ADE↓ [px] | ADE ÷ arrow baseline's | AUC↑ | P@5↑ [%] | P@10↑ [%] | P@20↑ [%] | points |")
print("|---|---|---|---|---|---|---|---|---|")
for name, key in rows:
    o = reps[key]["overall"]
    cells = [name, "oracle", "%.2f" % o["ade_px"], "%.2f" % (o["ade_px"] / arrow["overall"]["ade_px"]),
             "%.3f" % o["auc"], "%.1f" % (100 * o["p_at_5"]), "%.1f" % (100 * o["p_at_10"]),
             "%.1f" % (100 * o["p_at_20"]), str(o["points"])]
    print("| " + " | ".join(cells) + " |")
r = reps["model"]
print()
print("Test split: %d episodes scored (%d rejected), δ = %g px, images %s." % (
    r["episodes"], len(r["rejected"]), r["delta_px"], ", ".join(r["resolutions"])))
print()
print("| task tag | episodes | arrow baseline ADE [px] | bundled model ADE [px] | model ÷ arrow |")
print("|---|---|---|---|---|")
for tag, m in sorted(r["per_tag"].items()):
    a = arrow["per_tag"][tag]["ade_px"]
    print("| %s | %d | %.2f | %.2f | %.2f |" % (tag, m["episodes"], a, m["ade_px"], m["ade_px"] / a))
PY
fi

# --- latency ---------------------------------------------------------------------------------------
want latency && {
  echo '```'
  "$BIN" bench infer --checkpoint "$FULL"
  echo '```'
} > "$OUT/latency"

# --- other benchmarks ------------------------------------------------------------------------------
want benchmarks && {
  echo '```'
  "$BIN" bench unproject
  "$BIN" bench synth
  "$BIN" bench ik
  echo '```'
} > "$OUT/benchmarks"

NAMES=()
for name in $BLOCKS; do want "$name" && NAMES+=("$name"); done
for name in "${NAMES[@]}"; do
  echo "## $name"; cat "$OUT/$name"; echo
done

if [ "$WRITE" = 1 ]; then
  python3 - "$OUT" docs/results.md "${NAMES[@]}" <<'EOF'
import re, sys, pathlib
out, doc = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2])
text = doc.read_text()
for name in sys.argv[3:]:
    block = (out / name).read_text().rstrip("\n")
    pattern = re.compile(r"(<!-- results:%s -->\n).*?(\n?<!-- /results:%s -->)" % (name, name), re.S)
    if not pattern.search(text):
        sys.exit("docs/results.md has no block results:%s" % name)
    text = pattern.sub(lambda m: m.group(1) + block + "\n" + m.group(2).lstrip("\n"), text)
doc.write_text(text)
print("docs/results.md updated")
EOF
fi
