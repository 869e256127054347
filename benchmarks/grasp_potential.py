"""Does the grasp potential mean "an object is held"? Phi in fake and real grasps, per task (DESIGN §2.3).

    python benchmarks/grasp_potential.py [--env ID ...] [--seeds 20]

Each case is driven through the env's own actions (so "pressed onto the table" goes as far as the
workspace box and tilt limits allow) on seeded episodes, and reports the largest Phi reached over its
last steps, as mean and min over the seeds:
  open in air; closed in air; closed and pressed onto the table away from the objects (level, and
  tilted to the env's roll or pitch limit; closing before or after touching down, whichever is worse);
  closed with the TCP 5 cm beside each object at its grasp height (worst of four sides; a finger may
  then press on a large object from one side); and the scripted expert's grasp of each object
  (Phi averaged over the steps it holds the object, >= 3 steps after the grasp closed).
Targets: every fake case <= 0.1, every expert grasp >= 0.9. The last column is the same potential
without the two-finger contact test (`grasp_needs_contact`), i.e. from the gripper's own readings only,
as a real robot would compute it.
"""

from __future__ import annotations

import argparse

import numpy as np

import envs
from envs.geometry import euler_xyz_to_mat, rotation_error, yaw_mat
from envs.interfaces import CLOSE, OPEN, STAY
from harc_marl.cli import HelpFormatter
from harc_marl.runtime.rollout import run_episode

FAKE_TARGET, REAL_TARGET = 0.1, 0.9


def _action(env, pos, mat, gripper: int) -> dict:
    cfg, robot = env.task.config, env.robot
    dpos = (np.asarray(pos) - robot.tcp_pos) / cfg.action_pos_scale
    drot = rotation_error(mat, robot.tcp_mat) / cfg.action_rot_scale
    return {"arm": np.clip(np.concatenate([dpos, drot]), -1, 1).astype(np.float32), "gripper": np.int64(gripper)}


def _drive(env, pos, mat, gripper: int, steps: int) -> list[tuple[float, float]]:
    """Step toward a pose; per step (Phi, the sensor-only Phi a real gripper could report)."""
    phis = []
    for _ in range(steps):
        if not env.agents:
            break
        _, _, _, _, infos = env.step(_action(env, pos, mat, gripper))
        phis.append((infos["arm"]["next_potential"], env.task.grasp_potential(needs_contact=False)))
    return phis


def _worst(phis: list[tuple[float, float]]) -> tuple[float, float]:
    return max(p for p, _ in phis), max(q for _, q in phis)


def _empty_spot(env) -> np.ndarray:
    """The workspace point (inside the reach) farthest from every object and from the target (a container
    or marker is not the table)."""
    cfg, task = env.task.config, env.task
    xs = np.linspace(cfg.workspace_low[0] + 0.03, cfg.workspace_high[0] - 0.03, 13)
    ys = np.linspace(cfg.workspace_low[1] + 0.03, cfg.workspace_high[1] - 0.03, 13)
    objects = [task.object_pos(i)[:2] for i in range(len(task.object_ids))] + [task.target_pos()[:2]]
    best, spot = -1.0, None
    for x in xs:
        for y in ys:
            if np.hypot(x, y) > cfg.max_reach - 0.03:
                continue
            d = min(np.linalg.norm(np.array([x, y]) - o) for o in objects)
            if d > best:
                best, spot = d, np.array([x, y, cfg.workspace_low[2]])
    return spot


def _touches_object(env) -> bool:
    return any(env.robot.contacts_with_fingers(b) > 0 for b in env.task.object_ids)


def _grasps_object(env) -> bool:
    return any(env.robot.contacts_with_fingers(b) == 2 for b in env.task.object_ids)


def fake_cases(env, seed: int) -> dict[str, float]:
    """(Phi, sensor-only Phi), max over the last 5 steps, of each fake case on one seeded episode."""
    cfg, out = env.task.config, {}
    env.reset(seed=seed)
    out["open in air"] = _worst(_drive(env, env.robot.tcp_pos, env.robot.tcp_mat, STAY, 8)[-5:])
    env.reset(seed=seed)
    out["closed in air"] = _worst(_drive(env, env.robot.tcp_pos, env.robot.tcp_mat, CLOSE, 12)[-5:])
    for name, rpy in (
        ("pressed on table, level", [(0, 0, 0)]),
        ("pressed on table, tilted", [(cfg.max_tilt, 0, 0), (-cfg.max_tilt, 0, 0), (0, cfg.max_tilt, 0)]),
    ):
        worst = (0.0, 0.0)
        for angles in rpy:
            for close_first in (True, False):
                env.reset(seed=seed)
                spot, mat = _empty_spot(env), euler_xyz_to_mat(angles) @ env.home_mat
                below = spot - np.array([0.0, 0.0, 0.1])
                if close_first:
                    _drive(env, spot + np.array([0, 0, 0.12]), mat, CLOSE, 15)
                    phis = _drive(env, below, mat, CLOSE, 20)
                else:
                    _drive(env, spot + np.array([0, 0, 0.12]), mat, OPEN, 15)
                    _drive(env, below, mat, OPEN, 15)
                    phis = _drive(env, below, mat, CLOSE, 15)
                if not _touches_object(env):
                    worst = tuple(map(max, zip(worst, _worst(phis[-5:]), strict=True)))
        out[name] = worst
    return out


def beside_cases(env, seed: int) -> dict[str, float]:
    """(Phi, sensor-only Phi) closed with the TCP 5 cm beside each object at its grasp height, worst over
    four sides; a side where both fingers end up on the object (a long banana, a pot's rim) is a grasp,
    not "beside", and is left out."""
    out = {}
    env.reset(seed=seed)
    for i in range(len(env.task.object_ids)):
        worst = (0.0, 0.0)
        for side in range(4):
            env.reset(seed=seed)
            grasp, yaw = env.task.grasp_pose(i)
            mat = yaw_mat(yaw) @ env.home_mat
            direction = yaw_mat(yaw + side * np.pi / 2)[:, 0]
            pos = grasp + 0.05 * direction
            _drive(env, pos + np.array([0, 0, 0.1]), mat, OPEN, 15)
            _drive(env, pos, mat, OPEN, 10)
            phis = _drive(env, pos, mat, CLOSE, 10)
            if not _grasps_object(env):
                worst = tuple(map(max, zip(worst, _worst(phis[-5:]), strict=True)))
        out[f"closed 5 cm beside {_object_label(env, i)}"] = worst
    return out


def _object_label(env, i: int) -> str:
    return env.task.object_names()[i].rstrip("/").replace("_", " ")


def expert_grasps(env, seed: int) -> dict[str, float]:
    """Mean Phi over the steps the scripted expert holds each object (>= 3 steps after it closed)."""
    expert = envs.make_expert(env)
    held: dict[int, list[tuple[float, float]]] = {}
    streak, active = [0], [0]

    def act(obs, info):
        active[0] = env.task.active_object()
        return expert.act()

    def record(obs, action, rewards, terminated, truncated, info):
        streak[0] = streak[0] + 1 if env.agents and env.task.is_grasped() else 0
        if streak[0] > 3:
            held.setdefault(active[0], []).append((info["next_potential"], env.task.grasp_potential(False)))

    run_episode(env, act, seed, on_reset=lambda obs, info: expert.reset(), on_step=record)
    return {f"expert grasp of {_object_label(env, i)}": tuple(np.mean(v, axis=0)) for i, v in sorted(held.items())}


def measure(env_id: str, seeds: int) -> dict[str, np.ndarray]:
    """case -> array (seeds, 2) of (Phi, sensor-only Phi)."""
    env = envs.make(env_id, obs_mode="state")
    rows: dict[str, list[tuple[float, float]]] = {}
    for seed in range(seeds):
        for case in (fake_cases(env, seed), beside_cases(env, seed), expert_grasps(env, seed)):
            for k, v in case.items():
                rows.setdefault(k, []).append(v)
    env.close()
    return {k: np.array(v, dtype=float) for k, v in rows.items()}


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=HelpFormatter)
    p.add_argument("--env", nargs="*", default=list(envs.ENV_IDS), help="env ids (default: all)")
    p.add_argument("--seeds", type=int, default=20, help="seeded episodes per case (seeds 0..N-1)")
    args = p.parse_args(argv)
    results, ok = {}, True
    print(
        "| env | case | Phi mean | Phi min | Phi max | target | met | sensor-only Phi max |\n"
        "|---|---|---|---|---|---|---|---|"
    )
    for env_id in args.env:
        results[env_id] = measure(env_id, args.seeds)
        for case, both in results[env_id].items():
            v, sensor_only = both[:, 0], both[:, 1]
            real = case.startswith("expert")
            met = (v.min() >= REAL_TARGET) if real else (v.max() <= FAKE_TARGET)
            ok &= bool(met)
            target = f">= {REAL_TARGET}" if real else f"<= {FAKE_TARGET}"
            print(
                f"| `{env_id}` | {case} | {v.mean():.3f} | {v.min():.3f} | {v.max():.3f} | {target} | "
                f"{'yes' if met else 'NO'} | {sensor_only.max():.3f} |",
                flush=True,
            )
    print(f"all targets met: {ok}")
    return results


if __name__ == "__main__":
    main()
