"""TorchRL interop: `PettingZooWrapper` on every task passes `check_env_specs` and rolls out (DESIGN §7)."""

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
