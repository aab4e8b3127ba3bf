#!/usr/bin/env bash
# Writes the other-renderer evaluation set: Robot Flow v1 episodes rendered by MuJoCo (from PyPI), with
# tracks from segmentation and depth (method: the header of scripts/render-mujoco.py, docs/other-renderer.md).
#
#   scripts/mujoco-set.sh OUT_DIR [--episodes N] [--seed S]
#
# Splits val and test only: 2/5 of N val, the rest test (default N = 500: val 200, test 300).
# Default seeds: val 24601, test 61379, each used for nothing else. The test split is for the final
# report only; never look at it for any choice. --seed S renders another set instead (val seed S,
# test seed S + 1).
#
# The first run creates a virtual environment in ${LILAC_MUJOCO_VENV:-~/.cache/lilac/mujoco-venv}
# with the pinned packages of scripts/mujoco-requirements.txt. Rendering is headless: MUJOCO_GL=egl
# (Debian/Ubuntu: apt-get install libegl1 libgl1 libgles2) or MUJOCO_GL=osmesa (apt-get install
# libosmesa6); without MUJOCO_GL set the script tries egl, then osmesa.
set -euo pipefail
cd "$(dirname "$0")/.."
usage() { echo "usage: scripts/mujoco-set.sh OUT_DIR [--episodes N] [--seed S]" >&2; exit 2; }
[ $# -ge 1 ] || usage
OUT_DIR=$1; shift
case "$OUT_DIR" in -*) usage ;; esac
EPISODES=500; SEED=""
while [ $# -gt 0 ]; do
  case "$1" in
    --episodes) [ $# -ge 2 ] || usage; EPISODES=$2; shift 2 ;;
    --seed) [ $# -ge 2 ] || usage; SEED=$2; shift 2 ;;
    *) usage ;;
  esac
done
[[ "$EPISODES" =~ ^[0-9]+$ ]] && [ "$EPISODES" -ge 2 ] || { echo "--episodes must be an integer >= 2" >&2; exit 2; }
SEED_ARGS=()
if [ -n "$SEED" ]; then
  [[ "$SEED" =~ ^[0-9]+$ ]] || { echo "--seed must be a non-negative integer" >&2; exit 2; }
  SEED_ARGS=(--val-seed "$SEED" --test-seed "$((SEED + 1))")
fi
VAL=$((EPISODES * 2 / 5)); TEST=$((EPISODES - VAL))

VENV=${LILAC_MUJOCO_VENV:-$HOME/.cache/lilac/mujoco-venv}
REQ=scripts/mujoco-requirements.txt
if [ ! -x "$VENV/bin/python" ]; then
  echo "creating $VENV" >&2
  python3 -m venv "$VENV" || { echo "python3 -m venv failed (Debian/Ubuntu: apt-get install python3-venv)" >&2; exit 1; }
fi
# Install (or re-pin) only when the requirements changed since the last install.
if ! cmp -s "$REQ" "$VENV/.lilac-requirements" 2>/dev/null; then
  "$VENV/bin/pip" install -q --disable-pip-version-check -r "$REQ"
  cp "$REQ" "$VENV/.lilac-requirements"
fi

probe() {
  MUJOCO_GL=$1 "$VENV/bin/python" - <<'PY' >/dev/null 2>&1
import mujoco
m = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom type='sphere' size='.1'/></worldbody></mujoco>")
r = mujoco.Renderer(m, 16, 16)
r.update_scene(mujoco.MjData(m))
r.render()
r.close()
PY
}
if [ -z "${MUJOCO_GL:-}" ]; then
  for gl in egl osmesa; do
    if probe "$gl"; then export MUJOCO_GL=$gl; break; fi
  done
  if [ -z "${MUJOCO_GL:-}" ]; then
    cat >&2 <<'MSG'
MuJoCo cannot render headless here: neither EGL nor OSMesa works.
Install one of them (mesa's software drivers need no GPU), then rerun:
  apt-get install -y libegl1 libgl1 libgles2     # MUJOCO_GL=egl
  apt-get install -y libosmesa6                  # MUJOCO_GL=osmesa
MSG
    exit 1
  fi
fi
# The camera model must agree with MuJoCo's render before any track is written.
"$VENV/bin/python" scripts/render-mujoco.py --check-camera >&2 || { echo "camera check failed; no set written" >&2; exit 1; }
echo "rendering with MUJOCO_GL=$MUJOCO_GL: val $VAL, test $TEST episodes into $OUT_DIR" >&2
exec "$VENV/bin/python" scripts/render-mujoco.py --out "$OUT_DIR" --val "$VAL" --test "$TEST" "${SEED_ARGS[@]}"
