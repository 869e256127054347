#!/usr/bin/env bash
# One worker through the final comparison's plan (../plan.txt: TASK METHOD SEED [pub] per line), in order:
# a finished run (eval.json) is skipped, so is one another worker has claimed or a process is running, and
# the rest go one at a time through run_final.sh (which resumes an interrupted run). Start one worker per
# core; WAIT_PID makes a worker wait for a run already going before it takes its first:
#   FINAL_WT=/work/final_wt2 nohup run_plan.sh > worker1.log 2>&1 &
#   FINAL_WT=/work/final_wt2 WAIT_PID=1234 nohup run_plan.sh > worker2.log 2>&1 &
# Two runs of one (part, seed) never start together: the second waits until the first has recorded the
# seed's demo set (compare_hilserl.py records it once per part and seed, and older checkouts write it
# through one fixed temp name). DRY_RUN=1 prints what the worker would run, and runs nothing.
set -u
here=$(cd "$(dirname "$0")" && pwd)
plan=${1:-$here/../plan.txt}
out=${FINAL_OUT:-/work/final_runs}
claims=$out/.claims
mkdir -p "$claims"
if [ -n "${WAIT_PID:-}" ]; then
  while kill -0 "$WAIT_PID" 2>/dev/null; do sleep 20; done
fi
running() {  # a compare_hilserl.py process already on this run (started by hand or by an older queue)
  pgrep -f -- "--methods $2 --seeds 1 --first-seed $3 .*--out $out/$1 " > /dev/null
}
grep -v '^#' "$plan" | while read -r task method seed pub; do
  [ -n "$task" ] || continue
  part=$task
  [ "${pub:-}" = pub ] && part=$task-published
  [ -f "$out/$part/$task/$method/s$seed/eval.json" ] && continue
  running "$part" "$method" "$seed" && continue
  claim=$claims/$part.$method.$seed
  if ! mkdir "$claim" 2>/dev/null; then
    holder=$(cat "$claim/pid" 2>/dev/null)
    [ -z "$holder" ] && continue  # claimed this instant, its pid not yet written
    kill -0 "$holder" 2>/dev/null && continue  # held by a live worker; else a dead one's: take it
  fi
  echo $$ > "$claim/pid"
  demos=$out/$part/$task/demos_s$seed.npz
  for other in "$claims/$part".*."$seed"; do
    [ "$other" = "$claim" ] && continue
    while [ -d "$other" ] && [ ! -f "$demos" ]; do sleep 10; done
  done
  echo "$(date '+%F %T') worker $$: $part $method s$seed"
  if [ -n "${DRY_RUN:-}" ]; then
    :
  elif [ "$part" = "$task" ]; then
    bash "$here/run_final.sh" "$task" "$method" "$seed" < /dev/null
  else
    bash "$here/run_final.sh" "$task" "$method" "$seed" "$part" --ensemble-size 2 --target-subset 0 < /dev/null
  fi
  echo "$(date '+%F %T') worker $$: $part $method s$seed exited with $?"
  rm -rf "$claim"
done
