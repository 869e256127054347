# The final comparison's settings, sourced by the tools here (one place for each): the budget per task, the
# evaluation and trainer arguments every run gets, the published part's flags, the worktree's commit, and how
# the session tools find the plan's runs and screening folders.
final_steps() {  # TASK -> env steps (issue #22 item 4: banana and pot 60k, block 100k, tennis 30k)
  case $1 in
    banana_pnp_v0 | pot_reset_v0) echo 60000 ;;
    block_relocation_v0) echo 100000 ;;
    tennis_ball_pnp_v0) echo 30000 ;;
    *) echo "$(basename "$0"): unknown task $1" >&2; return 2 ;;
  esac
}
FINAL_EVAL_ARGS=(--eval-every 5000 --eval-episodes 20 --obs state --jobs 1)
FINAL_TRAINER_ARGS=(--stop-at 0.9)  # the same stopping rule for every method
PUBLISHED_ARGS=(--ensemble-size 2 --target-subset 0)  # HIL-SERL's published critics (part TASK-published)
FINAL_COMMIT=f3cc8c6  # the defaults' commit: the final runs' worktree ($FINAL_WT) is pinned here
runs_pattern() {  # OUT SROOT -> pgrep -f's pattern of every final and screening run under those folders
  echo "benchmarks/(compare_hilserl.py .*--out $1/|screen_harc.py .*--out $2/)"
}
screen_folders() {  # PLAN -> the screening folders its `screen NAME ...` lines name, once each
  awk '$1 == "screen" {print $2}' "$1" | sort -u
}
