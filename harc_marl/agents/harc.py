"""HARC as `--method harc` runs it (docs/design.md §3.3): each actor has its own critic that sees only its
own action (two heads; one on r_task + r_grasp with `decomposed=False`, the `harc_no_hra` ablation; the
task head alone with `grasp_head=False`, `harc_no_grasp`: at lambda_g 0, the default, the grasp head steers
neither actor and only trains the shared encoder beside the task head). The paper's one critic on the joint
action is `harc_joint.JointHARC`.

Arm critic Q_c^k(s, a_c) (one output), gripper critic Q_d^k(s, d) (3 outputs, no arm action); both on
the shared encoder's joint features z, both with task and grasp heads (DESIGN §3 with the joint
action split, i.e. independent learners that treat the other agent as part of the environment):
  y_c^k = r^k + gamma mask min_i Qbar_c,i^k(s', a_c')
  y_d^task = r_task + gamma mask sum_d p'(d) (min_i Qbar_d,i^task(s', d) - alpha_d log p'(d))
  y_d^grasp = r_grasp + gamma mask sum_d p'(d) min_i Qbar_d,i^grasp(s', d)
  (`gripper_switch_penalty="task"`: the switch penalty P moves from y_d^grasp to y_d^task, so that a flip
  costs the gripper at lambda_g 0, as in HIL-SERL's grasp DQN; the arm's targets keep r as it is)
Actors: L_arm = alpha_c log pi_c - Q_mix_c(s, a_c); L_gripper = sum_d p(d) (alpha_d log p(d) - Q_mix_d(s, d)).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F  # noqa: N812
from torch import nn

from harc_marl.agents.base import AgentSpec, frozen
from harc_marl.agents.batch import Features, LossBatch
from harc_marl.agents.hybrid import HybridActors
from harc_marl.agents.nets import Critic, ObservationEncoder
from harc_marl.config import AgentConfig, critic_norm


class HARC(HybridActors):
    """Per-agent critics; the joint critic's own choices do not apply (`hybrid.JOINT_CRITIC_ONLY`)."""

    def build_critics(self, spec: AgentSpec, cfg: AgentConfig, enc: ObservationEncoder) -> nn.ModuleDict:
        z = enc.dim(spec.all_keys)
        return nn.ModuleDict(
            {
                "arm": Critic(
                    z,
                    spec.action_dim,
                    self.heads,
                    cfg.ensemble_size,
                    cfg.hidden_dim,
                    1,
                    critic_norm(cfg),
                    shared_trunk=cfg.critic_trunk == "shared",
                ),
                "gripper": Critic(
                    z,
                    0,
                    self.heads,
                    cfg.ensemble_size,
                    cfg.hidden_dim,
                    spec.num_gripper_actions,
                    critic_norm(cfg),
                    shared_trunk=cfg.critic_trunk == "shared",
                ),
            }
        )

    @staticmethod
    def _no_action(z: torch.Tensor) -> torch.Tensor:
        return z.new_zeros(z.shape[0], 0)

    def critic_loss(self, core, b: LossBatch):
        cfg, mask = core.cfg, b.mask
        with torch.no_grad():
            a_next, _, p_next, logp_d_next, z_next = self._next_state(core, b)
            if self.decomposed:
                rewards = torch.stack([b["r_task"], b.r_grasp])  # (2, B)
            elif self.heads == ("task",):
                rewards = b["r_task"][None]  # (1, B): the task head alone, r_grasp unused
            else:
                rewards = (b["r_task"] + b.r_grasp)[None]  # (1, B): one head for the sum
            qc_next = core.target_critics["arm"](z_next, a_next, members=core.target_members())
            qc_next = core.target_min(qc_next[..., 0])  # (H, B)
            qd_next = core.target_critics["gripper"](z_next, self._no_action(z_next), members=core.target_members())
            qd_next = core.target_min(qd_next)  # (H, B, 3)
            alpha_d = core.alpha_d()
            v_first = (p_next * (qd_next[0] - alpha_d * logp_d_next)).sum(-1)  # the entropy bonus: first head only
            vd = torch.stack([v_first, (p_next * qd_next[1]).sum(-1)]) if self.decomposed else v_first[None]
            y_c = rewards + cfg.gamma * mask * qc_next
            y_d = self.gripper_rewards(cfg, b, rewards) + cfg.gamma * mask * vd
        z = b.obs.z
        qc = core.critics["arm"](z, b["a_c"])[..., 0]  # (2, E, B)
        qd_all = core.critics["gripper"](z, self._no_action(z))  # (2, E, B, 3)
        index = b["a_d"].long()[None, None, :, None].expand(*qd_all.shape[:3], 1)
        qd = qd_all.gather(-1, index).squeeze(-1)
        lc = ((qc - y_c[:, None]) ** 2).mean(dim=(1, 2))
        ld = ((qd - y_d[:, None]) ** 2).mean(dim=(1, 2))
        losses, metrics = {}, {}
        for i, head in enumerate(self.heads):
            losses[f"critic_arm_{head}"], losses[f"critic_gripper_{head}"] = lc[i], ld[i]
            metrics[f"q/{head}"], metrics[f"q/gripper_{head}"] = qc[i].mean().detach(), qd[i].mean().detach()
        metrics["diag/gripper_entropy_in_target"] = (
            cfg.gamma * mask * alpha_d * -(p_next * logp_d_next).sum(-1)
        ).mean()
        metrics.update(self.partner_swap(b, p_next, qd_next[0]))
        if self.decomposed:  # the arm's grasp head against its bound -Phi(s) (DESIGN §3.3), as HARC's joint one
            excess = qc[1].detach().mean(0) + b["potential"]
            metrics["bound/q_grasp_plus_phi"] = excess.mean()
            metrics["bound/q_grasp_plus_phi_above_0"] = (excess > 0).float().mean()
        return losses, metrics

    @staticmethod
    def gripper_rewards(cfg: AgentConfig, b: LossBatch, rewards: torch.Tensor) -> torch.Tensor:
        """The gripper critic's per-head rewards (H, B): the arm's, or with `gripper_switch_penalty="task"`
        the switch penalty P taken from the grasp head's and added to the task head's (the sum unchanged)."""
        if cfg.gripper_switch_penalty == "grasp":
            return rewards
        moved = torch.stack([b["switch_penalty"], -b["switch_penalty"]])
        return rewards + moved

    def gripper_values(self, core, f: Features) -> torch.Tensor:
        """The values the gripper actor climbs: its own critic's Q_mix(s, d) (B, 3), no gradient."""
        return self._gripper_climbs(core, f.z)

    def arm_head_values(self, core, f: Features, a_c: torch.Tensor) -> torch.Tensor:
        """Each head of the arm's own critic at a_c, the ensemble mean (H, B)."""
        return core.critics["arm"](f.z, a_c)[..., 0].mean(dim=1)

    def task_value(self, core, f: Features) -> torch.Tensor:
        """The arm critic's task value at the arm's mean action (B,)."""
        a_c, _ = core.arm_actor.sample(f.arm, deterministic=True)
        return core.critics["arm"](f.z, a_c)[0, :, :, 0].mean(dim=0)

    def actor_losses(self, core, b: LossBatch):
        cfg, z = core.cfg, b.obs.z
        a_c, logp_c, p, logp_d = self._policies(core, b.obs)
        # a grasp head weighted 0 adds exactly 0 to a value and its gradient: it is not evaluated
        arm_heads = 1 if cfg.arm_grasp_value_coef == 0 else None
        with frozen(core.critics):
            q_arm = core.critics["arm"](z, a_c, arm_heads)  # the arm's own critic
            qc = self.q_mix(core, q_arm, cfg.arm_grasp_value_coef)[:, 0]
        return self.hybrid_actor_losses(core, logp_c, p, logp_d, qc, self._gripper_climbs(core, z))

    def _gripper_climbs(self, core, z: torch.Tensor) -> torch.Tensor:
        """The values the gripper's objective climbs, its own critic's, stop-grad (DESIGN §3.3): (B, 3)."""
        heads = 1 if core.cfg.grasp_value_coef == 0 else None
        with torch.no_grad():
            return self.q_mix(core, core.critics["gripper"](z, self._no_action(z), heads))

    def gripper_losses(self, core, b: LossBatch):
        """The gripper's losses alone (its own critic reads no a_c): no arm sample, no arm critic."""
        logp_d = F.log_softmax(core.gripper(b.obs.gripper), dim=-1)
        return self.gripper_objective(core, logp_d.exp(), logp_d, self._gripper_climbs(core, b.obs.z))
