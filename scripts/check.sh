#!/usr/bin/env bash
# The lint gate: formatting, clippy on every target with warnings as errors, and the web build's
# type check. `.ci/run` runs it before the tests.
set -euo pipefail
cd "$(dirname "$0")/.."
echo "== cargo fmt --check"
cargo fmt --all -- --check
echo "== cargo clippy (workspace, all targets, -D warnings)"
cargo clippy --workspace --all-targets -- -D warnings
echo "== cargo check (app for wasm32-unknown-unknown)"
cargo check -p lilac-studio --target wasm32-unknown-unknown
echo "check.sh: all passed"
