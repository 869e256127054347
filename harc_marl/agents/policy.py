"""The actor side (docs/design.md §3.1): the modules an actor needs to act, and `Policy`, decentralized
execution in which each actor reads only its own agent's keys."""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from harc_marl.agents.base import AgentSpec
from harc_marl.agents.methods import make_method
from harc_marl.agents.nets import ArmActor, ObservationEncoder
from harc_marl.config import AgentConfig


def build_actor_side(spec: AgentSpec, cfg: AgentConfig, method) -> nn.ModuleDict:
    """The modules an actor needs to act: encoder, arm actor, gripper module (method-specific)."""
    enc = ObservationEncoder(
        spec.obs_shapes,
        cfg.image_encoder,
        cfg.image_features,
        cfg.vector_features,
        cfg.norm,
        bf16=cfg.bf16_autocast,
    )
    arm = ArmActor(enc.dim(spec.arm_keys), spec.action_dim, cfg.hidden_dim, cfg.norm, cfg.log_std_min, cfg.log_std_max)
    return nn.ModuleDict({"encoder": enc, "arm_actor": arm, "gripper": method.build_gripper(spec, cfg, enc)})


class Policy(nn.Module):
    """Actor side: decentralized execution, each actor reads only its own agent's keys (DESIGN §3.1)."""

    def __init__(self, spec: AgentSpec, cfg: AgentConfig, device: torch.device | str = "cpu"):
        super().__init__()
        self.spec, self.cfg = spec, cfg
        self.method = make_method(cfg)
        self.modules_ = build_actor_side(spec, cfg, self.method)
        self.device = torch.device(device)
        self.to(self.device)
        self.version = -1
        self.gripper_keys = self.method.gripper_input_keys(spec)
        self.generator = torch.Generator(device=self.device)  # acting noise, apart from the learner's

    def seed(self, seed: int) -> None:
        self.generator.manual_seed(int(seed))

    def load_weights(self, weights: dict[str, torch.Tensor], version: int) -> None:
        self.modules_.load_state_dict(weights)
        self.version = version

    @torch.no_grad()
    def act(
        self, arm_obs: dict, gripper_obs: dict, deterministic_arm: bool = False, greedy_gripper: bool = False
    ) -> tuple[np.ndarray, int]:
        """One joint action from the two agents' own observations (numpy, unbatched)."""
        enc = self.modules_["encoder"]

        def batch(obs: dict, keys) -> dict:
            return {k: torch.as_tensor(np.asarray(obs[k])[None]).to(self.device) for k in keys}

        arm_in = ObservationEncoder.concat(
            {k: enc.encoders[k](v) for k, v in batch(arm_obs, self.spec.arm_keys).items()}, self.spec.arm_keys
        )
        a_c, _ = self.modules_["arm_actor"].sample(arm_in, deterministic=deterministic_arm, generator=self.generator)
        joint = {**arm_obs, **gripper_obs}
        g_obs = joint if set(self.gripper_keys) - set(gripper_obs) else gripper_obs
        g_in = ObservationEncoder.concat(
            {k: enc.encoders[k](v) for k, v in batch(g_obs, self.gripper_keys).items()}, self.gripper_keys
        )
        a_d = self.method.gripper_action(
            self.modules_["gripper"], g_in, greedy=greedy_gripper, generator=self.generator
        )
        return a_c[0].cpu().numpy().astype(np.float32), int(a_d[0])
