"""Success rate of each task's scripted expert over seeded episodes (DESIGN §2.4: >= 95%).

python benchmarks/expert_success.py [--env ID ...] [--episodes 100] [--obs state]
python benchmarks/expert_success.py --through-sim-server    # the same, also over the robot protocol (DESIGN §6)

With `--through-sim-server` each task is also served by the sim server on loopback and the expert drives
the real backend's env (client, safety limits, protocol) with the same seeds, beside the in-process sim.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import envs
from harc_marl.cli import HelpFormatter
from harc_marl.runtime.rollout import run_episode


def expert_rate(env_id: str, episodes: int, obs_mode: str, image_size: int, **backend) -> dict:
    env = envs.make(env_id, obs_mode=obs_mode, image_size=image_size, **backend)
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
    p.add_argument("--through-sim-server", action="store_true", help="also run each task through the sim server")
    args = p.parse_args(argv)
    print(f"{'env':24s} {'backend':>12s} {'success':>8s} {'mean steps':>10s} {'time (s)':>9s}  failed seeds")

    def show(r: dict, backend: str) -> None:
        print(
            f"{r['env']:24s} {backend:>12s} {r['success_rate']:8.2%} {r['mean_steps']:10.1f} {r['seconds']:9.1f}  "
            f"{r['failed_seeds']}",
            flush=True,
        )

    for env_id in args.env:
        show(expert_rate(env_id, args.episodes, args.obs, args.image_size), "sim")
        if args.through_sim_server:
            from envs.real.server import ServerThread
            from envs.real.sim_server import build_server

            cameras = "server" if args.obs == "pixels" else None
            with ServerThread(build_server(env_id, camera_size=args.image_size)) as srv:
                r = expert_rate(
                    env_id, args.episodes, args.obs, args.image_size, backend="real", robot_url=srv.url, cameras=cameras
                )
            show(r, "sim server")


if __name__ == "__main__":
    main()
