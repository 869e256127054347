"""What every part of the agent shares: the env's spec as the agent sees it, device and batch helpers,
and the `Method` protocol the losses implement (DESIGN §3, §4). It imports no method, so the agent
core and the methods import it without a cycle."""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol

import numpy as np
import torch
from torch import nn

if TYPE_CHECKING:  # batch.py imports this module
    from harc_marl.agents.batch import Features, LossBatch

OPEN, STAY, CLOSE = 0, 1, 2  # the gripper's three commands, as the env's Discrete(3) (docs/design.md §2.2)


@dataclass(frozen=True)
class AgentSpec:
    """What the agent knows of the env: observation keys and shapes of both agents, action sizes."""

    obs_shapes: dict[str, tuple[int, ...]]  # union of the arm's and the gripper's keys
    arm_keys: tuple[str, ...]
    gripper_keys: tuple[str, ...]
    action_dim: int = 6
    num_gripper_actions: int = 3
    # proprio's last entry is the commanded gripper state (0 open, 1 closed): the flip diagnostics read it
    gripper_command: bool = field(default=False, compare=False)

    def __post_init__(self):
        for k in (*self.arm_keys, *self.gripper_keys):
            if k not in self.obs_shapes:
                raise ValueError(f"agent key {k!r} missing from obs_shapes")

    @property
    def all_keys(self) -> tuple[str, ...]:
        return tuple(sorted(self.obs_shapes))

    @property
    def image_keys(self) -> tuple[str, ...]:
        return tuple(k for k in self.all_keys if len(self.obs_shapes[k]) == 3)

    def to_dict(self) -> dict:
        return {
            "obs_shapes": {k: list(v) for k, v in self.obs_shapes.items()},
            "arm_keys": list(self.arm_keys),
            "gripper_keys": list(self.gripper_keys),
            "action_dim": self.action_dim,
            "num_gripper_actions": self.num_gripper_actions,
            "gripper_command": self.gripper_command,
        }

    @classmethod
    def from_dict(cls, d: dict) -> AgentSpec:
        return cls(
            {k: tuple(v) for k, v in d["obs_shapes"].items()},
            tuple(d["arm_keys"]),
            tuple(d["gripper_keys"]),
            d["action_dim"],
            d["num_gripper_actions"],
            bool(d.get("gripper_command", False)),
        )


class NonFiniteLossError(RuntimeError):
    """A loss became NaN or inf; training stops with the critic step number."""


@contextmanager
def frozen(module: nn.Module):
    """Parameters of `module` take no gradient inside the block (inputs still do)."""
    params = [p for p in module.parameters() if p.requires_grad]
    for p in params:
        p.requires_grad_(False)
    try:
        yield
    finally:
        for p in params:
            p.requires_grad_(True)


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise ValueError("device 'cuda' requested but torch sees no CUDA device")
    return torch.device(name)


def to_torch(batch: dict, device: torch.device) -> dict:
    """numpy batch -> tensors on `device` (uint8 images stay uint8 until the encoder)."""
    out = {}
    for k, v in batch.items():
        if isinstance(v, dict):
            out[k] = {
                kk: torch.from_numpy(np.ascontiguousarray(vv)).to(device, non_blocking=True) for kk, vv in v.items()
            }
        else:
            t = torch.from_numpy(np.ascontiguousarray(v)).to(device, non_blocking=True)
            out[k] = t.float() if t.dtype == torch.bool else t
    return out


class Method(Protocol):
    """A loss set on the shared core (HARC, an ablation, HIL-SERL): it builds the critic and gripper
    modules and returns losses and metrics; the core does batching, targets, schedule and checks, and
    hands the losses what they read in one direction: a `batch.LossBatch` (features of s and s', r_grasp,
    the bootstrap mask) or, for the probes, a `batch.Features` (docs/design.md §3.4)."""

    gripper_is_critic: bool

    def gripper_input_keys(self, spec: AgentSpec) -> tuple[str, ...]: ...

    def build_gripper(self, spec: AgentSpec, cfg, enc) -> nn.Module: ...

    def build_critics(self, spec: AgentSpec, cfg, enc) -> nn.ModuleDict: ...

    def extra_critic_params(self, core) -> list: ...

    def gripper_actor_params(self, core) -> list: ...

    def gripper_action(self, gripper: nn.Module, feats: torch.Tensor, greedy: bool, generator=None): ...

    def critic_loss(self, core, b: LossBatch) -> tuple[dict, dict]: ...

    def actor_losses(self, core, b: LossBatch) -> tuple[dict, dict]: ...

    def gripper_losses(self, core, b: LossBatch) -> tuple[dict, dict] | None:
        """The gripper's part of the actor losses alone, for a step where the arm is not due, or None where
        the gripper's objective needs the arm's action (then the core computes every loss and keeps the gripper's)."""
        ...

    def task_value(self, core, f: Features) -> torch.Tensor: ...

    def gripper_values(self, core, f: Features) -> torch.Tensor: ...

    def gripper_probs(self, core, f: Features) -> torch.Tensor: ...

    def action_gradients(self, core, f: Features) -> dict: ...
