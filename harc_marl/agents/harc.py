"""HARC losses: centralized two-head critic, hybrid SAC actors (DESIGN §3.2, §3.3).

`decomposed=False` is the `harc_no_hra` ablation: one head regresses r_task + r_grasp, with the
same discrete-entropy backup the task head has. The open choices of DESIGN §3.3 are config flags
(paper-literal defaults): `arm_grasp_value_coef` (lambda_g in the arm's objective, apart from the
gripper's `grasp_value_coef`), `grasp_head` (direct, or -Phi(s) + a learned residual),
`arm_objective` (under the gripper's p, or at the batch's executed a_d), `critic_gripper_input`
(three outputs, one per a_d, or a_d one-hot as an input), `next_gripper_value` (the expectation
under p', or the action greedy on p' or on the target critic).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F  # noqa: N812
from torch import nn

from harc_marl.agents.base import AgentSpec, frozen
from harc_marl.config import AgentConfig, critic_norm
from harc_marl.nets import Critic, GripperActor, ObservationEncoder


class HARC:
    gripper_is_critic = False  # the gripper module is an actor trained by its own loss

    def __init__(self, decomposed: bool = True):
        self.decomposed = decomposed
        self.heads = ("task", "grasp") if decomposed else ("total",)
        self.gripper_joint_obs = False

    def configure(self, cfg: AgentConfig) -> None:
        """Settings of the config the modules are built with (called by `make_method`)."""
        self.gripper_joint_obs = cfg.gripper_joint_obs

    # ------------------------------------------------------------------ modules (DESIGN §3.1)
    def gripper_input_keys(self, spec: AgentSpec) -> tuple[str, ...]:
        return spec.all_keys if self.gripper_joint_obs else tuple(sorted(spec.gripper_keys))

    def build_gripper(self, spec: AgentSpec, cfg: AgentConfig, enc: ObservationEncoder) -> nn.Module:
        keys = self.gripper_input_keys(spec)
        return GripperActor(enc.dim(keys), cfg.hidden_dim, cfg.norm, spec.num_gripper_actions)

    def build_critics(self, spec: AgentSpec, cfg: AgentConfig, enc: ObservationEncoder) -> nn.ModuleDict:
        masks = None
        if cfg.grasp_head_input == "wrist" and self.decomposed:
            mask = torch.cat([torch.full((enc.dims[k],), float(k in spec.gripper_keys)) for k in spec.all_keys])
            masks = {"grasp": mask}
        n_d = spec.num_gripper_actions
        as_input = cfg.critic_gripper_input == "input"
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

    def q_values(self, core, critic: nn.Module, z: torch.Tensor, a_c: torch.Tensor, phi: torch.Tensor):
        """Q^k_i(s, a_c, d) for every head k, member i and gripper action d: (H, E, B, 3).

        `critic_gripper_input="input"` evaluates the critic once per d on [z, a_c, onehot(d)];
        `grasp_head="residual"` adds -Phi(s) to the grasp head's output (its fixed point built in)."""
        cfg, n_d = core.cfg, core.spec.num_gripper_actions
        if cfg.critic_gripper_input == "input":
            batch = z.shape[0]
            onehot = torch.eye(n_d, device=z.device, dtype=z.dtype).expand(batch, n_d, n_d)
            zz = z.unsqueeze(1).expand(batch, n_d, z.shape[-1]).reshape(batch * n_d, -1)
            aa = torch.cat([a_c.unsqueeze(1).expand(batch, n_d, a_c.shape[-1]), onehot], -1).reshape(batch * n_d, -1)
            q = critic(zz, aa).reshape(len(self.heads), cfg.ensemble_size, batch, n_d)
        else:
            q = critic(z, a_c)
        if cfg.grasp_head == "residual" and self.decomposed:
            q = torch.cat([q[:1], q[1:] - phi[None, None, :, None]])
        return q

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
        logits = core.gripper(core.cat(feats, self.gripper_input_keys(spec)))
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
            q_next = self.q_values(core, core.target_critics["critic"], z_next, a_next, b["next_potential"])
            q_next = core.target_min(q_next)  # m^k(d): (H, B, 3)
            alpha_c, alpha_d = core.alpha_c(), core.alpha_d()
            mask = core.bootstrap_mask(b)
            weights, entropy = self.next_gripper_weights(core, p_next, logp_d_next, q_next, b)
            entropy_term = alpha_d * entropy if cfg.gripper_entropy_backup else torch.zeros_like(entropy)
            v_first = (weights * q_next[0]).sum(-1) + entropy_term
            if cfg.entropy_backup:
                v_first = v_first - alpha_c * logp_next
            r_grasp = core.grasp_reward(b)
            if self.decomposed:
                v_grasp = (weights * q_next[1]).sum(-1)
                targets = torch.stack([b["r_task"] + cfg.gamma * mask * v_first, r_grasp + cfg.gamma * mask * v_grasp])
            else:
                targets = (b["r_task"] + r_grasp + cfg.gamma * mask * v_first)[None]
        z = core.cat(core.encode(b["obs"]), keys)
        q_all = self.q_values(core, core.critics["critic"], z, b["a_c"], b["potential"])  # (H, E, B, 3)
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

    @staticmethod
    def partner_swap(b: dict, p_next: torch.Tensor, q_next_task: torch.Tensor) -> dict:
        """The partner probe (DESIGN §5): V_task(s') under the current gripper p' minus its value at the
        gripper action the data executed at s' (where the batch has it), mean and mean absolute."""
        if "has_next" not in b:
            return {}
        has = b["has_next"]
        data = q_next_task.gather(-1, b["next_a_d"].long()[:, None]).squeeze(-1)
        gap = ((p_next * q_next_task).sum(-1) - data) * has
        n = has.sum().clamp(min=1.0)
        return {"diag/partner_swap": gap.sum() / n, "diag/partner_swap_abs": gap.abs().sum() / n}

    @staticmethod
    def next_gripper_weights(core, p_next, logp_d_next, q_next, b: dict):
        """How V(s') weighs the next gripper actions, and the entropy term the task head backs up.

        `expected` (DESIGN §3.2): p'(d) and H(p'); `policy_greedy`: one-hot argmax p'; `critic_greedy`:
        one-hot argmax_d of m^task(d) + lambda_g m^grasp(d) (a greedy backup has no entropy term);
        `data`: the gripper action the data executed at s' (MADDPG's partner from the buffer), no entropy
        term, falling back to `expected` where the stored episode ends at s'."""
        choice = core.cfg.next_gripper_value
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

    def task_value(self, core, obs: dict) -> torch.Tensor:
        """V_task(s) = sum_d p(d) mean_i Q^task_i(s, mu_c(s), d) at the arm's mean action (B,): a probe (§5)."""
        feats, z, a_c = core.mean_arm_action(obs)
        p = F.softmax(core.gripper(core.cat(feats, self.gripper_input_keys(core.spec))), dim=-1)
        q = self.q_values(core, core.critics["critic"], z, a_c, torch.zeros_like(z[:, 0]))
        return (p * q[0].mean(dim=0)).sum(-1)

    # ------------------------------------------------------------------ diagnostics (DESIGN §5)
    def gripper_probs(self, core, feats: dict) -> torch.Tensor:
        """The gripper actor's p(d | s) (B, 3)."""
        return F.softmax(core.gripper(core.cat(feats, self.gripper_input_keys(core.spec))), dim=-1)

    def gripper_values(self, core, feats: dict) -> torch.Tensor:
        """The values the gripper actor climbs, Q_mix(s, mu_c(s), d) at the arm's mean action (B, 3)."""
        z = core.cat(feats, core.spec.all_keys)
        a_c, _ = core.arm_actor.sample(core.cat(feats, core.spec.arm_keys), deterministic=True)
        return self.q_mix(core, self.q_values(core, core.critics["critic"], z, a_c, torch.zeros_like(z[:, 0])))

    def arm_head_values(self, core, feats: dict, a_c: torch.Tensor) -> torch.Tensor:
        """Each head's value of the arm action a_c, the ensemble mean, under the gripper's p (H, B)."""
        z = core.cat(feats, core.spec.all_keys)
        q = self.q_values(core, core.critics["critic"], z, a_c, torch.zeros_like(z[:, 0])).mean(dim=1)
        return (self.gripper_probs(core, feats)[None] * q).sum(-1)

    def action_gradients(self, core, feats: dict) -> dict:
        """||dQ_grasp/da_c|| / ||dQ_task/da_c|| at the arm's mean action (batch means of the norms): how much
        the grasp head would steer the arm against the task head (DESIGN §3.3)."""
        if not self.decomposed:
            return {}
        a_c, _ = core.arm_actor.sample(core.cat(feats, core.spec.arm_keys), deterministic=True)
        a_c = a_c.detach().requires_grad_(True)
        with frozen(core.critics):
            values = self.arm_head_values(core, feats, a_c)
            (g_task,) = torch.autograd.grad(values[0].sum(), a_c, retain_graph=True)
            (g_grasp,) = torch.autograd.grad(values[1].sum(), a_c)
        norm_task, norm_grasp = g_task.norm(dim=-1).mean(), g_grasp.norm(dim=-1).mean()
        return {"diag/grasp_task_grad_ratio": (norm_grasp / norm_task.clamp(min=1e-12)).detach()}

    # ------------------------------------------------------------------ DESIGN §3.3
    def q_mix(self, core, q: torch.Tensor, grasp_coef: float | None = None) -> torch.Tensor:
        """Aggregate the ensemble (mean | min) and mix the heads: Q_task + lambda_g Q_grasp -> (B, 3).
        `grasp_coef` defaults to the gripper's lambda_g (`grasp_value_coef`)."""
        agg = q.mean(dim=1) if core.cfg.actor_ensemble_agg == "mean" else q.min(dim=1).values
        coef = core.cfg.grasp_value_coef if grasp_coef is None else grasp_coef
        if not self.decomposed or q.shape[0] == 1:  # one head, or the grasp head left out (its weight is 0)
            return agg[0]
        return agg[0] + coef * agg[1]

    def actor_losses(self, core, b: dict):
        with torch.no_grad():
            feats = core.encode(b["obs"])  # stop-grad features: actors never train the encoder
        z = core.cat(feats, core.spec.all_keys)
        a_c, logp_c, p, logp_d = self._policies(core, feats)
        with frozen(core.critics):
            q = self.q_values(core, core.critics["critic"], z, a_c, b["potential"])
        q_arm = self.q_mix(core, q, core.cfg.arm_grasp_value_coef)
        if core.cfg.gripper_objective == "executed":  # MADDPG: the partner's action from the batch
            with torch.no_grad():
                q = self.q_values(core, core.critics["critic"], z, b["a_c"], b["potential"])
        q_gripper = self.q_mix(core, q)
        return self.hybrid_actor_losses(core, logp_c, p, logp_d, self.arm_value(core, q_arm, p, b), q_gripper)

    @staticmethod
    def arm_value(core, q_arm: torch.Tensor, p: torch.Tensor, b: dict) -> torch.Tensor:
        """What the arm climbs (B,): sum_d sg(p(d)) Q_mix(d) (DESIGN §3.3), or Q_mix at the batch's a_d."""
        if core.cfg.arm_objective == "executed":
            return q_arm.gather(-1, b["a_d"].long()[:, None]).squeeze(-1)
        return (p.detach() * q_arm).sum(-1)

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
