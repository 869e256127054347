"""`tennis_ball_pnp_v0`: place a tennis ball on a yellow marker (DESIGN §2.1, row 1).

UR5e-like 6-DoF arm with the revolute-jaw gripper (joint-torque sensing); the ball is uniform in a
50 x 40 cm region (x by y); success = the ball resting on the marker and released.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from envs.sim.arena import CameraSpec, build_arena
from envs.sim.arms import ur5e_like
from envs.sim.grippers import revolute_jaw_gripper
from envs.sim.props import flat_marker, tennis_ball
from envs.tasks.base import GraspBand, Task, TaskConfig, add_prop, mount_robot
from envs.tasks.expert import PickPlaceExpert


@dataclass(frozen=True)
class TennisBallConfig(TaskConfig):
    """Numbers of the tennis-ball task (DESIGN §2.1)."""

    ball_radius: float = 0.033
    object_x_range: tuple[float, float] = (0.25, 0.75)  # 50 cm
    object_y_range: tuple[float, float] = (-0.2, 0.2)  # 40 cm
    marker_pos: tuple[float, float] = (0.5, 0.33)
    marker_radius: float = 0.045
    success_radius: float = 0.04  # ball centre within this of the marker centre (xy)
    rest_speed: float = 0.05  # m/s: "resting"
    object_orientation_in_state: tuple[bool, ...] = (False,)  # a ball's spin says nothing about the task
    # the expert holds the ball at opening ~0.72 with the servo saturated; a tilted gripper pressed on the
    # table saturates it at opening ~0.97, an empty closure ends at ~0.004 (benchmarks/grasp_potential.py)
    grasp_bands: tuple[GraspBand, ...] = (GraspBand(opening=(0.55, 0.9), bounds=(0.25, 0.75)),)


SIDE_CAMERA = CameraSpec("side", pos=(1.05, -0.3, 0.7), target=(0.45, 0.06, 0.0), fovy=55.0)
RENDER_CAMERA = CameraSpec("render", pos=(1.45, 0.95, 0.85), target=(0.45, 0.05, 0.1), fovy=45.0)


class TennisBallPnP(Task):
    name = "tennis_ball_pnp"

    @classmethod
    def default_config(cls) -> TennisBallConfig:
        return TennisBallConfig()

    def build_scene(self):
        c = self.config
        arena = build_arena([SIDE_CAMERA, RENDER_CAMERA])
        arm, gripper = ur5e_like(), revolute_jaw_gripper()
        mount_robot(arena, arm, gripper)
        add_prop(arena, "marker", flat_marker(radius=c.marker_radius), (*c.marker_pos, 0), free=False)
        add_prop(arena, "ball", tennis_ball(radius=c.ball_radius), (0.5, 0.0, c.ball_radius))
        return arena, arm, gripper

    def object_names(self) -> list[str]:
        return ["ball/"]

    def target_pos(self) -> np.ndarray:
        return np.array([*self.config.marker_pos, 0.0])

    def reset_objects(self, rng: np.random.Generator) -> None:
        c = self.config
        x = rng.uniform(*c.object_x_range)
        y = rng.uniform(*c.object_y_range)
        self.set_object_pose(0, (x, y, c.ball_radius), yaw=0.0)

    def is_grasped(self) -> bool:
        return self.grasped_by_both_fingers(0)

    def object_placed(self) -> bool:
        c = self.config
        p = self.object_pos(0)
        return bool(np.linalg.norm(p[:2] - np.array(c.marker_pos)) < c.success_radius and p[2] < c.ball_radius + 0.01)

    def is_success(self) -> bool:
        return self.object_placed() and self.object_speed(0) < self.config.rest_speed and self.released(0)

    def progress(self) -> float:
        return self.pick_place_progress(0, self.object_pos(0), self.config.marker_pos)

    # --- expert hooks
    def grasp_pose(self, i: int | None = None) -> tuple[np.ndarray, float]:
        return self.object_pos(0), 0.0

    def place_object_pos(self) -> np.ndarray:
        return np.array([*self.config.marker_pos, self.config.ball_radius])

    def make_expert(self, env) -> PickPlaceExpert:
        return PickPlaceExpert(env)
