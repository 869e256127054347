#!/usr/bin/env bash
# One screening run, one torch thread, resumable (finished runs are skipped, unfinished ones continue):
#   run_variant.sh VARIANT SEED [STEPS] [TASK]
# from a worktree pinned at a commit ($SCREEN_WT) while the code changes, into $SCREEN_OUT.
set -u
wt=${SCREEN_WT:-/work/screen_wt}
py=${SCREEN_PY:-/work/main/.venv/bin/python}
out=${SCREEN_OUT:-/work/screen_runs/pipeline}
cd "$wt"
export PYTHONPATH="$wt" MUJOCO_GL=egl OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
exec "$py" benchmarks/screen_harc.py --variants "$1" --tasks "${4:-banana_pnp_v0}" \
  --seeds "$2" --steps "${3:-30000}" --eval-every 5000 --jobs 1 --out "$out"
