"""The env's constructor options and their rules, in one place (docs/design.md §2.2).

`check_options` is what `HarcParallelEnv` and `envs.make` apply to their arguments, and what the
trainers call on a run's `EnvConfig` before any folder is made, so a bad option gets the same one line
wherever it is given.
"""

from __future__ import annotations

import numpy as np

OBS_MODES = ("state", "pixels")
RENDER_MODES = ("human", "rgb_array")
BACKENDS = ("sim", "real")


def _is_int(value) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def _is_number(value) -> bool:
    return isinstance(value, (int, float, np.number)) and not isinstance(value, (bool, np.bool_)) and np.isfinite(value)


def check_options(
    obs_mode="state",
    image_size=64,
    visual_randomization=False,
    image_noise_std=0.0,
    max_cycles=None,
    render_mode=None,
    shaping_gamma=0.97,
    switch_penalty=-0.02,
    render_size=(480, 640),
    gripper_command_in_proprio=True,
    proprio_noise_std=0.0,
    state_noise_std=0.0,
    success_steps=1,
    backend="sim",
    robot_url=None,
    cameras=None,
) -> None:
    """Raise ValueError naming the first bad option (the env's arguments, then the backend's)."""
    if obs_mode not in OBS_MODES:
        raise ValueError(f"obs_mode must be one of {OBS_MODES}, got {obs_mode!r}")
    if not _is_int(image_size) or not 16 <= image_size <= 480:
        raise ValueError(f"image_size must be an int in [16, 480], got {image_size!r}")
    for name, value in (
        ("visual_randomization", visual_randomization),
        ("gripper_command_in_proprio", gripper_command_in_proprio),
    ):
        if not isinstance(value, (bool, np.bool_)):
            raise ValueError(f"{name} must be a bool, got {value!r}")
    for name, value in (
        ("image_noise_std", image_noise_std),
        ("proprio_noise_std", proprio_noise_std),
        ("state_noise_std", state_noise_std),
    ):
        if not _is_number(value) or value < 0:
            raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    if max_cycles is not None and (not _is_int(max_cycles) or max_cycles < 1):
        raise ValueError(f"max_cycles must be a positive int, got {max_cycles!r}")
    if not _is_int(success_steps) or success_steps < 1:
        raise ValueError(f"success_steps must be an int >= 1, got {success_steps!r}")
    if (
        not isinstance(render_size, (tuple, list))
        or len(render_size) != 2
        or not all(_is_int(v) and 16 <= v <= 4096 for v in render_size)
    ):
        raise ValueError(f"render_size must be (height, width), ints in [16, 4096], got {render_size!r}")
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise ValueError(f"render_mode must be None or one of {RENDER_MODES}, got {render_mode!r}")
    if not _is_number(shaping_gamma) or not 0.0 < shaping_gamma <= 1.0:
        raise ValueError(f"shaping_gamma must be in (0, 1], got {shaping_gamma!r}")
    if not _is_number(switch_penalty) or switch_penalty > 0:
        raise ValueError(f"switch_penalty must be a finite number <= 0, got {switch_penalty!r}")
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; available backends: {', '.join(BACKENDS)}")
    if backend == "sim" and (robot_url or cameras):
        raise ValueError("robot_url and cameras are options of backend='real' (--backend real)")
    if backend == "real":
        if not robot_url:
            raise ValueError(
                "backend='real' needs robot_url (e.g. http://127.0.0.1:8765 of `python -m envs.real.sim_server`)"
            )
        if visual_randomization:
            raise ValueError("visual_randomization is a sim option; the real backend's visuals are the real ones")
