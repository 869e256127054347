"""Success rate of each task's scripted expert over seeded episodes (DESIGN §2.4: >= 95%).

python benchmarks/expert_success.py [--env ID ...] [--episodes 100] [--obs state]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import envs
from harc_marl.cli import HelpFormatter
from harc_marl.rollout import run_episode


def expert_rate(env_id: str, episodes: int, obs_mode: str, image_size: int) -> dict:
    env = envs.make(env_id, obs_mode=obs_mode, image_size=image_size)
    expert = envs.make_expert(env)
    successes, lengths, failed = 0, [], []
    start = time.perf_counter()
    for seed in range(episodes):
        info, steps = run_episode(env, lambda obs, info: expert.act(), seed, on_reset=lambda obs, info: expert.reset())
        ok = bool(info["is_success"])
        successes += ok
        lengths.append(steps)
        if not ok:
            failed.append(seed)
    env.close()
    return {
        "env": env_id,
        "episodes": episodes,
        "success_rate": successes / episodes,
        "mean_steps": float(np.mean(lengths)),
        "failed_seeds": failed,
        "seconds": time.perf_counter() - start,
    }


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=HelpFormatter)
    p.add_argument("--env", nargs="*", default=list(envs.ENV_IDS), help="env ids (default: all)")
    p.add_argument("--episodes", type=int, default=100, help="seeded episodes per env (seeds 0..N-1)")
    p.add_argument("--obs", default="state", choices=["state", "pixels"], help="observation mode")
    p.add_argument("--image-size", type=int, default=64, help="camera size in pixels mode")
    args = p.parse_args(argv)
    print(f"{'env':24s} {'success':>8s} {'mean steps':>10s} {'time (s)':>9s}  failed seeds")
    for env_id in args.env:
        r = expert_rate(env_id, args.episodes, args.obs, args.image_size)
        print(
            f"{r['env']:24s} {r['success_rate']:8.2%} {r['mean_steps']:10.1f} {r['seconds']:9.1f}  {r['failed_seeds']}"
        )


if __name__ == "__main__":
    main()
