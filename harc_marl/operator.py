"""Interventions: the operator interface and the scripted operator with the stuck rule (DESIGN §2.4).

An operator returns a joint action or None each step; a non-None action replaces the policy's and
the step is flagged `intervened`. The rule is the same for every method compared.
"""

from __future__ import annotations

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
    """Plays the human with a scripted expert: takes over for `takeover` steps when the rule fires."""

    def __init__(self, expert, cfg: OperatorConfig):
        self.expert, self.cfg = expert, cfg
        self.rule = StuckRule(cfg)
        self.reset()

    def reset(self) -> None:
        self.rule.reset()
        self.remaining = 0
        self.used = 0

    def act(self, info: dict) -> dict | None:
        if self.remaining == 0:
            stuck = self.rule.stuck(info)
            within_budget = self.cfg.budget < 0 or self.used < self.cfg.budget
            if stuck and within_budget:
                self.remaining = (
                    self.cfg.takeover if self.cfg.budget < 0 else min(self.cfg.takeover, self.cfg.budget - self.used)
                )
                self.expert.reset()
        if self.remaining == 0:
            return None
        self.remaining -= 1
        self.used += 1
        if self.remaining == 0:
            self.rule.reset()  # the policy gets `patience` fresh steps after a takeover
        return self.expert.act()

    def state_dict(self) -> dict:
        expert = self.expert.state_dict() if hasattr(self.expert, "state_dict") else {}
        return {"rule": self.rule.state_dict(), "remaining": self.remaining, "used": self.used, "expert": expert}

    def load_state_dict(self, s: dict) -> None:
        self.rule.load_state_dict(s["rule"])
        self.remaining, self.used = int(s["remaining"]), int(s["used"])
        if hasattr(self.expert, "load_state_dict"):
            self.expert.load_state_dict(s["expert"])
