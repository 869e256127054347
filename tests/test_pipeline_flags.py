"""The shared pipeline's flags (DESIGN §3.4, §3.6): each one changes what the learner computes, or is
refused by a method that has no place for it (never silently ignored); REDQ targets, critic norms,
a higher UTD with the actors' schedule kept, the operator's schedule, and the learner-metric means."""

import dataclasses

import numpy as np
import pytest
import torch

from harc_marl.agents import AgentCore
from harc_marl.agents.core import to_torch
from harc_marl.agents.methods import METHOD_TABLE, apply_presets, ignored_fields, make_method
from harc_marl.config import OperatorConfig
from harc_marl.hil.operator import ScriptedOperator
from harc_marl.runtime.metrics import MetricMeans
from tests.agent_fixtures import JOINT_OPTIONS, STATE_SPEC, hand_batch, tiny_config

# an alternative value for every AgentConfig field that shapes the losses
ALTERNATIVES = {
    "gamma": 0.9,
    "ensemble_size": 3,
    "target_subset": 1,
    "norm": "layer",
    "critic_norm": "none",
    "target_entropy_c": -1.0,
    "target_entropy_d": 0.5,
    "grasp_value_coef": 0.5,
    "arm_grasp_value_coef": 0.5,
    "grasp_head": "residual",
    "arm_objective": "executed",
    "critic_gripper_input": "input",
    "next_gripper_value": "policy_greedy",
    "gripper_joint_obs": True,
    "grasp_reward_coef": 0.5,
    "entropy_backup": True,
    "actor_ensemble_agg": "min",
    "terminal_potential_zero": True,
    "grasp_head_input": "wrist",
    "bootstrap_truncation": False,
    "gripper_entropy_backup": False,
    "gripper_objective": "executed",
    "critic_trunk": "shared",
    "intervention_penalty": 0.5,
    "arm_bc_coef": 0.5,
}


def _losses(cfg) -> dict[str, float]:
    torch.manual_seed(0)
    core = AgentCore(STATE_SPEC, cfg)
    with torch.no_grad():  # targets apart from the online critics, so every target choice shows
        for p in core.target_critics.parameters():
            p.add_(0.05 * torch.randn_like(p))
    b = to_torch(hand_batch(), core.device)
    torch.manual_seed(1)
    critic, _ = core.method.critic_loss(core, core.critic_batch(b))
    actor, _ = core.actor_losses(core.actor_batch(b))  # the method's and the shared pipeline's
    return {k: float(v.detach()) for k, v in {**critic, **actor}.items()}


@pytest.mark.parametrize("method", list(METHOD_TABLE))
def test_every_loss_flag_changes_the_losses_or_is_refused(method):
    base = apply_presets(tiny_config(method=method))
    reference = _losses(base)
    presets = dict(METHOD_TABLE[method].presets)
    for field, value in ALTERNATIVES.items():
        if field in presets or (field in JOINT_OPTIONS and "joint" in presets):
            continue  # the method is defined with it
        if field in JOINT_OPTIONS:  # the joint critic's own options: the `joint` dict
            cfg = dataclasses.replace(base, joint={**base.joint, field: value})
        else:
            cfg = dataclasses.replace(base, **{field: value})
        if (
            cfg.joint
            and "joint" in ignored_fields(cfg)
            or field in ignored_fields(cfg)
            or field in ignored_fields(base)
        ):
            with pytest.raises(ValueError, match=field):
                make_method(cfg)
            continue
        if field in ("grasp_head", "grasp_head_input") and METHOD_TABLE[method].kwargs == (("decomposed", False),):
            with pytest.raises(ValueError, match=f"joint option {field} does not apply"):
                make_method(cfg)  # one head: no grasp head to choose for
            continue
        changed = _losses(cfg)
        assert changed != reference, f"{method}: {field}={value!r} leaves every loss unchanged"


@pytest.mark.parametrize("method", ["harc", "hilserl"])
def test_the_arm_bc_term_pulls_the_arm_mean_toward_the_expert_rows_only(method):
    """arm_bc_coef: beta x the mean over expert rows (demo buffer's, intervened) of the per-dimension squared
    gap of the arm's mean action to a_c, added to the arm's loss for every method (DESIGN §3.6)."""
    torch.manual_seed(0)
    cfg = apply_presets(tiny_config(method=method, arm_bc_coef=0.5))
    core = AgentCore(STATE_SPEC, cfg)
    raw = hand_batch()
    raw["intervened"][4] = True  # rows 0-2 from the demo buffer, row 4 an intervention in the policy buffer
    b = to_torch(raw, core.device)
    lb = core.actor_batch(b)
    losses, _ = core.actor_losses(lb)
    with torch.no_grad():
        mean, _ = core.arm_actor.sample(lb.obs.arm, deterministic=True)
    gap = ((mean - b["a_c"]) ** 2).mean(-1).numpy()
    assert float(losses["arm_bc"].detach()) == pytest.approx(0.5 * gap[[0, 1, 2, 4]].mean(), rel=1e-5)
    other = {**raw, "a_c": raw["a_c"].copy()}
    other["a_c"][[3, 5]] = 0.9  # the policy's own rows do not count
    again, _ = core.actor_losses(core.actor_batch(to_torch(other, core.device)))
    assert float(again["arm_bc"]) == pytest.approx(float(losses["arm_bc"]), rel=1e-6)
    core.actor_step(b)  # one step lowers it: the term has a gradient into the arm actor
    after, _ = core.actor_losses(core.actor_batch(b))
    assert float(after["arm_bc"]) < float(losses["arm_bc"])
    no_rows = {**raw, "from_demo": np.zeros(6, np.bool_), "intervened": np.zeros(6, np.bool_)}
    assert float(core.actor_losses(core.actor_batch(to_torch(no_rows, core.device)))[0]["arm_bc"]) == 0.0
    with pytest.raises(ValueError, match="from_demo"):
        core.actor_losses(core.actor_batch(to_torch({k: v for k, v in raw.items() if k != "from_demo"}, "cpu")))


def test_mixed_batches_mark_the_demo_buffer_rows():
    from harc_marl.data.replay import MixedSampler, ReplayBuffer

    spec = {"x": ((1,), np.float32)}
    bufs = [ReplayBuffer(8, spec), ReplayBuffer(8, spec)]
    fields = {"a_c": np.zeros(6, np.float32), "a_d": 1, "potential": 0.0, "next_potential": 0.0}
    fields.update(switch_penalty=0.0, terminated=False, truncated=False, intervened=False)
    for value, buf in zip((1.0, 2.0), bufs, strict=True):
        buf.start_episode({"x": np.full(1, value, np.float32)})
        for _ in range(3):
            buf.add({"x": np.full(1, value, np.float32)}, r_task=0.0, **fields)
    batch = MixedSampler(*bufs, 4, 0.5, np.random.default_rng(0)).sample()
    assert batch["from_demo"].tolist() == (batch["obs"]["x"][:, 0] == 1.0).tolist() == [True, True, False, False]


def test_target_subset_takes_the_min_over_random_members():
    core = AgentCore(STATE_SPEC, tiny_config(ensemble_size=5, target_subset=2))
    torch.manual_seed(3)
    got = core.target_members()
    torch.manual_seed(3)
    assert torch.equal(got, torch.randperm(5)[:2])
    q = torch.randn(2, 5, 7, 3)
    assert torch.equal(core.target_min(q[:, got]), q[:, got].min(dim=1).values)
    assert AgentCore(STATE_SPEC, tiny_config(ensemble_size=5)).target_members() is None  # 0: all five
    assert AgentCore(STATE_SPEC, tiny_config(ensemble_size=2, target_subset=2)).target_members() is None
    with pytest.raises(ValueError, match="target_subset"):
        from harc_marl.config import RunConfig, validate

        validate(RunConfig(agent=tiny_config(ensemble_size=2, target_subset=3)))


SUBSET_FORMS = [
    ("harc", {}),
    ("hilserl", {}),
    ("harc_joint", {}),
    ("harc_joint", {"critic_trunk": "shared"}),
    ("harc_joint", {"critic_gripper_input": "input"}),
]


@pytest.mark.parametrize("method, extra", SUBSET_FORMS)
def test_a_target_at_its_drawn_members_is_the_full_targets_min_over_them(method, extra, monkeypatch):
    """The target critic evaluated at the drawn members only gives the losses of evaluating every member
    and taking the min over the drawn ones (the same draws, the same values): the subset saves only cost."""
    from harc_marl.agents.nets import Critic

    cfg = apply_presets(tiny_config(method=method, ensemble_size=4, target_subset=2, **extra))
    picked = _losses(cfg)
    full_forward = Critic.forward

    def every_member_then_pick(self, z, a_c, num_heads=None, members=None):
        q = full_forward(self, z, a_c, num_heads)
        return q if members is None else q.index_select(1, members)

    monkeypatch.setattr(Critic, "forward", every_member_then_pick)
    everything = _losses(cfg)
    assert picked.keys() == everything.keys()
    for name in picked:
        assert picked[name] == pytest.approx(everything[name], rel=1e-6, abs=1e-7), name
    monkeypatch.undo()
    assert _losses(dataclasses.replace(cfg, target_subset=0)) != picked  # the draw itself matters


@pytest.mark.parametrize("kind, params", [("none", 0), ("rms", 1), ("layer", 2)])
def test_critic_norm_sets_the_critics_norm_only(kind, params):
    torch.manual_seed(0)
    core = AgentCore(STATE_SPEC, tiny_config(critic_norm=kind))
    norms = [m for m in core.critics.modules() if type(m).__name__ == "EnsembleNorm"]
    assert norms and all(m.kind == kind for m in norms)
    assert all(sum(p is not None for p in (m.weight, m.bias)) == params for m in norms)
    actor_norms = {type(m).__name__ for m in core.arm_actor.modules()}
    assert "RMSNorm" in actor_norms  # the actors keep `norm`


def test_utd_above_two_keeps_the_actor_schedule():
    """UTD 6 with actors every 12th critic step: one actor update per two iterations, as at UTD 2 / every 4th."""
    torch.manual_seed(0)
    core = AgentCore(STATE_SPEC, tiny_config(utd=6, actor_update_every=12))
    for _ in range(4):
        core.update(lambda: hand_batch())
    assert (core.critic_steps, core.actor_steps, core.iterations) == (24, 2, 4)


class _Expert:
    def __init__(self):
        self.resets = 0

    def reset(self):
        self.resets += 1

    def act(self):
        return {"arm": np.zeros(6, np.float32), "gripper": 1}


def _progressing(step: int) -> dict:
    return {"progress": 0.1 * step, "object_in_workspace": 1.0, "stage": 0}


def test_deadline_hands_the_last_steps_to_the_operator():
    op = ScriptedOperator(
        _Expert(), OperatorConfig(patience=50, takeover=10, loss_patience=3, deadline=3), max_steps=10
    )
    op.reset()
    taken = [op.act(_progressing(i)) is not None for i in range(10)]
    assert taken == [False] * 7 + [True] * 3  # a policy that progresses still gets the last 3 steps taken
    assert op.used == 3 and op.expert.resets == 1
    with pytest.raises(ValueError, match="max_steps"):
        ScriptedOperator(_Expert(), OperatorConfig(patience=5, takeover=5, loss_patience=3, deadline=3))


def test_success_floor_lowers_the_patience_until_the_episodes_succeed():
    cfg = OperatorConfig(deadline=0, patience=20, takeover=10, loss_patience=3, success_floor=0.5, floor_patience=4)
    op = ScriptedOperator(_Expert(), cfg, max_steps=50)
    op.reset()
    assert op.rule.patience == 4  # no episode yet: below the floor
    for success in (True, False, True):
        op.end_episode(success)
    op.reset()
    assert op.rule.patience == 20  # 2 of 3 succeeded
    stuck = {"progress": 0.0, "object_in_workspace": 1.0, "stage": 0}
    assert [op.act(stuck) is not None for _ in range(22)].index(True) == 20
    op.end_episode(False)
    op.end_episode(False)
    op.reset()
    assert op.rule.patience == 4  # 2 of 5
    state = op.state_dict()
    other = ScriptedOperator(_Expert(), cfg, max_steps=50)
    other.load_state_dict(state)
    assert other.rule.patience == 4 and other.outcomes == op.outcomes
    assert ScriptedOperator.FLOOR_WINDOW == 20
    for _ in range(30):
        op.end_episode(True)
    assert len(op.outcomes) == 20


def test_floor_deadline_takes_the_last_steps_only_while_the_episodes_fall_short_of_the_floor():
    cfg = OperatorConfig(patience=50, takeover=10, loss_patience=3, deadline=2, success_floor=0.5, floor_deadline=6)
    op = ScriptedOperator(_Expert(), cfg, max_steps=10)
    op.reset()  # no episode yet: below the floor, the operator finishes the last 6 steps
    assert [op.act(_progressing(i)) is not None for i in range(10)] == [False] * 4 + [True] * 6
    op.end_episode(True)
    op.reset()  # 1 of 1 succeeded: the deadline as set, 2
    assert [op.act(_progressing(i)) is not None for i in range(5)] == [False] * 5
    state = op.state_dict()
    for _ in range(2):
        op.end_episode(False)
    resumed = ScriptedOperator(_Expert(), cfg, max_steps=10)
    resumed.load_state_dict(state)  # mid-episode: the episode keeps the deadline it started with
    assert [resumed.act(_progressing(i)) is not None for i in range(5, 10)] == [False] * 3 + [True] * 2
    op.reset()  # 1 of 3
    assert op.deadline == 6
    with pytest.raises(ValueError, match="max_steps"):
        ScriptedOperator(
            _Expert(), OperatorConfig(patience=5, takeover=5, loss_patience=3, deadline=0, floor_deadline=3)
        )
    from harc_marl.config import RunConfig, validate

    for field, value in (("floor_deadline", 150), ("floor_patience", 5)):
        cfg = RunConfig()
        setattr(cfg.operator, field, value)
        with pytest.raises(ValueError, match=f"{field} apply below success_floor"):
            validate(cfg)
        cfg.operator.success_floor = 0.8
        validate(cfg)


def test_learner_metric_means_count_each_metric_on_its_own_iterations():
    """Actor metrics come every 2nd iteration at UTD 2 / actors every 4th: their mean is not halved."""
    means = MetricMeans()
    for i in range(6):
        means.add({"loss/critic": 1.0 * i, **({"alpha_c": 0.2} if i % 2 else {})})
    got = means.means()
    assert got["alpha_c"] == pytest.approx(0.2) and got["loss/critic"] == pytest.approx(2.5)
    means.reset()
    assert means.means() == {} and means.iterations == 0


@pytest.mark.parametrize("method", ["harc", "harc_joint", "hilserl"])
def test_diagnostics_are_logged_and_never_change_training(method):
    def run(every: int):
        torch.manual_seed(0)
        spec = dataclasses.replace(STATE_SPEC, gripper_command=True)
        core = AgentCore(spec, apply_presets(tiny_config(method=method, diagnostics_every=every)))
        seeds = iter(range(100))
        metrics = [core.update(lambda: hand_batch(seed=next(seeds))) for _ in range(3)]
        return core, metrics

    quiet, _ = run(0)
    probed, metrics = run(1)
    for a, b in zip(quiet.state_dict().values(), probed.state_dict().values(), strict=True):
        assert torch.equal(a, b)  # the probes draw no random numbers and touch no weights
    m = metrics[-1]
    assert 0.0 <= float(m["diag/flip_prob"]) <= 1.0 and 0.0 <= float(m["diag/flip_rate_data"]) <= 1.0
    if method != "hilserl":
        assert float(m["diag/grasp_task_grad_ratio"]) > 0
        assert "diag/partner_swap" in m and float(m["diag/partner_swap_abs"]) >= abs(float(m["diag/partner_swap"]))
        assert float(m["diag/gripper_entropy_in_target"]) > 0
        assert 0.0 <= float(m["diag/gripper_agree"]) <= 1.0
    else:  # its gripper is the argmax of its own critic: nothing to agree with
        assert "diag/gripper_agree" not in m


def test_gripper_agree_is_the_share_of_states_where_the_actor_picks_its_critics_argmax():
    torch.manual_seed(0)  # the networks' initialisation: a critic whose argmax differs across the batch
    core = AgentCore(STATE_SPEC, tiny_config(method="harc", diagnostics_every=1))
    b = hand_batch(seed=0)
    with torch.no_grad():
        feats = core.features(to_torch(b, core.device)["obs"])
        values = core.method.gripper_values(core, feats)
        core.gripper.net[-1].weight.zero_()  # the actor's logits: a constant preference for close
        core.gripper.net[-1].bias.copy_(torch.tensor([0.0, 0.0, 1.0]))
    expected = (values.argmax(-1) == 2).float().mean()
    assert 0.0 < float(expected) < 1.0  # the critic picks close at some states only: the share is read, not a constant
    assert float(core.diagnostics(to_torch(b, core.device))["diag/gripper_agree"]) == pytest.approx(float(expected))


def test_partner_swap_compares_the_current_gripper_with_the_data_next_action():
    from harc_marl.agents.hybrid import HybridActors

    p = torch.tensor([[0.5, 0.5, 0.0], [0.0, 0.0, 1.0]])
    q = torch.tensor([[1.0, 3.0, 5.0], [1.0, 2.0, 4.0]])
    b = {"has_next": torch.tensor([1.0, 0.0]), "next_a_d": torch.tensor([2, 0])}
    out = HybridActors.partner_swap(b, p, q)  # row 0: V = 2 vs Q(close) = 5; row 1 has no next action
    assert float(out["diag/partner_swap"]) == pytest.approx(-3.0) and float(out["diag/partner_swap_abs"]) == 3.0


def test_data_next_gripper_value_backs_up_the_stored_action():
    core = AgentCore(STATE_SPEC, tiny_config(method="harc_joint", next_gripper_value="data"))
    p = torch.full((6, 3), 1 / 3)
    b = to_torch(hand_batch(), core.device)
    weights, entropy = core.method.next_gripper_weights(core, p, p.log(), None, b)
    has = b["has_next"].bool()
    assert torch.equal(weights[has].argmax(-1), b["next_a_d"][has]) and torch.all(weights[has].max(-1).values == 1)
    assert torch.allclose(weights[~has], p[~has]) and torch.all(entropy[has] == 0) and torch.all(entropy[~has] > 0)


def test_shared_trunk_gives_every_head_one_mlp_per_member():
    from harc_marl.agents.nets import Critic

    torch.manual_seed(0)
    shared = Critic(5, 2, ("task", "grasp"), 3, 8, 3, "rms", shared_trunk=True)
    separate = Critic(5, 2, ("task", "grasp"), 3, 8, 3, "rms")
    assert shared.net.l1.weight.shape[0] == 3 and separate.net.l1.weight.shape[0] == 6
    z, a = torch.randn(4, 5), torch.randn(4, 2)
    q = shared(z, a)
    assert q.shape == separate(z, a).shape == (2, 3, 4, 3)
    flat = shared.net(torch.cat([z, a], -1))  # (E, B, H * 3): head h is columns 3h .. 3h + 2
    assert torch.equal(q[1, 2], flat[2, :, 3:6]) and torch.equal(shared(z, a, 1), q[:1])


def test_release_guard_keeps_the_gripper_closed_on_a_held_object_off_its_goal():
    op = ScriptedOperator(
        _Expert(),
        OperatorConfig(deadline=0, patience=50, takeover=5, loss_patience=3, guard_release=True),
        max_steps=50,
    )
    op.reset()
    arm = np.full(6, 0.3, np.float32)
    held_off = {"progress": 0.5, "object_in_workspace": 1.0, "stage": 1, "over_goal": 0.0}
    fixed = op.correct(held_off, {"arm": arm, "gripper": 0})
    assert fixed["gripper"] == 1 and fixed["arm"] is arm and op.used == 1  # stays closed, the arm as it was
    assert op.correct({**held_off, "over_goal": 1.0}, {"arm": arm, "gripper": 0}) is None  # over the goal
    assert op.correct({**held_off, "stage": 2}, {"arm": arm, "gripper": 0}) is None  # nothing held
    assert op.correct({**held_off, "stage": 3}, {"arm": arm, "gripper": 0}) is not None  # block's second cube
    assert op.correct(held_off, {"arm": arm, "gripper": 2}) is None  # not an opening
    with pytest.raises(ValueError, match="over_goal"):
        op.correct({**held_off, "over_goal": float("nan")}, {"arm": arm, "gripper": 0})
    op.reset()  # a world that cannot say where its goal is: refused at the episode's first step
    with pytest.raises(ValueError, match="over_goal"):
        op.act({"progress": 0.0, "object_in_workspace": 1.0, "stage": 0})
    off = ScriptedOperator(
        _Expert(), OperatorConfig(deadline=0, patience=50, takeover=5, loss_patience=3), max_steps=50
    )
    assert off.act({"progress": 0.0, "object_in_workspace": 1.0, "stage": 0}) is None
    assert off.correct(held_off, {"arm": arm, "gripper": 0}) is None
    from harc_marl.config import RunConfig, validate

    for field, value in (("guard_release", True), ("deadline", 50), ("success_floor", 0.5)):
        cfg = RunConfig()
        setattr(cfg.operator, field, value)
        validate(cfg)  # the scripted operator has them
        cfg.train.operator = "none"
        with pytest.raises(ValueError, match=f"{field}: the scripted operator's"):
            validate(cfg)


def _expert_to_first_hold(env, expert) -> dict:
    """Reset with seed 1 and let the expert act until it holds the object and has moved it; that info."""
    _, infos = env.reset(seed=1)
    expert.reset()
    info = infos["arm"]
    while not (int(info["stage"]) % 2 == 1 and info["progress"] > 0):
        _, _, _, _, infos = env.step(expert.act())
        info = infos["arm"]
    return info


@pytest.mark.parametrize("env_id", ["tennis_ball_pnp_v0", "banana_pnp_v0", "pot_reset_v0", "block_relocation_v0"])
def test_over_goal_is_where_the_expert_lets_go_and_the_guard_holds_on_elsewhere(env_id):
    import envs

    env = envs.make(env_id)
    expert = envs.make_expert(env)
    info, releases = _expert_to_first_hold(env, expert), []
    assert info["over_goal"] == 0.0
    while env.agents:
        action = expert.act()
        if int(info["stage"]) % 2 == 1 and int(action["gripper"]) == 0:
            releases.append(info["over_goal"])
        _, _, _, _, infos = env.step(action)
        info = infos["arm"]
    assert info["is_success"] > 0.5 and releases and all(r == 1.0 for r in releases)  # the expert opens over it
    op = ScriptedOperator(
        _Expert(),
        OperatorConfig(deadline=0, patience=50, takeover=5, loss_patience=3, guard_release=True),
        max_steps=500,
    )
    for guard in (True, False):  # from the first held step, a policy that opens at once and keeps the arm still
        info = _expert_to_first_hold(env, expert)
        for _ in range(8):
            action = {"arm": np.zeros(6, np.float32), "gripper": np.int64(0)}
            fixed = op.correct(info, action) if guard else None
            _, _, _, _, infos = env.step(fixed or action)
            info = infos["arm"]
        assert env.task.is_grasped() == guard, guard
    env.close()


def test_the_actor_loop_files_a_corrected_step_as_an_intervention():
    from harc_marl.runtime.loop import ActorWorker, InProcessTransport

    class Env:
        agents: list = []

        def reset(self, seed=None):
            self.agents = ["arm", "gripper"]
            obs = {k: np.zeros(s, np.float32) for k, s in STATE_SPEC.obs_shapes.items()}
            info = {"stage": 1.0, "over_goal": 0.0, "progress": 0.0, "object_in_workspace": 1.0}
            return {"arm": obs, "gripper": obs}, {"arm": info}

        def step(self, action):
            self.executed = action["gripper"]
            obs, info = self.reset()
            self.steps = getattr(self, "steps", 0) + 1
            if self.steps == 3:  # the episode ends
                self.agents = []
            info = {**info["arm"], "reward_task": 0.0, "potential": 0.0, "next_potential": 0.0}
            info.update(switch_penalty=0.0, is_success=0.0)
            return obs, {"arm": 0.0}, {"arm": False}, {"arm": False}, {"arm": info}

    class Opens:  # a policy that always opens the gripper
        cfg, version = tiny_config(), 0

        def act(self, arm_obs, gripper_obs, greedy_gripper=False):
            return np.zeros(6, np.float32), 0

    for guard, executed in ((True, 1), (False, 0)):
        op = ScriptedOperator(
            _Expert(),
            OperatorConfig(deadline=0, patience=50, takeover=5, loss_patience=3, guard_release=guard),
            max_steps=50,
        )
        transport, env = InProcessTransport(), Env()
        worker = ActorWorker(env, Opens(), op, transport, seed=0)
        worker.step()
        fields = transport.drain()[-1][2]
        assert (env.executed, fields["a_d"], fields["intervened"]) == (executed, executed, guard)
        assert worker.step() is None and worker.episode_corrected == (2 if guard else 0)
        record = worker.step()  # the third step ends the episode: its record counts the corrections
        assert record["corrected_steps"] == (3 if guard else 0) and record["intervention_rate"] == float(guard)


def test_the_intervention_penalty_falls_on_the_policy_step_before_a_takeover():
    from harc_marl.data.replay import ReplayBuffer

    buf = ReplayBuffer(10, {"x": ((1,), np.float32)})
    buf.start_episode({"x": np.zeros(1, np.float32)})
    fields = {"a_c": np.zeros(6, np.float32), "a_d": 1, "r_task": 0.0, "potential": 0.0, "next_potential": 0.0}
    fields.update(switch_penalty=0.0, terminated=False, truncated=False)
    for t, intervened in enumerate([False, False, True, True, False]):  # the operator takes over at step 2
        buf.add({"x": np.full(1, t + 1, np.float32)}, **{**fields, "intervened": intervened, "terminated": t == 4})
    batch = buf.transitions()
    assert batch["next_intervened"].tolist() == [False, True, True, False, False]
    b = to_torch(batch, torch.device("cpu"))
    assert AgentCore.takeover_steps(b).tolist() == [0.0, 1.0, 0.0, 0.0, 0.0]  # the policy's step 1 only
    core = AgentCore(STATE_SPEC, apply_presets(tiny_config(intervention_penalty=0.5)))
    hb = to_torch(hand_batch(), core.device)  # row 1: the operator took over at its s'
    r = core.critic_batch(hb)["r_task"]
    assert r.tolist() == [0.0, -0.5, 1.0, 0.0, 0.0, 1.0]
    assert core.critic_step(hb)["diag/takeover_share"].item() == pytest.approx(1 / 6)
    del hb["next_intervened"]
    with pytest.raises(ValueError, match="next_intervened"):
        core.critic_batch(hb)
    from harc_marl.config import RunConfig, validate

    cfg = RunConfig()
    cfg.agent.intervention_penalty, cfg.train.operator = 0.5, "none"
    with pytest.raises(ValueError, match="intervention_penalty falls on the steps before operator takeovers"):
        validate(cfg)
