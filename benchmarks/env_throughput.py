"""Env steps/s beside the floor measured in the same run (issue: env throughput).

The floor is the same physics substeps stepped raw (`mj_step`, no controller) plus the same camera
renders at the same size, on the same model: what any env built on this scene must pay. The ratio
env / floor says how much the env's own work (controller, observations, checks) costs on top.

    python benchmarks/env_throughput.py [--env ID ...] [--steps 300]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

import envs  # noqa: E402
from harc_marl.cli import HelpFormatter

MODES = (("state", None), ("pixels", 64), ("pixels", 128))


def env_rate(env, steps: int, rng: np.random.Generator) -> float:
    env.reset(seed=0)
    start = time.perf_counter()
    for _ in range(steps):
        action = {"arm": rng.uniform(-1, 1, 6).astype(np.float32), "gripper": int(rng.integers(3))}
        env.step(action)
        if not env.agents:
            env.reset()
    return steps / (time.perf_counter() - start)


def floor_rate(env, steps: int, image_size: int | None) -> float:
    robot = env.robot
    cams = [*env.task.config.scene_cameras, robot.wrist_camera] if image_size else []
    m, d = robot.model, robot.data
    start = time.perf_counter()
    for _ in range(steps):
        for _ in range(robot.n_substeps):
            mujoco.mj_step(m, d)
        for cam in cams:
            robot.render(cam, image_size, image_size)
    return steps / (time.perf_counter() - start)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=HelpFormatter)
    p.add_argument("--env", nargs="*", default=list(envs.ENV_IDS), help="env ids (default: all)")
    p.add_argument("--steps", type=int, default=300, help="control steps per measurement")
    p.add_argument("--repeats", type=int, default=3, help="alternating env/floor repeats (best of)")
    args = p.parse_args(argv)
    rng = np.random.default_rng(0)
    print(f"{'env':24s} {'mode':>11s} {'env steps/s':>12s} {'floor steps/s':>14s} {'env/floor':>10s}")
    for env_id in args.env:
        for obs_mode, size in MODES:
            env = envs.make(env_id, obs_mode=obs_mode, image_size=size or 64)
            env_rate(env, 20, rng)  # warm up renderers
            floor_rate(env, 5, size)
            e = f = 0.0
            for _ in range(args.repeats):  # interleave so machine noise hits both alike
                e = max(e, env_rate(env, args.steps, rng))
                f = max(f, floor_rate(env, args.steps, size))
            env.close()
            mode = obs_mode if size is None else f"{obs_mode}@{size}"
            print(f"{env_id:24s} {mode:>11s} {e:12.1f} {f:14.1f} {e / f:10.2f}")


if __name__ == "__main__":
    main()
