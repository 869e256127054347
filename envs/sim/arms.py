"""Arm models as `dm_control.mjcf` parts with torque motors for the operational-space controller (DESIGN §2.1).

- `ur5e_like()`: a 6-DoF arm with the published UR5e kinematics (DH d1 0.1625, a2 0.425, a3 0.3922,
  d4 0.1333, d5 0.0997, d6 0.0996), its link masses and joint torque limits (150 / 28 Nm).
- `panda_like()`: a 7-DoF arm with the published Franka Panda kinematics (modified DH d1 0.333,
  d3 0.316, a4 0.0825, a5 -0.0825, d5 0.384, a7 0.088, flange 0.107), joint limits, link masses and
  torque limits (87 / 12 Nm).
- `humanoid_upper_body()`: a fixed humanoid torso with G1-like proportions, a head camera, one active
  7-DoF arm (shoulder pitch / roll / yaw, elbow, wrist roll / pitch / yaw) and the other arm held still.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from dm_control import mjcf

from envs.geometry import look_at_xyaxes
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


def _arm_root(name: str, damping: float, armature: float) -> mjcf.RootElement:
    root = mjcf.RootElement(model=name)
    root.compiler.angle = "radian"
    root.default.joint.damping = damping
    root.default.joint.armature = armature
    root.default.geom.contype = ARM_CONTYPE
    root.default.geom.conaffinity = ARM_CONAFFINITY
    root.default.geom.rgba = (0.75, 0.77, 0.8, 1.0)
    root.asset.add("material", name="joint_cap", rgba=(0.2, 0.45, 0.75, 1.0))
    return root


def _with_motors(root: mjcf.RootElement, joints: tuple[str, ...], limits: np.ndarray, home, flange: str) -> ArmSpec:
    for j, lim in zip(joints, limits, strict=True):
        root.actuator.add("motor", name=f"{j}_motor", joint=j, ctrlrange=(-lim, lim), ctrllimited=True)
    return ArmSpec(
        model=root,
        joints=joints,
        motors=tuple(f"{j}_motor" for j in joints),
        home_qpos=np.asarray(home, dtype=float),
        flange_site=flange,
        torque_limits=np.asarray(limits, dtype=float),
    )


def _cylinder_inertia(mass: float, radius: float, length: float) -> tuple[float, float, float]:
    """Diagonal inertia of a solid cylinder along z."""
    ixx = mass * (3 * radius**2 + length**2) / 12.0
    return (ixx, ixx, 0.5 * mass * radius**2)


def ur5e_like(name: str = "arm") -> ArmSpec:
    """A UR5e-like 6-DoF arm; base at the part's origin, z up, flange site z = tool approach axis."""
    root = _arm_root(name, damping=2.0, armature=0.1)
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
    return _with_motors(root, joints, limits, [0.0, -1.75, 1.9, -1.72, -np.pi / 2, 0.0], "flange")


# Panda: (name, parent->child pos, quat, joint range, mass, link geoms as capsule fromto in the link frame)
_SQ = np.sqrt(0.5)
_PANDA_LINKS = (
    ("link1", (0, 0, 0.333), (1, 0, 0, 0), (-2.8973, 2.8973), 4.97, ((0, 0, -0.19, 0, 0, -0.02),)),
    ("link2", (0, 0, 0), (_SQ, -_SQ, 0, 0), (-1.7628, 1.7628), 0.65, ((0, 0, -0.05, 0, -0.28, 0),)),
    (
        "link3",
        (0, -0.316, 0),
        (_SQ, _SQ, 0, 0),
        (-2.8973, 2.8973),
        3.23,
        ((0, 0, -0.1, 0, 0, 0.0), (0.08, 0, 0, 0.0, 0, 0)),
    ),
    ("link4", (0.0825, 0, 0), (_SQ, _SQ, 0, 0), (-3.0718, -0.0698), 3.59, ((0, 0, 0, -0.08, 0.08, 0),)),
    ("link5", (-0.0825, 0.384, 0), (_SQ, -_SQ, 0, 0), (-2.8973, 2.8973), 1.23, ((0, 0, -0.26, 0, 0, -0.1),)),
    ("link6", (0, 0, 0), (_SQ, _SQ, 0, 0), (-0.0175, 3.7525), 1.67, ((0, 0, -0.02, 0.08, 0, 0),)),
    ("link7", (0.088, 0, 0), (_SQ, _SQ, 0, 0), (-2.8973, 2.8973), 0.74, ((0, 0, -0.03, 0, 0, 0.08),)),
)


def panda_like(name: str = "arm") -> ArmSpec:
    """A Panda-like 7-DoF arm; base at the part's origin, z up, flange site z = tool approach axis."""
    root = _arm_root(name, damping=1.0, armature=0.05)
    base = root.worldbody.add("body", name="link0")
    base.add("inertial", pos=(0, 0, 0.05), mass=3.0, diaginertia=_cylinder_inertia(3.0, 0.08, 0.1))
    base.add("geom", name="link0", type="cylinder", size=(0.08, 0.07), pos=(0, 0, 0.07), material="joint_cap")
    parent = base
    joints = []
    for i, (link, pos, quat, rng, mass, capsules) in enumerate(_PANDA_LINKS):
        body = parent.add("body", name=link, pos=pos, quat=quat)
        body.add("inertial", pos=(0, 0, 0), mass=mass, diaginertia=(0.01 * mass, 0.01 * mass, 0.006 * mass))
        body.add("joint", name=f"joint{i + 1}", axis=(0, 0, 1), range=rng)
        body.add("geom", name=f"{link}_cap", type="cylinder", size=(0.055, 0.055), material="joint_cap")
        for k, fromto in enumerate(capsules):
            body.add("geom", name=f"{link}_{k}", type="capsule", fromto=fromto, size=(0.05,))
        joints.append(f"joint{i + 1}")
        parent = body
    parent.add(
        "site",
        name="flange",
        pos=(0, 0, 0.107),
        quat=(np.cos(np.pi / 8), 0, 0, -np.sin(np.pi / 8)),
        size=(0.005,),
        group=5,
    )
    limits = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
    home = [0.0, -0.3, 0.0, -2.2, 0.0, 1.9, np.pi / 4]
    return _with_motors(root, tuple(joints), limits, home, "flange")


def humanoid_upper_body(name: str = "arm", shoulder_height: float = 0.36) -> ArmSpec:
    """A humanoid upper body (G1-like proportions) standing at the table edge; its right arm is the active one.

    The part's origin is on the table edge below the torso; the robot faces +x. Torso, head (with the
    `head` camera) and the left arm are fixed; the right arm has 7 joints (G1's shoulder pitch / roll /
    yaw, elbow, wrist roll / pitch / yaw), upper arm 0.24 m, forearm 0.25 m, G1-like limits and
    torques (25 / 5 Nm). The flange site's z is the tool approach axis.
    """
    root = _arm_root(name, damping=0.5, armature=0.02)
    root.asset.add("material", name="shell", rgba=(0.82, 0.83, 0.86, 1.0))
    root.asset.add("material", name="dark", rgba=(0.2, 0.2, 0.23, 1.0))
    sz = shoulder_height
    torso = root.worldbody.add("body", name="torso", pos=(-0.12, 0, 0))
    torso.add("geom", name="pelvis", type="box", size=(0.07, 0.11, 0.06), pos=(0, 0, sz - 0.42), material="dark")
    torso.add("geom", name="waist", type="cylinder", size=(0.055, 0.05), pos=(0, 0, sz - 0.31), material="dark")
    torso.add("geom", name="chest", type="box", size=(0.075, 0.12, 0.13), pos=(0, 0, sz - 0.12), material="shell")
    torso.add("geom", name="neck", type="cylinder", size=(0.03, 0.03), pos=(0, 0, sz + 0.04), material="dark")
    head = torso.add("body", name="head", pos=(0.0, 0, sz + 0.13))
    head.add("geom", name="head", type="box", size=(0.06, 0.055, 0.065), material="shell")
    head.add(
        "geom",
        name="visor",
        type="box",
        size=(0.005, 0.045, 0.02),
        pos=(0.06, 0, 0.01),
        material="dark",
        contype=0,
        conaffinity=0,
    )
    cam_pos = np.array([0.066, 0.0, 0.01])
    head.add("camera", name="head", pos=cam_pos, xyaxes=look_at_xyaxes(cam_pos, (0.55, -0.12, -sz - 0.12)), fovy=70)
    # left arm, held still alongside the torso
    left = torso.add("body", name="left_arm", pos=(0, 0.16, sz))
    left.add("geom", name="left_shoulder", type="sphere", size=(0.04,), material="dark")
    left.add("geom", name="left_upper", type="capsule", fromto=(0, 0.01, -0.03, 0.0, 0.02, -0.2), size=(0.03,))
    left.add("geom", name="left_forearm", type="capsule", fromto=(0.0, 0.02, -0.2, 0.17, 0.02, -0.26), size=(0.027,))
    # right arm, active
    chain = (  # (body, pos in parent, joint axis, range, mass, capsule fromto)
        ("shoulder_pitch", (0, -0.16, sz), (0, 1, 0), (-2.87, 2.87), 0.7, None),
        ("shoulder_roll", (0, 0, 0), (1, 0, 0), (-2.25, 1.59), 0.6, None),
        ("shoulder_yaw", (0, 0, -0.05), (0, 0, 1), (-2.62, 2.62), 0.9, (0, 0, 0, 0, 0, -0.19)),
        ("elbow", (0, 0, -0.19), (0, -1, 0), (-1.05, 2.09), 0.6, (0, 0, 0, 0, 0, -0.13)),
        ("wrist_roll", (0, 0, -0.13), (0, 0, 1), (-1.97, 1.97), 0.4, (0, 0, 0, 0, 0, -0.12)),
        ("wrist_pitch", (0, 0, -0.12), (0, 1, 0), (-1.61, 1.61), 0.3, None),
        ("wrist_yaw", (0, 0, 0), (1, 0, 0), (-1.61, 1.61), 0.25, (0, 0, 0, 0, 0, -0.03)),
    )
    parent = torso
    for body_name, pos, axis, rng, mass, capsule in chain:
        body = parent.add("body", name=body_name, pos=pos)
        body.add("inertial", pos=(0, 0, -0.05 if capsule else 0), mass=mass, diaginertia=(0.004, 0.004, 0.001))
        body.add("joint", name=body_name, axis=axis, range=rng)
        body.add("geom", name=f"{body_name}_cap", type="sphere", size=(0.035,), material="joint_cap")
        if capsule is not None:
            body.add("geom", name=f"{body_name}_link", type="capsule", fromto=capsule, size=(0.03,))
        parent = body
    # tool axis along the forearm (pointing away from the elbow)
    parent.add("site", name="flange", pos=(0, 0, -0.04), euler=(np.pi, -0.7, 0.0), size=(0.005,), group=5)
    joints = tuple(c[0] for c in chain)
    limits = np.array([25.0, 25.0, 25.0, 25.0, 25.0, 5.0, 5.0])
    home = [-0.39, -0.04, 0.0, 1.8, 0.0, 1.49, 0.0]
    return _with_motors(root, joints, limits, home, "flange")
