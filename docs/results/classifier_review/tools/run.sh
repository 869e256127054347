#!/usr/bin/env bash
# One run of the classifier-reward target (issue 25 item 1), resumable, one torch thread:
#   run.sh truth|classifier|classifier10 SEED
# truth: ground-truth r_task; classifier: the success classifier with the grasp confirmation (window 20)
# and every claim reviewed by ground truth (--review-rate 1), retrained every 20 labels. Same seed, env,
# operator, demos and learner settings otherwise. From a worktree pinned at a commit ($REVIEW_WT).
set -u
wt=${REVIEW_WT:-/work/review_wt}
py=${REVIEW_PY:-/work/main/.venv/bin/python}
out=${REVIEW_OUT:-/work/review_runs}
# the classifier every run shares: the committed one (trained once by the line below, seed 0, then kept)
clf=${REVIEW_CLF:-$(cd "$(dirname "$0")/.." && pwd)/classifier/tennis_ball_pnp_v0.pt}
cd "$wt"
export PYTHONPATH="$wt" MUJOCO_GL=egl OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
if [ ! -f "$clf" ]; then
  "$py" -m trainers.train_classifier --env tennis_ball_pnp_v0 --out "$clf" || exit 1
fi
extra=()
review=(--reward classifier --classifier "$clf" --review-rate 1 --retrain-every 20)
[ "$1" = classifier ] && extra=("${review[@]}")
# the 3-frame claim, written out where the worktree knows the flag (its default from config version 7 is 10)
[ "$1" = classifier ] && grep -q claim_frames "$wt/harc_marl/config.py" && extra+=(--claim-frames 3)
# classifier10: the same with a claim of 10 frames in a row (--claim-frames 10; from 2026-12-19, REVIEW_WT at 500f8ff or later)
[ "$1" = classifier10 ] && extra=("${review[@]}" --claim-frames 10)
run="$out/$1/s$2"
flags=(--env tennis_ball_pnp_v0 --steps 20000 --eval-every 5000 --seed "$2" --threads 1 --no-progress --out "$run")
if [ -f "$run/eval.json" ]; then echo "$run finished"; exit 0; fi
if [ -f "$run/checkpoint.pt" ]; then exec "$py" -m trainers.harc --out "$run" --resume --no-progress --threads 1; fi
rm -rf "$run"
exec "$py" -m trainers.harc "${flags[@]}" "${extra[@]}"
