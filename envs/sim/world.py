"""The MuJoCo world behind the env (docs/design.md §6): the task's scene, its ground truth, visuals and cameras.

`SimWorld` composes the task's MJCF scene into a `SimRobot`, randomizes visuals and objects at each
episode's start, and answers the env's questions (success, grasp potential, progress, object poses)
from the simulator's state. Cameras render the model's cameras on demand (`SimCamera`).
"""

from __future__ import annotations

import os

import mujoco
import numpy as np

from envs.interfaces import Camera, World
from envs.sim.robot import SimRobot

VISUAL_FIELDS = ("light_diffuse", "light_pos", "geom_rgba", "mat_rgba", "cam_pos", "cam_quat")


class SimCamera(Camera):
    """One model camera rendered at a fixed size; its timestamp is the sim time of the frame."""

    def __init__(self, robot: SimRobot, camera: str, size: int):
        self.robot, self.name, self.size = robot, camera, int(size)

    def read(self) -> tuple[np.ndarray, float]:
        return self.robot.render(self.name, self.size, self.size), float(self.robot.data.time)


class SimWorld(World):
    """A task's MuJoCo scene as the env's world (ground truth for success, potential and object poses)."""

    restorable = True

    def __init__(self, task, home_pos: np.ndarray, home_mat: np.ndarray, visual_randomization: bool = False):
        cfg = task.config
        self.task = task
        root, arm, gripper = task.build_scene()
        self.robot = SimRobot(root, arm, gripper, control_hz=cfg.control_hz)
        task.bind(self.robot)
        self.robot.home_q = self.robot.solve_ik(np.asarray(home_pos), np.asarray(home_mat), arm.home_qpos)
        self.robot.controller.home = self.robot.home_q
        self.visual_randomization = bool(visual_randomization)
        self._scene_cams = {cam.split("/")[-1]: cam for cam in cfg.scene_cameras}
        m = self.robot.model
        self._nominal_visuals = {k: getattr(m, k).copy() for k in VISUAL_FIELDS}
        self._viewer = None

    # ------------------------------------------------------------------ cameras
    def camera(self, key: str, size: int) -> SimCamera:
        if key == "wrist":
            return SimCamera(self.robot, self.robot.wrist_camera, size)
        if key not in self._scene_cams:
            raise ValueError(f"unknown camera {key!r}; this task has {['wrist', *self._scene_cams]}")
        return SimCamera(self.robot, self._scene_cams[key], size)

    # ------------------------------------------------------------------ episodes
    def begin_episode(self, rng: np.random.Generator) -> None:
        """Reset the physics, draw visuals (docs/design.md §2.1), then the objects' poses."""
        mujoco.mj_resetData(self.robot.model, self.robot.data)
        self._apply_visuals(rng)
        self.task.reset_objects(rng)

    def _apply_visuals(self, rng: np.random.Generator) -> None:
        """Restore nominal visuals, then jitter lights, colours and policy-camera poses (docs/design.md §2.1)."""
        m, nominal = self.robot.model, self._nominal_visuals
        for key, value in nominal.items():
            getattr(m, key)[:] = value
        if not self.visual_randomization:
            return
        m.light_diffuse[:] = np.clip(nominal["light_diffuse"] * rng.uniform(0.6, 1.4, (m.nlight, 1)), 0, 1)
        m.light_pos[:] = nominal["light_pos"] + rng.uniform(-0.3, 0.3, m.light_pos.shape)
        # a geom's rgba overrides its material's colour once it differs from MuJoCo's default, so only geoms
        # without a material get jittered here (the rest through their material below); the draws stay the same
        jitter = rng.uniform(-0.08, 0.08, (m.ngeom, 3))
        plain = m.geom_matid < 0
        m.geom_rgba[plain, :3] = np.clip(nominal["geom_rgba"][plain, :3] + jitter[plain], 0, 1)
        m.mat_rgba[:, :3] = np.clip(nominal["mat_rgba"][:, :3] + rng.uniform(-0.1, 0.1, (m.nmat, 3)), 0, 1)
        render_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, "render")
        for cam in range(m.ncam):
            if cam == render_id:
                continue
            m.cam_pos[cam] = nominal["cam_pos"][cam] + rng.uniform(-0.01, 0.01, 3)
            axis = rng.normal(size=3)
            dq = np.zeros(4)
            mujoco.mju_axisAngle2Quat(dq, axis / np.linalg.norm(axis), np.deg2rad(rng.uniform(0, 2.0)))
            mujoco.mju_mulQuat(m.cam_quat[cam], nominal["cam_quat"][cam], dq)

    # ------------------------------------------------------------------ ground truth
    def success(self) -> bool:
        return bool(self.task.is_success())

    def potential(self) -> float:
        return self.task.grasp_potential()

    def held_reading(self) -> float:
        return self.task.grasp_potential(needs_contact=False)

    def progress(self) -> float:
        return float(self.task.progress())

    def stage(self) -> int:
        return int(self.task.stage())

    def object_in_workspace(self) -> bool:
        return bool(self.task.object_in_workspace())

    def over_goal(self) -> float:
        return float(self.task.over_goal())

    def objects(self) -> list[tuple[np.ndarray, np.ndarray]]:
        t = self.task
        return [(t.object_pos(i), t.object_mat(i)) for i in range(len(t.object_ids))]

    def object_velocities(self) -> list[np.ndarray]:
        """Linear then angular velocity (6) of every task object."""
        qvel, dofs = self.robot.data.qvel, self.task.object_dofs
        return [qvel[a : a + 6].copy() for a in dofs]

    def target_pos(self) -> np.ndarray:
        return self.task.target_pos()

    def flat_state(self, gripper_closed: bool) -> np.ndarray:
        """TCP pose and velocity, gripper, every object's pose and velocity, target."""
        r, t = self.robot, self.task
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, r.tcp_mat.reshape(-1))
        gripper = [r.gripper_opening(), r.gripper_force(), float(gripper_closed)]
        parts = [r.tcp_pos, quat, r.tcp_velocity(), gripper]
        for i, b in enumerate(t.object_ids):
            q = r.data.xquat[b]
            parts += [t.object_pos(i), q, r.data.qvel[t.object_dofs[i] : t.object_dofs[i] + 6]]
        parts.append(t.target_pos())
        return np.concatenate(parts).astype(np.float32)

    # ------------------------------------------------------------------ snapshots (exact resume)
    def snapshot(self) -> dict:
        m = self.robot.model
        return {"robot": self.robot.snapshot(), "visuals": {k: getattr(m, k).copy() for k in self._nominal_visuals}}

    def restore(self, snap: dict) -> None:
        m = self.robot.model
        for k, v in snap["visuals"].items():
            getattr(m, k)[:] = v
        self.robot.restore(snap["robot"])

    # ------------------------------------------------------------------ views
    def render(self, height: int, width: int) -> np.ndarray:
        return self.robot.render("render", height, width, fast=False)

    def show(self) -> bool:
        """Sync the passive MuJoCo viewer; False where there is no display."""
        if self._viewer is None:
            if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
                return False
            import mujoco.viewer

            self._viewer = mujoco.viewer.launch_passive(self.robot.model, self.robot.data)
        self._viewer.sync()
        return True

    def close(self) -> None:
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
        self.robot.close()
