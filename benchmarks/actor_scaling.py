"""Actor scaling (issue #13, DESIGN §9): what several Ray actors buy on this machine.

Part `throughput`: env steps/s collected and learner iterations/s with 1, 2 and 4 Ray actors beside the
in-process default (one actor step, one learner iteration), in state and 64 px pixel mode. Each
configuration is one `python -m trainers.harc` run of `--steps` env steps, measured from its own learner
records (`elapsed_s`, `iterations`), so start-up (Ray, actors, demos) is not counted; `collect only`
rows set `--training-starts` to the budget: the actors' (or the env's) speed without a learner.

Part `learning`: the same learning run (tennis, state) with 1 and 2 actors paced at `--actor-rate`
(10 Hz: a real robot's control rate), beside the in-process run: success vs env steps and vs wall clock.

    python benchmarks/actor_scaling.py --part throughput --out runs/actor_scaling
    python benchmarks/actor_scaling.py --part learning --steps 6000 --out runs/actor_scaling

Prints a table and writes <out>/<part>.json (and learning.png); finished learning runs are skipped.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from harc_marl.agents.methods import METHOD_TABLE  # noqa: E402
from harc_marl.cli import HelpFormatter  # noqa: E402
from harc_marl.runtime.metrics import read_jsonl  # noqa: E402

SMALL = ["--no-progress", "--threads", "1", "--num-demos", "2", "--eval-episodes", "1", "--eval-every", "0"]


def run(out: Path, flags: list[str], timeout: float, trainer: str = "trainers.harc") -> dict:
    """One trainer run: its eval.json, wall seconds, and samples (t, env steps the actors made) of the
    `actors.json` it rewrites every second (actors file episodes in bursts; their own counters do not)."""
    cmd = [sys.executable, "-m", trainer, "--out", str(out), "--overwrite", *flags]
    t0 = time.perf_counter()
    samples = []
    with subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True) as proc:
        while proc.poll() is None and time.perf_counter() - t0 < timeout:
            try:
                status = json.loads((out / "actors.json").read_text())
                if all(a["pid"] for a in status["per_actor"]):
                    samples.append((time.perf_counter(), sum(a["steps"] for a in status["per_actor"])))
            except (FileNotFoundError, json.JSONDecodeError, KeyError):
                pass
            time.sleep(0.5)
        err = proc.stderr.read()
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{err[-3000:]}")
    return {"eval": json.loads((out / "eval.json").read_text()), "wall_s": time.perf_counter() - t0, "samples": samples}


def rate(samples: list) -> float | None:
    """Steps per second between the first sample with steps and the last one."""
    samples = [s for s in samples if s[1] > 0]
    while len(samples) > 1 and samples[-2][1] == samples[-1][1]:  # the learner's final evaluation and exit
        samples.pop()
    if len(samples) < 2 or samples[-1][0] - samples[0][0] < 1.0:
        return None
    return (samples[-1][1] - samples[0][1]) / (samples[-1][0] - samples[0][0])


def throughput(args) -> list[dict]:
    rows = []
    for obs in args.obs:
        for actors in args.actors:
            for collect_only in (True, False):
                # long enough for a steady rate; a learner in this process makes one iteration per step
                # (a pixel iteration is ~1.4 s on one CPU thread), actors never wait for it
                steps = args.steps * (4 if collect_only or actors else 1)
                if obs == "pixels":
                    steps = steps // 3 if collect_only else (steps // 6 if actors else max(args.steps // 6, 250))
                starts = steps if collect_only else 100
                flags = [*SMALL, "--env", args.env, "--obs", obs, "--steps", str(steps)]
                flags += ["--training-starts", str(starts), "--log-every", str(steps // 10)]
                if actors:
                    flags += ["--actors", str(actors)]
                name = f"{obs}-a{actors}-{'collect' if collect_only else 'learn'}"
                r = run(args.out / "throughput" / name, flags, timeout=1800)
                recs = read_jsonl(args.out / "throughput" / name / "metrics.jsonl")
                # first to last record of each kind: the steady state, without start-up and final evaluation
                eps = [x for x in recs if x["kind"] == "episode"]
                lrn = [x for x in recs if x["kind"] == "learner"]
                e0, e1 = eps[0], eps[-1]
                row = {
                    "obs": obs,
                    "actors": actors or "in-process",
                    "mode": "collect only" if collect_only else "collect + learn",
                    "env_steps_per_s": (e1["step"] - e0["step"]) / max(e1["elapsed_s"] - e0["elapsed_s"], 1e-9)
                    if not actors
                    else rate(r["samples"]),
                    "learner_it_per_s": None,
                    "updates_per_env_step": None,
                    "restarts": r["eval"].get("actors", {}).get("restarts", 0),
                }
                if not collect_only and len(lrn) >= 2:
                    a, b = lrn[0], lrn[-1]
                    row["learner_it_per_s"] = (b["iterations"] - a["iterations"]) / max(
                        b["elapsed_s"] - a["elapsed_s"], 1e-9
                    )
                    row["updates_per_env_step"] = b["iterations"] / max(b["step"] - 100, 1)
                rows.append(row)
                print(_fmt_row(row), flush=True)
    return rows


def _fmt_row(r: dict) -> str:
    it = "-" if r["learner_it_per_s"] is None else f"{r['learner_it_per_s']:.1f}"
    steps = "-" if r["env_steps_per_s"] is None else f"{r['env_steps_per_s']:.1f}"
    ratio = "-" if r["updates_per_env_step"] is None else f"{r['updates_per_env_step']:.2f}"
    return f"| {r['obs']} | {r['actors']} | {r['mode']} | {steps} | {it} | {ratio} | {r['restarts']} |"


def learning(args) -> list[dict]:
    rows = []
    for actors in (0, 1, 2):
        name = f"learn-a{actors}"
        out = args.out / "learning" / name
        flags = ["--no-progress", "--threads", "1", "--env", args.env, "--obs", "state", "--steps", str(args.steps)]
        flags += ["--eval-every", str(args.eval_every), "--eval-episodes", "20", "--seed", str(args.seed)]
        trainer = f"trainers.{METHOD_TABLE[args.method].cli}"
        if trainer == "trainers.harc":
            flags += ["--method", args.method]
        if actors:
            flags += ["--actors", str(actors), "--actor-rate", str(args.actor_rate)]
        if not (out / "eval.json").exists():
            run(out, flags, timeout=6 * 3600, trainer=trainer)
        recs = read_jsonl(out / "metrics.jsonl")
        evals = [(r["step"], r["elapsed_s"], r["success_rate"]) for r in recs if r["kind"] == "eval"]
        learner = [r for r in recs if r["kind"] == "learner"]
        ratio = learner[-1]["iterations"] / max(learner[-1]["step"] - 100, 1) if learner else None
        row = {"actors": actors or "in-process", "evals": evals, "updates_per_env_step": ratio}
        rows.append(row)
        curve = ", ".join(f"{s}: {100 * v:.0f} % at {e / 60:.1f} min" for s, e, v in evals)
        print(f"| {row['actors']} | {ratio:.2f} | {curve} |", flush=True)
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.5))
        for row in rows:
            steps, mins, succ = zip(*row["evals"], strict=True) if row["evals"] else ((), (), ())
            label = f"{row['actors']} actor(s)" if row["actors"] != "in-process" else "in-process"
            ax1.plot(steps, succ, marker="o", label=label)
            ax2.plot([m / 60 for m in mins], succ, marker="o", label=label)
        ax1.set(xlabel="env steps", ylabel="eval success")
        ax2.set(xlabel="wall clock (min)", ylabel="eval success")
        ax1.legend()
        fig.tight_layout()
        fig.savefig(args.out / "learning.png", dpi=120)
    except ImportError:
        pass
    return rows


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=HelpFormatter)
    p.add_argument("--part", choices=["throughput", "learning"], default="throughput", help="what to measure")
    p.add_argument("--env", default="tennis_ball_pnp_v0", help="env id")
    p.add_argument("--obs", nargs="+", default=["state", "pixels"], help="observation modes (throughput)")
    p.add_argument("--actors", nargs="+", type=int, default=[0, 1, 2, 4], help="actor counts (0: in-process)")
    p.add_argument("--steps", type=int, default=1500, help="env steps per run (pixels with a learner: a sixth, >= 250)")
    p.add_argument("--method", default="harc", help="method of the learning runs")
    p.add_argument("--seed", type=int, default=0, help="seed of the learning runs")
    p.add_argument("--eval-every", type=int, default=2000, help="learning runs: env steps between evaluations")
    p.add_argument("--actor-rate", type=float, default=10.0, help="learning runs: env steps/s per actor")
    p.add_argument("--out", type=Path, default=Path("runs/actor_scaling"), help="folder of the runs")
    args = p.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.part == "throughput":
        print("| obs | actors | mode | env steps/s | learner it/s | updates per env step | restarts |")
        print("|---|---|---|---|---|---|---|")
        rows = throughput(args)
    else:
        print("| actors | updates per env step | eval success: step, wall clock |")
        print("|---|---|---|")
        rows = learning(args)
    (args.out / f"{args.part}.json").write_text(
        json.dumps({"args": vars(args) | {"out": str(args.out)}, "rows": rows}, indent=2)
    )


if __name__ == "__main__":
    main()
