"""What `--eval-video` costs: seconds per evaluation episode without and with its video, side by side.

    python benchmarks/eval_video_cost.py [--env tennis_ball_pnp_v0] [--episodes 3] [--obs state]

The scripted expert plays (the cost of the policy is the same either way); "with video" adds the
third-person render (240 x 320) and the 240 px wrist camera every step, the mp4 and the TensorBoard GIF
(docs/design.md §5). Episodes alternate between the two, so load on the machine hits both alike.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import envs  # noqa: E402
from harc_marl.cli import HelpFormatter, Parser  # noqa: E402
from harc_marl.runtime.rollout import run_episode  # noqa: E402
from harc_marl.runtime.video import EpisodeFrames, gif_bytes, write_mp4  # noqa: E402
from trainers.common import VIDEO_RENDER_SIZE  # noqa: E402


def episode(env, expert, seed: int, out: Path | None) -> tuple[float, int]:
    """One expert episode, recorded to `out` when given: (seconds, steps)."""
    start = time.perf_counter()
    frames = EpisodeFrames(env) if out is not None else None

    def act(obs, info):
        return expert.act()

    def on_reset(obs, info):
        expert.reset()
        if frames is not None:
            frames.capture()

    def on_step(*_):
        if frames is not None:
            frames.capture()

    _, steps = run_episode(env, act, seed=seed, on_reset=on_reset, on_step=on_step)
    if frames is not None:
        frames.close()
        write_mp4(out, frames.frames, env.robot.control_hz)
        gif_bytes(frames.frames, env.robot.control_hz)
    return time.perf_counter() - start, steps


def main(argv=None) -> dict:
    p = Parser(description=__doc__, formatter_class=HelpFormatter)
    p.add_argument("--env", default="tennis_ball_pnp_v0", choices=envs.ENV_IDS, help="task")
    p.add_argument("--episodes", type=int, default=3, help="episodes of each kind")
    p.add_argument("--obs", default="state", choices=["state", "pixels"], help="observation mode")
    args = p.parse_args(argv)
    env = envs.make(args.env, obs_mode=args.obs, image_size=64, render_mode="rgb_array", render_size=VIDEO_RENDER_SIZE)
    expert = envs.make_expert(env)
    plain, video = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.episodes):
            plain.append(episode(env, expert, 100 + i, None))
            video.append(episode(env, expert, 100 + i, Path(tmp) / f"ep{i}.mp4"))
    env.close()
    per_step = {k: sum(s for s, _ in v) / sum(n for _, n in v) for k, v in (("plain", plain), ("video", video))}
    per_episode = {k: sum(s for s, _ in v) / len(v) for k, v in (("plain", plain), ("video", video))}
    print(f"{args.env} ({args.obs}), {args.episodes} expert episodes each, alternating")
    print(f"{'':10s} {'s/episode':>10s} {'ms/step':>9s}")
    for k in ("plain", "video"):
        print(f"{k:10s} {per_episode[k]:10.2f} {1000 * per_step[k]:9.2f}")
    print(f"video costs {per_step['video'] / per_step['plain']:.1f}x the plain episode")
    return {"per_step": per_step, "per_episode": per_episode}


if __name__ == "__main__":
    main()
