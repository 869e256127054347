"""`python -m trainers.export_lerobot RUN_OR_DEMOS --out DIR`: a run's data as a LeRobot dataset (v3.0).

From a demo file: its demonstrations. From a run folder: its demonstrations, its training episodes as
the latest checkpoint's policy buffer holds them (every step flagged `complementary_info.is_intervention`
where the operator acted; the buffer is a FIFO of the newest --buffer-capacity transitions), and with
`--eval-episodes N` N evaluation episodes of its checkpoint's policy (no interventions; arm sampled,
gripper greedy, as the trainer evaluates). Layout, names and the gripper's command mapping:
docs/design.md §3.5 and `harc_marl/data/lerobot.py`. `--demos DIR` of the trainers reads such a folder.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import torch

from harc_marl.cli import HelpFormatter, Parser
from harc_marl.config import RunConfig
from harc_marl.data.demos import read_episodes
from harc_marl.data.lerobot import Episode, write_dataset
from harc_marl.data.replay import FIELDS, ReplayBuffer
from harc_marl.runtime.loop import joint_obs, transition_fields
from harc_marl.runtime.rollout import run_episode
from harc_marl.runtime.trainer import CKPT, load_run
from trainers.common import env_kwargs, make_env

FPS = 10  # every task steps at 10 Hz (docs/design.md §2.2)


def latest_policy_buffer(run: Path) -> Path | None:
    files = sorted(run.glob("policy_buffer_*.npz"))
    return files[-1] if files else None


def training_episodes(buffer: ReplayBuffer) -> list[Episode]:
    """The episodes a policy buffer holds (the oldest may begin mid-way: the buffer is a FIFO)."""
    return [Episode(frames, fields, "training") for frames, fields in buffer.episodes()]


def record_episode(env, act, seed: int, source: str) -> Episode:
    """One episode of `act(obs, info)` in `env`, every observation and executed step kept."""
    frames: list[dict] = []
    steps: list[dict] = []

    def record(obs, action, rewards, terminated, truncated, info):
        frames.append(joint_obs(obs))
        steps.append(transition_fields(action, info, terminated, truncated, intervened=False))

    run_episode(env, act, seed, on_reset=lambda obs, info: frames.append(joint_obs(obs)), on_step=record)
    return Episode(
        {k: np.stack([f[k] for f in frames]) for k in frames[0]},
        {k: np.asarray([s[k] for s in steps], FIELDS[k][0]) for k in FIELDS},
        source,
    )


def evaluation_episodes(run: Path, cfg: RunConfig, n: int, seed: int) -> list[Episode]:
    """`n` episodes of the run's checkpoint policy (no interventions; arm sampled, gripper greedy)."""
    policy = load_run(run).policy
    policy.seed(seed)
    env = make_env(cfg, for_eval=True)

    def act(obs, info):
        a_c, a_d = policy.act(obs["arm"], obs["gripper"], greedy_gripper=True)
        return {"arm": a_c, "gripper": a_d}

    episodes = [record_episode(env, act, seed + i, "evaluation") for i in range(n)]
    env.close()
    return episodes


def main(argv=None) -> Path:
    p = Parser(prog="python -m trainers.export_lerobot", description=__doc__, formatter_class=HelpFormatter)
    p.add_argument("source", help="a run folder (config.json) or a harc-demos file")
    p.add_argument("--out", required=True, help="the new dataset folder")
    p.add_argument("--no-training", action="store_true", help="leave out a run's training episodes")
    p.add_argument("--eval-episodes", type=int, default=0, help="evaluation episodes of a run's checkpoint")
    p.add_argument("--seed", type=int, default=30_000, help="first evaluation episode seed")
    args = p.parse_args(argv)
    source = Path(args.source)
    if args.eval_episodes < 0:
        p.error(f"--eval-episodes must be >= 0, got {args.eval_episodes}")
    if Path(args.out).exists():
        p.error(f"--out {args.out} exists: the export writes a new folder")
    torch.set_num_threads(1)
    if source.is_dir() and (source / "config.json").is_file():
        cfg = RunConfig.from_dict(json.loads((source / "config.json").read_text()))
        demo_file = Path(cfg.train.demos) if cfg.train.demos else source / "demos.npz"
        header, episodes = read_episodes(demo_file) if demo_file.exists() else ({}, [])
        obs_spec = {k: (tuple(s), np.dtype(d)) for k, (s, d) in (header.get("obs_spec") or {}).items()}
        path = latest_policy_buffer(source)
        if path is not None:  # the shapes the run stored (no env is built: a real robot stays untouched)
            buffer = ReplayBuffer.load(path)
            obs_spec = buffer.obs_spec
            if not args.no_training:
                episodes += training_episodes(buffer)
        if args.eval_episodes:
            if not (source / CKPT).exists():
                p.error(f"--eval-episodes needs {source / CKPT}")
            episodes += evaluation_episodes(source, cfg, args.eval_episodes, args.seed)
        if not obs_spec:
            p.error(f"{source}: neither demos nor a policy buffer to take the observation layout from")
        env_id, options = cfg.train.env, env_kwargs(cfg)
    elif source.is_file():
        try:
            header, episodes = read_episodes(source)
        except ValueError as err:
            p.error(str(err))
        obs_spec = {k: (tuple(s), np.dtype(d)) for k, (s, d) in header["obs_spec"].items()}
        env_id, options = header["env_id"], header["env_options"]
    else:
        p.error(f"{source} is neither a run folder (with config.json) nor a demo file")
    robot = f"harc-{options.get('backend', 'sim')}"  # LeRobot's robot_type: the sim or a real arm's server
    out = write_dataset(args.out, episodes, obs_spec, FPS, env_id, options, robot_type=robot)
    counts = {s: sum(e.source == s for e in episodes) for s in ("demonstration", "training", "evaluation")}
    frames = sum(len(e) for e in episodes)
    print(f"wrote {len(episodes)} episodes ({frames} frames; {counts}) -> {out}", file=sys.stderr)
    return out


if __name__ == "__main__":
    main()
