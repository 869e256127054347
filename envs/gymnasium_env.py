"""A Gymnasium view of a task for single-agent libraries: both agents' observations and actions as one
`Dict`, the team reward, the arm's termination, truncation and info (DESIGN §2.2, §2.3).

    env = envs.make_gymnasium("tennis_ball_pnp_v0", obs_mode="state")
    env = gymnasium.make("harc/tennis_ball_pnp_v0", obs_mode="state")   # the same, registered
"""

from __future__ import annotations

import gymnasium
from gymnasium import spaces

from envs.pettingzoo_env import HarcParallelEnv


class JointGymnasiumEnv(gymnasium.Env):
    """`HarcParallelEnv` as one Gymnasium env: observation {"arm": ..., "gripper": ...}, action
    {"arm": Box(6), "gripper": Discrete(3)}; execution is no longer decentralized in this view."""

    def __init__(self, env: HarcParallelEnv):
        self.env = env
        agents = env.possible_agents
        self.observation_space = spaces.Dict({a: env.observation_space(a) for a in agents})
        self.action_space = spaces.Dict({a: env.action_space(a) for a in agents})
        self.metadata = dict(env.metadata)
        self.render_mode = env.render_mode

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        obs, infos = self.env.reset(seed=seed, options=options)
        return obs, infos["arm"]

    def step(self, action):
        obs, rewards, terms, truncs, infos = self.env.step(action)
        return obs, float(rewards["arm"]), bool(terms["arm"]), bool(truncs["arm"]), infos["arm"]

    def render(self):
        return self.env.render()

    def close(self) -> None:
        self.env.close()
