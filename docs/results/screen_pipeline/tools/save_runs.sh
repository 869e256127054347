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
copy_checkpoint='
import shutil, sys, time
from pathlib import Path
import torch
run, out = Path(sys.argv[1]), Path(sys.argv[2])
for attempt in range(5):
    for old in out.glob("*_buffer_*.npz"):  # left by an earlier attempt
        old.unlink()
    try:
        with open(run / "checkpoint.pt", "rb") as f, open(out / "checkpoint.pt", "wb") as g:
            shutil.copyfileobj(f, g)  # the file as it is now, whole, even if the run replaces it meanwhile
        names = torch.load(out / "checkpoint.pt", weights_only=True, map_location="cpu")["buffers"]
        for name in (names["demo"], names["policy"]):
            shutil.copyfile(run / name, out / name)
        sys.exit(0)
    except FileNotFoundError:
        time.sleep(1)
sys.exit(f"save_runs.sh: no checkpoint of {run} with its buffers could be copied")
'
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
    # ones), once more if the run saved meanwhile (its last save drops the buffers of the one before)
    "$py" -c "$copy_checkpoint" "$run" "$out" || exit 1
    [ -f "$run/demos.npz" ] && cp "$run/demos.npz" "$out/"
    echo "unfinished $rel (checkpoint kept for --resume)"
  else
    echo "unfinished $rel (no checkpoint yet)"
  fi
done
