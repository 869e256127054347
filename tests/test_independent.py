"""HARC's per-agent critics (`--method harc`; `harc_no_hra` is their one-head form on r_task + r_grasp,
`harc_no_grasp` their task head alone): losses against independent numpy / loop computations."""

import numpy as np
import pytest
import torch

from harc_marl.agents.core import to_torch
from tests.agent_fixtures import hand_batch, softmax, tiny_core, to_np


@pytest.mark.parametrize(
    ("method", "penalty"), [("harc", "grasp"), ("harc_no_hra", "grasp"), ("harc_no_grasp", "grasp"), ("harc", "task")]
)
def test_independent_critic_losses_match_independent_computation(method, penalty):
    core = tiny_core(method=method, gripper_switch_penalty=penalty)  # "grasp", the default, is every method's
    cfg, spec = core.cfg, core.spec
    b = to_torch(hand_batch(), core.device)
    torch.manual_seed(6)
    losses, _ = core.method.critic_loss(core, core.critic_batch(b))
    torch.manual_seed(6)
    with torch.no_grad():
        nf = core.encode(b["next_obs"])
        a_next, _ = core.arm_actor.sample(core.cat(nf, spec.arm_keys))
        logits = to_np(core.gripper(core.cat(nf, spec.gripper_keys)))
        zn = core.cat(core.encode(b["next_obs"], target=True), spec.all_keys)
        z = core.cat(core.encode(b["obs"]), spec.all_keys)
        empty_n, empty = zn.new_zeros(len(zn), 0), z.new_zeros(len(z), 0)
        qc_t, qd_t = to_np(core.target_critics["arm"](zn, a_next)), to_np(core.target_critics["gripper"](zn, empty_n))
        qc, qd = to_np(core.critics["arm"](z, b["a_c"])), to_np(core.critics["gripper"](z, empty))
        alpha_d = float(core.alpha_d())
    n, ens = len(b["a_d"]), cfg.ensemble_size
    heads = {"harc": ("task", "grasp"), "harc_no_hra": ("total",), "harc_no_grasp": ("task",)}[method]
    assert sorted(losses) == sorted(f"critic_{agent}_{h}" for agent in ("arm", "gripper") for h in heads)
    sums = {f"critic_{agent}_{h}": 0.0 for agent in ("arm", "gripper") for h in heads}
    for j in range(n):
        mask = 1.0 - float(b["terminated"][j])
        r = [
            float(b["r_task"][j]),
            cfg.gamma * float(b["next_potential"][j]) - float(b["potential"][j]) + float(b["switch_penalty"][j]),
        ]
        if method == "harc_no_hra":  # one head regresses the sum
            r = [r[0] + r[1]]
        if method == "harc_no_grasp":  # the task head alone: r_grasp unused
            r = r[:1]
        r_d = r  # the gripper critic's: with the penalty in its task head, P moves there from the grasp head
        if penalty == "task":
            r_d = [r[0] + float(b["switch_penalty"][j]), r[1] - float(b["switch_penalty"][j])]
        p = softmax(logits[j])
        for h, head in enumerate(heads):
            yc = r[h] + cfg.gamma * mask * min(qc_t[h, i, j, 0] for i in range(ens))
            m = [min(qd_t[h, i, j, d] for i in range(ens)) for d in range(3)]
            v = sum(p[d] * (m[d] - (alpha_d * np.log(p[d]) if head != "grasp" else 0.0)) for d in range(3))
            yd = r_d[h] + cfg.gamma * mask * v
            for i in range(ens):
                sums[f"critic_arm_{head}"] += (qc[h, i, j, 0] - yc) ** 2
                sums[f"critic_gripper_{head}"] += (qd[h, i, j, int(b["a_d"][j])] - yd) ** 2
    for k, total in sums.items():
        assert float(losses[k]) == pytest.approx(total / (ens * n), rel=1e-4, abs=1e-7), k


def test_independent_actor_losses_use_own_critics_only():
    core = tiny_core(method="harc", grasp_value_coef=0.7, arm_grasp_value_coef=0.4)
    cfg, spec = core.cfg, core.spec
    b = to_torch(hand_batch(), core.device)
    torch.manual_seed(7)
    losses, _ = core.method.actor_losses(core, core.actor_batch(b))
    torch.manual_seed(7)
    with torch.no_grad():
        f = core.encode(b["obs"])
        a_c, logp = core.arm_actor.sample(core.cat(f, spec.arm_keys))
        logits = to_np(core.gripper(core.cat(f, spec.gripper_keys)))
        z = core.cat(f, spec.all_keys)
        qc = to_np(core.critics["arm"](z, a_c))
        qd = to_np(core.critics["gripper"](z, z.new_zeros(len(z), 0)))
        alpha_c, alpha_d = float(core.alpha_c()), float(core.alpha_d())
    logp = to_np(logp)
    n = len(logp)
    arm = grip = 0.0
    for j in range(n):
        mix_c = qc[0, :, j, 0].mean() + cfg.arm_grasp_value_coef * qc[1, :, j, 0].mean()
        arm += alpha_c * logp[j] - mix_c
        p = softmax(logits[j])
        mix_d = qd[0, :, j].mean(0) + cfg.grasp_value_coef * qd[1, :, j].mean(0)
        grip += sum(p[d] * (alpha_d * np.log(p[d]) - mix_d[d]) for d in range(3))
    assert float(losses["arm"]) == pytest.approx(arm / n, rel=1e-4, abs=1e-7)
    assert float(losses["gripper"]) == pytest.approx(grip / n, rel=1e-4, abs=1e-7)
    enc = [p.detach().clone() for p in core.encoder.parameters()]
    core.actor_step(b)
    assert all(torch.equal(a, p) for a, p in zip(enc, core.encoder.parameters(), strict=True))


def test_harc_no_grasp_is_harc_at_lambda_g_0_without_the_grasp_head():
    """With the task head's weights and everything else the same, harc_no_grasp's actor losses and task-head
    critic losses are harc's to the bit: at lambda_g 0 the grasp head reaches the actors only through the
    encoder it trains; and its critic step moves the encoder otherwise than harc's (the grasp head's pull)."""
    full, lone = tiny_core(method="harc"), tiny_core(method="harc_no_grasp")
    ens = full.cfg.ensemble_size
    state = {}
    for k, v in full.state_dict().items():
        theirs = lone.state_dict()[k]
        state[k] = v[:ens] if ("critics." in k and v.shape != theirs.shape) else v  # rows h * E + i: head 0 first
    lone.load_state_dict(state)
    b = to_torch(hand_batch(), full.device)
    out = {}
    for name, core in (("full", full), ("lone", lone)):
        torch.manual_seed(3)
        critic, _ = core.method.critic_loss(core, core.critic_batch(b))
        torch.manual_seed(4)
        actor, _ = core.method.actor_losses(core, core.actor_batch(b))
        out[name] = (critic, actor)
    for k in ("critic_arm_task", "critic_gripper_task"):
        assert torch.equal(out["full"][0][k], out["lone"][0][k]), k
    assert "critic_arm_grasp" not in out["lone"][0]
    for k, v in out["full"][1].items():
        assert torch.equal(v, out["lone"][1][k]), k
    for core in (full, lone):
        torch.manual_seed(5)
        core.critic_step(b)
    moved = [not torch.equal(a, c) for a, c in zip(full.encoder.parameters(), lone.encoder.parameters(), strict=True)]
    assert any(moved)  # the grasp head's gradient reaches the shared encoder in harc, not here


@pytest.mark.parametrize("flag", [{"grasp_value_coef": 0.5}, {"arm_grasp_value_coef": 0.5}, {"critic_trunk": "shared"}])
def test_harc_no_grasp_refuses_what_only_a_grasp_head_reads(flag):
    from harc_marl.agents.methods import apply_presets, make_method
    from tests.agent_fixtures import tiny_config

    with pytest.raises(ValueError, match="does not apply to method 'harc_no_grasp'"):
        make_method(apply_presets(tiny_config(method="harc_no_grasp", **flag)))


@pytest.mark.parametrize("method", ["hilserl", "harc_joint", "harc_no_hra", "harc_no_grasp"])
def test_the_gripper_switch_penalty_head_is_refused_where_there_is_no_per_agent_two_head_critic(method):
    from harc_marl.agents.methods import apply_presets, make_method
    from tests.agent_fixtures import tiny_config

    with pytest.raises(ValueError, match="gripper_switch_penalty='task' does not apply"):
        make_method(apply_presets(tiny_config(method=method, gripper_switch_penalty="task")))


@pytest.mark.parametrize(("method", "coef"), [("harc", 0.0), ("harc", 0.3), ("harc_no_grasp", 0.0)])
def test_a_gripper_only_step_is_the_full_steps_gripper_update_without_an_arm_sample(method, coef):
    """`--gripper-update-every` below the arm's: a step for the gripper alone moves the gripper (and alpha_d)
    exactly as the full losses filtered to the gripper's do, draws no random number and leaves the arm alone."""
    import copy

    flags = {"grasp_value_coef": coef} if method == "harc" else {}
    alone = tiny_core(method=method, gripper_update_every=1, **flags)
    full = copy.deepcopy(alone)
    full.method.gripper_losses = lambda core, lb: None  # the path that computes every loss, then filters
    b = to_torch(hand_batch(), alone.device)
    arm_before = [p.detach().clone() for p in alone.arm_actor.parameters()]
    torch.manual_seed(0)
    m_alone = alone.actor_step(b, arm=False, gripper=True)
    rng_alone = torch.get_rng_state()
    torch.manual_seed(0)
    m_full = full.actor_step(b, arm=False, gripper=True)
    assert not torch.equal(rng_alone, torch.get_rng_state())  # the full losses sampled the arm; the step alone not
    torch.manual_seed(0)
    assert torch.equal(rng_alone, torch.get_rng_state())
    for a, f in zip(alone.gripper.parameters(), full.gripper.parameters(), strict=True):
        assert torch.equal(a, f)
    assert torch.equal(alone.alpha_d.raw, full.alpha_d.raw) and torch.equal(alone.alpha_c.raw, full.alpha_c.raw)
    assert all(torch.equal(p, q) for p, q in zip(alone.arm_actor.parameters(), arm_before, strict=True))
    assert float(m_alone["loss/gripper"]) == float(m_full["loss/gripper"])
    assert "loss/arm" not in m_alone and "entropy/arm" not in m_alone


def test_the_joint_critics_gripper_step_computes_every_loss():
    core = tiny_core(method="harc_joint")
    assert core.method.gripper_losses(core, core.actor_batch(to_torch(hand_batch(), core.device))) is None
