"""The simulated robot: an arena with an arm, a gripper and props compiled to one MuJoCo model (DESIGN §2.2).

`SimRobot.step` holds a commanded TCP pose for one control period (10 Hz), running the
operational-space controller at every 2 ms physics substep, and drives the gripper's rate-limited
servo toward open or closed.
"""

from __future__ import annotations

import mujoco
import numpy as np
from dm_control import mjcf

from envs.geometry import rotation_error
from envs.interfaces import Robot, RobotState
from envs.sim.arms import ArmSpec
from envs.sim.controller import OperationalSpaceController
from envs.sim.grippers import GripperSpec
from envs.sim.rendering import CameraRenderer


def compile_model(root: mjcf.RootElement) -> mujoco.MjModel:
    """Compile a composed `dm_control.mjcf` tree with `mujoco` directly."""
    return mujoco.MjModel.from_xml_string(root.to_xml_string(), root.get_assets())


class SimRobot(Robot):
    """Physics, controller, gripper servo and cameras of one composed scene; the sim's `Robot` (docs/design.md §6)."""

    def __init__(self, root: mjcf.RootElement, arm: ArmSpec, gripper: GripperSpec, control_hz: float = 10.0):
        def full(kind: str, part: mjcf.RootElement, name: str) -> str:
            return part.find(kind, name).full_identifier

        self.arm, self.gripper = arm, gripper
        self.model = compile_model(root)
        self.data = mujoco.MjData(self.model)
        m = self.model
        jid = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, full("joint", arm.model, j)) for j in arm.joints]
        self.arm_dofs = np.array([m.jnt_dofadr[j] for j in jid])
        self.arm_qpos = np.array([m.jnt_qposadr[j] for j in jid])
        self.arm_motors = np.array(
            [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, full("actuator", arm.model, a)) for a in arm.motors]
        )
        self.tcp_site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, full("site", gripper.model, gripper.tcp_site))
        self.grip_act = mujoco.mj_name2id(
            m, mujoco.mjtObj.mjOBJ_ACTUATOR, full("actuator", gripper.model, gripper.actuator)
        )

        def sensor_adr(name: str) -> int:
            return m.sensor_adr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, full("sensor", gripper.model, name))]

        self.opening_adr = sensor_adr(gripper.opening_sensor)
        self.grip_sensor = None if gripper.force_sensor is None else sensor_adr(gripper.force_sensor)
        self.finger_of = {  # body id -> finger index
            mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, full("body", gripper.model, b)): i
            for i, finger in enumerate(gripper.fingers)
            for b in finger
        }
        self.wrist_camera = full("camera", gripper.model, gripper.wrist_camera)
        self.n_substeps = int(round(1.0 / (control_hz * m.opt.timestep)))
        self.grip_rate = abs(gripper.ctrl_closed - gripper.ctrl_open) / gripper.close_time * m.opt.timestep
        self.controller = OperationalSpaceController(
            m, self.data, self.arm_dofs, self.tcp_site, arm.home_qpos, arm.torque_limits
        )
        self.grip_target = gripper.ctrl_open
        self.target_pos = np.zeros(3)
        self.target_mat = np.eye(3)
        self._renderers: dict[tuple[int, int, bool], CameraRenderer] = {}
        self._jacp = np.zeros((3, m.nv))
        self._jacr = np.zeros((3, m.nv))
        self._vel = np.zeros(6)
        self.control_hz = float(control_hz)
        self.home_q = np.array(arm.home_qpos, dtype=float)  # the IK seed of `reset` (the env sets its home pose)

    # ---------------------------------------------------------------- the Robot interface (docs/design.md §6)
    def state(self) -> RobotState:
        return RobotState(
            tcp_pos=self.tcp_pos,
            tcp_mat=self.tcp_mat,
            tcp_vel=self.tcp_velocity(),
            gripper_opening=self.gripper_opening(),
            gripper_force=self.gripper_force(),
            gripper_closed=self.gripper_commanded_closed,
            stamp=float(self.data.time),
        )

    def reset(self, pos: np.ndarray, mat: np.ndarray) -> None:
        """Open the gripper, put the arm at the IK solution of the pose, and let contacts settle (50 ms)."""
        self.set_gripper_open()
        self.set_arm_configuration(self.solve_ik(pos, mat, self.home_q))
        self.step(pos, mat, n_substeps=25)

    def command_pose(self, pos: np.ndarray, mat: np.ndarray) -> None:
        self.step(pos, mat)

    def stop(self) -> None:
        """Hold the current TCP pose (the next `command_pose` moves again; the sim has no brakes to set)."""
        self.target_pos, self.target_mat = self.tcp_pos, self.tcp_mat
        self.controller.set_target(self.target_pos, self.target_mat)

    # ---------------------------------------------------------------- state
    @property
    def tcp_pos(self) -> np.ndarray:
        return self.data.site_xpos[self.tcp_site].copy()

    @property
    def tcp_mat(self) -> np.ndarray:
        return self.data.site_xmat[self.tcp_site].reshape(3, 3).copy()

    def tcp_velocity(self) -> np.ndarray:
        """[linear (3), angular (3)] TCP velocity in the base (world) frame."""
        mujoco.mj_objectVelocity(self.model, self.data, mujoco.mjtObj.mjOBJ_SITE, self.tcp_site, self._vel, 0)
        return np.concatenate([self._vel[3:], self._vel[:3]])

    def gripper_opening(self) -> float:
        """1 open .. 0 closed (on nothing), from the gripper's opening sensor."""
        v_open, v_closed = self.gripper.opening_range
        v = self.data.sensordata[self.opening_adr]
        return float(np.clip((v_closed - v) / (v_closed - v_open), 0.0, 1.0))

    def gripper_force(self) -> float:
        """Closing servo torque normalized by its limit, in [0, 1]; 0 where the gripper senses none."""
        if self.grip_sensor is None:
            return 0.0
        return float(np.clip(self.data.sensordata[self.grip_sensor] / self.gripper.force_limit, 0.0, 1.0))

    @property
    def gripper_commanded_closed(self) -> bool:
        """Is the gripper servo commanded closed (the env's open / closed gripper state)?"""
        return self.grip_target == self.gripper.ctrl_closed

    def gripper_width(self) -> float:
        """Approximate pad distance (m), from the opening."""
        return self.gripper.width_open * self.gripper_opening()

    def contacts_with_fingers(self, body_id: int) -> int:
        """How many fingers (any of their segments) touch the given body."""
        touching = set()
        d, m, finger_of = self.data, self.model, self.finger_of
        for i in range(d.ncon):
            b1, b2 = m.geom_bodyid[d.contact[i].geom1], m.geom_bodyid[d.contact[i].geom2]
            if b1 == body_id and b2 in finger_of:
                touching.add(finger_of[b2])
            elif b2 == body_id and b1 in finger_of:
                touching.add(finger_of[b1])
        return len(touching)

    # ---------------------------------------------------------------- control
    def set_arm_configuration(self, qpos: np.ndarray) -> None:
        self.data.qpos[self.arm_qpos] = qpos
        self.data.qvel[self.arm_dofs] = 0.0
        mujoco.mj_forward(self.model, self.data)
        self.target_pos, self.target_mat = self.tcp_pos, self.tcp_mat
        self.controller.invalidate()

    def solve_ik(
        self, pos: np.ndarray, mat: np.ndarray, seed: np.ndarray, iters: int = 200, tol: float = 1e-5
    ) -> np.ndarray:
        """Damped least-squares IK of the TCP site on the arm joints, within their limits (kinematics only)."""
        m, d = self.model, self.data
        saved = d.qpos.copy()
        q = np.array(seed, dtype=float)
        joints = m.dof_jntid[self.arm_dofs]
        lo = np.where(m.jnt_limited[joints], m.jnt_range[joints, 0], -np.inf)
        hi = np.where(m.jnt_limited[joints], m.jnt_range[joints, 1], np.inf)
        for _ in range(iters):
            d.qpos[self.arm_qpos] = q
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            err = np.concatenate([pos - d.site_xpos[self.tcp_site], rotation_error(mat, d.site_xmat[self.tcp_site])])
            if np.linalg.norm(err) < tol:
                break
            mujoco.mj_jacSite(m, d, self._jacp, self._jacr, self.tcp_site)
            jac = np.vstack([self._jacp[:, self.arm_dofs], self._jacr[:, self.arm_dofs]])
            q = np.clip(q + jac.T @ np.linalg.solve(jac @ jac.T + 1e-4 * np.eye(6), err), lo, hi)
        d.qpos[:] = saved
        mujoco.mj_forward(m, d)
        return q

    def command_gripper(self, closed: bool) -> None:
        self.grip_target = self.gripper.ctrl_closed if closed else self.gripper.ctrl_open

    def set_gripper_open(self) -> None:
        """Set the servo command to open; at reset the fingers already sit at their open qpos0."""
        self.grip_target = self.gripper.ctrl_open
        self.data.ctrl[self.grip_act] = self.gripper.ctrl_open

    def step(self, target_pos: np.ndarray, target_mat: np.ndarray, n_substeps: int | None = None) -> None:
        """Hold the TCP target for one control period (all substeps)."""
        m, d = self.model, self.data
        self.target_pos, self.target_mat = np.asarray(target_pos, float), np.asarray(target_mat, float)
        self.controller.set_target(self.target_pos, self.target_mat)
        motors, grip, rate, goal = self.arm_motors, self.grip_act, self.grip_rate, self.grip_target
        for _ in range(self.n_substeps if n_substeps is None else n_substeps):
            mujoco.mj_step1(m, d)
            d.ctrl[motors] = self.controller.compute()
            c = d.ctrl[grip]
            d.ctrl[grip] = c + min(max(goal - c, -rate), rate)
            mujoco.mj_step2(m, d)
        mujoco.mj_forward(m, d)  # derived quantities (poses, sensors) of the state just reached

    # ---------------------------------------------------------------- snapshots
    _STATE = mujoco.mjtState.mjSTATE_INTEGRATION

    def snapshot(self) -> dict:
        """Everything needed to continue bit-identically: physics integration state, servo and controller."""
        m, d = self.model, self.data
        physics = np.empty(mujoco.mj_stateSize(m, self._STATE))
        mujoco.mj_getState(m, d, physics, self._STATE)
        return {
            "physics": physics,
            "grip_target": float(self.grip_target),
            "target_pos": self.target_pos.copy(),
            "target_mat": self.target_mat.copy(),
            "controller": self.controller.snapshot(),
        }

    def restore(self, snap: dict) -> None:
        m, d = self.model, self.data
        physics = np.asarray(snap["physics"], dtype=np.float64)
        if physics.shape != (mujoco.mj_stateSize(m, self._STATE),):
            raise ValueError("snapshot does not match this model")
        mujoco.mj_setState(m, d, physics, self._STATE)
        mujoco.mj_forward(m, d)
        self.grip_target = float(snap["grip_target"])
        self.target_pos = np.array(snap["target_pos"], dtype=float)
        self.target_mat = np.array(snap["target_mat"], dtype=float)
        self.controller.restore(snap["controller"])

    # ---------------------------------------------------------------- rendering
    def render(self, camera: int | str, height: int, width: int, fast: bool = True) -> np.ndarray:
        key = (height, width, fast)
        if key not in self._renderers:
            self._renderers[key] = CameraRenderer(self.model, height, width, fast=fast)
        return self._renderers[key].render(self.data, camera)

    def close(self) -> None:
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()
