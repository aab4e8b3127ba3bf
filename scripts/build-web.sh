#!/usr/bin/env bash
# Builds the web version (WebGPU, with WebGL2 fallback) into web/dist: serve that folder with any static
# server, e.g. `python3 -m http.server -d web/dist 8080`, and open http://localhost:8080.
set -euo pipefail
cd "$(dirname "$0")/.."
rustup target add wasm32-unknown-unknown >/dev/null 2>&1 || true
version=$(grep -A1 '^name = "wasm-bindgen"$' Cargo.lock | sed -n 's/^version = "\(.*\)"/\1/p')
if ! wasm-bindgen --version 2>/dev/null | grep -q "$version"; then
  echo "installing wasm-bindgen-cli $version (once)"
  cargo install wasm-bindgen-cli --version "$version"
fi
profile=${PROFILE:-release}
flag=$([ "$profile" = release ] && echo --release || echo "")
cargo build -p lilac-studio --bin lilac-studio --target wasm32-unknown-unknown $flag
target=${CARGO_TARGET_DIR:-target}
mkdir -p web/dist
wasm-bindgen --target web --no-typescript --out-dir web/dist \
  "$target/wasm32-unknown-unknown/$( [ "$profile" = release ] && echo release || echo debug )/lilac-studio.wasm"
cp web/index.html web/dist/
echo "built web/dist (serve it with: python3 -m http.server -d web/dist 8080)"
