"""The two hybrid actors every HARC form shares: a continuous SAC arm and a discrete SAC gripper, their
objectives and temperatures, and the probes of DESIGN §5 (docs/design.md §3.1, §3.3). `harc.HARC` (each
actor against its own critic, the default) and `harc_joint.JointHARC` (one critic on the joint action,
the paper's) add their critics and the losses that train them.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F  # noqa: N812
from torch import nn

from harc_marl.agents.base import AgentSpec, frozen
from harc_marl.agents.batch import Features, LossBatch
from harc_marl.agents.nets import GripperActor, ObservationEncoder
from harc_marl.config import AgentConfig

# Fields a loss set has no place for (a non-default value is an error, never silently ignored):
# the joint critic's own choices under per-agent critics and theirs under the joint critic, the grasp head's
# under one head (docs/design.md §3.3)
JOINT_CRITIC_ONLY = ("joint",)  # the joint critic's own options (harc_joint.JointOptions)
PER_AGENT_ONLY = ("gripper_switch_penalty",)  # the gripper's own critic's choices (harc.HARC)
ONE_HEAD_IGNORES = ("grasp_value_coef", "arm_grasp_value_coef", "critic_trunk", "gripper_switch_penalty")
TASK_HEAD_IGNORES = ("grasp_reward_coef", "terminal_potential_zero")  # r_grasp's: the task head alone never reads it


class HybridActors:
    """Shared by HARC's forms; a subclass builds the critics and gives `critic_loss`, `actor_losses`,
    `task_value`, `gripper_values` and `arm_head_values`."""

    own_choices: tuple[str, ...] = ()  # AgentConfig fields only this critic reads (the others ignore them)
    gripper_is_critic = False  # the gripper module is an actor trained by its own loss

    def __init__(self, decomposed: bool = True, grasp_head: bool = True):
        """`decomposed=False`: one head on r_task + r_grasp; `grasp_head=False`: the task head alone, on r_task
        (r_grasp, the shaping and the switch penalty, unused)."""
        if not (decomposed or grasp_head):
            raise ValueError("one head on r_task + r_grasp (decomposed=False) has no grasp head to leave out")
        self.decomposed = decomposed and grasp_head  # a task and a grasp head
        self.heads = ("task", "grasp") if self.decomposed else ("total",) if grasp_head else ("task",)
        self.gripper_joint_obs = False

    @property
    def ignored_fields(self) -> tuple[str, ...]:
        out = PER_AGENT_ONLY if self.own_choices else JOINT_CRITIC_ONLY
        if self.heads == ("task",):
            out = (*out, *TASK_HEAD_IGNORES)
        return out if self.decomposed else tuple(dict.fromkeys((*out, *ONE_HEAD_IGNORES)))

    def configure(self, cfg: AgentConfig) -> None:
        """Settings of the config the modules are built with (called by `make_method`)."""
        self.gripper_joint_obs = cfg.gripper_joint_obs

    def gripper_input_keys(self, spec: AgentSpec) -> tuple[str, ...]:
        return spec.all_keys if self.gripper_joint_obs else tuple(sorted(spec.gripper_keys))

    def build_gripper(self, spec: AgentSpec, cfg: AgentConfig, enc: ObservationEncoder) -> nn.Module:
        keys = self.gripper_input_keys(spec)
        return GripperActor(enc.dim(keys), cfg.hidden_dim, cfg.norm, spec.num_gripper_actions)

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

    @staticmethod
    def _policies(core, f: Features):
        """Both actors at the features `f`: a_c, log pi_c(a_c), p(d) and log p(d)."""
        a_c, logp_c = core.arm_actor.sample(f.arm)
        logp_d = F.log_softmax(core.gripper(f.gripper), dim=-1)
        return a_c, logp_c, logp_d.exp(), logp_d

    def _next_state(self, core, b: LossBatch):
        """Both actors' actions at s' (online encoder) and the target encoder's z' (no gradient)."""
        return (*self._policies(core, b.next_obs), b.next_target.z)

    @staticmethod
    def partner_swap(b: LossBatch, p_next: torch.Tensor, q_next_task: torch.Tensor) -> dict:
        """The partner probe (DESIGN §5): V_task(s') under the current gripper p' minus its value at the
        gripper action the data executed at s' (where the batch has it), mean and mean absolute."""
        if "has_next" not in b:
            return {}
        has = b["has_next"]
        data = q_next_task.gather(-1, b["next_a_d"].long()[:, None]).squeeze(-1)
        gap = ((p_next * q_next_task).sum(-1) - data) * has
        n = has.sum().clamp(min=1.0)
        return {"diag/partner_swap": gap.sum() / n, "diag/partner_swap_abs": gap.abs().sum() / n}

    def gripper_probs(self, core, f: Features) -> torch.Tensor:
        """The gripper actor's p(d | s) (B, 3)."""
        return F.softmax(core.gripper(f.gripper), dim=-1)

    def action_gradients(self, core, f: Features) -> dict:
        """||dQ_grasp/da_c|| / ||dQ_task/da_c|| at the arm's mean action (batch means of the norms): how much
        the grasp head would steer the arm against the task head (DESIGN §3.3)."""
        if not self.decomposed:
            return {}
        a_c, _ = core.arm_actor.sample(f.arm, deterministic=True)
        a_c = a_c.detach().requires_grad_(True)
        with frozen(core.critics):
            values = self.arm_head_values(core, f, a_c)
            (g_task,) = torch.autograd.grad(values[0].sum(), a_c, retain_graph=True)
            (g_grasp,) = torch.autograd.grad(values[1].sum(), a_c)
        norm_task, norm_grasp = g_task.norm(dim=-1).mean(), g_grasp.norm(dim=-1).mean()
        return {"diag/grasp_task_grad_ratio": (norm_grasp / norm_task.clamp(min=1e-12)).detach()}

    def q_mix(self, core, q: torch.Tensor, grasp_coef: float | None = None) -> torch.Tensor:
        """Aggregate the ensemble (mean | min) and mix the heads: Q_task + lambda_g Q_grasp -> (B, 3).
        `grasp_coef` defaults to the gripper's lambda_g (`grasp_value_coef`)."""
        agg = q.mean(dim=1) if core.cfg.actor_ensemble_agg == "mean" else q.min(dim=1).values
        coef = core.cfg.grasp_value_coef if grasp_coef is None else grasp_coef
        if not self.decomposed or q.shape[0] == 1:  # one head, or the grasp head left out (its weight is 0)
            return agg[0]
        return agg[0] + coef * agg[1]

    def gripper_losses(self, core, b: LossBatch) -> tuple[dict, dict] | None:
        """None: the joint critic's gripper objective reads the arm's action (`harc.HARC` has its own)."""
        return None

    @staticmethod
    def gripper_objective(core, p, logp_d, gripper_values) -> tuple[dict, dict]:
        """L_gripper and L_alpha_d of DESIGN §3.3 given the values the gripper climbs (B, 3), used stop-grad."""
        alpha_d = core.alpha_d()
        entropy_d = -(p * logp_d).sum(-1).mean().detach()
        losses = {
            "gripper": (p * (alpha_d.detach() * logp_d - gripper_values.detach())).sum(-1).mean(),
            "alpha_d": alpha_d * (entropy_d - core.cfg.target_entropy_d),
        }
        return losses, {"alpha_d": alpha_d.detach(), "entropy/gripper": entropy_d}

    @classmethod
    def hybrid_actor_losses(cls, core, logp_c, p, logp_d, arm_value, gripper_values):
        """L_arm, L_gripper, L_alpha_c, L_alpha_d of DESIGN §3.3 given the values the actors climb.

        `arm_value` (B,) carries the gradient to a_c; `gripper_values` (B, 3) is used stop-grad.
        """
        alpha_c = core.alpha_c()
        entropy_c = -logp_c.detach().mean()
        gripper, gripper_metrics = cls.gripper_objective(core, p, logp_d, gripper_values)
        losses = {
            "arm": (alpha_c.detach() * logp_c - arm_value).mean(),
            "gripper": gripper["gripper"],
            "alpha_c": alpha_c * (entropy_c - core.cfg.target_entropy_c),
            "alpha_d": gripper["alpha_d"],
        }
        metrics = {
            "alpha_c": alpha_c.detach(),
            "alpha_d": gripper_metrics["alpha_d"],
            "entropy/arm": entropy_c,
            "entropy/gripper": gripper_metrics["entropy/gripper"],
        }
        return losses, metrics
