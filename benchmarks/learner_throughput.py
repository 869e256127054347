"""Learner speed: critic steps/s and full iterations/s at batch 256, beside a plain eager reference.

Both sides run the *same* HARC update (same losses, schedule, batch) in the same process, alternating,
on the current device. The reference is what one would write first: one `nn.Sequential` per ensemble
member called in a Python loop, fp32, default memory format. The optimized side is the library's
default agent (vectorized ensemble: one batched matmul per layer for all heads x members), plus, for
pixel inputs, bfloat16 autocast with channels-last convolutions, and optionally `torch.compile`.

    python benchmarks/learner_throughput.py [--modes state pixels64 pixels128] [--compile] [--device auto]

A third column runs the optimized side with the plain (for-each) Adam, so the fused-Adam gain is
measured side by side. Set the thread count with --threads (default 1, the trainer's default).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from torch import nn

from harc_marl.agents import AgentCore, AgentSpec
from harc_marl.agents.core import resolve_device
from harc_marl.cli import HelpFormatter
from harc_marl.config import AgentConfig
from harc_marl.nets import mlp

MODES = {
    "state": AgentSpec(
        {"scene_state": (6,), "wrist_state": (3,), "proprio": (17,)},
        ("proprio", "scene_state", "wrist_state"),
        ("proprio", "wrist_state"),
    ),
    "pixels64": AgentSpec(
        {"side": (64, 64, 3), "wrist": (64, 64, 3), "proprio": (17,)},
        ("proprio", "side", "wrist"),
        ("proprio", "wrist"),
    ),
    "pixels128": AgentSpec(
        {"side": (128, 128, 3), "wrist": (128, 128, 3), "proprio": (17,)},
        ("proprio", "side", "wrist"),
        ("proprio", "wrist"),
    ),
}


class LoopCritic(nn.Module):
    """Reference critic: one plain MLP per (head, member), evaluated in a Python loop."""

    def __init__(self, feature_dim, action_dim, heads, ensemble, hidden, num_outputs, norm):
        super().__init__()
        self.heads, self.ensemble, self.num_outputs = heads, ensemble, num_outputs
        self.members = nn.ModuleList(
            mlp(feature_dim + action_dim, hidden, num_outputs, norm) for _ in range(len(heads) * ensemble)
        )

    def forward(self, z, a_c):
        x = torch.cat([z, a_c], dim=-1)
        q = torch.stack([m(x) for m in self.members])
        return q.reshape(len(self.heads), self.ensemble, z.shape[0], self.num_outputs)


def make_batch(spec: AgentSpec, n: int, rng: np.random.Generator) -> dict:
    def obs():
        return {
            k: (
                rng.integers(0, 256, (n, *s), dtype=np.uint8)
                if len(s) == 3
                else rng.normal(size=(n, *s)).astype(np.float32)
            )
            for k, s in spec.obs_shapes.items()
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


def reference_core(spec: AgentSpec, device) -> AgentCore:
    """The default agent with its vectorized critic and target swapped for `LoopCritic`s."""
    core = AgentCore(spec, AgentConfig(), device)
    c, cfg = core.critics["critic"], core.cfg

    def loop_critic() -> LoopCritic:
        dims = (core.encoder.dim(spec.all_keys), spec.action_dim)
        return LoopCritic(*dims, c.heads, c.ensemble, cfg.hidden_dim, c.num_outputs, cfg.norm).to(device)

    core.critics["critic"] = loop_critic()
    core.target_critics["critic"] = loop_critic().requires_grad_(False)
    core.target_critics["critic"].load_state_dict(core.critics["critic"].state_dict())
    core._online = list(core.encoder.parameters()) + list(core.critics.parameters())
    core._target = list(core.target_encoder.parameters()) + list(core.target_critics.parameters())
    core.opt_critic = torch.optim.Adam([*core.encoder.parameters(), *core.critics.parameters()], lr=cfg.critic_lr)
    return core


def optimized_core(spec: AgentSpec, device, compile_: bool, fused_adam: bool = True) -> AgentCore:
    cfg = AgentConfig(bf16_autocast=bool(spec.image_keys), compile=compile_, fused_adam=fused_adam)
    return AgentCore(spec, cfg, device)


def _sync(device):
    if device.type == "cuda":
        torch.cuda.synchronize()


def rate(fn, n: int, device) -> float:
    _sync(device)
    start = time.perf_counter()
    for _ in range(n):
        fn()
    _sync(device)
    return n / (time.perf_counter() - start)


def measure(core: AgentCore, batches: list, n: int, device) -> tuple[float, float]:
    from harc_marl.agents.core import to_torch

    i = [0]

    def sample():
        i[0] += 1
        return batches[i[0] % len(batches)]

    def critic_only():
        core.critic_step(core.augment(to_torch(sample(), device)))

    critic = rate(critic_only, n, device)
    full = rate(lambda: core.update(sample), max(1, n // 2), device)
    return critic, full


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=HelpFormatter)
    p.add_argument("--modes", nargs="*", default=list(MODES), choices=list(MODES), help="input kinds to measure")
    p.add_argument("--device", default="auto", choices=["auto", "cpu", "cuda"], help="torch device")
    p.add_argument("--compile", action="store_true", help="also torch.compile the optimized side's MLPs")
    p.add_argument("--steps", type=int, default=0, help="critic steps per measurement (0: by mode)")
    p.add_argument("--repeats", type=int, default=2, help="alternating reference/optimized rounds (best of)")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads (0: torch's default)")
    args = p.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    device = resolve_device(args.device)
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    name = torch.cuda.get_device_name(0) if device.type == "cuda" else f"cpu, {torch.get_num_threads()} threads"
    print(f"device: {name}; batch 256; critic = 2 heads x 2 members, 256 x 256")
    print(f"{'mode':10s} {'':10s} {'ref /s':>8s} {'unfused':>8s} {'ours /s':>8s} {'ours/ref':>9s} {'fused gain':>10s}")
    for mode in args.modes:
        spec = MODES[mode]
        n = args.steps or {"state": 40, "pixels64": 6, "pixels128": 2}[mode] * (10 if device.type == "cuda" else 1)
        batches = [make_batch(spec, 256, rng) for _ in range(3)]
        cores = {
            "ref": reference_core(spec, device),
            "unfused": optimized_core(spec, device, args.compile, fused_adam=False),
            "ours": optimized_core(spec, device, args.compile),
        }
        for core in cores.values():
            measure(core, batches, 2, device)  # warm-up (and compilation)
        best = {key: [0.0, 0.0] for key in cores}
        for _ in range(args.repeats):
            for key, core in cores.items():
                c, f = measure(core, batches, n, device)
                best[key] = [max(best[key][0], c), max(best[key][1], f)]
        for j, what in enumerate(("critic step", "iteration")):
            r, u, o = best["ref"][j], best["unfused"][j], best["ours"][j]
            print(f"{mode:10s} {what:10s} {r:8.2f} {u:8.2f} {o:8.2f} {o / r:9.2f} {o / u:10.2f}")


if __name__ == "__main__":
    main()
