#!/usr/bin/env bash
# Copy committed runs (logs, and the checkpoints of unfinished ones) back to where they resume; files
# already there are kept.
#   restore_runs.sh [SRC DST]   (default: ../runs -> $SCREEN_OUT or /work/screen_runs/pipeline)
set -eu
src=${1:-$(cd "$(dirname "$0")/.." && pwd)/runs}
out=${2:-${SCREEN_OUT:-/work/screen_runs/pipeline}}
mkdir -p "$out"
cp -rn "$src/." "$out/"
echo "restored into $out"
