"""Does --intervention-penalty change the critic targets only where it should? On a run's own policy buffer
and trained critics: r_task with and without the penalty (exactly -C on the takeover rows, 0 elsewhere)
and the critic losses either way.

    python docs/results/screen_pipeline/ivpen_check/tools/penalty_targets.py RUN_DIR STEP
"""

import dataclasses
import sys
from pathlib import Path

import numpy as np
import torch

from harc_marl.agents.base import to_torch
from harc_marl.agents.core import AgentCore
from harc_marl.data.replay import ReplayBuffer
from harc_marl.runtime.trainer import load_run


def main(run_dir: Path, step: int) -> None:
    core = load_run(run_dir).core
    pol = ReplayBuffer.load(run_dir / f"policy_buffer_{step:09d}.npz")
    b = to_torch(pol.sample(4096, np.random.default_rng(1)), "cpu")
    takeover = AgentCore.takeover_steps(b) > 0  # the rows the penalty falls on, as the learner finds them
    stored = b["r_task"][takeover].unique()
    print(f"takeover rows {int(takeover.sum())} of {len(takeover)}; their stored r_task {stored}")
    r_task = {}
    for penalty in (0.0, 0.5):
        core.cfg = dataclasses.replace(core.cfg, intervention_penalty=penalty)
        lb = core.critic_batch(b)
        r_task[penalty] = lb["r_task"].clone()
        torch.manual_seed(0)  # the same next actions for both
        with torch.no_grad():
            losses, _ = core.method.critic_loss(core, lb)
        print(f"penalty {penalty}: critic losses", {k: round(float(v), 6) for k, v in losses.items()})
    d = r_task[0.5] - r_task[0.0]
    print(
        f"r_task change on the takeover rows {d[takeover].unique()}, elsewhere at most "
        f"{float(d[~takeover].abs().max())}"
    )


if __name__ == "__main__":
    torch.set_num_threads(1)
    main(Path(sys.argv[1]), int(sys.argv[2]))
