"""`python -m trainers.record_demos --env ID --episodes 20 --out PATH`: record scripted-expert demos.

Only successful episodes are kept. The file is `harc-demos` v1 (see `harc_marl/data/demos.py`).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import envs
from harc_marl.cli import HelpFormatter, Parser
from trainers.common import record_demos


def writable(out: Path) -> None:
    """Refuse an --out that cannot be written, before the episodes are recorded."""
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        probe = out.with_name(out.name + ".probe")
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as err:
        raise ValueError(f"--out {out}: cannot write there ({err.strerror})") from err


def main(argv=None) -> None:
    p = Parser(
        prog="python -m trainers.record_demos",
        description=__doc__,
        formatter_class=HelpFormatter,
    )
    p.add_argument("--env", required=True, help=f"env id: {', '.join(envs.ENV_IDS)}")
    p.add_argument("--episodes", type=int, default=20, help="successful episodes to record")
    p.add_argument("--out", required=True, help="output .npz path")
    p.add_argument("--obs", default="state", choices=["state", "pixels"], help="observation mode")
    p.add_argument("--image-size", type=int, default=64, help="camera size in pixels mode")
    p.add_argument("--seed", type=int, default=0, help="seed of the episode stream")
    p.add_argument(
        "--gripper-command",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="the commanded gripper state in proprio (env option gripper_command_in_proprio)",
    )
    args = p.parse_args(argv)
    try:
        envs.registry.task_class(args.env)
        if args.episodes < 1:
            raise ValueError(f"--episodes must be >= 1, got {args.episodes}")
        if not 0 <= args.seed < 2**32:
            raise ValueError(f"--seed must be an int in [0, 2**32), got {args.seed}")
        writable(Path(args.out))
    except ValueError as err:
        p.error(str(err))
    options = {"obs_mode": args.obs, "image_size": args.image_size, "gripper_command_in_proprio": args.gripper_command}
    record_demos(args.env, args.episodes, args.out, options, seed=args.seed)


if __name__ == "__main__":
    main()
