#!/usr/bin/env bash
# Re-encodes the bundled scenes' PNGs (assets/default-set, embedded in the app and the web build)
# losslessly at maximum compression with zopflipng (Debian: apt-get install zopfli), and keeps a new
# file only when scripts/png_pixels.py decodes it to exactly the original's pixels (same size, bit
# depth, colour type and scanlines). Prints the bytes before and after.
#
#   scripts/recompress-pngs.sh [DIR]   (default: assets/default-set)
set -euo pipefail
cd "$(dirname "$0")/.."
dir=${1:-assets/default-set}
command -v zopflipng >/dev/null || { echo "zopflipng not found (apt-get install zopfli)"; exit 1; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
before=0
after=0
while IFS= read -r -d '' f; do
  old=$(stat -c %s "$f")
  zopflipng -m -y "$f" "$tmp/out.png" >/dev/null
  new=$(stat -c %s "$tmp/out.png")
  if [ "$new" -lt "$old" ]; then
    if python3 scripts/png_pixels.py "$f" "$tmp/out.png"; then
      cp "$tmp/out.png" "$f"
    else
      echo "FAIL: $f re-encoded to different pixels; kept the original" >&2
      exit 1
    fi
  else
    new=$old
  fi
  before=$((before + old))
  after=$((after + new))
  rm -f "$tmp/out.png"
done < <(find "$dir" -name '*.png' -print0 | sort -z)
echo "PNGs in $dir: $before -> $after bytes (pixels checked identical)"
