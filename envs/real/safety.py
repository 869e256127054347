"""Safety checks of the real backend, used by the client and again by the robot server (DESIGN §6).

`SafetyLimits.check_action` refuses a malformed arm action (shape, NaN) with a clear error and clips it
to [-1, 1]; `SafetyLimits.limit_target` turns a commanded TCP position into one that moves at most
`max_step` metres from the current one and stays inside the task's workspace box. `Watchdog` calls its
`on_timeout` once when `kick()` has not been called for `timeout` seconds (the server holds the pose when
commands stop for 300 ms), and again only after the next kick.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from envs.geometry import axis_angle_to_mat, rotation_error


class SafetyError(RuntimeError):
    """A command the safety layer refuses (malformed, or from a robot in an error state)."""


@dataclass(frozen=True)
class SafetyLimits:
    workspace_low: tuple[float, float, float]
    workspace_high: tuple[float, float, float]
    max_step: float = 0.03  # metres of TCP motion per command
    max_rotation_step: float = 0.2  # radians per command

    def __post_init__(self):
        low, high = np.asarray(self.workspace_low, float), np.asarray(self.workspace_high, float)
        if low.shape != (3,) or high.shape != (3,) or not np.all(low < high):
            raise ValueError(
                f"workspace box needs low < high in x, y, z, got {self.workspace_low}, {self.workspace_high}"
            )
        if not self.max_step > 0 or not self.max_rotation_step > 0:
            raise ValueError(
                f"max_step and max_rotation_step must be > 0, got {self.max_step}, {self.max_rotation_step}"
            )

    @staticmethod
    def check_action(action, dim: int = 6) -> np.ndarray:
        """The arm action as float32 in [-1, 1]; SafetyError for a wrong shape or a non-finite entry."""
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (dim,):
            raise SafetyError(f"arm action must have shape ({dim},), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise SafetyError(f"arm action has NaN or inf: {a.tolist()}")
        return np.clip(a, -1.0, 1.0).astype(np.float32)

    def limit_target(self, current: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, bool]:
        """(a position at most `max_step` from `current`, inside the workspace box; whether it was changed)."""
        current, target = np.asarray(current, float), np.asarray(target, float)
        if current.shape != (3,) or target.shape != (3,) or not np.all(np.isfinite(target)):
            raise SafetyError(f"positions must be 3 finite numbers, got {current.tolist()}, {target.tolist()}")
        step = target - current
        norm = float(np.linalg.norm(step))
        limited = current + step * (self.max_step / norm) if norm > self.max_step else target
        limited = np.clip(limited, self.workspace_low, self.workspace_high)
        return limited, bool(not np.allclose(limited, target))

    def limit_rotation(self, delta: np.ndarray) -> np.ndarray:
        """A rotation increment (axis-angle, 3) scaled down to at most `max_rotation_step` radians."""
        delta = np.asarray(delta, float)
        angle = float(np.linalg.norm(delta))
        return delta * (self.max_rotation_step / angle) if angle > self.max_rotation_step else delta

    def limit_pose(self, pos, mat, target_pos, target_mat) -> tuple[np.ndarray, np.ndarray, bool]:
        """A TCP target at most one step (`max_step`, `max_rotation_step`) from the pose (pos, mat), inside the
        workspace box; and whether it was changed. SafetyError for a malformed pose."""
        target_mat = np.asarray(target_mat, float)
        if target_mat.shape != (3, 3) or not np.all(np.isfinite(target_mat)):
            raise SafetyError(f"orientation must be a finite 3 x 3 matrix, got shape {target_mat.shape}")
        if not np.allclose(target_mat @ target_mat.T, np.eye(3), atol=1e-4):
            raise SafetyError("orientation is not a rotation matrix (R R^T != I)")
        new_pos, moved = self.limit_target(pos, target_pos)
        delta = rotation_error(target_mat, np.asarray(mat, float))
        limited = self.limit_rotation(delta)
        turned = not np.allclose(limited, delta)
        new_mat = axis_angle_to_mat(limited) @ np.asarray(mat, float) if turned else target_mat
        return new_pos, new_mat, moved or turned


class Watchdog:
    """Calls `on_timeout()` once when no `kick()` came for `timeout` s; `reaction_s` records how late."""

    def __init__(self, timeout: float, on_timeout: Callable[[], None], period: float = 0.005):
        if not timeout > 0:
            raise ValueError(f"watchdog timeout must be > 0, got {timeout}")
        self.timeout, self.on_timeout, self.period = timeout, on_timeout, period
        self._last = time.monotonic()
        self._fired = True  # armed by the first kick
        self.reaction_s: list[float] = []  # time from the last kick to each on_timeout call
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, name="watchdog", daemon=True)
        self._thread.start()

    def kick(self) -> None:
        with self._lock:
            self._last, self._fired = time.monotonic(), False

    def _run(self) -> None:
        while not self._stop.wait(self.period):
            with self._lock:
                late = time.monotonic() - self._last
                due = not self._fired and late >= self.timeout
                if due:
                    self._fired = True
            if due:
                self.reaction_s.append(late)
                self.on_timeout()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1)
