"""Interop: TorchRL `PettingZooWrapper` on every task (`check_env_specs`, rollouts; DESIGN §7) and SuperSuit."""

import warnings

import pytest

import envs
from tests.conftest import SMALL

torchrl_envs = pytest.importorskip("torchrl.envs")


@pytest.mark.parametrize("obs_mode", ["state", "pixels"])
def test_torchrl_wrapper(env_id, obs_mode):
    from torchrl.envs import PettingZooWrapper
    from torchrl.envs.utils import check_env_specs

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = PettingZooWrapper(
            envs.make(env_id, obs_mode=obs_mode, max_cycles=20, **SMALL), return_state=True, use_mask=True
        )
    assert set(env.group_map) == {"arm", "gripper"}
    check_env_specs(env, seed=0)
    rollout = env.rollout(10)
    assert rollout.batch_size[0] == 10
    assert ("arm", "observation", "proprio") in rollout.keys(include_nested=True)
    assert ("gripper", "observation", "wrist" if obs_mode == "pixels" else "wrist_state") in rollout.keys(
        include_nested=True
    )
    env.close()


def test_supersuit_wraps_the_parallel_env():
    """SuperSuit (Farama's PettingZoo wrappers) on the parallel env: frame skipping reads `np_random`."""
    import numpy as np
    import supersuit

    env = envs.make("tennis_ball_pnp_v0", obs_mode="state")
    skipped = supersuit.frame_skip_v0(env, 2)
    obs, _ = skipped.reset(seed=0)
    assert set(obs) == {"arm", "gripper"}
    for _ in range(5):
        obs, rewards, _, _, _ = skipped.step({"arm": np.zeros(6, np.float32), "gripper": np.int64(1)})
    assert env.num_cycles == 10 and set(rewards) == {"arm", "gripper"}
    env.close()
