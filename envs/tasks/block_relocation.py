"""`block_relocation_v0`: a humanoid puts a large and a small cube into a container (DESIGN §2.1, row 4).

A fixed humanoid upper body (G1-like) with one active 7-DoF arm and a Robotiq-like parallel gripper;
a 5 cm cube uniform in a 20 x 10 cm region and a 2.4 cm cube in a 10 x 10 cm region, both with any
yaw; the small cube needs a fingertip grasp. The arm sees the head and wrist cameras. Success = both
cubes inside the container, resting, released.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from envs.geometry import symmetric_yaw
from envs.sim.arena import CameraSpec, TableSpec, build_arena
from envs.sim.arms import humanoid_upper_body
from envs.sim.grippers import parallel_gripper
from envs.sim.props import cube, open_box
from envs.tasks.base import GraspBand, Task, TaskConfig, add_prop, mount_robot
from envs.tasks.expert import PickPlaceExpert


@dataclass(frozen=True)
class BlockRelocationConfig(TaskConfig):
    """Numbers of the block relocation task (DESIGN §2.1). The shoulder of the active arm is at (0, -0.16)."""

    home_tcp_pos: tuple[float, float, float] = (0.3, -0.17, 0.1)
    workspace_low: tuple[float, float, float] = (0.12, -0.55, 0.02)
    workspace_high: tuple[float, float, float] = (0.48, 0.1, 0.25)
    max_reach: float = 0.7
    max_yaw: float = np.pi / 4 + 0.05  # cubes are symmetric under quarter turns
    scene_cameras: tuple[str, ...] = ("arm/head",)
    large_half: float = 0.025
    small_half: float = 0.012
    large_x_range: tuple[float, float] = (0.2, 0.4)  # 20 cm
    large_y_range: tuple[float, float] = (-0.24, -0.14)  # 10 cm
    small_x_range: tuple[float, float] = (0.22, 0.32)  # 10 cm
    small_y_range: tuple[float, float] = (-0.06, 0.04)  # 10 cm
    container_pos: tuple[float, float] = (0.26, -0.38)
    container_inner_half: float = 0.08
    container_height: float = 0.05
    drop_offsets: tuple[tuple[float, float], ...] = ((0.0, -0.035), (0.0, 0.04))  # where each cube goes
    rest_speed: float = 0.05
    object_orientation_in_state: tuple[bool, ...] = (True, True)
    operator_patience: int = 10  # two objects: 20 would spend most of 200 steps waiting (operator_success.py)
    operator_deadline: int = 100  # assisted success 0.73 from 5k on vs 0.46-0.57 without (p_deadline)
    # normalized servo force: the large cube is held at opening ~0.55 (force saturates), the small one at
    # ~0.244 where the position servo pushes with only ~0.52 of its limit; the small cube's band is narrow
    # because a tilted closure on the container's 1.2 cm wall reads opening 0.20-0.22 with force ~0.45
    grasp_bands: tuple[GraspBand, ...] = (
        GraspBand(opening=(0.45, 0.65), bounds=(0.25, 0.6)),
        GraspBand(opening=(0.23, 0.28), bounds=(0.15, 0.45)),
    )


RENDER_CAMERA = CameraSpec("render", pos=(0.95, 0.45, 0.7), target=(0.25, -0.2, 0.05), fovy=50.0)
TABLE = TableSpec(center_xy=(0.4, -0.2), half_size_xy=(0.32, 0.45))


class BlockRelocation(Task):
    name = "block_relocation"

    @classmethod
    def default_config(cls) -> BlockRelocationConfig:
        return BlockRelocationConfig()

    def build_scene(self):
        c = self.config
        arena = build_arena([RENDER_CAMERA], table=TABLE)
        arm, gripper = humanoid_upper_body(), parallel_gripper()
        mount_robot(arena, arm, gripper, base_pos=(0.12, 0, 0))
        container = open_box(inner_half=c.container_inner_half, height=c.container_height)
        add_prop(arena, "container", container, (*c.container_pos, 0), free=False)
        for name, half, mass, rgba, x in (
            ("large_cube", c.large_half, 0.12, (0.85, 0.2, 0.2, 1.0), 0.3),
            ("small_cube", c.small_half, 0.03, (0.2, 0.7, 0.3, 1.0), 0.25),
        ):
            add_prop(arena, name, cube(name, half, mass, rgba), (x, -0.1, half))
        return arena, arm, gripper

    def object_names(self) -> list[str]:
        return ["large_cube/", "small_cube/"]

    def target_pos(self) -> np.ndarray:
        return np.array([*self.config.container_pos, 0.0])

    def reset_objects(self, rng: np.random.Generator) -> None:
        c = self.config
        for i, (xr, yr, half) in enumerate(
            ((c.large_x_range, c.large_y_range, c.large_half), (c.small_x_range, c.small_y_range, c.small_half))
        ):
            self.set_object_pose(i, (rng.uniform(*xr), rng.uniform(*yr), half), yaw=rng.uniform(-np.pi, np.pi))

    def _half(self, i: int) -> float:
        return (self.config.large_half, self.config.small_half)[i]

    def in_container(self, i: int, settled: bool = True) -> bool:
        """Cube i inside the container: down on its floor, or (`settled=False`) anywhere below the rim."""
        c, p = self.config, self.object_pos(i)
        inside = np.all(np.abs(p[:2] - np.array(c.container_pos)) < c.container_inner_half - 0.5 * self._half(i))
        top = self._half(i) + 0.01 if settled else c.container_height
        return bool(inside and p[2] < top)

    def over_goal(self) -> bool:
        """The active cube is over the container's floor, horizontally (where letting go drops it in)."""
        i, c = self.active_object(), self.config
        p = self.object_pos(i)
        return bool(np.all(np.abs(p[:2] - np.array(c.container_pos)) < c.container_inner_half - 0.5 * self._half(i)))

    def active_object(self) -> int:
        """The large cube first, then the small one (the last once both are in)."""
        return 0 if not self.in_container(0) else 1

    def is_grasped(self) -> bool:
        return self.grasped_by_both_fingers(self.active_object())

    def objects_done(self) -> int:
        """Cubes in the container and let go, falling into it included (a drop is no loss to the operator)."""
        return sum(int(self.in_container(i, settled=False) and self.let_go(i)) for i in (0, 1))

    def object_placed(self) -> bool:
        """Both cubes inside the container."""
        return self.in_container(0) and self.in_container(1)

    def is_success(self) -> bool:
        return (
            self.object_placed()
            and all(self.object_speed(i) < self.config.rest_speed for i in (0, 1))
            and self.released(0)
            and self.released(1)
        )

    def progress(self) -> float:
        """Cubes in the container count 2 each; the active one adds its grasp and distance to its slot. A
        cube in the container outweighs any state of the one before it (at most +0.5), so the measure
        does not fall when the next cube starts."""
        i = self.active_object()
        done = 2.0 * (float(self.in_container(0)) + float(self.in_container(1)))
        if self.in_container(i):
            return done
        return done + self.pick_place_progress(i, self.object_pos(i), self.place_object_pos()[:2])

    # --- expert hooks
    def grasp_pose(self, i: int | None = None) -> tuple[np.ndarray, float]:
        """Cube i's (default: the active cube's) centre, fingertips at its middle height, square to its faces."""
        i = self.active_object() if i is None else i
        p = self.object_pos(i)
        p[2] = max(p[2], self.config.workspace_low[2] + 0.002)
        return p, symmetric_yaw(self.object_yaw(i), np.pi / 2)

    def place_object_pos(self) -> np.ndarray:
        i = self.active_object()
        c = self.config
        dx, dy = c.drop_offsets[i]
        return np.array([c.container_pos[0] + dx, c.container_pos[1] + dy, self._half(i) + 0.003])

    def make_expert(self, env) -> PickPlaceExpert:
        return PickPlaceExpert(env, hover=0.07, carry_height=0.09)
