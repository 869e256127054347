"""What the core hands a method's losses (docs/design.md §3.4): the features of a batch's observations and
the batch's derived quantities, built once by the core, so a loss set only reads them and never calls back
into the core for encoding, concatenation, rewards or masks."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import torch

from harc_marl.agents.nets import ObservationEncoder


class Features:
    """One encoder pass over an observation dict and its concatenations, each built on first use: `z` the
    critics' joint features (every key), `arm` the arm actor's input, `gripper` the gripper module's.
    A concatenation keeps the gradient of the features whatever the grad mode where it is first read."""

    def __init__(self, per_key: dict[str, torch.Tensor], all_keys: tuple, arm_keys: tuple, gripper_keys: tuple):
        self.per_key, self._keys = per_key, {"z": all_keys, "arm": arm_keys, "gripper": gripper_keys}

    def _cat(self, keys) -> torch.Tensor:
        with torch.enable_grad():
            return ObservationEncoder.concat(self.per_key, keys)

    @cached_property
    def z(self) -> torch.Tensor:
        return self._cat(self._keys["z"])

    @cached_property
    def arm(self) -> torch.Tensor:
        return self._cat(self._keys["arm"])

    @cached_property
    def gripper(self) -> torch.Tensor:
        return self._cat(self._keys["gripper"])


@dataclass
class LossBatch:
    """One sampled batch as a loss set sees it. `obs`: features of s (online encoder; with gradient in the
    critic step, stop-grad in the actor step: the actors never train the encoder). In the critic step only:
    `next_obs` (online encoder at s', for the actors' next actions) and `next_target` (target encoder at
    s', the target critics' input), no gradient; `r_grasp` = c_g (gamma Phi' - Phi) + P with the learner's
    gamma (§3.5) and `mask` the bootstrap mask (1 - done). `b[key]` reads the batch's tensors (a_c, a_d,
    r_task, potential, switch_penalty, has_next, next_a_d, ...)."""

    data: dict
    obs: Features
    next_obs: Features | None = None
    next_target: Features | None = None
    r_grasp: torch.Tensor | None = None
    mask: torch.Tensor | None = None

    def __getitem__(self, key: str) -> torch.Tensor:
        return self.data[key]

    def __contains__(self, key: str) -> bool:
        return key in self.data
