"""What a new user hits first (issue: a house a newcomer can live in): every bad flag is refused in one
line naming the flag before any folder or demo exists, evaluations stop on Ctrl-C, help shows defaults."""

import dataclasses
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import envs
from harc_marl.cli import load_script
from harc_marl.config import AgentConfig, EnvConfig, OperatorConfig, TrainConfig
from tests.agent_fixtures import SMALL_RUN_FLAGS
from trainers import evaluate as evaluate_cli
from trainers import harc as harc_cli
from trainers import record_demos as record_cli
from trainers.common import record_demos

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize(
    "flags, message",
    [
        (["--seed", "-1"], "--seed must be in .0, 2..32."),
        (["--seed", "99999999999999999999"], "--seed must be in .0, 2..32."),
        (["--budget", "-5"], "--budget must be >= -1"),
        (["--log-every", "-1"], "--log-every must be >= 0"),
        (["--ensemble-size", "2", "--target-subset", "3"], "--target-subset must be in"),
    ],
)
def test_a_bad_flag_is_refused_by_its_name_before_any_folder(tmp_path, flags, message):
    out = tmp_path / "run"
    with pytest.raises(SystemExit, match=message):
        harc_cli.main(["--out", str(out), *SMALL_RUN_FLAGS, *flags])
    assert not out.exists()  # no half-made folder blocks the corrected rerun


def test_an_unusable_out_is_one_clear_line(tmp_path):
    existing = tmp_path / "a_file"
    existing.write_text("x")
    with pytest.raises(SystemExit, match="cannot make the run folder"):
        harc_cli.main(["--out", str(existing), "--steps", "5", *SMALL_RUN_FLAGS])
    with pytest.raises(SystemExit, match="cannot make the run folder"):
        harc_cli.main(["--out", "/proc/harc-run", "--steps", "5", *SMALL_RUN_FLAGS])


def test_a_missing_teleop_package_is_refused_before_the_demos(tmp_path, monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "pynput" else real(name, *a))
    with pytest.raises(SystemExit, match=r"--operator keyboard: .*pip install"):
        harc_cli.main(["--out", str(tmp_path / "r"), "--operator", "keyboard", *SMALL_RUN_FLAGS])
    assert not (tmp_path / "r").exists()


def test_argument_errors_are_one_line_and_a_pointer_to_help():
    proc = subprocess.run(
        [sys.executable, "-m", "trainers.harc", "--steps", "many"], cwd=ROOT, capture_output=True, text=True
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 2 and "invalid int value: 'many'" in lines[0] and "--help" in lines[1]


def test_evaluate_and_record_demos_refuse_bad_counts_and_paths(tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    (run / "checkpoint.pt").write_bytes(b"")
    for n in ("0", "-3"):
        with pytest.raises(SystemExit):
            evaluate_cli.main(["--run", str(run), "--episodes", n])
        assert "--episodes must be >= 1" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        record_cli.main(["--env", "tennis_ball_pnp_v0", "--episodes", "1", "--out", "/proc/harc/x.npz"])
    assert "cannot write there" in capsys.readouterr().err


def test_render_size_is_checked():
    for bad in ((0, 0), 480, (480, 640, 3), (8, 8)):
        with pytest.raises(ValueError, match="render_size"):
            envs.make("tennis_ball_pnp_v0", obs_mode="state", render_size=bad)


def test_sim_server_help_shows_defaults_and_never_the_token():
    env = {**os.environ, "HARC_ROBOT_TOKEN": "s3cret-token"}
    proc = subprocess.run(
        [sys.executable, "-m", "envs.real.sim_server", "--help"], cwd=ROOT, capture_output=True, text=True, env=env
    )
    assert proc.returncode == 0 and "(default: 8765)" in proc.stdout and "TCP port" in proc.stdout
    assert "s3cret-token" not in proc.stdout


class _InterruptingEnv:
    """An evaluation env that sends SIGINT to this process at its `at`-th step (a Ctrl-C mid-evaluation)."""

    def __init__(self, env, at: int):
        self._env, self._at, self._n = env, at, 0

    def __getattr__(self, name):
        return getattr(self._env, name)

    def step(self, action):
        self._n += 1
        if self._n == self._at:
            os.kill(os.getpid(), signal.SIGINT)
        return self._env.step(action)


def _small_run(tmp_path, demos: int):
    """Demos and a small in-process RunConfig for the Trainer-level tests here."""
    from harc_marl.config import RunConfig

    path = tmp_path / "demos.npz"
    record_demos("tennis_ball_pnp_v0", demos, path, {"obs_mode": "state"}, verbose=False)
    cfg = RunConfig()
    cfg.train.progress, cfg.train.log_every = False, 0
    cfg.agent.hidden_dim, cfg.agent.batch_size, cfg.agent.vector_features = 16, 16, 8
    return path, cfg


def test_ctrl_c_during_an_evaluation_stops_it_and_resume_redoes_it(tmp_path):
    from harc_marl.runtime.trainer import RunInterrupted, Trainer
    from trainers.common import make_env

    demos, cfg = _small_run(tmp_path, 2)
    cfg.train.steps, cfg.train.eval_every, cfg.train.eval_episodes = 60, 40, 3
    cfg.train.training_starts, cfg.train.checkpoint_every = 20, 0
    run = tmp_path / "run"

    def trainer(resume: bool, interrupt_at: int | None):
        def eval_env():
            env = make_env(cfg, for_eval=True)
            return env if interrupt_at is None else _InterruptingEnv(env, interrupt_at)

        return Trainer(cfg, run, lambda: make_env(cfg), eval_env, envs.make_expert, None if resume else demos, resume)

    with pytest.raises(RunInterrupted) as stop:
        trainer(False, interrupt_at=5).run()  # the evaluation due at step 40
    assert stop.value.step == 40 and stop.value.code == 130
    records = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    assert not [r for r in records if r["kind"] == "eval"] and records[-1]["kind"] == "interrupted"
    result = trainer(True, interrupt_at=None).run()
    evals = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines() if '"eval"' in x]
    assert [r["step"] for r in evals] == [40, 60] and result["env_steps"] == 60
    assert np.isfinite(result["success_rate"])


def test_a_damaged_checkpoint_names_the_previous_one_and_overwrite_starts_over(tmp_path, capsys):
    run = tmp_path / "run"
    flags = [*SMALL_RUN_FLAGS, "--num-demos", "2", "--training-starts", "20", "--eval-every", "0"]
    flags += ["--eval-episodes", "1", "--checkpoint-every", "30", "--log-every", "0"]
    harc_cli.main(["--out", str(run), "--steps", "70", *flags])
    prev = run / "checkpoint.prev.pt"
    assert prev.exists()  # the checkpoint of step 60 (the last periodic one) before the final one of step 70
    kept = sorted(p.name for p in run.glob("policy_buffer_*.npz"))
    assert kept == ["policy_buffer_000000060.npz", "policy_buffer_000000070.npz"]
    (run / "checkpoint.pt").write_bytes(b"garbage")
    with pytest.raises(SystemExit, match=r"previous checkpoint \(env step 60\).*mv .*checkpoint.prev.pt"):
        harc_cli.main(["--out", str(run), "--resume", "--steps", "80", "--no-progress"])
    prev.replace(run / "checkpoint.pt")  # fall back to it, as the message says
    result = harc_cli.main(["--out", str(run), "--resume", "--steps", "80", "--no-progress", "--threads", "1"])
    assert result["env_steps"] == 80
    (run / "checkpoint.pt").write_bytes(b"garbage")
    with pytest.raises(SystemExit, match="already holds a run"):
        harc_cli.main(["--out", str(run), "--steps", "40", *flags])
    result = harc_cli.main(["--out", str(run), "--steps", "40", "--overwrite", *flags])
    assert result["env_steps"] == 40


def test_eval_video_writes_mp4s_of_render_beside_wrist_and_tensorboard_videos(tmp_path):
    import cv2
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    run = tmp_path / "run"
    flags = [*SMALL_RUN_FLAGS, "--num-demos", "2", "--training-starts", "20", "--eval-every", "0"]
    flags += ["--eval-episodes", "2", "--eval-video", "1", "--log-every", "0"]
    harc_cli.main(["--out", str(run), "--steps", "30", *flags])
    videos = sorted((run / "videos").glob("*.mp4"))
    assert [v.name for v in videos] == ["eval_000000030_ep0.mp4"]  # the first episode of the one evaluation
    cap = cv2.VideoCapture(str(videos[0]))
    ok, frame = cap.read()
    count = 1 + sum(1 for _ in iter(lambda: cap.read()[0], False))
    assert ok and frame.shape == (240, 320 + 240, 3) and count > 10  # render camera beside the wrist, 240 px
    acc = EventAccumulator(str(run / "tb"), size_guidance={"images": 0})
    acc.Reload()
    assert "eval/video_0" in acc.Tags()["images"]
    gif = acc.Images("eval/video_0")[0]
    assert gif.encoded_image_string[:6] == b"GIF89a" and gif.step == 30


def test_eval_video_cost_benchmark_prints_both_side_by_side(capsys):
    bench = load_script(ROOT / "benchmarks" / "eval_video_cost.py")
    result = bench.main(["--episodes", "1"])
    assert result["per_step"]["video"] > result["per_step"]["plain"] > 0
    assert "video costs" in capsys.readouterr().out


def test_help_lists_a_first_runs_flags_and_help_all_every_one(capsys):
    def options(argv) -> list[str]:
        with pytest.raises(SystemExit):
            harc_cli.main(argv)
        return [line.split()[0] for line in capsys.readouterr().out.splitlines() if line.startswith("  --")]

    short, full = options(["--help"]), options(["--help-all"])
    assert len(short) <= 60 and "--steps" in short and "--critic-lr" not in short
    fields = [f for c in (TrainConfig, EnvConfig, AgentConfig, OperatorConfig) for f in dataclasses.fields(c)]
    assert {"--" + f.name.replace("_", "-") for f in fields} <= {o.rstrip(",") for o in full}
    with pytest.raises(SystemExit):
        harc_cli.main(["--help-all"])
    assert "next_gripper_value {expected, policy_greedy, critic_greedy, data}" in capsys.readouterr().out


@pytest.mark.parametrize(
    "flags, message",
    [
        (["--method", "harc_joint", "--joint", "nope=1"], "unknown joint option 'nope'"),
        (["--method", "harc_joint", "--joint", "grasp_head=sideways"], "joint option grasp_head must be one of"),
        (["--method", "harc_joint", "--joint", "grasp_head"], "--joint takes NAME=VALUE"),
        (["--joint", "grasp_head=residual"], "does not apply to method 'harc': it has no joint critic"),
    ],
)
def test_a_bad_joint_option_is_one_line_before_any_folder(tmp_path, capsys, flags, message):
    out = tmp_path / "run"
    with pytest.raises(SystemExit) as stop:
        harc_cli.main(["--out", str(out), *SMALL_RUN_FLAGS, *flags])
    assert message in str(stop.value) + capsys.readouterr().err and not out.exists()


def test_joint_options_reach_the_config_typed():
    from trainers.common import build_parser, config_from_args

    parser = build_parser("harc", "", ("harc", "harc_joint"))
    argv = ["--method", "harc_joint", "--joint", "grasp_head=residual", "--joint", "gripper_entropy_backup=false"]
    cfg = config_from_args(parser.parse_args(argv))
    assert cfg.agent.joint == {"grasp_head": "residual", "gripper_entropy_backup": False}
    from harc_marl.agents.methods import make_method

    options = make_method(cfg.agent).options
    assert options.grasp_head == "residual" and options.gripper_entropy_backup is False
    assert options.next_gripper_value == "expected"  # the rest at their defaults


def test_recording_demos_says_how_far_it_is(tmp_path, capsys):
    record_demos("tennis_ball_pnp_v0", 2, tmp_path / "d.npz", seed=0, progress_every=0.0)
    out = capsys.readouterr().out
    assert "recording demos: 0 of 2 (0 tries" in out and "recording demos: 1 of 2" in out
    assert "recorded 2 successful expert episodes" in out


class _DoubleInterruptEnv(_InterruptingEnv):
    """A training env that sends two SIGINTs at once at its `at`-th step (Ctrl-C pressed twice)."""

    def step(self, action):
        self._n += 1
        if self._n == self._at:
            os.kill(os.getpid(), signal.SIGINT)
            os.kill(os.getpid(), signal.SIGINT)
        return self._env.step(action)


def test_two_signals_before_the_first_checkpoint_say_there_is_nothing_to_resume(tmp_path, monkeypatch, capsys):
    import trainers.common as common

    make = common.make_env
    monkeypatch.setattr(
        common,
        "make_env",
        lambda cfg, for_eval=False: make(cfg, for_eval) if for_eval else _DoubleInterruptEnv(make(cfg), 30),
    )
    run = tmp_path / "run"
    flags = [*SMALL_RUN_FLAGS, "--num-demos", "1", "--training-starts", "10", "--eval-every", "0"]
    with pytest.raises(SystemExit) as stop:
        harc_cli.main(["--out", str(run), "--steps", "200", "--checkpoint-every", "0", *flags])
    err = capsys.readouterr().err
    assert stop.value.code == 130 and "before the first checkpoint" in err and "--overwrite" in err
    assert "before training started" not in err


def test_stop_at_ends_training_after_two_evaluations_in_a_row_reach_it(tmp_path, monkeypatch):
    from harc_marl.runtime.trainer import Trainer
    from trainers.common import make_env

    demos, cfg = _small_run(tmp_path, 1)
    cfg.train.steps, cfg.train.eval_every, cfg.train.eval_episodes = 200, 30, 1
    cfg.train.training_starts, cfg.train.stop_at = 20, 0.9
    scores = iter([0.95, 0.5, 0.9, 1.0, 1.0, 1.0])  # evaluations at 30, 60, 90, 120: 90 and 120 meet it

    def fake_evaluate(self):
        return {"success_rate": next(scores), "eval_episodes": 1}

    monkeypatch.setattr(Trainer, "_evaluate", fake_evaluate)
    run = tmp_path / "run"
    result = Trainer(cfg, run, lambda: make_env(cfg), lambda: make_env(cfg, True), envs.make_expert, demos).run()
    assert result["env_steps"] == 120 and result["stopped_early"] and result["success_rate"] == 1.0
    evals = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines() if '"eval"' in x]
    assert [r["step"] for r in evals] == [30, 60, 90, 120]  # no extra final evaluation
    assert json.loads((run / "eval.json").read_text())["stopped_early"] is True
    with pytest.raises(ValueError, match="stopped at env step 120 .--stop-at 0.9.: pass a higher --stop-at"):
        Trainer(cfg, run, lambda: make_env(cfg), lambda: make_env(cfg, True), envs.make_expert, None, True).run()
