"""Offscreen camera rendering (DESIGN §2.2, §7).

Policy cameras use the fast settings measured in DESIGN §7 (no shadows, no reflections, no
multisampling: ~2 ms a 64 px frame); the third-person view keeps the pretty defaults.
"""

from __future__ import annotations

import os

import mujoco
import numpy as np


class CameraRenderer:
    """One offscreen renderer of a fixed size, reused for every camera of that size."""

    def __init__(self, model: mujoco.MjModel, height: int, width: int, fast: bool = True):
        saved = model.vis.quality.offsamples
        if fast:
            model.vis.quality.offsamples = 0  # read when the GL context is made
        try:
            self._renderer = mujoco.Renderer(model, height=height, width=width)
        except (mujoco.FatalError, AttributeError, RuntimeError) as err:
            raise RuntimeError(
                f"offscreen rendering failed ({err}); MUJOCO_GL={os.environ.get('MUJOCO_GL', '')!r}. Headless "
                "machines need MUJOCO_GL=egl (libegl1) or MUJOCO_GL=osmesa (libosmesa6), set before mujoco is "
                "first imported (importing `envs` first does that)"
            ) from err
        finally:
            model.vis.quality.offsamples = saved
        if fast:
            flags = self._renderer.scene.flags
            flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
            flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
            flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = False
        self.height, self.width = height, width

    def render(self, data: mujoco.MjData, camera: int | str) -> np.ndarray:
        """An (H, W, 3) uint8 frame from a model camera."""
        self._renderer.update_scene(data, camera=camera)
        return self._renderer.render()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
