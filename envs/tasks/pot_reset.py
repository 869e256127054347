"""`pot_reset_v0`: grasp a metal pot by its flat oval handle and set it on the marker (DESIGN §2.1, row 3).

Panda-like 7-DoF arm with the compliant gripper; the pot is uniform in a 40 x 40 cm region with yaw
within +-45 deg (its handle points toward the robot at yaw 0); no gripper force in proprio; 250 steps.
Success = the pot upright with its centre within 4 cm of the marker centre, resting, released. The
scripted expert slides the pot by its handle (a steel pot hung from a thin handle would swing).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from envs.geometry import symmetric_yaw
from envs.sim.arena import CameraSpec, build_arena
from envs.sim.arms import panda_like
from envs.sim.grippers import compliant_gripper
from envs.sim.props import flat_marker, pot
from envs.tasks.base import GraspBand, Task, TaskConfig, add_prop, mount_robot
from envs.tasks.expert import PickPlaceExpert


@dataclass(frozen=True)
class PotConfig(TaskConfig):
    """Numbers of the pot task (DESIGN §2.1)."""

    max_cycles: int = 250
    home_tcp_pos: tuple[float, float, float] = (0.45, 0.0, 0.25)
    object_x_range: tuple[float, float] = (0.45, 0.85)  # 40 cm (pot centre)
    object_y_range: tuple[float, float] = (-0.3, 0.1)  # 40 cm
    yaw_range: float = np.deg2rad(45.0)  # +-: 90 deg in all
    marker_pos: tuple[float, float] = (0.55, 0.28)
    marker_radius: float = 0.09
    success_radius: float = 0.04
    rest_speed: float = 0.05
    workspace_low: tuple[float, float, float] = (0.2, -0.4, 0.025)
    workspace_high: tuple[float, float, float] = (0.9, 0.5, 0.40)
    max_reach: float = 0.85
    gripper_force_in_proprio: bool = False
    # closure (m): the expert holds the handle at opening ~0.57-0.59 (closure ~2.7 cm)
    grasp_bands: tuple[GraspBand, ...] = (GraspBand(opening=(0.48, 0.68), bounds=(0.006, 0.016)),)
    grasp_depth: float = 0.0  # the TCP this far below the handle, so the fingertips curl under it


SIDE_CAMERA = CameraSpec("side", pos=(1.2, -0.4, 0.75), target=(0.55, 0.08, 0.0), fovy=55.0)
RENDER_CAMERA = CameraSpec("render", pos=(1.55, 0.95, 0.9), target=(0.5, 0.05, 0.1), fovy=45.0)


class PotReset(Task):
    name = "pot_reset"

    @classmethod
    def default_config(cls) -> PotConfig:
        return PotConfig()

    def build_scene(self):
        c = self.config
        arena = build_arena([SIDE_CAMERA, RENDER_CAMERA])
        arm, gripper = panda_like(), compliant_gripper()
        mount_robot(arena, arm, gripper)
        add_prop(arena, "marker", flat_marker(radius=c.marker_radius), (*c.marker_pos, 0), free=False)
        add_prop(arena, "pot", pot(), (0.6, 0, 0))
        return arena, arm, gripper

    def bind(self, robot) -> None:
        super().bind(robot)
        self.handle_site = mujoco.mj_name2id(robot.model, mujoco.mjtObj.mjOBJ_SITE, "pot/handle")

    def object_names(self) -> list[str]:
        return ["pot/"]

    def target_pos(self) -> np.ndarray:
        return np.array([*self.config.marker_pos, 0.0])

    def reset_objects(self, rng: np.random.Generator) -> None:
        c = self.config
        x, y = rng.uniform(*c.object_x_range), rng.uniform(*c.object_y_range)
        self.set_object_pose(0, (x, y, 0.0), yaw=rng.uniform(-c.yaw_range, c.yaw_range))

    def handle_pos(self) -> np.ndarray:
        return self.robot.data.site_xpos[self.handle_site].copy()

    def is_grasped(self) -> bool:
        return self.grasped_by_both_fingers(0)

    def object_placed(self) -> bool:
        c, p = self.config, self.object_pos(0)
        near = np.linalg.norm(p[:2] - np.array(c.marker_pos)) < c.success_radius
        return bool(near and p[2] < 0.01 and self.object_upright(0))

    def is_success(self) -> bool:
        return self.object_placed() and self.object_speed(0) < self.config.rest_speed and self.released(0)

    def progress(self) -> float:
        return self.pick_place_progress(0, self.handle_pos(), self.config.marker_pos)

    # --- expert hooks
    def grasp_pose(self, i: int | None = None) -> tuple[np.ndarray, float]:
        """The handle's middle, fingers closing across its width."""
        return self.handle_pos() - np.array([0.0, 0.0, self.config.grasp_depth]), symmetric_yaw(
            self.object_yaw(0) + np.pi / 2, np.pi
        )

    def place_object_pos(self) -> np.ndarray:
        return np.array([*self.config.marker_pos, 0.0])

    def make_expert(self, env) -> PickPlaceExpert:
        """Hold the handle at its resting height and slide the pot (its bottom carries the weight)."""
        return PickPlaceExpert(env, slide=True)
