"""Does another commit train the same numbers as this checkout? One short fixed-seed run from each, compared.

    python benchmarks/same_numbers.py --against acb571a --trainer harc --demos DEMOS.npz
    python benchmarks/same_numbers.py --against /work/final_wt --trainer hilserl --demos DEMOS.npz \\
        -- --ensemble-size 2 --target-subset 0

Each side trains `python -m trainers.<trainer>` in its own process that imports that side's `harc_marl`
(`--against` is a folder or a git revision, exported as `learner_throughput.py --against` does), one torch
thread, the same demos and seed, a learner record every 100 env steps; arguments after `--` go to both
trainers. The two metrics.jsonl must agree bit for bit in every numeric field except the clock's
(`elapsed_s`, `updates_per_s`): a refactor of the learner that claims "the same math" shows it here, and a
comparison that spans sessions can move its later runs to a faster commit only when this passes
(docs/results/final200/README.md). Exit status 0 when they agree, 1 when they differ.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from harc_marl.cli import HelpFormatter, load_script

ROOT = Path(__file__).resolve().parents[1]
CLOCK = ("elapsed_s", "updates_per_s")  # the only fields two runs of the same math may differ in


def side_env(tree: Path) -> dict:
    """The environment of a side's processes: its checkout first on the path, one thread."""
    return {**os.environ, "PYTHONPATH": str(tree), "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def train(tree: Path, out: Path, args: argparse.Namespace, extra: list[str]) -> list[dict]:
    """One run of `tree`'s trainer; its metrics.jsonl records."""
    env = side_env(tree)
    probe = [sys.executable, "-c", "import harc_marl; print(harc_marl.__file__)"]
    imported = Path(subprocess.run(probe, cwd=tree, env=env, capture_output=True, text=True, check=True).stdout.strip())
    if not imported.resolve().is_relative_to(tree.resolve()):
        raise SystemExit(f"{tree}: its trainer would import {imported}, not that checkout's harc_marl")
    cmd = [sys.executable, "-m", f"trainers.{args.trainer}", "--env", args.env, "--steps", str(args.steps)]
    cmd += ["--seed", str(args.seed), "--demos", str(Path(args.demos).resolve()), "--threads", "1"]
    cmd += ["--eval-every", "0", "--log-every", "100", "--out", str(out), *extra]
    done = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"the trainer of {tree} failed:\n{done.stderr[-2000:]}")
    return [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]


def numeric(record: dict) -> dict:
    """A record's numbers (flags and the clock's fields left out)."""
    keep = (int, float)
    return {k: v for k, v in record.items() if k not in CLOCK and isinstance(v, keep) and not isinstance(v, bool)}


def differences(a: list[dict], b: list[dict]) -> tuple[int, list[str]]:
    """How many numeric fields both sides logged were compared, and one line per record count or field that
    differs (a field one side logs and the other does not, e.g. a newer diagnostic, is not compared)."""
    found, compared = [], 0
    if len(a) != len(b):
        found.append(f"{len(a)} records vs {len(b)}")
    for x, y in zip(a, b, strict=False):
        x_num, y_num = numeric(x), numeric(y)
        for key in x_num.keys() & y_num.keys():
            compared += 1
            if x_num[key] != y_num[key]:
                found.append(f"{x.get('kind')} at step {x.get('step')}: {key} {x_num[key]!r} vs {y_num[key]!r}")
    return compared, sorted(found)


def one_sided(a: list[dict], b: list[dict]) -> list[str]:
    """The numeric fields only one side logs."""
    ours = {k for r in a for k in numeric(r)}
    theirs = {k for r in b for k in numeric(r)}
    return sorted(ours ^ theirs)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=HelpFormatter)
    p.add_argument("--against", required=True, help="the other side: a folder holding a checkout, or a git revision")
    p.add_argument("--trainer", default="harc", choices=["harc", "hilserl"], help="trainers.<this> on both sides")
    p.add_argument("--env", default="tennis_ball_pnp_v0", help="env id")
    p.add_argument("--demos", required=True, help="the demo file both runs train on")
    p.add_argument("--steps", type=int, default=1200, help="env steps per run (the learner starts at 100)")
    p.add_argument("--seed", type=int, default=7, help="seed of both runs")
    return p


def main(argv: list[str] | None = None) -> tuple[int, list[str]]:
    argv = list(sys.argv[1:] if argv is None else argv)
    cut = argv.index("--") if "--" in argv else len(argv)
    args, extra = build_parser().parse_args(argv[:cut]), argv[cut + 1 :]
    with tempfile.TemporaryDirectory() as tmp:
        other = load_script(Path(__file__).with_name("learner_throughput.py")).checkout(args.against, Path(tmp))
        runs = [train(tree, Path(tmp) / f"run{i}", args, extra) for i, tree in enumerate((ROOT, other))]
    compared, found = differences(*runs)
    learner = sum(r.get("kind") == "learner" for r in runs[0])
    print(f"{compared} numeric fields in {len(runs[0])} records ({learner} learner records): {len(found)} differ")
    if one_sided(*runs):
        print("  logged by one side only (not compared): " + ", ".join(one_sided(*runs)))
    for line in found[:20]:
        print("  " + line)
    return compared, found


if __name__ == "__main__":
    raise SystemExit(1 if main()[1] else 0)
