#!/usr/bin/env bash
# One part's table, outcome counts and curves from its committed runs (../PART/runs), by the comparison's own
# `compare_hilserl.py --report` (the same arguments the runs were made with; trains nothing), written beside
# them as ../PART/report.md, report.json and the curve and expert-data charts:
#   report.sh PART        e.g. banana_pnp_v0, or banana_pnp_v0-published (HIL-SERL's published recipe)
# It reads a copy of the runs in a temp folder, so nothing is written under runs/.
set -eu
here=$(cd "$(dirname "$0")" && pwd)
. "$here/settings.sh"
repo=$(cd "$here/../../../.." && pwd)
part=${1:?usage: report.sh PART}
task=${part%-published}
src=$here/../$part/runs
[ -f "$src/settings.json" ] || { echo "report.sh: $src holds no runs (no settings.json)" >&2; exit 2; }
steps=$(final_steps "$task") || exit 2
if [ "$part" = "$task" ]; then
  methods=harc,hilserl extra=()
else
  methods=hilserl extra=("${PUBLISHED_ARGS[@]}")
fi
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cp -r "$src/." "$tmp/"
cd "$repo"
MUJOCO_GL=egl OMP_NUM_THREADS=1 "${REPORT_PY:-$repo/.venv/bin/python}" benchmarks/compare_hilserl.py --tasks "$task" \
  --methods "$methods" --seeds 3 --first-seed 200 --steps "$steps" "${FINAL_EVAL_ARGS[@]}" --out "$tmp" --report \
  -- "${FINAL_TRAINER_ARGS[@]}" "${extra[@]}" > /dev/null
cp "$tmp/report.md" "$tmp/report.json" "$here/../$part/"
for chart in "$tmp"/*.png; do  # drawn once a run of the part has finished
  [ -e "$chart" ] && cp "$chart" "$here/../$part/"
done
echo "report.sh: $part -> docs/results/final200/$part/report.md"
