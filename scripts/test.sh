#!/usr/bin/env bash
# The project's test command (the README's "run the tests"). One cargo build for tests and binaries.
set -euo pipefail
cd "$(dirname "$0")/.."
export LILAC_MINILM_DIR=${LILAC_MINILM_DIR:-$HOME/.cache/lilac/minilm}
if command -v cargo-nextest >/dev/null 2>&1; then
  cargo nextest run --workspace --no-fail-fast
else
  cargo test --workspace --no-fail-fast
fi
