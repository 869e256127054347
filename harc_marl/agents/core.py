"""The shared agent core: encoders, critic, actors, targets, optimizers and the update schedule (DESIGN §3.4).

A `Method` (HARC, an ablation or the HIL-SERL baseline) builds the critic and gripper modules and
supplies the losses; everything else — batches, augmentation, Polyak targets, the 2-critic-steps /
actor-every-4th schedule, NaN checks, checkpoint state — lives here, once.
"""

from __future__ import annotations

import copy
import functools
import warnings

import torch
from torch import nn

from harc_marl.agents.augment import random_shift
from harc_marl.agents.base import CLOSE, OPEN, AgentSpec, NonFiniteLossError, frozen, resolve_device, to_torch
from harc_marl.agents.batch import Features, LossBatch
from harc_marl.agents.methods import make_method
from harc_marl.agents.nets import ObservationEncoder, Temperature, has_bf16_kernel, set_matmul_dtype
from harc_marl.agents.policy import build_actor_side
from harc_marl.config import AgentConfig

__all__ = ["AgentCore", "AgentSpec", "NonFiniteLossError", "frozen", "resolve_device", "to_torch"]


class AgentCore(nn.Module):
    """Learner-side agent: all networks, their targets and optimizers, and `update()` (DESIGN §3.4)."""

    def __init__(self, spec: AgentSpec, cfg: AgentConfig, device: torch.device | str = "cpu"):
        super().__init__()
        self.spec, self.cfg = spec, cfg
        self.method = make_method(cfg)
        actor_side = build_actor_side(spec, cfg, self.method)
        self.encoder, self.arm_actor, self.gripper = (
            actor_side["encoder"],
            actor_side["arm_actor"],
            actor_side["gripper"],
        )
        self.critics = self.method.build_critics(spec, cfg, self.encoder)  # ModuleDict
        set_matmul_dtype(self.critics, cfg.critic_matmul)  # before the targets copy it
        self.alpha_c = Temperature(cfg.init_alpha_c)
        self.alpha_d = Temperature(cfg.init_alpha_d)
        self.target_encoder = copy.deepcopy(self.encoder).requires_grad_(False)
        self.target_critics = copy.deepcopy(self.critics).requires_grad_(False)
        # a gripper module that is itself a critic (HIL-SERL's DQN) gets a Polyak target too
        self.target_gripper = (
            copy.deepcopy(self.gripper).requires_grad_(False) if self.method.gripper_is_critic else None
        )
        self.device = torch.device(device)
        self.to(self.device)
        if cfg.bf16_autocast and spec.image_keys and not has_bf16_kernel(self.device):
            warnings.warn(
                "bf16_autocast on a CPU without a bfloat16 kernel (no AVX-512 BF16 or AMX): its convolutions run "
                "~7x slower than float32 here (docs/design.md §7); leave it off on this machine",
                RuntimeWarning,
                stacklevel=2,
            )
        self._online = list(self.encoder.parameters()) + list(self.critics.parameters())
        self._target = list(self.target_encoder.parameters()) + list(self.target_critics.parameters())
        if self.target_gripper is not None:
            self._online += list(self.gripper.parameters())
            self._target += list(self.target_gripper.parameters())
        critic_params = list(self.encoder.parameters()) + list(self.critics.parameters())
        critic_params += self.method.extra_critic_params(self)
        adam = functools.partial(torch.optim.Adam, fused=True) if cfg.fused_adam else torch.optim.Adam
        self.opt_critic = adam(critic_params, lr=cfg.critic_lr)
        self.opt_arm = adam(self.arm_actor.parameters(), lr=cfg.actor_lr)
        grip_params = self.method.gripper_actor_params(self)
        self.opt_gripper = adam(grip_params, lr=cfg.gripper_lr) if grip_params else None
        self.opt_temp = adam([*self.alpha_c.parameters(), *self.alpha_d.parameters()], lr=cfg.temperature_lr)
        self.critic_steps = 0
        self.actor_steps = 0
        self.iterations = 0
        if cfg.compile:
            self._compile()

    # Dynamo keeps one cache per code object, so every critic's EnsembleMLP.forward shares one. The losses
    # call it in several forms (grad mode x members x heads, arm and gripper): 7 for HARC's default, 3 more
    # each for HIL-SERL and the joint critic in the same process (a benchmark, the tests). Past torch's limit of 8
    # the rest ran eagerly, uncompiled (docs/results/screen_pipeline/learner_costs.txt).
    RECOMPILE_LIMIT = 64

    def _compile(self) -> None:
        """Compile the MLP stacks in place (state_dict keys are unchanged: only `.forward` is wrapped).
        Raises dynamo's per-function recompile limit to `RECOMPILE_LIMIT` for the process (never lowers it)."""
        dynamo = torch._dynamo.config
        dynamo.recompile_limit = max(dynamo.recompile_limit, self.RECOMPILE_LIMIT)
        mlps = [m.net for m in (*self.critics.values(), *self.target_critics.values()) if hasattr(m, "net")]
        mlps += [self.arm_actor.net, getattr(self.gripper, "net", None)]
        for m in mlps:
            if m is not None:
                m.forward = torch.compile(m.forward)

    # ---------------------------------------------------------------- what the losses get
    def encode(self, obs: dict, target: bool = False) -> dict:
        return (self.target_encoder if target else self.encoder)(obs)

    def cat(self, feats: dict, keys) -> torch.Tensor:
        return ObservationEncoder.concat(feats, keys)

    def features(self, obs: dict, target: bool = False) -> Features:
        """One encoder pass over `obs` (the target encoder with `target`), as the losses read it."""
        spec = self.spec
        return Features(self.encode(obs, target), spec.all_keys, spec.arm_keys, self.method.gripper_input_keys(spec))

    def critic_batch(self, b: dict) -> LossBatch:
        """The critic step's view of a batch: s with gradient into the encoder, s' (online and target)
        without, r_grasp and the bootstrap mask (`batch.LossBatch`)."""
        obs = self.features(b["obs"])
        with torch.no_grad():
            if self.cfg.intervention_penalty:  # `takeover` stays in the batch for critic_step's metric
                takeover = self.takeover_steps(b)
                b = {**b, "takeover": takeover, "r_task": b["r_task"] - self.cfg.intervention_penalty * takeover}
            next_obs, next_target = self.features(b["next_obs"]), self.features(b["next_obs"], target=True)
            return LossBatch(b, obs, next_obs, next_target, self.grasp_reward(b), self.bootstrap_mask(b))

    @staticmethod
    def takeover_steps(b: dict) -> torch.Tensor:
        """1 where the policy acted and the operator took over at s' (the step an intervention penalty
        falls on: RLIF's signal, DESIGN §3.6), else 0 (B,)."""
        if "next_intervened" not in b:
            raise ValueError("intervention_penalty needs the batch's next_intervened (replay batches carry it)")
        return (1.0 - b["intervened"].float()) * b["next_intervened"].float()

    def actor_batch(self, b: dict) -> LossBatch:
        """The actor step's view: stop-grad features of s (the actors never train the encoder)."""
        with torch.no_grad():
            return LossBatch(b, self.features(b["obs"]))

    def task_value(self, obs: dict) -> torch.Tensor:
        """The method's V_task(s) at the arm's mean action (B,): a value probe (DESIGN §5)."""
        return self.method.task_value(self, self.features(obs))

    def gripper_values(self, obs: dict) -> torch.Tensor:
        """The values the gripper climbs at s (B, 3): a value probe (DESIGN §5)."""
        return self.method.gripper_values(self, self.features(obs))

    def augment(self, batch: dict) -> dict:
        if self.cfg.drq_pad <= 0 or not self.spec.image_keys:
            return batch
        for part in ("obs", "next_obs"):
            batch[part] = {
                k: random_shift(v, self.cfg.drq_pad) if k in self.spec.image_keys else v for k, v in batch[part].items()
            }
        return batch

    def grasp_reward(self, b: dict) -> torch.Tensor:
        """r_grasp = c_g (gamma Phi' - Phi) + P, recomputed with the learner's gamma (DESIGN §3.5)."""
        phi_next = b["next_potential"]
        if self.cfg.terminal_potential_zero:
            phi_next = phi_next * (1.0 - b["terminated"])
        return self.cfg.grasp_reward_coef * (self.cfg.gamma * phi_next - b["potential"]) + b["switch_penalty"]

    def bootstrap_mask(self, b: dict) -> torch.Tensor:
        done = b["terminated"] if self.cfg.bootstrap_truncation else torch.clamp(b["terminated"] + b["truncated"], 0, 1)
        return 1.0 - done

    def target_members(self) -> torch.Tensor | None:
        """The ensemble members one critic target's min runs over: `target_subset` of the E drawn at random
        for this critic step (REDQ, as RLPD; DESIGN §3.6), or None for all E. The target critic is then
        evaluated at those members only (`Critic(..., members=)`: the same values, without the others' cost)."""
        k, members = self.cfg.target_subset, self.cfg.ensemble_size
        return torch.randperm(members, device=self.device)[:k] if 0 < k < members else None

    @staticmethod
    def target_min(q: torch.Tensor) -> torch.Tensor:
        """min over the ensemble axis (1) of target values (H, E or k, B, ...)."""
        return q.min(dim=1).values

    # ---------------------------------------------------------------- updates
    @torch.no_grad()
    def polyak(self) -> None:
        torch._foreach_lerp_(self._target, self._online, self.cfg.tau)

    def _check(self, losses: dict[str, torch.Tensor]) -> None:
        total = sum(losses.values())
        if not torch.isfinite(total).item():
            bad = [k for k, v in losses.items() if not torch.isfinite(v).item()]
            raise NonFiniteLossError(f"non-finite loss {bad} at critic step {self.critic_steps}")

    def critic_step(self, b: dict) -> dict:
        lb = self.critic_batch(b)
        losses, metrics = self.method.critic_loss(self, lb)
        self._check(losses)
        self.opt_critic.zero_grad(set_to_none=True)
        sum(losses.values()).backward()
        self.opt_critic.step()
        self.polyak()
        self.critic_steps += 1
        if self.cfg.intervention_penalty:  # how much of the batch carries the penalty
            metrics["diag/takeover_share"] = lb["takeover"].mean()
        return {**{f"loss/{k}": v.detach() for k, v in losses.items()}, **metrics}

    GRIPPER_LOSSES = ("gripper", "alpha_d")  # the gripper actor's part of the actor losses

    def actor_losses(self, lb: LossBatch) -> tuple[dict, dict]:
        """The method's actor losses and the shared pipeline's own: the arm's behaviour-cloning term."""
        losses, metrics = self.method.actor_losses(self, lb)
        if self.cfg.arm_bc_coef:
            losses["arm_bc"] = self.cfg.arm_bc_coef * self.arm_bc_loss(lb)
        return losses, metrics

    def arm_bc_loss(self, lb: LossBatch) -> torch.Tensor:
        """Mean over the batch's expert rows (the demo buffer's: demonstrations and interventions; and the
        policy buffer's intervened ones) of the squared gap, per action dimension, between the arm's mean
        action and the executed a_c (TD3+BC's term; DESIGN §3.6); 0 without such rows."""
        if "from_demo" not in lb:
            raise ValueError("arm_bc_coef needs the batch's from_demo rows (MixedSampler batches carry them)")
        expert = torch.clamp(lb["from_demo"].float() + lb["intervened"].float(), 0, 1)
        a_c, _ = self.arm_actor.sample(lb.obs.arm, deterministic=True)
        gap = (a_c - lb["a_c"]).pow(2).mean(-1)
        return (gap * expert).sum() / expert.sum().clamp(min=1.0)

    def actor_step(self, b: dict, arm: bool = True, gripper: bool = True) -> dict:
        """Update the actors and temperatures; `arm` / `gripper` pick which agent's losses are used. A step
        for the gripper alone computes only its losses where the method can (`Method.gripper_losses`: no
        arm sample, so the random stream differs from a full step's), else every loss, keeping the gripper's."""
        lb = self.actor_batch(b)
        alone = None if arm else self.method.gripper_losses(self, lb)
        losses, metrics = alone if alone is not None else self.actor_losses(lb)
        losses = {k: v for k, v in losses.items() if (gripper if k in self.GRIPPER_LOSSES else arm)}
        self._check(losses)
        opts = [o for o in (self.opt_arm, self.opt_gripper, self.opt_temp) if o is not None]
        for o in opts:
            o.zero_grad(set_to_none=True)
        sum(losses.values()).backward()
        for o in opts:
            o.step()
        self.actor_steps += 1
        return {**{f"loss/{k}": v.detach() for k, v in losses.items()}, **metrics}

    def diagnostics(self, b: dict) -> dict:
        """Cheap probes of one batch (DESIGN §5), no random draws: the gripper's probability of flipping its
        commanded state and the data's flip rate, whether the gripper actor's greedy choice is its critic's
        (the argmax of the values it climbs; HIL-SERL's gripper is that argmax), and the grasp head's pull
        on the arm vs the task head's."""
        with torch.no_grad():
            feats = self.features(b["obs"])
            out = {"diag/flip_rate_data": (b["switch_penalty"] != 0).float().mean()}
            if not self.method.gripper_is_critic:
                greedy = self.method.gripper_probs(self, feats).argmax(-1)
                out["diag/gripper_agree"] = (
                    (greedy == self.method.gripper_values(self, feats).argmax(-1)).float().mean()
                )
            if self.spec.gripper_command:
                closed = b["obs"]["proprio"][:, -1] > 0.5
                flip = torch.where(closed, OPEN, CLOSE).long()[:, None]
                out["diag/flip_prob"] = self.method.gripper_probs(self, feats).gather(-1, flip).mean()
        out.update(self.method.action_gradients(self, feats))
        return out

    def update(self, sample) -> dict:
        """One learner iteration: `utd` critic steps on fresh batches, actors every `actor_update_every`-th."""
        metrics: dict = {}
        for _ in range(self.cfg.utd):
            b = self.augment(to_torch(sample(), self.device))
            metrics.update(self.critic_step(b))
            if self.cfg.diagnostics_every and self.critic_steps % self.cfg.diagnostics_every == 0:
                metrics.update(self.diagnostics(b))
            arm_due = self.critic_steps % self.cfg.actor_update_every == 0
            gripper_due = self.critic_steps % (self.cfg.gripper_update_every or self.cfg.actor_update_every) == 0
            if arm_due or gripper_due:
                metrics.update(self.actor_step(b, arm=arm_due, gripper=gripper_due))
        self.iterations += 1
        return metrics

    # ---------------------------------------------------------------- weights and state
    def actor_weights(self) -> dict[str, torch.Tensor]:
        """What the actor side needs (encoder, arm actor, gripper module), detached CPU copies."""
        mods = {"encoder": self.encoder, "arm_actor": self.arm_actor, "gripper": self.gripper}
        return {
            f"{name}.{k}": v.detach().to("cpu", copy=True)
            for name, m in mods.items()
            for k, v in m.state_dict().items()
        }

    def training_state(self) -> dict:
        return {
            "model": self.state_dict(),
            "opt_critic": self.opt_critic.state_dict(),
            "opt_arm": self.opt_arm.state_dict(),
            "opt_gripper": self.opt_gripper.state_dict() if self.opt_gripper else {},
            "opt_temp": self.opt_temp.state_dict(),
            "counters": [self.critic_steps, self.actor_steps, self.iterations],
        }

    def load_training_state(self, state: dict) -> None:
        self.load_state_dict(state["model"])
        self.opt_critic.load_state_dict(state["opt_critic"])
        self.opt_arm.load_state_dict(state["opt_arm"])
        if self.opt_gripper:
            self.opt_gripper.load_state_dict(state["opt_gripper"])
        self.opt_temp.load_state_dict(state["opt_temp"])
        self.critic_steps, self.actor_steps, self.iterations = (int(x) for x in state["counters"])
