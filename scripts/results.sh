#!/usr/bin/env bash
# Regenerates every table of docs/results.md from scratch: it generates the sets, evaluates the shipped
# models and prints Markdown. With --write it also replaces the generated blocks of docs/results.md
# (between `<!-- results:NAME -->` and `<!-- /results:NAME -->`); the text around them is explanation.
#
#   scripts/results.sh [--write] [--train-ablations] [--only NAME[,NAME...]]
#
# --only runs just the named blocks (flow, pertag, language, trajectory, other-renderer, latency, benchmarks);
# with --write only those blocks of docs/results.md are replaced.
# --train-ablations trains what the tables need and is missing (resumable) into $LILAC_RUNS: the
# default model with training seeds 1 and 2 (the bundled checkpoint is seed 0; the flow tables give
# mean ± std over the three), the w/o VP
# and w/o L_sem checkpoints (seed 0) and the refinement decoders the trajectory table compares with the
# shipped one (trained on the bundled model's flow from trusted arrows only, and both for the
# --free-motion pipeline); without it, rows whose checkpoints are missing are left out (the full
# model's rows then use the bundled checkpoint alone).
# Sets go to $LILAC_DATA (default data/, ignored by git). Timings in the tables are what this run
# measured on the machine that ran it.
set -euo pipefail
cd "$(dirname "$0")/.."
WRITE=0; TRAIN=0; ONLY=""
BLOCKS="flow pertag language trajectory other-renderer latency benchmarks"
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
want_flow() { want flow || want pertag; }
DATA=${LILAC_DATA:-data}
RUNS=${LILAC_RUNS:-runs}
FULL=assets/models/lilac-small.safetensors
if [ -n "${LILAC_BIN:-}" ]; then BIN=$LILAC_BIN; else
  cargo build -q -p lilac-cli
  BIN="${CARGO_TARGET_DIR:-target}/debug/lilac"
fi
OUT=$(mktemp -d)
trap 'rm -rf "$OUT"' EXIT

# The flow model's training set (train 15200 / val 800, no test split). Byte-identical for a seed,
# so regenerating it gives the same episodes. The choices of the flow model (architecture, head,
# epochs, data size, augmentation) were made on the val split of an earlier training set
# (`lilac synth --episodes 8000 --seed 4242 --val-frac 0.1 --test-frac 0`) and on the MuJoCo set's
# val split; docs/results.md lists them.
TRAIN_SEED=16161
FLOW_SET="$DATA/flow-train-$TRAIN_SEED"
if [ "$TRAIN" = 1 ]; then
  [ -f "$FLOW_SET/dataset.json" ] || "$BIN" synth --out "$FLOW_SET" --episodes 16000 --seed $TRAIN_SEED \
    --val-frac 0.05 --test-frac 0 >/dev/null
fi
# The flow tables are measured on a fresh in-domain set (1000 episodes, all in its test split) whose
# seed was used for nothing else: no choice was made by looking at it.
TEST_SEED=90917
TEST_SET="$DATA/flow-test-$TEST_SEED"
{ want_flow || want language; } && { [ -f "$TEST_SET/dataset.json" ] || "$BIN" synth --out "$TEST_SET" --episodes 1000 --seed $TEST_SEED \
  --val-frac 0 --test-frac 1 >/dev/null; }
# The refinement decoder for predicted flow is trained on the flow model's predictions on a set the
# flow model never saw (its own seed; train 1600 / val 200; its test split is unused).
DETOK_SEED=5151
DETOK_SET="$DATA/detok-train-$DETOK_SEED"
[ "$TRAIN" = 1 ] && { [ -f "$DETOK_SET/dataset.json" ] || "$BIN" synth --out "$DETOK_SET" --episodes 2000 --seed $DETOK_SEED >/dev/null; }
# The trajectory figures are measured on a set whose seed was never used for any choice (no
# threshold, no model, no hyper-parameter was looked at on it). Do not tune anything on it.
TRAJ_SEED=73331
TRAJ_SET="$DATA/traj-fresh-$TRAJ_SEED"
want trajectory && { [ -f "$TRAJ_SET/dataset.json" ] || "$BIN" synth --out "$TRAJ_SET" --episodes 2000 --seed $TRAJ_SEED >/dev/null; }

# The default model's recipe. The bundled checkpoint is its training seed 0 (written with --f16, made
# by scripts/bundle-flow-model.sh);
# seeds 1 and 2 are trained into $RUNS for the spread over training seeds.
FLOW_EPOCHS=2
FLOW_ARGS=(--epochs "$FLOW_EPOCHS" --arrow-residual --local-features --arrow-profile smoothstep --trust-input --arrow-anchor --trusted-head
  --photometric-augment)
SEEDS=(1 2)
seed_ckpt() { echo "$RUNS/flow$FLOW_EPOCHS-s$1/lilac-small.safetensors"; }
NOVP="$RUNS/flow$FLOW_EPOCHS-novp/lilac-small.safetensors"
NOSEM="$RUNS/flow$FLOW_EPOCHS-nosem/lilac-small.safetensors"
# The refinement decoders trained on the bundled model's predicted flow, for the pipeline's default first
# stage (planar fits for pushes, drawers and turns; lilac_core::detok::planar). The shipped one
# (assets/models/detok.safetensors, the app's and `lilac trajectory`'s default for predicted flow) was
# trained on the flow from MLLM and trusted arrows: `lilac train-detok --data $DETOK_SET
# --out assets/models/detok.safetensors --flow-model $FULL --flow-prompt mllm --flow-prompt oracle`.
# DETOK_PRED_TRUSTED is trained on the flow from trusted (error-free) arrows only, on a larger set of
# its own seed (train 6400 / val 800 / test 800, unused) for 6000 steps; chosen for the rows with
# oracle arrows on the val split of $DETOK_SET (refined median 22.64 mm against 22.80 mm for the
# shipped one). The decoder trained on ground-truth tracks is assets/models/detok-ground-truth.safetensors.
DETOK_GT=assets/models/detok-ground-truth.safetensors
DETOK_PRED_TRUSTED="$RUNS/flow$FLOW_EPOCHS-detok-oracle/detok.safetensors"
# The same two for the first stage of `lilac trajectory --free-motion` (every motion fitted with six
# degrees of freedom), the comparison rows. For that pipeline the trusted-arrow decoder was chosen on
# the val split of $DETOK_SET, oracle arrows, refined median: 37.30 mm, against 38.87 mm for the same
# trained on $DETOK_SET and 40.39 mm for the mixed decoder (the mixed decoder trained the same way on
# the larger set was worse there, 44.10 mm, and is not used).
DETOK_PRED_FREE="$RUNS/flow$FLOW_EPOCHS-detok-free/detok.safetensors"
DETOK_PRED_TRUSTED_FREE="$RUNS/flow$FLOW_EPOCHS-detok-oracle-free/detok.safetensors"
DETOK_TRUSTED_SEED=5152
DETOK_TRUSTED_SET="$DATA/detok-train-$DETOK_TRUSTED_SEED"
[ "$TRAIN" = 1 ] && { [ -f "$DETOK_TRUSTED_SET/dataset.json" ] || "$BIN" synth --out "$DETOK_TRUSTED_SET" \
  --episodes 8000 --seed $DETOK_TRUSTED_SEED >/dev/null; }
if [ "$TRAIN" = 1 ]; then
  # Each checkpoint's decoding for trusted arrows is then picked on the val split (once; the choice is
  # stored in the checkpoint, and the marker beside it says it was made).
  train_flow() { # out seed [flags...]
    local out=$1 seed=$2; shift 2
    RAYON_NUM_THREADS=1 "$BIN" train --data "$FLOW_SET" --out "$out" --seed "$seed" "${FLOW_ARGS[@]}" "$@"
    [ -f "$out.decode-chosen" ] || { LILAC_BIN=$BIN scripts/choose-trusted-decode.sh "$out" "$DATA/flow-train-4242" &&
      touch "$out.decode-chosen"; }
  }
  for s in "${SEEDS[@]}"; do train_flow "$(seed_ckpt "$s")" "$s"; done
  train_flow "$NOVP" 0 --no-vp
  train_flow "$NOSEM" 0 --no-sem
  [ -f "$DETOK_PRED_FREE" ] || RAYON_NUM_THREADS=1 "$BIN" train-detok --data "$DETOK_SET" \
    --out "$DETOK_PRED_FREE" --flow-model "$FULL" --flow-prompt mllm --flow-prompt oracle --free-motion
  for fm in "" --free-motion; do
    if [ -z "$fm" ]; then trusted=$DETOK_PRED_TRUSTED; else trusted=$DETOK_PRED_TRUSTED_FREE; fi
    [ -f "$trusted" ] || RAYON_NUM_THREADS=1 "$BIN" train-detok --data "$DETOK_TRUSTED_SET" \
      --out "$trusted" --flow-model "$FULL" --flow-prompt oracle --steps 6000 $fm
  done
fi
FULL_CKPTS=("$FULL")
for s in "${SEEDS[@]}"; do
  if [ -f "$(seed_ckpt "$s")" ]; then FULL_CKPTS+=("$(seed_ckpt "$s")"); fi
done
# The single model of the trajectory, other-renderer and latency sections: the bundled checkpoint,
# as the app runs it.
PRIMARY=$FULL

# Every evaluation is kept as JSON under $OUT/eval (NAME.PROMPT.I.json, I = training seed index); the
# tables are built from those files. The evaluations are independent single-threaded processes, so up to
# $LILAC_JOBS (default: the number of cores) run at once; the timed blocks (latency, benchmarks) run
# after all of them, alone.
mkdir -p "$OUT/eval"
JOBS=${LILAC_JOBS:-$(nproc 2>/dev/null || echo 1)}
eval_to() { # out-file, then `lilac eval` arguments; runs in the background, at most $JOBS at a time
  local out=$1; shift
  while [ "$(jobs -rp | wc -l)" -ge "$JOBS" ]; do wait -n || true; done
  { "$BIN" eval "$@" --json > "$out.part" && mv "$out.part" "$out"; } || touch "$OUT/failed" &
}
sync_evals() { # waits for the background evaluations; stops the script if one failed
  wait
  [ ! -e "$OUT/failed" ] || { echo "results.sh: an evaluation failed (its error is above)" >&2; exit 1; }
}
# The arrow triage (lilac_core::triage) with the thresholds chosen on val for the bundled checkpoint
# (scripts/choose-triage.sh CKPT data/flow-train-4242, stored as TriageConfig::CHOSEN).
TRIAGE=chosen
ev() { # name prompt mode(plain/grey/triage/bycat/bycat-triage) model...
  local name=$1 prompt=$2 mode=$3; shift 3
  local i=0 extra=()
  case $mode in
    grey) extra=(--grey-images) ;;
    triage) extra=(--triage "$TRIAGE") ;;
    bycat) extra=(--by visual_prompt_error) ;;
    bycat-triage) extra=(--by visual_prompt_error --triage "$TRIAGE") ;;
    snap) extra=(--snap-start) ;;
    snap-triage) extra=(--snap-start --triage "$TRIAGE") ;;
    bycat-snap-triage) extra=(--by visual_prompt_error --snap-start --triage "$TRIAGE") ;;
    swap) extra=(--swap-words left,right) ;;
    triage-swap) extra=(--triage "$TRIAGE" --swap-words left,right) ;;
  esac
  for model in "$@"; do
    eval_to "$OUT/eval/$name.$prompt.$i.json" --data "$TEST_SET" --split test --model "$model" \
      --prompt "$prompt" ${extra[@]+"${extra[@]}"}
    i=$((i + 1))
  done
}
want_flow && for prompt in mllm oracle; do
  ev zero "$prompt" plain baseline:zero
  ev arrow "$prompt" plain baseline:arrow
  ev eased "$prompt" plain baseline:arrow-eased
  if [ -f "$NOVP" ]; then ev novp "$prompt" plain "$NOVP"; fi
  if [ -f "$NOSEM" ]; then ev nosem "$prompt" plain "$NOSEM"; fi
  ev full "$prompt" plain "${FULL_CKPTS[@]}"
  ev grey "$prompt" grey "${FULL_CKPTS[@]}"
done
want_flow && {
  ev triaged mllm triage "${FULL_CKPTS[@]}"
  ev arrowtriaged mllm triage baseline:arrow
  ev arrowcat mllm bycat baseline:arrow
  ev fullcat mllm bycat "${FULL_CKPTS[@]}"
  ev triagedcat mllm bycat-triage "${FULL_CKPTS[@]}"
  ev arrowsnap mllm snap baseline:arrow
  ev snaptriaged mllm snap-triage "${FULL_CKPTS[@]}"
  ev snaptriagedcat mllm bycat-snap-triage "${FULL_CKPTS[@]}"
}

# The language-reliance ablation: "left" and "right" swapped in every instruction (`--swap-words`).
want language && {
  ev nonefull none plain "${FULL_CKPTS[@]}"
  ev nonefullswap none swap "${FULL_CKPTS[@]}"
  if [ -f "$NOVP" ]; then ev nonenovp none plain "$NOVP"; ev nonenovpswap none swap "$NOVP"; fi
  ev fullswap mllm swap "${FULL_CKPTS[@]}"
  ev triagedswap mllm triage-swap "${FULL_CKPTS[@]}"
  want_flow || { ev full mllm plain "${FULL_CKPTS[@]}"; ev triaged mllm triage "${FULL_CKPTS[@]}"; }
}

sync_evals

# --- flow table ---------------------------------------------------------------------------------
want flow && python3 - "$OUT/eval" "${#FULL_CKPTS[@]}" > "$OUT/flow" <<'PY'
import glob, json, statistics, sys
d, seeds = sys.argv[1], int(sys.argv[2])
def runs(name, prompt):
    return [json.load(open(f)) for f in sorted(glob.glob("%s/%s.%s.*.json" % (d, name, prompt)))]
def cell(vals, fmt):
    if len(vals) > 1:
        return (fmt + " ± " + fmt) % (statistics.mean(vals), statistics.stdev(vals))
    return fmt % vals[0]
full = "%d training seeds, mean ± std" % seeds if seeds > 1 else "1 training seed"
rows = [("zero (points stay put)", "zero"), ("arrow baseline", "arrow"), ("arrow baseline + arrow triage", "arrowtriaged"),
        ("arrow baseline, rest-to-rest timing", "eased"), ("LILAC w/o VP (1 training seed)", "novp"), ("LILAC w/o L_sem (1 training seed)", "nosem"),
        ("LILAC (full, %s)" % full, "full"), ("LILAC (full, %s), grey images" % full, "grey"),
        ("LILAC (full, %s) + arrow triage" % full, "triaged"),
        ("arrow baseline, starts snapped to the points", "arrowsnap"),
        ("LILAC (full, %s) + starts snapped + arrow triage" % full, "snaptriaged")]
print("| method | prompt | ADE↓ [px] | AUC↑ | P@5↑ [%] | P@10↑ [%] | P@20↑ [%] | points |")
print("|---|---|---|---|---|---|---|---|")
for label, name in rows:
    for prompt in ["mllm", "oracle"]:
        rs = runs(name, prompt)
        if not rs:
            continue
        o = [r["overall"] for r in rs]
        cells = [label, prompt, cell([x["ade_px"] for x in o], "%.2f"), cell([x["auc"] for x in o], "%.3f")]
        cells += [cell([100 * x[k] for x in o], "%.1f") for k in ["p_at_5", "p_at_10", "p_at_20"]]
        cells.append(str(o[0]["points"]))
        print("| " + " | ".join(cells) + " |")
for label, name in rows[4:6]:
    if not runs(name, "mllm"):
        print("(%s row: run with --train-ablations)" % label, file=sys.stderr)
PY

# --- per task tag ---------------------------------------------------------------------------------
want pertag && python3 - "$OUT/eval" > "$OUT/pertag" <<'PY'
import glob, json, statistics, sys
d = sys.argv[1]
def runs(name, prompt):
    return [json.load(open(f)) for f in sorted(glob.glob("%s/%s.%s.*.json" % (d, name, prompt)))]
def cell(rs, tag):
    vals = [(r["overall"] if tag == "all" else r["per_tag"][tag])["ade_px"] for r in rs]
    if len(vals) > 1:
        return "%.2f ± %.2f" % (statistics.mean(vals), statistics.stdev(vals))
    return "%.2f" % vals[0]
cols = [("arrow", "oracle"), ("eased", "oracle"), ("full", "oracle"), ("grey", "oracle"), ("arrow", "mllm"),
        ("full", "mllm"), ("triaged", "mllm"), ("snaptriaged", "mllm")]
rs = {c: runs(*c) for c in cols}
first = rs[("arrow", "oracle")][0]
print("| task tag | episodes | arrow baseline, oracle arrow | arrow baseline (rest to rest), oracle arrow | LILAC, oracle arrow | LILAC, oracle arrow, grey images | arrow baseline, MLLM arrow | LILAC, MLLM arrow | LILAC + arrow triage, MLLM arrow | LILAC + starts snapped + arrow triage, MLLM arrow |")
print("|---|---|---|---|---|---|---|---|---|---|")
for tag in ["all"] + sorted(first["per_tag"]):
    n = (first["overall"] if tag == "all" else first["per_tag"][tag])["episodes"]
    print("| %s | %d | " % (tag, n) + " | ".join(cell(rs[c], tag) for c in cols) + " |")
print()
# The same MLLM arrows sliced by the error category the simulated MLLM recorded (the paper's six and ok).
cols = [("arrowcat", "mllm"), ("fullcat", "mllm"), ("triagedcat", "mllm"), ("snaptriagedcat", "mllm")]
rs = {c: runs(*c) for c in cols}
first = rs[("arrowcat", "mllm")][0]
print("| MLLM arrow's category | episodes | arrow baseline | LILAC | LILAC + arrow triage | LILAC + starts snapped + arrow triage |")
print("|---|---|---|---|---|---|")
for tag in ["all"] + sorted(first["per_tag"]):
    n = (first["overall"] if tag == "all" else first["per_tag"][tag])["episodes"]
    print("| %s | %d | " % (tag, n) + " | ".join(cell(rs[c], tag) for c in cols) + " |")
PY

# --- language table ---------------------------------------------------------------------------
want language && python3 - "$OUT/eval" > "$OUT/language" <<'PY'
import glob, json, statistics, sys
d = sys.argv[1]
def runs(name, prompt):
    return [json.load(open(f)) for f in sorted(glob.glob("%s/%s.%s.*.json" % (d, name, prompt)))]
def cell(rs, tag):
    vals = [(r["overall"] if tag == "all" else r["per_tag"][tag])["ade_px"] for r in rs]
    if len(vals) > 1:
        return "%.2f ± %.2f" % (statistics.mean(vals), statistics.stdev(vals))
    return "%.2f" % vals[0]
cols = [("LILAC, no arrow", "nonefull", "none"), ("LILAC, no arrow, left/right swapped", "nonefullswap", "none"),
        ("LILAC w/o VP", "nonenovp", "none"), ("LILAC w/o VP, left/right swapped", "nonenovpswap", "none"),
        ("LILAC, MLLM arrow", "full", "mllm"), ("LILAC, MLLM arrow, left/right swapped", "fullswap", "mllm"),
        ("LILAC + arrow triage, MLLM arrow", "triaged", "mllm"),
        ("LILAC + arrow triage, MLLM arrow, left/right swapped", "triagedswap", "mllm")]
cols = [(label, runs(name, prompt)) for label, name, prompt in cols]
cols = [(label, rs) for label, rs in cols if rs]
first = cols[0][1][0]
print("| task tag | episodes | " + " | ".join(label for label, _ in cols) + " |")
print("|---|---|" + "---|" * len(cols))
for tag in ["all", "push_left", "push_right"]:
    n = (first["overall"] if tag == "all" else first["per_tag"][tag])["episodes"]
    print("| %s | %d | " % (tag, n) + " | ".join(cell(rs, tag) for _, rs in cols) + " |")
PY

# --- trajectory table (fresh seed) -----------------------------------------------------------------
traj_row() { # label, then extra args; with TRAJ_KEY=K the JSON is also kept as $OUT/traj.K.json
  local label=$1; shift
  "$BIN" trajectory --data "$TRAJ_SET" --split test --summary --json "$@" \
    | tee "$OUT/traj.${TRAJ_KEY:-last}.json" | python3 -c '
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
  traj_row "ground truth, every motion fitted in 6-DoF (--free-motion)" --free-motion
  traj_row "bundled flow model, MLLM arrows" --flow-model "$PRIMARY" --prompt mllm
  traj_row "bundled flow model, oracle arrows" --flow-model "$PRIMARY" --prompt oracle
  traj_row "bundled flow model, MLLM arrows + arrow triage" --flow-model "$PRIMARY" --prompt mllm --triage "$TRIAGE"
  TRAJ_KEY=mllm traj_row "bundled flow model, MLLM arrows + starts snapped + arrow triage" \
    --flow-model "$PRIMARY" --prompt mllm --snap-start --triage "$TRIAGE"
  if [ -f "$DETOK_PRED_TRUSTED" ]; then
    TRAJ_KEY=oracle traj_row "bundled flow model, oracle arrows, refinement trained on predicted flow from trusted arrows" \
      --flow-model "$PRIMARY" --prompt oracle --checkpoint "$DETOK_PRED_TRUSTED"
  else
    echo "(the row with the refinement trained on the flow from trusted arrows: run with --train-ablations)" >&2
  fi
  traj_row "bundled flow model, MLLM arrows, refinement trained on ground-truth tracks" \
    --flow-model "$PRIMARY" --prompt mllm --checkpoint "$DETOK_GT"
  traj_row "bundled flow model, oracle arrows, refinement trained on ground-truth tracks" \
    --flow-model "$PRIMARY" --prompt oracle --checkpoint "$DETOK_GT"
  if [ -f "$DETOK_PRED_TRUSTED" ] && [ -f "$DETOK_PRED_FREE" ] && [ -f "$DETOK_PRED_TRUSTED_FREE" ]; then
    TRAJ_KEY=oracle-free traj_row "every motion fitted in 6-DoF (--free-motion): bundled flow model, oracle arrows, refinement trained on predicted flow from trusted arrows" \
      --free-motion --flow-model "$PRIMARY" --prompt oracle --checkpoint "$DETOK_PRED_TRUSTED_FREE"
    TRAJ_KEY=mllm-free traj_row "every motion fitted in 6-DoF (--free-motion): bundled flow model, MLLM arrows + starts snapped + arrow triage, refinement trained on predicted flow" \
      --free-motion --flow-model "$PRIMARY" --prompt mllm --snap-start --triage "$TRIAGE" --checkpoint "$DETOK_PRED_FREE"
  fi
  echo
  echo "Over the flow model's training seeds (${#FULL_CKPTS[@]}; the decoders are the same, trained on the bundled model's flow), refined median [mm], mean ± std (per seed):"
  echo
  echo "| tracks | refined, mean ± std | per seed |"
  echo "|---|---|---|"
  seed_row() { # label, then extra args
    local label=$1; shift
    local vals=()
    for ck in "${FULL_CKPTS[@]}"; do
      vals+=("$("$BIN" trajectory --data "$TRAJ_SET" --split test --summary --json --flow-model "$ck" "$@" \
        | python3 -c 'import json, sys; print("%.2f" % json.load(sys.stdin)["refined"]["median_translation_mm"])')")
    done
    python3 -c 'import statistics as st, sys
v = [float(x) for x in sys.argv[2:]]
sd = st.stdev(v) if len(v) > 1 else 0.0
print("| %s | %.2f ± %.2f | %s |" % (sys.argv[1], st.mean(v), sd, ", ".join("%.2f" % x for x in v)))' "$label" "${vals[@]}"
  }
  if [ -f "$DETOK_PRED_TRUSTED" ]; then
    seed_row "oracle arrows, refinement trained on predicted flow from trusted arrows" --prompt oracle --checkpoint "$DETOK_PRED_TRUSTED"
  else
    seed_row "oracle arrows, shipped refinement (trained on predicted flow from MLLM and trusted arrows)" --prompt oracle
  fi
  seed_row "MLLM arrows + arrow triage" --prompt mllm --triage "$TRIAGE"
  seed_row "MLLM arrows + starts snapped + arrow triage" --prompt mllm --snap-start --triage "$TRIAGE"
  if [ -f "$DETOK_PRED_TRUSTED" ] && [ -f "$DETOK_PRED_FREE" ] && [ -f "$DETOK_PRED_TRUSTED_FREE" ]; then
    echo
    echo "Per task, refined median [mm] (coarse where the pipeline does not refine), the four rows with and without the planar fits:"
    echo
    python3 - "$OUT" <<'PY'
import json, sys
out = sys.argv[1]
cols = [("oracle-free", "oracle, 6-DoF fits"), ("oracle", "oracle, planar fits"),
        ("mllm-free", "MLLM snapped + triaged, 6-DoF fits"), ("mllm", "MLLM snapped + triaged, planar fits")]
rs = {k: json.load(open("%s/traj.%s.json" % (out, k))) for k, _ in cols}
print("| task | episodes | " + " | ".join(name for _, name in cols) + " |")
print("|---|---|" + "---|" * len(cols))
def best(t):
    s = t.get("refined") or t["coarse"]
    return "%.2f" % s["median_translation_mm"]
tasks = [t["task"] for t in rs["oracle"]["per_task"]]
for task in tasks:
    cells = []
    for k, _ in cols:
        t = next(x for x in rs[k]["per_task"] if x["task"] == task)
        cells.append(best(t))
    n = next(x for x in rs["oracle"]["per_task"] if x["task"] == task)["episodes"]
    print("| %s | %d | " % (task, n) + " | ".join(cells) + " |")
PY
  fi
} > "$OUT/trajectory"

# --- other renderer (MuJoCo) -----------------------------------------------------------------------
# A set rendered by MuJoCo instead of the project's raycaster (scripts/mujoco-set.sh; val seed 24601,
# test seed 61379, each used for nothing else). Only its test split is reported; nothing was chosen on it.
# Building it needs Python 3 and a headless OpenGL (EGL or OSMesa); the first run installs MuJoCo.
MJ_SET="$DATA/mujoco-v1"
if want other-renderer; then
[ -f "$MJ_SET/dataset.json" ] || scripts/mujoco-set.sh "$MJ_SET" >/dev/null
eval_to "$OUT/mj-zero.json" --data "$MJ_SET" --split test --model baseline:zero --prompt oracle
eval_to "$OUT/mj-arrow.json" --data "$MJ_SET" --split test --model baseline:arrow --prompt oracle
eval_to "$OUT/mj-eased.json" --data "$MJ_SET" --split test --model baseline:arrow-eased --prompt oracle
eval_to "$OUT/mj-model.json" --data "$MJ_SET" --split test --model "$PRIMARY" --prompt oracle
# Every training seed of the full model (the bundled one is seed 0), for the mean ± std row.
i=0
for model in "${FULL_CKPTS[@]}"; do
  eval_to "$OUT/mj-seed.$i.json" --data "$MJ_SET" --split test --model "$model" --prompt oracle
  i=$((i + 1))
done
sync_evals
python3 - "$OUT" > "$OUT/other-renderer" <<'PY'
import json, statistics, sys, pathlib
out = pathlib.Path(sys.argv[1])
rows = [("zero (points stay put)", "zero"), ("arrow baseline", "arrow"),
        ("arrow baseline, rest-to-rest timing", "eased"), ("LILAC (full, bundled)", "model")]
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
seeds = [json.loads(f.read_text())["overall"] for f in sorted(out.glob("mj-seed.*.json"))]
if len(seeds) > 1:
    def ms(key, scale=1.0, fmt="%.2f"):
        v = [scale * o[key] for o in seeds]
        return (fmt + " ± " + fmt) % (statistics.mean(v), statistics.stdev(v))
    ratio = [o["ade_px"] / arrow["overall"]["ade_px"] for o in seeds]
    cells = ["LILAC (full, %d training seeds, mean ± std)" % len(seeds), "oracle", ms("ade_px"),
             "%.2f ± %.2f" % (statistics.mean(ratio), statistics.stdev(ratio)), ms("auc", fmt="%.3f"),
             ms("p_at_5", 100, "%.1f"), ms("p_at_10", 100, "%.1f"), ms("p_at_20", 100, "%.1f"),
             str(seeds[0]["points"])]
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
  "$BIN" bench infer --checkpoint "$PRIMARY"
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
