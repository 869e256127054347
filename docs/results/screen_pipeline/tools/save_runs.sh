#!/usr/bin/env bash
# Copy runs' logs into the repository; an unfinished run also keeps its checkpoint, the buffer files that
# checkpoint names and what else it resumes from (its own demos.npz, a retrained classifier), so that a later
# session can copy the folder back (restore_runs.sh) and resume it. A run still going is saved as of its last
# checkpoint (its logs as far as they are: --resume drops what lies past the checkpoint).
#   save_runs.sh [SRC DST]   (default: $SCREEN_OUT or /work/screen_runs/pipeline -> ../runs)
# A run is any folder s<seed> under SRC with a config.json; its path under SRC is kept under DST. $SAVE_PY
# (default: the repository's .venv) reads the checkpoints.
set -eu
src=${1:-${SCREEN_OUT:-/work/screen_runs/pipeline}}
dst=${2:-$(cd "$(dirname "$0")/.." && pwd)/runs}
mkdir -p "$dst"
py=${SAVE_PY:-$(git -C "$(dirname "$0")" rev-parse --show-toplevel)/.venv/bin/python}  # reads a checkpoint
names='import sys, torch; b = torch.load(sys.argv[1], weights_only=True, map_location="cpu")["buffers"]; print(b["demo"], b["policy"])'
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
    # the checkpoint, then the buffers it names (not the newest: a run still going may be writing the next
    # ones); cp refuses a file replaced while it copies it (the run's next save), then it copies again
    for _ in 1 2 3 4 5; do cp "$run/checkpoint.pt" "$out/" 2> /dev/null && break; sleep 2; done
    [ -f "$out/checkpoint.pt" ] || { echo "save_runs.sh: could not copy $run/checkpoint.pt" >&2; exit 1; }
    bufs=$("$py" -c "$names" "$out/checkpoint.pt") || { echo "save_runs.sh: $out/checkpoint.pt names no buffers" >&2; exit 1; }
    for buf in $bufs; do cp "$run/$buf" "$out/"; done
    [ -f "$run/demos.npz" ] && cp "$run/demos.npz" "$out/"
    echo "unfinished $rel (checkpoint kept for --resume)"
  else
    echo "unfinished $rel (no checkpoint yet)"
  fi
done
