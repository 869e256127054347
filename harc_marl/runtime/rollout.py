"""One episode of a two-agent env, however the actions are chosen: the loop the trainer's evaluation,
demo recording and the benchmarks share (DESIGN §2.2, §5). Env-agnostic: any PettingZoo parallel env
with agents "arm" and "gripper"."""

from __future__ import annotations

from collections.abc import Callable


def run_episode(
    env,
    act: Callable[[dict, dict], dict],
    seed: int | None = None,
    on_reset: Callable[[dict, dict], None] | None = None,
    on_step: Callable[[dict, dict, dict, bool, bool, dict], None] | None = None,
) -> tuple[dict, int]:
    """Reset (with `seed`) and step until the episode ends; returns the arm's last info and the step count.

    `act(obs, info)` gives the joint action from the latest observations and arm info; `on_reset(obs,
    info)` runs after the reset, `on_step(obs, action, rewards, terminated, truncated, info)` after each
    step (terminated / truncated of the arm)."""
    obs, infos = env.reset(seed=seed)
    info = infos["arm"]
    if on_reset is not None:
        on_reset(obs, info)
    steps = 0
    while env.agents:
        action = act(obs, info)
        obs, rewards, terms, truncs, infos = env.step(action)
        info = infos["arm"]
        steps += 1
        if on_step is not None:
            on_step(obs, action, rewards, bool(terms["arm"]), bool(truncs["arm"]), info)
    return info, steps
