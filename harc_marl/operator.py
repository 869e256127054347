"""Interventions: the operator interface and the scripted operator with its hand-back rules (DESIGN §2.4).

An operator returns a joint action or None each step; a non-None action replaces the policy's and
the step is flagged `intervened`. The rule is the same for every method compared.
"""

from __future__ import annotations

import dataclasses
from typing import Protocol

from harc_marl.config import OperatorConfig


class Operator(Protocol):
    def reset(self) -> None: ...

    def act(self, info: dict) -> dict | None:
        """`info`: the env's latest info of one agent (numeric `progress`, `object_in_workspace`)."""
        ...


class NoOperator:
    """Never intervenes."""

    def reset(self) -> None:
        pass

    def act(self, info: dict) -> dict | None:
        return None

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, state: dict) -> None:
        pass


class StuckRule:
    """Take over when progress has not improved for `patience` steps or the object left the workspace."""

    def __init__(self, cfg: OperatorConfig):
        self.cfg = cfg
        self.reset()

    def reset(self) -> None:
        self.best = -float("inf")
        self.since_improvement = 0

    def stuck(self, info: dict) -> bool:
        progress = float(info["progress"])
        if progress > self.best + self.cfg.min_improvement:
            self.best, self.since_improvement = progress, 0
        else:
            self.since_improvement += 1
        return self.since_improvement >= self.cfg.patience or float(info["object_in_workspace"]) < 0.5

    def state_dict(self) -> dict:
        return {"best": self.best, "since": self.since_improvement}

    def load_state_dict(self, s: dict) -> None:
        self.best, self.since_improvement = float(s["best"]), int(s["since"])


class ScriptedOperator:
    """Plays the human with a scripted expert (DESIGN §2.4), with one of two hand-back rules.

    Both take over when progress has not improved for `patience` steps (or an object left the workspace).
    - `release="stage"` (default): also take over when the stage (`info["stage"]`: grasped, then placed,
      per object) has stayed below the highest the policy reached since it got control for `loss_patience`
      steps (it dropped the object, knocked a placed one out); once in control, hold it until the episode
      reaches a stage it has not reached before, or for at most `takeover` steps. Every takeover so adds
      a milestone, so the expert can finish against an unhelpful policy, and a policy that makes
      progress is never interrupted.
    - `release="steps"`: keep control for exactly `takeover` steps (the first version's rule).
    """

    def __init__(self, expert, cfg: OperatorConfig):
        if cfg.patience < 1 or cfg.takeover < 1:
            raise ValueError(
                f"the operator needs patience and takeover >= 1 (got {cfg.patience}, {cfg.takeover}): "
                "resolve the task's defaults first (with_task_defaults)"
            )
        self.expert, self.cfg = expert, cfg
        self.rule = StuckRule(cfg)
        self.reset()

    def reset(self) -> None:
        self.rule.reset()
        self.remaining = 0
        self.used = 0
        self.best_stage = -1  # highest stage of the episode so far
        self.held = -1  # highest stage since the policy got control
        self.below = 0  # consecutive policy steps below it

    def _take_over(self, info: dict) -> bool:
        stuck = self.rule.stuck(info)
        if self.cfg.release == "stage":
            stage = int(info.get("stage", 0))
            self.below = self.below + 1 if stage < self.held else 0
            self.held = max(self.held, stage)
            lost = self.below >= self.cfg.loss_patience  # not a contact flicker or a bounce
            stuck = stuck or lost
        return stuck and (self.cfg.budget < 0 or self.used < self.cfg.budget)

    def _hand_back(self) -> None:
        self.remaining = 0
        self.rule.reset()  # the policy gets `patience` fresh steps after a takeover
        self.held, self.below = -1, 0

    def act(self, info: dict) -> dict | None:
        stage = int(info.get("stage", 0))
        reached_new = stage > self.best_stage
        self.best_stage = max(self.best_stage, stage)
        if self.remaining > 0 and self.cfg.release == "stage" and reached_new:
            self._hand_back()  # the operator's takeover reached a new milestone
        if self.remaining == 0 and self._take_over(info):
            self.remaining = self.cfg.takeover
            if self.cfg.budget >= 0:
                self.remaining = min(self.remaining, self.cfg.budget - self.used)
            self.expert.reset()
        if self.remaining == 0:
            return None
        self.remaining -= 1
        self.used += 1
        if self.remaining == 0:
            self._hand_back()
        return self.expert.act()

    def state_dict(self) -> dict:
        expert = self.expert.state_dict() if hasattr(self.expert, "state_dict") else {}
        return {
            "rule": self.rule.state_dict(),
            "remaining": self.remaining,
            "used": self.used,
            "best_stage": self.best_stage,
            "held": self.held,
            "below": self.below,
            "expert": expert,
        }

    def load_state_dict(self, s: dict) -> None:
        self.rule.load_state_dict(s["rule"])
        self.remaining, self.used = int(s["remaining"]), int(s["used"])
        self.best_stage, self.held = int(s.get("best_stage", -1)), int(s.get("held", -1))
        self.below = int(s.get("below", 0))
        if hasattr(self.expert, "load_state_dict"):
            self.expert.load_state_dict(s["expert"])


def with_task_defaults(cfg: OperatorConfig, defaults: dict) -> OperatorConfig:
    """`cfg` with its 0 (= task default) fields taken from the task's `defaults` (`patience`, `takeover`)."""
    values = dataclasses.asdict(cfg)
    for name in ("patience", "takeover"):
        if values[name] == 0:
            if name not in defaults:
                raise ValueError(f"operator {name} is 0 (the task's default) but the env names no default")
            values[name] = int(defaults[name])
    return OperatorConfig(**values)


def make_operator(kind: str, cfg: OperatorConfig, make_expert, env):
    """The run's operator for `env`: `scripted` (the task's expert behind `ScriptedOperator`), `none`, or a
    teleop device (`keyboard`, `gamepad`, `spacemouse`: `harc_marl.teleop`, DESIGN §6)."""
    if kind == "scripted":
        return ScriptedOperator(make_expert(env), cfg)
    if kind == "none":
        return NoOperator()
    from harc_marl.teleop import TeleopOperator, open_device

    return TeleopOperator(open_device(kind))
