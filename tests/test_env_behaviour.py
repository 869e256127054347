"""Env semantics: determinism, malformed input, constructor checks, grasp shaping, the expert (DESIGN §2)."""

import numpy as np
import pytest

import envs
from tests.conftest import SMALL

ZERO = {"arm": np.zeros(6, np.float32), "gripper": 1}


def _rollout(env_id, seed, steps, **kw):
    env = envs.make(env_id, **kw)
    rng = np.random.default_rng(123)
    obs, _ = env.reset(seed=seed)
    trace = [obs]
    rewards = []
    for _ in range(steps):
        action = {"arm": rng.uniform(-1, 1, 6).astype(np.float32), "gripper": int(rng.integers(3))}
        obs, rew, term, trunc, _ = env.step(action)
        trace.append(obs)
        rewards.append(rew["arm"])
        if not env.agents:
            break
    state = env.state()
    env.close()
    return trace, rewards, state


@pytest.mark.parametrize(
    "kw", [{"obs_mode": "state"}, {"obs_mode": "pixels", "visual_randomization": True, "image_noise_std": 4.0, **SMALL}]
)
def test_same_seed_same_trajectory(env_id, kw):
    a_obs, a_rew, a_state = _rollout(env_id, 7, 60, **kw)
    b_obs, b_rew, b_state = _rollout(env_id, 7, 60, **kw)
    assert len(a_obs) >= 51
    assert a_rew == b_rew
    np.testing.assert_array_equal(a_state, b_state)
    for oa, ob in zip(a_obs, b_obs, strict=True):
        for agent in oa:
            for key in oa[agent]:
                np.testing.assert_array_equal(oa[agent][key], ob[agent][key])
    c_obs, _, _ = _rollout(env_id, 8, 1, **kw)
    assert not np.array_equal(a_obs[0]["arm"]["proprio"], c_obs[0]["arm"]["proprio"]) or not np.array_equal(
        a_obs[0]["arm"].get("scene_state", 0), c_obs[0]["arm"].get("scene_state", 0)
    )


def test_reset_without_seed_continues_the_stream(env_id):
    env = envs.make(env_id, obs_mode="state")
    first, _ = env.reset(seed=3)
    second, _ = env.reset()
    assert not np.array_equal(first["arm"]["scene_state"], second["arm"]["scene_state"])
    env.close()


MALFORMED = [
    ("not a dict", [np.zeros(6), 1], "dict"),
    ("missing arm", {"gripper": 1}, "arm"),
    ("missing gripper", {"arm": np.zeros(6, np.float32)}, "gripper"),
    ("unknown agent", {"arm": np.zeros(6, np.float32), "gripper": 1, "base": 0}, "unknown"),
    ("arm shape", {"arm": np.zeros(5, np.float32), "gripper": 1}, "shape"),
    ("arm 2-D", {"arm": np.zeros((1, 6), np.float32), "gripper": 1}, "shape"),
    ("arm dtype", {"arm": np.zeros(6, np.int64), "gripper": 1}, "dtype"),
    ("arm strings", {"arm": np.array(["a"] * 6), "gripper": 1}, "dtype"),
    ("arm NaN", {"arm": np.array([0, 0, np.nan, 0, 0, 0], np.float32), "gripper": 1}, "NaN"),
    ("arm inf", {"arm": np.array([0, 0, 0, np.inf, 0, 0], np.float32), "gripper": 1}, "inf"),
    ("gripper range high", {"arm": np.zeros(6, np.float32), "gripper": 3}, "gripper"),
    ("gripper range low", {"arm": np.zeros(6, np.float32), "gripper": -1}, "gripper"),
    ("gripper float", {"arm": np.zeros(6, np.float32), "gripper": 1.0}, "dtype"),
    ("gripper vector", {"arm": np.zeros(6, np.float32), "gripper": np.array([1, 2])}, "scalar"),
    ("gripper None", {"arm": np.zeros(6, np.float32), "gripper": None}, "gripper"),
]


@pytest.mark.parametrize("name,action,match", MALFORMED, ids=[m[0] for m in MALFORMED])
def test_malformed_action_raises_and_env_survives(env_id, name, action, match):
    env = envs.make(env_id, obs_mode="state")
    env.reset(seed=0)
    env.step(ZERO)
    before = env.state().copy()
    cycles = env.num_cycles
    with pytest.raises(ValueError, match=match):
        env.step(action)
    np.testing.assert_array_equal(env.state(), before)  # nothing was simulated
    assert env.num_cycles == cycles
    obs, rew, term, trunc, info = env.step(ZERO)  # still works
    assert env.observation_space("arm").contains(obs["arm"])
    env.close()


def test_arm_action_is_clipped_not_rejected(env_id):
    env = envs.make(env_id, obs_mode="state")
    env.reset(seed=0)
    obs, *_ = env.step({"arm": np.full(6, 5.0, np.float32), "gripper": 1})
    assert np.all(np.isfinite(obs["arm"]["proprio"]))
    env.close()


BAD_KWARGS = [
    ("obs_mode", "rgbd"),
    ("image_size", 0),
    ("image_size", 64.0),
    ("image_size", True),
    ("visual_randomization", "yes"),
    ("image_noise_std", -1.0),
    ("image_noise_std", float("nan")),
    ("max_cycles", 0),
    ("max_cycles", 2.5),
    ("render_mode", "ansi"),
    ("shaping_gamma", 1.5),
    ("switch_penalty", 0.5),
    ("gripper_command_in_proprio", "yes"),
]


@pytest.mark.parametrize("arg,value", BAD_KWARGS, ids=[f"{a}={v}" for a, v in BAD_KWARGS])
def test_invalid_constructor_argument_is_named(arg, value):
    with pytest.raises(ValueError, match=arg):
        envs.make(envs.ENV_IDS[0], **{arg: value})


def test_potential_rises_on_grasp_falls_on_release_and_switch_penalty_only_on_flips(env_id):
    env = envs.make(env_id, obs_mode="state")
    expert = envs.make_expert(env)
    env.reset(seed=0)
    expert.reset()
    # approach with the expert until it commands the first close
    for _ in range(80):
        action = expert.act()
        if int(action["gripper"]) == 2:
            break
        _, _, _, _, info = env.step(action)
        assert info["arm"]["switch_penalty"] == 0.0
    assert int(action["gripper"]) == 2
    hold = {"arm": np.zeros(6, np.float32)}
    _, _, _, _, info = env.step({**hold, "gripper": 2})  # the flip open -> closed
    assert info["arm"]["switch_penalty"] == pytest.approx(env.switch_penalty)
    phis = [info["arm"]["next_potential"]]
    for _ in range(4):
        _, rew, _, _, info = env.step({**hold, "gripper": 2})  # close again: no flip
        assert info["arm"]["switch_penalty"] == 0.0
        phis.append(info["arm"]["next_potential"])
        g = info["arm"]
        assert g["reward_grasp"] == pytest.approx(env.shaping_gamma * g["next_potential"] - g["potential"])
        assert rew["arm"] == pytest.approx(g["reward_task"] + g["reward_grasp"])
    assert phis[-1] == 1.0 and phis[0] < phis[-1]
    _, _, _, _, info = env.step({**hold, "gripper": 1})  # stay: no flip
    assert info["arm"]["switch_penalty"] == 0.0
    _, _, _, _, info = env.step({**hold, "gripper": 0})  # the flip closed -> open
    assert info["arm"]["switch_penalty"] == pytest.approx(env.switch_penalty)
    for _ in range(6):  # compliant fingers spring back once the tendon force has ramped down
        _, _, _, _, info = env.step({**hold, "gripper": 0})
        assert info["arm"]["switch_penalty"] == 0.0
    assert info["arm"]["next_potential"] == 0.0
    env.close()


def test_empty_close_potential_follows_the_sensed_quantity(env_id):
    """Force-sensing grippers: closing on nothing gives no potential. Closure-based ones (DESIGN §2.3:
    no force in proprio) read the closure, which is full when the fingers close on nothing."""
    env = envs.make(env_id, obs_mode="state")
    env.reset(seed=0)
    for _ in range(8):
        _, _, _, _, info = env.step({"arm": np.zeros(6, np.float32), "gripper": 2})
    assert env.robot.gripper_opening() < 0.05
    if env.robot.gripper.force_sensor is not None:
        assert info["arm"]["next_potential"] < 0.05
        assert env.observation_space("arm")["proprio"].shape == (17,)  # force is the last entry
    else:
        assert info["arm"]["next_potential"] == 1.0
        assert env.observation_space("arm")["proprio"].shape == (16,)  # no force entry
    env.close()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_expert_succeeds(env_id, seed):
    env = envs.make(env_id, obs_mode="state")
    expert = envs.make_expert(env)
    env.reset(seed=seed)
    expert.reset()
    ret, info = 0.0, None
    while env.agents:
        _, rew, term, _, info = env.step(expert.act())
        ret += rew["arm"]
    assert info["arm"]["is_success"] == 1.0 and term["arm"]
    assert info["arm"]["reward_task"] == 1.0
    env.close()


def test_target_clipped_to_workspace(env_id):
    env = envs.make(env_id, obs_mode="state")
    env.reset(seed=0)
    for _ in range(40):
        env.step({"arm": np.array([0, 0, -1, 0, 0, 0], np.float32), "gripper": 1})
    assert env.robot.tcp_pos[2] >= env.task.config.workspace_low[2] - 0.005
    for _ in range(40):
        env.step({"arm": np.array([1, 0, 1, 0, 0, 0], np.float32), "gripper": 1})
    hi = np.array(env.task.config.workspace_high)
    assert np.all(env.robot.tcp_pos <= hi + 0.005)
    env.close()


def test_render_rgb_array_is_third_person(env_id):
    env = envs.make(env_id, obs_mode="state", render_mode="rgb_array", render_size=(120, 160))
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8 and frame.std() > 5
    env.close()


def test_render_pictures_script_makes_one_strip_per_task(tmp_path):
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("render_pictures", Path("scripts/render_pictures.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    strip = mod.picture("tennis_ball_pnp_v0", steps=2, size=96)
    n_views = 1 + len(envs.make("tennis_ball_pnp_v0", obs_mode="state").task.config.scene_cameras) + 1
    assert strip.shape == (96, 320 + 96 * (n_views - 1), 3) and strip.dtype == np.uint8  # render view 320 wide


def test_gripper_command_in_proprio_is_opt_in_and_tracks_the_command(env_id):
    plain = envs.make(env_id, obs_mode="state")
    env = envs.make(env_id, obs_mode="state", gripper_command_in_proprio=True)
    n = plain.observation_space("arm")["proprio"].shape[0]
    assert env.observation_space("gripper")["proprio"].shape == (n + 1,)
    obs, _ = env.reset(seed=0)
    reference, _ = plain.reset(seed=0)
    np.testing.assert_array_equal(obs["gripper"]["proprio"][:n], reference["gripper"]["proprio"])
    assert obs["gripper"]["proprio"][-1] == 0.0
    for command, expected in ((2, 1.0), (1, 1.0), (0, 0.0), (1, 0.0)):
        obs, *_ = env.step({"arm": np.zeros(6, np.float32), "gripper": command})
        assert obs["arm"]["proprio"][-1] == expected == obs["gripper"]["proprio"][-1]
    env.close()
    plain.close()
