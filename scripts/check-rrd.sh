#!/usr/bin/env bash
# Checks a Rerun recording made through the app's own code ("Record to Rerun", the test
# tests/rerun_record.rs) with the `rerun` CLI of exactly the SDK version in Cargo.lock, from PyPI's
# rerun-sdk wheel in a cached venv: `rerun rrd verify FILE` must pass and `rerun rrd print FILE`
# must list the expected entities. `.ci/run` runs it after scripts/test.sh.
#
#   LILAC_RERUN_VENV=...  the venv (default: $HOME/.cache/lilac/rerun-venv; made when missing or of
#                         another version)
#   RRD_OUT=...           where the recording goes (default: $CARGO_TARGET_DIR or target, then
#                         rrd-check/app-recording.rrd); it is kept for a look with `rerun FILE`
set -euo pipefail
cd "$(dirname "$0")/.."

version=$(grep -A1 '^name = "rerun"$' Cargo.lock | sed -n 's/^version = "\(.*\)"/\1/p')
if [ -z "$version" ]; then
  echo "check-rrd.sh: no rerun package in Cargo.lock" >&2
  exit 1
fi
venv=${LILAC_RERUN_VENV:-$HOME/.cache/lilac/rerun-venv}
rerun="$venv/bin/rerun"
if ! "$rerun" --version 2>/dev/null | grep -q "^rerun-cli $version "; then
  echo "== installing rerun-sdk==$version into $venv (once)"
  if ! python3 -c 'import ensurepip, venv' 2>/dev/null; then
    SUDO=""; [ "$(id -u)" = 0 ] || SUDO="sudo"
    export DEBIAN_FRONTEND=noninteractive
    $SUDO apt-get update -qq
    $SUDO apt-get install -y -qq python3-venv >/dev/null
  fi
  rm -rf "$venv"
  python3 -m venv "$venv"
  "$venv/bin/pip" install -q "rerun-sdk==$version"
fi
"$rerun" --version
# No usage data from CI.
"$rerun" analytics disable >/dev/null 2>&1 || true

target=${CARGO_TARGET_DIR:-target}
out=${RRD_OUT:-$target/rrd-check/app-recording.rrd}
mkdir -p "$(dirname "$out")"
out=$(cd "$(dirname "$out")" && pwd)/$(basename "$out")
rm -f "$out"
echo "== recording through the app's code into $out"
# --workspace, as scripts/test.sh: the same features as its build, so nothing is compiled again.
test_name=record_to_rerun_writes_the_episode_the_robot_and_each_edit
if command -v cargo-nextest >/dev/null 2>&1; then
  LILAC_RRD_OUT="$out" cargo nextest run --workspace -E "binary(rerun_record) & test($test_name)"
else
  LILAC_RRD_OUT="$out" cargo test --workspace --test rerun_record -- "$test_name"
fi

echo "== rerun rrd verify"
"$rerun" rrd verify "$out"
echo "== rerun rrd print"
printed=$(mktemp)
headers=$(mktemp)
trap 'rm -f "$printed" "$headers"' EXIT
"$rerun" rrd print "$out" >"$printed"
# One line per chunk: "Chunk(...) with N rows (... B) - /entity/path - data columns: [...]".
grep '^Chunk(' "$printed"
# The chunk headers (-vv: columns, no data) name each chunk's timelines.
"$rerun" rrd print -vv "$out" >"$headers"
# What the recording promises (lilac_core::recording): the camera and its images, the cloud, the
# flow, the end-effector, the robot on the `step` and `plan_time` timelines, the joints, the edits.
missing=0
for entity in \
  /world/camera /world/camera/image /world/camera/depth /world/cloud \
  /world/camera/image/mllm_arrow /world/camera/image/arrow /world/camera/image/tracks \
  /world/camera/image/points /world/tracks3d /world/ee /world/ee_path \
  /world/robot/boxes /world/robot/cylinders /world/robot/links \
  /world/robot_executed/boxes /hsr/joints/arm_lift_joint /hsr/executed/hand_motor_joint \
  /edit/log /edit/instruction /edit/reachable_fraction /world/camera/image/edit/arrow \
  /world/camera/image/edit/tracks /world/camera/image/edit/box /world/edit/ee_path; do
  if ! grep -q -- " - $entity - " "$printed"; then
    echo "missing entity: $entity" >&2
    missing=$((missing + 1))
  fi
done
for timeline in step plan_time edit; do
  if ! grep -q "index_name: $timeline\b" "$headers"; then
    echo "missing timeline: $timeline" >&2
    missing=$((missing + 1))
  fi
done
if [ "$missing" -gt 0 ]; then
  echo "--- rerun rrd print said:" >&2
  head -c 20000 "$printed" >&2
  exit 1
fi
echo "check-rrd.sh: $out verified by rerun $version; all expected entities and timelines present"
