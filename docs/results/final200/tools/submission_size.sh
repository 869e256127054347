#!/usr/bin/env bash
# What this session's submission weighs against the workplace's two limits, either of which refuses the
# whole stop (stop 48's was refused so, and none of its runs or code landed): 512 MiB packed and 256 MiB
# of diffs. It weighs the commits BASE..HEAD plus what the working tree adds if committed now (git add -A
# into a scratch index: nothing is staged or committed), as
#   packed  the objects they add, packed as git sends them (git pack-objects, no thin deltas: an upper bound);
#   diffs   each commit's diff with its binary files as git writes them (git log -p --binary: base85, and a
#           changed or removed binary file's old content beside its new one). Measured on the stops that
#           landed: 185 MB (stop 47: two runs' checkpoints replaced) and 191 MB (stop 46) by this figure.
# A checkpoint with its buffers is ~45 MB a run (~57 MB of diff to add it, as much again to remove it), so
# commit each run's checkpoint once a session, at its end, and run this before stopping.
#   submission_size.sh [BASE]   BASE: the commit the session's checkout was laid at (default: the HEAD that
#                               start_session.sh recorded at the session's start, where it is an ancestor of
#                               HEAD; else the first entry of the branch's reflog, where the checkout created
#                               it: on a machine kept from the last session that is the last session's start)
# The repository weighed is the one this script is in. Exit 1 when either figure is above $SIZE_MARGIN (default 0.9) of its limit, 2 when there is no BASE.
# ($PACK_LIMIT, $DIFF_LIMIT in bytes: the limits, 512 and 256 MiB unless set, for tests.)
set -euo pipefail
cd "$(dirname "$0")" && cd "$(git rev-parse --show-toplevel)"  # the repository this script is in
recorded=$(git rev-parse --absolute-git-dir)/harc_session_base
base=${1:-}
if [ -z "$base" ] && [ -s "$recorded" ] && git merge-base --is-ancestor "$(cat "$recorded")" HEAD 2> /dev/null; then
  base=$(cat "$recorded")
fi
base=${base:-$(git reflog show --format='%H %gs' "$(git symbolic-ref -q --short HEAD || echo HEAD)" 2>/dev/null |
  awk '$2 " " $3 " " $4 == "branch: Created from" {h = $1} END {print h}')}
[ -n "$base" ] || { echo "submission_size.sh: no BASE (the session's first commit) given or in the reflog" >&2; exit 2; }
base=$(git rev-parse --verify "$base^{commit}")
index=$(mktemp)
trap 'rm -f "$index"' EXIT
cp "$(git rev-parse --git-path index)" "$index"
GIT_INDEX_FILE=$index git add -A
tree=$(GIT_INDEX_FILE=$index git write-tree)
tip=$(git rev-parse HEAD)
if [ "$tree" != "$(git rev-parse HEAD^{tree})" ]; then  # the working tree's changes as one more commit
  tip=$(git commit-tree "$tree" -p HEAD -m "submission_size.sh: the working tree")
fi
commits=$(git rev-list --count "$base..$tip")
packed=$(printf '%s\n^%s\n' "$tip" "$base" | git pack-objects --revs --stdout -q | wc -c)
diffs=$(git log -p --binary --format= "$base..$tip" | wc -c)
pack_limit=${PACK_LIMIT:-$((512 * 1024 * 1024))}
diff_limit=${DIFF_LIMIT:-$((256 * 1024 * 1024))}
margin=${SIZE_MARGIN:-0.9}
awk -v p="$packed" -v d="$diffs" -v pl="$pack_limit" -v dl="$diff_limit" -v m="$margin" -v n="$commits" \
  -v b="${base:0:7}" 'BEGIN {
  printf "since %s (%d commits, the working tree included): packed %.1f MiB of %.0f (%.0f %%), diffs %.1f MiB of %.0f (%.0f %%)\n",
    b, n, p / 1048576, pl / 1048576, 100 * p / pl, d / 1048576, dl / 1048576, 100 * d / dl
  if (p > m * pl || d > m * dl) {
    printf "submission_size.sh: above %.0f %% of a limit: commit less (a checkpoint once a session), or the stop is refused whole\n", 100 * m > "/dev/stderr"
    exit 1
  }
}'
