#!/usr/bin/env bash
# The `lilac prompt` benchmarks against the in-repo test server (`lilac mllm-serve`), printing the
# figures:
#   1. 1,000 episodes, 20 % injected faults (every kind), 200 ms per answer, concurrency 8; the run
#      is killed with SIGKILL halfway and run again: every episode must end with an arrow or a
#      category, and the server must have answered no episode twice;
#   2. throughput at concurrency 8 against a server taking 200 ms per answer, no faults;
#   3. a fully cached rerun of the same set.
# Usage: scripts/bench-prompt.sh [EPISODES] [LILAC_BIN]   (default 1000, the debug build)
set -euo pipefail
cd "$(dirname "$0")/.."
N="${1:-1000}"
BIN="${2:-}"
if [ -z "$BIN" ]; then
  cargo build -q -p lilac-cli
  BIN="${CARGO_TARGET_DIR:-target}/debug/lilac"
fi
WORK="$(mktemp -d)"
SERVER_PID=""
PROMPT_PID=""
cleanup() {
  [ -n "$PROMPT_PID" ] && kill "$PROMPT_PID" 2>/dev/null || true
  [ -n "$SERVER_PID" ] && kill "$SERVER_PID" 2>/dev/null || true
  rm -rf "$WORK"
}
trap cleanup EXIT

serve() { # serve SET FAULTS → sets SERVER_PID and URL
  "$BIN" mllm-serve --data "$1" --latency-ms 200 --faults "$2" > "$WORK/server.log" 2>&1 &
  SERVER_PID=$!
  for _ in $(seq 1 200); do
    URL="$(sed -n 's/^serving .* at \(http[^ ]*\) .*/\1/p' "$WORK/server.log")"
    [ -n "$URL" ] && break
    sleep 0.1
  done
  [ -n "$URL" ] || { echo "server did not start"; cat "$WORK/server.log"; exit 1; }
  STATS="${URL%/v1/chat/completions}/stats"
}
stop_server() { kill "$SERVER_PID" 2>/dev/null || true; wait "$SERVER_PID" 2>/dev/null || true; SERVER_PID=""; }
config() { # config URL
  cat > "$WORK/lilac.toml" <<TOML
[endpoints.bench]
url = "$1"
model = "bench-model"
timeout_ms = 1500
retries = 6
concurrency = 8
TOML
}
prompt() { # prompt SET CACHE → JSON summary on stdout
  "$BIN" prompt --data "$1" --endpoint bench --config "$WORK/lilac.toml" --cache-dir "$2" \
    --concurrency 8 --all --overwrite --json
}
finished() { # finished SET → episodes answered by bench-model (an arrow or a category)
  grep -l '"mllm_answer_source": "bench-model/arrow-v1"' "$1"/episodes/*/episode.json | wc -l
}

echo "== generating $N episodes"
"$BIN" synth --out "$WORK/set" --episodes "$N" --seed 7272 > /dev/null
cp -r "$WORK/set" "$WORK/set2"

echo "== 1. $N episodes, 20 % faults, killed halfway and rerun"
serve "$WORK/set" "rate:0.2,seed:1,slow_ms:3000,retry_after:1"
config "$URL"
"$BIN" prompt --data "$WORK/set" --endpoint bench --config "$WORK/lilac.toml" \
  --cache-dir "$WORK/cache" --concurrency 8 --all --overwrite --json > "$WORK/first.json" 2>/dev/null &
PROMPT_PID=$!
while kill -0 "$PROMPT_PID" 2>/dev/null; do
  answered="$(curl -s "$STATS" | jq .distinct_answered)"
  if [ "${answered:-0}" -ge $((N / 2)) ]; then
    kill -9 "$PROMPT_PID"
    break
  fi
  sleep 0.2
done
wait "$PROMPT_PID" 2>/dev/null || true
PROMPT_PID=""
before="$(curl -s "$STATS")"
echo "killed (SIGKILL) with $(finished "$WORK/set") episodes written; server: $before"
rerun="$(prompt "$WORK/set" "$WORK/cache" 2>/dev/null)"
after="$(curl -s "$STATS")"
# A second pass only for episodes whose every retry failed (they are left unchanged).
failed="$(echo "$rerun" | jq '[.failed[]] | add // 0')"
if [ "$failed" -gt 0 ]; then
  prompt "$WORK/set" "$WORK/cache" > /dev/null 2>&1
  after="$(curl -s "$STATS")"
fi
stop_server
echo "rerun: $rerun"
echo "server after the rerun: $after"
echo "episodes with an arrow or a category: $(finished "$WORK/set") / $N"
echo "episodes answered twice by the server: $(echo "$after" | jq .repeated_answers)"
echo "answers the rerun took from the cache: $(echo "$rerun" | jq .cached)"

echo "== 2. throughput: concurrency 8, 200 ms per answer, no faults"
serve "$WORK/set2" ""
config "$URL"
cold="$(prompt "$WORK/set2" "$WORK/cache2" 2>/dev/null)"
stop_server
echo "$cold" | jq -r '"\(.episodes) episodes in \(.seconds | . * 100 | round / 100) s: \(.episodes / .seconds | . * 10 | round / 10) episodes/s (answered \(.answered), cached \(.cached))"'

echo "== 3. fully cached rerun (server stopped)"
warm="$(prompt "$WORK/set2" "$WORK/cache2" 2>/dev/null)"
echo "$warm" | jq -r '"\(.episodes) episodes in \(.seconds | . * 1000 | round / 1000) s: \(.episodes / .seconds | round) episodes/s (answered \(.answered), cached \(.cached), failed \([.failed[]] | add // 0))"'
