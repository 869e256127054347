"""PettingZoo's own test utilities on every task, both observation modes (DESIGN §2.2, §7)."""

import importlib
from functools import partial
from types import SimpleNamespace

import numpy as np
import pettingzoo
import pytest
from pettingzoo.test import api_test, max_cycles_test, parallel_api_test, render_test, state_test
from pettingzoo.utils import parallel_to_aec

import envs
from tests.conftest import SMALL


def test_parallel_api(env_id, obs_mode):
    env = envs.make(env_id, obs_mode=obs_mode, **SMALL)
    parallel_api_test(env, num_cycles=30)
    env.close()


def test_aec_api(env_id, obs_mode):
    env = parallel_to_aec(envs.make(env_id, obs_mode=obs_mode, **SMALL))
    api_test(env, num_cycles=15)
    env.close()


def test_state(env_id):
    module = importlib.import_module(f"envs.{env_id}")
    state_test(module.env(obs_mode="pixels", **SMALL), module.parallel_env(obs_mode="pixels", **SMALL), num_cycles=10)


def test_render(env_id):
    module = importlib.import_module(f"envs.{env_id}")
    render_test(partial(module.env, obs_mode="state", render_size=(96, 128)))


def test_max_cycles(env_id):
    module = importlib.import_module(f"envs.{env_id}")
    small = SimpleNamespace(
        parallel_env=partial(module.parallel_env, obs_mode="state"), env=partial(module.env, obs_mode="state")
    )
    max_cycles_test(small)


def test_module_exports_and_registry(env_id):
    module = importlib.import_module(f"envs.{env_id}")
    assert callable(module.parallel_env) and callable(module.env)
    raw = module.raw_env(obs_mode="state")
    assert raw.possible_agents == ["arm", "gripper"]
    raw.close()
    par = pettingzoo.make("parallel", f"harc/{env_id}", obs_mode="state")
    assert par.metadata["name"] == env_id
    par.close()


def test_unknown_env_id_lists_known_ids():
    with pytest.raises(ValueError) as err:
        envs.make("no_such_task_v0")
    for env_id in envs.ENV_IDS:
        assert env_id in str(err.value)


def test_unknown_backend():
    with pytest.raises(ValueError, match="backend"):
        envs.make(envs.ENV_IDS[0], backend="warp")


def test_observation_split_and_spaces(env_id):
    env = envs.make(env_id, obs_mode="pixels", **SMALL)
    obs, infos = env.reset(seed=0)
    scene_cams = env.scene_camera_keys
    assert scene_cams and "wrist" not in scene_cams
    assert set(obs["gripper"]) == {"wrist", "proprio"}
    assert set(obs["arm"]) == {*scene_cams, "wrist", "proprio"}
    for agent in env.possible_agents:
        assert env.observation_space(agent) is env.observation_space(agent)
        assert env.observation_space(agent).contains(obs[agent])
        assert obs[agent]["wrist"].shape == (32, 32, 3) and obs[agent]["wrist"].dtype == np.uint8
    np.testing.assert_array_equal(obs["arm"]["wrist"], obs["gripper"]["wrist"])
    n_proprio = 18 if env.task.config.gripper_force_in_proprio else 17  # + the commanded gripper state
    assert obs["arm"]["proprio"].shape == (n_proprio,)
    env.close()

    env = envs.make(env_id, obs_mode="state")
    obs, _ = env.reset(seed=0)
    assert set(obs["gripper"]) == {"wrist_state", "proprio"}
    assert set(obs["arm"]) == {"scene_state", "wrist_state", "proprio"}
    for agent in env.possible_agents:
        assert env.observation_space(agent).contains(obs[agent])
    assert env.action_space("arm").shape == (6,) and env.action_space("gripper").n == 3
    env.close()


def test_infos_numeric_from_reset(env_id):
    env = envs.make(env_id, obs_mode="state")
    _, infos = env.reset(seed=1)
    keys = {"reward_task", "reward_grasp", "potential", "next_potential", "switch_penalty", "is_success"}
    for agent in env.possible_agents:
        assert keys <= set(infos[agent])
        assert all(isinstance(v, float) for v in infos[agent].values())
    _, _, _, _, infos = env.step({"arm": np.zeros(6, np.float32), "gripper": 1})
    assert keys <= set(infos["arm"])
    env.close()


def test_agents_removed_at_episode_end(env_id):
    env = envs.make(env_id, obs_mode="state", max_cycles=3)
    env.reset(seed=0)
    for _ in range(3):
        assert env.agents == ["arm", "gripper"]
        _, _, term, trunc, _ = env.step({"arm": np.zeros(6, np.float32), "gripper": 1})
    assert all(trunc.values()) and not any(term.values())
    assert env.agents == []
    with pytest.raises(ValueError, match="reset"):
        env.step({"arm": np.zeros(6, np.float32), "gripper": 1})
    env.close()


def test_api_edges_are_clear_errors(env_id):
    """Bad seeds, unknown agents and a step before any reset name the problem (issue #12)."""
    env = envs.make(env_id, obs_mode="state")
    with pytest.raises(ValueError, match="step\\(\\) called before reset\\(\\)"):
        env.step({"arm": np.zeros(6, np.float32), "gripper": 1})
    for seed in (-1, 1.5, "3", True):
        with pytest.raises(ValueError, match="seed must be None or an int >= 0"):
            env.reset(seed=seed)
    for method in (env.observation_space, env.action_space):
        with pytest.raises(ValueError, match="unknown agent 'leg'; the agents are \\['arm', 'gripper'\\]"):
            method("leg")
    env.reset(seed=np.int64(3))
    first = env.np_random.integers(1 << 30)
    env.reset(seed=3)
    assert env.np_random.integers(1 << 30) == first  # the env's seeded stream, as Gymnasium / SuperSuit read it
    env.close()


def test_gymnasium_view_passes_the_env_checker_and_is_registered():
    import warnings

    import gymnasium
    from gymnasium.utils.env_checker import check_env

    env = envs.make_gymnasium("tennis_ball_pnp_v0", obs_mode="state")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # unbounded float boxes: a warning, not an error
        check_env(env, skip_render_check=True)
    assert set(env.observation_space.spaces) == {"arm", "gripper"}
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs) and "is_success" in info
    expert = envs.make_expert(env)  # the expert drives the view too
    expert.reset()
    done = False
    while not done:
        obs, reward, terminated, truncated, info = env.step(expert.act())
        done = terminated or truncated
    assert terminated and info["is_success"] == 1.0
    env.close()
    made = gymnasium.make("harc/block_relocation_v0", obs_mode="state")
    obs, _ = made.reset(seed=1)
    assert set(obs) == {"arm", "gripper"}
    made.close()
