"""Does a run's gripper actor follow its critic (docs/design.md §3.3, §5)?

HARC's gripper is a discrete SAC actor: its loss sum_d p(d) (alpha_d log p(d) - Q(s, d)) is least at
p* = softmax(Q / alpha_d), the values Q being those it climbs (`core.gripper_values`: its own critic's for
the default). On the run's own replay states (the policy and demo buffers its checkpoint names) this reads
how often the actor's greedy choice is its critic's, and where it is not; then it trains a copy of the
actor `--steps` more steps against the frozen critic and encoder (the same loss and temperature, Adam at
the run's gripper lr, batches half policy and half demo states) and reads again, on policy states held
out of those batches. If the agreement rises, the actor *lags* its critic: it can follow from its own
inputs and has not. A fresh actor trained so (from the gripper's inputs, and from every key as the critic
sees them) says what the inputs allow. HIL-SERL's gripper acts greedily on its own critic: nothing to read.

    python benchmarks/gripper_lag.py RUN_DIR [--steps 2000] [--held-out 4000] [--seed 0]

Bands: the critic's Q(open) - Q(stay) at the states where the command is closed (the release decision);
"argmax open" is the share of them where the gripper would open (greedy, as it is evaluated).
"""

from __future__ import annotations

import argparse
import copy
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F  # noqa: N812

from harc_marl.agents.base import OPEN, STAY
from harc_marl.agents.nets import GripperActor
from harc_marl.cli import HelpFormatter
from harc_marl.data.checkpoint import load_run_checkpoint
from harc_marl.data.replay import ReplayBuffer
from harc_marl.runtime.trainer import CKPT, load_run

# the critic's Q(open) - Q(stay) bands read at the closed-command states (the values' scale: r_task in {0, 1})
BANDS = ((-np.inf, -0.05), (-0.05, -0.01), (-0.01, 0.0), (0.0, 0.01), (0.01, 0.05), (0.05, np.inf))


def buffer_states(run_dir: Path) -> dict[str, dict[str, np.ndarray]]:
    """Every stored transition's s of the run's policy and demo buffers (the checkpoint's own files)."""
    names = load_run_checkpoint(run_dir / CKPT, map_location="cpu")["buffers"]
    return {part: ReplayBuffer.load(run_dir / names[part]).transitions()["obs"] for part in ("policy", "demo")}


def agreement(core, probs: torch.Tensor, values: torch.Tensor, closed: torch.Tensor) -> dict:
    """The actor's greedy choice against its critic's (the argmax of the values it climbs), overall, at the
    closed-command states and per band of the critic's open-minus-stay gap there."""
    agree = (probs.argmax(-1) == values.argmax(-1)).float()
    gap = values[:, OPEN] - values[:, STAY]
    p_star = F.softmax(values / core.alpha_d().detach(), dim=-1)
    out = {
        "agree": float(agree.mean()),
        "agree_closed": float(agree[closed].mean()) if closed.any() else float("nan"),
        "tv": float(0.5 * (probs - p_star).abs().sum(-1).mean()),  # total variation from its loss's optimum
        "bands": [],
    }
    for lo, hi in BANDS:
        m = closed & (gap >= lo) & (gap < hi)
        n = int(m.sum())
        out["bands"].append(
            {
                "band": (lo, hi),
                "states": n,
                "argmax_open": float((probs[m].argmax(-1) == OPEN).float().mean()) if n else float("nan"),
                "p_star_open": float(p_star[m, OPEN].mean()) if n else float("nan"),
            }
        )
    return out


def distill(core, actor: torch.nn.Module, inputs, train: dict, steps: int, batch: int, rng) -> torch.nn.Module:
    """`steps` Adam steps of the gripper's own loss against the frozen critic and encoder; each batch half
    policy (`train["policy"]`) and half demo states. `inputs(features)` is what the actor reads."""
    opt = torch.optim.Adam(actor.parameters(), lr=core.cfg.gripper_lr)
    half = batch // 2
    for _ in range(steps):
        obs = {}
        for part, n in (("policy", half), ("demo", batch - half)):
            i = rng.integers(0, len(next(iter(train[part].values()))), n)
            for k, v in train[part].items():
                obs.setdefault(k, []).append(v[i])
        with torch.no_grad():
            f = core.features({k: torch.as_tensor(np.concatenate(v)) for k, v in obs.items()})
            q = core.method.gripper_values(core, f)
        logp = F.log_softmax(actor(inputs(f)), dim=-1)
        loss = core.method.gripper_objective(core, logp.exp(), logp, q)[0]["gripper"]  # the trainer's own loss
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    return actor


def measure(run_dir: Path, steps: int, held_out: int, seed: int, fresh: bool = True) -> dict:
    """The run's actor, the run's actor after `steps` more, and (`fresh`) fresh actors after `steps`,
    each read on `held_out` policy states no batch drew from."""
    run = load_run(run_dir)
    core = run.core.eval()
    if core.method.gripper_is_critic:
        raise SystemExit(f"{run_dir}: the gripper acts greedily on its own critic (method {run.cfg.agent.method})")
    states = buffer_states(run_dir)
    rng = np.random.default_rng(seed)
    n_policy = len(next(iter(states["policy"].values())))
    if not 0 < held_out < n_policy:
        raise SystemExit(f"--held-out must be in [1, {n_policy - 1}] (the policy buffer's {n_policy} states)")
    order = rng.permutation(n_policy)
    held = {k: torch.as_tensor(v[order[:held_out]]) for k, v in states["policy"].items()}
    train = {"policy": {k: v[order[held_out:]] for k, v in states["policy"].items()}, "demo": states["demo"]}
    with torch.no_grad():
        f = core.features(held)
        values = core.method.gripper_values(core, f)
    closed = held["proprio"][:, -1] > 0.5  # the gripper command, the proprio's last entry
    torch.manual_seed(seed)

    def read(actor, inputs) -> dict:
        with torch.no_grad():
            return agreement(core, F.softmax(actor(inputs(f)), dim=-1), values, closed)

    def own(x):
        return x.gripper

    out = {"held_out": held_out, "closed": int(closed.sum()), "alpha_d": float(core.alpha_d().detach())}
    out["run"] = read(core.gripper, own)
    out["more_steps"] = read(
        distill(core, copy.deepcopy(core.gripper), own, train, steps, core.cfg.batch_size, rng), own
    )
    if fresh:
        hidden, norm = core.cfg.hidden_dim, core.cfg.norm
        for name, inputs in (("fresh_own_keys", own), ("fresh_all_keys", lambda x: x.z)):
            actor = GripperActor(inputs(f).shape[1], hidden, norm, core.spec.num_gripper_actions)
            out[name] = read(distill(core, actor, inputs, train, steps, core.cfg.batch_size, rng), inputs)
    return out


ROWS = {
    "run": "the run's actor",
    "more_steps": "its copy, {steps} more steps",
    "fresh_own_keys": "a fresh actor, its keys, {steps}",
    "fresh_all_keys": "a fresh actor, every key, {steps}",
}


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=HelpFormatter)
    p.add_argument("run", type=Path, help=f"run directory holding {CKPT} and the buffers it names")
    p.add_argument("--steps", type=int, default=2000, help="actor steps against the frozen critic")
    p.add_argument("--held-out", type=int, default=4000, help="policy states read, never trained on")
    p.add_argument("--seed", type=int, default=0, help="seed of the held-out draw, the batches and the fresh actors")
    p.add_argument("--no-fresh", action="store_true", help="leave out the fresh actors")
    a = p.parse_args(argv)
    if a.steps < 0:
        p.error(f"--steps must be >= 0, got {a.steps}")
    if not (a.run / CKPT).exists():
        p.error(f"no {CKPT} in {a.run}")
    torch.set_num_threads(1)
    out = measure(a.run, a.steps, a.held_out, a.seed, fresh=not a.no_fresh)
    print(
        f"{a.run}: {a.held_out} held-out policy states ({out['closed']} with the command closed),"
        f" alpha_d {out['alpha_d']:.4f}"
    )
    bands = "  ".join(f"[{lo:+.2f},{hi:+.2f})" for lo, hi in BANDS)
    print(
        f"{'actor':36s} {'agree':>6s} {'closed':>6s} {'TV p*':>6s}   argmax open at closed states,"
        f" by Q(open)-Q(stay): {bands}"
    )
    for key, label in ROWS.items():
        if key in out:
            r = out[key]
            cells = "  ".join(
                f"{b['argmax_open']:.2f}/{b['states']:<5d}" if b["states"] else f"{'-':>10s}" for b in r["bands"]
            )
            print(
                f"{label.format(steps=a.steps):36s} {r['agree']:6.3f} {r['agree_closed']:6.3f} {r['tv']:6.3f}   {cells}"
            )
    print("p*(open) by band (the loss's optimum): " + "  ".join(f"{b['p_star_open']:.2f}" for b in out["run"]["bands"]))
    return out


if __name__ == "__main__":
    main()
