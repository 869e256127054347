"""Render one frame per task (third-person, scene camera(s) and wrist view) into docs/<env_id>.png.

.venv/bin/python scripts/render_pictures.py [--steps 14] [--out docs]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

import envs
from harc_marl.cli import HelpFormatter


def picture(env_id: str, steps: int, size: int = 240) -> np.ndarray:
    env = envs.make(env_id, obs_mode="pixels", image_size=128, render_mode="rgb_array", render_size=(size, 320))
    obs, _ = env.reset(seed=0)
    expert = envs.make_expert(env)
    expert.reset()
    for _ in range(steps):
        obs, *_ = env.step(expert.act())
    views = [env.render()]
    for key in (*env.scene_camera_keys, "wrist"):
        views.append(cv2.resize(obs["arm"][key], (size, size), interpolation=cv2.INTER_NEAREST))
    env.close()
    return np.hstack(views)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=HelpFormatter)
    p.add_argument("--env", nargs="*", default=list(envs.ENV_IDS), help="env ids")
    p.add_argument("--steps", type=int, default=14, help="expert steps before the frame is taken")
    p.add_argument("--out", default="docs", help="folder for the PNGs")
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for env_id in args.env:
        path = out / f"{env_id}.png"
        cv2.imwrite(str(path), picture(env_id, args.steps)[:, :, ::-1])
        print(path)


if __name__ == "__main__":
    main()
