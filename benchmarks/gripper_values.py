"""What a trained run's critic says about the gripper at the two moments that decide a pick and place.

    python benchmarks/gripper_values.py --run runs/compare/tennis_ball_pnp_v0/harc/s0 [--episodes 10]

The scripted expert drives the env; at its first `close` (fingers around the object) and at its
`open` over the target (the release that gives success) the run's networks are queried:
HARC-type critics give Q_task(s, a_c, d) and Q_grasp(s, a_c, d) for d = open / stay / close (ensemble
mean; a_c = the arm actor's mean action, the values the gripper actor is trained on, and `*_expert_arm`
with a_c = the expert's arm action), and the gripper's policy p(d); HIL-SERL gives its grasp DQN's
Q_g(s, d). The "advantage" printed is value(expert's d) - value(stay): where it is negative the
gripper prefers to stay instead of grasping or releasing (DESIGN §3.2-3.3, §4).

`--outcomes N` also runs N evaluation episodes of the run's own policy (arm sampled, gripper greedy,
no interventions) and counts how each ended, as the trainer's evaluations do (`runtime/outcomes.py`:
success, never closed, closed without a grasp, held to the end, opened off the goal, slipped, let go
over the goal; results committed before 2026-12-18 used four older names: held over the target not
released, grasped not at the target, never grasped), with the mean of the task's progress measure at
the episodes' ends and at their best (DESIGN §2.4; in `block_relocation_v0` each cube in the container
counts 1).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F  # noqa: N812

import envs
from envs.interfaces import CLOSE, OPEN, STAY
from harc_marl.agents import AgentCore
from harc_marl.cli import HelpFormatter
from harc_marl.config import RunConfig
from harc_marl.runtime.outcomes import FAILURES, EpisodeTrace
from harc_marl.runtime.rollout import run_episode
from harc_marl.runtime.trainer import load_run
from trainers.common import make_env


def load_core(run_dir: Path) -> tuple[AgentCore, RunConfig]:
    run = load_run(run_dir)
    run.core.eval()
    return run.core, run.cfg


@torch.no_grad()
def query(core: AgentCore, obs: dict, a_c: np.ndarray, phi: float) -> dict:
    """Per-head critic values for the three gripper actions, and the gripper's own preference; `phi` is
    the grasp potential Phi(s) of `obs` (a residual grasp head's values include its -Phi(s) term)."""
    spec, method = core.spec, core.method
    joint = {**obs["arm"], **obs["gripper"]}
    batch = {k: torch.as_tensor(np.asarray(joint[k])[None]) for k in spec.all_keys}
    feats = core.encode(batch)
    z = core.cat(feats, spec.all_keys)
    out = {}
    if method.gripper_is_critic:  # HIL-SERL: the grasp DQN's values on the joint observation
        out["Q_g"] = core.gripper(core.cat(feats, method.gripper_input_keys(spec)))[0].numpy()
        return out
    critics = core.critics
    if "critic" in critics:  # HARC, harc_no_hra, harc_layernorm: one critic on (s, a_c), 3 outputs
        own, _ = core.arm_actor.sample(core.cat(feats, spec.arm_keys), deterministic=True)
        for suffix, arm in (("", own), ("_expert_arm", torch.as_tensor(a_c[None]))):
            q = method.q_values(core, critics["critic"], z, arm, torch.tensor([phi])).mean(dim=1)[:, 0]  # (H, 3)
            for i, head in enumerate(method.heads):
                out[f"Q_{head}{suffix}"] = q[i].numpy()
    else:  # HARC's default per-agent critics: the gripper's own critic Q_d(s, d), blind to the arm's action
        q = critics["gripper"](z, z.new_zeros(1, 0)).mean(dim=1)[:, 0]  # (H, 3)
        for i, head in enumerate(method.heads):
            out[f"Q_{head}"] = q[i].numpy()
    logits = core.gripper(core.cat(feats, method.gripper_input_keys(spec)))
    out["p_gripper"] = F.softmax(logits, dim=-1)[0].numpy()
    return out


def moments(env, expert, seed: int):
    """Yield (name, obs, expert action, Phi(s)) at the expert's first close and at its release over the target."""
    obs, infos = env.reset(seed=seed)
    expert.reset()
    seen = set()
    while env.agents:
        action = expert.act()
        d = int(action["gripper"])
        if d == CLOSE and "grasp" not in seen and not env.gripper_closed:
            seen.add("grasp")
            yield "grasp", obs, action, float(infos["arm"]["next_potential"])  # Phi of obs
        if d == OPEN and "release" not in seen and env.gripper_closed and env.task.is_grasped():
            seen.add("release")
            yield "release", obs, action, float(infos["arm"]["next_potential"])
        obs, _, _, _, infos = env.step(action)


def outcomes(run_dir: Path, cfg: RunConfig, episodes: int, seed: int) -> tuple[dict, dict]:
    """How the policy's own evaluation episodes end, named as the trainer's evaluations name them
    (`harc_marl/runtime/outcomes.py`: success, or how it failed), and the mean progress at their ends and
    at their best."""
    from trainers.evaluate import load_policy

    policy, _ = load_policy(run_dir)
    policy.seed(seed)
    env = make_env(cfg)
    counts = dict.fromkeys(("success", *FAILURES), 0)
    final, best = [], []
    trace, top = EpisodeTrace(), [-np.inf]

    def act(obs, info):
        a_c, a_d = policy.act(obs["arm"], obs["gripper"], greedy_gripper=True)
        return {"arm": a_c, "gripper": np.int64(a_d)}

    def start(obs, info):
        trace.start(info)
        top[0] = float(info["progress"])

    def watch(obs, action, rewards, terminated, truncated, info):
        trace.step(action["gripper"], info)
        top[0] = max(top[0], float(info["progress"]))

    for ep in range(episodes):
        info, _ = run_episode(env, act, seed + ep, on_reset=start, on_step=watch)
        success = info["is_success"] > 0.5
        counts["success" if success else trace.failure(success)] += 1
        final.append(float(info["progress"]))
        best.append(top[0])
    env.close()
    return counts, {"final_mean": round(float(np.mean(final)), 4), "best_mean": round(float(np.mean(best)), 4)}


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=HelpFormatter)
    p.add_argument("--run", required=True, help="run directory holding checkpoint.pt")
    p.add_argument("--episodes", type=int, default=10, help="expert episodes whose grasp states are probed")
    p.add_argument("--seed", type=int, default=30_000, help="first episode seed")
    p.add_argument("--outcomes", type=int, default=0, help="also classify this many policy episodes")
    args = p.parse_args(argv)
    core, cfg = load_core(Path(args.run))
    env = make_env(cfg)
    expert = envs.make_expert(env)
    rows: dict[str, list[dict]] = {"grasp": [], "release": []}
    for ep in range(args.episodes):
        for name, obs, action, phi in moments(env, expert, args.seed + ep):
            values = query(core, obs, np.asarray(action["arm"], np.float32), phi)
            rows[name].append({**values, "d": int(action["gripper"])})
    env.close()
    result = {"run": str(args.run), "method": cfg.agent.method}
    for name, items in rows.items():
        if not items:
            continue
        d = items[0]["d"]
        summary = {}
        for key in items[0]:
            if key == "d":
                continue
            values = np.stack([it[key] for it in items])  # (N, 3)
            summary[key] = values.mean(0).round(4).tolist()
            if key.startswith("Q_"):
                summary[f"advantage_{key}"] = float((values[:, d] - values[:, STAY]).mean().round(4))
        result[name] = {"expert_action": ["open", "stay", "close"][d], "n": len(items), **summary}
    if args.outcomes:
        result["outcomes"], result["progress"] = outcomes(Path(args.run), cfg, args.outcomes, args.seed + 1000)
    print(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
