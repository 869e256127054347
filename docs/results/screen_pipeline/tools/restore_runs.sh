#!/usr/bin/env bash
# Copy the committed screening runs (logs, and the checkpoints of unfinished ones) back to $SCREEN_OUT,
# where run_variant.sh resumes them; files already there are kept.
set -eu
out=${SCREEN_OUT:-/work/screen_runs/pipeline}
mkdir -p "$out"
cp -rn "$(cd "$(dirname "$0")/.." && pwd)/runs/." "$out/"
echo "restored into $out"
