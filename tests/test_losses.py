"""HARC losses (DESIGN §3.2, §3.3) against independent numpy / loop computations written here."""

import numpy as np
import pytest
import torch

from harc_marl.agents.core import to_torch
from tests.agent_fixtures import hand_batch, softmax, tiny_core, to_np


def joint_core(*args, **kw):
    """HARC's joint critic (`harc_joint`, the paper's) with lambda_g = 1 for both actors unless a test sets it."""
    return tiny_core(*args, **{"method": "harc_joint", "grasp_value_coef": 1.0, "arm_grasp_value_coef": 1.0, **kw})


def _member_q(critic, z, a_c, head, member, opts=None, phi=None):
    """Q-values (B, 3) of one head's member, read from the critic's raw output: one call per gripper
    action with a one-hot input (`critic_gripper_input="input"`), else its three outputs; the residual
    grasp head adds -Phi(s)."""
    if opts is not None and opts.critic_gripper_input == "input":
        cols = []
        for d in range(3):
            onehot = torch.zeros(z.shape[0], 3)
            onehot[:, d] = 1.0
            cols.append(to_np(critic(z, torch.cat([a_c, onehot], -1))[head, member, :, 0]))
        q = np.stack(cols, -1)
    else:
        q = to_np(critic(z, a_c)[head, member])
    if opts is not None and opts.grasp_head == "residual" and head == 1:
        q = q - to_np(phi)[:, None]
    return q


@pytest.mark.parametrize(
    "flags",
    [
        {},
        {"entropy_backup": True},
        {"bootstrap_truncation": False},
        {"terminal_potential_zero": True},
        {"grasp_reward_coef": 0.5},
        {"grasp_head": "residual"},
        {"critic_gripper_input": "input"},
        {"next_gripper_value": "policy_greedy"},
        {"next_gripper_value": "critic_greedy", "grasp_value_coef": 0.5},
        {"grasp_head": "residual", "critic_gripper_input": "input", "next_gripper_value": "critic_greedy"},
    ],
)
def test_harc_critic_loss_matches_independent_computation(flags):
    core = joint_core(**flags)
    cfg, opts = core.cfg, core.method.options
    b = to_torch(hand_batch(), core.device)
    torch.manual_seed(1)
    losses, _ = core.method.critic_loss(core, core.critic_batch(b))

    torch.manual_seed(1)  # replay the same next-action sample
    spec = core.spec
    with torch.no_grad():
        nf = core.encode(b["next_obs"])
        a_next, logp_next = core.arm_actor.sample(core.cat(nf, spec.arm_keys))
        logits = to_np(core.gripper(core.cat(nf, spec.gripper_keys)))
        z_next = core.cat(core.encode(b["next_obs"], target=True), spec.all_keys)
        z = core.cat(core.encode(b["obs"]), spec.all_keys)
        crit, tcrit = core.critics["critic"], core.target_critics["critic"]
        alpha_c, alpha_d = float(core.alpha_c()), float(core.alpha_d())
        logp_next = to_np(logp_next)
        n = len(b["a_d"])
        expected = {}

        def m_of(h, j):  # min over members of the target critic at (s'_j, a'_j): (3,)
            return np.min(
                [
                    _member_q(tcrit, z_next, a_next, h, e, opts, b["next_potential"])[j]
                    for e in range(cfg.ensemble_size)
                ],
                axis=0,
            )

        for h, head in enumerate(("task", "grasp")):
            total = 0.0
            for i in range(cfg.ensemble_size):
                q_online = _member_q(crit, z, b["a_c"], h, i, opts, b["potential"])
                for j in range(n):
                    p = softmax(logits[j])
                    logp = np.log(p)
                    m = m_of(h, j)
                    if opts.next_gripper_value != "expected":  # a one-hot greedy backup, no entropy term
                        score = (
                            p
                            if opts.next_gripper_value == "policy_greedy"
                            else m_of(0, j) + cfg.grasp_value_coef * m_of(1, j)
                        )
                        p = np.eye(3)[int(np.argmax(score))]
                        logp = np.zeros(3)
                    term, trunc = float(b["terminated"][j]), float(b["truncated"][j])
                    mask = 1.0 - term if cfg.bootstrap_truncation else 1.0 - max(term, trunc)
                    if head == "task":
                        v = sum(p[d] * (m[d] - alpha_d * logp[d]) for d in range(3))
                        if opts.entropy_backup:
                            v -= alpha_c * logp_next[j]
                        r = float(b["r_task"][j])
                    else:
                        v = sum(p[d] * m[d] for d in range(3))
                        phi_next = float(b["next_potential"][j]) * (
                            0.0 if cfg.terminal_potential_zero and term else 1.0
                        )
                        r = cfg.grasp_reward_coef * (cfg.gamma * phi_next - float(b["potential"][j])) + float(
                            b["switch_penalty"][j]
                        )
                    y = r + cfg.gamma * mask * v
                    total += (q_online[j, int(b["a_d"][j])] - y) ** 2
            expected[head] = total / (cfg.ensemble_size * n)
    assert float(losses["critic_task"]) == pytest.approx(expected["task"], rel=1e-4, abs=1e-6)
    assert float(losses["critic_grasp"]) == pytest.approx(expected["grasp"], rel=1e-4, abs=1e-6)


@pytest.mark.parametrize(
    "flags",
    [
        {},
        {"actor_ensemble_agg": "min"},
        {"grasp_value_coef": 0.3},
        {"arm_grasp_value_coef": 0.0},
        {"arm_grasp_value_coef": 0.2, "grasp_value_coef": 0.7, "arm_objective": "executed"},
        {"grasp_head": "residual", "critic_gripper_input": "input"},
    ],
)
def test_harc_actor_and_temperature_losses_match_independent_computation(flags):
    core = joint_core(**flags)
    cfg, spec, opts = core.cfg, core.spec, core.method.options
    b = to_torch(hand_batch(), core.device)
    torch.manual_seed(2)
    losses, _ = core.method.actor_losses(core, core.actor_batch(b))
    torch.manual_seed(2)
    with torch.no_grad():
        f = core.encode(b["obs"])
        a_c, logp_c = core.arm_actor.sample(core.cat(f, spec.arm_keys))
        logits = to_np(core.gripper(core.cat(f, spec.gripper_keys)))
        z = core.cat(f, spec.all_keys)
        crit = core.critics["critic"]
        q = np.stack(
            [
                np.stack([_member_q(crit, z, a_c, h, i, opts, b["potential"]) for i in range(cfg.ensemble_size)])
                for h in range(2)
            ]
        )  # (H, E, B, 3)
        alpha_c, alpha_d = float(core.alpha_c()), float(core.alpha_d())
    logp_c = to_np(logp_c)
    n = q.shape[2]
    arm = grip = ent_d = 0.0
    for j in range(n):
        p = softmax(logits[j])
        mix, arm_mix = np.zeros(3), np.zeros(3)
        for d in range(3):
            heads = []
            for h in range(2):
                vals = [q[h, i, j, d] for i in range(cfg.ensemble_size)]
                heads.append(np.mean(vals) if cfg.actor_ensemble_agg == "mean" else np.min(vals))
            mix[d] = heads[0] + cfg.grasp_value_coef * heads[1]
            arm_mix[d] = heads[0] + cfg.arm_grasp_value_coef * heads[1]
        if opts.arm_objective == "executed":
            arm += alpha_c * logp_c[j] - arm_mix[int(b["a_d"][j])]
        else:
            arm += alpha_c * logp_c[j] - sum(p[d] * arm_mix[d] for d in range(3))
        grip += sum(p[d] * (alpha_d * np.log(p[d]) - mix[d]) for d in range(3))
        ent_d += -sum(p[d] * np.log(p[d]) for d in range(3))
    ent_c = -logp_c.mean()
    assert float(losses["arm"]) == pytest.approx(arm / n, rel=1e-4, abs=1e-6)
    assert float(losses["gripper"]) == pytest.approx(grip / n, rel=1e-4, abs=1e-6)
    assert float(losses["alpha_c"]) == pytest.approx(alpha_c * (ent_c - cfg.target_entropy_c), rel=1e-4)
    assert float(losses["alpha_d"]) == pytest.approx(alpha_d * (ent_d / n - cfg.target_entropy_d), rel=1e-4)


def test_temperature_gradient_sign():
    """alpha falls when the entropy is below its target and rises above it (L = alpha (H - Hbar))."""
    core = joint_core(target_entropy_c=100.0, target_entropy_d=-100.0)  # H_c far below, H_d far above
    b = to_torch(hand_batch(), core.device)
    a_c0, a_d0 = float(core.alpha_c()), float(core.alpha_d())
    for _ in range(3):
        core.actor_step(b)
    assert float(core.alpha_c()) > a_c0
    assert float(core.alpha_d()) < a_d0


def test_no_hra_ablation_regresses_the_sum():
    core = tiny_core(method="harc_joint_no_hra")
    b = to_torch(hand_batch(), core.device)
    losses, _ = core.method.critic_loss(core, core.critic_batch(b))
    assert set(losses) == {"critic_total"}
    assert core.critics["critic"].heads == ("total",)


def test_arm_log_prob_matches_change_of_variables():
    """tanh-Gaussian log-density: log N(u) - sum log(1 - tanh(u)^2), checked in numpy."""
    core = joint_core()
    x = torch.randn(5, core.encoder.dim(core.spec.arm_keys))
    torch.manual_seed(3)
    a, logp = core.arm_actor.sample(x)
    mean, log_std = (to_np(t) for t in core.arm_actor.distribution(x))
    u = np.arctanh(np.clip(to_np(a), -1 + 1e-7, 1 - 1e-7))
    std = np.exp(log_std)
    ref = (-0.5 * ((u - mean) / std) ** 2 - log_std - 0.5 * np.log(2 * np.pi) - np.log(1 - np.tanh(u) ** 2)).sum(-1)
    np.testing.assert_allclose(to_np(logp), ref, rtol=1e-3, atol=1e-3)


def test_residual_grasp_head_shifts_values_by_minus_phi_only():
    """`grasp_head="residual"`: the same network, the grasp head's values lowered by Phi(s), the task head's
    unchanged, and no effect on the actors' gradients (a per-state constant)."""
    direct, residual = joint_core(), joint_core(grasp_head="residual")
    residual.load_state_dict(direct.state_dict())
    b = to_torch(hand_batch(), direct.device)
    z = direct.cat(direct.encode(b["obs"]), direct.spec.all_keys)
    qd = direct.method.q_values(direct, direct.critics["critic"], z, b["a_c"], b["potential"])
    qr = residual.method.q_values(residual, residual.critics["critic"], z, b["a_c"], b["potential"])
    torch.testing.assert_close(qr[0], qd[0])
    torch.testing.assert_close(qr[1], qd[1] - b["potential"][None, :, None].expand_as(qd[1]))
    grads = []
    for core in (direct, residual):
        torch.manual_seed(5)
        losses, _ = core.method.actor_losses(core, core.actor_batch(b))
        core.arm_actor.zero_grad()
        losses["arm"].backward()
        grads.append(torch.cat([p.grad.flatten() for p in core.arm_actor.parameters()]))
    torch.testing.assert_close(grads[0], grads[1])


def test_gripper_update_every_schedules_the_gripper_apart_from_the_arm():
    """`gripper_update_every=1`: the gripper actor and alpha_d step every critic step, the arm every 4th."""
    core = joint_core(gripper_update_every=1, actor_update_every=4, utd=4)
    batch = hand_batch()
    arm0 = [p.detach().clone() for p in core.arm_actor.parameters()]
    grip0 = [p.detach().clone() for p in core.gripper.parameters()]
    core.update(lambda: batch)  # one iteration = 4 critic steps
    assert any(not torch.equal(a, p) for a, p in zip(arm0, core.arm_actor.parameters(), strict=True))
    assert any(not torch.equal(a, p) for a, p in zip(grip0, core.gripper.parameters(), strict=True))
    assert core.actor_steps == 4  # the gripper's four steps, the arm's one among them
    only_gripper = joint_core(gripper_update_every=1, actor_update_every=4)
    before = [p.detach().clone() for p in only_gripper.arm_actor.parameters()]
    b = to_torch(batch, only_gripper.device)
    only_gripper.actor_step(b, arm=False, gripper=True)
    assert all(torch.equal(a, p) for a, p in zip(before, only_gripper.arm_actor.parameters(), strict=True))


def test_gripper_joint_obs_feeds_the_gripper_both_agents_features():
    """`gripper_joint_obs`: the gripper actor reads every key (as HIL-SERL's does); its losses use them."""
    own, joint = joint_core(), joint_core(gripper_joint_obs=True)
    spec = own.spec
    assert own.method.gripper_input_keys(spec) == tuple(sorted(spec.gripper_keys))
    assert joint.method.gripper_input_keys(spec) == spec.all_keys
    assert joint.gripper.net[0].in_features == joint.encoder.dim(spec.all_keys)
    b = to_torch(hand_batch(), joint.device)
    torch.manual_seed(4)
    losses, _ = joint.method.actor_losses(joint, joint.actor_batch(b))
    with torch.no_grad():
        f = joint.encode(b["obs"])
    torch.manual_seed(4)
    joint.arm_actor.sample(joint.cat(f, spec.arm_keys))
    p = torch.softmax(joint.gripper(joint.cat(f, spec.all_keys)), -1)
    assert torch.isfinite(losses["gripper"]) and p.shape == (6, 3)
    from harc_marl.agents.policy import Policy
    from harc_marl.config import AgentConfig

    policy = Policy(spec, AgentConfig(**{**joint.cfg.__dict__}))
    policy.load_weights(joint.actor_weights(), 0)
    obs = {k: np.zeros(s, np.float32) for k, s in spec.obs_shapes.items()}
    a_c, a_d = policy.act({k: obs[k] for k in spec.arm_keys}, {k: obs[k] for k in spec.gripper_keys})
    assert a_d in (0, 1, 2)  # the policy joins both agents' observations for the gripper
