"""Camera readers of the real backend (DESIGN §6, issue #14 item 3), on video files the tests write."""

import time

import cv2
import numpy as np
import pytest

from envs.real.cameras import CameraError, CameraReader, CameraSpec


def write_video(path, frames: int = 20, fps: float = 20.0, size=(80, 60)) -> str:
    """A video whose frame i is a uniform grey of level 10 * i, with a red square at the top left."""
    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, size)
    assert out.isOpened()
    for i in range(frames):
        img = np.full((size[1], size[0], 3), 10 * i, np.uint8)
        img[:20, :20] = (0, 0, 255)  # BGR red
        out.write(img)
    out.release()
    return str(path)


def test_newest_frame_cropped_resized_rgb_with_its_age(tmp_path):
    video = write_video(tmp_path / "v.avi")
    with CameraReader(CameraSpec("side", video, size=(16, 16), crop=(0, 0, 20, 20))) as cam:
        frame, stamp = cam.read()
        assert frame.shape == (16, 16, 3) and frame.dtype == np.uint8 and 0 <= time.monotonic() - stamp < 0.5
        assert frame[..., 0].mean() > 200 and frame[..., 2].mean() < 50  # the red square, as RGB
    with CameraReader(CameraSpec("side", video, size=(30, 40))) as cam:
        first, _ = cam.read()
        time.sleep(0.3)  # paced at the file's 20 fps: later frames are brighter
        later, _ = cam.read()
        assert first.shape == (30, 40, 3) and later[20:].mean() > first[20:].mean() + 20


def test_a_stale_or_missing_frame_is_a_clear_error(tmp_path):
    video = write_video(tmp_path / "v.avi", frames=3)
    cam = CameraReader(CameraSpec("wrist", video, max_age=0.2))
    time.sleep(0.6)  # the file ended: its last frame ages
    with pytest.raises(CameraError, match=r"camera 'wrist': newest frame is .* s old \(max_age 0.2 s\)"):
        cam.read()
    cam.close()
    with CameraReader(CameraSpec("wrist", video, max_age=0.2), loop=True) as looped:
        time.sleep(0.6)
        looped.read()  # started over: fresh
        assert looped.frames > 3
    with pytest.raises(CameraError, match="cannot open source"):
        CameraReader(CameraSpec("side", str(tmp_path / "missing.avi")))


def test_bad_camera_settings_name_the_problem(tmp_path):
    with pytest.raises(ValueError, match="size must be"):
        CameraSpec("side", 0, size=(0, 10))
    with pytest.raises(ValueError, match="crop must be"):
        CameraSpec("side", 0, crop=(0, 0, 0, 5))
    video = write_video(tmp_path / "v.avi")
    cam = CameraReader(CameraSpec("side", video, crop=(70, 50, 20, 20)))  # beyond the 80x60 frame
    with pytest.raises(CameraError, match="crop .* outside a 80x60 frame"):
        cam.read()
    cam.close()
