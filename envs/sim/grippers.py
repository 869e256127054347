"""Gripper models as `dm_control.mjcf` parts, each with a wrist camera and a TCP site (DESIGN §2.1, §2.3).

Every gripper has the same binary interface: one actuator whose command the robot ramps between
`ctrl_open` and `ctrl_closed` in `close_time`, an opening sensor (1 open .. 0 closed) and, where the
gripper senses it, a force sensor.

- `revolute_jaw_gripper()`: two rigid jaws on revolute joints, coupled by an equality constraint and
  driven by one position servo whose command is rate-limited, so the servo's joint torque (read by an
  `actuatorfrc` sensor) is small in free motion and saturates when the jaws close on an object.
- `compliant_gripper()`: two fingers of two segments each, flexed by one tendon against joint springs
  (elastic return); a segment that touches the object stops while the others keep curling, so small
  objects are pinched between the fingertips and large ones enveloped. No force sensing.
- `parallel_gripper()`: a Robotiq-like parallel gripper: two fingers on coupled slides, pads at the
  fingertips, a force-limited position servo with force sensing.
"""

from __future__ import annotations

from dataclasses import dataclass

from dm_control import mjcf

from envs.geometry import look_at_xyaxes
from envs.sim.arena import STIFF_SOLIMP, STIFF_SOLREF


@dataclass(frozen=True)
class GripperSpec:
    """A gripper part and the numbers the env needs to drive it and to compute its grasp potential."""

    model: mjcf.RootElement
    actuator: str
    ctrl_open: float  # actuator command that opens the gripper
    ctrl_closed: float  # actuator command that closes it
    close_time: float  # seconds for a full open -> closed stroke of the rate-limited command
    tcp_site: str
    wrist_camera: str
    opening_sensor: str  # a scalar sensor (joint or tendon position) that measures the opening
    opening_range: tuple[float, float]  # its reading when fully open, and when fully closed on nothing
    force_sensor: str | None  # actuatorfrc sensor; None where the gripper senses no force
    force_limit: float  # |actuator force| that normalizes the force reading to [0, 1]
    fingers: tuple[tuple[str, ...], ...]  # the bodies of each finger
    width_open: float  # distance between the pads when open (m)


def revolute_jaw_gripper(name: str = "gripper") -> GripperSpec:
    """A 1-DoF revolute-jaw gripper, 9.6 cm opening, 2 Nm servo with joint-torque sensing."""
    root = _gripper_root(name)
    palm = _palm(root, half_x=0.07, tcp_z=0.155)

    hinge_x, hinge_z, q_closed = 0.058, 0.08, 0.7
    for side, sign in (("left", -1.0), ("right", 1.0)):
        jaw = palm.add("body", name=f"jaw_{side}", pos=(sign * hinge_x, 0, hinge_z))
        jaw.add("inertial", pos=(0, 0, 0.045), mass=0.05, diaginertia=(4e-5, 4e-5, 5e-6))
        jaw.add("joint", name=f"jaw_{side}", axis=(0, -sign, 0), range=(0.0, q_closed), damping=0.1, armature=0.002)
        jaw.add(
            "geom", name=f"finger_{side}", type="capsule", fromto=(0, 0, 0, 0, 0, 0.085), size=(0.007,), material="dark"
        )
        _pad(jaw, f"pad_{side}", (0.004, 0.02, 0.022), (-sign * 0.006, 0, 0.075), (1.2, 0.01, 0.0002))
    return _coupled_servo_gripper(
        root,
        fingers=("jaw_left", "jaw_right"),
        joints=("jaw_left", "jaw_right"),
        stroke=q_closed,
        kp=10.0,
        force_limit=2.0,
        force_sensor="grip_torque",
        close_time=0.4,
        width_open=0.096,
    )


def _palm(root: mjcf.RootElement, half_x: float, tcp_z: float) -> mjcf.Element:
    """A palm body with the flange coupling, the wrist camera (looking along the fingers) and the TCP site."""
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
    palm.add("geom", name="palm", type="box", size=(half_x, 0.03, 0.02), pos=(0, 0, 0.06), material="dark")
    cam_pos = (0.0, -0.06, 0.065)
    palm.add("camera", name="wrist", pos=cam_pos, xyaxes=look_at_xyaxes(cam_pos, (0, 0, 0.2), up=(0, 1, 0)), fovy=75)
    palm.add("site", name="tcp", pos=(0, 0, tcp_z), size=(0.004,), group=5)
    return palm


def _gripper_root(name: str) -> mjcf.RootElement:
    root = mjcf.RootElement(model=name)
    root.compiler.angle = "radian"
    root.asset.add("material", name="dark", rgba=(0.15, 0.15, 0.17, 1.0))
    root.asset.add("material", name="pad", rgba=(0.85, 0.35, 0.15, 1.0))
    root.default.geom.contype = 1
    root.default.geom.conaffinity = 1
    return root


def compliant_gripper(name: str = "gripper") -> GripperSpec:
    """A compliant two-finger gripper: 2 segments per finger, one flexing tendon, spring return, 6.4 cm opening.

    The tendon's length is the sum of the four joint angles; a motor pulls it with a rate-limited force
    against joint springs, so closing on nothing curls the fingers to their limits and closing on an
    object stops the touching segments while the rest keep curling (passive enveloping).
    """
    root = _gripper_root(name)
    palm = _palm(root, half_x=0.06, tcp_z=0.16)
    hinge_x, hinge_z, prox_len, dist_len = 0.042, 0.08, 0.05, 0.045
    prox_max, dist_max = 0.75, 1.1
    joints = []
    for side, sign in (("left", -1.0), ("right", 1.0)):
        prox = _segment(palm, f"proximal_{side}", (sign * hinge_x, 0, hinge_z), sign, prox_len, 0.008, prox_max)
        dist = _segment(prox, f"distal_{side}", (0, 0, prox_len), sign, dist_len, 0.007, dist_max)
        for seg, body, length in (("proximal", prox, prox_len), ("distal", dist, dist_len)):
            size, pos = (0.004, 0.014, length / 2 - 0.004), (-sign * 0.006, 0, length / 2)
            _pad(body, f"{seg}_pad_{side}", size, pos, (1.5, 0.03, 0.001), solref="0.01 1", solimp="0.9 0.95 0.002")
        joints += [f"proximal_{side}", f"distal_{side}"]
    root.contact.add("exclude", body1="proximal_left", body2="proximal_right")
    root.contact.add("exclude", body1="distal_left", body2="distal_right")
    tendon = root.tendon.add("fixed", name="flex")
    for j in joints:
        tendon.add("joint", joint=j, coef=1.0)
    pull = 0.8  # tendon force (N m per unit of joint angle) when closed
    # tendon length when closed on nothing: the fingertips meet the opposite proximal segments before
    # the joint limits (measured on this model; tests/test_robot_parts.py checks it)
    empty_closure = 2.36
    root.actuator.add("motor", name="grip", tendon="flex", ctrlrange=(0.0, pull), ctrllimited=True)
    root.sensor.add("tendonpos", name="opening", tendon="flex")
    return GripperSpec(
        model=root,
        actuator="grip",
        ctrl_open=0.0,
        ctrl_closed=pull,
        close_time=0.4,
        tcp_site="tcp",
        wrist_camera="wrist",
        opening_sensor="opening",
        opening_range=(0.0, empty_closure),
        force_sensor=None,
        force_limit=pull,
        fingers=(("proximal_left", "distal_left"), ("proximal_right", "distal_right")),
        width_open=2 * (hinge_x - 0.010),
    )


# compliant-gripper segments: mass (kg), inertia diagonal, spring stiffness (N m/rad), damping
_SEGMENT_DYNAMICS = {
    "proximal": (0.03, (1e-5, 1e-5, 2e-6), 0.5, 0.02),
    "distal": (0.02, (6e-6, 6e-6, 1e-6), 0.3, 0.01),
}


def _segment(parent, name: str, pos, sign: float, length: float, radius: float, q_max: float) -> mjcf.Element:
    """One finger segment of the compliant gripper: a capsule on a sprung revolute joint (rest = open)."""
    mass, inertia, stiffness, damping = _SEGMENT_DYNAMICS[name.split("_")[0]]
    body = parent.add("body", name=name, pos=pos)
    body.add("inertial", pos=(0, 0, length / 2), mass=mass, diaginertia=inertia)
    body.add(
        "joint",
        name=name,
        axis=(0, -sign, 0),
        range=(0.0, q_max),
        stiffness=stiffness,
        springref=0.0,
        damping=damping,
        armature=0.001,
    )
    body.add("geom", name=name, type="capsule", fromto=(0, 0, 0, 0, 0, length), size=(radius,), material="dark")
    return body


def parallel_gripper(name: str = "gripper") -> GripperSpec:
    """A Robotiq-like parallel gripper: fingers on coupled slides, fingertip pads, 8.5 cm stroke, 40 N servo."""
    root = _gripper_root(name)
    palm = _palm(root, half_x=0.065, tcp_z=0.15)
    stroke, finger_len, force_limit = 0.0425, 0.075, 40.0
    for side, sign in (("left", -1.0), ("right", 1.0)):
        finger = palm.add("body", name=f"finger_{side}", pos=(sign * (stroke + 0.008), 0, 0.08))
        finger.add("inertial", pos=(0, 0, finger_len / 2), mass=0.08, diaginertia=(4e-5, 4e-5, 5e-6))
        finger.add(
            "joint",
            name=f"slide_{side}",
            type="slide",
            axis=(-sign, 0, 0),
            range=(0.0, stroke),
            damping=2.0,
            armature=0.01,
        )
        finger.add(
            "geom",
            name=f"finger_{side}",
            type="box",
            size=(0.006, 0.012, finger_len / 2),
            pos=(sign * 0.004, 0, finger_len / 2),
            material="dark",
        )
        _pad(finger, f"pad_{side}", (0.003, 0.011, 0.012), (-sign * 0.004, 0, finger_len - 0.012), (1.5, 0.02, 0.0005))
    return _coupled_servo_gripper(
        root,
        fingers=("finger_left", "finger_right"),
        joints=("slide_left", "slide_right"),
        stroke=stroke,
        kp=2000.0,
        force_limit=force_limit,
        force_sensor="grip_force",
        close_time=0.5,
        width_open=2 * stroke,
    )


def _coupled_servo_gripper(
    root: mjcf.RootElement,
    fingers: tuple[str, str],
    joints: tuple[str, str],
    stroke: float,
    kp: float,
    force_limit: float,
    force_sensor: str,
    close_time: float,
    width_open: float,
) -> GripperSpec:
    """Couple two rigid fingers (the second joint mirrors the first) and drive them with one force-limited
    position servo whose force an `actuatorfrc` sensor reads (the force potential of DESIGN §2.3)."""
    root.contact.add("exclude", body1=fingers[0], body2=fingers[1])
    root.equality.add("joint", joint1=joints[1], joint2=joints[0], polycoef=(0, 1, 0, 0, 0), solref="0.005 1")
    root.actuator.add(
        "position",
        name="grip",
        joint=joints[0],
        kp=kp,
        ctrlrange=(0.0, stroke),
        ctrllimited=True,
        forcerange=(-force_limit, force_limit),
        forcelimited=True,
    )
    root.sensor.add("actuatorfrc", name=force_sensor, actuator="grip")
    root.sensor.add("jointpos", name="opening", joint=joints[0])
    return GripperSpec(
        model=root,
        actuator="grip",
        ctrl_open=0.0,
        ctrl_closed=stroke,
        close_time=close_time,
        tcp_site="tcp",
        wrist_camera="wrist",
        opening_sensor="opening",
        opening_range=(0.0, stroke),
        force_sensor=force_sensor,
        force_limit=force_limit,
        fingers=((fingers[0],), (fingers[1],)),
        width_open=width_open,
    )


def _pad(body: mjcf.Element, name: str, size, pos, friction, solref=STIFF_SOLREF, solimp=STIFF_SOLIMP) -> None:
    """A high-friction box pad on a finger's inner face."""
    body.add(
        "geom",
        name=name,
        type="box",
        size=size,
        pos=pos,
        material="pad",
        friction=friction,
        condim=4,
        solref=solref,
        solimp=solimp,
    )
