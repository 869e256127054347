"""The task interface every env is built on, and the numbers a task declares (DESIGN §2.1, §8).

A task owns its scene (arena, robot, props), how an episode is randomized, its success test and
progress measure, and its scripted expert. `envs.pettingzoo_env.HarcParallelEnv` does the rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from dm_control import mjcf

from envs.sim.arms import ArmSpec
from envs.sim.grippers import GripperSpec
from envs.sim.robot import SimRobot
from envs.sim.world import SimWorld


@dataclass(frozen=True)
class GraspBand:
    """Where one object's grasp potential is non-zero, and its ramp (DESIGN §2.3).

    A reading counts only while the gripper's opening (1 open .. 0 closed on nothing) lies in the band
    of widths at which this object is held: an open gripper pressed on something and an empty, fully
    closed gripper both fall outside it.
    """

    opening: tuple[float, float]  # (low, high) gripper opening while it holds the object
    bounds: tuple[float, float]  # (x_min, x_max): normalized force, or closure in m where no force is sensed


@dataclass(frozen=True)
class TaskConfig:
    """One task's numbers, in one place (DESIGN §2.1). Lengths in metres, angles in radians."""

    max_cycles: int = 200  # episode length in 10 Hz control steps
    control_hz: float = 10.0  # policy rate
    home_tcp_pos: tuple[float, float, float] = (0.45, 0.0, 0.22)  # nominal start of the TCP
    ee_xy_range: float = 0.03  # initial TCP offset uniform in +-this (6 x 6 cm)
    ee_yaw_range: float = np.deg2rad(10.0)  # initial TCP yaw uniform in +-this
    workspace_low: tuple[float, float, float] = (0.2, -0.35, 0.025)  # TCP target box
    workspace_high: tuple[float, float, float] = (0.8, 0.45, 0.40)
    max_reach: float = 0.82  # TCP targets are also clipped to this horizontal radius from the base
    max_tilt: float = 0.5  # |roll|, |pitch| of the target relative to the home orientation
    max_yaw: float = np.pi / 2  # |yaw| of the target relative to the home orientation
    action_pos_scale: float = 0.02  # metres per unit of arm action
    action_rot_scale: float = 0.1  # radians per unit of arm action
    scene_cameras: tuple[str, ...] = ("side",)  # the arm's scene camera(s)
    gripper_force_in_proprio: bool = True  # False where the task excludes torque (DESIGN §2.1)
    object_leave_margin: float = 0.05  # the object "left the workspace" beyond the box by this
    object_orientation_in_state: tuple[bool, ...] = (True,)  # per object: is its rotation a state feature?
    grasp_bands: tuple[GraspBand, ...] = ()  # per object: the grasp potential's band and bounds (DESIGN §2.3)
    # the potential also needs both fingers on that object (sim ground truth): one finger pushing a cube
    # blocks a parallel gripper at the same opening and force as a real grasp of the small cube
    grasp_needs_contact: bool = True
    # the scripted operator's rule (DESIGN §2.4): its defaults for this task, and its stages
    operator_patience: int = 20  # steps without progress before it takes over
    operator_takeover: int = 60  # most steps one takeover lasts (it hands back at the next stage)
    # steps the stage may stay below the policy's best before the operator repairs a drop (docs/design.md
    # §2.4): 20 (screened on banana: an early release then costs in the data) where the operator still
    # meets benchmarks/operator_success.py's targets under every probe policy with it (40 episodes), else 3
    # (docs/results/screen_pipeline/operator_repair_delay.txt)
    operator_loss_patience: int = 3
    # steps before an episode's end from which the operator finishes it (0: never; docs/design.md §2.4):
    # block's assisted episodes ran out of time (screened: docs/results/screen_pipeline)
    operator_deadline: int = 0


def band_potential(bands, opening: float, x: float, held=None) -> float:
    """Phi from gripper readings (DESIGN §2.3): the max over objects whose band holds `opening` (and, where
    `held` is given, that are held) of clip((x - x_min) / (x_max - x_min), 0, 1); x is the normalized force,
    or the closure in m where the gripper senses no force. A real gripper's Phi is this with `held=None`."""
    phi = 0.0
    for i, band in enumerate(bands):
        lo, hi = band.opening
        if not lo <= opening <= hi or (held is not None and not held[i]):
            continue
        x_min, x_max = band.bounds
        phi = max(phi, float(np.clip((x - x_min) / (x_max - x_min), 0.0, 1.0)))
    return phi


def mount_robot(arena: mjcf.RootElement, arm: ArmSpec, gripper: GripperSpec, base_pos=(0.0, 0.0, 0.0)) -> None:
    """Attach the gripper to the arm's flange and the arm to the arena at `base_pos`."""
    arm.model.find("site", arm.flange_site).attach(gripper.model)
    arena.worldbody.add("site", name="robot_base", pos=base_pos, group=5).attach(arm.model)


def add_prop(arena: mjcf.RootElement, name: str, part: mjcf.RootElement, pos, free: bool = True) -> None:
    """Attach a prop at `pos`; free props get a free joint (their pose is then state)."""
    frame = arena.worldbody.add("site", name=f"{name}_site", pos=pos, group=5).attach(part)
    if free:
        frame.add("freejoint")


class Task:
    """Base class of a task; subclasses fill in the scene, the randomization and the success test."""

    config: TaskConfig
    name: str = "task"

    def __init__(self, config: TaskConfig | None = None):
        self.config = config or type(self).default_config()

    @classmethod
    def default_config(cls) -> TaskConfig:
        return TaskConfig()

    # --- scene
    def make_world(self, home_pos, home_mat, visual_randomization: bool = False) -> SimWorld:
        """The task's MuJoCo world, the env's default backend (docs/design.md §6)."""
        return SimWorld(self, home_pos, home_mat, visual_randomization=visual_randomization)

    def build_scene(self) -> tuple[mjcf.RootElement, ArmSpec, GripperSpec]:
        """The composed MJCF world, the arm and the gripper in it."""
        raise NotImplementedError

    def bind(self, robot: SimRobot) -> None:
        """Look up ids of the task's bodies in the compiled model."""
        self.robot = robot
        m = robot.model
        self.object_ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n) for n in self.object_names()]
        self.object_qpos = [m.jnt_qposadr[m.body_jntadr[b]] for b in self.object_ids]
        self.object_dofs = [m.jnt_dofadr[m.body_jntadr[b]] for b in self.object_ids]
        if len(self.config.grasp_bands) != len(self.object_ids):
            raise ValueError(
                f"{self.name}: grasp_bands has {len(self.config.grasp_bands)} entries for "
                f"{len(self.object_ids)} objects (one GraspBand per object, DESIGN §2.3)"
            )

    def object_names(self) -> list[str]:
        """Full names of the free bodies whose poses are privileged state, main object first."""
        raise NotImplementedError

    def target_pos(self) -> np.ndarray:
        raise NotImplementedError

    # --- episode
    def reset_objects(self, rng: np.random.Generator) -> None:
        """Place the objects for a new episode (qpos of their free joints)."""
        raise NotImplementedError

    def is_success(self) -> bool:
        raise NotImplementedError

    def is_grasped(self) -> bool:
        """Is the active object held between the fingers (privileged)?"""
        raise NotImplementedError

    def active_object(self) -> int:
        """Index of the object to move now (tasks with several objects move them in turn)."""
        return 0

    def grasp_pose(self, i: int | None = None) -> tuple[np.ndarray, float]:
        """Where the expert grasps object i (default: the active one): TCP position and tool yaw."""
        raise NotImplementedError

    def progress(self) -> float:
        """A scalar that rises as the task advances (the operator's stuck rule, DESIGN §2.4)."""
        raise NotImplementedError

    def make_expert(self, env):
        raise NotImplementedError

    def place_object_pos(self) -> np.ndarray:
        """Where the active object goes."""
        raise NotImplementedError

    def object_placed(self) -> bool:
        """Is every object where it belongs (held or not)?"""
        raise NotImplementedError

    def over_goal(self) -> bool:
        """The active object is over where it goes, horizontally, within the task's success radius: where
        letting go may finish the task (the scripted operator's release guard, DESIGN §2.4)."""
        i = self.active_object()
        return bool(np.linalg.norm(self.object_pos(i)[:2] - self.place_object_pos()[:2]) < self.config.success_radius)

    def objects_done(self) -> int:
        """How many objects are where they belong and let go (single-object tasks: 0 or 1)."""
        return int(self.object_placed() and self.let_go(0))

    def let_go(self, i: int) -> bool:
        """Object i is let go: the gripper is commanded open (it may still be opening) or no finger touches it."""
        return not self.robot.gripper_commanded_closed or self.robot.contacts_with_fingers(self.object_ids[i]) == 0

    def stage(self) -> int:
        """The milestones the episode has reached (DESIGN §2.4): per object in turn, 1 once it is grasped
        and 2 once it is at its goal and let go (commanded open or untouched). The scripted
        operator hands control back when a takeover reaches a stage the episode had not reached, and takes
        over when the stage falls (a dropped object, one knocked off its goal)."""
        done = self.objects_done()
        if done >= len(self.object_ids):
            return 2 * done
        return 2 * done + int(self.is_grasped())

    def grasp_potential(self, needs_contact: bool | None = None) -> float:
        """Phi (DESIGN §2.3): max over objects of clip((x - x_min) / (x_max - x_min), 0, 1), counted only while
        the gripper's opening is inside that object's band and, with `grasp_needs_contact` (sim), both
        fingers touch that object; else 0. x is the normalized force where the gripper senses it, else the
        closure (m). `needs_contact=False` gives the sensor-only value (what a real gripper can report)."""
        r, cfg = self.robot, self.config
        needs_contact = cfg.grasp_needs_contact if needs_contact is None else needs_contact
        x = r.gripper_force() if r.gripper.force_sensor else r.gripper.width_open - r.gripper_width()
        held = [not needs_contact or r.contacts_with_fingers(b) >= 2 for b in self.object_ids]
        return band_potential(cfg.grasp_bands, r.gripper_opening(), x, held)

    # --- helpers shared by tasks
    def object_pos(self, i: int = 0) -> np.ndarray:
        return self.robot.data.xpos[self.object_ids[i]].copy()

    def object_mat(self, i: int = 0) -> np.ndarray:
        return self.robot.data.xmat[self.object_ids[i]].reshape(3, 3).copy()

    def object_speed(self, i: int = 0) -> float:
        d = self.robot.data.qvel
        return float(np.linalg.norm(d[self.object_dofs[i] : self.object_dofs[i] + 3]))

    def set_object_pose(self, i: int, pos, yaw: float = 0.0) -> None:
        a = self.object_qpos[i]
        q = self.robot.data.qpos
        q[a : a + 3] = pos
        q[a + 3 : a + 7] = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))
        self.robot.data.qvel[self.object_dofs[i] : self.object_dofs[i] + 6] = 0.0

    def object_in_workspace(self) -> bool:
        """Are all objects still within the workspace box (plus a margin) and above the floor?"""
        c = self.config
        lo = np.array(c.workspace_low[:2]) - c.object_leave_margin
        hi = np.array(c.workspace_high[:2]) + c.object_leave_margin
        for i in range(len(self.object_ids)):
            p = self.object_pos(i)
            if not (np.all(p[:2] >= lo) and np.all(p[:2] <= hi) and p[2] > -0.05):
                return False
        return True

    def grasped_by_both_fingers(self, i: int) -> bool:
        """Object i touched by both fingers while the gripper is commanded closed."""
        return self.robot.contacts_with_fingers(self.object_ids[i]) == 2 and self.robot.gripper_commanded_closed

    def released(self, i: int) -> bool:
        """Gripper commanded open and no finger touching object i."""
        return not self.robot.gripper_commanded_closed and self.robot.contacts_with_fingers(self.object_ids[i]) == 0

    def pick_place_progress(self, i: int, grasp_point: np.ndarray, goal_xy) -> float:
        """-(TCP to grasp point, 0 once grasped) - (object i to the goal in x-y) + 0.5 if grasped."""
        grasped = self.is_grasped()
        reach = 0.0 if grasped else float(np.linalg.norm(self.robot.tcp_pos - grasp_point))
        return -reach - float(np.linalg.norm(self.object_pos(i)[:2] - np.asarray(goal_xy))) + 0.5 * grasped

    def object_yaw(self, i: int = 0) -> float:
        m = self.object_mat(i)
        return float(np.arctan2(m[1, 0], m[0, 0]))

    def object_upright(self, i: int = 0, max_tilt: float = np.deg2rad(10.0)) -> bool:
        return bool(self.object_mat(i)[2, 2] > np.cos(max_tilt))
