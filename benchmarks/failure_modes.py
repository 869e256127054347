"""Why a run's policy fails (docs/design.md §5): its evaluation episodes (no interventions, arm sampled,
gripper greedy, as the trainer evaluates) in the run's sim env, each failure named as the trainer's
evaluations name it (`harc_marl/runtime/outcomes.py`, the `failure/*` counts of every eval record):

- `never_closed` / `closed_without_grasp`: no grasp, and the gripper was (not) ever commanded closed;
- `held_to_the_end`: the object was still held when the episode ran out;
- `opened_off_the_goal`: the gripper opened on the held object while it was not over its goal;
- `slipped`: the object left the fingers while they were commanded closed;
- `let_go_over_the_goal`: let go over its goal, yet not a success (e.g. not at rest, knocked off, tilted).

Beside the counts, from the sim's ground truth: the median step of the first grasp, and the median
horizontal distance (metres) from the active object to where it goes at the deciding moment (the last
held step; the episode's end for `held_to_the_end`), which says whether the arm never got there or
the gripper let go too early.

`--values`: at the state where the gripper opened off the goal, what the run's networks said: the
values the gripper climbs (`core.gripper_values`, its critic's for HARC, the grasp DQN's for HIL-SERL)
for open minus stay, the same gap of the per-agent critic's grasp head (which the default's gripper
does not weigh, lambda_g = 0), and the gripper policy's p(open) (greedy in evaluation: it opens where p(open) is
the largest). Q(open) > Q(stay) there: the critic prefers the early release; Q(open) < Q(stay) with
open chosen: the actor has not followed its critic.

    python benchmarks/failure_modes.py RUN_DIR [--episodes 20] [--seed 20000] [--mean-arm] [--values]
"""

from __future__ import annotations

import argparse
import functools
import os
from collections import Counter
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import torch  # noqa: E402

from envs.geometry import rotation_error, yaw_mat  # noqa: E402
from harc_marl.agents.base import CLOSE, OPEN, STAY  # noqa: E402
from harc_marl.cli import HelpFormatter, load_script  # noqa: E402
from harc_marl.runtime.outcomes import FAILURES, EpisodeTrace  # noqa: E402
from harc_marl.runtime.rollout import run_episode  # noqa: E402
from harc_marl.runtime.trainer import CKPT, load_run  # noqa: E402
from trainers.common import make_env  # noqa: E402


def distance_to_goal(task) -> float:
    """The active object's horizontal distance to where it goes (ground truth)."""
    return float(np.linalg.norm(task.object_pos(task.active_object())[:2] - task.place_object_pos()[:2]))


def approach(env) -> dict:
    """Where the TCP is against the active object's grasp pose (ground truth, the scripted expert's own
    measures: it closes within `align_tol` horizontally, `grasp_tol` above, `yaw_tol` rad of orientation;
    the orientation up to the gripper's half-turn symmetry)."""
    grasp_pos, grasp_yaw = env.task.grasp_pose()
    tcp = env.robot.tcp_pos
    # a parallel gripper grasps the same way turned by half a turn about its axis
    turn = min(
        np.linalg.norm(rotation_error(yaw_mat(grasp_yaw + half) @ env.home_mat, env.robot.tcp_mat))
        for half in (0.0, np.pi)
    )
    return {
        "off_xy": float(np.linalg.norm(tcp[:2] - grasp_pos[:2])),
        "above": float(tcp[2] - grasp_pos[2]),
        "turn_deg": float(np.degrees(turn)),
        "reach": float(np.linalg.norm(tcp - grasp_pos)),
    }


NO_GRASP = ("never_closed", "closed_without_grasp")


@torch.no_grad()
def gripper_choice(core, obs: dict) -> dict:
    """At one state (the env's per-agent observations): Q(open) - Q(stay) of the values the gripper climbs,
    and the gripper policy's p(open)."""
    joint = {**obs["arm"], **obs["gripper"]}
    batch = {k: torch.as_tensor(np.asarray(joint[k])[None]) for k in core.spec.all_keys}
    feats = core.features(batch)
    values = core.method.gripper_values(core, feats)[0]
    probs = core.method.gripper_probs(core, feats)[0]  # HIL-SERL's greedy DQN: one-hot at its argmax
    out = {"open_minus_stay": float(values[OPEN] - values[STAY]), "p_open": float(probs[OPEN])}
    heads = gripper_values().query(core, obs, np.zeros(6, np.float32), 0.0)  # each head's own values
    if "Q_grasp" in heads and "critic" not in core.critics:  # the per-agent gripper critic's grasp head
        out["grasp_open_minus_stay"] = float(heads["Q_grasp"][OPEN] - heads["Q_grasp"][STAY])
    return out


@functools.cache
def gripper_values():
    """benchmarks/gripper_values.py, whose `query` reads every head of a run's critics (loaded once)."""
    return load_script(Path(__file__).with_name("gripper_values.py"))


def diagnose(run_dir: Path, episodes: int, seed: int, deterministic_arm: bool = False, values: bool = False) -> dict:
    """Every episode's outcome and figures, and the counts."""
    run = load_run(run_dir)
    run.core.eval()
    if run.cfg.env.backend != "sim":
        raise SystemExit(f"{run_dir}: failure modes need the sim's ground truth (backend {run.cfg.env.backend!r})")
    env = make_env(run.cfg, for_eval=True)
    run.policy.seed(seed)

    def act(obs: dict, info: dict) -> dict:
        a_c, a_d = run.policy.act(obs["arm"], obs["gripper"], deterministic_arm=deterministic_arm, greedy_gripper=True)
        return {"arm": a_c, "gripper": a_d}

    rows = []
    for k in range(episodes):
        trace, dist, states, poses, closes = EpisodeTrace(), [], [], [], []

        def reset(obs, info, trace=trace, dist=dist, states=states, poses=poses):
            trace.start(info)
            dist.append(distance_to_goal(env.task))
            states.append(obs if values else None)
            poses.append(approach(env))

        def step(obs, action, _r, _te, _tr, info, trace=trace, dist=dist, states=states, poses=poses, closes=closes):
            if int(action["gripper"]) == CLOSE:
                closes.append(len(poses) - 1)  # the pose the policy saw when it commanded close
            trace.step(action["gripper"], info)
            dist.append(distance_to_goal(env.task))
            states.append(obs if values else None)
            poses.append(approach(env))

        info, n = run_episode(env, act, seed=seed + k, on_reset=reset, on_step=step)
        success = info.get("is_success", 0.0) > 0.5
        outcome = "success" if success else trace.failure(success)
        row = {"episode": seed + k, "outcome": outcome, "steps": n, "first_grasp": trace.first_grasp}
        if outcome == "held_to_the_end":
            row["distance"] = dist[-1]
        elif trace.loss is not None and outcome != "success":
            row["distance"] = dist[trace.loss[2]]
        if outcome in NO_GRASP:  # the arm's approach: the closest it came, and where it first closed
            row["closest"] = min(pose["reach"] for pose in poses)
            if closes:
                row["at_close"] = poses[closes[0]]
        if values and outcome == "opened_off_the_goal":
            row.update(gripper_choice(run.core, states[trace.loss[2]]))
        rows.append(row)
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
    p.add_argument("--values", action="store_true", help="the gripper's values and p(open) where it opened early")
    a = p.parse_args(argv)
    if a.episodes < 1:
        p.error(f"--episodes must be >= 1, got {a.episodes}")
    if not (a.run / CKPT).exists():
        p.error(f"no {CKPT} in {a.run}")
    torch.set_num_threads(1)
    result = diagnose(a.run, a.episodes, a.seed, a.mean_arm, a.values)
    rows = result["rows"]
    print(f"{a.run}: {a.episodes} episodes from seed {a.seed}, arm {'mean' if a.mean_arm else 'sampled'}")
    print(f"{'outcome':22s} {'episodes':>8s} {'first grasp (median step)':>26s} {'distance to goal (median m)':>28s}")
    for outcome in ("success", *FAILURES):
        mine = [r for r in rows if r["outcome"] == outcome]
        if mine:
            grasp, dist = _median([r.get("first_grasp") for r in mine]), _median([r.get("distance") for r in mine])
            print(f"{outcome:22s} {len(mine):8d} {grasp:>26s} {dist:>28s}")
    missed = [r for r in rows if r["outcome"] in NO_GRASP]
    if missed:
        closed = [r["at_close"] for r in missed if "at_close" in r]
        closest = _median([r["closest"] for r in missed])
        line = f"no grasp ({len(missed)} episodes): closest TCP to the grasp pose, median {closest} m"
        if closed:
            off, above, turn = (_median([c[k] for c in closed]) for k in ("off_xy", "above", "turn_deg"))
            line += f"; at the first close ({len(closed)}), median {off} m off horizontally, {above} m above,"
            line += f" {turn} deg off the grasp's orientation"
        print(line)
    early = [r for r in rows if "open_minus_stay" in r]
    if early:
        gap = np.array([r["open_minus_stay"] for r in early])
        p_open = np.array([r["p_open"] for r in early])
        print(
            f"where it opened off the goal ({len(early)} episodes): Q(open) - Q(stay) median {np.median(gap):+.4f}"
            f" (> 0 in {int((gap > 0).sum())}), p(open) median {np.median(p_open):.2f}"
        )
        grasp = np.array([r["grasp_open_minus_stay"] for r in early if "grasp_open_minus_stay" in r])
        if grasp.size:  # the grasp head the gripper does not weigh (lambda_g = 0 in the default)
            print(
                f"  its grasp head there: Q_grasp(open) - Q_grasp(stay) median {np.median(grasp):+.4f}"
                f" (> 0 in {int((grasp > 0).sum())})"
            )
    return result


if __name__ == "__main__":
    main()
