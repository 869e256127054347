"""The HIL-SERL baseline's losses on the shared core (DESIGN §4).

Arm: SAC with a one-head, E-member critic on [z, a_c] that ignores the gripper action; target
y = r_task + gamma mask min_i Qbar_i(s', a_c'), no entropy backup. Gripper: a DQN grasp critic on the
joint features z -> 3 values, double-DQN target y_g = r_task + P + gamma mask Qbar_g(s', argmax Q_g(s')),
acting greedily. Both critic losses train the shared encoder.
"""

from __future__ import annotations

import torch
from torch import nn

from harc_marl.agents.base import AgentSpec, frozen
from harc_marl.agents.batch import Features, LossBatch
from harc_marl.agents.hybrid import JOINT_CRITIC_ONLY
from harc_marl.agents.nets import Critic, GripperActor, ObservationEncoder
from harc_marl.config import AgentConfig, critic_norm


class GraspCritic(GripperActor):
    """MLP(256, 256, LayerNorm) on z -> one Q-value per gripper action (same network as the gripper actor)."""


class HILSERL:
    # a DQN gripper that acts greedily on its own critic, one arm head: HARC's choices do not apply
    ignored_fields = (
        *JOINT_CRITIC_ONLY,
        "arm_grasp_value_coef",
        "grasp_value_coef",
        "gripper_update_every",
        "gripper_collect",
        "gripper_joint_obs",
        "actor_ensemble_agg",
        "terminal_potential_zero",
        "grasp_reward_coef",
        "target_entropy_d",
        "critic_trunk",
        "gripper_switch_penalty",  # its grasp DQN's target has P already (r_task + P)
    )
    gripper_is_critic = True  # trained by the critic optimizer, Polyak target, acts greedily

    def configure(self, cfg: AgentConfig) -> None:
        pass

    def gripper_input_keys(self, spec: AgentSpec) -> tuple[str, ...]:
        return spec.all_keys  # not decentralized: the grasp critic reads both agents' keys

    def build_gripper(self, spec: AgentSpec, cfg: AgentConfig, enc: ObservationEncoder) -> nn.Module:
        return GraspCritic(enc.dim(spec.all_keys), cfg.hidden_dim, critic_norm(cfg), spec.num_gripper_actions)

    def build_critics(self, spec: AgentSpec, cfg: AgentConfig, enc: ObservationEncoder) -> nn.ModuleDict:
        critic = Critic(
            enc.dim(spec.all_keys), spec.action_dim, ("task",), cfg.ensemble_size, cfg.hidden_dim, 1, critic_norm(cfg)
        )
        return nn.ModuleDict({"critic": critic})

    def extra_critic_params(self, core) -> list:
        return list(core.gripper.parameters())

    def gripper_actor_params(self, core) -> list:
        return []

    @staticmethod
    def gripper_action(
        gripper: nn.Module, feats: torch.Tensor, greedy: bool, generator: torch.Generator | None = None
    ) -> torch.Tensor:
        return gripper(feats).argmax(-1)  # greedy always, no exploration noise (as HIL-SERL)

    def critic_loss(self, core, b: LossBatch):
        cfg, mask = core.cfg, b.mask
        with torch.no_grad():
            a_next, _ = core.arm_actor.sample(b.next_obs.arm)
            z_next_target = b.next_target.z
            q_next = core.target_critics["critic"](z_next_target, a_next, members=core.target_members())
            q_next = core.target_min(q_next[:, :, :, 0])[0]
            y = b["r_task"] + cfg.gamma * mask * q_next
            best = core.gripper(b.next_obs.gripper).argmax(-1, keepdim=True)
            qg_next = core.target_gripper(z_next_target).gather(-1, best).squeeze(-1)
            y_grasp = b["r_task"] + b["switch_penalty"] + cfg.gamma * mask * qg_next
        z = b.obs.z
        q = core.critics["critic"](z, b["a_c"])[0, :, :, 0]  # (E, B)
        qg = core.gripper(z).gather(-1, b["a_d"].long()[:, None]).squeeze(-1)
        losses = {"critic_task": ((q - y[None]) ** 2).mean(), "critic_grasp": ((qg - y_grasp) ** 2).mean()}
        metrics = {
            "q/task": q.mean().detach(),
            "q/grasp": qg.mean().detach(),
            "target/task": y.mean(),
            "target/grasp": y_grasp.mean(),
        }
        return losses, metrics

    def gripper_probs(self, core, f: Features) -> torch.Tensor:
        """The greedy grasp DQN as a distribution: one-hot at argmax_d Q_g(s, d) (B, 3)."""
        q = self.gripper_values(core, f)
        return torch.nn.functional.one_hot(q.argmax(-1), q.shape[-1]).to(q.dtype)

    def gripper_values(self, core, f: Features) -> torch.Tensor:
        """The grasp DQN's Q_g(s, d) on the joint features (B, 3)."""
        return core.gripper(f.gripper)

    def action_gradients(self, core, f: Features) -> dict:
        return {}  # one head: nothing steers the arm but the task value

    def task_value(self, core, f: Features) -> torch.Tensor:
        """The arm critic's value at the arm's mean action (B,)."""
        a_c, _ = core.arm_actor.sample(f.arm, deterministic=True)
        return core.critics["critic"](f.z, a_c)[0, :, :, 0].mean(dim=0)

    def gripper_losses(self, core, b: LossBatch) -> None:
        """None: its gripper is a critic, trained by the critic loss (it never has a step of its own)."""
        return None

    def actor_losses(self, core, b: LossBatch):
        cfg = core.cfg
        a_c, logp_c = core.arm_actor.sample(b.obs.arm)
        with frozen(core.critics):
            q = core.critics["critic"](b.obs.z, a_c)[0, :, :, 0].mean(dim=0)
        alpha_c = core.alpha_c()
        entropy_c = -logp_c.detach().mean()
        losses = {
            "arm": (alpha_c.detach() * logp_c - q).mean(),
            "alpha_c": alpha_c * (entropy_c - cfg.target_entropy_c),
        }
        return losses, {"alpha_c": alpha_c.detach(), "entropy/arm": entropy_c}
