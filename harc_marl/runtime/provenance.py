"""What a run ran on (docs/design.md §5): one JSON line per start, fresh or `--resume`, in the run's
`provenance.jsonl` — the env step it started from, the libraries that set its numbers, harc_marl's version
and git commit, the machine (its CPU's kernel set and bfloat16 path too). A run that spans sessions may
change machine or libraries at a resume, and its numbers then differ from an unbroken run's at float
rounding; this file says where that can be."""

from __future__ import annotations

import datetime
import json
import platform
import subprocess
from importlib import metadata
from pathlib import Path

import torch

import harc_marl
from harc_marl.agents.nets import has_bf16_kernel

# the distributions whose versions can change a run's numbers (simulation, learner, arrays, env API)
PACKAGES = ("torch", "numpy", "mujoco", "dm-control", "pettingzoo", "gymnasium")
FILE = "provenance.jsonl"


def _version(dist: str) -> str | None:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def _git(*args: str) -> str | None:
    """`git ARGS` in harc_marl's own checkout; None outside one (an installed wheel, even inside another
    repository's tree) or without git."""
    root = Path(harc_marl.__file__).resolve().parents[1]
    if not (root / ".git").exists():  # a folder in a clone, a file in a worktree
        return None
    try:
        done = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


def _cpu() -> str:
    """The CPU's model name (Linux's /proc/cpuinfo), else what `platform` knows."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def provenance(env_step: int, device: torch.device | str) -> dict:
    """The record of one start at `env_step` on `device`."""
    commit = _git("rev-parse", "HEAD")
    dirty = _git("status", "--porcelain", "--untracked-files=no") if commit else None
    return {
        "env_step": int(env_step),
        "time": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "harc_marl": {"version": harc_marl.__version__, "commit": commit, "modified": bool(dirty) if commit else None},
        "python": platform.python_version(),
        "packages": {name: _version(name) for name in PACKAGES},
        "machine": {
            "platform": platform.platform(),
            "cpu": _cpu(),
            "torch_threads": torch.get_num_threads(),
            # the CPU kernels torch dispatches to (its float32 sums' order, "AVX512" or "AVX2"), and whether a
            # bfloat16 matmul runs natively or as float32 products of the rounded inputs (nets.low_bmm)
            "cpu_capability": torch.backends.cpu.get_cpu_capability(),
            "bf16_kernel": has_bf16_kernel(device),
            "device": str(device),
            "cuda": torch.cuda.get_device_name(0) if torch.device(device).type == "cuda" else None,
        },
    }


def record_start(run_dir: Path, env_step: int, device: torch.device | str) -> dict:
    """Append this start's record to `run_dir/provenance.jsonl` (earlier starts' lines are kept)."""
    rec = provenance(env_step, device)
    with open(Path(run_dir) / FILE, "a") as f:
        f.write(json.dumps(rec) + "\n")
    return rec
