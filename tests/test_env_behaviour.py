"""Env semantics: determinism, malformed input, constructor checks, grasp shaping, the expert (DESIGN §2)."""

import numpy as np
import pytest

import envs
from harc_marl.cli import load_script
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


def test_empty_closure_has_no_potential(env_id):
    """An empty, fully closed gripper is outside every object's band (DESIGN §2.3), whatever it senses."""
    env = envs.make(env_id, obs_mode="state")
    env.reset(seed=0)
    for _ in range(8):
        _, _, _, _, info = env.step({"arm": np.zeros(6, np.float32), "gripper": 2})
    assert env.robot.gripper_opening() < 0.05
    assert info["arm"]["next_potential"] == 0.0
    assert env.task.grasp_potential(needs_contact=False) == 0.0
    n = 18 if env.robot.gripper.force_sensor is not None else 17  # force entry only where it is sensed
    assert env.observation_space("arm")["proprio"].shape == (n,)
    env.close()


def test_potential_needs_the_opening_band_and_two_fingers(env_id):
    """Phi counts a reading only inside an object's opening band and, in sim, with both fingers on it."""
    env = envs.make(env_id, obs_mode="state")
    env.reset(seed=0)
    task, robot = env.task, env.robot
    band = task.config.grasp_bands[0]
    x_full = band.bounds[1] + 0.01
    x_of = (
        (lambda: x_full) if robot.gripper.force_sensor else (lambda: robot.gripper.width_open - robot.gripper_width())
    )
    inside = 0.5 * sum(band.opening)
    fake = {"opening": inside, "contacts": 2}
    robot.gripper_opening = lambda: fake["opening"]
    robot.gripper_force = lambda: x_full
    robot.gripper_width = lambda: robot.gripper.width_open * fake["opening"]
    robot.contacts_with_fingers = lambda body: fake["contacts"]
    expected = float(np.clip((x_of() - band.bounds[0]) / (band.bounds[1] - band.bounds[0]), 0, 1))
    assert task.grasp_potential() == pytest.approx(expected) and expected > 0.5
    fake["contacts"] = 1  # one finger pushing the object
    assert task.grasp_potential() == 0.0
    assert task.grasp_potential(needs_contact=False) == pytest.approx(expected)
    fake["contacts"] = 2
    for outside in (band.opening[0] - 0.02, band.opening[1] + 0.02):  # past the band: pressed open, or empty
        fake["opening"] = outside
        others = [b for b in task.config.grasp_bands if b.opening[0] <= outside <= b.opening[1]]
        if not others:
            assert task.grasp_potential() == 0.0
    env.close()


def test_every_task_has_one_grasp_band_per_object(env_id):
    import dataclasses

    env = envs.make(env_id, obs_mode="state")
    task = env.task
    assert len(task.config.grasp_bands) == len(task.object_ids)
    for band in task.config.grasp_bands:
        assert 0.0 < band.opening[0] < band.opening[1] < 1.0 and band.bounds[0] < band.bounds[1]
    bad = dataclasses.replace(task.config, grasp_bands=task.config.grasp_bands[:-1] or ())
    with pytest.raises(ValueError, match="one GraspBand per object"):
        envs.registry.HarcParallelEnv(type(task)(bad), obs_mode="state")
    env.close()


def test_expert_grasp_gives_full_potential_and_fakes_none(env_id):
    """benchmarks/grasp_potential.py on one seed: every expert grasp >= 0.9, every fake case <= 0.1."""
    bench = load_script("benchmarks/grasp_potential.py")
    env = envs.make(env_id, obs_mode="state")
    real = bench.expert_grasps(env, seed=3)
    assert len(real) == len(env.task.object_ids)
    assert all(phi >= 0.9 for phi, _ in real.values()), real
    fakes = {**bench.fake_cases(env, seed=3), **bench.beside_cases(env, seed=3)}
    assert all(phi <= 0.1 for phi, _ in fakes.values()), fakes
    env.close()


def test_sensor_noise_is_seeded_off_by_default_and_spares_the_command(env_id):
    plain = envs.make(env_id, obs_mode="state")
    noisy = envs.make(env_id, obs_mode="state", proprio_noise_std=0.01, state_noise_std=0.02)
    again = envs.make(env_id, obs_mode="state", proprio_noise_std=0.01, state_noise_std=0.02)
    ref, _ = plain.reset(seed=4)
    obs, _ = noisy.reset(seed=4)
    same, _ = again.reset(seed=4)
    for agent in ("arm", "gripper"):
        for key in obs[agent]:
            np.testing.assert_array_equal(obs[agent][key], same[agent][key])  # deterministic

    def rms(a, b):
        return float(np.sqrt(np.mean((a.astype(np.float64) - b) ** 2)))

    assert 0.002 < rms(obs["arm"]["proprio"][:-1], ref["arm"]["proprio"][:-1]) < 0.04  # std 0.01
    assert obs["arm"]["proprio"][-1] == ref["arm"]["proprio"][-1] == 0.0  # the command is exact
    assert 0.004 < rms(obs["arm"]["scene_state"], ref["arm"]["scene_state"]) < 0.08  # std 0.02
    np.testing.assert_array_equal(obs["arm"]["proprio"], obs["gripper"]["proprio"])  # one sensor, one reading
    for kw in ({"proprio_noise_std": -1.0}, {"state_noise_std": float("nan")}, {"proprio_noise_std": "x"}):
        with pytest.raises(ValueError, match=next(iter(kw))):
            envs.make(env_id, obs_mode="state", **kw)
    for e in (plain, noisy, again):
        e.close()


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


def test_gripper_command_in_proprio_by_default_and_tracks_the_command(env_id):
    plain = envs.make(env_id, obs_mode="state", gripper_command_in_proprio=False)
    env = envs.make(env_id, obs_mode="state")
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


def test_success_steps_ends_an_episode_only_at_a_stable_success():
    """`success_steps=N`: the task's success test must hold N steps in a row; until then the episode runs
    on with r_task 0 (the expert's demos run on to a resting success, DESIGN §3.6)."""
    import envs

    lengths = {}
    for n in (1, 4):
        env = envs.make("tennis_ball_pnp_v0", obs_mode="state", success_steps=n)
        expert = envs.make_expert(env)
        env.reset(seed=3)
        expert.reset()
        rewards, streaks = [], []
        while env.agents:
            _, r, term, trunc, infos = env.step(expert.act())
            rewards.append(infos["arm"]["reward_task"])
            streaks.append(env.success_streak)
        assert term["arm"] and rewards[-1] == 1.0 and sum(rewards) == 1.0
        assert streaks[-n:] == list(range(1, n + 1))  # the test held on the last n steps, not before
        lengths[n] = len(rewards)
        env.close()
    assert lengths[4] == lengths[1] + 3
    with pytest.raises(ValueError, match="success_steps"):
        envs.make("tennis_ball_pnp_v0", obs_mode="state", success_steps=0)
