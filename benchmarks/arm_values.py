"""How much a trained run's arm critic tells arm actions apart where the episodes start (docs/design.md §5).

    python benchmarks/arm_values.py RUN_DIR [--episodes 5] [--seed 30000] [--random 64]

At each episode's reset state (the run's sim env, seeds `--seed`, `--seed`+1, ...) the run's critic values
the arm actions: the arm actor's mean action (`policy`), the scripted expert's first action (`expert`),
the policy's with its y component mirrored (`mirrored_y`), zero (`zero`), and the spread (max - min) over
`--random` actions drawn uniformly from the action box. Per head (HARC's task and grasp heads: the arm
critic's ensemble mean; HIL-SERL's one task head). Where the spread is of the order of the values' own
noise the actor's gradient there carries no direction: block's 30k policies drive away from the cube below
the gripper where the task head's spread is ~0.02 (docs/results/screen_pipeline/README.md).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import torch  # noqa: E402

import envs  # noqa: E402
from harc_marl.cli import HelpFormatter  # noqa: E402
from harc_marl.runtime.trainer import CKPT, load_run  # noqa: E402
from trainers.common import make_env  # noqa: E402

ACTIONS = ("policy", "expert", "mirrored_y", "zero")


@torch.no_grad()
def head_values(core, obs: dict, a_c: torch.Tensor) -> dict[str, np.ndarray]:
    """Each head's value of the arm actions a_c (N, 6) at one state `obs` (the env's per-agent dicts), the
    ensemble mean (N,)."""
    joint = {**obs["arm"], **obs["gripper"]}
    n = a_c.shape[0]
    feats = core.features({k: torch.as_tensor(np.repeat(np.asarray(joint[k])[None], n, 0)) for k in core.spec.all_keys})
    method = core.method
    if hasattr(method, "arm_head_values"):  # HARC's critics: one value per head
        values = method.arm_head_values(core, feats, a_c)
        return {head: values[i].numpy() for i, head in enumerate(method.heads)}
    return {"task": core.critics["critic"](feats.z, a_c)[0, :, :, 0].mean(dim=0).numpy()}  # HIL-SERL's arm critic


def probe(run_dir: Path, episodes: int, seed: int, n_random: int) -> list[dict]:
    """One row per episode: every head's value of each named action, and its spread over random actions."""
    run = load_run(run_dir)
    core = run.core.eval()
    if run.cfg.env.backend != "sim":
        raise SystemExit(f"{run_dir}: the expert's action needs the sim (backend {run.cfg.env.backend!r})")
    env = make_env(run.cfg, for_eval=True)
    expert = envs.make_expert(env)
    rng = np.random.default_rng(seed)
    rows = []
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        expert.reset()
        joint = {**obs["arm"], **obs["gripper"]}
        with torch.no_grad():
            feats = core.features({key: torch.as_tensor(np.asarray(joint[key])[None]) for key in core.spec.all_keys})
            own, _ = core.arm_actor.sample(feats.arm, deterministic=True)
        mirrored = own.clone()
        mirrored[0, 1] = -mirrored[0, 1]
        named = torch.cat([own, torch.as_tensor(expert.act()["arm"][None]), mirrored, torch.zeros_like(own)])
        randoms = torch.as_tensor(rng.uniform(-1, 1, (n_random, own.shape[1])).astype(np.float32))
        row = {"episode": seed + k, "policy_action": own[0].numpy(), "expert_action": named[1].numpy()}
        for head, v in head_values(core, obs, named).items():
            row[head] = dict(zip(ACTIONS, v.tolist(), strict=True))
        for head, v in head_values(core, obs, randoms).items():
            row[head]["spread"] = float(v.max() - v.min())
        rows.append(row)
    env.close()
    return rows


def main(argv=None) -> list[dict]:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=HelpFormatter)
    p.add_argument("run", type=Path, help=f"run directory holding {CKPT} (a sim run)")
    p.add_argument("--episodes", type=int, default=5, help="reset states (episode seeds)")
    p.add_argument("--seed", type=int, default=30_000, help="the first episode seed")
    p.add_argument("--random", type=int, default=64, help="random actions for the spread")
    a = p.parse_args(argv)
    if a.episodes < 1 or a.random < 2:
        p.error("--episodes must be >= 1 and --random >= 2")
    if not (a.run / CKPT).exists():
        p.error(f"no {CKPT} in {a.run}")
    torch.set_num_threads(1)
    rows = probe(a.run, a.episodes, a.seed, a.random)
    heads = [h for h in rows[0] if isinstance(rows[0][h], dict)]
    print(f"{a.run}: arm critic at {a.episodes} reset states from seed {a.seed} (ensemble mean per head)")
    print(f"{'episode':>8s} {'head':6s} " + " ".join(f"{c:>10s}" for c in (*ACTIONS, "spread")) + "  policy a_c[:3]")
    for r in rows:
        for h in heads:
            cells = " ".join(f"{r[h][c]:10.3f}" for c in (*ACTIONS, "spread"))
            print(f"{r['episode']:8d} {h:6s} {cells}  {np.round(r['policy_action'][:3], 2)}")
    for h in heads:
        print(
            f"median spread over {a.random} random actions, {h} head: {np.median([r[h]['spread'] for r in rows]):.3f}"
        )
    return rows


if __name__ == "__main__":
    main()
