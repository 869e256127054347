"""HARC losses: centralized two-head critic, hybrid SAC actors (DESIGN §3.2, §3.3).

`decomposed=False` is the `harc_no_hra` ablation: one head regresses r_task + r_grasp, with the
same discrete-entropy backup the task head has.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F  # noqa: N812
from torch import nn

from harc_marl.agents.core import AgentSpec, frozen
from harc_marl.config import AgentConfig
from harc_marl.nets import Critic, GripperActor, ObservationEncoder


class HARC:
    gripper_is_critic = False  # the gripper module is an actor trained by its own loss

    def __init__(self, decomposed: bool = True):
        self.decomposed = decomposed
        self.heads = ("task", "grasp") if decomposed else ("total",)

    # ------------------------------------------------------------------ modules (DESIGN §3.1)
    def gripper_input_keys(self, spec: AgentSpec) -> tuple[str, ...]:
        return tuple(sorted(spec.gripper_keys))

    def build_gripper(self, spec: AgentSpec, cfg: AgentConfig, enc: ObservationEncoder) -> nn.Module:
        return GripperActor(enc.dim(spec.gripper_keys), cfg.hidden_dim, cfg.norm, spec.num_gripper_actions)

    def build_critics(self, spec: AgentSpec, cfg: AgentConfig, enc: ObservationEncoder) -> nn.ModuleDict:
        masks = None
        if cfg.grasp_head_input == "wrist" and self.decomposed:
            mask = torch.cat([torch.full((enc.dims[k],), float(k in spec.gripper_keys)) for k in spec.all_keys])
            masks = {"grasp": mask}
        critic = Critic(
            enc.dim(spec.all_keys),
            spec.action_dim,
            self.heads,
            cfg.ensemble_size,
            cfg.hidden_dim,
            spec.num_gripper_actions,
            cfg.norm,
            masks,
        )
        return nn.ModuleDict({"critic": critic})

    def extra_critic_params(self, core) -> list:
        return []

    def gripper_actor_params(self, core) -> list:
        return list(core.gripper.parameters())

    @staticmethod
    def gripper_action(
        gripper: nn.Module, feats: torch.Tensor, greedy: bool, generator: torch.Generator | None = None
    ) -> torch.Tensor:
        logits = gripper(feats)
        if greedy:
            return logits.argmax(-1)
        return torch.multinomial(F.softmax(logits, dim=-1), 1, generator=generator).squeeze(-1)

    # ------------------------------------------------------------------ helpers
    def _policies(self, core, feats: dict):
        spec = core.spec
        a_c, logp_c = core.arm_actor.sample(core.cat(feats, spec.arm_keys))
        logits = core.gripper(core.cat(feats, spec.gripper_keys))
        logp_d = F.log_softmax(logits, dim=-1)
        return a_c, logp_c, logp_d.exp(), logp_d

    def _next_state(self, core, b: dict):
        """Both actors' actions at s' (online encoder) and the target encoder's z' (no gradient)."""
        next_feats = core.encode(b["next_obs"])
        z_next = core.cat(core.encode(b["next_obs"], target=True), core.spec.all_keys)
        return (*self._policies(core, next_feats), z_next)

    # ------------------------------------------------------------------ DESIGN §3.2
    def critic_loss(self, core, b: dict):
        cfg, keys = core.cfg, core.spec.all_keys
        with torch.no_grad():
            a_next, logp_next, p_next, logp_d_next, z_next = self._next_state(core, b)
            q_next = core.target_critics["critic"](z_next, a_next).min(dim=1).values  # m^k(d): (H, B, 3)
            alpha_c, alpha_d = core.alpha_c(), core.alpha_d()
            mask = core.bootstrap_mask(b)
            v_first = (p_next * (q_next[0] - alpha_d * logp_d_next)).sum(-1)
            if cfg.entropy_backup:
                v_first = v_first - alpha_c * logp_next
            r_grasp = core.grasp_reward(b)
            if self.decomposed:
                v_grasp = (p_next * q_next[1]).sum(-1)
                targets = torch.stack([b["r_task"] + cfg.gamma * mask * v_first, r_grasp + cfg.gamma * mask * v_grasp])
            else:
                targets = (b["r_task"] + r_grasp + cfg.gamma * mask * v_first)[None]
        z = core.cat(core.encode(b["obs"]), keys)
        q_all = core.critics["critic"](z, b["a_c"])  # (H, E, B, 3)
        index = b["a_d"].long()[None, None, :, None].expand(*q_all.shape[:3], 1)
        q = q_all.gather(-1, index).squeeze(-1)  # (H, E, B)
        per_head = ((q - targets[:, None]) ** 2).mean(dim=(1, 2))
        losses = {f"critic_{h}": per_head[i] for i, h in enumerate(self.heads)}
        metrics = {f"q/{h}": q[i].mean().detach() for i, h in enumerate(self.heads)}
        metrics.update({f"target/{h}": targets[i].mean() for i, h in enumerate(self.heads)})
        return losses, metrics

    # ------------------------------------------------------------------ DESIGN §3.3
    def q_mix(self, core, q: torch.Tensor) -> torch.Tensor:
        """Aggregate the ensemble (mean | min) and mix the heads: Q_task + lambda_g Q_grasp -> (B, 3)."""
        agg = q.mean(dim=1) if core.cfg.actor_ensemble_agg == "mean" else q.min(dim=1).values
        return agg[0] + core.cfg.grasp_value_coef * agg[1] if self.decomposed else agg[0]

    def actor_losses(self, core, b: dict):
        with torch.no_grad():
            feats = core.encode(b["obs"])  # stop-grad features: actors never train the encoder
        z = core.cat(feats, core.spec.all_keys)
        a_c, logp_c, p, logp_d = self._policies(core, feats)
        with frozen(core.critics):
            q_mix = self.q_mix(core, core.critics["critic"](z, a_c))
        return self.hybrid_actor_losses(core, logp_c, p, logp_d, (p.detach() * q_mix).sum(-1), q_mix)

    @staticmethod
    def hybrid_actor_losses(core, logp_c, p, logp_d, arm_value, gripper_values):
        """L_arm, L_gripper, L_alpha_c, L_alpha_d of DESIGN §3.3 given the values the actors climb.

        `arm_value` (B,) carries the gradient to a_c; `gripper_values` (B, 3) is used stop-grad.
        """
        cfg = core.cfg
        alpha_c, alpha_d = core.alpha_c(), core.alpha_d()
        entropy_c = -logp_c.detach().mean()
        entropy_d = -(p * logp_d).sum(-1).mean().detach()
        losses = {
            "arm": (alpha_c.detach() * logp_c - arm_value).mean(),
            "gripper": (p * (alpha_d.detach() * logp_d - gripper_values.detach())).sum(-1).mean(),
            "alpha_c": alpha_c * (entropy_c - cfg.target_entropy_c),
            "alpha_d": alpha_d * (entropy_d - cfg.target_entropy_d),
        }
        metrics = {
            "alpha_c": alpha_c.detach(),
            "alpha_d": alpha_d.detach(),
            "entropy/arm": entropy_c,
            "entropy/gripper": entropy_d,
        }
        return losses, metrics
