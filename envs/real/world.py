"""The real backend's world (docs/design.md §6): a robot server, OpenCV cameras, and what sensors can tell.

The grasp potential comes from the gripper's own readings (`band_potential` without the sim's contact
test). Success, progress, stage and object poses are known only where the server reports them: the
sim server sends its ground truth in the state's `sim` section (a real server may send `objects` from a
tracker). On a real setup without them, success comes from the classifier or a human key
(`reward="classifier" | "human"`), observations are pixels, and the operator is a teleop device.
"""

from __future__ import annotations

import numpy as np

from envs.geometry import mat_to_quat
from envs.interfaces import Camera, World
from envs.real.cameras import CameraReader, CameraSpec
from envs.real.client import HttpRobot, RobotClient, RobotError
from envs.real.safety import SafetyLimits
from envs.tasks.base import Task, band_potential

SERVER_CAMERAS = "server"


def limits_for(task: Task) -> SafetyLimits:
    """The task's workspace box and the largest step one action can ask for (plus 1 mm / 0.01 rad)."""
    c = task.config
    return SafetyLimits(
        tuple(c.workspace_low),
        tuple(c.workspace_high),
        max_step=float(np.sqrt(3) * c.action_pos_scale + 0.001),
        max_rotation_step=float(np.sqrt(3) * c.action_rot_scale + 0.01),
    )


class RealWorld(World):
    """A task on a robot behind the protocol. `cameras`: observation key -> OpenCV source (device index,
    file, stream URL) or `CameraSpec`; or "server" for the server's MJPEG streams (`/stream/<key>`)."""

    def __init__(
        self,
        task: Task,
        robot_url: str,
        cameras: dict | str | None = None,
        token: str | None = None,
        camera_max_age: float = 0.5,
    ):
        self.task = task
        self.client = RobotClient(robot_url, token=token)
        self.robot = HttpRobot(self.client, limits_for(task))
        served, wanted = self.robot.health.get("task"), f"{task.name}_v0"
        if served != wanted:
            raise RobotError(
                f"the robot server at {self.client.url} serves {served!r}, not {wanted!r}: start it for "
                f"{wanted} (python -m envs.real.sim_server --env {wanted}, or your driver's task)"
            )
        self.has_ground_truth = bool(self.robot.health.get("sim"))
        self.has_objects = self.has_ground_truth or "objects" in self.client.request("GET", "/state")
        self._camera_sources = self._parse_cameras(cameras)
        self.camera_max_age = camera_max_age
        self._readers: dict[tuple[str, int], CameraReader] = {}
        _, _, gripper = task.build_scene()  # the gripper's geometry: its closure in m where no force is sensed
        self._force_sensed, self._width_open = gripper.force_sensor is not None, gripper.width_open

    def _parse_cameras(self, cameras) -> dict:
        if cameras is None:
            return {}
        if cameras == SERVER_CAMERAS:
            names = self.robot.health.get("cameras", [])
            return {key: f"{self.client.url}/stream/{key}" for key in names}
        if not isinstance(cameras, dict):
            raise ValueError(f"cameras must be a dict {{key: source}} or {SERVER_CAMERAS!r}, got {cameras!r}")
        return dict(cameras)

    # ------------------------------------------------------------------ cameras
    def camera(self, key: str, size: int) -> Camera:
        if key not in self._camera_sources:
            raise ValueError(
                f"no camera for observation key {key!r}: pass cameras={{{key!r}: source, ...}} "
                f"(have {sorted(self._camera_sources)}) or cameras='server'"
            )
        if (key, size) not in self._readers:
            src = self._camera_sources[key]
            spec = (
                src
                if isinstance(src, CameraSpec)
                else CameraSpec(key, src, size=(size, size), max_age=self.camera_max_age)
            )
            self._readers[(key, size)] = CameraReader(spec)
        return self._readers[(key, size)]

    # ------------------------------------------------------------------ what the server knows
    def _sim(self, field: str, default=None):
        sim = self.robot.extras()
        if field in sim:
            return sim[field]
        if default is not None:
            return default
        raise RuntimeError(
            f"the robot server at {self.client.url} reports no {field!r} (only the sim server knows it): "
            "use reward='classifier' or 'human' and pixels on a real robot"
        )

    def begin_episode(self, rng: np.random.Generator) -> None:
        """Draw the sim server's scene seed (a real scene is set up by the person at the robot)."""
        self.robot.pending_scene_seed = int(rng.integers(2**31))

    def success(self) -> bool:
        return bool(self._sim("success"))

    def potential(self) -> float:
        s = self.robot.state()
        x = s.gripper_force if self._force_sensed else self._width_open * (1.0 - s.gripper_opening)
        return band_potential(self.task.config.grasp_bands, s.gripper_opening, x)

    def progress(self) -> float:
        return float(self._sim("progress", 0.0))

    def stage(self) -> int:
        return int(self._sim("stage", 0))

    def object_in_workspace(self) -> bool:
        return bool(self._sim("object_in_workspace", True))

    def over_goal(self) -> float:
        return float(self._sim("over_goal", float("nan")))

    def objects(self) -> list[tuple[np.ndarray, np.ndarray]]:
        sim = self.robot.extras()
        objs = sim.get("objects", self.client.last.get("objects"))
        if objs is None:
            raise RuntimeError(
                f"the robot server at {self.client.url} reports no object poses: state observations need them "
                "(the sim server or a tracker); use obs_mode='pixels'"
            )
        return [(np.asarray(o["pos"], float), np.asarray(o["mat"], float).reshape(3, 3)) for o in objs]

    def target_pos(self) -> np.ndarray:
        return np.asarray(self._sim("target_pos"), float)

    def flat_state(self, gripper_closed: bool) -> np.ndarray:
        """TCP pose and velocity and gripper; then, where the server reports objects, their poses."""
        s = self.robot.state()
        parts = [s.tcp_pos, mat_to_quat(s.tcp_mat), s.tcp_vel, [s.gripper_opening, s.gripper_force, gripper_closed]]
        if self.has_objects:
            objs = self.robot.extras().get("objects", self.client.last.get("objects"))
            for (p, m), o in zip(self.objects(), objs, strict=True):
                parts += [p, mat_to_quat(m), o.get("vel", np.zeros(6))]
            parts.append(self.target_pos())
        return np.concatenate(parts).astype(np.float32)

    def close(self) -> None:
        for reader in self._readers.values():
            reader.close()
        self._readers.clear()
        self.robot.close()
