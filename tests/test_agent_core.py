"""Gradient flow, target update, update schedule, decentralized inputs (DESIGN §3.1, §3.4)."""

import copy
from pathlib import Path

import numpy as np
import pytest
import torch

from harc_marl.agents import Policy, nets
from harc_marl.agents.augment import random_shift
from harc_marl.agents.core import NonFiniteLossError, to_torch
from tests.agent_fixtures import PIXEL_SPEC, STATE_SPEC, hand_batch, tiny_config, tiny_core


def _params(module):
    return [p.detach().clone() for p in module.parameters()]


def _same(a, b):
    return all(torch.equal(x, y) for x, y in zip(a, b, strict=True))


def test_actor_step_leaves_encoder_and_critic_untouched():
    core = tiny_core()
    b = to_torch(hand_batch(), core.device)
    enc, crit, tcrit = _params(core.encoder), _params(core.critics), _params(core.target_critics)
    arm, grip = _params(core.arm_actor), _params(core.gripper)
    core.actor_step(b)
    assert _same(enc, _params(core.encoder)) and _same(crit, _params(core.critics))
    assert _same(tcrit, _params(core.target_critics))
    assert all(p.grad is None or not p.grad.any() for p in core.encoder.parameters())
    assert all(p.grad is None or not p.grad.any() for p in core.critics.parameters())
    assert not _same(arm, _params(core.arm_actor)) and not _same(grip, _params(core.gripper))


def test_critic_step_trains_encoder_and_critic_not_actors():
    core = tiny_core()
    b = to_torch(hand_batch(), core.device)
    enc, crit, arm, grip = (_params(m) for m in (core.encoder, core.critics, core.arm_actor, core.gripper))
    core.critic_step(b)
    assert not _same(enc, _params(core.encoder)) and not _same(crit, _params(core.critics))
    assert _same(arm, _params(core.arm_actor)) and _same(grip, _params(core.gripper))


def test_polyak_target_update():
    core = tiny_core()
    online = [p.detach().clone() for p in [*core.encoder.parameters(), *core.critics.parameters()]]
    target = [p.detach().clone() for p in [*core.target_encoder.parameters(), *core.target_critics.parameters()]]
    core.polyak()
    tau = core.cfg.tau
    after = [*core.target_encoder.parameters(), *core.target_critics.parameters()]
    for t0, o, t1 in zip(target, online, after, strict=True):
        torch.testing.assert_close(t1, (1 - tau) * t0 + tau * o)


def test_schedule_two_critic_steps_per_iteration_actors_every_fourth():
    core = tiny_core()
    calls = []
    orig_c, orig_a = core.critic_step, core.actor_step
    core.critic_step = lambda b: (calls.append("c"), orig_c(b))[1]
    core.actor_step = lambda b, **kw: (calls.append("a"), orig_a(b, **kw))[1]
    batches = []

    def sample():
        batches.append(1)
        return hand_batch(seed=len(batches))

    for _ in range(4):
        core.update(sample)
    assert len(batches) == 8  # a fresh batch per critic step
    assert calls == ["c", "c", "c", "c", "a"] * 2
    assert (core.critic_steps, core.actor_steps, core.iterations) == (8, 2, 4)


def test_actor_update_every_two_reproduces_hilserl_ratio():
    core = tiny_core(actor_update_every=2)
    for _ in range(3):
        core.update(lambda: hand_batch())
    assert (core.critic_steps, core.actor_steps) == (6, 3)


def test_gripper_actor_ignores_the_scene_camera():
    torch.manual_seed(0)
    cfg = tiny_config()
    core = tiny_core(PIXEL_SPEC)
    rng = np.random.default_rng(123)  # not the batch's own stream
    b = hand_batch(PIXEL_SPEC, seed=0)
    obs = to_torch(b, core.device)["obs"]
    obs["side"].requires_grad_(False)
    feats = core.encode(obs)
    logits = core.gripper(core.cat(feats, PIXEL_SPEC.gripper_keys))
    other = dict(obs, side=torch.from_numpy(rng.integers(0, 256, obs["side"].shape, dtype=np.uint8)))
    logits2 = core.gripper(core.cat(core.encode(other), PIXEL_SPEC.gripper_keys))
    torch.testing.assert_close(logits, logits2)
    # ... while the arm actor and the critic do see it
    arm1 = core.arm_actor.distribution(core.cat(feats, PIXEL_SPEC.arm_keys))[0]
    arm2 = core.arm_actor.distribution(core.cat(core.encode(other), PIXEL_SPEC.arm_keys))[0]
    assert not torch.allclose(arm1, arm2)
    # decentralized execution: the policy acts from the gripper's own keys only
    policy = Policy(PIXEL_SPEC, cfg)
    policy.load_weights(core.actor_weights(), 1)
    one = {k: v[0] for k, v in b["obs"].items()}
    _, a_d = policy.act(
        {k: one[k] for k in PIXEL_SPEC.arm_keys}, {k: one[k] for k in PIXEL_SPEC.gripper_keys}, greedy_gripper=True
    )
    assert a_d in (0, 1, 2)


def test_pixel_update_runs_with_augmentation():
    core = tiny_core(PIXEL_SPEC, drq_pad=2)
    m = core.update(lambda: hand_batch(PIXEL_SPEC))
    assert np.isfinite(float(m["loss/critic_arm_task"])) and np.isfinite(float(m["loss/critic_gripper_task"]))


def test_random_shift_is_an_integer_crop_of_the_padded_image():
    img = torch.arange(2 * 6 * 6 * 3, dtype=torch.float32).reshape(2, 6, 6, 3)
    torch.manual_seed(0)
    out = random_shift(img, 2)
    assert out.shape == img.shape
    padded = torch.nn.functional.pad(img.permute(0, 3, 1, 2), (2, 2, 2, 2), mode="replicate").permute(0, 2, 3, 1)
    for i in range(2):
        found = any(torch.equal(out[i], padded[i, dy : dy + 6, dx : dx + 6]) for dy in range(5) for dx in range(5))
        assert found
    u8 = torch.randint(0, 256, (3, 8, 8, 3), dtype=torch.uint8)
    assert random_shift(u8, 4).dtype == torch.uint8
    assert torch.equal(random_shift(u8, 0), u8)


def test_nan_loss_raises_with_step_number():
    core = tiny_core()
    b = hand_batch()
    b["r_task"][0] = np.nan
    with pytest.raises(NonFiniteLossError, match="critic step 0"):
        core.critic_step(to_torch(b, core.device))


def test_training_state_round_trip():
    core = tiny_core()
    core.update(lambda: hand_batch())
    state = copy.deepcopy(core.training_state())
    other = tiny_core(seed=5)
    other.load_training_state(state)
    for (k, v), (_, w) in zip(core.state_dict().items(), other.state_dict().items(), strict=True):
        assert torch.equal(v, w), k
    assert other.critic_steps == core.critic_steps


def test_state_spec_keys_are_sorted_union():
    assert STATE_SPEC.all_keys == ("proprio", "scene_state", "wrist_state")
    with pytest.raises(ValueError, match="missing"):
        type(STATE_SPEC)({"proprio": (3,)}, ("proprio", "side"), ("proprio",))


def test_hidden_tanh_is_torch_tanh_in_value_and_gradient():
    """nets.tanh (2 sigmoid(2x) - 1 on CPU, for speed) is tanh: outputs and input gradients agree to float
    rounding over the whole range, saturation and NaN included, and it is the one the MLPs use."""
    from harc_marl.agents import nets

    g = torch.Generator().manual_seed(0)
    x = torch.linspace(-30, 30, 20001)
    x = torch.cat([x, torch.randn(4096, generator=g) * 3, torch.tensor([0.0, -1e-8, 1e-8])])
    a, b = x.clone().requires_grad_(), x.clone().requires_grad_()
    ya, yb = torch.tanh(a), nets.tanh(b)
    assert torch.allclose(ya, yb, rtol=0, atol=3e-7)
    w = torch.randn(x.shape, generator=g)
    (ya * w).sum().backward()
    (yb * w).sum().backward()
    assert ((a.grad - b.grad).abs() <= 1e-6 * w.abs()).all()  # w (1 - y^2): y within 3e-7
    x = torch.randn(4096, generator=g)
    assert torch.allclose(torch.tanh(x), nets.tanh(x), rtol=0, atol=3e-7)
    assert nets.tanh(torch.tensor([float("inf"), -float("inf")])).tolist() == [1.0, -1.0]
    assert torch.isnan(nets.tanh(torch.tensor([float("nan")]))).all()
    m = nets.EnsembleMLP(2, 5, 8, 1, "rms")
    h = torch.randn(7, 5, generator=g)
    with torch.no_grad():
        ref = torch.tanh(m.n2(m.l2(torch.tanh(m.n1(m.l1(h))))))
        assert torch.allclose(m.out.forward(ref), m(h), atol=1e-6)
    assert any(isinstance(mod, nets.Tanh) for mod in nets.mlp(3, 4, 1, "rms"))


def test_ensemble_rms_norm_backward_is_autograds():
    """EnsembleNorm('rms') with its written-out backward (CPU, grad on) gives autograd's gradients through
    F.rms_norm(x) * w: for x and the weight, for the first members only, and with the weight frozen."""
    import torch.nn.functional as F  # noqa: N812

    from harc_marl.agents import nets

    g = torch.Generator().manual_seed(0)
    norm = nets.EnsembleNorm(3, 16, "rms")
    with torch.no_grad():
        norm.weight.copy_(torch.rand(3, 1, 16, generator=g) + 0.5)
    for members, frozen_weight in ((3, False), (2, False), (3, True)):
        norm.weight.grad = None
        norm.weight.requires_grad_(not frozen_weight)
        x = (torch.randn(members, 9, 16, generator=g) * 3).requires_grad_()
        up = torch.randn(members, 9, 16, generator=g)
        norm(x, members).backward(up)
        x_ref = x.detach().clone().requires_grad_()
        w_ref = norm.weight.detach()[:members].clone().requires_grad_(not frozen_weight)
        y_ref = F.rms_norm(x_ref, (16,), eps=1e-6) * w_ref
        y_ref.backward(up)
        assert torch.allclose(norm(x, members), y_ref, atol=1e-6)
        assert torch.allclose(x.grad, x_ref.grad, atol=1e-5)
        if frozen_weight:
            assert norm.weight.grad is None
        else:
            assert torch.allclose(norm.weight.grad[:members], w_ref.grad, atol=1e-5)
            assert not norm.weight.grad[members:].any()  # members not asked for get no gradient
    norm.weight.requires_grad_(True)


def test_critic_matmul_bfloat16_rounds_only_the_hidden_matmuls():
    """critic_matmul='bfloat16': every critic's (and its target's) hidden layers multiply bfloat16-rounded
    inputs, the output layers and parameters stay float32; values and gradients move by bfloat16's
    rounding (not more, and not 0: the flag acts); checkpoints keep their keys. HIL-SERL's critics too."""
    from harc_marl.agents import nets
    from harc_marl.agents.core import AgentCore
    from harc_marl.agents.methods import apply_presets

    for method in ("harc", "hilserl"):
        ref, low = (
            AgentCore(STATE_SPEC, apply_presets(tiny_config(method=method, critic_matmul=m)))
            for m in ("float32", "bfloat16")
        )
        low.load_state_dict(ref.state_dict())
        assert list(low.state_dict()) == list(ref.state_dict())
        mlps = [m for c in (low.critics, low.target_critics) for m in c.modules() if isinstance(m, nets.EnsembleMLP)]
        assert mlps and all(m.l1.matmul_dtype == m.l2.matmul_dtype == torch.bfloat16 for m in mlps)
        assert all(m.out.matmul_dtype is None for m in mlps)
        assert all(m.l1.matmul_dtype is None for m in ref.critics.modules() if isinstance(m, nets.EnsembleMLP))
        assert all(p.dtype == torch.float32 for p in low.parameters())
    g = torch.Generator().manual_seed(0)
    mlp = nets.EnsembleMLP(3, 40, 256, 3, "rms")
    x = torch.randn(64, 40, generator=g)
    up = torch.randn(3, 64, 3, generator=g)
    outs, grads = [], []
    for name in ("float32", "bfloat16"):
        nets.set_matmul_dtype(mlp, name)
        xi = x.clone().requires_grad_()
        mlp.zero_grad()
        y = mlp(xi)
        y.backward(up)
        assert y.dtype == torch.float32
        outs.append(y.detach())
        grads.append([xi.grad, *(p.grad.clone() for p in mlp.parameters())])
    diff = (outs[1] - outs[0]).abs().max() / outs[0].abs().max()
    assert 0 < diff < 2e-2
    for a, b in zip(*grads, strict=True):
        assert torch.nn.functional.cosine_similarity(a.flatten(), b.flatten(), dim=0) > 0.999
    sub = mlp(x, members=2)  # the first members alone give the full call's values
    assert torch.allclose(sub, mlp(x)[:2])
    with pytest.raises(ValueError, match="critic matmul dtype"):
        nets.set_matmul_dtype(mlp, "float16")


def test_low_bmm_without_a_bf16_kernel_gives_the_kernels_outputs(monkeypatch):
    """On a CPU without a bfloat16 matmul kernel the rounded inputs are multiplied in float32 and the
    result rounded: the native kernel's outputs but for one ulp where the order of the sums differs."""
    g = torch.Generator().manual_seed(1)
    a = torch.randn(3, 64, 96, generator=g).to(torch.bfloat16)
    b = torch.randn(3, 96, 32, generator=g).to(torch.bfloat16)
    native = torch.bmm(a, b)
    monkeypatch.setattr(nets, "NATIVE_BF16_CPU", False)
    bmm, dtypes = torch.bmm, []
    monkeypatch.setattr(torch, "bmm", lambda x, y: dtypes.append((x.dtype, y.dtype)) or bmm(x, y))
    emulated = nets.low_bmm(a, b)
    assert dtypes == [(torch.float32, torch.float32)]  # no bfloat16 kernel is called
    monkeypatch.setattr(torch, "bmm", bmm)
    assert emulated.dtype == torch.bfloat16 and emulated.shape == native.shape
    exact = torch.bmm(a.double(), b.double())
    assert (emulated.double() - exact).abs().max() <= 2 * (native.double() - exact).abs().max() + 1e-12
    ulp = native.double().abs() * 2.0**-7  # bfloat16's spacing: at most one ulp apart
    assert ((emulated.double() - native.double()).abs() <= ulp + 1e-12).all()
    assert (emulated != native).float().mean() < 0.02
    monkeypatch.setattr(nets, "NATIVE_BF16_CPU", True)
    assert torch.equal(nets.low_bmm(a, b), native)


def test_conv_autocast_warns_on_a_cpu_without_a_bf16_kernel(monkeypatch):
    """bf16_autocast on such a CPU runs the convolutions ~7x slower (benchmarks/bf16_kernels.py): the core
    says so; with a kernel, or without images, it is silent."""
    import warnings

    monkeypatch.setattr(nets, "NATIVE_BF16_CPU", False)
    with pytest.warns(RuntimeWarning, match="bf16_autocast on a CPU without a bfloat16 kernel"):
        tiny_core(PIXEL_SPEC, bf16_autocast=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tiny_core(STATE_SPEC, bf16_autocast=True)
        tiny_core(PIXEL_SPEC, bf16_autocast=False)
        monkeypatch.setattr(nets, "NATIVE_BF16_CPU", True)
        tiny_core(PIXEL_SPEC, bf16_autocast=True)


def test_bf16_kernels_benchmark_times_every_row():
    from harc_marl.cli import load_script

    rec = load_script(Path(__file__).parent.parent / "benchmarks" / "bf16_kernels.py").main(
        ["--batch", "4", "--image-size", "16", "--repeats", "1"]
    )
    rows = ("bmm_float32", "bmm_bfloat16", "low_bmm", "conv_float32", "conv_autocast")
    assert all(rec[k] > 0 for k in rows) and rec["native_bf16_cpu"] == nets.NATIVE_BF16_CPU


def test_compiled_cores_of_every_method_in_one_process_trace_every_critic_call(monkeypatch):
    """`compile=True` wraps the MLP stacks. Every form the losses call them in (grad mode x members x heads),
    for each method compiled in the process, must stay within dynamo's recompile limit, else the rest runs
    silently uncompiled. Dynamo's eager backend traces as inductor would, without generating code."""
    import functools

    torch._dynamo.reset()
    torch._dynamo.utils.counters.clear()
    monkeypatch.setattr(torch, "compile", functools.partial(torch.compile, backend="eager"))
    flags = dict(ensemble_size=4, target_subset=2, diagnostics_every=1)
    eager = tiny_core(**flags)
    with torch._dynamo.config.patch(recompile_limit=8):  # torch's default, restored after
        _update_compiled_cores(eager, flags)
    frames, skipped = torch._dynamo.utils.counters["frames"], torch._dynamo.utils.counters["unimplemented"]
    assert frames["total"] == frames["ok"] > 0
    assert not [why for why in skipped if "recompile limit" in why.lower()]
    torch._dynamo.reset()


def _update_compiled_cores(eager, flags):
    """Compiled cores of three methods, four updates each; HARC's beside the eager `eager` (same weights)."""
    from harc_marl.agents import AgentCore
    from harc_marl.agents.methods import apply_presets
    from tests.agent_fixtures import tiny_config

    for method in ("harc", "hilserl", "harc_joint"):
        torch.manual_seed(0)
        core = AgentCore(STATE_SPEC, apply_presets(tiny_config(**flags, compile=True, method=method)))
        if method == "harc":
            core.load_state_dict(eager.state_dict())
        for step in range(4):  # critic and actor steps, the random target subsets, the diagnostics
            torch.manual_seed(step)
            got = core.update(lambda s=step: hand_batch(seed=s))
            if method == "harc":
                torch.manual_seed(step)
                want = eager.update(lambda s=step: hand_batch(seed=s))
                assert got.keys() == want.keys()
                for key in want:
                    assert float(got[key]) == pytest.approx(float(want[key]), rel=1e-5, abs=1e-6), key
