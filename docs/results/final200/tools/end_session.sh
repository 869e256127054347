#!/usr/bin/env bash
# A session's end for the plan's runs (../README.md): copy them into the repository (save_runs.sh: a finished
# run's logs, an unfinished one's checkpoint and buffers too): every final-comparison part to ../PART/runs,
# every screening folder the plan names (`screen NAME ...`) to docs/results/NAME/runs, with its demo sets.
# Then it weighs what the stop would submit with all this committed (submission_size.sh; exit 1 above 90 % of
# a limit: a stop over one is refused whole). Commit afterwards, once.
#   end_session.sh                first stop the workers and interrupt the runs (each writes its checkpoint
#                                 at the step it is at and exits): nothing runs on, nothing is lost
#   end_session.sh --keep-running leave workers and runs going (at nice 19, below anything a later session or a
#                                 CI starts here) and save each unfinished run as of its last checkpoint (every
#                                 5k env steps): if this machine's files outlive the session, the runs are
#                                 further on at the next start (start_session.sh); if not, at most the steps
#                                 since those checkpoints are done again
#   ($FINAL_OUT, default /work/final_runs; $SCREEN_ROOT, default /work/screen_runs)
set -u
here=$(cd "$(dirname "$0")" && pwd)
. "$here/settings.sh"
out=${FINAL_OUT:-/work/final_runs}
sroot=${SCREEN_ROOT:-/work/screen_runs}
runs=$(runs_pattern "$out" "$sroot")
case ${1:-} in
  "") keep= ;;
  --keep-running) keep=1 ;;
  *) echo "end_session.sh: unknown argument $1 (--keep-running or none)" >&2; exit 2 ;;
esac
if [ -n "$keep" ]; then
  for pid in $(pgrep -f "$runs") $(pgrep -f final200/tools/run_plan.sh); do renice -n 19 -p "$pid" > /dev/null; done
else
  pkill -f final200/tools/run_plan.sh
  pkill -INT -f "$runs"
  for _ in $(seq 60); do  # up to 5 minutes: a run interrupted during an evaluation finishes its episode first
    pgrep -f "$runs" > /dev/null || break
    sleep 5
  done
  if pgrep -f "$runs" > /dev/null; then
    echo "end_session.sh: runs still going after 5 minutes; not saving (run it again)" >&2
    exit 1
  fi
  rm -rf "$out/.claims"
fi
save=$here/../../screen_pipeline/tools/save_runs.sh
for part in "$out"/*/; do
  part=$(basename "$part")
  bash "$save" "$out/$part" "$here/../$part/runs" || exit 1
done
for name in $(screen_folders "$here/../plan.txt"); do
  [ -d "$sroot/$name" ] || continue
  bash "$save" "$sroot/$name" "$here/../../$name/runs" || exit 1
  # the folder's demo sets too (~0.1 MB each): restored with the runs, a resumed run's screen_harc.py finds its
  # set and records none (two workers recording one set at once would write one temp file)
  if [ -d "$sroot/$name/demos" ]; then cp -rn "$sroot/$name/demos" "$here/../../$name/runs/"; fi
done
if git -C "$here" rev-parse --git-dir > /dev/null 2>&1; then
  bash "$here/submission_size.sh"
  [ $? = 1 ] && { echo "end_session.sh: saved, but too much to submit: see submission_size.sh" >&2; exit 1; }
fi
exit 0
