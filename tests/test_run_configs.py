"""Run configs of every version load as the runs were made (config.json's `version`), and the
gripper-value probe reads a residual grasp head with its -Phi(s) term."""

import dataclasses
import inspect
import json
from pathlib import Path

import numpy as np
import pytest
import torch

import envs
from envs.pettingzoo_env import HarcParallelEnv
from harc_marl.agents import AgentCore
from harc_marl.agents.methods import apply_presets, make_method
from harc_marl.cli import load_script
from harc_marl.config import CONFIG_VERSION, AgentConfig, EnvConfig, RunConfig, validate
from tests.agent_fixtures import STATE_SPEC, random_obs, tiny_config
from trainers.common import REWARD_FIELDS

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = sorted((ROOT / "docs" / "results").rglob("config.json"))


def test_every_committed_run_config_builds_its_method():
    assert len(COMMITTED) >= 90  # the screening and comparison runs of docs/results
    for path in COMMITTED:
        cfg = RunConfig.from_dict(json.loads(path.read_text()))
        validate(cfg)
        make_method(cfg.agent)  # raises for a field its method has no place for


def _v1(method: str, **agent) -> dict:
    d = RunConfig().to_dict()
    d.pop("version")
    for name in ("arm_grasp_value_coef", "target_subset", "critic_norm"):
        d["agent"].pop(name)
    d["agent"].pop("grasp_value_coef")
    d["agent"].update(method=method, **agent)
    return d


def test_version_1_configs_get_the_values_they_were_run_with():
    old_harc = RunConfig.from_dict(_v1("harc")).agent  # HARC was the joint critic, lambda_g 1 in both actors
    assert (old_harc.method, old_harc.grasp_value_coef, old_harc.arm_grasp_value_coef) == ("harc_joint", 1.0, 1.0)
    indep = RunConfig.from_dict(_v1("harc_independent", grasp_value_coef=0.0)).agent  # one lambda_g for both
    assert (indep.method, indep.grasp_value_coef, indep.arm_grasp_value_coef) == ("harc", 0.0, 0.0)
    hil = RunConfig.from_dict(_v1("hilserl", grasp_value_coef=1.0)).agent  # HIL-SERL never read lambda_g
    assert (hil.method, hil.grasp_value_coef) == ("hilserl", AgentConfig().grasp_value_coef)
    no_hra = RunConfig.from_dict(_v1("harc_no_hra")).agent  # the joint critic's one-head form
    assert no_hra.method == "harc_joint_no_hra"
    v2 = RunConfig().to_dict()  # version 2 named the critic in a field of its own
    v2["version"], v2["agent"]["critic"] = 2, "joint"
    assert RunConfig.from_dict(v2).agent.method == "harc_joint"
    v2["agent"].update(critic="agents", method="harc_independent")
    assert RunConfig.from_dict(v2).agent.method == "harc"
    for agent in (old_harc, indep, hil, no_hra):
        make_method(apply_presets(agent))


def test_version_3_joint_fields_move_into_the_joint_dict():
    """Version 4 moved the joint critic's own choices from agent fields into `agent.joint`."""
    d = RunConfig(agent=AgentConfig(method="harc_joint")).to_dict()
    d["version"] = 3
    del d["agent"]["joint"]
    defaults = {"grasp_head": "direct", "next_gripper_value": "expected", "gripper_entropy_backup": True}
    d["agent"].update(defaults, arm_objective="executed", entropy_backup=False)
    agent = RunConfig.from_dict(d).agent
    assert agent.joint == {"arm_objective": "executed"}  # the defaults are dropped, what differs is kept
    assert make_method(agent).options.arm_objective == "executed"
    d["agent"].update(method="harc", arm_objective="expected")
    assert RunConfig.from_dict(d).agent.joint == {}  # a per-agent run carried only defaults
    make_method(RunConfig.from_dict(d).agent)


@pytest.mark.parametrize(
    "version, field, ran_with, task_default",
    [
        (5, "loss_patience", 3, 0),  # version 6: the repair delay a task default; older runs ran the rule's 3
        (7, "deadline", 0, -1),  # version 8: the deadline a task default; older runs' 0 (or none) means never
    ],
)
def test_operator_fields_that_became_task_defaults_keep_what_older_runs_ran(version, field, ran_with, task_default):
    """An older config without the field ran with `ran_with`, one with it keeps its number; a new run takes
    its task's."""
    d = RunConfig().to_dict()
    d["version"] = version
    del d["operator"][field]
    assert getattr(RunConfig.from_dict(d).operator, field) == ran_with
    d["operator"][field] = 20
    assert getattr(RunConfig.from_dict(d).operator, field) == 20
    assert getattr(RunConfig().operator, field) == task_default


def test_a_committed_block_run_without_a_deadline_loads_with_none():
    block = ROOT / "docs/results/screen_pipeline/runs/p_floor80/block_relocation_v0/harc/s0/config.json"
    assert RunConfig.from_dict(json.loads(block.read_text())).operator.deadline == 0


def test_configs_before_version_9_keep_the_critics_they_ran_with():
    """Version 9 made four critics with the target's min over two the default."""
    now = AgentConfig()
    assert (now.ensemble_size, now.target_subset, now.critic_matmul) == (4, 2, "float32")
    d = RunConfig().to_dict()
    d["version"] = 8
    for name in ("ensemble_size", "target_subset"):
        del d["agent"][name]
    old = RunConfig.from_dict(d).agent
    assert (old.ensemble_size, old.target_subset) == (2, 0)
    d["version"] = 9
    assert (RunConfig.from_dict(d).agent.ensemble_size, RunConfig.from_dict(d).agent.target_subset) == (4, 2)
    runs = ROOT / "docs" / "results" / "screen_pipeline" / "runs"
    for variant, expected in (("p_repair20", (2, 0, "float32")), ("p_r20_bf16", (2, 0, "bfloat16"))):
        agent = RunConfig.from_dict(
            json.loads((runs / variant / "banana_pnp_v0/harc/s0/config.json").read_text())
        ).agent
        assert (agent.ensemble_size, agent.target_subset, agent.critic_matmul) == expected, variant


def test_current_configs_round_trip_and_newer_ones_are_refused():
    cfg = RunConfig(agent=AgentConfig(grasp_value_coef=0.3, target_subset=2, ensemble_size=4))
    d = cfg.to_dict()
    assert d["version"] == CONFIG_VERSION
    assert RunConfig.from_dict(d).to_dict() == d
    with pytest.raises(ValueError, match="newer"):
        RunConfig.from_dict({**d, "version": CONFIG_VERSION + 1})


def test_gripper_value_probe_includes_minus_phi_of_a_residual_grasp_head():
    query = load_script(ROOT / "benchmarks" / "gripper_values.py").query
    torch.manual_seed(0)
    core = AgentCore(STATE_SPEC, tiny_config(method="harc_joint", grasp_head="residual")).eval()
    flat = random_obs(STATE_SPEC, 1, np.random.default_rng(0))
    obs = {"arm": {k: v[0] for k, v in flat.items()}, "gripper": {}}
    a_c = np.zeros(6, np.float32)
    q0, q7 = query(core, obs, a_c, 0.0), query(core, obs, a_c, 0.7)
    np.testing.assert_allclose(q7["Q_grasp"], q0["Q_grasp"] - 0.7, atol=1e-6)
    np.testing.assert_allclose(q7["Q_task"], q0["Q_task"])


def _outside(f) -> list:
    """Values just outside a field's limits (its metadata), of the field's type."""
    lo, hi, lo_in, hi_in = f.metadata["limits"]
    step = 1 if isinstance(f.default, int) else 1e-3
    out = []
    if lo != float("-inf"):
        out.append(type(f.default)(lo - step if lo_in else lo))
    if hi != float("inf"):
        out.append(type(f.default)(hi + step if hi_in else hi) if isinstance(f.default, int) else hi + step)
    return out


def test_every_field_limit_is_checked_and_names_its_field():
    checked = 0
    for section in ("agent", "train", "operator", "env"):
        for f in dataclasses.fields(getattr(RunConfig(), section)):
            if "limits" not in f.metadata:
                continue
            validate(RunConfig())  # the defaults lie inside
            for value in _outside(f):
                cfg = RunConfig()
                setattr(getattr(cfg, section), f.name, value)
                with pytest.raises(ValueError, match=f"^{f.name} must be "):
                    validate(cfg)
                checked += 1
    assert checked >= 45


def test_the_env_and_envconfig_share_one_set_of_defaults():
    """`envs.make(id)` and `python -m trainers.harc --env id` build the same env (docs/design.md §2.2)."""
    env_params = inspect.signature(HarcParallelEnv.__init__).parameters
    make_params = inspect.signature(envs.make).parameters
    for f in dataclasses.fields(EnvConfig):
        if f.name in env_params:
            assert env_params[f.name].default == f.default, f.name
        elif f.name in make_params:
            assert (make_params[f.name].default or "") == f.default, f.name
        else:
            assert f.name in REWARD_FIELDS, f"EnvConfig.{f.name} is not an argument of the env"


def test_runs_before_version_5_ran_the_classifier_without_confirmation(tmp_path):
    d = RunConfig().to_dict()
    d["version"] = 4
    del d["env"]["confirm_window"]
    assert RunConfig.from_dict(d).env.confirm_window == 0  # as they ran
    assert RunConfig().env.confirm_window == 20  # a new run confirms a classifier success
    from tests.test_success import rigged
    from trainers.common import success_detector

    cfg = RunConfig()
    cfg.env.reward, cfg.env.classifier = "classifier", rigged(tmp_path / "c.pt", 1.0)
    assert success_detector(cfg).confirm_window == 20  # the trainers build the detector with it
    cfg.env.confirm_window = 0
    assert success_detector(cfg).confirm_window == 0


def test_claim_frames_reach_the_classifier_detector_and_need_a_classifier(tmp_path):
    """claim_frames (10; 3 before config version 7) is the detector's streak length; a run without the
    classifier reward refuses another; an older classifier config without the field loads with the 3 it
    ran with, an older sim-reward one (which wrote 3, meaningless there) with the default."""
    from harc_marl.config import validate
    from harc_marl.hil.success import CLAIM_FRAMES
    from tests.test_success import rigged
    from trainers.common import success_detector

    assert RunConfig().env.claim_frames == CLAIM_FRAMES == 10  # config.py imports nothing of the package
    cfg = RunConfig()
    cfg.env.reward, cfg.env.classifier = "classifier", rigged(tmp_path / "c.pt", 1.0)
    d = {**cfg.to_dict(), "version": 6}
    del d["env"]["claim_frames"]
    assert RunConfig.from_dict(d).env.claim_frames == 3
    d["env"]["claim_frames"] = 5
    assert RunConfig.from_dict(d).env.claim_frames == 5
    d = {**RunConfig().to_dict(), "version": 6}
    d["env"]["claim_frames"] = 3  # what a version-6 sim run wrote
    validate(old := RunConfig.from_dict(d))
    assert old.env.claim_frames == 10
    assert RunConfig.from_dict(RunConfig().to_dict()).env.claim_frames == 10
    assert success_detector(cfg).consecutive == 10
    cfg.env.claim_frames = 3
    validate(cfg)
    assert success_detector(cfg).consecutive == 3
    plain = RunConfig()
    plain.env.claim_frames = 3
    with pytest.raises(ValueError, match="claim_frames .*needs --reward classifier"):
        validate(plain)
    plain.env.claim_frames = 0
    plain.env.reward, plain.env.classifier = "classifier", cfg.env.classifier
    with pytest.raises(ValueError, match="claim_frames"):
        validate(plain)
