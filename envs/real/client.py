"""The robot server's client (docs/design.md §6): `HttpRobot` is the `Robot` of the real backend.

One keep-alive `httpx.Client` per robot. Every answer carries the robot's state, which `state()` reuses
while it is fresh (one round trip per command). The client applies the safety limits before sending
(the server applies them again), paces /pose at the robot's control rate when the server says it moves in
real time, and turns every refusal or failure into a `RobotError` that names the endpoint and the reason.
"""

from __future__ import annotations

import os
import time

import httpx
import numpy as np

from envs.interfaces import BackendError, Robot, RobotState
from envs.real.protocol import LAYOUT, VERSION, ProtocolError, check_version, pose_body, state_from_json
from envs.real.safety import SafetyLimits


class RobotError(BackendError):
    """The robot server refused a command, failed, or cannot be reached."""


class RobotClient:
    """Protocol v1 requests to one server; `token` defaults to $HARC_ROBOT_TOKEN."""

    def __init__(self, url: str, token: str | None = None, timeout: float = 5.0):
        if not isinstance(url, str) or not url.startswith(("http://", "https://")):
            raise ValueError(f"robot_url must be an http:// or https:// URL, got {url!r}")
        self.url = url.rstrip("/")
        token = token if token is not None else os.environ.get("HARC_ROBOT_TOKEN", "")
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        self.token = token
        self._http = httpx.Client(base_url=self.url, headers=headers, timeout=timeout)
        self.last: dict = {}
        self.round_trips: list[float] = []  # seconds per request (benchmarks/real_latency.py)

    def request(self, method: str, path: str, body: dict | None = None) -> dict:
        t0 = time.perf_counter()
        try:
            r = self._http.request(method, path, json=body)
        except httpx.HTTPError as err:
            raise RobotError(f"{method} {self.url}{path}: cannot reach the robot server ({err})") from err
        self.round_trips.append(time.perf_counter() - t0)
        try:
            d = r.json()
        except ValueError as err:
            raise RobotError(f"{method} {path}: HTTP {r.status_code}, not a JSON answer") from err
        if r.status_code != 200:
            raise RobotError(f"{method} {path}: HTTP {r.status_code}: {d.get('error', d)}")
        try:
            check_version(d)
        except ProtocolError as err:
            raise RobotError(str(err)) from err
        if "tcp_pos" in d:
            self.last = d
        return d

    def health(self) -> dict:
        return self.request("GET", "/health")

    def close(self) -> None:
        self._http.close()


class HttpRobot(Robot):
    """A robot behind the protocol (docs/design.md §6); `limits` are the client-side safety limits."""

    def __init__(self, client: RobotClient, limits: SafetyLimits, max_state_age: float = 0.02):
        self.client, self.limits, self.max_state_age = client, limits, max_state_age
        health = client.health()
        if health.get("protocol") != VERSION:
            raise RobotError(f"robot server at {client.url} speaks protocol {health.get('protocol')!r}")
        if health.get("layout") != LAYOUT:
            raise RobotError(
                f"robot server at {client.url} declares the layout {health.get('layout')!r}, "
                f"this client speaks {LAYOUT!r}: update one of them"
            )
        if health.get("status") == "error":
            raise RobotError(f"robot server at {client.url} reports an error: {health.get('error')}")
        self.health = health
        self.control_hz = float(health["control_hz"])
        self.realtime = bool(health["realtime"])
        self.pending_scene_seed: int | None = None  # set by the world before each reset (the sim server's scene)
        self._stamp = 0.0  # when `client.last` arrived
        self._woke: float | None = None  # when the last paced command_pose returned
        self._overhead = 0.0  # running estimate of the time spent between commands (observations, policy)

    def _remember(self, d: dict) -> RobotState:
        self._stamp = time.monotonic()
        return state_from_json(d)

    def state(self) -> RobotState:
        if self.client.last and time.monotonic() - self._stamp <= self.max_state_age:
            return state_from_json(self.client.last)
        return self._remember(self.client.request("GET", "/state"))

    def reset(self, pos: np.ndarray, mat: np.ndarray) -> None:
        body = pose_body(pos, mat, scene_seed=self.pending_scene_seed)
        self.pending_scene_seed = None
        self._remember(self.client.request("POST", "/reset", body))
        self._woke = None

    def command_gripper(self, closed: bool) -> None:
        self._remember(self.client.request("POST", "/gripper", {"closed": bool(closed)}))

    def command_pose(self, pos: np.ndarray, mat: np.ndarray) -> None:
        """Send the target; a real-time robot then moves for the control period, so return at its end (less
        the time the caller spends between commands), and the next `state()` is measured after the motion."""
        now = self.state()
        pos, mat, _ = self.limits.limit_pose(now.tcp_pos, now.tcp_mat, pos, mat)
        period = 1.0 / self.control_hz
        start = time.monotonic()
        if self.realtime and self._woke is not None:
            outside = min(start - self._woke, period / 2)
            self._overhead = 0.8 * self._overhead + 0.2 * outside
        self._remember(self.client.request("POST", "/pose", pose_body(pos, mat)))
        if self.realtime:
            time.sleep(max(0.0, start + period - self._overhead - time.monotonic()))
            self._woke = time.monotonic()
            self._stamp = -1.0  # the state in the answer predates the motion: measure it again

    def stop(self) -> None:
        self._remember(self.client.request("POST", "/stop"))

    def extras(self) -> dict:
        """The `sim` section of the newest state (ground truth from a sim server), or {}."""
        if not self.client.last or time.monotonic() - self._stamp > self.max_state_age:
            self.state()
        return self.client.last.get("sim", {})

    def close(self) -> None:
        self.client.close()


class RemoteExpert:
    """The scripted expert of a sim server (it needs the sim's ground truth), as `envs.make_expert` gives it."""

    def __init__(self, client: RobotClient):
        self.client = client

    def reset(self) -> None:
        self.client.request("POST", "/sim/expert/reset")

    def act(self) -> dict:
        d = self.client.request("GET", "/sim/expert")
        return {"arm": np.asarray(d["arm"], dtype=np.float32), "gripper": np.int64(d["gripper"])}

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, state: dict) -> None:
        pass
