"""Teleop devices as operators (DESIGN §2.4, §6; issue #14 item 5), on recorded event streams, no hardware."""

import json
import sys

import numpy as np
import pytest

from harc_marl.hil.teleop import (
    CLOSE,
    OPEN,
    STAY,
    DeviceUnavailable,
    GamepadDevice,
    KeyboardDevice,
    RecordedDevice,
    Recorder,
    SpaceMouseDevice,
    TeleopEvent,
    TeleopOperator,
    open_device,
)


class Feed:
    """A device whose poll() returns the next prepared batch of events."""

    def __init__(self, batches):
        self.batches = list(batches)

    def poll(self):
        return self.batches.pop(0) if self.batches else []


def test_operator_takes_over_on_the_button_maps_axes_and_gripper_buttons():
    op = TeleopOperator(
        Feed(
            [
                [TeleopEvent("x", 0.5)],  # moving without taking over: no intervention
                [TeleopEvent("takeover", 1.0), TeleopEvent("takeover", 0.0), TeleopEvent("yaw", -0.02)],
                [TeleopEvent("close", 1.0)],
                [TeleopEvent("close", 0.0), TeleopEvent("open", 1.0)],
                [TeleopEvent("takeover", 1.0)],  # the second press hands back
            ]
        ),
        deadzone=0.05,
        scale=0.8,
    )
    assert op.act({}) is None
    a = op.act({})
    np.testing.assert_allclose(a["arm"], [0.4, 0, 0, 0, 0, 0])  # x scaled, yaw inside the dead zone
    assert a["arm"].dtype == np.float32 and a["gripper"] == STAY
    assert op.act({})["gripper"] == CLOSE
    assert op.act({})["gripper"] == OPEN
    assert op.act({}) is None
    held = TeleopOperator(Feed([[TeleopEvent("takeover", 1.0)], [], [TeleopEvent("takeover", 0.0)]]), hold=True)
    assert held.act({}) is not None and held.act({}) is not None and held.act({}) is None


def test_keyboard_gamepad_and_spacemouse_translate_recorded_raw_streams():
    keys = [
        {"key": "w", "down": True},
        {"key": "space", "down": True},
        {"key": "W", "down": False},
        {"key": "?", "down": True},
    ]
    assert [e for k in keys for e in KeyboardDevice.translate(k)] == [
        TeleopEvent("x", 1.0), TeleopEvent("takeover", 1.0), TeleopEvent("x", 0.0)
    ]  # fmt: skip
    pad = GamepadDevice(listen=False)
    events = [
        e
        for raw in [
            {"type": "axis", "axis": 1, "value": -0.5},  # left stick up: +x
            {"type": "axis", "axis": 5, "value": 1.0},  # right trigger fully pressed: +z
            {"type": "button", "button": 7, "down": True},
            {"type": "button", "button": 4, "down": True},  # left bumper: +yaw
            {"type": "axis", "axis": 9, "value": 0.3},  # unmapped
        ]
        for e in pad.translate(raw)
    ]
    assert events == [
        TeleopEvent("x", 0.5), TeleopEvent("z", 1.0), TeleopEvent("takeover", 1.0), TeleopEvent("yaw", 1.0)
    ]  # fmt: skip
    mouse = SpaceMouseDevice(listen=False, takeover_at=0.3, release_after=1.0)
    first = mouse.translate({"t": 0.0, "x": 0.6, "buttons": [1, 0]})
    assert TeleopEvent("x", 0.6) in first and TeleopEvent("close", 1.0) in first
    assert [e.code for e in first].count("takeover") == 2  # press + release: the operator toggles on
    still = mouse.translate({"t": 0.5, "buttons": [1, 0]})
    assert "takeover" not in [e.code for e in still]
    later = mouse.translate({"t": 1.6, "buttons": [0, 0]})
    assert [e.code for e in later].count("takeover") == 2 and TeleopEvent("close", 0.0) in later
    op = TeleopOperator(Feed([first, still, later]))
    assert op.act({})["gripper"] == CLOSE and op.act({}) is not None and op.act({}) is None


def test_recorder_and_recorded_device_round_trip(tmp_path):
    path = tmp_path / "session.jsonl"
    rec = Recorder(Feed([[TeleopEvent("takeover", 1.0), TeleopEvent("z", -0.7)], [TeleopEvent("open", 1.0)]]), path)
    assert len(rec.poll()) == 2 and len(rec.poll()) == 1
    lines = [json.loads(x) for x in path.read_text().splitlines()]
    assert [x["code"] for x in lines] == ["takeover", "z", "open"]
    op = TeleopOperator(RecordedDevice(path))
    a = op.act({})
    assert a["gripper"] == OPEN and a["arm"][2] == pytest.approx(-0.7)
    with pytest.raises(DeviceUnavailable, match="no file"):
        RecordedDevice(tmp_path / "missing.jsonl")


def test_bad_events_and_missing_devices_are_messages(monkeypatch):
    with pytest.raises(ValueError, match="unknown teleop code 'jump'"):
        TeleopEvent("jump", 1.0)
    with pytest.raises(ValueError, match=r"value must be in \[-1, 1\]"):
        TeleopEvent("x", float("nan"))
    for module, kind, hint in [
        ("pynput", "keyboard", "keyboard"),
        ("pygame", "gamepad", "gamepad"),
        ("pyspacemouse", "spacemouse", "spacemouse"),
    ]:
        monkeypatch.setitem(sys.modules, module, None)  # not installed
        with pytest.raises(DeviceUnavailable, match=rf'pip install "harc-marl\[{hint}\]"'):
            open_device(kind)
    with pytest.raises(ValueError, match="unknown teleop device"):
        open_device("joystick9000")


def test_trainer_with_a_missing_teleop_device_says_what_to_install(tmp_path, monkeypatch, capsys):
    from trainers import harc as harc_cli

    monkeypatch.setitem(sys.modules, "pygame", None)
    flags = [
        "--steps",
        "20",
        "--num-demos",
        "1",
        "--no-progress",
        "--operator",
        "gamepad",
        "--out",
        str(tmp_path / "r"),
    ]
    with pytest.raises(SystemExit) as stop:
        harc_cli.main(flags)
    assert '--operator gamepad: gamepad teleop needs pygame: pip install "harc-marl[gamepad]"' in str(stop.value)
