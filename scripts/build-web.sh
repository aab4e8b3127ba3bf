#!/usr/bin/env bash
# Builds the web version (WebGPU, with WebGL2 fallback) into web/dist: Cargo's `web-release` profile
# (Cargo.toml: size-optimised, LTO, the model's crates at opt-level 3), wasm-opt'ed, with a .br and a
# .gz beside each file. Serve it with scripts/serve-web.py (sends the compressed files with
# the right Content-Encoding) and open http://127.0.0.1:8080 (?kiosk for the demo booth).
#
#   PROFILE=debug    a debug build (no wasm-opt); PROFILE=release: Cargo's native release profile
#   SIMD=0           without wasm SIMD (simd128 is on in .cargo/config.toml), in its own target dir
#   WASM_OPT=-Oz     wasm-opt's optimisation flag (-Oz default, for the booth's 8 MB download; WASM_OPT=0 skips wasm-opt)
#   WASM_OPT_BIN=... the wasm-opt to use (default: wasm-opt on PATH)
#   BROTLI_Q=11      brotli quality (11 default; 9 is several times faster, the wasm about 8 % larger)
#   MODELS=fetch     the flow checkpoint as a separate file, models/lilac-small.HASH.planes, that the
#                    app downloads when it starts (default; app/src/web_models.rs: the first frame
#                    comes sooner); MODELS=embed links it into the wasm instead
#
# Needs wasm-bindgen-cli of the version in Cargo.lock (installed once by this script), brotli (or
# python3's brotli module) and, for the optimisation, binaryen's wasm-opt version 111 or newer (on
# PATH, or npm's `binaryen` pinned in web/test/package.json, used when `cd web/test && npm ci` has
# installed it; version 132 is the one checked in a browser): version 108 (Debian 12's package) writes a
# module whose externref table (reference types, which rustc enables for wasm32) the browser rejects
# at start ("WebAssembly.Table.set(): Argument 1 is invalid for table"), so older ones are skipped.
set -euo pipefail
cd "$(dirname "$0")/.."
start_s=$(date +%s)
rustup target add wasm32-unknown-unknown >/dev/null 2>&1 || true
version=$(grep -A1 '^name = "wasm-bindgen"$' Cargo.lock | sed -n 's/^version = "\(.*\)"/\1/p')
if ! wasm-bindgen --version 2>/dev/null | grep -q "$version"; then
  echo "installing wasm-bindgen-cli $version (once)"
  cargo install wasm-bindgen-cli --version "$version"
fi
profile=${PROFILE:-web-release}
case "$profile" in
  debug) flag="" out=debug ;;
  *) flag="--profile $profile" out=$profile ;;
esac
target=${CARGO_TARGET_DIR:-target}
if [ "${SIMD:-1}" = 0 ]; then
  # Overrides .cargo/config.toml's rustflags for wasm32 (keeps the getrandom backend, drops simd128).
  export CARGO_TARGET_WASM32_UNKNOWN_UNKNOWN_RUSTFLAGS='--cfg getrandom_backend="wasm_js"'
  target="$target/no-simd128"
fi
model_url=""
case "${MODELS:-fetch}" in
  fetch)
    # Named by its content hash (scripts/byte-planes.py); the name is baked into the wasm.
    staged="$target/web-models"
    model_file=$(python3 scripts/byte-planes.py assets/models/lilac-small.safetensors --planes 2 --out-dir "$staged")
    model_url="models/$model_file" ;;
  embed) ;;
  *) echo "MODELS must be fetch or embed, not '$MODELS'" >&2; exit 2 ;;
esac
cargo_start_s=$(date +%s)
# shellcheck disable=SC2086
LILAC_FLOW_MODEL_URL="$model_url" CARGO_TARGET_DIR="$target" cargo build -p lilac-studio --bin lilac-studio --target wasm32-unknown-unknown $flag
echo "cargo build ($profile): $(( $(date +%s) - cargo_start_s )) s"
rm -rf web/dist
mkdir -p web/dist
wasm-bindgen --target web --no-typescript --out-dir web/dist \
  "$target/wasm32-unknown-unknown/$out/lilac-studio.wasm"
wasm=web/dist/lilac-studio_bg.wasm
opt=${WASM_OPT:--Oz}
if [ "$profile" != debug ] && [ "$opt" != 0 ]; then
  wasm_opt=${WASM_OPT_BIN:-wasm-opt}
  wasm_opt_version=$("$wasm_opt" --version 2>/dev/null | sed -n 's/.*version \([0-9]*\).*/\1/p' || true)
  npm_wasm_opt=web/test/node_modules/.bin/wasm-opt
  if [ -z "${WASM_OPT_BIN:-}" ] && [ "${wasm_opt_version:-0}" -lt 111 ]; then
    # binaryen from npm (pinned in web/test/package.json), installed once when missing: an
    # unoptimised wasm is about 0.15 MB larger over the wire and the booth's transfer budget is 8 MB.
    if [ ! -x "$npm_wasm_opt" ] && command -v npm >/dev/null; then
      echo "no wasm-opt 111+ found: installing the pinned binaryen with npm ci in web/test (once)"
      (cd web/test && npm ci --no-audit --no-fund --ignore-scripts >/dev/null) ||
        echo "npm ci in web/test failed; the wasm is not optimised" >&2
    fi
    if [ -x "$npm_wasm_opt" ]; then
      wasm_opt=$npm_wasm_opt
      wasm_opt_version=$("$wasm_opt" --version 2>/dev/null | sed -n 's/.*version \([0-9]*\).*/\1/p' || true)
    fi
  fi
  if [ -z "$wasm_opt_version" ]; then
    echo "wasm-opt not found (cargo install wasm-opt, or WASM_OPT_BIN=...); the wasm is not optimised" >&2
  elif [ "$wasm_opt_version" -lt 111 ]; then
    echo "wasm-opt $wasm_opt_version is too old for rustc's reference types (needs 111+); the wasm is not optimised" >&2
  else
    # The features rustc enables for wasm32-unknown-unknown, plus SIMD.
    echo "wasm-opt $wasm_opt_version ($wasm_opt) $opt"
    opt_start_s=$(date +%s)
    "$wasm_opt" "$opt" --enable-bulk-memory --enable-nontrapping-float-to-int --enable-sign-ext \
      --enable-mutable-globals --enable-reference-types --enable-multivalue --enable-simd \
      "$wasm" -o "$wasm.opt"
    mv "$wasm.opt" "$wasm"
    echo "wasm-opt: $(( $(date +%s) - opt_start_s )) s"
  fi
fi
cp web/index.html web/favicon.svg web/dist/
if [ -n "$model_url" ]; then
  mkdir -p web/dist/models
  cp "$staged/$model_file" web/dist/models/
fi
find web/dist -type f ! -name '*.gz' ! -name '*.br' | sort | while read -r f; do
  python3 -c 'import gzip,shutil,sys; shutil.copyfileobj(open(sys.argv[1],"rb"), gzip.open(sys.argv[1]+".gz","wb",9))' "$f"
  if command -v brotli >/dev/null; then
    brotli -f -k -q "${BROTLI_Q:-11}" -w 24 -o "$f.br" "$f"
  else
    python3 -c 'import brotli,sys; open(sys.argv[1]+".br","wb").write(brotli.compress(open(sys.argv[1],"rb").read(), quality=int(sys.argv[2]), lgwin=24))' "$f" "${BROTLI_Q:-11}"
  fi
done
# The transfer size: what a browser downloads (brotli) for the page, the JS, the wasm and the icon.
python3 - <<'PY'
import os
d = "web/dist"
files = sorted(
    os.path.relpath(os.path.join(root, f), d)
    for root, _, names in os.walk(d)
    for f in names
    if not f.endswith((".gz", ".br"))
)
tot = {"raw": 0, "gz": 0, "br": 0}
for f in files:
    p = os.path.join(d, f)
    s = {"raw": os.path.getsize(p), "gz": os.path.getsize(p + ".gz"), "br": os.path.getsize(p + ".br")}
    for k in tot:
        tot[k] += s[k]
    print(f"  {f:40s} {s['raw']/1e6:8.2f} MB  gzip {s['gz']/1e6:7.2f} MB  brotli {s['br']/1e6:7.2f} MB")
print(f"  {'transfer size (all files)':40s} {tot['raw']/1e6:8.2f} MB  gzip {tot['gz']/1e6:7.2f} MB  brotli {tot['br']/1e6:7.2f} MB")
PY
echo "built web/dist in $(( $(date +%s) - start_s )) s (serve it with: scripts/serve-web.py, then open http://127.0.0.1:8080)"
