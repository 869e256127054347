"""RLlib, the second MARL library of the design card (docs/design.md §8): its PPO trains per-agent policies
on `ParallelPettingZooEnv(envs.make(...))` (the `rllib` extra).

RLlib's default models take flat Box observations, not the per-agent Dict spaces, so the smallest
addition is its own connector, `FlattenObservations(multi_agent=True)`, in the env-to-module pipeline:
the env itself stays as it is."""

import gymnasium
import numpy as np
import pytest

import envs

pytest.importorskip("ray.rllib", reason="the rllib extra: pip install 'harc-marl[rllib]'", exc_type=ImportError)

pytestmark = [pytest.mark.ray, pytest.mark.timeout(900)]


def test_rllib_ppo_trains_per_agent_policies_on_the_parallel_env():
    import ray
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.connectors.env_to_module import FlattenObservations
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv
    from ray.tune.registry import register_env

    def make(_config):
        return ParallelPettingZooEnv(envs.make("tennis_ball_pnp_v0", obs_mode="state", max_cycles=40))

    env = make({})
    spaces = env.observation_space.spaces  # RLlib's wrapper: one Dict over the agents
    assert set(spaces) == {"arm", "gripper"} and isinstance(spaces["arm"], gymnasium.spaces.Dict)
    assert set(spaces["arm"].spaces) != set(spaces["gripper"].spaces)  # per-agent Dict spaces of their own
    register_env("harc_tennis_ball_pnp_v0", make)
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:
        config = (
            PPOConfig()
            .environment("harc_tennis_ball_pnp_v0")
            .env_runners(
                num_env_runners=0,
                env_to_module_connector=lambda env, spaces=None, device=None: FlattenObservations(multi_agent=True),
            )
            .multi_agent(policies={"arm", "gripper"}, policy_mapping_fn=lambda agent_id, episode, **kw: agent_id)
            .training(train_batch_size_per_learner=160, minibatch_size=40, num_epochs=1)
            .debugging(seed=0)
        )
        algo = config.build_algo()
        results = [algo.train() for _ in range(2)]
        learners = results[-1]["learners"]
        assert {"arm", "gripper"} <= set(learners)  # one policy per agent, each trained
        for agent in ("arm", "gripper"):
            assert np.isfinite(learners[agent]["total_loss"])
        assert results[-1]["env_runners"]["num_env_steps_sampled_lifetime"] >= 320
        module = algo.get_module("gripper")
        assert module is not None
        algo.stop()
    finally:
        ray.shutdown()
