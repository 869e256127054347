"""Evaluation videos (docs/design.md §5): the env's third-person render beside its wrist camera, one mp4
per episode (OpenCV) and the same clip in TensorBoard (an animated GIF summary, encoded with Pillow)."""

from __future__ import annotations

import io
from pathlib import Path

import cv2
import numpy as np


class EpisodeFrames:
    """Frames of one episode: `render()` of an env made with render_mode="rgb_array" beside its wrist
    camera, both at `height` px (uint8 RGB, H x W x 3)."""

    def __init__(self, env, height: int = 240):
        if getattr(env, "render_mode", None) != "rgb_array":
            raise ValueError("evaluation videos need the eval env made with render_mode='rgb_array'")
        self.env, self.height, self.frames = env, int(height), []
        self._wrist = env.world.camera("wrist", self.height)

    def capture(self) -> None:
        scene = self.env.render()
        wrist, _ = self._wrist.read()
        scale = self.height / scene.shape[0]
        scene = cv2.resize(scene, (round(scene.shape[1] * scale), self.height), interpolation=cv2.INTER_AREA)
        self.frames.append(np.concatenate([scene, np.asarray(wrist, np.uint8)], axis=1))

    def close(self) -> None:
        self._wrist.close()


def write_mp4(path: Path, frames: list[np.ndarray], fps: float) -> Path:
    """frames (RGB) -> an MPEG-4 file OpenCV and browsers read; an error names the file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    h, w = frames[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), (w, h))
    if not writer.isOpened():
        raise OSError(f"{path}: OpenCV cannot write an mp4 here")
    try:
        for f in frames:
            writer.write(cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
    finally:
        writer.release()
    return path


def gif_bytes(frames: list[np.ndarray], fps: float, max_width: int = 480) -> bytes:
    """The clip as an animated GIF (TensorBoard's video format), scaled down to `max_width`."""
    from PIL import Image

    scale = min(1.0, max_width / frames[0].shape[1])
    size = (round(frames[0].shape[1] * scale), round(frames[0].shape[0] * scale))
    images = [Image.fromarray(f).resize(size) for f in frames]
    out = io.BytesIO()
    images[0].save(out, format="GIF", save_all=True, append_images=images[1:], duration=round(1000 / fps), loop=0)
    return out.getvalue()


def add_tensorboard_video(writer, tag: str, frames: list[np.ndarray], step: int, fps: float) -> None:
    """One video summary, as torch's `add_video` writes it, without moviepy."""
    from tensorboard.compat.proto.summary_pb2 import Summary

    h, w = frames[0].shape[:2]
    image = Summary.Image(height=h, width=w, colorspace=3, encoded_image_string=gif_bytes(frames, fps))
    writer._get_file_writer().add_summary(Summary(value=[Summary.Value(tag=tag, image=image)]), step)
