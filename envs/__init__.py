"""harc-marl environments: every task as a PettingZoo parallel env with agents "arm" and "gripper" (DESIGN §2).

`envs.make(env_id, **kwargs)` builds a registered task; `envs.make_expert(env)` its scripted expert;
`envs.check_options(**kwargs)` applies the env's option rules without building one.
"""

from __future__ import annotations

import os
import sys

if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
    os.environ.setdefault("MUJOCO_GL", "egl")  # headless Linux: offscreen EGL unless the user chose a backend

from envs.options import check_options  # noqa: E402
from envs.registry import ENV_IDS, make, make_aec, make_expert, make_gymnasium  # noqa: E402

__all__ = ["ENV_IDS", "check_options", "make", "make_aec", "make_expert", "make_gymnasium"]
