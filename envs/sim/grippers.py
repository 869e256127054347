"""Gripper models as `dm_control.mjcf` parts, each with a wrist camera and a TCP site (DESIGN §2.1, §2.3).

`revolute_jaw_gripper()`: two rigid jaws on revolute joints, coupled by an equality constraint and
driven by one position servo whose command is rate-limited, so the servo's joint torque (read by an
`actuatorfrc` sensor) is small in free motion and saturates when the jaws close on an object.
"""

from __future__ import annotations

from dataclasses import dataclass

from dm_control import mjcf

from envs.sim.arena import STIFF_SOLIMP, STIFF_SOLREF
from envs.sim.geometry import look_at_xyaxes


@dataclass(frozen=True)
class GripperSpec:
    """A gripper part and the numbers the env needs to drive it and to compute its grasp potential."""

    model: mjcf.RootElement
    actuator: str
    joint: str
    q_open: float
    q_closed: float
    close_time: float  # seconds for a full open -> closed stroke of the rate-limited command
    tcp_site: str
    wrist_camera: str
    force_sensor: str | None  # actuatorfrc sensor; None where the gripper senses no torque
    force_limit: float  # |actuator force| that normalizes the force reading to [0, 1]
    potential_bounds: tuple[float, float]  # (x_min, x_max) of DESIGN §2.3 for force (or closure)
    finger_bodies: tuple[str, ...]
    width_open: float  # distance between the pads when open (m)


def revolute_jaw_gripper(name: str = "gripper") -> GripperSpec:
    """A 1-DoF revolute-jaw gripper, 9.6 cm opening, 2 Nm servo with joint-torque sensing."""
    root = mjcf.RootElement(model=name)
    root.compiler.angle = "radian"
    root.asset.add("material", name="dark", rgba=(0.15, 0.15, 0.17, 1.0))
    root.asset.add("material", name="pad", rgba=(0.85, 0.35, 0.15, 1.0))
    root.default.geom.contype = 1
    root.default.geom.conaffinity = 1

    palm = root.worldbody.add("body", name="palm")
    palm.add("inertial", pos=(0, 0, 0.05), mass=0.6, diaginertia=(0.0012, 0.0012, 0.0008))
    palm.add(
        "geom",
        name="coupling",
        type="cylinder",
        size=(0.04, 0.02),
        pos=(0, 0, 0.02),
        material="dark",
        contype=0,
        conaffinity=0,
    )
    palm.add("geom", name="palm", type="box", size=(0.07, 0.03, 0.02), pos=(0, 0, 0.06), material="dark")
    cam_pos = (0.0, -0.06, 0.065)
    palm.add("camera", name="wrist", pos=cam_pos, xyaxes=look_at_xyaxes(cam_pos, (0, 0, 0.2), up=(0, 1, 0)), fovy=75)
    palm.add("site", name="tcp", pos=(0, 0, 0.155), size=(0.004,), group=5)

    hinge_x, hinge_z, q_closed = 0.058, 0.08, 0.7
    for side, sign in (("left", -1.0), ("right", 1.0)):
        jaw = palm.add("body", name=f"jaw_{side}", pos=(sign * hinge_x, 0, hinge_z))
        jaw.add("inertial", pos=(0, 0, 0.045), mass=0.05, diaginertia=(4e-5, 4e-5, 5e-6))
        jaw.add("joint", name=f"jaw_{side}", axis=(0, -sign, 0), range=(0.0, q_closed), damping=0.1, armature=0.002)
        jaw.add(
            "geom", name=f"finger_{side}", type="capsule", fromto=(0, 0, 0, 0, 0, 0.085), size=(0.007,), material="dark"
        )
        jaw.add(
            "geom",
            name=f"pad_{side}",
            type="box",
            size=(0.004, 0.02, 0.022),
            pos=(-sign * 0.006, 0, 0.075),
            material="pad",
            friction=(1.2, 0.01, 0.0002),
            condim=4,
            solref=STIFF_SOLREF,
            solimp=STIFF_SOLIMP,
        )
    root.contact.add("exclude", body1="jaw_left", body2="jaw_right")
    root.equality.add("joint", joint1="jaw_right", joint2="jaw_left", polycoef=(0, 1, 0, 0, 0), solref="0.005 1")
    force_limit = 2.0
    root.actuator.add(
        "position",
        name="grip",
        joint="jaw_left",
        kp=10.0,
        ctrlrange=(0.0, q_closed),
        ctrllimited=True,
        forcerange=(-force_limit, force_limit),
        forcelimited=True,
    )
    root.sensor.add("actuatorfrc", name="grip_torque", actuator="grip")
    return GripperSpec(
        model=root,
        actuator="grip",
        joint="jaw_left",
        q_open=0.0,
        q_closed=q_closed,
        close_time=0.4,
        tcp_site="tcp",
        wrist_camera="wrist",
        force_sensor="grip_torque",
        force_limit=force_limit,
        potential_bounds=(0.25, 0.75),
        finger_bodies=("jaw_left", "jaw_right"),
        width_open=0.096,
    )
