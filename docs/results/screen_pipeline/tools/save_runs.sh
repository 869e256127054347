#!/usr/bin/env bash
# Copy runs' logs into the repository; an unfinished run also keeps its checkpoint, the newest buffer
# files and what else it resumes from (its own demos.npz, a retrained classifier), so that a later
# session can copy the folder back (restore_runs.sh) and resume it.
#   save_runs.sh [SRC DST]   (default: $SCREEN_OUT or /work/screen_runs/pipeline -> ../runs)
# A run is any folder s<seed> under SRC with a config.json; its path under SRC is kept under DST.
set -eu
src=${1:-${SCREEN_OUT:-/work/screen_runs/pipeline}}
dst=${2:-$(cd "$(dirname "$0")/.." && pwd)/runs}
mkdir -p "$dst"
cp -n "$src/settings.json" "$dst/settings.json" 2>/dev/null || true
find "$src" -path '*/s[0-9]*/config.json' | sort | while read -r cfg; do
  run=$(dirname "$cfg")
  rel=${run#$src/}
  out="$dst/$rel"
  mkdir -p "$out"
  cp "$run/config.json" "$run/metrics.jsonl" "$out/"
  [ -f "$run/classifier_retrained.pt" ] && cp "$run/classifier_retrained.pt" "$out/"
  [ -f "$run/provenance.jsonl" ] && cp "$run/provenance.jsonl" "$out/"
  rm -f "$out"/checkpoint.pt "$out"/demo_buffer_*.npz "$out"/policy_buffer_*.npz "$out"/demos.npz
  if [ -f "$run/eval.json" ]; then
    cp "$run/eval.json" "$out/"
    echo "finished   $rel"
  elif [ -f "$run/checkpoint.pt" ]; then
    cp "$run/checkpoint.pt" "$out/"
    cp "$(ls "$run"/demo_buffer_*.npz | tail -n 1)" "$(ls "$run"/policy_buffer_*.npz | tail -n 1)" "$out/"
    [ -f "$run/demos.npz" ] && cp "$run/demos.npz" "$out/"
    echo "unfinished $rel (checkpoint kept for --resume)"
  else
    echo "unfinished $rel (no checkpoint yet)"
  fi
done
