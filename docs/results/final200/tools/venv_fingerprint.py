"""Does an interpreter's set of libraries simulate and learn the final comparison bit for bit as the pinned
one did? The first training episodes of tennis `harc` s200 (demos, operator, policy and learner from the
start) against the reference records in ../venv_fingerprint.jsonl, written with ../requirements.txt.

    python docs/results/final200/tools/venv_fingerprint.py [--python /work/final_venv/bin/python] [--write]

It runs `compare_hilserl.py` as run_final.sh does (worktree $FINAL_WT, one thread) into a temporary folder,
stops it after --episodes training episodes (about 3-4 minutes on a busy 2-core machine, most of it the demo
recording) and compares every numeric field of those episode records but the clock, as
benchmarks/same_numbers.py compares two commits' logs (its `differences`). Exit status 0 when they
agree, 1 when they differ (a later run would not be the run the pinned libraries give; say so beside it),
2 when the run failed. `--write` replaces the reference (only with the pinned requirements).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from harc_marl.cli import load_script

HERE = Path(__file__).resolve().parent
REFERENCE = HERE.parent / "venv_fingerprint.jsonl"
SAME_NUMBERS = HERE.parents[3] / "benchmarks" / "same_numbers.py"


def episodes(metrics: Path) -> list[dict]:
    if not metrics.exists():
        return []
    rows = [json.loads(line) for line in metrics.read_text().splitlines() if line.strip()]
    return [r for r in rows if r.get("kind") == "episode"]


def run(python: str, worktree: Path, want: int, timeout_s: float) -> list[dict]:
    """The first `want` training episode records of tennis harc s200 under `python`."""
    with tempfile.TemporaryDirectory(prefix="fingerprint_") as tmp:
        cmd = [python, "benchmarks/compare_hilserl.py", "--tasks", "tennis_ball_pnp_v0", "--methods", "harc"]
        cmd += ["--seeds", "1", "--first-seed", "200", "--steps", "30000", "--eval-every", "5000"]
        cmd += ["--eval-episodes", "20", "--obs", "state", "--jobs", "1", "--out", tmp, "--", "--stop-at", "0.9"]
        env = {**os.environ, "PYTHONPATH": str(worktree), "MUJOCO_GL": "egl", "OMP_NUM_THREADS": "1"}
        env["MKL_NUM_THREADS"] = "1"
        log = open(Path(tmp) / "log.txt", "w")  # noqa: SIM115 (closed below, after the process)
        proc = subprocess.Popen(
            cmd, cwd=worktree, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True
        )
        metrics = Path(tmp) / "tennis_ball_pnp_v0" / "harc" / "s200" / "metrics.jsonl"
        start = time.monotonic()
        while proc.poll() is None and len(episodes(metrics)) < want and time.monotonic() - start < timeout_s:
            time.sleep(2)
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)  # the trainer writes its checkpoint and exits
            proc.wait(timeout=120)
        log.close()
        got = episodes(metrics)[:want]
        if len(got) < want:
            tail = (Path(tmp) / "log.txt").read_text()[-1500:]
            raise SystemExit(f"fingerprint: {len(got)} of {want} episodes in {timeout_s:.0f} s\n{tail}")
        return got


def compare(got: list[dict], ref: list[dict]) -> list[str]:
    """One line per numeric field that differs or that only one side logs (same_numbers.py's rules)."""
    if len(ref) < len(got):
        return [f"the reference holds {len(ref)} episode records, {len(got)} were run"]
    same_numbers = load_script(SAME_NUMBERS)
    _, found = same_numbers.differences(got, ref[: len(got)])
    return found + [f"logged by one side only: {k}" for k in same_numbers.one_sided(got, ref[: len(got)])]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--python", default=os.environ.get("FINAL_PY", "/work/final_venv/bin/python"))
    p.add_argument("--worktree", default=os.environ.get("FINAL_WT", "/work/final_wt2"))
    p.add_argument("--episodes", type=int, default=5, help="training episodes compared")
    p.add_argument("--timeout", type=float, default=900, help="seconds before giving up")
    p.add_argument("--write", action="store_true", help="write the reference from this run")
    args = p.parse_args(argv)
    got = run(args.python, Path(args.worktree), args.episodes, args.timeout)
    if args.write:
        REFERENCE.write_text("".join(json.dumps(r) + "\n" for r in got))
        print(f"wrote {len(got)} episode records -> {REFERENCE}")
        return 0
    ref = episodes(REFERENCE)
    lines = compare(got, ref)
    for line in lines:
        print(line)
    print(f"{len(got)} episode records against {REFERENCE.name}: {'differ' if lines else 'the same, bit for bit'}")
    return 1 if lines else 0


if __name__ == "__main__":
    sys.exit(main())
