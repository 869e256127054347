#!/usr/bin/env bash
# A session's start for the plan's runs (../README.md), in whatever state the last session left this machine
# (after `bash scripts/setup.sh` in the repository, whose .venv runs the check in 1; run it plainly once, at
# the session's start, before any commit: it records HEAD as the session's base, 0 below):
#  1. the pinned interpreter (final_venv.sh) and the worktree at $FINAL_COMMIT, each made where missing (a
#     fresh machine), then checked bit for bit against the pinned libraries (venv_fingerprint.py);
#  2. the committed runs copied back where they resume (restore_runs.sh keeps every file already there, so
#     a run that went on after the last commit keeps its own, newer state);
#  3. two workers down plan.txt (run_plan.sh), one per core, at nice 19, in a session of their own (setsid),
#     each waiting first for a run still going from the last session; none where workers are alive: those go
#     on (a warning where plan.txt is newer than them: a worker reads the plan once, when it starts).
#   start_session.sh                     as above
#   start_session.sh --restart-workers   stop the workers alive first (their runs go on, and the two new
#                                        workers wait for them): for a plan.txt changed under them
# ($FINAL_OUT, $SCREEN_ROOT, $FINAL_WT (default /work/final_wt2), $FINAL_VENV, $LOGS (default /work/logs:
# worker1.log and worker2.log, appended to), $WORKER_GAP (seconds between two workers that wait for no run,
# default 90); DRY_RUN=1 says what it would do and does none of it)
set -u
here=$(cd "$(dirname "$0")" && pwd)
. "$here/settings.sh"
repo=$(git -C "$here" rev-parse --show-toplevel 2> /dev/null)  # needed to make the worktree and check the venv
out=${FINAL_OUT:-/work/final_runs}
sroot=${SCREEN_ROOT:-/work/screen_runs}
export FINAL_WT=${FINAL_WT:-/work/final_wt2}
venv=${FINAL_VENV:-/work/final_venv}
logs=${LOGS:-/work/logs}
dry=${DRY_RUN:-}
case ${1:-} in
  "") restart=0 ;;
  --restart-workers) restart=1 ;;
  *) echo "start_session.sh: unknown argument $1 (--restart-workers or none)" >&2; exit 2 ;;
esac
say() { echo "start_session.sh: $*"; }
# 0. where this session starts: HEAD, for submission_size.sh's default BASE (a machine kept from the last
#    session keeps its branch and reflog, so the reflog's first entry is an earlier session's start)
if [ -z "$dry" ] && [ "$restart" = 0 ] && [ -n "$repo" ]; then
  git -C "$repo" rev-parse HEAD > "$(git -C "$repo" rev-parse --absolute-git-dir)/harc_session_base"
fi
made=
if [ ! -x "$venv/bin/python" ]; then
  say "making the pinned interpreter $venv"
  [ -n "$dry" ] || bash "$here/final_venv.sh" "$venv" || exit 1
  made=1
fi
if [ ! -d "$FINAL_WT" ]; then
  say "making the worktree $FINAL_WT at $FINAL_COMMIT"
  if [ -z "$dry" ]; then
    git -C "$repo" worktree prune
    git -C "$repo" worktree add --detach "$FINAL_WT" "$FINAL_COMMIT" || exit 1
  fi
  made=1
fi
if [ -n "$made" ] && [ -z "$dry" ]; then
  "$repo/.venv/bin/python" "$here/venv_fingerprint.py" --python "$venv/bin/python" || {
    say "the pinned interpreter does not give the pinned runs' numbers: say so beside every run it makes"
    exit 1
  }
fi
restore=$here/../../screen_pipeline/tools/restore_runs.sh
for part in "$here"/../*/runs; do
  [ -d "$part" ] || continue
  p=$(basename "$(dirname "$part")")
  if [ -n "$dry" ]; then say "restore $part -> $out/$p"; else bash "$restore" "$part" "$out/$p" > /dev/null; fi
done
for name in $(screen_folders "$here/../plan.txt"); do
  [ -d "$here/../../$name/runs" ] || continue
  if [ -n "$dry" ]; then
    say "restore docs/results/$name/runs -> $sroot/$name"
  else
    bash "$restore" "$here/../../$name/runs" "$sroot/$name" > /dev/null
  fi
done
workers() {  # the workers' own pids (each also has a subshell, its child, that runs the plan's loop)
  local all pid
  all=" $(pgrep -f "$here/run_plan.sh" | tr '\n' ' ')"
  for pid in $all; do
    case $all in *" $(ps -o ppid= -p "$pid" | tr -d ' ') "*) ;; *) echo "$pid" ;; esac
  done
}
workers=$(workers)
if [ -n "$workers" ] && [ "$restart" = 1 ]; then
  say "stopping the workers $(echo $workers) (their runs go on; the new workers wait for them)"
  [ -n "$dry" ] || pkill -f "$here/run_plan.sh"
  workers=
fi
if [ -n "$workers" ]; then
  say "workers already going (pids $(echo $workers)): left as they are"
  changed=$(stat -c %Y "$here/../plan.txt")
  for pid in $workers; do
    started=$(($(date +%s) - $(ps -o etimes= -p "$pid" || echo 0)))
    [ "$started" -lt "$changed" ] && say "worker $pid started before plan.txt was last changed: restart it to take the new plan"
  done
  exit 0
fi
runs=$(pgrep -f "$(runs_pattern "$out" "$sroot")")
set -- $runs
[ $# -le 2 ] || { say "more than two runs going ($(echo $runs)): start the workers by hand"; exit 1; }
if [ -z "$dry" ]; then
  mkdir -p "$logs" "$out/.claims"
  rm -rf "${out:?}/.claims/"*  # the claims of workers that are gone
fi
for i in 1 2; do
  wait_pid=${1:-}
  [ $# -gt 0 ] && shift
  say "worker $i${wait_pid:+ after run $wait_pid} -> $logs/worker$i.log"
  [ -n "$dry" ] && continue
  WAIT_PID=$wait_pid setsid nohup nice -n 19 bash "$here/run_plan.sh" >> "$logs/worker$i.log" 2>&1 < /dev/null &
  [ "$i" = 2 ] || [ -n "$wait_pid" ] || sleep "${WORKER_GAP:-90}"  # the first one's claim before the second looks
done
