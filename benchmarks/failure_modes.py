"""Why a run's policy fails (docs/design.md §5): its evaluation episodes (no interventions, arm sampled,
gripper greedy, as the trainer evaluates) in the run's sim env, each failure split by what the world's
ground truth saw, step by step:

- `never_closed` / `closed_without_grasp`: no grasp, and the gripper was (not) ever commanded closed;
- `held_to_the_end`: the object was still held when the episode ran out (the distance to its goal then
  says whether the arm never got there or the gripper never let go over it);
- `opened_off_the_goal`: the gripper opened while holding it away from its goal (the distance then);
- `slipped`: the object left the fingers while they were commanded closed;
- `let_go_on_the_goal`: let go on its goal, yet not a success (e.g. not at rest, knocked off, tilted).

    python benchmarks/failure_modes.py RUN_DIR [--episodes 20] [--seed 20000] [--mean-arm]

Distances are in the goal's horizontal plane (metres), from the active object to where it belongs.
"""

from __future__ import annotations

import argparse
import os
from collections import Counter
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import torch  # noqa: E402

from harc_marl.cli import HelpFormatter  # noqa: E402
from harc_marl.runtime.rollout import run_episode  # noqa: E402
from harc_marl.runtime.trainer import CKPT, load_run  # noqa: E402
from trainers.common import make_env  # noqa: E402

FAILURES = (
    "never_closed",
    "closed_without_grasp",
    "held_to_the_end",
    "opened_off_the_goal",
    "slipped",
    "let_go_on_the_goal",
)


class EpisodeTrace:
    """Per step: held, commanded closed, the active object's distance to its goal, placed."""

    def __init__(self, task):
        self.task = task
        self.held: list[bool] = []
        self.closed: list[bool] = []
        self.dist: list[float] = []
        self.placed: list[bool] = []

    def __call__(self, *_) -> None:
        """`run_episode`'s on_reset / on_step hook."""
        self.record()

    def record(self) -> None:
        t = self.task
        i = t.active_object()
        self.held.append(bool(t.is_grasped()))
        self.closed.append(bool(t.robot.gripper_commanded_closed))
        self.dist.append(float(np.linalg.norm(t.object_pos(i)[:2] - t.place_object_pos()[:2])))
        self.placed.append(bool(t.object_placed()))

    def classify(self, success: bool) -> tuple[str, dict]:
        """The episode's outcome and its figures (first grasp step, distance at the deciding moment)."""
        held = np.asarray(self.held)
        if success:
            return "success", {"first_grasp": int(np.argmax(held)) if held.any() else None}
        if not held.any():
            return ("closed_without_grasp" if any(self.closed) else "never_closed"), {}
        first = int(np.argmax(held))
        if held[-1]:
            return "held_to_the_end", {"first_grasp": first, "distance": self.dist[-1]}
        last = int(np.flatnonzero(held)[-1])  # the last held step; at last + 1 it was no longer held
        figures = {"first_grasp": first, "distance": self.dist[last]}
        if self.placed[last]:
            return "let_go_on_the_goal", figures
        return ("slipped" if self.closed[last + 1] else "opened_off_the_goal"), figures


def diagnose(run_dir: Path, episodes: int, seed: int, deterministic_arm: bool = False) -> dict:
    """Every episode's outcome and figures, and the counts."""
    run = load_run(run_dir)
    if run.cfg.env.backend != "sim":
        raise SystemExit(f"{run_dir}: failure modes need the sim's ground truth (backend {run.cfg.env.backend!r})")
    env = make_env(run.cfg, for_eval=True)
    run.policy.seed(seed)

    def act(obs: dict, info: dict) -> dict:
        a_c, a_d = run.policy.act(obs["arm"], obs["gripper"], deterministic_arm=deterministic_arm, greedy_gripper=True)
        return {"arm": a_c, "gripper": a_d}

    rows = []
    for k in range(episodes):
        trace = EpisodeTrace(env.task)
        info, n = run_episode(env, act, seed=seed + k, on_reset=trace, on_step=trace)
        outcome, figures = trace.classify(info.get("is_success", 0.0) > 0.5)
        rows.append({"episode": seed + k, "outcome": outcome, "steps": n, **figures})
    env.close()
    return {"rows": rows, "counts": Counter(r["outcome"] for r in rows)}


def _median(values: list) -> str:
    values = [v for v in values if v is not None]
    return f"{np.median(values):.3f}" if values else "-"


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=HelpFormatter)
    p.add_argument("run", type=Path, help=f"run directory holding {CKPT} (a sim run)")
    p.add_argument("--episodes", type=int, default=20, help="evaluation episodes")
    p.add_argument("--seed", type=int, default=20_000, help="first episode seed (trainers.evaluate's default)")
    p.add_argument("--mean-arm", action="store_true", help="the arm's mean action instead of a sample")
    a = p.parse_args(argv)
    if a.episodes < 1:
        p.error(f"--episodes must be >= 1, got {a.episodes}")
    if not (a.run / CKPT).exists():
        p.error(f"no {CKPT} in {a.run}")
    torch.set_num_threads(1)
    result = diagnose(a.run, a.episodes, a.seed, a.mean_arm)
    rows = result["rows"]
    print(f"{a.run}: {a.episodes} episodes from seed {a.seed}, arm {'mean' if a.mean_arm else 'sampled'}")
    print(f"{'outcome':22s} {'episodes':>8s} {'first grasp (median step)':>26s} {'distance to goal (median m)':>28s}")
    for outcome in ("success", *FAILURES):
        mine = [r for r in rows if r["outcome"] == outcome]
        if mine:
            grasp, dist = _median([r.get("first_grasp") for r in mine]), _median([r.get("distance") for r in mine])
            print(f"{outcome:22s} {len(mine):8d} {grasp:>26s} {dist:>28s}")
    return result


if __name__ == "__main__":
    main()
