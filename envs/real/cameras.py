"""Camera readers for the real backend (DESIGN §6): the newest frame of an OpenCV source, read on a thread.

A source is a device index (`0`), a video file or a stream URL (`rtsp://...`, `http://...`). The thread
keeps only the newest frame and its capture time, so a slow policy never reads a queue of old frames.
`read()` returns that frame as RGB uint8, cropped then resized, with its capture time, and raises
`CameraError` (naming the camera) when no frame has arrived yet or the newest one is older than
`max_age` s. A file is paced at its own frame rate (`loop=True` starts it over), as a live camera would be.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import cv2
import numpy as np

from envs.interfaces import BackendError, Camera


class CameraError(BackendError):
    """A camera cannot be opened, has no frame yet, or its newest frame is stale."""


@dataclass(frozen=True)
class CameraSpec:
    """One camera: its observation key, source, output size and optional crop (x, y, width, height)."""

    name: str
    source: int | str
    size: tuple[int, int] = (128, 128)  # (height, width) of the observation
    crop: tuple[int, int, int, int] | None = None
    max_age: float = 0.5  # seconds

    def __post_init__(self):
        if len(self.size) != 2 or min(self.size) < 1:
            raise ValueError(f"camera {self.name!r}: size must be (height, width) >= 1, got {self.size}")
        if self.crop is not None and (len(self.crop) != 4 or min(self.crop[2:]) < 1 or min(self.crop[:2]) < 0):
            raise ValueError(f"camera {self.name!r}: crop must be (x, y, width, height), got {self.crop}")
        if not self.max_age > 0:
            raise ValueError(f"camera {self.name!r}: max_age must be > 0 seconds, got {self.max_age}")


class CameraReader(Camera):
    """Reads `spec.source` on a daemon thread; `read()` gives the newest processed frame and its age."""

    def __init__(self, spec: CameraSpec, loop: bool = False, open_timeout: float = 5.0):
        self.spec, self.loop = spec, loop
        self._is_file = isinstance(spec.source, str) and "://" not in spec.source
        end = time.monotonic() + open_timeout
        self._cap = cv2.VideoCapture(spec.source)
        # a stream or device may need a moment (its server starting, a busy host); a file is there or not
        while not self._cap.isOpened() and not self._is_file and time.monotonic() < end:
            time.sleep(0.1)
            self._cap = cv2.VideoCapture(spec.source)
        if not self._cap.isOpened():
            raise CameraError(f"camera {spec.name!r}: cannot open source {spec.source!r}")
        fps = self._cap.get(cv2.CAP_PROP_FPS)
        self._period = 1.0 / fps if self._is_file and fps and fps > 0 else 0.0
        self._frame: np.ndarray | None = None
        self._stamp = 0.0
        self.frames = 0
        self.error: str | None = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"camera-{spec.name}", daemon=True)
        self._thread.start()
        while self._frame is None and self.error is None and time.monotonic() < end:
            time.sleep(0.005)

    def _process(self, bgr: np.ndarray) -> np.ndarray:
        if self.spec.crop is not None:
            x, y, w, h = self.spec.crop
            if y + h > bgr.shape[0] or x + w > bgr.shape[1]:
                raise CameraError(
                    f"camera {self.spec.name!r}: crop {self.spec.crop} outside a {bgr.shape[1]}x{bgr.shape[0]} frame"
                )
            bgr = bgr[y : y + h, x : x + w]
        height, width = self.spec.size
        if bgr.shape[:2] != (height, width):
            bgr = cv2.resize(bgr, (width, height), interpolation=cv2.INTER_AREA)
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                t0 = time.monotonic()
                ok, bgr = self._cap.read()
                if not ok:
                    if self._is_file and self.loop:
                        self._cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
                        continue
                    if self._is_file:  # the file ended: the last frame goes stale
                        return
                    time.sleep(0.01)
                    continue
                frame = self._process(bgr)
                with self._lock:
                    self._frame, self._stamp = frame, time.monotonic()
                    self.frames += 1
                if self._period:
                    time.sleep(max(0.0, self._period - (time.monotonic() - t0)))
        except Exception as err:  # reported by read()
            self.error = str(err)

    def read(self) -> tuple[np.ndarray, float]:
        """(RGB uint8 frame of `spec.size`, its capture time on `time.monotonic()`'s clock); CameraError
        if there is none yet or it is older than `max_age`."""
        if self.error:
            raise CameraError(self.error)
        with self._lock:
            frame, stamp = self._frame, self._stamp
        if frame is None:
            raise CameraError(f"camera {self.spec.name!r}: no frame received from {self.spec.source!r}")
        age = time.monotonic() - stamp
        if age > self.spec.max_age:
            raise CameraError(
                f"camera {self.spec.name!r}: newest frame is {age:.2f} s old (max_age {self.spec.max_age:g} s)"
            )
        return frame, stamp

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        self._cap.release()

    def __enter__(self) -> CameraReader:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
