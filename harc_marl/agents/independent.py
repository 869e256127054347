"""The `harc_independent` ablation: each actor has its own two-head critic that sees only its own action.

Arm critic Q_c^k(s, a_c) (one output), gripper critic Q_d^k(s, d) (3 outputs, no arm action); both on
the shared encoder's joint features z, both with task and grasp heads (DESIGN §3 with the joint
action split, i.e. independent learners that treat the other agent as part of the environment):
  y_c^k = r^k + gamma mask min_i Qbar_c,i^k(s', a_c')
  y_d^task = r_task + gamma mask sum_d p'(d) (min_i Qbar_d,i^task(s', d) - alpha_d log p'(d))
  y_d^grasp = r_grasp + gamma mask sum_d p'(d) min_i Qbar_d,i^grasp(s', d)
Actors: L_arm = alpha_c log pi_c - Q_mix_c(s, a_c); L_gripper = sum_d p(d) (alpha_d log p(d) - Q_mix_d(s, d)).
"""

from __future__ import annotations

import torch
from torch import nn

from harc_marl.agents.base import AgentSpec, frozen
from harc_marl.agents.harc import HARC
from harc_marl.config import AgentConfig
from harc_marl.nets import Critic, ObservationEncoder

HEADS = ("task", "grasp")


class IndependentHARC(HARC):
    def __init__(self):
        super().__init__(decomposed=True)
        # its critics are split by agent: none of the joint critic's choices apply
        self.unsupported_flags = ("grasp_head", "critic_gripper_input", "next_gripper_value", "arm_objective")

    def build_critics(self, spec: AgentSpec, cfg: AgentConfig, enc: ObservationEncoder) -> nn.ModuleDict:
        z = enc.dim(spec.all_keys)
        return nn.ModuleDict(
            {
                "arm": Critic(z, spec.action_dim, HEADS, cfg.ensemble_size, cfg.hidden_dim, 1, cfg.norm),
                "gripper": Critic(z, 0, HEADS, cfg.ensemble_size, cfg.hidden_dim, spec.num_gripper_actions, cfg.norm),
            }
        )

    @staticmethod
    def _no_action(z: torch.Tensor) -> torch.Tensor:
        return z.new_zeros(z.shape[0], 0)

    def critic_loss(self, core, b: dict):
        cfg, keys = core.cfg, core.spec.all_keys
        with torch.no_grad():
            a_next, _, p_next, logp_d_next, z_next = self._next_state(core, b)
            mask = core.bootstrap_mask(b)
            rewards = torch.stack([b["r_task"], core.grasp_reward(b)])  # (2, B)
            qc_next = core.target_critics["arm"](z_next, a_next)[..., 0].min(dim=1).values  # (2, B)
            qd_next = core.target_critics["gripper"](z_next, self._no_action(z_next)).min(dim=1).values  # (2, B, 3)
            alpha_d = core.alpha_d()
            vd = torch.stack([(p_next * (qd_next[0] - alpha_d * logp_d_next)).sum(-1), (p_next * qd_next[1]).sum(-1)])
            y_c = rewards + cfg.gamma * mask * qc_next
            y_d = rewards + cfg.gamma * mask * vd
        z = core.cat(core.encode(b["obs"]), keys)
        qc = core.critics["arm"](z, b["a_c"])[..., 0]  # (2, E, B)
        qd_all = core.critics["gripper"](z, self._no_action(z))  # (2, E, B, 3)
        index = b["a_d"].long()[None, None, :, None].expand(*qd_all.shape[:3], 1)
        qd = qd_all.gather(-1, index).squeeze(-1)
        lc = ((qc - y_c[:, None]) ** 2).mean(dim=(1, 2))
        ld = ((qd - y_d[:, None]) ** 2).mean(dim=(1, 2))
        losses = {
            "critic_arm_task": lc[0],
            "critic_arm_grasp": lc[1],
            "critic_gripper_task": ld[0],
            "critic_gripper_grasp": ld[1],
        }
        metrics = {
            "q/task": qc[0].mean().detach(),
            "q/grasp": qc[1].mean().detach(),
            "q/gripper_task": qd[0].mean().detach(),
            "q/gripper_grasp": qd[1].mean().detach(),
        }
        return losses, metrics

    def task_value(self, core, obs: dict) -> torch.Tensor:
        """The arm critic's task value at the arm's mean action (B,)."""
        _, z, a_c = core.mean_arm_action(obs)
        return core.critics["arm"](z, a_c)[0, :, :, 0].mean(dim=0)

    def actor_losses(self, core, b: dict):
        with torch.no_grad():
            feats = core.encode(b["obs"])
        z = core.cat(feats, core.spec.all_keys)
        a_c, logp_c, p, logp_d = self._policies(core, feats)
        with frozen(core.critics):
            qc = self.q_mix(core, core.critics["arm"](z, a_c), core.cfg.arm_grasp_value_coef)[:, 0]  # the arm's own
            qd = self.q_mix(core, core.critics["gripper"](z, self._no_action(z)))  # (B, 3): the gripper's
        return self.hybrid_actor_losses(core, logp_c, p, logp_d, qc, qd)
