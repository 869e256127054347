"""Operational-space Cartesian impedance controller (DESIGN §2.2, §7).

tau = J^T Lambda (Kp e - Kd v) + (I - J^T Jbar^T) M (Kp_n (q_home - q) - Kd_n qdot) + c(q, qdot),
with Lambda = (J M^-1 J^T)^-1, Jbar = M^-1 J^T Lambda and c the gravity and Coriolis torques.
It runs at every physics substep, between `mj_step1` and `mj_step2`; J and Lambda are refreshed every
`refresh_every` substeps (DESIGN §7: unchanged tracking at a fraction of the cost). The posture term
is computed only for redundant arms (more than 6 joints): for a 6-DoF arm the projector is zero.
"""

from __future__ import annotations

import mujoco
import numpy as np

from envs.geometry import wrap_angle


class OperationalSpaceController:
    """Tracks a TCP pose target with torque commands on the arm's motors."""

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        dof_ids: np.ndarray,
        site_id: int,
        home_qpos: np.ndarray,
        torque_limits: np.ndarray,
        kp_pos: float = 900.0,
        kp_rot: float = 500.0,
        damping_ratio: float = 1.0,
        kp_null: float = 10.0,
        refresh_every: int = 10,
        singular_damping: float = 1e-3,
    ):
        self.model, self.data = model, data
        self.dofs = np.asarray(dof_ids)
        self.qpos_ids = np.array([model.jnt_qposadr[model.dof_jntid[d]] for d in self.dofs])
        self.site_id = site_id
        self.home = np.asarray(home_qpos, dtype=float)
        self.torque_limits = np.asarray(torque_limits, dtype=float)
        self.kp = np.array([kp_pos] * 3 + [kp_rot] * 3)
        self.kd = 2.0 * damping_ratio * np.sqrt(self.kp)
        self.kp_null = kp_null
        self.kd_null = 2.0 * np.sqrt(kp_null)
        self.refresh_every = refresh_every
        self.singular_damping = singular_damping
        n = len(self.dofs)
        self._jacp = np.zeros((3, model.nv))
        self._jacr = np.zeros((3, model.nv))
        self._mfull = np.zeros((model.nv, model.nv))
        self._J = np.zeros((6, n))
        self._lam = np.eye(6)
        self._null = np.zeros((n, n))
        self._mass = np.eye(n)
        self._count = 0
        self._has_nullspace = n > 6  # a square, full-rank J leaves no nullspace to shape
        self._err, self._quat, self._rotvec = np.zeros(6), np.zeros(4), np.zeros(3)
        self._target_pos, self._target_quat = np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0])

    def snapshot(self) -> dict:
        return {
            "J": self._J.copy(),
            "lam": self._lam.copy(),
            "null": self._null.copy(),
            "mass": self._mass.copy(),
            "count": self._count,
            "target_pos": self._target_pos.copy(),
            "target_quat": self._target_quat.copy(),
        }

    def restore(self, snap: dict) -> None:
        self._J[:], self._lam[:], self._null[:] = snap["J"], snap["lam"], snap["null"]
        self._mass = np.array(snap["mass"], dtype=float)
        self._count = int(snap["count"])
        self._target_pos = np.array(snap["target_pos"], dtype=float)
        self._target_quat[:] = snap["target_quat"]

    def invalidate(self) -> None:
        """Force a refresh of J and Lambda at the next call (after a reset or teleport)."""
        self._count = 0

    def _refresh(self) -> None:
        m, d = self.model, self.data
        mujoco.mj_jacSite(m, d, self._jacp, self._jacr, self.site_id)
        self._J[:3] = self._jacp[:, self.dofs]
        self._J[3:] = self._jacr[:, self.dofs]
        mujoco.mj_fullM(m, d, self._mfull)
        self._mass = self._mfull[np.ix_(self.dofs, self.dofs)]
        m_inv = np.linalg.inv(self._mass)
        jm = self._J @ m_inv
        self._lam = np.linalg.inv(jm @ self._J.T + self.singular_damping * np.eye(6))
        jbar = m_inv @ self._J.T @ self._lam
        self._null = np.eye(len(self.dofs)) - self._J.T @ jbar.T

    def set_target(self, target_pos: np.ndarray, target_mat: np.ndarray) -> None:
        """Set the pose to track (held for the following substeps)."""
        self._target_pos = np.asarray(target_pos, dtype=float)
        mujoco.mju_mat2Quat(self._target_quat, np.ascontiguousarray(target_mat, dtype=float).reshape(-1))

    def compute(self) -> np.ndarray:
        """Motor torques for this substep; call after `mj_step1`."""
        if self._count % self.refresh_every == 0:
            self._refresh()
        self._count += 1
        d = self.data
        qvel = d.qvel[self.dofs]
        err = self._err
        err[:3] = self._target_pos - d.site_xpos[self.site_id]
        # orientation error as a base-frame rotation vector of q_target * q_current^-1
        mujoco.mju_mat2Quat(self._quat, d.site_xmat[self.site_id])
        mujoco.mju_negQuat(self._quat, self._quat)
        mujoco.mju_mulQuat(self._quat, self._target_quat, self._quat)
        mujoco.mju_quat2Vel(self._rotvec, self._quat, 1.0)
        err[3:] = self._rotvec
        force = self._lam @ (self.kp * err - self.kd * (self._J @ qvel))
        tau = self._J.T @ force + d.qfrc_bias[self.dofs]
        if self._has_nullspace:
            q = d.qpos[self.qpos_ids]
            tau += self._null @ (self._mass @ (self.kp_null * wrap_angle(self.home - q) - self.kd_null * qvel))
        return np.minimum(np.maximum(tau, -self.torque_limits), self.torque_limits)
