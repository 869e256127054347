"""One process's learner iterations/s: the default agent of whichever `harc_marl` this interpreter imports,
on synthetic batches of 256 (`--batch`; docs/design.md §7). `learner_throughput.py --against REV` runs it once per
checkout, alternately, so another commit's learner is timed beside this one's on the same load.

    PYTHONPATH=CHECKOUT python benchmarks/learner_rate.py --mode state --steps 20

Prints one JSON line: {"iterations_per_s", "cpu_ms_per_iteration" (the process's own CPU time, less
sensitive to what runs beside it than the wall clock), "harc_marl" (the package file it timed), ...}. It reads only
what every commit's agent has had (`AgentCore(spec, AgentConfig(...), device).update(sample)`), and its
batches carry the union of the batch keys, so an older checkout takes them as they are. `--critics v8`
(the default) times the critics every commit before config version 9 ran by default (E 2, the target's
min over both, float32 matmuls: the fields a checkout has are set so, one without them had those), so
two checkouts are timed on the same math; `--critics default` times the checkout's own default.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

# the observation layouts the learner benchmarks time: shapes, arm keys, gripper keys
MODE_LAYOUTS = {
    "state": (
        {"scene_state": (6,), "wrist_state": (3,), "proprio": (17,)},
        ("proprio", "scene_state", "wrist_state"),
        ("proprio", "wrist_state"),
    ),
    "pixels64": (
        {"side": (64, 64, 3), "wrist": (64, 64, 3), "proprio": (17,)},
        ("proprio", "side", "wrist"),
        ("proprio", "wrist"),
    ),
    "pixels128": (
        {"side": (128, 128, 3), "wrist": (128, 128, 3), "proprio": (17,)},
        ("proprio", "side", "wrist"),
        ("proprio", "wrist"),
    ),
}


def make_batch(obs_shapes: dict, n: int, rng: np.random.Generator) -> dict:
    """A replay batch of `n` random transitions with every key the learner reads (images as uint8)."""

    def obs():
        return {
            k: (
                rng.integers(0, 256, (n, *s), dtype=np.uint8)
                if len(s) == 3
                else rng.normal(size=(n, *s)).astype(np.float32)
            )
            for k, s in obs_shapes.items()
        }

    return {
        "obs": obs(),
        "next_obs": obs(),
        "a_c": rng.uniform(-1, 1, (n, 6)).astype(np.float32),
        "a_d": rng.integers(0, 3, n),
        "r_task": (rng.random(n) < 0.05).astype(np.float32),
        "potential": rng.random(n).astype(np.float32),
        "next_potential": rng.random(n).astype(np.float32),
        "switch_penalty": np.zeros(n, np.float32),
        "terminated": rng.random(n) < 0.05,
        "truncated": np.zeros(n, bool),
        "intervened": np.zeros(n, bool),
    }


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Defaults shown, the docstring as written (harc_marl.cli's, which an older checkout may not have)."""


V8_CRITICS = {"ensemble_size": 2, "target_subset": 0, "critic_matmul": "float32"}


def critic_pins(critics: str) -> dict:
    """The AgentConfig fields `--critics` sets, among those this checkout's AgentConfig has."""
    import dataclasses

    from harc_marl.config import AgentConfig

    if critics == "default":
        return {}
    have = {f.name for f in dataclasses.fields(AgentConfig)}
    return {k: v for k, v in V8_CRITICS.items() if k in have}


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=HelpFormatter)
    p.add_argument("--mode", default="state", choices=list(MODE_LAYOUTS), help="input kind")
    p.add_argument("--steps", type=int, default=20, help="learner iterations per measurement")
    p.add_argument("--warmup", type=int, default=5, help="iterations before the measurement")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    p.add_argument(
        "--batch", type=int, default=256, help="transitions per batch (a small one leaves the per-iteration fixed cost)"
    )
    p.add_argument(
        "--critics", default="v8", choices=["v8", "default"], help="v8: E 2, min of all, float32 (the same math)"
    )
    args = p.parse_args(argv)
    if args.batch < 1:
        p.error(f"--batch must be >= 1, got {args.batch}")
    import torch

    import harc_marl
    from harc_marl.agents import AgentCore, AgentSpec
    from harc_marl.config import AgentConfig

    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    shapes, arm_keys, gripper_keys = MODE_LAYOUTS[args.mode]
    core = AgentCore(AgentSpec(shapes, arm_keys, gripper_keys), AgentConfig(**critic_pins(args.critics)), "cpu")
    batches = [make_batch(shapes, args.batch, rng) for _ in range(3)]
    calls = [0]

    def sample():
        calls[0] += 1
        return batches[calls[0] % len(batches)]

    for _ in range(args.warmup):
        core.update(sample)
    start, cpu = time.perf_counter(), time.process_time()
    for _ in range(args.steps):
        core.update(sample)
    out = {
        "iterations_per_s": args.steps / (time.perf_counter() - start),
        "cpu_ms_per_iteration": 1e3 * (time.process_time() - cpu) / args.steps,  # this process's CPU time only
        "batch": args.batch,
        "harc_marl": harc_marl.__file__,
        "mode": args.mode,
        "steps": args.steps,
        "critics": args.critics,
        "ensemble_size": getattr(getattr(core, "cfg", None), "ensemble_size", None),
    }
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
