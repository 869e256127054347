"""The robot server protocol, version 1 (docs/design.md §6): HTTP + JSON on one port.

Every response is a JSON object with `"protocol": 1`. Requests carry `Authorization: Bearer <token>`
when the server has a token (it must, to bind anything but 127.0.0.1); without it they get 401.

    GET  /health            {"protocol", "robot", "task", "layout", "control_hz", "realtime", "sim", "cameras",
                             "status", "error"}
    GET  /state             the state object below
    POST /pose              {"pos": [3], "mat": [9, row-major]}  track the TCP target for one control period
    POST /gripper           {"closed": bool}
    POST /reset             {"pos": [3], "mat": [9], "scene_seed": int | null}  open, go to the pose, clear a stop
    POST /stop              hold the pose; /pose and /gripper get 409 until the next /reset
    GET  /camera/{name}     one JPEG frame (header X-Frame-Time: capture time, server clock)
    GET  /stream/{name}     the camera as an MJPEG stream (multipart/x-mixed-replace), for OpenCV

The state object (the answer of /state, /pose, /gripper, /reset and /stop):

    {"protocol": 1, "tcp_pos": [3], "tcp_mat": [9], "tcp_vel": [6], "gripper_opening": float,
     "gripper_force": float, "gripper_closed": bool, "stamp": float, "held": bool, "stopped": bool,
     "clipped": bool, "sim": {...} | absent}

`held`: the watchdog holds the pose (no /pose for 300 ms). `clipped`: the server's safety limits changed the
last /pose target. `sim` (the sim server only; a real server may send `objects` from a tracker): ground
truth `success`, `potential`, `progress`, `stage`, `object_in_workspace`, `over_goal`, `objects`
([{"pos": [3], "mat": [9]}]), `target_pos`. The sim server also answers `GET /sim/expert` (the scripted
expert's action on its ground truth) and `POST /sim/expert/reset`. Errors: 400 malformed request, 401 no
or wrong token, 409 stopped, 500 the robot failed (the server stops; `error` says why), 404 no such route
or camera, all as {"protocol": 1, "error": "..."}. `task` in /health is the env id whose scene the arm
serves (the driver declares it) and `layout` the fields above (`LAYOUT`): a client for another task or
layout refuses to run.
"""

from __future__ import annotations

import numpy as np

from envs.interfaces import RobotState

VERSION = 1
TOKEN_HEADER = "authorization"
# what /pose, /gripper and the state object carry, as /health declares it: a client refuses a server that
# declares another layout (and a server that declares none: it was written for an earlier one)
LAYOUT = {
    "pose": ["pos:3", "mat:9 row-major"],
    "gripper": ["closed:bool"],
    "state": ["tcp_pos:3", "tcp_mat:9", "tcp_vel:6", "gripper_opening", "gripper_force", "gripper_closed"],
}


class ProtocolError(ValueError):
    """A request or response that does not follow the protocol."""


def _floats(body: dict, key: str, n: int) -> np.ndarray:
    if key not in body:
        raise ProtocolError(f"missing field {key!r}")
    try:
        v = np.asarray(body[key], dtype=float)
    except (TypeError, ValueError) as err:
        raise ProtocolError(f"field {key!r} must be {n} numbers") from err
    if v.shape != (n,):
        raise ProtocolError(f"field {key!r} must be {n} numbers, got shape {v.shape}")
    if not np.all(np.isfinite(v)):
        raise ProtocolError(f"field {key!r} has NaN or inf: {v.tolist()}")
    return v


def parse_pose(body: dict) -> tuple[np.ndarray, np.ndarray]:
    """(pos (3,), mat (3, 3)) of a /pose or /reset body."""
    if not isinstance(body, dict):
        raise ProtocolError("the body must be a JSON object")
    return _floats(body, "pos", 3), _floats(body, "mat", 9).reshape(3, 3)


def pose_body(pos: np.ndarray, mat: np.ndarray, **extra) -> dict:
    return {"pos": np.asarray(pos, float).tolist(), "mat": np.asarray(mat, float).reshape(-1).tolist(), **extra}


def state_to_json(s: RobotState, **extra) -> dict:
    return {
        "protocol": VERSION,
        "tcp_pos": np.asarray(s.tcp_pos, float).tolist(),
        "tcp_mat": np.asarray(s.tcp_mat, float).reshape(-1).tolist(),
        "tcp_vel": np.asarray(s.tcp_vel, float).tolist(),
        "gripper_opening": float(s.gripper_opening),
        "gripper_force": float(s.gripper_force),
        "gripper_closed": bool(s.gripper_closed),
        "stamp": float(s.stamp),
        **extra,
    }


def state_from_json(d: dict) -> RobotState:
    check_version(d)
    try:
        return RobotState(
            tcp_pos=_floats(d, "tcp_pos", 3),
            tcp_mat=_floats(d, "tcp_mat", 9).reshape(3, 3),
            tcp_vel=_floats(d, "tcp_vel", 6),
            gripper_opening=float(d["gripper_opening"]),
            gripper_force=float(d["gripper_force"]),
            gripper_closed=bool(d["gripper_closed"]),
            stamp=float(d.get("stamp", 0.0)),
        )
    except KeyError as err:
        raise ProtocolError(f"state without field {err.args[0]!r}") from err


def check_version(d: dict) -> None:
    if not isinstance(d, dict) or d.get("protocol") != VERSION:
        got = d.get("protocol") if isinstance(d, dict) else type(d).__name__
        raise ProtocolError(f"robot server speaks protocol {got!r}; this client speaks {VERSION}")
