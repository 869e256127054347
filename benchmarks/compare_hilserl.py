"""Method-vs-baseline comparison: every (task, method, seed) with the same budget, demos, operator and seeds.

    python benchmarks/compare_hilserl.py --tasks tennis_ball_pnp_v0 --methods harc,hilserl --seeds 3 \\
        --steps 30000 --obs state --out runs/compare
    python benchmarks/compare_hilserl.py --quick          # a tiny version (used by the tests)
    python benchmarks/compare_hilserl.py --tasks block_relocation_v0 --out runs/cmp_t40 -- --takeover 40

Arguments after `--` go to every run's trainer (`python -m trainers.harc --help`), e.g. the operator's
rule (`--takeover`, `--patience`) or `--no-gripper-command-in-proprio`; the demos follow the env options they set.
`--jobs N` runs N (task, method, seed) runs at once, each in its own process with one torch thread
(results identical to `--jobs 1`). Resumable: finished runs (eval.json present) are skipped,
interrupted ones continue from their checkpoint; <out>/settings.json records the budget and the trainer
arguments, and a rerun into the same <out> with other settings is refused, so one table never mixes runs
made differently.
`--report` (same arguments) trains nothing and writes <out>/report.md and report.json from the runs finished so
far, marking cells with fewer seeds and listing the unfinished runs: the interim table of a comparison that
spans sessions.
Writes <out>/results.json, <out>/results.md (the paper's three figures per method: success over the
evaluation episodes with HARC's relative change from HIL-SERL, the wall clock and env steps to 90 %, the
expert data in episode-equivalents; per run, its evaluations; per evaluation step, what the evaluation
episodes reached and how the failed ones failed), <out>/<task>_curves.png (20-episode running averages of
success, intervention rate and episode steps, mean and spread over seeds, against env steps) and
<out>/<task>_expert_data.png (demo vs intervention transitions and episode-equivalents, DESIGN §5).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

from harc_marl.agents.methods import METHOD_TABLE, preset_conflicts
from harc_marl.cli import HelpFormatter
from harc_marl.config import METHODS  # noqa: E402
from harc_marl.runtime.metrics import read_jsonl  # noqa: E402
from harc_marl.runtime.outcomes import FAILURES, OUTCOMES  # noqa: E402
from harc_marl.runtime.report import plot_runs  # noqa: E402
from trainers.common import (  # noqa: E402
    build_parser,
    check_settings,
    config_from_args,
    env_kwargs,
    record_demos,
    run_config,
    train_all,
)

QUICK = {
    "steps": 60,
    "seeds": 1,
    "eval_episodes": 2,
    "num_demos": 2,
    "extra": ["--training-starts", "30", "--hidden-dim", "32", "--batch-size", "32", "--vector-features", "16"],
}
LABELS = {name: info.label for name, info in METHOD_TABLE.items()}


def summarize(results: dict, methods: list[str], planned: int | None = None) -> str:
    """Markdown in the paper's format: success per method, HARC's change relative to HIL-SERL.

    With `planned` (seeds per cell), a cell with fewer finished seeds says so, and a missing one is "-"."""
    head = "| task | " + " | ".join(LABELS[m] for m in methods) + " |"
    lines = [head, "|" + "---|" * (len(methods) + 1)]
    for task, per_method in results.items():
        base = per_method.get("hilserl", {}).get("mean")
        cells = []
        for m in methods:
            r = per_method.get(m)
            if r is None:
                cells.append("-")
                continue
            cell = f"{100 * r['mean']:.0f} +- {100 * r['std']:.0f}"
            if m != "hilserl" and base is not None:
                if base > 0:
                    cell += f" ({(r['mean'] - base) / base * 100:+.0f}%)"
                else:  # no relative change from a baseline at 0
                    cell += " (+inf%)" if r["mean"] > 0 else " (n/a)"
            if planned is not None and len(r["seeds"]) < planned:
                cell += f" [{len(r['seeds'])} of {planned} seeds]"
            cells.append(cell)
        lines.append(f"| `{task}` | " + " | ".join(cells) + " |")
    lines += ["", "Wall clock to 90 % eval success, minutes (env steps) per seed; - never within the budget:", "", head]
    lines.append("|" + "---|" * (len(methods) + 1))
    for task, per_method in results.items():
        cells = []
        for m in methods:
            times = per_method.get(m, {}).get("time_to_90", [])
            cells.append(", ".join(_minutes(t) for t in times) or "-")
        lines.append(f"| `{task}` | " + " | ".join(cells) + " |")
    lines += ["", _EXPERT_HEADING, "", head, "|" + "---|" * (len(methods) + 1)]
    for task, per_method in results.items():
        cells = []
        for m in methods:
            eq = per_method.get(m, {}).get("expert_episodes", [])
            cells.append(f"{np.mean(eq):.0f} +- {np.std(eq):.0f}" if eq else "-")
        lines.append(f"| `{task}` | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


_EXPERT_HEADING = (
    "Expert data at the end of each run in episode-equivalents (the paper's count: the demo set as 20 episodes, "
    "plus intervention transitions at the demos' episode length), mean +- std over seeds:"
)


def _minutes(t: dict | None) -> str:
    return "-" if t is None else f"{t['elapsed_s'] / 60:.0f} ({t['step'] / 1000:g}k)"


def plot_expert_data(task: str, per_method: dict, out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = list(per_method)
    demo = [np.mean(per_method[m]["demo_transitions"]) for m in methods]
    interv = [np.mean(per_method[m]["intervened_transitions"]) for m in methods]
    fig, ax = plt.subplots(figsize=(1.8 + 1.4 * len(methods), 3.4))
    x = np.arange(len(methods))
    ax.bar(x, demo, label="demo transitions")
    ax.bar(x, interv, bottom=demo, label="intervention transitions")
    for i, m in enumerate(methods):
        ax.text(
            i,
            demo[i] + interv[i],
            f"{np.mean(per_method[m]['expert_episodes']):.0f} ep-eq",
            ha="center",
            va="bottom",
            fontsize=8,
        )
    ax.set_xticks(x, [LABELS[m] for m in methods], rotation=15)
    ax.set_ylabel("expert transitions (mean over seeds)")
    ax.set_title(f"{task}: expert data")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def time_to(run: Path, rate: float, records: list[dict] | None = None) -> dict | None:
    """The first evaluation at or above `rate` success: its env step and wall-clock seconds (None: never).
    `records`: the run's metrics when already read."""
    for r in read_jsonl(run / "metrics.jsonl") if records is None else records:
        if r["kind"] == "eval" and r["success_rate"] >= rate:
            return {"step": r["step"], "elapsed_s": r.get("elapsed_s")}
    return None


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=HelpFormatter)
    p.add_argument("--tasks", default="tennis_ball_pnp_v0", help="comma-separated env ids")
    p.add_argument("--methods", default="harc,hilserl", help=f"comma-separated, from {', '.join(METHODS)}")
    p.add_argument("--seeds", type=int, default=3, help="seeds per (task, method): first-seed .. first-seed + N - 1")
    p.add_argument("--first-seed", type=int, default=0, help="the first seed (screening 0, held-out comparison 100)")
    p.add_argument("--steps", type=int, default=30000, help="env steps per run")
    p.add_argument("--obs", default="state", choices=["state", "pixels"], help="observation mode")
    p.add_argument("--image-size", type=int, default=64, help="camera size in pixels mode")
    p.add_argument("--eval-episodes", type=int, default=20, help="episodes per evaluation")
    p.add_argument("--eval-every", type=int, default=4000, help="env steps between evaluations")
    p.add_argument("--num-demos", type=int, default=20, help="expert demonstrations per (task, seed)")
    p.add_argument("--threads", type=int, default=1, help="torch threads per run (0: torch's default)")
    p.add_argument("--jobs", type=int, default=1, help="runs at once, each in its own process (e.g. one per core)")
    p.add_argument("--out", default="runs/compare", help="folder of the runs, tables and plots")
    p.add_argument("--quick", action="store_true", help="tiny budget and networks, one seed (a smoke test)")
    p.add_argument(
        "--report",
        action="store_true",
        help="train nothing: the tables and plots of the runs finished so far (same arguments as the runs)",
    )
    argv = list(sys.argv[1:] if argv is None else argv)
    cut = argv.index("--") if "--" in argv else len(argv)
    args, trainer_args = p.parse_args(argv[:cut]), argv[cut + 1 :]
    extra: list[str] = []
    if args.quick:
        args.steps, args.seeds, args.eval_episodes = QUICK["steps"], QUICK["seeds"], QUICK["eval_episodes"]
        args.num_demos, args.eval_every, extra = QUICK["num_demos"], 0, QUICK["extra"]
    tasks, methods = args.tasks.split(","), args.methods.split(",")
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        p.error(f"unknown methods {unknown}; known: {', '.join(METHODS)}")
    extra = extra + trainer_args
    out = Path(args.out)
    if args.jobs < 1:
        p.error("--jobs must be >= 1")
    if args.jobs > 1 and args.threads != 1:
        p.error("--jobs > 1 runs one torch thread per run: leave --threads at 1")
    ignored = ("tasks", "methods", "seeds", "first_seed", "out", "threads", "jobs", "report")
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    same_for_all = {k: v for k, v in vars(args).items() if k not in ignored}
    if args.report and not (out / "settings.json").exists():
        p.error(f"--report: {out} holds no runs (no settings.json)")
    try:
        check_settings(out, {**same_for_all, "trainer_args": trainer_args})
    except ValueError as err:
        p.error(str(err))
    # the trainer arguments, read once as the trainer reads them: every run's config, and the demos' env options
    base = config_from_args(build_parser(p.prog, "", METHODS).parse_args(extra))
    given = {a.lstrip("-").split("=")[0].replace("-", "_") for a in trainer_args if a.startswith("--")}
    conflicts = [c for m in methods for c in preset_conflicts(dataclasses.replace(base.agent, method=m), given)]
    if conflicts:
        p.error(f"{'; '.join(conflicts)}: leave these trainer arguments out")
    base.env.obs_mode, base.env.image_size = args.obs, args.image_size
    env_options = env_kwargs(base)
    if not args.report:
        jobs = []
        for task in tasks:
            for seed in seeds:
                demos = out / task / f"demos_s{seed}.npz"
                if not demos.exists():  # one demo set per (task, seed), shared by every method
                    record_demos(task, args.num_demos, demos, env_options, seed=seed)
            for method in methods:
                for s in seeds:
                    run_dir = out / task / method / f"s{s}"
                    if not (run_dir / "eval.json").exists():  # finished runs are skipped
                        demos = out / task / f"demos_s{s}.npz"
                        jobs.append(run_config(base, task, method, s, run_dir, demos, vars(args)))
        train_all(jobs, args.jobs)
    results = collect(out, tasks, methods, seeds, vars(args), trainer_args)
    if args.report:  # an interim table: its own files, never taken for the finished results.md
        running = unfinished(out, tasks, methods, seeds)
        table = summarize(results, methods, planned=len(seeds))
        table += "\nUnfinished runs: " + (", ".join(running) if running else "none") + "\n"
        name = "report"
    else:
        table, name = summarize(results, methods), "results"
    table += "\n" + per_run(out, tasks, methods, seeds) + "\n" + eval_outcomes(out, tasks, methods, seeds)
    (out / f"{name}.json").write_text(json.dumps(results, indent=2))
    (out / f"{name}.md").write_text(table)
    print(table)
    return results


def collect(out: Path, tasks: list[str], methods: list[str], seeds: list[int], args: dict, trainer_args: list) -> dict:
    """Success per (task, method) over the finished seeds (eval.json present), with curves and expert-data plots."""
    results: dict = {}
    for task in tasks:
        results[task] = {}
        for method in methods:
            done = [s for s in seeds if (out / task / method / f"s{s}" / "eval.json").exists()]
            if not done:
                continue
            evals = [json.loads((out / task / method / f"s{s}" / "eval.json").read_text()) for s in done]
            rates = [e["success_rate"] for e in evals]
            results[task][method] = {
                "success_rates": rates,
                "mean": float(np.mean(rates)),
                "std": float(np.std(rates)),
                "success_rates_deterministic_arm": [e["success_rate_deterministic_arm"] for e in evals],
                "demo_transitions": [e["demo_transitions"] for e in evals],
                "intervened_transitions": [e["intervened_transitions"] for e in evals],
                "expert_episodes": [e["expert_episodes"] for e in evals],
                "seeds": done,
                "time_to_90": [time_to(out / task / method / f"s{s}", 0.9) for s in done],
                "stopped_early": [bool(e.get("stopped_early", False)) for e in evals],  # --stop-at met
                "env_steps": args["steps"],
                "eval_episodes": args["eval_episodes"],
                "trainer_args": trainer_args,
            }
        if not results[task]:
            continue
        groups = {LABELS[m]: [out / task / m / f"s{s}" for s in results[task][m]["seeds"]] for m in results[task]}
        n = max(len(v) for v in groups.values())
        plot_runs(groups, out / f"{task}_curves.png", title=f"{task}, {args['obs']} obs, {n} seeds")
        plot_expert_data(task, results[task], out / f"{task}_expert_data.png")
    return results


def eval_records(run: Path) -> list[dict]:
    """A run's evaluation records in step order ([] for a run not started)."""
    metrics = run / "metrics.jsonl"
    return [r for r in read_jsonl(metrics) if r["kind"] == "eval"] if metrics.exists() else []


def per_run(out: Path, tasks: list[str], methods: list[str], seeds: list[int]) -> str:
    """Markdown: every run's evaluations so far (success at each eval step), its final sampled / mean-arm
    success and the env step and minutes at which it first reached 90 %."""
    lines = ["Per run (eval success at each evaluation; a run without eval.json is still running):", ""]
    lines += ["| task | method | seed | eval success (step k: rate) | final (sampled / mean arm) | 90 % first at |"]
    lines.append("|---|---|---|---|---|---|")
    for task in tasks:
        for method in methods:
            for s in seeds:
                run = out / task / method / f"s{s}"
                if not (run / "metrics.jsonl").exists():
                    continue
                evals = eval_records(run)
                seq = " ".join(f"{r['step'] / 1000:g}k: {r['success_rate']:.2f}" for r in evals) or "-"
                final = "running"
                if (run / "eval.json").exists():
                    e = json.loads((run / "eval.json").read_text())
                    final = f"{e['success_rate']:.2f} / {e['success_rate_deterministic_arm']:.2f}"
                    if e.get("stopped_early"):
                        final += f" (stopped at {e['env_steps'] / 1000:g}k: --stop-at {e.get('stop_at')})"
                t = time_to(run, 0.9, evals)
                first = "-" if t is None else f"{t['step'] / 1000:g}k steps, {t['elapsed_s'] / 60:.0f} min"
                lines.append(f"| `{task}` | {LABELS[method]} | {s} | {seq} | {final} | {first} |")
    return "\n".join(lines) + "\n"


def eval_outcomes(out: Path, tasks: list[str], methods: list[str], seeds: list[int]) -> str:
    """Markdown: at each evaluation step, what the evaluation episodes of a (task, method) reached and how the
    failed ones failed (docs/design.md §5), summed over the seeds evaluated at that step (a run that stopped
    early or is still running has fewer steps): the figures behind "what limits a task"."""
    names = [o.replace("_", " ") for o in OUTCOMES]
    lines = ["Evaluation outcomes (episodes summed over the seeds evaluated at that step; failures, most first):", ""]
    lines += ["| task | method | step | seeds | " + " | ".join(names) + " | failures |"]
    lines.append("|---|---|---|---|" + "---|" * len(OUTCOMES) + "---|")
    keys = [f"outcome/{o}" for o in OUTCOMES] + [f"failure/{f}" for f in FAILURES]
    for task in tasks:
        for method in methods:
            by_step: dict[int, dict[str, int]] = {}
            for s in seeds:
                for r in eval_records(out / task / method / f"s{s}"):
                    if f"outcome/{OUTCOMES[0]}" not in r:  # older logs lack the counts
                        continue
                    sums = by_step.setdefault(r["step"], {"seeds": 0})
                    sums["seeds"] += 1
                    for key in keys:
                        sums[key] = sums.get(key, 0) + int(r.get(key, 0))
            for step, sums in sorted(by_step.items()):
                failed = sorted(((sums[f"failure/{f}"], f) for f in FAILURES if sums[f"failure/{f}"]), reverse=True)
                why = ", ".join(f"{f.replace('_', ' ')} {n}" for n, f in failed) or "-"
                counts = " | ".join(str(sums[f"outcome/{o}"]) for o in OUTCOMES)
                lines.append(f"| `{task}` | {LABELS[method]} | {step / 1000:g}k | {sums['seeds']} | {counts} | {why} |")
    return "\n".join(lines) + "\n"


def unfinished(out: Path, tasks: list[str], methods: list[str], seeds: list[int]) -> list[str]:
    """`task/method/sN (step K)` for every run without eval.json (`not started` when it has no metrics)."""
    rows = []
    for task in tasks:
        for method in methods:
            for s in seeds:
                run = out / task / method / f"s{s}"
                if (run / "eval.json").exists():
                    continue
                metrics = run / "metrics.jsonl"
                steps = [r["step"] for r in read_jsonl(metrics)] if metrics.exists() else []
                rows.append(f"{task}/{method}/s{s} ({f'step {max(steps)}' if steps else 'not started'})")
    return rows


if __name__ == "__main__":
    main()
