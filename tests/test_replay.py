"""Replay buffers: frames stored once, FIFO eviction, 50/50 batches, save/load without pickle (DESIGN §3.5)."""

import numpy as np
import pytest

from harc_marl.data.replay import FIELDS, MixedSampler, ReplayBuffer

SPEC = {"img": ((4, 4, 3), np.uint8), "vec": ((2,), np.float32)}


def _obs(i):
    return {"img": np.full((4, 4, 3), i % 256, np.uint8), "vec": np.array([i, -i], np.float32)}


def _fields(i, **kw):
    f = {
        "a_c": np.full(6, i / 100, np.float32),
        "a_d": i % 3,
        "r_task": 0.0,
        "potential": 0.0,
        "next_potential": 0.0,
        "switch_penalty": 0.0,
        "terminated": False,
        "truncated": False,
        "intervened": False,
    }
    f.update(kw)
    return f


def _fill(buf, episodes, length, start=0):
    t = start
    for _ in range(episodes):
        buf.start_episode(_obs(t))
        for _ in range(length):
            t += 1
            buf.add(_obs(t), **_fields(t))
        t += 1000
    return t


def test_next_observation_is_the_next_frame_and_stored_once():
    buf = ReplayBuffer(100, SPEC)
    _fill(buf, episodes=3, length=5)
    assert len(buf) == 15 and buf.frames_written == 15 + 3  # one frame per step plus one per episode
    tr = buf.transitions()
    np.testing.assert_array_equal(tr["next_obs"]["vec"][:, 0] - tr["obs"]["vec"][:, 0], 1)
    np.testing.assert_array_equal(tr["a_d"], tr["next_obs"]["vec"][:, 0].astype(int) % 3)


def test_fifo_eviction_keeps_consistent_pairs():
    buf = ReplayBuffer(20, SPEC)
    _fill(buf, episodes=10, length=7)
    assert 0 < len(buf) <= 20
    tr = buf.transitions()
    np.testing.assert_array_equal(tr["next_obs"]["vec"][:, 0] - tr["obs"]["vec"][:, 0], 1)
    assert tr["obs"]["vec"][-1, 0] == tr["obs"]["vec"][:, 0].max()  # newest kept


def test_add_rejects_bad_input_without_corrupting():
    buf = ReplayBuffer(10, SPEC)
    with pytest.raises(ValueError, match="start_episode"):
        buf.add(_obs(1), **_fields(1))
    buf.start_episode(_obs(0))
    buf.add(_obs(1), **_fields(1))
    with pytest.raises(ValueError, match="shape"):
        buf.add({"img": np.zeros((5, 4, 3), np.uint8), "vec": np.zeros(2, np.float32)}, **_fields(2))
    with pytest.raises(ValueError, match="NaN"):
        buf.add(_obs(2), **_fields(2, r_task=float("nan")))
    with pytest.raises(ValueError, match="fields"):
        buf.add(_obs(2), a_c=np.zeros(6))
    assert len(buf) == 1 and buf.frames_written == 2
    buf.add(_obs(2), **_fields(2))
    np.testing.assert_array_equal(buf.transitions()["obs"]["vec"][:, 0], [0, 1])


def test_save_load_round_trip(tmp_path):
    for n_episodes in (2, 12):  # before and after the rings wrap
        buf = ReplayBuffer(30, SPEC)
        _fill(buf, n_episodes, 6)
        path = tmp_path / f"buf{n_episodes}.npz"
        buf.save(path)
        loaded = ReplayBuffer.load(path)
        a, b = buf.transitions(), loaded.transitions()
        for k in FIELDS:
            np.testing.assert_array_equal(a[k], b[k])
        for k in SPEC:
            np.testing.assert_array_equal(a["obs"][k], b["obs"][k])
            np.testing.assert_array_equal(a["next_obs"][k], b["next_obs"][k])
        # and both keep going identically
        for x in (buf, loaded):
            x.add(_obs(5000), **_fields(7))
        np.testing.assert_array_equal(buf.transitions()["next_obs"]["vec"], loaded.transitions()["next_obs"]["vec"])
    with np.load(path, allow_pickle=False) as z:
        assert all(z[k].dtype != object for k in z.files)


def test_load_rejects_foreign_file(tmp_path):
    path = tmp_path / "x.npz"
    np.savez(path, header=np.frombuffer(b'{"format": "other"}', np.uint8))
    with pytest.raises(ValueError, match="harc-replay"):
        ReplayBuffer.load(path)


def test_mixed_sampler_is_half_demo_half_online():
    demo, policy = ReplayBuffer(50, SPEC), ReplayBuffer(50, SPEC)
    _fill(demo, 2, 10, start=0)
    _fill(policy, 2, 10, start=100_000)
    sampler = MixedSampler(demo, policy, 256, 0.5, np.random.default_rng(0))
    batch = sampler.sample()
    src = batch["obs"]["vec"][:, 0] >= 100_000
    assert batch["a_c"].shape == (256, 6)
    assert src[:128].sum() == 0 and src[128:].sum() == 128
    empty = MixedSampler(ReplayBuffer(5, SPEC), policy, 8, 0.5, np.random.default_rng(0))
    assert empty.split() == (0, 8)
    only_demo = MixedSampler(demo, ReplayBuffer(5, SPEC), 8, 0.5, np.random.default_rng(0))
    assert only_demo.split() == (8, 0)


def test_batches_carry_the_action_executed_at_the_next_state():
    """`next_a_c` / `next_a_d` are the next transition's actions within an episode; `has_next` is 0 at an
    episode's last stored step and at the newest transition (its successor is not stored yet)."""
    buf = ReplayBuffer(12, SPEC)
    _fill(buf, episodes=4, length=5)  # wraps: 20 transitions through 12 slots
    tr = buf.transitions()
    t = tr["next_obs"]["vec"][:, 0].astype(int)  # the step number each transition ends at
    has = tr["has_next"].astype(bool)
    assert not has[-1] and has.sum() == len(t) - 1 - sum(t[:-1] % 1005 % 5 == 0)  # episode ends: 5 per episode
    np.testing.assert_array_equal(tr["next_a_d"][has], (t[has] + 1) % 3)
    np.testing.assert_allclose(tr["next_a_c"][has][:, 0], (t[has] + 1) / 100, rtol=1e-6)
    ends = np.flatnonzero(~has[:-1])
    np.testing.assert_array_equal(t[ends] % 1005 % 5, 0)  # only at the ends of episodes
