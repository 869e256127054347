"""The paper's centralized critic: one two-head critic on the joint action (DESIGN §3.2, §3.3), the
`harc_joint` and `harc_paper` methods (`decomposed=False`: `harc_joint_no_hra`, one head on r_task + r_grasp).

Q^k_i(s, a_c, d) for heads k (task, grasp), members i, all three gripper actions d at once. Beside the
shared fields it reads (`grasp_value_coef`, `arm_grasp_value_coef`: lambda_g in each actor's objective;
`critic_trunk`), its open choices are its own options, `JointOptions` (`--joint NAME=VALUE`), which no
other method carries.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import torch
import torch.nn.functional as F  # noqa: N812
from torch import nn

from harc_marl.agents.base import AgentSpec, frozen
from harc_marl.agents.batch import Features, LossBatch
from harc_marl.agents.hybrid import JOINT_CRITIC_ONLY, HybridActors
from harc_marl.agents.nets import Critic, ObservationEncoder
from harc_marl.config import AgentConfig, critic_norm, option_field


@dataclass(frozen=True)
class JointOptions:
    """The joint critic's own choices (DESIGN §3.3): `AgentConfig.joint` holds the ones that differ from
    these defaults, the CLI sets them with `--joint NAME=VALUE` (repeatable)."""

    grasp_head: str = option_field(
        "direct", "grasp head: direct, or -Phi(s) + a learned residual", ("direct", "residual")
    )
    arm_objective: str = option_field(
        "expected", "the arm climbs Q_mix under the gripper's p, or at the batch's a_d", ("expected", "executed")
    )
    gripper_objective: str = option_field(
        "sampled",
        "the gripper climbs Q_mix at a fresh a_c ~ pi_c or at the batch's executed a_c",
        ("sampled", "executed"),
    )
    critic_gripper_input: str = option_field(
        "outputs", "the critic sees a_d as one output per action, or as a one-hot input", ("outputs", "input")
    )
    next_gripper_value: str = option_field(
        "expected",
        "V(s') under p', at the gripper action greedy on p' or on the target critic, or at the data's next a_d",
        ("expected", "policy_greedy", "critic_greedy", "data"),
    )
    gripper_entropy_backup: bool = option_field(True, "alpha_d H(p') in the task head's target (DESIGN §3.2)")
    entropy_backup: bool = option_field(False, "the arm's entropy in the task head's target (Table I: False)")
    grasp_head_input: str = option_field("all", "features the grasp head sees", ("all", "wrist"))

    @classmethod
    def of(cls, agent: AgentConfig, decomposed: bool = True) -> JointOptions:
        """`agent.joint` as options; an unknown name, a value outside its choices or of the wrong type, or a
        grasp-head option on one head raises ValueError naming it."""
        fields = {f.name: f for f in dataclasses.fields(cls)}
        for name, value in agent.joint.items():
            f = fields.get(name)
            if f is None:
                raise ValueError(f"unknown joint option {name!r}; the joint critic's options: {', '.join(fields)}")
            choices = f.metadata.get("choices")
            if choices is not None and value not in choices:
                raise ValueError(f"joint option {name} must be one of {choices}, got {value!r}")
            if isinstance(f.default, bool) and not isinstance(value, bool):
                raise ValueError(f"joint option {name} must be true or false, got {value!r}")
            if not decomposed and name in ("grasp_head", "grasp_head_input"):
                raise ValueError(
                    f"joint option {name} does not apply to method {agent.method!r} (one head, no grasp head)"
                )
        options = cls(**agent.joint)
        if agent.critic_trunk == "shared" and options.grasp_head_input != "all":
            raise ValueError("critic_trunk shared gives every head the same features: grasp_head_input must be 'all'")
        return options


class JointHARC(HybridActors):
    """One critic over the joint action, both actors climb it (DESIGN §3.2, §3.3)."""

    own_choices = JOINT_CRITIC_ONLY

    def configure(self, cfg: AgentConfig) -> None:
        super().configure(cfg)
        self.options = JointOptions.of(cfg, self.decomposed)

    def build_critics(self, spec: AgentSpec, cfg: AgentConfig, enc: ObservationEncoder) -> nn.ModuleDict:
        masks = None
        if self.options.grasp_head_input == "wrist" and self.decomposed:
            mask = torch.cat([torch.full((enc.dims[k],), float(k in spec.gripper_keys)) for k in spec.all_keys])
            masks = {"grasp": mask}
        n_d = spec.num_gripper_actions
        as_input = self.options.critic_gripper_input == "input"
        critic = Critic(
            enc.dim(spec.all_keys),
            spec.action_dim + (n_d if as_input else 0),
            self.heads,
            cfg.ensemble_size,
            cfg.hidden_dim,
            1 if as_input else n_d,
            critic_norm(cfg),
            masks,
            shared_trunk=cfg.critic_trunk == "shared",
        )
        return nn.ModuleDict({"critic": critic})

    def q_values(
        self, core, critic: nn.Module, z: torch.Tensor, a_c: torch.Tensor, phi: torch.Tensor, members=None
    ) -> torch.Tensor:
        """Q^k_i(s, a_c, d) for every head k, member i (or the `members` named) and gripper action d: (H, E, B, 3).

        `critic_gripper_input="input"` evaluates the critic once per d on [z, a_c, onehot(d)];
        `grasp_head="residual"` adds -Phi(s) to the grasp head's output (its fixed point built in)."""
        n_d = core.spec.num_gripper_actions
        if self.options.critic_gripper_input == "input":
            batch = z.shape[0]
            onehot = torch.eye(n_d, device=z.device, dtype=z.dtype).expand(batch, n_d, n_d)
            zz = z.unsqueeze(1).expand(batch, n_d, z.shape[-1]).reshape(batch * n_d, -1)
            aa = torch.cat([a_c.unsqueeze(1).expand(batch, n_d, a_c.shape[-1]), onehot], -1).reshape(batch * n_d, -1)
            q = critic(zz, aa, members=members)  # (H, E or len(members), B * n_d, 1)
            q = q.reshape(*q.shape[:2], batch, n_d)
        else:
            q = critic(z, a_c, members=members)
        if self.options.grasp_head == "residual" and self.decomposed:
            q = torch.cat([q[:1], q[1:] - phi[None, None, :, None]])
        return q

    def critic_loss(self, core, b: LossBatch):
        cfg, mask = core.cfg, b.mask
        with torch.no_grad():
            a_next, logp_next, p_next, logp_d_next, z_next = self._next_state(core, b)
            critic, members = core.target_critics["critic"], core.target_members()
            q_next = self.q_values(core, critic, z_next, a_next, b["next_potential"], members)
            q_next = core.target_min(q_next)  # m^k(d): (H, B, 3)
            alpha_c, alpha_d = core.alpha_c(), core.alpha_d()
            weights, entropy = self.next_gripper_weights(core, p_next, logp_d_next, q_next, b)
            entropy_term = alpha_d * entropy if self.options.gripper_entropy_backup else torch.zeros_like(entropy)
            v_first = (weights * q_next[0]).sum(-1) + entropy_term
            if self.options.entropy_backup:
                v_first = v_first - alpha_c * logp_next
            r_grasp = b.r_grasp
            if self.decomposed:
                v_grasp = (weights * q_next[1]).sum(-1)
                targets = torch.stack([b["r_task"] + cfg.gamma * mask * v_first, r_grasp + cfg.gamma * mask * v_grasp])
            else:
                targets = (b["r_task"] + r_grasp + cfg.gamma * mask * v_first)[None]
        q_all = self.q_values(core, core.critics["critic"], b.obs.z, b["a_c"], b["potential"])  # (H, E, B, 3)
        index = b["a_d"].long()[None, None, :, None].expand(*q_all.shape[:3], 1)
        q = q_all.gather(-1, index).squeeze(-1)  # (H, E, B)
        per_head = ((q - targets[:, None]) ** 2).mean(dim=(1, 2))
        losses = {f"critic_{h}": per_head[i] for i, h in enumerate(self.heads)}
        metrics = {f"q/{h}": q[i].mean().detach() for i, h in enumerate(self.heads)}
        metrics.update({f"target/{h}": targets[i].mean() for i, h in enumerate(self.heads)})
        metrics["diag/gripper_entropy_in_target"] = (cfg.gamma * mask * entropy_term).mean()
        metrics.update(self.partner_swap(b, p_next, q_next[0]))
        if self.decomposed:  # the grasp head's exact value is <= -Phi(s) (DESIGN §3.3): how far it breaks that
            excess = q[1].detach().mean(0) + b["potential"]
            metrics["bound/q_grasp_plus_phi"] = excess.mean()
            metrics["bound/q_grasp_plus_phi_above_0"] = (excess > 0).float().mean()
        return losses, metrics

    def next_gripper_weights(self, core, p_next, logp_d_next, q_next, b: LossBatch):
        """How V(s') weighs the next gripper actions, and the entropy term the task head backs up.

        `expected` (DESIGN §3.2): p'(d) and H(p'); `policy_greedy`: one-hot argmax p'; `critic_greedy`:
        one-hot argmax_d of m^task(d) + lambda_g m^grasp(d) (a greedy backup has no entropy term);
        `data`: the gripper action the data executed at s' (MADDPG's partner from the buffer), no entropy
        term, falling back to `expected` where the stored episode ends at s'."""
        choice = self.options.next_gripper_value
        entropy = -(p_next * logp_d_next).sum(-1)
        if choice == "expected":
            return p_next, entropy
        if choice == "data":
            has = b["has_next"][:, None]
            data = F.one_hot(b["next_a_d"].long(), p_next.shape[-1]).to(p_next.dtype)
            return has * data + (1 - has) * p_next, (1 - has[:, 0]) * entropy
        if choice == "policy_greedy":
            best = p_next.argmax(-1)
        else:
            mix = q_next[0] + core.cfg.grasp_value_coef * q_next[1] if q_next.shape[0] > 1 else q_next[0]
            best = mix.argmax(-1)
        return F.one_hot(best, p_next.shape[-1]).to(p_next.dtype), torch.zeros_like(p_next[:, 0])

    def task_value(self, core, f: Features) -> torch.Tensor:
        """V_task(s) = sum_d p(d) mean_i Q^task_i(s, mu_c(s), d) at the arm's mean action (B,): a probe (§5)."""
        a_c, _ = core.arm_actor.sample(f.arm, deterministic=True)
        p = self.gripper_probs(core, f)
        q = self.q_values(core, core.critics["critic"], f.z, a_c, torch.zeros_like(f.z[:, 0]))
        return (p * q[0].mean(dim=0)).sum(-1)

    def gripper_values(self, core, f: Features) -> torch.Tensor:
        """The values the gripper actor climbs, Q_mix(s, mu_c(s), d) at the arm's mean action (B, 3)."""
        a_c, _ = core.arm_actor.sample(f.arm, deterministic=True)
        return self.q_mix(core, self.q_values(core, core.critics["critic"], f.z, a_c, torch.zeros_like(f.z[:, 0])))

    def arm_head_values(self, core, f: Features, a_c: torch.Tensor) -> torch.Tensor:
        """Each head's value of the arm action a_c, the ensemble mean, under the gripper's p (H, B)."""
        q = self.q_values(core, core.critics["critic"], f.z, a_c, torch.zeros_like(f.z[:, 0])).mean(dim=1)
        return (self.gripper_probs(core, f)[None] * q).sum(-1)

    def actor_losses(self, core, b: LossBatch):
        z = b.obs.z  # stop-grad features: actors never train the encoder
        a_c, logp_c, p, logp_d = self._policies(core, b.obs)
        with frozen(core.critics):
            q = self.q_values(core, core.critics["critic"], z, a_c, b["potential"])
        q_arm = self.q_mix(core, q, core.cfg.arm_grasp_value_coef)
        if self.options.gripper_objective == "executed":  # MADDPG: the partner's action from the batch
            with torch.no_grad():
                q = self.q_values(core, core.critics["critic"], z, b["a_c"], b["potential"])
        q_gripper = self.q_mix(core, q)
        return self.hybrid_actor_losses(core, logp_c, p, logp_d, self.arm_value(core, q_arm, p, b), q_gripper)

    def arm_value(self, core, q_arm: torch.Tensor, p: torch.Tensor, b: LossBatch) -> torch.Tensor:
        """What the arm climbs (B,): sum_d sg(p(d)) Q_mix(d) (DESIGN §3.3), or Q_mix at the batch's a_d."""
        if self.options.arm_objective == "executed":
            return q_arm.gather(-1, b["a_d"].long()[:, None]).squeeze(-1)
        return (p.detach() * q_arm).sum(-1)
