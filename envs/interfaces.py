"""The seams the env is built on (docs/design.md §6): a `Robot`, its `Camera`s, and the `World` that judges the task.

`envs.pettingzoo_env.HarcParallelEnv` talks only to these, so the MuJoCo sim (`envs.sim.world.SimWorld`)
and a robot behind the HTTP protocol (`envs.real.world.RealWorld`) plug into the same env. This module
imports neither mujoco nor an HTTP library.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

OPEN, STAY, CLOSE = 0, 1, 2  # the gripper agent's Discrete(3) actions (docs/design.md §2.2)


class BackendError(RuntimeError):
    """The robot or a camera failed or cannot be reached (the message names which, and why)."""


@dataclass(frozen=True)
class RobotState:
    """What a robot reports at one instant, in its base frame (metres, radians, seconds)."""

    tcp_pos: np.ndarray  # (3,)
    tcp_mat: np.ndarray  # (3, 3) tool orientation
    tcp_vel: np.ndarray  # (6,) linear then angular velocity
    gripper_opening: float  # 1 open .. 0 closed on nothing
    gripper_force: float  # closing force / torque normalized by its limit, [0, 1]; 0 where none is sensed
    gripper_closed: bool  # the commanded gripper state
    stamp: float = 0.0  # when it was measured (robot clock; the sim's time in the sim)


class Robot(ABC):
    """An arm with a gripper commanded in Cartesian TCP poses at `control_hz` (docs/design.md §6)."""

    control_hz: float = 10.0

    @abstractmethod
    def state(self) -> RobotState:
        """The newest measured state."""

    @abstractmethod
    def reset(self, pos: np.ndarray, mat: np.ndarray) -> None:
        """Open the gripper and bring the TCP to this pose; return once it is there."""

    @abstractmethod
    def command_gripper(self, closed: bool) -> None:
        """Command the gripper open or closed (it moves during the next `command_pose`)."""

    @abstractmethod
    def command_pose(self, pos: np.ndarray, mat: np.ndarray) -> None:
        """Track this TCP target for one control period; return at the period's end."""

    @abstractmethod
    def stop(self) -> None:
        """Stop: hold the current pose and accept no motion until reset."""

    def close(self) -> None:  # noqa: B027 (optional hook)
        """Release connections and devices."""


class Camera(ABC):
    """A camera that returns its newest frame (H, W, 3) uint8 RGB with the time it was captured."""

    @abstractmethod
    def read(self) -> tuple[np.ndarray, float]:
        """(frame, capture time); raises when there is no fresh frame."""

    def close(self) -> None:  # noqa: B027 (optional hook)
        """Stop capturing."""


class World(ABC):
    """The robot, its cameras, and what the env knows of the scene: ground truth in the sim, sensors on a
    real setup (docs/design.md §6). Object poses are privileged: a real world has them only if its server
    reports them (a tracker); then `has_objects` is True."""

    robot: Robot
    has_objects: bool = True
    has_ground_truth: bool = True  # does `success()` know the truth (sim), or is it unavailable?

    @abstractmethod
    def camera(self, key: str, size: int) -> Camera:
        """The camera of an observation key ("wrist" or a scene camera's key) giving `size` px frames."""

    @abstractmethod
    def begin_episode(self, rng: np.random.Generator) -> None:
        """Set the scene up for an episode (sim: visuals, then objects, drawn from `rng`)."""

    @abstractmethod
    def success(self) -> bool:
        """The task's ground-truth success test."""

    @abstractmethod
    def potential(self) -> float:
        """Phi(s), the grasp potential (docs/design.md §2.3)."""

    def held_reading(self) -> float:
        """The grasp potential from the gripper's own readings alone (opening in an object's band, force or
        closure), what a real robot reports: its `potential()`; the sim overrides it (no contact test)."""
        return self.potential()

    @abstractmethod
    def progress(self) -> float:
        """A scalar that rises as the task advances (the operator's stuck rule, docs/design.md §2.4)."""

    @abstractmethod
    def stage(self) -> int:
        """The milestones reached this episode (docs/design.md §2.4)."""

    @abstractmethod
    def object_in_workspace(self) -> bool:
        """Are the objects still where the arm can reach them?"""

    def over_goal(self) -> float:
        """1.0 when the active object is over where it goes (horizontally, within the task's success
        radius), 0.0 when not, NaN when this world cannot know (a real robot without a tracker)."""
        return float("nan")

    @abstractmethod
    def objects(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """(position, rotation matrix) of every task object, main object first."""

    @abstractmethod
    def target_pos(self) -> np.ndarray:
        """Where the task's object goes."""

    @abstractmethod
    def flat_state(self, gripper_closed: bool) -> np.ndarray:
        """The flat privileged state of `env.state()`."""

    restorable: bool = False  # can `restore` put the scene back as it was (only a sim can)?

    def snapshot(self) -> dict:
        """What `restore` needs; {} where the scene cannot be put back (a real robot)."""
        return {}

    def restore(self, snap: dict) -> None:
        raise NotImplementedError(f"{type(self).__name__} cannot be restored: a real scene cannot be put back")

    def render(self, height: int, width: int) -> np.ndarray:
        """A third-person RGB view for `render_mode='rgb_array'`."""
        raise NotImplementedError(f"{type(self).__name__} has no third-person view")

    def show(self) -> bool:
        """Show the scene in a window (`render_mode='human'`); False where there is none to show it in."""
        return False

    def close(self) -> None:
        self.robot.close()
