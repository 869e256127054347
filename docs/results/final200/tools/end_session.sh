#!/usr/bin/env bash
# A session's end for the final comparison (../README.md): stop the workers, interrupt the runs (each writes
# its checkpoint and exits), then copy every part's runs into the repository (save_runs.sh: a finished run's
# logs, an unfinished one's checkpoint and newest buffers too). Commit afterwards.
#   end_session.sh   ($FINAL_OUT, default /work/final_runs)
set -u
here=$(cd "$(dirname "$0")" && pwd)
out=${FINAL_OUT:-/work/final_runs}
pkill -f final200/tools/run_plan.sh
pkill -INT -f "benchmarks/compare_hilserl.py .*--out $out/"
for _ in $(seq 60); do  # up to 5 minutes: a run interrupted during an evaluation finishes its episode first
  pgrep -f "benchmarks/compare_hilserl.py .*--out $out/" > /dev/null || break
  sleep 5
done
if pgrep -f "benchmarks/compare_hilserl.py .*--out $out/" > /dev/null; then
  echo "end_session.sh: runs still going after 5 minutes; not saving (run it again)" >&2
  exit 1
fi
rm -rf "$out/.claims"
for part in "$out"/*/; do
  part=$(basename "$part")
  bash "$here/../../screen_pipeline/tools/save_runs.sh" "$out/$part" "$here/../$part/runs"
done
