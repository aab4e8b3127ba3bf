#!/usr/bin/env bash
# Prints the flow recipe's `lilac train` flags (FLOW_ARGS of scripts/results.sh), one per line and
# without --epochs, so that the studies train exactly the recipe of the tables:
#   mapfile -t FLOW_ARGS < <(scripts/recipe-args.sh)
# With --epochs it prints the recipe's epochs instead (FLOW_EPOCHS of scripts/results.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
if [ "${1:-}" = --epochs ]; then
  sed -n 's/^FLOW_EPOCHS=\([0-9][0-9]*\)$/\1/p' scripts/results.sh
  exit 0
fi
sed -n '/^FLOW_ARGS=(/,/)/p' scripts/results.sh | tr -d '()' | sed 's/^FLOW_ARGS=//' |
  tr ' ' '\n' | grep -v '^$' | grep -v '^[0-9]*$' | grep -v '^"\$FLOW_EPOCHS"$' | grep -v '^--epochs$'
