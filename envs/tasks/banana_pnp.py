"""`banana_pnp_v0`: place a curved banana on the marker (DESIGN §2.1, row 2).

UR5e-like 6-DoF arm with the compliant two-finger gripper; the banana lies anywhere in a 30 x 30 cm
region with any yaw; the proprio has no gripper force, so the grasp potential comes from closure.
Success = the banana's middle within 5 cm of the marker centre, resting, released.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from envs.geometry import symmetric_yaw
from envs.sim.arena import CameraSpec, build_arena
from envs.sim.arms import ur5e_like
from envs.sim.grippers import compliant_gripper
from envs.sim.props import banana, flat_marker
from envs.tasks.base import GraspBand, Task, TaskConfig, add_prop, mount_robot
from envs.tasks.expert import PickPlaceExpert


@dataclass(frozen=True)
class BananaConfig(TaskConfig):
    """Numbers of the banana task (DESIGN §2.1)."""

    banana_radius: float = 0.018
    object_x_range: tuple[float, float] = (0.35, 0.65)  # 30 cm
    object_y_range: tuple[float, float] = (-0.17, 0.13)  # 30 cm
    marker_pos: tuple[float, float] = (0.5, 0.33)
    marker_radius: float = 0.07
    success_radius: float = 0.05
    rest_speed: float = 0.05
    gripper_force_in_proprio: bool = False
    # closure (m): the expert holds the banana at opening ~0.65 (closure ~2.2 cm); empty closures end near 0
    grasp_bands: tuple[GraspBand, ...] = (GraspBand(opening=(0.55, 0.78), bounds=(0.006, 0.016)),)
    operator_loss_patience: int = 20  # the operator's targets hold with it (TaskConfig); screened: 47 -> 67 %


SIDE_CAMERA = CameraSpec("side", pos=(1.05, -0.3, 0.7), target=(0.5, 0.08, 0.0), fovy=55.0)
RENDER_CAMERA = CameraSpec("render", pos=(1.45, 0.95, 0.85), target=(0.45, 0.05, 0.1), fovy=45.0)


class BananaPnP(Task):
    name = "banana_pnp"

    @classmethod
    def default_config(cls) -> BananaConfig:
        return BananaConfig()

    def build_scene(self):
        c = self.config
        arena = build_arena([SIDE_CAMERA, RENDER_CAMERA])
        arm, gripper = ur5e_like(), compliant_gripper()
        mount_robot(arena, arm, gripper)
        add_prop(arena, "marker", flat_marker(radius=c.marker_radius), (*c.marker_pos, 0), free=False)
        add_prop(arena, "banana", banana(radius=c.banana_radius), (0.5, 0, c.banana_radius))
        return arena, arm, gripper

    def object_names(self) -> list[str]:
        return ["banana/"]

    def target_pos(self) -> np.ndarray:
        return np.array([*self.config.marker_pos, 0.0])

    def reset_objects(self, rng: np.random.Generator) -> None:
        c = self.config
        x, y = rng.uniform(*c.object_x_range), rng.uniform(*c.object_y_range)
        self.set_object_pose(0, (x, y, c.banana_radius), yaw=rng.uniform(-np.pi, np.pi))

    def is_grasped(self) -> bool:
        return self.grasped_by_both_fingers(0)

    def object_placed(self) -> bool:
        c, p = self.config, self.object_pos(0)
        return bool(np.linalg.norm(p[:2] - np.array(c.marker_pos)) < c.success_radius and p[2] < c.banana_radius + 0.01)

    def is_success(self) -> bool:
        return self.object_placed() and self.object_speed(0) < self.config.rest_speed and self.released(0)

    def progress(self) -> float:
        return self.pick_place_progress(0, self.object_pos(0), self.config.marker_pos)

    # --- expert hooks
    def grasp_pose(self, i: int | None = None) -> tuple[np.ndarray, float]:
        """The arc's middle, fingers closing across the banana (tool x normal to its tangent); the TCP
        stays at the workspace floor, which puts the fingertips just above the table."""
        p = self.object_pos(0)
        p[2] = max(p[2], self.config.workspace_low[2] + 0.002)
        return p, symmetric_yaw(self.object_yaw(0) + np.pi / 2, np.pi)

    def place_object_pos(self) -> np.ndarray:
        return np.array([*self.config.marker_pos, self.config.banana_radius])

    def make_expert(self, env) -> PickPlaceExpert:
        return PickPlaceExpert(env)
