"""Interventions: the operator interface and the scripted operator with its hand-back rules (DESIGN §2.4).

An operator returns a joint action or None each step; a non-None action replaces the policy's and
the step is flagged `intervened`. The rule is the same for every method compared.
"""

from __future__ import annotations

import dataclasses
from typing import Protocol

from harc_marl.agents.base import OPEN, STAY
from harc_marl.config import OperatorConfig


class Operator(Protocol):
    def reset(self) -> None: ...

    def act(self, info: dict) -> dict | None:
        """`info`: the env's latest info of one agent (numeric `progress`, `object_in_workspace`)."""
        ...

    # optional: `correct(info, action) -> dict | None`, called with the policy's action when `act` gave
    # None: a corrected joint action (the step counts as intervened) or None

    # optional: `end_episode(success: bool)`, called after an episode's last step (the scripted
    # operator's success floor counts the outcomes)


class NoOperator:
    """Never intervenes."""

    def reset(self) -> None:
        pass

    def act(self, info: dict) -> dict | None:
        return None

    def end_episode(self, success: bool) -> None:
        pass

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, state: dict) -> None:
        pass


class StuckRule:
    """Take over when progress has not improved for `patience` steps or the object left the workspace."""

    def __init__(self, cfg: OperatorConfig):
        self.cfg = cfg
        self.patience = cfg.patience  # the scripted operator lowers it below its success floor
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
        return self.since_improvement >= self.patience or float(info["object_in_workspace"]) < 0.5

    def state_dict(self) -> dict:
        return {"best": self.best, "since": self.since_improvement}

    def load_state_dict(self, s: dict) -> None:
        self.best, self.since_improvement = float(s["best"]), int(s["since"])


def needs_over_goal(info: dict) -> float:
    """`info["over_goal"]` (1 over the object's goal, else 0), which the release guard needs; a world that
    cannot say (NaN or absent: a real robot's driver) is refused."""
    over = float(info.get("over_goal", float("nan")))
    if over != over:
        raise ValueError(
            "the operator's release guard (--guard-release) needs info['over_goal'] from the world "
            "(sim ground truth); this world gives none"
        )
    return over


def holding_off_goal(info: dict) -> bool:
    """Whether the gripper holds an object (an odd stage, docs/design.md §2.4) away from its goal: where
    opening is an early release."""
    return int(info.get("stage", 0)) % 2 == 1 and needs_over_goal(info) <= 0.5


class ScriptedOperator:
    """Plays the human with a scripted expert (DESIGN §2.4), with one of two hand-back rules.

    Both take over when progress has not improved for `patience` steps (or an object left the workspace).
    - `release="stage"` (default): also take over when the stage (`info["stage"]`: grasped, then placed,
      per object) has stayed below the highest the policy reached since it got control for `loss_patience`
      steps (it dropped the object, knocked a placed one out); once in control, hold it until the episode
      reaches a stage it has not reached before, or for at most `takeover` steps. Every takeover so adds
      a milestone, so the expert can finish against an unhelpful policy, and a policy that makes
      progress is never interrupted.
    - `release="steps"`: keep control for exactly `takeover` steps.

    The schedule (DESIGN §3.6, HIL-SERL's guide: help early, then back off), both off by default:
    - `deadline`: once at most `deadline` steps of the episode remain (`max_steps` known) and it has not
      ended, take over and hold control to the end, so an assisted episode still finishes in time;
    - `success_floor`: while fewer than this share of the last `FLOOR_WINDOW` episodes succeeded (from
      the first episode on), the stuck rule's patience is `floor_patience` and the deadline
      `floor_deadline` (each where > 0); above it, the task's patience and `deadline`. Decided at each
      episode's start.

    `guard_release` (off by default) corrects the mistake rather than its consequence: when the policy
    commands the gripper open while the active object is held (an odd stage) and not over its goal
    (`info["over_goal"]`), the gripper's command becomes `stay` (it stays closed) and the arm's is the
    policy's; the step is an intervention. In the banana screening the policies' largest failure was
    opening 7-14 cm short of the goal, which the stage rule only repairs after the drop.
    """

    FLOOR_WINDOW = 20

    def __init__(self, expert, cfg: OperatorConfig, max_steps: int | None = None):
        if cfg.patience < 1 or cfg.takeover < 1 or (cfg.release == "stage" and cfg.loss_patience < 1):
            raise ValueError(
                "the operator needs patience, takeover and loss_patience >= 1 "
                f"(got {cfg.patience}, {cfg.takeover}, {cfg.loss_patience}): "
                "resolve the task's defaults first (with_task_defaults)"
            )
        if cfg.deadline < 0:
            raise ValueError("operator deadline -1 is the task's default: resolve it first (with_task_defaults)")
        if (cfg.deadline or cfg.floor_deadline) and not max_steps:
            raise ValueError("operator deadline needs the env's episode length (max_steps)")
        self.expert, self.cfg, self.max_steps = expert, cfg, max_steps
        self.rule = StuckRule(cfg)
        self.outcomes: list[bool] = []  # success of the last FLOOR_WINDOW episodes
        self.reset()

    def end_episode(self, success: bool) -> None:
        self.outcomes = [*self.outcomes, bool(success)][-self.FLOOR_WINDOW :]

    def below_floor(self) -> bool:
        """Fewer of the recent episodes succeeded than `success_floor` (no episode yet counts as below)."""
        if self.cfg.success_floor <= 0:
            return False
        return not self.outcomes or sum(self.outcomes) / len(self.outcomes) < self.cfg.success_floor

    def reset(self) -> None:
        self.rule.reset()
        below = self.below_floor()
        self.rule.patience = self.cfg.floor_patience if below and self.cfg.floor_patience > 0 else self.cfg.patience
        self.deadline = self.cfg.floor_deadline if below and self.cfg.floor_deadline > 0 else self.cfg.deadline
        self.steps = 0  # steps of this episode so far
        self.to_the_end = False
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
        self.steps += 1
        if self.steps == 1 and self.cfg.guard_release:
            needs_over_goal(info)  # at the first step, before a corrected step is recorded
        if self.deadline and not self.to_the_end and self.max_steps - self.steps < self.deadline:
            self.to_the_end = True  # this step and every later one: the operator finishes the episode
            if self.remaining == 0:
                self.expert.reset()
        if self.to_the_end:
            self.used += 1
            return self.expert.act()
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

    def correct(self, info: dict, action: dict) -> dict | None:
        """The policy's action with an early release undone (`guard_release`), or None to let it be."""
        if not self.cfg.guard_release or int(action["gripper"]) != OPEN:
            return None
        if not holding_off_goal(info) or (self.cfg.budget >= 0 and self.used >= self.cfg.budget):
            return None
        self.used += 1
        return {"arm": action["arm"], "gripper": STAY}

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
            "patience": self.rule.patience,
            "deadline": self.deadline,
            "steps": self.steps,
            "to_the_end": self.to_the_end,
            "outcomes": [int(x) for x in self.outcomes],
        }

    def load_state_dict(self, s: dict) -> None:
        self.rule.load_state_dict(s["rule"])
        self.remaining, self.used = int(s["remaining"]), int(s["used"])
        self.best_stage, self.held = int(s.get("best_stage", -1)), int(s.get("held", -1))
        self.below = int(s.get("below", 0))
        self.rule.patience = int(s.get("patience", self.cfg.patience))
        self.deadline = int(s.get("deadline", self.cfg.deadline))
        self.steps, self.to_the_end = int(s.get("steps", 0)), bool(s.get("to_the_end", False))
        self.outcomes = [bool(x) for x in s.get("outcomes", [])]
        if hasattr(self.expert, "load_state_dict"):
            self.expert.load_state_dict(s["expert"])


# the rule's fields whose 0 means the task's default (floor_patience 0 means the patience that default gives)
TASK_DEFAULT_FIELDS = ("patience", "takeover", "loss_patience")
# the scripted operator's schedule whose -1 means the task's default; an operator without a schedule has none
SCHEDULE_FIELDS = ("deadline",)


def task_defaults_for(operator: str, defaults: dict) -> dict:
    """The task's operator `defaults` as they apply to `operator`: only `scripted` follows a schedule, so
    for the others the task's `SCHEDULE_FIELDS` are left out (they resolve to 0, none)."""
    if operator == "scripted":
        return dict(defaults)
    return {k: v for k, v in defaults.items() if k not in SCHEDULE_FIELDS}


def with_task_defaults(cfg: OperatorConfig, defaults: dict) -> OperatorConfig:
    """`cfg` with its 0 (= task default) fields, `TASK_DEFAULT_FIELDS`, taken from the task's `defaults`."""
    values = dataclasses.asdict(cfg)
    if values["deadline"] < 0:  # -1: the task's (0, never, where it names none)
        values["deadline"] = int(defaults.get("deadline", 0))
    for name in TASK_DEFAULT_FIELDS:
        if values[name] == 0:
            if name not in defaults:
                raise ValueError(f"operator {name} is 0 (the task's default) but the env names no default")
            values[name] = int(defaults[name])
    return OperatorConfig(**values)


def make_operator(kind: str, cfg: OperatorConfig, make_expert, env):
    """The run's operator for `env`: `scripted` (the task's expert behind `ScriptedOperator`), `none`, or a
    teleop device (`keyboard`, `gamepad`, `spacemouse`: `harc_marl.hil.teleop`, DESIGN §6)."""
    if kind == "scripted":
        return ScriptedOperator(make_expert(env), cfg, max_steps=getattr(env, "max_cycles", None))
    if kind == "none":
        return NoOperator()
    from harc_marl.hil.teleop import TeleopOperator, open_device

    return TeleopOperator(open_device(kind))
