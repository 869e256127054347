"""Learner speed: critic steps/s and full iterations/s at batch 256, beside a plain eager reference.

Both sides run the *same* HARC update (same losses, schedule, batch) in the same process, alternating,
on the current device. The reference is what one would write first: one `nn.Sequential` per ensemble
member called in a Python loop, fp32, default memory format. The optimized side is the library's
default agent (vectorized ensemble: one batched matmul per layer for all heads x members), plus, for
pixel inputs on a GPU or a CPU with a bf16 kernel, bfloat16 autocast with channels-last convolutions
(without a kernel they stay float32: autocast is ~7x slower there), and optionally `torch.compile`.

    python benchmarks/learner_throughput.py [--modes state pixels64 pixels128] [--compile] [--device auto]

A third column runs the optimized side with the plain (for-each) Adam, so the fused-Adam gain is
measured side by side. Set the thread count with --threads (default 1, the trainer's default).

`--methods harc,hilserl,...` adds a table of full learner iterations/s per method (its presets applied,
measured alternately in one process, best of --repeats), relative to the first method: what one env step
costs each method at the trainer's update-to-data ratio, free of the machine's load (the comparison's wall
clocks are not).

`--variants p_default,p_ens4,...` does the same for the screening's settings (the `VARIANTS` of
`screen_harc.py`, their agent flags on their first method): the cost per env step of each screened setting
beside today's default, the column "vs" relative to the first variant named. With `--compile`, each row of
the `--methods` and `--variants` tables is followed by its compiled twin (`NAME+compile`, the same agent with
`AgentConfig.compile`): what torch.compile gains on the same losses.

`--against REV_OR_DIR` times the default learner of another commit (a git revision, exported with
`git archive`, or a checkout's folder) beside this checkout's: `learner_rate.py` in one process per side,
alternating, best of --repeats. It is how a speed-up of the same update over an earlier commit is
measured (`--against befceee --only-against`: the code issue #22 started from); both sides time the
critics of config version 8 (E 2, min of all, float32: `learner_rate.py --critics v8`), the same math.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import functools
import io
import json
import os
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from torch import nn

from harc_marl.agents import AgentCore, AgentSpec
from harc_marl.agents.core import resolve_device
from harc_marl.agents.methods import apply_presets
from harc_marl.agents.nets import has_bf16_kernel, mlp
from harc_marl.cli import HelpFormatter, load_script
from harc_marl.config import METHODS, AgentConfig


@functools.cache
def sibling(name: str):
    """A script beside this one (benchmarks/ is a folder of scripts, not a package), loaded once."""
    return load_script(Path(__file__).with_name(f"{name}.py"))


MODES = {mode: AgentSpec(*layout) for mode, layout in sibling("learner_rate").MODE_LAYOUTS.items()}


class LoopCritic(nn.Module):
    """Reference critic: one plain MLP per (head, member), evaluated in a Python loop."""

    def __init__(self, in_dim, heads, ensemble, hidden, num_outputs, norm):
        super().__init__()
        self.heads, self.ensemble, self.num_outputs = heads, ensemble, num_outputs
        self.members = nn.ModuleList(mlp(in_dim, hidden, num_outputs, norm) for _ in range(len(heads) * ensemble))

    def forward(self, z, a_c, num_heads=None, members=None):
        heads = len(self.heads) if num_heads is None else num_heads
        x = torch.cat([z, a_c], dim=-1)
        q = torch.stack([m(x) for m in self.members[: heads * self.ensemble]])
        q = q.reshape(heads, self.ensemble, z.shape[0], self.num_outputs)
        return q if members is None else q.index_select(1, members)  # every member, then the target's


def make_batch(spec: AgentSpec, n: int, rng: np.random.Generator) -> dict:
    return sibling("learner_rate").make_batch(spec.obs_shapes, n, rng)


def reference_core(spec: AgentSpec, device) -> AgentCore:
    """The default agent with each of its vectorized critics (and targets) swapped for a `LoopCritic`."""
    core = AgentCore(spec, AgentConfig(), device)
    cfg = core.cfg
    for name, c in list(core.critics.items()):
        in_dim = c.net.l1.weight.shape[1]
        loop = LoopCritic(in_dim, c.heads, c.ensemble, cfg.hidden_dim, c.num_outputs, cfg.norm).to(device)
        core.critics[name] = loop
        core.target_critics[name] = copy.deepcopy(loop).requires_grad_(False)
    core._online = list(core.encoder.parameters()) + list(core.critics.parameters())
    core._target = list(core.target_encoder.parameters()) + list(core.target_critics.parameters())
    params = [*core.encoder.parameters(), *core.critics.parameters(), *core.method.extra_critic_params(core)]
    core.opt_critic = torch.optim.Adam(params, lr=cfg.critic_lr)
    return core


def conv_bf16(spec: AgentSpec, device) -> bool:
    """The conv encoders in bfloat16 autocast where it pays: images, on a GPU or a CPU with a bf16 kernel
    (without one the convolutions run ~7x slower than float32, docs/design.md §7)."""
    return bool(spec.image_keys) and has_bf16_kernel(device)


def optimized_core(spec: AgentSpec, device, compile_: bool, fused_adam: bool = True) -> AgentCore:
    cfg = AgentConfig(bf16_autocast=conv_bf16(spec, device), compile=compile_, fused_adam=fused_adam)
    return AgentCore(spec, cfg, device)


def workload(mode: str, steps: int, device, rng: np.random.Generator) -> tuple[int, list]:
    """Critic steps per measurement (`steps`, or the mode's default, 10x on CUDA) and three batches of 256."""
    n = steps or {"state": 40, "pixels64": 6, "pixels128": 2}[mode] * (10 if device.type == "cuda" else 1)
    return n, [make_batch(MODES[mode], 256, rng) for _ in range(3)]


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


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=HelpFormatter)
    p.add_argument("--modes", nargs="*", default=list(MODES), choices=list(MODES), help="input kinds to measure")
    p.add_argument("--device", default="auto", choices=["auto", "cpu", "cuda"], help="torch device")
    p.add_argument(
        "--compile",
        action="store_true",
        help="also torch.compile the optimized side's MLPs; with --methods / --variants each row beside its "
        "compiled twin",
    )
    p.add_argument("--steps", type=int, default=0, help="critic steps per measurement (0: by mode)")
    p.add_argument("--repeats", type=int, default=2, help="alternating reference/optimized rounds (best of)")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads (0: torch's default)")
    p.add_argument("--methods", default="", help=f"comma-separated, from {', '.join(METHODS)}: iterations/s per method")
    p.add_argument("--variants", default="", help="comma-separated screen_harc.py variants: iterations/s per setting")
    p.add_argument(
        "--against",
        default="",
        metavar="REV_OR_DIR",
        help="also time the default learner of another commit (a git revision of this repository, or a "
        "checkout's folder) beside this one's, each in its own process, alternating (CPU)",
    )
    p.add_argument("--only-against", action="store_true", help="with --against: skip the other tables")
    p.add_argument(
        "--against-critics",
        default="v8",
        choices=["v8", "default"],
        help="with --against: both sides' critics as config version 8's (E 2, min of all) or each checkout's default",
    )
    return p


def main(argv=None) -> None:
    p = build_parser()
    args = p.parse_args(argv)
    variants = {}
    if args.variants:
        table = screen_variants()
        unknown = [v for v in args.variants.split(",") if v not in table]
        if unknown:
            p.error(f"unknown variants {unknown}; known: {', '.join(table)}")
        variants = {v: variant_config(table[v]) for v in args.variants.split(",")}
    methods = [m for m in args.methods.split(",") if m]
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        p.error(f"unknown methods {unknown}; known: {', '.join(METHODS)}")
    if args.threads:
        torch.set_num_threads(args.threads)
    device = resolve_device(args.device)
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    if args.against and args.only_against:
        against_table(args.against, args)
        return
    name = torch.cuda.get_device_name(0) if device.type == "cuda" else f"cpu, {torch.get_num_threads()} threads"
    members = AgentConfig().ensemble_size
    print(f"device: {name}; batch 256; HARC's default critics (2 heads x {members} members each), 256 x 256, float32")
    print(f"{'mode':10s} {'':10s} {'ref /s':>8s} {'unfused':>8s} {'ours /s':>8s} {'ours/ref':>9s} {'fused gain':>10s}")
    for mode in args.modes:
        spec = MODES[mode]
        n, batches = workload(mode, args.steps, device, rng)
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
    if methods:
        method_table({m: AgentConfig(method=m) for m in methods}, args, device, rng)
    if variants:
        method_table(variants, args, device, rng, what="variant")
    if args.against:
        against_table(args.against, args)


def screen_variants() -> dict:
    """The screening's VARIANTS table (benchmarks/screen_harc.py)."""
    return sibling("screen_harc").VARIANTS


ROOT = Path(__file__).resolve().parents[1]


def checkout(rev_or_dir: str, scratch: Path) -> Path:
    """A folder holding the code to time: `rev_or_dir` itself if it is one, else that git revision of this
    repository exported (`git archive`) under `scratch`."""
    if Path(rev_or_dir).is_dir():
        return Path(rev_or_dir).resolve()
    done = subprocess.run(["git", "-C", str(ROOT), "archive", "--format=tar", rev_or_dir], capture_output=True)
    if done.returncode != 0:
        raise SystemExit(
            f"--against {rev_or_dir!r}: neither a folder nor a revision of {ROOT} ({done.stderr.decode().strip()})"
        )
    out = scratch / "against"
    with tarfile.open(fileobj=io.BytesIO(done.stdout)) as tar:
        tar.extractall(out, filter="data")
    return out


def worker_rate(tree: Path, mode: str, steps: int, threads: int, critics: str) -> dict:
    """`learner_rate.py` in a fresh process that imports the `harc_marl` of `tree`."""
    env = {**os.environ, "PYTHONPATH": str(tree), "OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads)}
    cmd = [sys.executable, str(Path(__file__).with_name("learner_rate.py")), "--mode", mode, "--steps", str(steps)]
    cmd += ["--threads", str(threads), "--critics", critics]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"learner_rate.py failed on {tree}:\n{done.stderr[-2000:]}")
    out = json.loads(done.stdout.strip().splitlines()[-1])
    if not Path(out["harc_marl"]).resolve().is_relative_to(tree):
        raise SystemExit(f"{tree}: the worker imported {out['harc_marl']}, not that checkout's harc_marl")
    return out


def against_table(rev_or_dir: str, args) -> dict[str, dict[str, float]]:
    """The default learner's iterations/s of this checkout and of another (a revision or a folder), each in
    its own process, alternating, best of `repeats`: a speed-up of the same update measured side by side."""
    steps = args.steps or 20
    threads = args.threads or 1
    table = {}
    with tempfile.TemporaryDirectory() as scratch:
        other = checkout(rev_or_dir, Path(scratch))
        head = f"{'mode':10s} {'this checkout':>14s} {rev_or_dir[:14]:>14s} {'speed-up':>9s}"
        what = "E 2, min of all (config version 8)" if args.against_critics == "v8" else "each checkout's default"
        print(f"\n{head}   (iterations/s, {threads} thread(s); critics: {what})")
        for mode in args.modes:
            best = {"this": 0.0, "other": 0.0}
            for _ in range(args.repeats):
                for side, tree in (("other", other), ("this", ROOT)):
                    rate_ = worker_rate(tree, mode, steps, threads, args.against_critics)["iterations_per_s"]
                    best[side] = max(best[side], rate_)
            print(f"{mode:10s} {best['this']:14.2f} {best['other']:14.2f} {best['this'] / best['other']:9.2f}")
            table[mode] = {**best, "speedup": best["this"] / best["other"]}
    return table


def variant_config(variant) -> AgentConfig:
    """The agent a variant's flags give its first method (the trainer's own parser reads them)."""
    from trainers.common import build_parser, config_from_args

    args = build_parser("learner_throughput", "", variant.methods).parse_args(list(variant.flags))
    return dataclasses.replace(config_from_args(args).agent, method=variant.methods[0])


def compiled(cfg: AgentConfig) -> AgentConfig:
    """`cfg` with its MLP stacks compiled (`AgentConfig.compile`): the same losses, fused kernels."""
    return dataclasses.replace(cfg, compile=True)


def method_table(
    configs: dict[str, AgentConfig], args, device, rng, what: str = "method"
) -> dict[str, dict[str, float]]:
    """Full learner iterations/s of each named agent (its method's presets applied), alternating them,
    best of `repeats`; relative to the first."""
    if args.compile:  # each agent beside its compiled twin: what torch.compile gains on the same math
        configs = {k: v for m, cfg in configs.items() for k, v in ((m, cfg), (f"{m}+compile", compiled(cfg)))}
    methods = list(configs)
    print(f"\n{'mode':10s} {what:18s} {'iter /s':>8s} {'vs ' + methods[0]:>12s}")
    table: dict[str, dict[str, float]] = {}
    for mode in args.modes:
        spec = MODES[mode]
        n, batches = workload(mode, args.steps, device, rng)
        cores = {
            m: AgentCore(spec, apply_presets(dataclasses.replace(cfg, bf16_autocast=conv_bf16(spec, device))), device)
            for m, cfg in configs.items()
        }
        for core in cores.values():
            measure(core, batches, 12 if core.cfg.compile else 2, device)  # warm-up (and compilation)
        best = dict.fromkeys(methods, 0.0)
        for _ in range(args.repeats):
            for m, core in cores.items():
                best[m] = max(best[m], measure(core, batches, n, device)[1])
        for m in methods:
            print(f"{mode:10s} {m:18s} {best[m]:8.2f} {best[m] / best[methods[0]]:12.2f}")
        table[mode] = best
    return table


if __name__ == "__main__":
    main()
