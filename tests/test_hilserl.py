"""HIL-SERL baseline losses (DESIGN §4) against independent numpy / loop computations."""

import dataclasses

import numpy as np
import pytest
import torch

from harc_marl.agents.core import to_torch
from tests.agent_fixtures import PIXEL_SPEC, hand_batch, tiny_core, to_np


def _core(**kw):
    core = tiny_core(method="hilserl", norm="layer", **kw)
    with torch.no_grad():  # make the grasp critic's target differ from it, as after training
        for p in core.target_gripper.parameters():
            p.add_(0.05 * torch.randn_like(p))
    return core


@pytest.mark.parametrize("flags", [{}, {"bootstrap_truncation": False}])
def test_hilserl_critic_losses_match_independent_computation(flags):
    core = _core(**flags)
    cfg, spec = core.cfg, core.spec
    b = to_torch(hand_batch(), core.device)
    torch.manual_seed(4)
    losses, _ = core.method.critic_loss(core, core.critic_batch(b))
    torch.manual_seed(4)
    with torch.no_grad():
        nf = core.encode(b["next_obs"])
        a_next, _ = core.arm_actor.sample(core.cat(nf, spec.arm_keys))
        z_next_t = core.cat(core.encode(b["next_obs"], target=True), spec.all_keys)
        z_next_o = core.cat(nf, spec.all_keys)
        z = core.cat(core.encode(b["obs"]), spec.all_keys)
        q_t = to_np(core.target_critics["critic"](z_next_t, a_next))  # (1, E, B, 1)
        q_o = to_np(core.critics["critic"](z, b["a_c"]))
        g_online_next = to_np(core.gripper(z_next_o))
        g_target_next = to_np(core.target_gripper(z_next_t))
        g_now = to_np(core.gripper(z))
    n, ens = len(b["a_d"]), cfg.ensemble_size
    arm = grasp = 0.0
    for j in range(n):
        term, trunc = float(b["terminated"][j]), float(b["truncated"][j])
        mask = 1.0 - term if cfg.bootstrap_truncation else 1.0 - max(term, trunc)
        y = float(b["r_task"][j]) + cfg.gamma * mask * min(q_t[0, i, j, 0] for i in range(ens))
        for i in range(ens):
            arm += (q_o[0, i, j, 0] - y) ** 2
        best = int(np.argmax(g_online_next[j]))  # double DQN: online picks, target evaluates
        y_g = float(b["r_task"][j]) + float(b["switch_penalty"][j]) + cfg.gamma * mask * g_target_next[j, best]
        grasp += (g_now[j, int(b["a_d"][j])] - y_g) ** 2
    assert float(losses["critic_task"]) == pytest.approx(arm / (ens * n), rel=1e-4, abs=1e-7)
    assert float(losses["critic_grasp"]) == pytest.approx(grasp / n, rel=1e-4, abs=1e-7)


def test_hilserl_arm_critic_ignores_the_gripper_action():
    core = _core()
    b = hand_batch()
    torch.manual_seed(0)
    la, _ = core.method.critic_loss(core, core.critic_batch(to_torch(b, core.device)))
    b["a_d"] = (b["a_d"] + 1) % 3
    torch.manual_seed(0)
    lb, _ = core.method.critic_loss(core, core.critic_batch(to_torch(b, core.device)))
    assert float(la["critic_task"]) == float(lb["critic_task"])
    assert float(la["critic_grasp"]) != float(lb["critic_grasp"])


def test_hilserl_actor_and_temperature_losses():
    core = _core()
    cfg, spec = core.cfg, core.spec
    b = to_torch(hand_batch(), core.device)
    torch.manual_seed(5)
    losses, _ = core.method.actor_losses(core, core.actor_batch(b))
    assert set(losses) == {"arm", "alpha_c"}
    torch.manual_seed(5)
    with torch.no_grad():
        f = core.encode(b["obs"])
        a_c, logp = core.arm_actor.sample(core.cat(f, spec.arm_keys))
        q = to_np(core.critics["critic"](core.cat(f, spec.all_keys), a_c))
        alpha = float(core.alpha_c())
    logp = to_np(logp)
    n = len(logp)
    ref = sum(alpha * logp[j] - np.mean([q[0, i, j, 0] for i in range(cfg.ensemble_size)]) for j in range(n)) / n
    assert float(losses["arm"]) == pytest.approx(ref, rel=1e-4, abs=1e-7)
    assert float(losses["alpha_c"]) == pytest.approx(alpha * (-logp.mean() - cfg.target_entropy_c), rel=1e-4)


def test_hilserl_grasp_critic_trains_encoder_and_has_a_polyak_target():
    core = _core()
    b = to_torch(hand_batch(), core.device)
    enc = [p.detach().clone() for p in core.encoder.parameters()]
    grip = [p.detach().clone() for p in core.gripper.parameters()]
    tgt = [p.detach().clone() for p in core.target_gripper.parameters()]
    core.critic_step(b)
    assert not all(torch.equal(a, p) for a, p in zip(enc, core.encoder.parameters(), strict=True))
    assert not all(torch.equal(a, p) for a, p in zip(grip, core.gripper.parameters(), strict=True))
    tau = core.cfg.tau
    for t0, g1, t1 in zip(tgt, core.gripper.parameters(), core.target_gripper.parameters(), strict=True):
        torch.testing.assert_close(t1, (1 - tau) * t0 + tau * g1.detach())


def test_hilserl_gripper_is_greedy_on_the_joint_observation():
    from harc_marl.agents import Policy

    core = tiny_core(PIXEL_SPEC, method="hilserl", norm="layer")
    policy = Policy(PIXEL_SPEC, core.cfg)
    policy.load_weights(core.actor_weights(), 1)
    assert policy.gripper_keys == PIXEL_SPEC.all_keys
    obs = {k: v[0] for k, v in hand_batch(PIXEL_SPEC)["obs"].items()}
    arm = {k: obs[k] for k in PIXEL_SPEC.arm_keys}
    grip = {k: obs[k] for k in PIXEL_SPEC.gripper_keys}
    actions = {policy.act(arm, grip)[1] for _ in range(5)}
    assert len(actions) == 1  # no exploration noise
    with torch.no_grad():
        feats = core.encode({k: torch.as_tensor(v[None]) for k, v in obs.items()})
        expected = int(core.gripper(core.cat(feats, PIXEL_SPEC.all_keys)).argmax())
    assert actions == {expected}


def test_hilserl_requires_layernorm():
    with pytest.raises(ValueError, match="defined with norm='layer'"):
        tiny_core(method="hilserl")


def test_one_method_table_names_every_method_its_losses_cli_and_label():
    from harc_marl.agents.harc import HARC
    from harc_marl.agents.harc_joint import JointHARC
    from harc_marl.agents.methods import METHOD_TABLE, make_method, methods_of
    from harc_marl.config import METHODS, AgentConfig

    assert METHODS == tuple(METHOD_TABLE) and set(methods_of("harc")) | set(methods_of("hilserl")) == set(METHODS)
    assert methods_of("harc")[0] == "harc" and methods_of("hilserl") == ("hilserl",)
    for name, info in METHOD_TABLE.items():
        cfg = AgentConfig(**{"method": name, **dict(info.presets)})
        method = make_method(cfg)
        assert type(method) is info.cls and info.label
    # HARC's default critics are the per-agent ones; the paper's joint critic is a method of its own
    assert type(make_method(AgentConfig())) is HARC
    assert type(make_method(AgentConfig(method="harc_joint"))) is JointHARC
    with pytest.raises(ValueError, match="unknown method 'dqn'"):
        make_method(AgentConfig(method="dqn"))


@pytest.mark.parametrize(
    "method, flag, value",
    [
        ("hilserl", "arm_grasp_value_coef", 1.0),
        ("hilserl", "critic_trunk", "shared"),
        ("hilserl", "gripper_collect", "greedy"),
        ("harc", "critic_gripper_input", "input"),
        ("harc_no_hra", "grasp_head", "residual"),
    ],
)
def test_a_choice_a_method_has_no_place_for_is_refused(method, flag, value):
    from harc_marl.agents.methods import METHOD_TABLE, make_method
    from tests.agent_fixtures import tiny_config

    norm = METHOD_TABLE[method].norm or "rms"
    with pytest.raises(ValueError, match=f"{flag}=.* does not apply to method '{method}'"):
        make_method(tiny_config(method=method, norm=norm, **{flag: value}))


def test_harc_paper_pins_the_papers_choices_whatever_the_defaults():
    from harc_marl.agents.methods import PAPER_CHOICES, apply_presets, make_method, preset_conflicts
    from harc_marl.config import AgentConfig

    cfg = apply_presets(AgentConfig(method="harc_paper", arm_grasp_value_coef=0.5, joint={"grasp_head": "residual"}))
    assert all(getattr(cfg, k) == v for k, v in PAPER_CHOICES)
    make_method(cfg)
    with pytest.raises(ValueError, match="defined with arm_grasp_value_coef=1.0"):
        make_method(dataclasses.replace(apply_presets(AgentConfig(method="harc_paper")), arm_grasp_value_coef=0.0))
    with pytest.raises(ValueError, match="defined with grasp_value_coef=1.0"):
        make_method(AgentConfig(method="harc_paper"))
    explicit = AgentConfig(method="harc_paper", arm_grasp_value_coef=0.0)
    assert preset_conflicts(explicit, {"arm_grasp_value_coef"}) == [
        "arm_grasp_value_coef=0.0 (method 'harc_paper' is defined with 1.0)"
    ]
    assert preset_conflicts(explicit, set()) == []  # only explicit flags conflict
