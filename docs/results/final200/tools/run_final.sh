#!/usr/bin/env bash
# One run of the final comparison on the held-out seeds 200-202 (issue #22 item 4), resumable (a finished
# run is skipped, an interrupted one continues from its checkpoint):
#   run_final.sh TASK METHOD SEED [PART [TRAINER ARGS...]]
# from a worktree pinned at the commit of the chosen defaults ($FINAL_WT), into $FINAL_OUT/PART (PART
# defaults to TASK; another PART, e.g. `banana_pnp_v0-published`, holds runs with other trainer arguments:
# compare_hilserl.py refuses to mix settings in one folder). The budget is the issue's: 60k env steps on
# banana and pot, 100k on block, 30k on tennis; evaluation every 5k (20 episodes); a run stops once two
# evaluations in a row reach 90 % (`--stop-at 0.9`, the same rule for every method).
set -u
. "$(dirname "$0")/settings.sh"
task=$1 method=$2 seed=$3 part=${4:-$1}
shift $(($# < 4 ? $# : 4))
steps=$(final_steps "$task") || exit 2
wt=${FINAL_WT:?set FINAL_WT to the worktree pinned at the defaults commit}
py=${FINAL_PY:-/work/final_venv/bin/python}  # tools/final_venv.sh: the pinned libraries
[ -x "$py" ] || { echo "run_final.sh: no interpreter $py (make it with tools/final_venv.sh, or set FINAL_PY)" >&2; exit 2; }
out=${FINAL_OUT:-/work/final_runs}
cd "$wt"
export PYTHONPATH="$wt" MUJOCO_GL=egl OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
exec "$py" benchmarks/compare_hilserl.py --tasks "$task" --methods "$method" --seeds 1 --first-seed "$seed" \
  --steps "$steps" "${FINAL_EVAL_ARGS[@]}" --out "$out/$part" -- "${FINAL_TRAINER_ARGS[@]}" "$@"
