#!/usr/bin/env bash
# One worker through the plan (../plan.txt), in order: a finished run is skipped, so is one another worker
# has claimed or a process is running, and the rest go one at a time (each resumes an interrupted run).
# Three kinds of line:
#   TASK METHOD SEED [pub]                  the final comparison: run_final.sh into $FINAL_OUT/PART (pub: HIL-SERL's
#                                           published recipe, in the part TASK-published)
#   screen NAME VARIANT SEED STEPS TASK [COMMIT]
#                                           a screening run: screen_harc.py's VARIANT (run_variant.sh) into
#                                           $SCREEN_ROOT/NAME, saved to docs/results/NAME/runs; with the final runs'
#                                           interpreter ($FINAL_PY), from their worktree ($FINAL_WT), or with
#                                           COMMIT from a worktree pinned there ($PLAN_WT_ROOT/wt_COMMIT, made from
#                                           this repository when missing: a variant that commit added)
#   gate NAME                               a decision the lines below wait on (a pre-registered rule over the
#                                           runs above): open once $GATES/NAME exists (default ../gates/NAME,
#                                           committed with the decision in it); while it does not, the worker
#                                           stops there and takes no later line (restart the workers once it
#                                           is written: a worker reads the plan once, when it starts)
# Start one worker per core; WAIT_PID makes a worker wait for a run already going before it takes its first:
#   FINAL_WT=/work/final_wt2 nohup run_plan.sh > worker1.log 2>&1 &
#   FINAL_WT=/work/final_wt2 WAIT_PID=1234 nohup run_plan.sh > worker2.log 2>&1 &
# Two runs that share a demo set (one part and seed; one screening folder, task and seed) never record it
# together (the recorder writes through one fixed temp name): a final run waits while another run of its part
# and seed is claimed and the demo set is not there yet; a screening run waits while an earlier claim of its
# folder, task and seed has not started training (its metrics.jsonl: the demo set it needs is recorded; two
# variants with other env options record two). A claim counts while its worker lives: a killed worker's is
# taken over, and nothing waits on it. DRY_RUN=1 prints what the worker would run, and runs nothing.
set -u
here=$(cd "$(dirname "$0")" && pwd)
. "$here/settings.sh"
plan=${1:-$here/../plan.txt}
out=${FINAL_OUT:-/work/final_runs}
sroot=${SCREEN_ROOT:-/work/screen_runs}
claims=$out/.claims
gates=${GATES:-$here/../gates}
mkdir -p "$claims"
if [ -n "${WAIT_PID:-}" ]; then
  while kill -0 "$WAIT_PID" 2>/dev/null; do sleep 20; done
fi
running() {  # a process already on this run (started by hand or by an older queue)
  if [ "$1" = screen ]; then
    pgrep -f -- "--variants $3 --tasks $6 --seeds $4 .*--out $sroot/$2\$" > /dev/null
  else
    pgrep -f -- "--methods $2 --seeds 1 --first-seed $3 .*--out $out/$1 " > /dev/null
  fi
}
screen_done() {  # NAME VARIANT SEED TASK: every method folder of the variant has its eval.json
  local runs
  runs=$(ls -d "$sroot/$1/$2/$4"/*/"s$3" 2>/dev/null) || return 1
  for r in $runs; do [ -f "$r/eval.json" ] || return 1; done
}
held() {  # CLAIM: a live worker holds it; a dead worker's claim holds nothing. One without a pid is held for a
  # minute (its worker is writing the pid this instant), then not: its worker died between mkdir and echo
  local holder
  [ -d "$1" ] || return 1
  holder=$(cat "$1/pid" 2>/dev/null)
  [ -n "$holder" ] || { [ -n "$(find "$1" -maxdepth 0 -mmin -1)" ]; return; }
  kill -0 "$holder" 2>/dev/null
}
take() {  # claim the run named $1 (a folder under $claims); fails when a live worker holds it, takes a dead one's
  local claim=$claims/$1
  if ! mkdir "$claim" 2>/dev/null; then
    held "$claim" && return 1
    rm -rf "$claim"  # made anew: the claims' ages order the demo-set waits below
    mkdir "$claim" 2>/dev/null || return 1
  fi
  echo $$ > "$claim/pid"
}
pinned_worktree() {  # COMMIT: the worktree pinned at it, made once (a claim against another worker: a dead
  # worker's is taken over); a worktree registered but gone (its folder deleted) is pruned first, then made again
  local wt=${PLAN_WT_ROOT:-/work}/wt_$1 repo
  repo=$(git -C "$here" rev-parse --show-toplevel) || return 1
  until take "WT.$1"; do sleep 5; done
  if [ ! -d "$wt" ] && [ -z "${DRY_RUN:-}" ]; then
    git -C "$repo" worktree prune > /dev/null 2>&1  # stdout is the path this prints
    git -C "$repo" worktree add --detach "$wt" "$1" > /dev/null 2>&1
  fi
  rm -rf "${claims:?}/WT.$1"
  [ -d "$wt" ] || [ -n "${DRY_RUN:-}" ] || return 1
  echo "$wt"
}
grep -v '^#' "$plan" | while read -r f1 f2 f3 f4 f5 f6 f7; do
  [ -n "$f1" ] || continue
  if [ "$f1" = gate ]; then
    [ -f "$gates/$f2" ] && continue
    echo "$(date '+%F %T') worker $$: stopping at gate $f2 (closed until $gates/$f2 holds its decision)"
    break
  fi
  if [ "$f1" = screen ]; then
    name=$f2 variant=$f3 seed=$f4 steps=$f5 task=$f6
    screen_done "$name" "$variant" "$seed" "$task" && continue
    running screen "$name" "$variant" "$seed" "$steps" "$task" && continue
    key=S.$name.$task.$variant.$seed
    take "$key" || continue
    for other in "$claims/S.$name.$task".*."$seed"; do  # an earlier claim still recording the demo set
      [ "$other" = "$claims/$key" ] && continue
      [ "$other" -ot "$claims/$key" ] || continue
      o=${other#"$claims/S.$name.$task."} o=${o%".$seed"}
      while held "$other" && ! ls "$sroot/$name/$o/$task"/*/"s$seed/metrics.jsonl" > /dev/null 2>&1; do sleep 10; done
    done
    wt=${FINAL_WT:?set FINAL_WT}
    if [ -n "$f7" ] && ! wt=$(pinned_worktree "$f7"); then
      echo "$(date '+%F %T') worker $$: no worktree at $f7 for $key"
      rm -rf "${claims:?}/$key"
      continue
    fi
    echo "$(date '+%F %T') worker $$: screen $name $variant s$seed $steps $task${f7:+ at $f7 ($wt)}"
    if [ -z "${DRY_RUN:-}" ]; then
      SCREEN_WT=$wt SCREEN_PY=${FINAL_PY:-/work/final_venv/bin/python} SCREEN_OUT=$sroot/$name \
        bash "$here/../../screen_pipeline/tools/run_variant.sh" "$variant" "$seed" "$steps" "$task" < /dev/null
    fi
  else
    task=$f1 method=$f2 seed=$f3 pub=$f4
    part=$task
    [ "$pub" = pub ] && part=$task-published
    [ -f "$out/$part/$task/$method/s$seed/eval.json" ] && continue
    running "$part" "$method" "$seed" && continue
    key=$part.$method.$seed
    take "$key" || continue
    demos=$out/$part/$task/demos_s$seed.npz
    for other in "$claims/$part".*."$seed"; do
      [ "$other" = "$claims/$key" ] && continue
      while held "$other" && [ ! -f "$demos" ]; do sleep 10; done
    done
    echo "$(date '+%F %T') worker $$: $part $method s$seed"
    if [ -n "${DRY_RUN:-}" ]; then
      :
    elif [ "$part" = "$task" ]; then
      bash "$here/run_final.sh" "$task" "$method" "$seed" < /dev/null
    else
      bash "$here/run_final.sh" "$task" "$method" "$seed" "$part" "${PUBLISHED_ARGS[@]}" < /dev/null
    fi
  fi
  echo "$(date '+%F %T') worker $$: $key exited with $?"
  rm -rf "${claims:?}/$key"
done
