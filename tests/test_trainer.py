"""The training loop end to end: CLI smoke run, exact resume, demos, interventions, bad input (DESIGN §3.5)."""

import json
import subprocess
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest
import torch

import envs
from harc_marl.agents import nets
from harc_marl.cli import load_script
from harc_marl.config import OperatorConfig
from harc_marl.data import checkpoint
from harc_marl.data.demos import DemoWriter, load_demos, read_header
from harc_marl.data.replay import MixedSampler, ReplayBuffer
from harc_marl.hil.operator import ScriptedOperator, task_defaults_for, with_task_defaults
from harc_marl.runtime.loop import InProcessTransport, Learner
from harc_marl.runtime.outcomes import FAILURES, OUTCOMES, episode_outcome
from tests.agent_fixtures import SMALL_RUN_FLAGS, STATE_SPEC, tiny_core
from trainers import harc as harc_cli
from trainers.common import REWARD_FIELDS, record_demos

SMALL = SMALL_RUN_FLAGS


def _benchmark(name: str):
    """Import benchmarks/<name>.py (a script folder, not a package)."""
    return load_script(Path("benchmarks") / f"{name}.py")


def _run(tmp: Path, *extra: str) -> dict:
    return harc_cli.main(["--out", str(tmp), *SMALL, *extra])


@pytest.fixture(scope="module")
def demo_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("demos") / "demos.npz"
    record_demos("tennis_ball_pnp_v0", 2, path, {"obs_mode": "state"}, verbose=False)
    return path


def test_cli_smoke_run_writes_a_complete_run_directory(tmp_path):
    run = tmp_path / "run"
    _run(
        run,
        "--steps",
        "300",
        "--training-starts",
        "100",
        "--num-demos",
        "2",
        "--eval-every",
        "200",
        "--eval-episodes",
        "2",
        "--log-every",
        "50",
        "--checkpoint-every",
        "150",
    )
    for name in ("config.json", "metrics.jsonl", "checkpoint.pt", "eval.json", "demos.npz"):
        assert (run / name).exists(), name
    assert any((run / "tb").iterdir())
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["train"]["steps"] == 300 and cfg["agent"]["method"] == "harc"
    records = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    kinds = {r["kind"] for r in records}
    assert {"episode", "learner", "eval"} <= kinds
    episode = next(r for r in records if r["kind"] == "episode")
    assert {"success", "intervention_rate", "episode_steps", "avg20/success", "max_stage"} <= set(episode)
    learner = next(r for r in records if r["kind"] == "learner")
    for key in (
        "bound/q_grasp_plus_phi",  # how far the grasp head breaks Q_grasp <= -Phi (DESIGN §3.3)
        "bound/q_grasp_plus_phi_above_0",
        "value/demo_start_task",  # the task value at the demos' first states
        "loss/critic_arm_task",  # HARC's default critics: the arm's and the gripper's, two heads each
        "loss/critic_arm_grasp",
        "loss/critic_gripper_task",
        "loss/critic_gripper_grasp",
        "q/task",
        "q/grasp",
        "alpha_c",
        "alpha_d",
        "entropy/arm",
        "entropy/gripper",
        "updates_per_s",
        "value/grasp_advantage",  # Q(close) - Q(stay) at the demos' grasps, its sign and its stability
        "value/grasp_advantage_positive",
        "diag/flip_prob",  # the learner's probes (DESIGN §5)
        "diag/flip_rate_data",
        "diag/grasp_task_grad_ratio",
        "diag/partner_swap",
        "diag/gripper_entropy_in_target",
    ):
        assert key in learner, key
    assert learner["critic_steps"] > 0
    later = [r for r in records if r["kind"] == "learner"][1:]
    assert later and all(0.0 <= r["value/grasp_advantage_sign_kept"] <= 1.0 for r in later)
    ev = json.loads((run / "eval.json").read_text())
    assert ev["eval_episodes"] == 2 and 0.0 <= ev["success_rate"] <= 1.0 and ev["env_steps"] == 300
    assert "success_rate_deterministic_arm" in ev
    outcomes = {k: v for k, v in ev.items() if k.startswith("outcome/")}
    assert set(outcomes) == {f"outcome/{k}" for k in OUTCOMES} and sum(outcomes.values()) == 2
    failures = {k: v for k, v in ev.items() if k.startswith("failure/")}
    assert set(failures) == {f"failure/{k}" for k in FAILURES}  # how each failed episode failed
    assert sum(failures.values()) == 2 - outcomes["outcome/success"]
    ck = checkpoint.load(run / "checkpoint.pt")  # weights_only=True
    assert ck["env_step"] == 300
    assert sorted(p.name for p in run.glob("*_buffer_*.npz")) == [  # only the latest checkpoint's buffers
        "demo_buffer_000000300.npz",
        "policy_buffer_000000300.npz",
    ]
    assert ck["buffers"]["policy"] == "policy_buffer_000000300.npz"
    with pytest.raises(SystemExit, match="already holds a run"):
        _run(run, "--steps", "10")
    from harc_marl.runtime.report import curve, plot_runs, read_metrics

    png = plot_runs({"harc": [run, run]}, tmp_path / "curves.png")
    assert png.stat().st_size > 10_000
    grid = np.array([0.0, 150.0, 300.0])
    values = curve(read_metrics(run), "avg20/episode_steps", grid)
    last = [r for r in records if r["kind"] == "episode"][-1]
    assert np.isnan(values[0])  # no episode has ended at step 0
    assert values[-1] == last["avg20/episode_steps"]  # the latest running average holds to the end


def test_resume_is_exact(tmp_path, demo_file):
    common = [
        "--training-starts",
        "30",
        "--eval-every",
        "0",
        "--eval-episodes",
        "1",
        "--checkpoint-every",
        "0",
        "--log-every",
        "0",
        "--demos",
        str(demo_file),
        "--sync-every",
        "3",
    ]
    straight, split = tmp_path / "straight", tmp_path / "split"
    _run(straight, "--steps", "120", *common)
    _run(split, "--steps", "60", *common)
    harc_cli.main(["--out", str(split), "--resume", "--steps", "120", "--no-progress", "--threads", "1"])
    a, b = checkpoint.load(straight / "checkpoint.pt"), checkpoint.load(split / "checkpoint.pt")
    assert a["env_step"] == b["env_step"] == 120
    for k, v in a["core"]["model"].items():
        assert torch.equal(v, b["core"]["model"][k]), k
    assert a["core"]["counters"] == b["core"]["counters"]
    ra = ReplayBuffer.load(straight / a["buffers"]["policy"])
    rb = ReplayBuffer.load(split / b["buffers"]["policy"])
    np.testing.assert_array_equal(ra.transitions()["a_c"], rb.transitions()["a_c"])
    with pytest.raises(SystemExit, match="cannot change"):
        harc_cli.main(["--out", str(split), "--resume", "--steps", "130", "--critic-lr", "0.1", "--no-progress"])
    # each start, fresh or resumed, recorded the libraries and machine it ran on (runtime/provenance.py)
    starts = [json.loads(line) for line in (split / "provenance.jsonl").read_text().splitlines()]
    assert [r["env_step"] for r in starts] == [0, 60]  # the fresh start's line kept, the resume's appended
    for r in starts:
        assert r["packages"]["torch"] == metadata.version("torch")
        assert r["packages"]["mujoco"] == metadata.version("mujoco")
        assert r["machine"]["torch_threads"] == 1 and r["machine"]["device"] == "cpu"
        assert r["machine"]["cpu_capability"] == torch.backends.cpu.get_cpu_capability()
        assert r["machine"]["bf16_kernel"] is nets.NATIVE_BF16_CPU  # on a CPU: native only with AVX-512 BF16 / AMX
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).parent, capture_output=True, text=True)
    if head.returncode == 0:  # a checkout: the commit it ran
        assert starts[0]["harc_marl"]["commit"] == head.stdout.strip()


def test_demo_file_checks(tmp_path, demo_file):
    spec = {"proprio": ((18,), np.float32), "scene_state": ((6,), np.float32), "wrist_state": ((6,), np.float32)}
    buf = ReplayBuffer(1000, spec)
    header = load_demos(demo_file, buf, "tennis_ball_pnp_v0", {"obs_mode": "state"})
    assert header["episodes"] == 2 and len(buf) == header["transitions"]
    with pytest.raises(ValueError, match="recorded on 'tennis_ball_pnp_v0'"):
        load_demos(demo_file, ReplayBuffer(1000, spec), "banana_pnp_v0", {"obs_mode": "state"})
    with pytest.raises(ValueError, match="other env options: obs_mode 'state' \\(the run: 'pixels'\\)"):
        load_demos(demo_file, ReplayBuffer(1000, spec), "tennis_ball_pnp_v0", {"obs_mode": "pixels"})
    wrong = dict(spec, proprio=((17,), np.float32))
    with pytest.raises(ValueError, match="do not match"):
        load_demos(demo_file, ReplayBuffer(1000, wrong), "tennis_ball_pnp_v0", {"obs_mode": "state"})
    bogus = tmp_path / "bogus.npz"
    np.savez(bogus, x=np.zeros(3))
    with pytest.raises(SystemExit, match="not a harc-demos file"):
        _run(tmp_path / "r", "--steps", "5", "--demos", str(bogus))
    other = tmp_path / "other.npz"
    w = DemoWriter("banana_pnp_v0", {"obs_mode": "state", "image_size": 64}, spec, ["proprio"], ["proprio"])
    obs = {k: np.zeros(s, d) for k, (s, d) in spec.items()}
    w.add_episode(
        [obs, obs],
        [
            {
                "a_c": np.zeros(6),
                "a_d": 1,
                "r_task": 0,
                "potential": 0,
                "next_potential": 0,
                "switch_penalty": 0,
                "terminated": False,
                "truncated": True,
                "intervened": False,
            }
        ],
    )
    w.save(other)
    with pytest.raises(SystemExit, match="recorded on 'banana_pnp_v0'"):
        _run(tmp_path / "r2", "--steps", "5", "--demos", str(other))


def test_nan_loss_stops_training_and_keeps_the_last_checkpoint(tmp_path, demo_file, monkeypatch):
    from harc_marl.agents import harc as harc_losses

    original = harc_losses.HARC.critic_loss
    calls = {"n": 0}

    def poisoned(self, core, b):
        calls["n"] += 1
        losses, metrics = original(self, core, b)
        if calls["n"] > 40:
            losses["critic_arm_task"] = losses["critic_arm_task"] * float("nan")
        return losses, metrics

    monkeypatch.setattr(harc_losses.HARC, "critic_loss", poisoned)
    run = tmp_path / "nan"
    with pytest.raises(SystemExit, match=r"stopped at env step \d+.*critic step 40.*intact"):
        _run(
            run,
            "--steps",
            "200",
            "--training-starts",
            "10",
            "--checkpoint-every",
            "20",
            "--eval-every",
            "0",
            "--demos",
            str(demo_file),
        )
    ck = checkpoint.load(run / "checkpoint.pt")
    assert ck["env_step"] == 20  # the checkpoint before the failure, untouched
    assert ck["core"]["counters"][0] == 20
    assert len(ReplayBuffer.load(run / ck["buffers"]["policy"])) == 20  # and its buffers with it
    assert "error" in (run / "metrics.jsonl").read_text()


class _FakeExpert:
    def __init__(self):
        self.resets = 0

    def reset(self):
        self.resets += 1

    def act(self):
        return {"arm": np.ones(6, np.float32), "gripper": 2}


def test_scripted_operator_stuck_rule():
    """The first version's rule (`release="steps"`): exactly `takeover` steps after `patience` without gain."""
    expert = _FakeExpert()
    op = ScriptedOperator(
        expert, OperatorConfig(deadline=0, patience=3, takeover=2, min_improvement=0.01, release="steps")
    )
    op.reset()
    info = {"progress": 0.0, "object_in_workspace": 1.0, "stage": 0.0}
    acts = [op.act(dict(info, progress=0.0)) for _ in range(6)]
    assert [a is not None for a in acts] == [False, False, False, True, True, False]  # 3 steps without gain
    assert expert.resets == 1
    improving = [op.act(dict(info, progress=0.1 * i)) for i in range(1, 6)]
    assert all(a is None for a in improving)
    assert op.act(dict(info, progress=10.0, object_in_workspace=0.0)) is not None  # object left: at once
    budget = ScriptedOperator(
        _FakeExpert(), OperatorConfig(deadline=0, patience=1, takeover=5, budget=3, release="steps")
    )
    budget.reset()
    taken = sum(budget.act(dict(info)) is not None for _ in range(20))
    assert taken == 3


def test_scripted_operator_stage_rule_hands_back_at_a_new_stage_and_catches_losses():
    """`release="stage"` (default): hold control until a stage the episode never reached, take over when the
    policy loses a stage for `loss_patience` steps, never while the policy makes progress (DESIGN §2.4)."""
    expert = _FakeExpert()
    op = ScriptedOperator(expert, OperatorConfig(deadline=0, patience=3, takeover=50, loss_patience=2))
    op.reset()

    def step(progress, stage, workspace=1.0):
        return op.act({"progress": progress, "object_in_workspace": workspace, "stage": float(stage)}) is not None

    assert [step(0.0, 0) for _ in range(4)] == [False, False, False, True]  # stuck for 3 steps
    assert all(step(0.0, 0) for _ in range(10))  # no new stage yet: the operator keeps control
    assert not step(0.5, 1)  # grasped: a stage the episode had not reached, control goes back at once
    assert expert.resets == 1
    assert [step(0.5 + 0.1 * i, 1) for i in range(1, 30)] == [False] * 29  # progress: never interrupted
    assert [step(3.0, 0) for _ in range(3)] == [False, True, True]  # dropped: a loss, after 2 steps
    assert step(3.0, 1) and step(3.0, 0)  # re-grasped: not new (1 was reached), so it keeps control
    assert not step(3.0, 2)  # placed: new, handed back
    limited = ScriptedOperator(_FakeExpert(), OperatorConfig(deadline=0, patience=1, takeover=4, loss_patience=3))
    limited.reset()
    held = [limited.act({"progress": 0.0, "object_in_workspace": 1.0, "stage": 0.0}) is not None for _ in range(8)]
    assert held[:6] == [False, True, True, True, True, False]  # the step limit ends a takeover with no new stage
    with pytest.raises(ValueError, match="task's defaults"):
        ScriptedOperator(_FakeExpert(), OperatorConfig())  # 0 = the task's default, unresolved
    with pytest.raises(ValueError, match="loss_patience"):
        ScriptedOperator(_FakeExpert(), OperatorConfig(patience=3, takeover=4))  # the repair delay unresolved
    with pytest.raises(ValueError, match="deadline -1"):  # the deadline unresolved
        ScriptedOperator(_FakeExpert(), OperatorConfig(patience=3, takeover=4, loss_patience=3))


def test_operator_defaults_come_from_the_task():
    env = envs.make("block_relocation_v0", obs_mode="state")
    cfg = with_task_defaults(OperatorConfig(), env.operator_defaults)
    c = env.task.config
    assert (cfg.patience, cfg.takeover, cfg.loss_patience) == (
        c.operator_patience,
        c.operator_takeover,
        c.operator_loss_patience,
    )
    assert with_task_defaults(OperatorConfig(patience=7, takeover=9), env.operator_defaults).patience == 7
    assert with_task_defaults(OperatorConfig(loss_patience=5), env.operator_defaults).loss_patience == 5
    # the repair delay: 20 only where the operator's targets hold with it (banana), docs/design.md §2.4
    delays = {}
    for env_id in envs.ENV_IDS:
        other = envs.make(env_id, obs_mode="state")
        delays[env_id] = with_task_defaults(OperatorConfig(), other.operator_defaults).loss_patience
        other.close()
    assert delays == {"banana_pnp_v0": 20, "tennis_ball_pnp_v0": 3, "pot_reset_v0": 3, "block_relocation_v0": 3}
    # the deadline: block's 100 (its assisted episodes ran out of time), never elsewhere; an explicit 0 stays 0
    deadlines = {}
    for env_id in envs.ENV_IDS:
        other = envs.make(env_id, obs_mode="state")
        deadlines[env_id] = with_task_defaults(OperatorConfig(), other.operator_defaults).deadline
        assert with_task_defaults(OperatorConfig(deadline=0), other.operator_defaults).deadline == 0
        other.close()
    assert deadlines == {"banana_pnp_v0": 0, "tennis_ball_pnp_v0": 0, "pot_reset_v0": 0, "block_relocation_v0": 100}
    with pytest.raises(ValueError, match="names no default"):
        with_task_defaults(OperatorConfig(), {})
    env.close()


def test_only_the_scripted_operator_takes_the_tasks_schedule_so_a_run_without_one_resumes(tmp_path):
    run = tmp_path / "none"
    flags = ["--env", "block_relocation_v0", "--operator", "none", "--eval-every", "0", "--eval-episodes", "1"]
    _run(run, "--steps", "20", "--training-starts", "10", *flags)
    saved = json.loads((run / "config.json").read_text())["operator"]
    assert saved["deadline"] == 0  # block's 100 is the scripted operator's; a run without one has no schedule
    harc_cli.main(["--out", str(run), "--resume", "--steps", "30", "--no-progress", "--threads", "1"])
    assert checkpoint.load(run / "checkpoint.pt")["env_step"] == 30
    assert task_defaults_for("scripted", {"patience": 10, "deadline": 100})["deadline"] == 100
    assert "deadline" not in task_defaults_for("keyboard", {"patience": 10, "deadline": 100})


def test_intervened_transitions_go_to_both_buffers_and_are_counted():
    core = tiny_core()
    obs_spec = {k: (v, np.float32) for k, v in STATE_SPEC.obs_shapes.items()}
    demo, policy = ReplayBuffer(100, obs_spec), ReplayBuffer(100, obs_spec)
    transport = InProcessTransport()
    learner = Learner(
        core, demo, policy, MixedSampler(demo, policy, 4, 0.5, np.random.default_rng(0)), transport, sync_every=1
    )

    def obs(i):
        return {k: np.full(s, i, np.float32) for k, (s, _) in obs_spec.items()}

    def fields(intervened):
        return {
            "a_c": np.zeros(6, np.float32),
            "a_d": 1,
            "r_task": 0.0,
            "potential": 0.0,
            "next_potential": 0.0,
            "switch_penalty": 0.0,
            "terminated": False,
            "truncated": False,
            "intervened": intervened,
        }

    transport.send(("start", obs(0)))
    for i, iv in enumerate([False, True, True, False, True], start=1):
        transport.send(("step", obs(i), fields(iv)))
    assert learner.ingest() == 5
    assert len(policy) == 5 and len(demo) == 3 and learner.intervened_transitions == 3
    tr = demo.transitions()
    np.testing.assert_array_equal(tr["obs"]["proprio"][:, 0], [1, 2, 4])  # s_t of each intervened step
    np.testing.assert_array_equal(tr["next_obs"]["proprio"][:, 0], [2, 3, 5])
    assert tr["intervened"].all()
    learner.iterate()
    assert transport.latest(-1)[1] == 1  # versioned weights published every sync_every iterations


def test_record_demos_cli(tmp_path):
    from trainers import record_demos as cli

    out = tmp_path / "d.npz"
    cli.main(["--env", "tennis_ball_pnp_v0", "--episodes", "1", "--out", str(out)])
    with np.load(out, allow_pickle=False) as z:
        header = json.loads(z["header"].tobytes())
        assert header["format"] == "harc-demos" and header["version"] == 1 and header["episodes"] == 1
        assert z["field/r_task"][-1] == 1.0  # successful episodes only
    with pytest.raises(SystemExit):
        cli.main(["--env", "nope_v0", "--episodes", "1", "--out", str(out)])


def test_cli_pixel_run(tmp_path):
    run = tmp_path / "pix"
    result = _run(
        run,
        "--obs",
        "pixels",
        "--image-size",
        "32",
        "--steps",
        "50",
        "--training-starts",
        "30",
        "--num-demos",
        "1",
        "--eval-episodes",
        "1",
        "--eval-every",
        "0",
        "--image-features",
        "32",
    )
    assert result["env_steps"] == 50
    ck = checkpoint.load(run / "checkpoint.pt")
    assert ck["spec"]["obs_shapes"]["side"] == [32, 32, 3] and ck["core"]["counters"][0] == 40


def test_hilserl_cli_shares_the_run_format(tmp_path, demo_file):
    from trainers import hilserl as hilserl_cli

    run = tmp_path / "hs"
    flags = "--steps 80 --training-starts 40 --eval-episodes 1 --eval-every 0 --log-every 20".split()
    result = hilserl_cli.main(["--out", str(run), "--demos", str(demo_file), *SMALL, *flags])
    assert result["method"] == "hilserl" and result["env_steps"] == 80
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["agent"]["method"] == "hilserl" and cfg["agent"]["norm"] == "layer"
    learner = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines() if '"learner"' in x]
    assert learner and "loss/critic_grasp" in learner[0] and "alpha_d" not in learner[0]


def test_compare_hilserl_quick_is_complete_and_resumable(tmp_path, capsys):
    compare = _benchmark("compare_hilserl")
    out = tmp_path / "cmp"
    results = compare.main(["--quick", "--out", str(out), "--methods", "harc,hilserl,harc_joint"])
    task = results["tennis_ball_pnp_v0"]
    assert set(task) == {"harc", "hilserl", "harc_joint"} and len(task["harc"]["success_rates"]) == 1
    for name in ("results.json", "results.md", "tennis_ball_pnp_v0_curves.png", "tennis_ball_pnp_v0_expert_data.png"):
        assert (out / name).exists(), name
    assert "| `tennis_ball_pnp_v0` |" in (out / "results.md").read_text()
    assert "| `tennis_ball_pnp_v0` | HARC | 0.06k | 1 | " in (out / "results.md").read_text()  # its outcomes
    demos = {
        m: json.loads((out / "tennis_ball_pnp_v0" / m / "s0" / "eval.json").read_text())["demo_transitions"]
        for m in ("harc", "hilserl")
    }
    assert demos["harc"] == demos["hilserl"] > 0  # identical demonstrations for every method
    ev = json.loads((out / "tennis_ball_pnp_v0" / "harc" / "s0" / "eval.json").read_text())
    n = ev["demo_transitions"]
    assert ev["expert_episodes"] == pytest.approx(2 * (n + ev["intervened_transitions"]) / n)  # 2 demos
    stamp = (out / "tennis_ball_pnp_v0" / "harc" / "s0" / "eval.json").stat().st_mtime_ns
    again = compare.main(["--quick", "--out", str(out), "--methods", "harc,hilserl,harc_joint"])
    assert again == results  # finished runs are skipped, not rerun
    assert (out / "tennis_ball_pnp_v0" / "harc" / "s0" / "eval.json").stat().st_mtime_ns == stamp
    with pytest.raises(SystemExit):
        compare.main(["--quick", "--out", str(out), "--methods", "harc,dqn"])
    capsys.readouterr()
    with pytest.raises(SystemExit):  # never mix runs made differently
        compare.main(["--quick", "--out", str(out), "--methods", "harc", "--", "--takeover", "5"])
    assert "other settings (trainer_args)" in capsys.readouterr().err

    # the gripper-value diagnostic reads these runs (benchmarks/gripper_values.py)
    values = _benchmark("gripper_values")
    runs = out / "tennis_ball_pnp_v0"
    harc = values.main(["--run", str(runs / "harc_joint" / "s0"), "--episodes", "1", "--outcomes", "1"])
    assert sum(harc["outcomes"].values()) == 1 and set(harc["outcomes"]) == {"success", *FAILURES}
    assert harc["progress"]["best_mean"] >= harc["progress"]["final_mean"]
    assert set(harc["grasp"]) >= {"Q_task", "Q_grasp", "Q_task_expert_arm", "p_gripper", "advantage_Q_task"}
    assert harc["grasp"]["expert_action"] == "close" and harc["release"]["expert_action"] == "open"
    assert sum(harc["release"]["p_gripper"]) == pytest.approx(1.0, abs=1e-3)
    hil = values.main(["--run", str(runs / "hilserl" / "s0"), "--episodes", "1"])
    assert "Q_g" in hil["release"] and "p_gripper" not in hil["release"]
    own = values.main(["--run", str(runs / "harc" / "s0"), "--episodes", "1"])  # the gripper's own critic
    assert {"Q_task", "Q_grasp", "p_gripper"} <= set(own["grasp"]) and "Q_task_expert_arm" not in own["grasp"]


def test_compare_hilserl_report_tables_the_finished_runs_and_trains_nothing(tmp_path, capsys):
    compare = _benchmark("compare_hilserl")
    out = tmp_path / "cmp"
    with pytest.raises(SystemExit):
        compare.main(["--quick", "--out", str(out), "--report"])
    assert "holds no runs" in capsys.readouterr().err and not out.exists()
    finished = compare.main(["--quick", "--out", str(out), "--methods", "harc"])
    report = compare.main(["--quick", "--out", str(out), "--methods", "harc,hilserl", "--report"])
    assert report == finished  # HIL-SERL has no finished run: left out, not trained
    assert not (out / "tennis_ball_pnp_v0" / "hilserl").exists()
    text = (out / "report.md").read_text()
    assert "| `tennis_ball_pnp_v0` | " in text and text.splitlines()[2].endswith("| - |")
    assert "Unfinished runs: tennis_ball_pnp_v0/hilserl/s0 (not started)" in text
    assert json.loads((out / "results.json").read_text()) == finished  # the finished table is left alone
    (out / "tennis_ball_pnp_v0" / "harc" / "s0" / "eval.json").unlink()  # as if it were still running
    assert compare.main(["--quick", "--out", str(out), "--report"]) == {"tennis_ball_pnp_v0": {}}
    text = (out / "report.md").read_text()
    assert "Unfinished runs: tennis_ball_pnp_v0/harc/s0 (step 60), " in text
    assert "| `tennis_ball_pnp_v0` | HARC | 0 | 0.06k: " in text and "| running | " in text  # its evals so far
    row = compare.summarize({"t": {"harc": {"mean": 0.5, "std": 0.1, "seeds": [100, 101]}}}, ["harc"], planned=3)
    assert row.splitlines()[2] == "| `t` | 50 +- 10 [2 of 3 seeds] |"
    capsys.readouterr()


def test_compare_hilserl_jobs_give_the_serial_results(tmp_path, capsys):
    """--jobs 2 runs the (task, method, seed) runs in two processes at once; every figure matches --jobs 1."""
    compare = _benchmark("compare_hilserl")
    argv = ["--quick", "--methods", "harc,hilserl"]
    serial = compare.main([*argv, "--out", str(tmp_path / "serial")])
    parallel = compare.main([*argv, "--out", str(tmp_path / "parallel"), "--jobs", "2"])
    assert parallel == serial
    for m in ("harc", "hilserl"):
        runs = [tmp_path / part / "tennis_ball_pnp_v0" / m / "s0" for part in ("serial", "parallel")]
        lines = [[json.loads(x) for x in (r / "metrics.jsonl").read_text().splitlines()] for r in runs]
        for a, b in zip(*lines, strict=True):
            assert {k: v for k, v in a.items() if "time" not in k and "per_s" not in k and k != "elapsed_s"} == {
                k: v for k, v in b.items() if "time" not in k and "per_s" not in k and k != "elapsed_s"
            }
    with pytest.raises(SystemExit):
        compare.main([*argv, "--out", str(tmp_path / "x"), "--jobs", "2", "--threads", "2"])
    capsys.readouterr()


def test_compare_hilserl_forwards_trainer_args_to_every_run(tmp_path, capsys):
    compare = _benchmark("compare_hilserl")
    out = tmp_path / "cmp"
    argv = ["--quick", "--out", str(out), "--methods", "harc,hilserl", "--", "--takeover", "7", "--patience", "3"]
    results = compare.main(argv)
    assert results["tennis_ball_pnp_v0"]["harc"]["trainer_args"] == ["--takeover", "7", "--patience", "3"]
    for m in ("harc", "hilserl"):
        cfg = json.loads((out / "tennis_ball_pnp_v0" / m / "s0" / "config.json").read_text())
        assert (cfg["operator"]["takeover"], cfg["operator"]["patience"]) == (7, 3)
    assert json.loads((out / "settings.json").read_text())["trainer_args"] == argv[-4:]
    cmd = tmp_path / "cmd"  # an env option in the trainer arguments reaches the shared demos too
    compare.main(["--quick", "--out", str(cmd), "--methods", "harc", "--", "--no-gripper-command-in-proprio"])
    assert read_header(cmd / "tennis_ball_pnp_v0" / "demos_s0.npz")["obs_spec"]["proprio"][0] == [17]
    assert read_header(out / "tennis_ball_pnp_v0" / "demos_s0.npz")["obs_spec"]["proprio"][0] == [18]
    capsys.readouterr()
    with pytest.raises(SystemExit):
        compare.main(["--out", str(out), "--methods", "harc", "--steps", "10", "--", *argv[-4:]])
    assert "other settings (" in capsys.readouterr().err


def test_env_options_reach_the_env_and_the_demos(tmp_path, demo_file):
    with pytest.raises(SystemExit, match="other env options: gripper_command_in_proprio True \\(the run: False\\)"):
        _run(tmp_path / "a", "--steps", "5", "--demos", str(demo_file), "--no-gripper-command-in-proprio")
    _run(
        tmp_path / "b",
        "--steps",
        "110",
        "--training-starts",
        "100",
        "--num-demos",
        "1",
        "--eval-episodes",
        "1",
        "--no-gripper-command-in-proprio",
        "--proprio-noise-std",
        "0.01",
    )
    assert read_header(tmp_path / "b" / "demos.npz")["obs_spec"]["proprio"][0] == [17]
    env = json.loads((tmp_path / "b" / "config.json").read_text())["env"]
    assert env["gripper_command_in_proprio"] is False and env["proprio_noise_std"] == 0.01
    recorded = read_header(tmp_path / "b" / "demos.npz")["env_options"]  # the env's arguments, stored whole
    assert recorded == {k: v for k, v in env.items() if k not in REWARD_FIELDS}  # r_task's source: not the env's


def test_operator_success_measures_what_the_rule_alone_achieves(capsys):
    bench = _benchmark("operator_success")
    never = bench.assisted_episodes("tennis_ball_pnp_v0", "passive", OperatorConfig(patience=10_000, takeover=1), 1)
    assert (never["success_rate"], never["intervention_rate"]) == (0.0, 0.0)  # a still arm never succeeds alone
    # the rule fires on the second step and the expert keeps control to the end: the expert's own success
    whole = bench.assisted_episodes(
        "tennis_ball_pnp_v0", "passive", OperatorConfig(patience=1, takeover=10_000, release="steps"), 1
    )
    assert whole["success_rate"] == 1.0 and 0.9 < whole["intervention_rate"] < 1.0
    # the default (stage) rule finishes against a passive policy, and never takes over from the expert
    staged = bench.assisted_episodes("tennis_ball_pnp_v0", "passive", OperatorConfig(), 2)
    assert staged["success_rate"] == 1.0 and 0.2 < staged["intervention_rate"] < 0.8
    assert bench.assisted_episodes("tennis_ball_pnp_v0", "expert", OperatorConfig(), 2)["intervention_rate"] == 0.0
    with pytest.raises(ValueError, match="unknown policy 'sleepy'"):
        bench.assisted_episodes("tennis_ball_pnp_v0", "sleepy", OperatorConfig(), 1)
    rows = bench.main(
        [
            "--env",
            "tennis_ball_pnp_v0",
            "--policy",
            "random",
            "--release",
            "steps",
            "--takeover",
            "5",
            "--episodes",
            "1",
        ]
    )
    assert [(r["policy"], r["takeover"], r["patience"]) for r in rows] == [("random", 5, 20)]
    assert "| `tennis_ball_pnp_v0` | random | steps | 5 | 20 |" in capsys.readouterr().out
    # a policy that lets go off the goal: the operator repairs it after loss_patience steps, not before
    quick, slow = (
        bench.assisted_episodes("banana_pnp_v0", "early_release", OperatorConfig(loss_patience=n), 2) for n in (3, 20)
    )
    assert quick["intervention_rate"] > 0.05 and slow["intervention_rate"] < quick["intervention_rate"]
    assert (quick["loss_patience"], slow["loss_patience"]) == (3, 20)
    # the end-of-episode takeover: with a deadline of the whole episode the operator has every step
    whole = bench.assisted_episodes("tennis_ball_pnp_v0", "passive", OperatorConfig(deadline=10_000), 1)
    assert whole["deadline"] == 10_000 and whole["intervention_rate"] == 1.0 and whole["success_rate"] == 1.0
    # a floor schedule counts each episode's outcome, as in training: the first episode starts below the floor
    # (the operator has every step), the expert's success lifts the second above it (no deadline: no help)
    floor = OperatorConfig(deadline=0, success_floor=0.5, floor_deadline=10_000)
    assert bench.assisted_episodes("tennis_ball_pnp_v0", "expert", floor, 2)["intervention_rate"] == 0.5
    rows = [
        {"env": "t", "policy": "random", "release": "stage", "success_rate": 0.75},
        {"env": "t", "policy": "expert50", "release": "stage", "success_rate": 0.85},
    ]
    assert bench.targets_line(rows).endswith("missed: t random 0.75, t expert50 0.85")
    rows[0]["success_rate"], rows[1]["success_rate"] = 0.8, 0.9
    assert bench.targets_line(rows).endswith("all met")


def test_operator_success_measures_a_trained_runs_policy(tmp_path, capsys):
    """--run: the run's own policy (as it acts in training) on the run's env under each operator rule."""
    from harc_marl.runtime.trainer import load_run

    bench = _benchmark("operator_success")
    run = tmp_path / "run"
    flags = ["--steps", "40", "--num-demos", "1", "--eval-every", "0", "--eval-episodes", "1"]
    harc_cli.main(["--out", str(run), *SMALL_RUN_FLAGS, *flags, "--training-starts", "20"])
    env, act = bench.run_policy(load_run(run), seed=5)
    obs, _ = env.reset(seed=0)
    ref = load_run(run).policy
    ref.seed(5)
    a_c, a_d = ref.act(obs["arm"], obs["gripper"])
    action = act(obs)
    assert np.array_equal(action["arm"], a_c) and action["gripper"] == a_d
    env.close()
    rows = bench.main(["--run", str(run), "--episodes", "1", "--patience", "10000", "--deadline", "0", "10000"])
    assert [(r["env"], r["policy"], r["deadline"]) for r in rows] == [
        ("tennis_ball_pnp_v0", f"run:{run}", 0),
        ("tennis_ball_pnp_v0", f"run:{run}", 10_000),
    ]
    assert rows[0]["intervention_rate"] == 0.0  # the policy alone: the operator never lost patience
    assert rows[1]["intervention_rate"] == 1.0 and rows[1]["success_rate"] == 1.0  # the operator's every step
    assert f"run:{run}" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        bench.main(["--run", str(tmp_path)])
    assert "no checkpoint.pt there" in capsys.readouterr().err


def test_compare_eval_outcomes_sum_each_step_over_the_seeds_evaluated_there(tmp_path):
    compare = _benchmark("compare_hilserl")

    def ev(step, never, success, **failures):
        counts = {"never_grasped": never, "grasped_not_placed": 0, "placed_not_finished": 0, "success": success}
        rec = {"kind": "eval", "step": step, **{f"outcome/{k}": v for k, v in counts.items()}}
        return {**rec, **{f"failure/{k}": v for k, v in failures.items()}}

    logs = {
        200: [ev(5000, 19, 1, closed_without_grasp=15, never_closed=4), ev(10000, 2, 18, slipped=2)],
        201: [ev(5000, 20, 0, closed_without_grasp=20), {"kind": "episode", "step": 6000}],  # stopped at 5k
        202: [{"kind": "eval", "step": 5000, "success_rate": 0.0}],  # an older log: no outcome counts
    }
    for seed, records in logs.items():
        run = tmp_path / "t" / "harc" / f"s{seed}"
        run.mkdir(parents=True)
        (run / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    rows = compare.eval_outcomes(tmp_path, ["t"], ["harc", "hilserl"], [200, 201, 202]).splitlines()
    assert rows[2].startswith("| task | method | step | seeds | never grasped |")
    assert rows[4] == "| `t` | HARC | 5k | 2 | 39 | 0 | 0 | 1 | closed without grasp 35, never closed 4 |"
    assert rows[5] == "| `t` | HARC | 10k | 1 | 2 | 0 | 0 | 18 | slipped 2 |"
    assert len(rows) == 6  # no row for HIL-SERL, which has no runs


def test_compare_summary_gives_the_change_relative_to_hilserl():
    compare = _benchmark("compare_hilserl")

    def table(harc, hil):
        return compare.summarize({"t": {"harc": harc, "hilserl": hil}}, ["harc", "hilserl"]).splitlines()[2]

    assert table({"mean": 0.95, "std": 0.05}, {"mean": 0.25, "std": 0.1}) == "| `t` | 95 +- 5 (+280%) | 25 +- 10 |"
    assert table({"mean": 0.0, "std": 0.0}, {"mean": 0.0, "std": 0.0}) == "| `t` | 0 +- 0 (n/a) | 0 +- 0 |"
    assert table({"mean": 0.1, "std": 0.0}, {"mean": 0.0, "std": 0.0}) == "| `t` | 10 +- 0 (+inf%) | 0 +- 0 |"
    times = {"mean": 0.9, "std": 0.0, "time_to_90": [{"step": 18000, "elapsed_s": 4620.0}, None]}
    text = compare.summarize({"t": {"harc": times, "hilserl": {"mean": 0.5, "std": 0.0}}}, ["harc", "hilserl"])
    assert "| `t` | 77 (18k), - | - |" in text.splitlines()
    eq = {"mean": 0.9, "std": 0.0, "expert_episodes": [60.0, 80.0]}  # the paper's third figure
    text = compare.summarize({"t": {"harc": eq, "hilserl": {"mean": 0.5, "std": 0.0}}}, ["harc", "hilserl"])
    assert text.splitlines()[-1] == "| `t` | 70 +- 10 | - |" and "episode-equivalents" in text


def test_episode_outcomes_follow_the_stage_milestones():
    assert episode_outcome(0.0, False) == "never_grasped"
    assert episode_outcome(1.0, False) == "grasped_not_placed"
    assert episode_outcome(2.0, False) == "placed_not_finished"  # one object of two placed, or not released
    assert episode_outcome(3.0, False) == "grasped_not_placed"  # the second object grasped, not placed
    assert episode_outcome(2.0, True) == "success"


def test_gripper_collect_greedy_acts_on_the_argmax_while_collecting():
    """`gripper_collect="greedy"`: the actor's training-time gripper action is argmax p (HIL-SERL's way)."""
    from harc_marl.agents.policy import Policy
    from harc_marl.runtime.loop import ActorWorker
    from tests.agent_fixtures import tiny_config

    class Env:
        def __init__(self):
            self.actions, self.agents = [], []

        def reset(self, seed=None):
            self.agents = ["arm", "gripper"]
            obs = {k: np.zeros(s, np.float32) for k, s in STATE_SPEC.obs_shapes.items()}
            return {"arm": obs, "gripper": obs}, {"arm": {"stage": 0.0}}

        def step(self, action):
            self.actions.append(action["gripper"])
            obs, info = self.reset()
            zero = {"arm": 0.0, "gripper": 0.0}
            info = {"reward_task": 0.0, "potential": 0.0, "next_potential": 0.0, "switch_penalty": 0.0}
            return obs, zero, {"arm": False}, {"arm": False}, {"arm": {**info, "is_success": 0.0, "stage": 0.0}}

    for collect, distinct in (("greedy", 1), ("sample", 3)):
        policy = Policy(STATE_SPEC, tiny_config(gripper_collect=collect))
        policy.seed(0)
        env = Env()
        worker = ActorWorker(env, policy, _NoOp(), InProcessTransport(), seed=0)
        for _ in range(60):
            worker.step()
        assert len(set(env.actions)) == distinct, collect


class _NoOp:
    def reset(self):
        pass

    def act(self, info):
        return None

    def state_dict(self):
        return {}


def test_run_configs_of_the_first_version_load_with_their_env_options():
    """A config.json written before EnvConfig (env options in `train`, other names) still loads."""
    from harc_marl.config import RunConfig

    old = RunConfig().to_dict()
    env = old.pop("env")
    old["train"].update(obs="pixels", image_size=96, gripper_command_obs=False)
    cfg = RunConfig.from_dict(old)
    assert (cfg.env.obs_mode, cfg.env.image_size, cfg.env.gripper_command_in_proprio) == ("pixels", 96, False)
    assert (
        RunConfig.from_dict(RunConfig().to_dict()).env.gripper_command_in_proprio is env["gripper_command_in_proprio"]
    )


def test_screen_harc_runs_variants_in_one_pool_and_writes_one_table(tmp_path, capsys):
    screen = _benchmark("screen_harc")
    out = tmp_path / "screen"
    tiny = ["--", "--hidden-dim", "32", "--batch-size", "32", "--vector-features", "16", "--training-starts", "30"]
    tiny += ["--log-every", "20"]
    argv = ["--variants", "base,arm0_resid", "--seeds", "0", "--steps", "60", "--eval-every", "0"]
    argv += ["--eval-episodes", "1", "--num-demos", "1", "--jobs", "1", "--out", str(out), *tiny]
    results = screen.main(argv)
    assert set(results) == {"base", "arm0_resid"} and set(results["base"]) == {"hilserl", "harc_joint"}
    row = results["arm0_resid"]["harc_joint"]["tennis_ball_pnp_v0"][0]  # issue #11's joint critic, folder `harc`
    assert row["finished"] and row["q_grasp_plus_phi"] is not None and sum(row["outcomes"].values()) == 1
    assert sum(row["failures"].values()) == 1 - row["outcomes"]["success"]
    cfg = json.loads((out / "arm0_resid" / "tennis_ball_pnp_v0" / "harc" / "s0" / "config.json").read_text())
    assert cfg["agent"]["joint"] == {"grasp_head": "residual"} and cfg["agent"]["arm_grasp_value_coef"] == 0.0
    assert len(list((out / "demos" / "tennis_ball_pnp_v0").glob("s0-*.npz"))) == 1  # one demo set for all
    table = (out / "README.md").read_text()
    assert "| base: HIL-SERL; HARC paper-literal | hilserl |" in table and "arm0_resid" in table
    capsys.readouterr()
    assert (
        screen.main(["--summary-only", "--variants", "base,arm0_resid", "--seeds", "0", "--out", str(out)]) == results
    )
    with pytest.raises(SystemExit):  # runs made with another budget are not added to the same table
        cut = argv.index("--")
        screen.main([*argv[:cut], "--steps", "80", *argv[cut:]])
    assert "other settings (steps)" in capsys.readouterr().err


def test_every_screening_variant_parses_and_changes_its_methods_config():
    from trainers.common import build_parser, config_from_args

    screen = _benchmark("screen_harc")
    for name, v in screen.VARIANTS.items():
        # the earlier screenings' variants restate choices now default
        if not name.startswith(("p_", "j_", "n1_", "n3_")):
            continue
        for method in v.methods:
            default = config_from_args(build_parser("x", "", v.methods).parse_args(["--method", method]))
            cfg = config_from_args(build_parser("x", "", v.methods).parse_args(["--method", method, *v.flags]))
            assert (cfg.to_dict() != default.to_dict()) == (bool(v.flags) and name not in screen.NOW_DEFAULT), name


def test_the_screening_table_gives_every_evaluation_and_the_mean_of_the_last_two(tmp_path):
    screen = _benchmark("screen_harc")
    run = tmp_path / "p_default" / "banana_pnp_v0" / "harc" / "s0"
    run.mkdir(parents=True)
    curve = [0, 0.6, 0.2]
    rows = [{"kind": "eval", "step": 5000 * (i + 1), "success_rate": v, "elapsed_s": 60.0} for i, v in enumerate(curve)]
    (run / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    (run / "eval.json").write_text("{}")
    summary = screen.run_summary(run)
    assert summary["curve"] == [0, 0.6, 0.2] and summary["last_two"] == pytest.approx(0.4)
    assert summary["train_windows"] == []  # no training episodes logged
    text, _ = screen.table(tmp_path, ["p_default"], ["banana_pnp_v0"], [0])
    assert "| 0.20 | 20 +- 0 (1 seeds) | 40 +- 0 | .00/.60/.20 | 15000 |" in text
    assert text.splitlines()[2].endswith("| - | - |")  # no outcome or failure counts in these records


def test_the_screenings_contrast_reads_the_rule_written_before_the_runs(tmp_path):
    screen = _benchmark("screen_harc")

    def runs(variant, curves, finished=True):
        for seed, curve in enumerate(curves):
            v = screen.VARIANTS[variant]
            run = tmp_path / variant / "pot_reset_v0" / v.folder(v.methods[0]) / f"s{seed}"
            run.mkdir(parents=True, exist_ok=True)
            rows = [{"kind": "eval", "step": 5000 * (i + 1), "success_rate": v} for i, v in enumerate(curve)]
            (run / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
            if finished:
                (run / "eval.json").write_text("{}")

    runs("p_default", [[0.2, 0.4], [0.5, 0.5], [0.1, 0.3]])  # last two: 0.3, 0.5, 0.2 (mean 0.333)
    runs("p_gpen", [[0.5, 0.5], [0.3, 0.5], [0.6, 0.8]])  # 0.5, 0.4, 0.7 (mean 0.533): +0.2, higher on 2 of 3
    text, verdict = screen.contrast(tmp_path, "p_gpen", "p_default", "pot_reset_v0", [0, 1, 2])
    assert verdict == "p_gpen above p_default: +0.200, higher on 2 of 3 seeds"
    assert "| mean | 0.533 | 0.333 |" in text
    assert screen.contrast(tmp_path, "p_default", "p_gpen", "pot_reset_v0", [0, 1, 2])[1].startswith(
        "p_default below p_gpen: -0.200"
    )
    _, final = screen.contrast(tmp_path, "p_gpen", "p_default", "pot_reset_v0", [0, 1, 2], "final", 0.3)
    assert final == "no difference 3 seeds can show: +0.200, p_gpen higher on 2"  # 0.5/0.5/0.8 vs 0.4/0.5/0.3
    runs("p_nograsp", [[1.0, 1.0], [0.5, 0.5], [0.1, 0.3]])  # +0.233 on the mean, higher on 1 seed (2 ties)
    assert screen.contrast(tmp_path, "p_nograsp", "p_default", "pot_reset_v0", [0, 1, 2])[1].startswith("no difference")
    runs("n3_g1", [[0.5, 0.5]], finished=False)
    assert screen.contrast(tmp_path, "n3_g1", "p_default", "pot_reset_v0", [0])[1] == "withheld: a run is unfinished"


def test_the_operator_rule_reads_every_window_from_5k_and_the_grasps_against_the_control(tmp_path):
    screen = _benchmark("screen_harc")

    def run(variant, ends, never_grasped):
        d = tmp_path / variant / "block_relocation_v0" / "harc" / "s0"
        d.mkdir(parents=True, exist_ok=True)
        rows = [{"kind": "episode", "step": t, "success": v, "intervention_rate": 0.5} for t, v in ends]
        rows.append({"kind": "eval", "step": 15000, "success_rate": 0.0, "eval_episodes": 20})
        rows[-1]["outcome/never_grasped"] = never_grasped
        (d / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
        (d / "eval.json").write_text("{}")

    run("p_e4b_dl100", [(4000, 0.0), (9000, 1.0), (14000, 1.0)], never_grasped=10)  # grasps 10
    run("p_e4b_fdl150", [(4000, 0.0), (6000, 1.0), (9000, 1.0), (12000, 1.0)], never_grasped=12)  # grasps 8
    args = (tmp_path, "p_e4b_fdl150", "p_e4b_dl100", "block_relocation_v0", 0)
    assert screen.operator_rule(*args)[1] == "met: every window >= 0.80, grasps 8 >= 10 - 3"  # the first window aside
    run("p_e4b_fdl150", [(4000, 1.0), (6000, 1.0), (9000, 0.5), (12000, 1.0)], never_grasped=14)
    assert screen.operator_rule(*args)[1] == "not met: 1 windows below 0.80; grasps 6 < 10 - 3"
    (tmp_path / "p_e4b_dl100" / "block_relocation_v0" / "harc" / "s0" / "eval.json").unlink()
    assert screen.operator_rule(*args)[1] == "withheld: a run is unfinished"


def test_the_screening_table_gives_the_assisted_training_success_per_5k_window(tmp_path):
    screen = _benchmark("screen_harc")
    run = tmp_path / "p_floor80" / "block_relocation_v0" / "harc" / "s0"
    run.mkdir(parents=True)
    ends = [(1200, 1.0), (5000, 0.0), (5001, 1.0), (9000, 1.0), (16000, 0.0)]  # 5000 closes the first window
    rows = [{"kind": "episode", "step": t, "success": v, "intervention_rate": 0.5} for t, v in ends]
    (run / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    assert screen.run_summary(run)["train_windows"] == [0.5, 1.0, None, 0.0]
    text, _ = screen.table(tmp_path, ["p_floor80"], ["block_relocation_v0"], [0])
    assert "| .50/1.00/-/.00 |" in text


def test_the_screening_table_gives_the_learner_diagnostics_of_each_runs_last_5k_steps(tmp_path):
    screen = _benchmark("screen_harc")
    for seed, scale in ((0, 1.0), (1, 2.0)):
        run = tmp_path / "j_data" / "tennis_ball_pnp_v0" / "harc_joint" / f"s{seed}"
        run.mkdir(parents=True)
        rows = [{"kind": "learner", "step": 1000 * k, "diag/partner_swap": scale * k} for k in range(1, 21)]
        rows[-1]["diag/flip_prob"] = 0.25 * scale  # logged once, in the window
        rows += [{"kind": "eval", "step": 20000, "success_rate": 0.5, "elapsed_s": 60.0}]
        (run / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    summary = screen.run_summary(run)
    # steps 16k-20k are within 5k of the last record (15k is not): the mean of 16..20 times the scale
    assert summary["diagnostics"] == {"diag/partner_swap": pytest.approx(36.0), "diag/flip_prob": 0.5}
    assert screen.diagnostics([]) == {}
    _, results = screen.table(tmp_path, ["j_data"], ["tennis_ball_pnp_v0"], [0, 1])
    text = screen.diagnostics_table(results)
    row = next(line for line in text.splitlines() if line.startswith("| j_data"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    labels = [label for _, label in screen.DIAGNOSTICS]
    assert cells[3 + labels.index("partner-swap gap")] == "18, 36"
    assert cells[3 + labels.index("gripper flip prob")] == "0.25, 0.5"
    assert cells[3 + labels.index("arm entropy")] == "-"  # never logged by these runs
    assert screen.diagnostics_table({"j_data": {"harc_joint": {"tennis_ball_pnp_v0": []}}}) == ""


def test_learner_throughput_times_every_method_side_by_side(capsys):
    bench = _benchmark("learner_throughput")
    bench.main(["--modes", "state", "--steps", "2", "--repeats", "1", "--methods", "harc,hilserl"])
    rows = [line.split() for line in capsys.readouterr().out.splitlines() if line.startswith("state ")]
    per_method = {r[1]: (float(r[2]), float(r[3])) for r in rows if r[1] in ("harc", "hilserl")}
    assert per_method["harc"][1] == 1.0 and per_method["harc"][0] > 0 and per_method["hilserl"][0] > 0
    assert per_method["hilserl"][1] == pytest.approx(per_method["hilserl"][0] / per_method["harc"][0], rel=0.02)
    with pytest.raises(SystemExit):
        bench.main(["--modes", "state", "--methods", "harc,dqn"])


def test_learner_throughput_times_each_method_beside_its_compiled_twin(capsys, monkeypatch):
    bench = _benchmark("learner_throughput")
    timed = []

    def measure(core, batches, n, device):  # the rate a core's config implies (no compilation here)
        timed.append(core.cfg.compile)
        return 1.0, 3.0 if core.cfg.compile else 2.0

    monkeypatch.setattr(bench, "measure", measure)
    bench.main(["--modes", "state", "--steps", "2", "--repeats", "1", "--methods", "harc", "--compile"])
    rows = [line.split() for line in capsys.readouterr().out.splitlines() if line.startswith("state ")]
    per = {r[1]: (float(r[2]), float(r[3])) for r in rows if r[1].startswith("harc")}
    assert per == {"harc": (2.0, 1.0), "harc+compile": (3.0, 1.5)}
    assert True in timed and False in timed


def test_learner_throughput_times_the_screened_settings_beside_the_default(capsys):
    bench = _benchmark("learner_throughput")
    bench.main(["--modes", "state", "--steps", "2", "--repeats", "1", "--variants", "p_default,p_ens4,p_floor"])
    rows = [line.split() for line in capsys.readouterr().out.splitlines() if line.startswith("state ")]
    per = {r[1]: (float(r[2]), float(r[3])) for r in rows if r[1].startswith("p_")}
    assert set(per) == {"p_default", "p_ens4", "p_floor"} and per["p_default"][1] == 1.0
    ens4 = bench.variant_config(bench.screen_variants()["p_ens4"])
    assert (ens4.ensemble_size, ens4.target_subset, ens4.method) == (4, 2, "harc")
    v8 = bench.variant_config(bench.screen_variants()["p_v8"])  # the defaults before config version 9
    assert (v8.ensemble_size, v8.target_subset, v8.critic_matmul) == (2, 0, "float32")  # float32 throughout
    with pytest.raises(SystemExit):
        bench.main(["--modes", "state", "--variants", "p_nothing"])


def test_learner_throughput_times_another_commit_beside_this_one(capsys):
    bench = _benchmark("learner_throughput")
    flags = ["--modes", "state", "--steps", "1", "--repeats", "1", "--only-against"]
    table = bench.against_table("HEAD", bench.build_parser().parse_args(flags))  # git archive of HEAD
    assert table["state"]["this"] > 0 and table["state"]["other"] > 0
    assert table["state"]["speedup"] == pytest.approx(table["state"]["this"] / table["state"]["other"])
    assert "speed-up" in capsys.readouterr().out
    with pytest.raises(SystemExit, match="neither a folder nor a revision"):
        bench.main([*flags, "--against", "no-such-revision-here"])


def test_same_numbers_finds_a_changed_field_and_ignores_the_clock():
    same = _benchmark("same_numbers")
    a = [{"kind": "learner", "step": 100, "loss/critic": 0.5, "elapsed_s": 1.0, "updates_per_s": 3.0}]
    compared, found = same.differences(a, [{**a[0], "elapsed_s": 9.0, "updates_per_s": 1.0}])
    assert (compared, found) == (2, [])  # step and loss/critic compared, the clock's fields not
    _, found = same.differences(a, [{**a[0], "loss/critic": 0.5000001}])
    assert found == ["learner at step 100: loss/critic 0.5 vs 0.5000001"]
    assert same.differences(a, a + a)[1] == ["1 records vs 2"]
    newer = [{**a[0], "probe/new": 1.0}]  # a diagnostic only one side logs is named, not compared
    assert same.differences(newer, a) == (2, []) and same.one_sided(newer, a) == ["probe/new"]


def test_same_numbers_trains_this_checkout_and_another_commit_alike(demo_file, capsys):
    same = _benchmark("same_numbers")
    small = [*SMALL, "--training-starts", "30", "--log-every", "20", "--eval-episodes", "1"]  # 40 episodes cost 45 s
    flags = ["--against", "HEAD", "--demos", str(demo_file), "--steps", "80"]
    compared, found = same.main([*flags, "--", *small])  # this checkout against a git archive of HEAD
    assert compared > 20 and found == [] and "(3 learner records): 0 differ" in capsys.readouterr().out


def test_learner_rate_times_the_same_critics_in_every_checkout():
    from harc_marl.config import AgentConfig

    rate = _benchmark("learner_rate")
    pinned = rate.main(["--mode", "state", "--steps", "1", "--warmup", "0"])  # --critics v8: the same math
    own = rate.main(["--mode", "state", "--steps", "1", "--warmup", "0", "--critics", "default"])
    assert (pinned["critics"], pinned["ensemble_size"]) == ("v8", 2)
    assert own["ensemble_size"] == AgentConfig().ensemble_size == 4
    assert rate.critic_pins("v8") == {"ensemble_size": 2, "target_subset": 0, "critic_matmul": "float32"}
    small = rate.main(["--mode", "state", "--steps", "1", "--warmup", "0", "--batch", "8"])
    assert (small["batch"], pinned["batch"]) == (8, 256) and small["cpu_ms_per_iteration"] > 0
    with pytest.raises(SystemExit):
        rate.main(["--batch", "0"])


def test_a_run_stopped_by_the_rule_is_held_in_the_evaluation_mean(tmp_path):
    import matplotlib

    from harc_marl.runtime.report import eval_means, plot_runs, stopped_early

    def run(name, evals, stopped=None):
        d = tmp_path / name
        d.mkdir()
        rows = [{"kind": "eval", "step": s, "success_rate": r} for s, r in evals]
        (d / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
        if stopped is not None:
            (d / "eval.json").write_text(json.dumps({"success_rate": evals[-1][1], "stopped_early": stopped}))
        return d

    stopped = run("stopped", [(5, 0.9), (10, 1.0)], stopped=True)
    ended = run("ended", [(5, 0.2), (10, 0.4)], stopped=False)  # reached its budget: not held
    going = run("going", [(5, 0.0), (10, 0.2), (15, 0.5), (20, 0.7)])  # no eval.json yet
    assert [stopped_early(d) for d in (stopped, ended, going)] == [True, False, False]
    recs = [
        ([json.loads(x) for x in (d / "metrics.jsonl").read_text().splitlines()], stopped_early(d))
        for d in (stopped, ended, going)
    ]
    steps, mean, std, held = eval_means(recs)
    assert steps.tolist() == [5, 10, 15, 20]
    assert held.tolist() == [0, 0, 1, 1]
    np.testing.assert_allclose(mean, [1.1 / 3, 1.6 / 3, 0.75, 0.85])  # 1.0 held at 15 and 20, "ended" absent
    assert std[2] == pytest.approx(0.25)
    assert [len(x) for x in eval_means([])] == [0, 0, 0, 0]
    with matplotlib.rc_context({"svg.fonttype": "none"}):
        svg = plot_runs({"harc": [stopped, going]}, tmp_path / "held.svg").read_text()
        plain = plot_runs({"harc": [ended, going]}, tmp_path / "plain.svg").read_text()
    assert "held at their last evaluation" in svg and "held at their last evaluation" not in plain


def test_a_plot_without_data_says_so(tmp_path):
    import matplotlib

    from harc_marl.runtime.report import plot_runs

    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "metrics.jsonl").write_text("")  # a run that has logged nothing yet
    episodes_only = tmp_path / "young"
    episodes_only.mkdir()
    row = {"kind": "episode", "step": 50, "success": 0.0, "avg20/success": 0.0}
    row.update({"avg20/intervention_rate": 0.5, "avg20/return": -1.0, "avg20/episode_steps": 50})
    (episodes_only / "metrics.jsonl").write_text(json.dumps(row) + "\n")
    with matplotlib.rc_context({"svg.fonttype": "none"}):  # text stays text in the SVG
        nothing = plot_runs({"harc": [empty]}, tmp_path / "nothing.svg").read_text()
        young = plot_runs({"harc": [episodes_only, empty]}, tmp_path / "young.svg").read_text()
    assert nothing.count("no episode yet") == 3 and "no evaluation yet" in nothing
    assert "no episode yet" not in young and "no evaluation yet" in young
