#!/usr/bin/env bash
# Copy the screening runs' logs into the repository; an unfinished run also keeps its checkpoint and the
# newest buffer files it names, so that a later session can copy the folder back and resume it.
set -eu
src=${SCREEN_OUT:-/work/screen_runs/pipeline}
dst=$(cd "$(dirname "$0")/.." && pwd)/runs
cp -n "$src/settings.json" "$dst/settings.json" 2>/dev/null || true
for run in "$src"/*/*/*/s*; do
  [ -f "$run/config.json" ] || continue
  rel=${run#$src/}
  out="$dst/$rel"
  mkdir -p "$out"
  cp "$run/config.json" "$run/metrics.jsonl" "$out/"
  rm -f "$out"/checkpoint.pt "$out"/demo_buffer_*.npz "$out"/policy_buffer_*.npz
  if [ -f "$run/eval.json" ]; then
    cp "$run/eval.json" "$out/"
    echo "finished   $rel"
  elif [ -f "$run/checkpoint.pt" ]; then
    cp "$run/checkpoint.pt" "$out/"
    cp "$(ls "$run"/demo_buffer_*.npz | tail -n 1)" "$(ls "$run"/policy_buffer_*.npz | tail -n 1)" "$out/"
    echo "unfinished $rel (checkpoint kept for --resume)"
  else
    echo "unfinished $rel (no checkpoint yet)"
  fi
done
