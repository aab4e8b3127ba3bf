#!/usr/bin/env bash
# Property-based fuzzing of every parser (tests/fuzz.rs): LILAC_FUZZ_CASES inputs per parser
# (default here 1,000,000), each under a 1 s hang limit, the whole run under a virtual-memory cap
# (LILAC_FUZZ_MEM_KB, default 4 GiB). Failing inputs are written to LILAC_FUZZ_OUT (default
# target/fuzz). Usage: scripts/fuzz.sh [parser ...]   (default: all; names as in tests/fuzz.rs,
# e.g. episode_json tfrecord). CI runs the same binary with its default of 10,000 per parser.
set -euo pipefail
cd "$(dirname "$0")/.."

export LILAC_FUZZ_CASES="${LILAC_FUZZ_CASES:-1000000}"
export LILAC_FUZZ_HANG_MS="${LILAC_FUZZ_HANG_MS:-1000}"
TARGET="${CARGO_TARGET_DIR:-target}"
export LILAC_FUZZ_OUT="${LILAC_FUZZ_OUT:-$TARGET/fuzz}"
MEM_KB="${LILAC_FUZZ_MEM_KB:-4194304}"
mkdir -p "$LILAC_FUZZ_OUT"

PARSERS=("$@")
if [ ${#PARSERS[@]} -eq 0 ]; then
  PARSERS=(episode_json dataset_json session_json depth_png depth_pgm intrinsics flow_json
    tfrecord protobuf_example checkpoint_header checkpoint_configs)
fi

# Build first (outside the memory cap: the compiler needs more than the parsers may use).
cargo test -p lilac-core --test fuzz --no-run --quiet
BIN="$(cargo test -p lilac-core --test fuzz --no-run --message-format=json 2>/dev/null |
  python3 -c 'import json,sys
for l in sys.stdin:
    m = json.loads(l)
    if m.get("reason") == "compiler-artifact" and m.get("executable") and m["target"]["name"] == "fuzz":
        print(m["executable"])' | tail -n 1)"

status=0
for p in "${PARSERS[@]}"; do
  start=$(date +%s)
  log="$LILAC_FUZZ_OUT/$p.log"
  set +e
  (ulimit -v "$MEM_KB"; "$BIN" --exact "fuzz_$p" --nocapture --test-threads 1) >"$log" 2>&1
  rc=$?
  set -e
  grep -oE "fuzz [a-z_]+: [0-9]+ inputs.*|panicked.*|.*saved to.*|memory allocation.*" "$log" || true
  [ "$rc" = 0 ] || { status=1; echo "fuzz.sh: $p FAILED (exit $rc), log in $log"; }
  echo "fuzz.sh: $p finished in $(( $(date +%s) - start )) s"
done
exit $status
