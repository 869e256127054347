"""What an evaluation episode reached and, when it failed, how (docs/design.md §5), from the env's info
and the executed gripper commands alone: the trainer's evaluations and `benchmarks/failure_modes.py`
read every episode through `EpisodeTrace`.

`stage` (the env's info) counts per object in turn: odd while the active object is held, even once it
is at its goal and let go. A held object is *lost* when the stage falls; the gripper's command (open or
closed, from the executed open / stay / close) then says whether the policy let go or the object slipped,
and `over_goal` (the env's info; NaN where the world cannot know) whether it was over its goal.
"""

from __future__ import annotations

import math

from harc_marl.agents.base import CLOSE, STAY

OUTCOMES = ("never_grasped", "grasped_not_placed", "placed_not_finished", "success")
FAILURES = (
    "never_closed",
    "closed_without_grasp",
    "held_to_the_end",
    "opened_off_the_goal",
    "slipped",
    "let_go_over_the_goal",
    "opened_where_unknown",  # a world without `over_goal` (a real robot)
)


def episode_outcome(max_stage: float, success: bool) -> str:
    """What an episode reached, from the env's `stage` info (per object: 1 grasped, 2 placed and let go)."""
    if success:
        return "success"
    if max_stage < 1:
        return "never_grasped"
    return "grasped_not_placed" if int(max_stage) % 2 == 1 else "placed_not_finished"


class EpisodeTrace:
    """Feed it the reset's info (`start`) and every step's executed gripper command and info (`step`)."""

    def __init__(self):
        self.stages: list[int] = []
        self.over_goal: list[float] = []
        self.closed = False  # the gripper's command: every episode starts open
        self.ever_closed = False
        self.first_grasp: int | None = None
        self.loss: tuple[str, float, int] | None = None  # the last loss of a held object: how, over_goal, step

    def start(self, info: dict) -> None:
        self.__init__()
        self._note(info)

    def _note(self, info: dict) -> None:
        self.stages.append(int(info.get("stage", 0)))
        self.over_goal.append(float(info.get("over_goal", math.nan)))
        if self.first_grasp is None and self.stages[-1] % 2 == 1:
            self.first_grasp = len(self.stages) - 1

    def step(self, gripper: int, info: dict) -> None:
        before, over = self.stages[-1], self.over_goal[-1]  # the state the command was given in
        if int(gripper) != STAY:
            self.closed = int(gripper) == CLOSE
            self.ever_closed |= self.closed
        self._note(info)
        if before % 2 == 1 and self.stages[-1] < before:
            self.loss = ("slipped" if self.closed else "opened", over, len(self.stages) - 2)

    @property
    def max_stage(self) -> int:
        return max(self.stages) if self.stages else 0

    def failure(self, success: bool) -> str | None:
        """How a failed episode failed (one of FAILURES), None for a success."""
        if success:
            return None
        if self.first_grasp is None:
            return "closed_without_grasp" if self.ever_closed else "never_closed"
        if self.stages[-1] % 2 == 1:
            return "held_to_the_end"
        if self.loss is None:  # the stage never fell: the object was let go at its goal
            return "let_go_over_the_goal"
        how, over, _ = self.loss
        if how == "slipped":
            return "slipped"
        if math.isnan(over):
            return "opened_where_unknown"
        return "let_go_over_the_goal" if over > 0.5 else "opened_off_the_goal"
