"""`python -m trainers.evaluate --run DIR`: evaluate a run's checkpoint without interventions (DESIGN §5).

Prints success over N episodes with the arm sampled and the gripper greedy, and with the arm's mean, and
for the sampled episodes what they reached (`outcome/*`) and how the failed ones failed (`failure/*`).
"""

from __future__ import annotations

import json
from pathlib import Path

import torch

from harc_marl.agents import Policy
from harc_marl.agents.core import resolve_device
from harc_marl.cli import HelpFormatter, Parser
from harc_marl.config import RunConfig
from harc_marl.runtime.trainer import CKPT, evaluate, load_run
from trainers.common import make_env


def load_policy(run_dir: Path, device: str = "cpu") -> tuple[Policy, RunConfig]:
    run = load_run(run_dir, device)
    return run.policy, run.cfg


def main(argv=None) -> dict:
    p = Parser(prog="python -m trainers.evaluate", description=__doc__, formatter_class=HelpFormatter)
    p.add_argument("--run", required=True, help="run directory holding checkpoint.pt")
    p.add_argument("--episodes", type=int, default=20, help="evaluation episodes")
    p.add_argument("--seed", type=int, default=20_000, help="first evaluation episode seed")
    p.add_argument("--device", default="auto", choices=["auto", "cpu", "cuda"], help="torch device")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads (0: torch's default)")
    args = p.parse_args(argv)
    if args.episodes < 1:
        p.error(f"--episodes must be >= 1, got {args.episodes}")
    if not (Path(args.run) / CKPT).exists():
        p.error(f"no {CKPT} in {args.run}")
    if args.threads:
        torch.set_num_threads(args.threads)
    device = resolve_device(args.device)
    policy, cfg = load_policy(Path(args.run), device)
    env = make_env(cfg)
    sampled = evaluate(policy, env, args.episodes, args.seed)
    det = evaluate(policy, env, args.episodes, args.seed, deterministic_arm=True)
    env.close()
    result = {
        "run": str(args.run),
        "env": cfg.train.env,
        "episodes": args.episodes,
        "success_rate": sampled["success_rate"],
        "success_rate_deterministic_arm": det["success_rate"],
        # what the sampled-arm episodes reached and how the failed ones failed (harc_marl/runtime/outcomes.py)
        **{k: v for k, v in sampled.items() if k.startswith(("outcome/", "failure/"))},
    }
    print(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
