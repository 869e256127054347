"""Arm models as `dm_control.mjcf` parts with torque motors for the operational-space controller (DESIGN §2.1).

`ur5e_like()` is a 6-DoF arm with the published UR5e kinematics (DH d1 0.1625, a2 0.425, a3 0.3922,
d4 0.1333, d5 0.0997, d6 0.0996), its link masses and joint torque limits (150 / 28 Nm).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from dm_control import mjcf

from envs.sim.arena import ARM_CONAFFINITY, ARM_CONTYPE


@dataclass(frozen=True)
class ArmSpec:
    """An arm part: its MJCF model, joint and motor names (unprefixed), home posture, flange site."""

    model: mjcf.RootElement
    joints: tuple[str, ...]
    motors: tuple[str, ...]
    home_qpos: np.ndarray
    flange_site: str
    torque_limits: np.ndarray


def _cylinder_inertia(mass: float, radius: float, length: float) -> tuple[float, float, float]:
    """Diagonal inertia of a solid cylinder along z."""
    ixx = mass * (3 * radius**2 + length**2) / 12.0
    return (ixx, ixx, 0.5 * mass * radius**2)


def ur5e_like(name: str = "arm") -> ArmSpec:
    """A UR5e-like 6-DoF arm; base at the part's origin, z up, flange site z = tool approach axis."""
    root = mjcf.RootElement(model=name)
    root.compiler.angle = "radian"
    root.default.joint.damping = 2.0
    root.default.joint.armature = 0.1
    root.default.geom.contype = ARM_CONTYPE
    root.default.geom.conaffinity = ARM_CONAFFINITY
    root.default.geom.rgba = (0.75, 0.77, 0.8, 1.0)
    root.asset.add("material", name="joint_cap", rgba=(0.2, 0.45, 0.75, 1.0))

    big, small = 150.0, 28.0
    base = root.worldbody.add("body", name="base")
    base.add("inertial", pos=(0, 0, 0.03), mass=4.0, diaginertia=_cylinder_inertia(4.0, 0.075, 0.06))
    base.add("geom", name="base", type="cylinder", size=(0.075, 0.045), pos=(0, 0, 0.045))

    shoulder = base.add("body", name="shoulder_link", pos=(0, 0, 0.1625))
    shoulder.add("inertial", pos=(0, 0, 0), mass=3.7, diaginertia=(0.0103, 0.0103, 0.0067))
    shoulder.add("joint", name="shoulder_pan", axis=(0, 0, 1), range=(-np.pi, np.pi))
    shoulder.add("geom", name="shoulder", type="cylinder", size=(0.06, 0.065), material="joint_cap")

    upper = shoulder.add("body", name="upper_arm_link", pos=(0, 0.138, 0), quat=(1, 0, 1, 0))
    upper.add("inertial", pos=(0, 0, 0.2125), mass=8.393, diaginertia=(0.1339, 0.1339, 0.0151))
    upper.add("joint", name="shoulder_lift", axis=(0, 1, 0), range=(-np.pi, 0.0))
    upper.add("geom", name="shoulder_cap", type="cylinder", size=(0.06, 0.06), quat=(1, 1, 0, 0), material="joint_cap")
    upper.add("geom", name="upper_arm", type="capsule", fromto=(0, 0, 0.06, 0, 0, 0.425), size=(0.05,))

    forearm = upper.add("body", name="forearm_link", pos=(0, -0.131, 0.425))
    forearm.add("inertial", pos=(0, 0, 0.196), mass=2.275, diaginertia=(0.0312, 0.0312, 0.0041))
    forearm.add("joint", name="elbow", axis=(0, 1, 0), range=(-2.8, 2.8))
    forearm.add("geom", name="elbow_cap", type="cylinder", size=(0.05, 0.055), quat=(1, 1, 0, 0), material="joint_cap")
    forearm.add("geom", name="forearm", type="capsule", fromto=(0, 0, 0.05, 0, 0, 0.392), size=(0.038,))

    wrist1 = forearm.add("body", name="wrist_1_link", pos=(0, 0, 0.3922), quat=(1, 0, 1, 0))
    wrist1.add("inertial", pos=(0, 0.127, 0), mass=1.219, diaginertia=(0.0025, 0.0025, 0.0022))
    wrist1.add("joint", name="wrist_1", axis=(0, 1, 0), range=(-2 * np.pi, 2 * np.pi))
    wrist1.add(
        "geom",
        name="wrist_1",
        type="cylinder",
        size=(0.04, 0.05),
        quat=(1, 1, 0, 0),
        pos=(0, 0.07, 0),
        material="joint_cap",
    )

    wrist2 = wrist1.add("body", name="wrist_2_link", pos=(0, 0.1333, 0))
    wrist2.add("inertial", pos=(0, 0, 0.1), mass=1.219, diaginertia=(0.0025, 0.0025, 0.0022))
    wrist2.add("joint", name="wrist_2", axis=(0, 0, 1), range=(-2 * np.pi, 2 * np.pi))
    wrist2.add("geom", name="wrist_2", type="cylinder", size=(0.04, 0.045), pos=(0, 0, 0.06), material="joint_cap")

    wrist3 = wrist2.add("body", name="wrist_3_link", pos=(0, 0, 0.0997))
    wrist3.add("inertial", pos=(0, 0.07, 0), mass=0.1879, diaginertia=(0.0001, 0.0001, 0.00013))
    wrist3.add("joint", name="wrist_3", axis=(0, 1, 0), range=(-2 * np.pi, 2 * np.pi))
    wrist3.add("geom", name="wrist_3", type="cylinder", size=(0.04, 0.02), quat=(1, 1, 0, 0), pos=(0, 0.075, 0))
    wrist3.add("site", name="flange", pos=(0, 0.0996, 0), quat=(-1, 1, 0, 0), size=(0.005,), group=5)

    joints = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")
    limits = np.array([big, big, big, small, small, small])
    for j, lim in zip(joints, limits, strict=True):
        root.actuator.add("motor", name=f"{j}_motor", joint=j, ctrlrange=(-lim, lim), ctrllimited=True)
    return ArmSpec(
        model=root,
        joints=joints,
        motors=tuple(f"{j}_motor" for j in joints),
        home_qpos=np.array([0.0, -1.75, 1.9, -1.72, -np.pi / 2, 0.0]),
        flange_site="flange",
        torque_limits=limits,
    )
