"""Teleoperation devices as operators (DESIGN §2.4, §6): keyboard, gamepad, SpaceMouse.

Every device turns its raw input into device-independent `TeleopEvent`s (`translate`), so the mapping to
actions is one piece of code (`TeleopOperator`) and every device is tested on recorded event streams:
- axes `x y z roll pitch yaw` in [-1, 1] become the arm's 6-D action (after a dead zone and a scale);
- the `takeover` button toggles (or, with `hold=True`, holds) the intervention;
- `close` / `open` held give the gripper actions 2 / 0, otherwise 1 (stay).
Device libraries are optional extras (`harc-marl[keyboard]`, `[gamepad]`, `[spacemouse]`); a missing
library or device raises `DeviceUnavailable` with what to install or plug in, never a traceback from
inside the library. `RecordedDevice` replays a JSON-lines event file (`Recorder` writes one).
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from harc_marl.agents.base import CLOSE, OPEN, STAY

AXES = ("x", "y", "z", "roll", "pitch", "yaw")
BUTTONS = ("takeover", "close", "open")


class DeviceUnavailable(RuntimeError):  # noqa: N818 - reads as the message it carries
    """A teleop device's library is not installed or no such device is attached."""


def key_listener(purpose: str, on_press, on_release=None):
    """A started pynput keyboard listener (the `harc-marl[keyboard]` extra); `purpose` names what needs it
    in the error when there is no listener to be had (pynput missing, or no display for its X backend)."""
    try:
        from pynput import keyboard
    except Exception as err:  # ImportError, or pynput raising on import without a display server
        raise DeviceUnavailable(
            f'{purpose} needs a keyboard listener: pip install "harc-marl[keyboard]" ({err})'
        ) from err
    listener = keyboard.Listener(on_press=on_press, on_release=on_release)
    listener.start()
    return listener


@dataclass(frozen=True)
class TeleopEvent:
    """One device-independent input: an axis value in [-1, 1] or a button state (1 pressed, 0 released)."""

    code: str
    value: float
    t: float = 0.0

    def __post_init__(self):
        if self.code not in AXES + BUTTONS:
            raise ValueError(f"unknown teleop code {self.code!r}; axes {AXES}, buttons {BUTTONS}")
        if not np.isfinite(self.value) or not -1.0 <= self.value <= 1.0:
            raise ValueError(f"teleop event {self.code!r}: value must be in [-1, 1], got {self.value!r}")


class TeleopOperator:
    """The operator interface of `harc_marl.hil.operator` over a device's events."""

    def __init__(self, device, deadzone: float = 0.05, scale: float = 1.0, hold: bool = False):
        if not 0.0 <= deadzone < 1.0:
            raise ValueError(f"deadzone must be in [0, 1), got {deadzone}")
        if not scale > 0:
            raise ValueError(f"scale must be > 0, got {scale}")
        self.device, self.deadzone, self.scale, self.hold = device, float(deadzone), float(scale), hold
        self.reset()

    def reset(self) -> None:
        self.axes = dict.fromkeys(AXES, 0.0)
        self.buttons = dict.fromkeys(BUTTONS, 0.0)
        self.active = False

    def end_episode(self, success: bool) -> None:
        pass

    def _apply(self, e: TeleopEvent) -> None:
        if e.code in AXES:
            self.axes[e.code] = e.value
            return
        pressed = e.value > 0.5
        if e.code == "takeover":
            if self.hold:
                self.active = pressed
            elif pressed and self.buttons["takeover"] <= 0.5:  # toggle on the press edge
                self.active = not self.active
        self.buttons[e.code] = e.value

    def act(self, info: dict) -> dict | None:
        for e in self.device.poll():
            self._apply(e)
        if not self.active:
            return None
        a = np.array([self.axes[k] for k in AXES], np.float32)
        a = np.where(np.abs(a) < self.deadzone, 0.0, a) * self.scale
        close, open_ = self.buttons["close"] > 0.5, self.buttons["open"] > 0.5
        gripper = CLOSE if close and not open_ else OPEN if open_ and not close else STAY
        return {"arm": np.clip(a, -1.0, 1.0).astype(np.float32), "gripper": gripper}

    def state_dict(self) -> dict:
        return {"axes": dict(self.axes), "buttons": dict(self.buttons), "active": self.active}

    def load_state_dict(self, s: dict) -> None:
        self.axes, self.buttons, self.active = dict(s["axes"]), dict(s["buttons"]), bool(s["active"])


# ---------------------------------------------------------------------- devices
class RecordedDevice:
    """Replays events from a JSON-lines file (or a list), all of them at the first poll or paced by `t`."""

    def __init__(self, events: Iterable[TeleopEvent] | str | Path, paced: bool = False):
        if isinstance(events, (str, Path)):
            path = Path(events)
            if not path.exists():
                raise DeviceUnavailable(f"recorded teleop events: no file {path}")
            events = [TeleopEvent(**json.loads(line)) for line in path.read_text().splitlines() if line.strip()]
        self.events, self.paced = list(events), paced
        self._start: float | None = None

    def poll(self) -> list[TeleopEvent]:
        if not self.paced:
            out, self.events = self.events, []
            return out
        now = time.monotonic()
        self._start = now if self._start is None else self._start
        due = [e for e in self.events if e.t <= now - self._start]
        self.events = self.events[len(due) :]
        return due


class Recorder:
    """Wraps a device: passes its events through and appends each to a JSON-lines file."""

    def __init__(self, device, path: str | Path):
        self.device, self.path, self._t0 = device, Path(path), time.monotonic()

    def poll(self) -> list[TeleopEvent]:
        events = self.device.poll()
        if events:
            with self.path.open("a") as f:
                for e in events:
                    stamped = TeleopEvent(e.code, e.value, round(time.monotonic() - self._t0, 4))
                    f.write(json.dumps(asdict(stamped)) + "\n")
        return events


class KeyboardDevice:
    """Keys (pynput, `harc-marl[keyboard]`): w/s x, a/d y, r/f z, u/j roll, i/k pitch, o/l yaw, space takes
    over, c close, v open. Key down sets an axis to +-1, key up back to 0."""

    KEYS = {
        "w": ("x", 1.0), "s": ("x", -1.0), "a": ("y", 1.0), "d": ("y", -1.0), "r": ("z", 1.0), "f": ("z", -1.0),
        "u": ("roll", 1.0), "j": ("roll", -1.0), "i": ("pitch", 1.0), "k": ("pitch", -1.0),
        "o": ("yaw", 1.0), "l": ("yaw", -1.0), "space": ("takeover", 1.0), "c": ("close", 1.0), "v": ("open", 1.0),
    }  # fmt: skip

    def __init__(self, listen: bool = True):
        self._queue: list[TeleopEvent] = []
        if listen:
            name = lambda k: getattr(k, "char", None) or getattr(k, "name", "")  # noqa: E731
            self._listener = key_listener(
                "keyboard teleop",
                on_press=lambda k: self._queue.extend(self.translate({"key": name(k), "down": True})),
                on_release=lambda k: self._queue.extend(self.translate({"key": name(k), "down": False})),
            )

    @classmethod
    def translate(cls, raw: dict) -> list[TeleopEvent]:
        """{"key": "w", "down": true} -> events."""
        hit = cls.KEYS.get(str(raw.get("key", "")).lower())
        if hit is None:
            return []
        code, value = hit
        return [TeleopEvent(code, value if raw["down"] else 0.0)]

    def poll(self) -> list[TeleopEvent]:
        out, self._queue = self._queue, []
        return out


class GamepadDevice:
    """An Xbox-layout gamepad (pygame, `harc-marl[gamepad]`): left stick x/y, triggers z, right stick
    roll/pitch, bumpers yaw; A close, B open, Start takes over."""

    AXES = {0: ("y", -1.0), 1: ("x", -1.0), 3: ("pitch", -1.0), 4: ("roll", 1.0)}  # pygame axis -> code, sign
    TRIGGERS = {2: -1.0, 5: 1.0}  # left trigger down, right trigger up (z); pygame reports -1 released
    BUTTONS = {0: "close", 1: "open", 7: "takeover", 4: ("yaw", 1.0), 5: ("yaw", -1.0)}

    def __init__(self, index: int = 0, listen: bool = True):
        self._z = {2: 0.0, 5: 0.0}
        if listen:
            try:
                import pygame
            except ImportError as err:
                raise DeviceUnavailable('gamepad teleop needs pygame: pip install "harc-marl[gamepad]"') from err
            pygame.joystick.init()
            pygame.display.init() if not pygame.display.get_init() else None
            if pygame.joystick.get_count() <= index:
                raise DeviceUnavailable(
                    f"gamepad teleop: no gamepad {index} attached ({pygame.joystick.get_count()} found)"
                )
            self._pygame, self._pad = pygame, pygame.joystick.Joystick(index)

    def translate(self, raw: dict) -> list[TeleopEvent]:
        """{"type": "axis", "axis": 0, "value": 0.5} or {"type": "button", "button": 0, "down": true}."""
        if raw["type"] == "axis":
            axis, value = int(raw["axis"]), float(np.clip(raw["value"], -1.0, 1.0))
            if axis in self.AXES:
                code, sign = self.AXES[axis]
                return [TeleopEvent(code, sign * value)]
            if axis in self.TRIGGERS:
                self._z[axis] = (value + 1.0) / 2.0  # 0 released .. 1 fully pressed
                z = self._z[5] - self._z[2]
                return [TeleopEvent("z", float(np.clip(z, -1.0, 1.0)))]
            return []
        target = self.BUTTONS.get(int(raw["button"]))
        if target is None:
            return []
        if isinstance(target, tuple):
            code, value = target
            return [TeleopEvent(code, value if raw["down"] else 0.0)]
        return [TeleopEvent(target, 1.0 if raw["down"] else 0.0)]

    def poll(self) -> list[TeleopEvent]:
        out: list[TeleopEvent] = []
        for ev in self._pygame.event.get():
            if ev.type == self._pygame.JOYAXISMOTION:
                out += self.translate({"type": "axis", "axis": ev.axis, "value": ev.value})
            elif ev.type in (self._pygame.JOYBUTTONDOWN, self._pygame.JOYBUTTONUP):
                out += self.translate(
                    {"type": "button", "button": ev.button, "down": ev.type == self._pygame.JOYBUTTONDOWN}
                )
        return out


class SpaceMouseDevice:
    """A 3Dconnexion SpaceMouse (pyspacemouse, `harc-marl[spacemouse]`): its 6-D motion is the arm action;
    left button closes, right button opens; moving it beyond `takeover_at` takes over (the
    `takeover` event), a still mouse for `release_after` s hands back."""

    def __init__(self, listen: bool = True, takeover_at: float = 0.3, release_after: float = 1.0):
        self.takeover_at, self.release_after = takeover_at, release_after
        self._moved_at: float | None = None
        self._active = False
        self._buttons = [0, 0]
        if listen:
            try:
                import pyspacemouse
            except ImportError as err:
                raise DeviceUnavailable(
                    'SpaceMouse teleop needs pyspacemouse: pip install "harc-marl[spacemouse]"'
                ) from err
            if not pyspacemouse.open():
                raise DeviceUnavailable("SpaceMouse teleop: no SpaceMouse found (plugged in? hidapi permissions?)")
            self._lib = pyspacemouse

    def translate(self, raw: dict) -> list[TeleopEvent]:
        """{"t": s, "x": .., "y": .., "z": .., "roll": .., "pitch": .., "yaw": .., "buttons": [l, r]}."""
        axes = {k: float(np.clip(raw.get(k, 0.0), -1.0, 1.0)) for k in AXES}
        out = [TeleopEvent(k, v) for k, v in axes.items()]
        t = float(raw.get("t", time.monotonic()))
        if max(abs(v) for v in axes.values()) >= self.takeover_at:
            self._moved_at = t
            if not self._active:
                self._active = True
                out += [TeleopEvent("takeover", 1.0), TeleopEvent("takeover", 0.0)]
        elif self._active and self._moved_at is not None and t - self._moved_at >= self.release_after:
            self._active = False
            out += [TeleopEvent("takeover", 1.0), TeleopEvent("takeover", 0.0)]
        buttons = list(raw.get("buttons", [0, 0]))[:2] + [0, 0]
        for i, code in enumerate(("close", "open")):
            if buttons[i] != self._buttons[i]:
                out.append(TeleopEvent(code, float(bool(buttons[i]))))
                self._buttons[i] = buttons[i]
        return out

    def poll(self) -> list[TeleopEvent]:
        s = self._lib.read()
        raw = {k: getattr(s, k) for k in AXES}
        raw.update(t=time.monotonic(), buttons=list(s.buttons))
        return self.translate(raw)


DEVICES = {"keyboard": KeyboardDevice, "gamepad": GamepadDevice, "spacemouse": SpaceMouseDevice}


DEVICE_PACKAGES = {
    "keyboard": ("pynput", "keyboard"),
    "gamepad": ("pygame", "gamepad"),
    "spacemouse": ("pyspacemouse", "spacemouse"),
}


def require_device_package(kind: str) -> None:
    """Refuse a device whose package is not installed, before anything is recorded (DeviceUnavailable)."""
    import importlib.util

    if kind not in DEVICES:
        raise ValueError(f"unknown teleop device {kind!r}; known: {', '.join(DEVICES)}")
    module, extra = DEVICE_PACKAGES[kind]
    if importlib.util.find_spec(module) is None:
        raise DeviceUnavailable(f'{kind} teleop needs {module}: pip install "harc-marl[{extra}]"')


def open_device(kind: str):
    """A live device by name; DeviceUnavailable says what is missing."""
    if kind not in DEVICES:
        raise ValueError(f"unknown teleop device {kind!r}; known: {', '.join(DEVICES)}")
    return DEVICES[kind]()
