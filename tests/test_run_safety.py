"""Nothing lost: interrupted runs checkpoint and resume, earlier logs are never appended to, resume refuses
what it cannot continue, a torn log line is tolerated (issue #12, DESIGN §3.5)."""

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from harc_marl.runtime.metrics import read_jsonl
from tests.agent_fixtures import SMALL_RUN_FLAGS
from trainers import harc as harc_cli
from trainers import hilserl as hilserl_cli

SMALL = SMALL_RUN_FLAGS
QUICK = [*SMALL, "--training-starts", "50", "--num-demos", "1", "--eval-episodes", "1", "--log-every", "50"]


def _run(out: Path, *extra: str) -> dict:
    return harc_cli.main(["--out", str(out), *QUICK, *extra])


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory) -> Path:
    """A 120-step run with a checkpoint and an evaluation at its end."""
    out = tmp_path_factory.mktemp("runs") / "done"
    _run(out, "--steps", "120", "--eval-every", "60", "--checkpoint-every", "60")
    return out


def _copy(src: Path, dst: Path) -> Path:
    import shutil

    shutil.copytree(src, dst)
    return dst


def test_sigint_checkpoints_says_how_to_resume_and_exits_130(tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "trainers.harc", "--out", str(out), *QUICK, "--steps", "100000"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=Path.cwd())
    deadline = time.time() + 120
    while time.time() < deadline:  # wait for training to be under way (the first learner record)
        log = out / "metrics.jsonl"
        if log.exists() and '"learner"' in log.read_text():
            break
        time.sleep(0.5)
    else:
        proc.kill()
        pytest.fail("the run never started training")
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and f"Resume with: {sys.executable} -m trainers.harc --resume --out" in err
    records = read_jsonl(out / "metrics.jsonl")
    stopped = records[-1]
    assert stopped["kind"] == "interrupted" and stopped["signal"] == signal.SIGINT
    resumed = _run(out, "--resume", "--steps", str(stopped["step"] + 20))
    assert resumed["env_steps"] == stopped["step"] + 20
    steps = [r["step"] for r in read_jsonl(out / "metrics.jsonl") if r["kind"] == "episode"]
    assert steps == sorted(steps)  # no episode logged twice


def test_a_run_saved_while_going_then_killed_resumes_from_the_copy_to_the_same_run(tmp_path):
    """The final comparison's session end (docs/results/final200/tools/end_session.sh --keep-running): a run
    still going is copied as of its last checkpoint (save_runs.sh), then dies (SIGKILL); from the copy it
    resumes to the run it would have been, log records and weights."""
    import shutil

    from harc_marl.data import checkpoint

    tools = Path(__file__).resolve().parents[1] / "docs" / "results" / "screen_pipeline" / "tools"
    flags = [*QUICK, "--steps", "360", "--checkpoint-every", "120", "--eval-every", "240", "--seed", "3"]
    straight, live = tmp_path / "straight", tmp_path / "src" / "x" / "s3"
    _run(straight, *flags)
    cmd = [sys.executable, "-m", "trainers.harc", "--out", str(live), *flags]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, cwd=Path.cwd())
    deadline = time.time() + 300
    while time.time() < deadline:  # past its checkpoint at 240, on its way to the next
        steps = [r["step"] for r in read_jsonl(live / "metrics.jsonl")] if (live / "metrics.jsonl").exists() else []
        if steps and max(steps) > 250:
            break
        time.sleep(0.2)
    proc.send_signal(signal.SIGSTOP)  # the instant of the copy (a tiny run would finish while torch loads)
    env = {**os.environ, "SAVE_PY": sys.executable}
    saved = subprocess.run(
        ["bash", str(tools / "save_runs.sh"), str(tmp_path / "src"), str(tmp_path / "saved")],
        env=env,
        capture_output=True,
        text=True,
    )
    proc.kill()
    proc.communicate(timeout=60)
    assert saved.returncode == 0, saved.stderr
    assert proc.returncode == -signal.SIGKILL  # killed before it finished
    copy = tmp_path / "saved" / "x" / "s3"
    assert checkpoint.load(copy / "checkpoint.pt")["env_step"] in (240, 360)
    shutil.rmtree(tmp_path / "src")  # the machine's own files are gone
    _run(copy, "--resume", *flags)
    a, b = checkpoint.load(straight / "checkpoint.pt"), checkpoint.load(copy / "checkpoint.pt")
    for k, v in a["core"]["model"].items():
        assert torch.equal(v, b["core"]["model"][k]), k

    def records(run):
        return [
            {k: v for k, v in r.items() if "elapsed" not in k}
            for r in read_jsonl(run / "metrics.jsonl")
            if r["kind"] in ("episode", "eval")
        ]

    assert records(copy) == records(straight)


def test_logs_without_a_checkpoint_are_never_appended_to(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "metrics.jsonl").write_text('{"kind": "episode", "step": 3}\n')
    with pytest.raises(SystemExit, match="logs of an earlier run without a checkpoint"):
        _run(out, "--steps", "60")
    _run(out, "--steps", "60", "--overwrite")
    assert all(r["step"] != 3 or r["kind"] != "episode" for r in read_jsonl(out / "metrics.jsonl"))


def test_resume_refuses_fewer_steps_and_another_method(finished_run, tmp_path):
    run = _copy(finished_run, tmp_path / "r")
    config = (run / "config.json").read_text()
    with pytest.raises(SystemExit, match="--steps 60 is below the checkpoint's step 120"):
        _run(run, "--resume", "--steps", "60")
    assert (run / "config.json").read_text() == config  # nothing rewritten
    with pytest.raises(SystemExit, match="has finished its 120 steps"):
        _run(run, "--resume", "--steps", "120")
    with pytest.raises(SystemExit, match="is a 'harc' run; resume it with python -m trainers.harc"):
        hilserl_cli.main(["--out", str(run), "--resume", *SMALL, "--steps", "200"])


def test_resume_tolerates_a_torn_last_line_rebuilds_tb_and_redoes_a_lost_evaluation(finished_run, tmp_path):
    run = _copy(finished_run, tmp_path / "r")
    records = read_jsonl(run / "metrics.jsonl")
    kept = [r for r in records if not (r["kind"] == "eval" and r["step"] == 120)]  # as if killed mid-eval
    (run / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in kept) + '{"kind": "epis')
    _run(run, "--resume", "--steps", "140", "--eval-every", "60")
    after = read_jsonl(run / "metrics.jsonl")
    assert [r["step"] for r in after if r["kind"] == "eval"] == [60, 120, 140]  # 120 redone, then the end
    events = [p for p in (run / "tb").iterdir() if p.name.startswith("events.")]
    assert len(events) == 1  # tb/ rebuilt from the kept records, not appended to
    (run / "metrics.jsonl").write_text('{"kind": "episode", "step": 1}\nnot json\n{"kind": "episode", "step": 2}\n')
    with pytest.raises(ValueError, match=r"metrics.jsonl: line 2 is not a metrics record"):
        read_jsonl(run / "metrics.jsonl")
    assert os.path.getsize(run / "metrics.jsonl") > 0


@pytest.mark.parametrize(
    "damage",
    [
        lambda p: p.write_text("a text file, not an archive"),
        lambda p: p.write_bytes(p.read_bytes()[: len(p.read_bytes()) // 2]),
        lambda p: p.write_bytes(b""),
    ],
    ids=["text", "truncated", "empty"],
)
def test_damaged_demo_buffer_and_checkpoint_files_are_one_clear_error(finished_run, tmp_path, damage):
    from harc_marl.data import checkpoint
    from harc_marl.data.demos import read_header
    from harc_marl.data.replay import ReplayBuffer

    run = _copy(finished_run, tmp_path / "r")
    demos = run / "demos.npz"
    buffer = next(run.glob("policy_buffer_*.npz"))
    for path in (demos, buffer, run / "checkpoint.pt"):
        damage(path)
    for read, path in ((read_header, demos), (ReplayBuffer.load, buffer), (checkpoint.load, run / "checkpoint.pt")):
        with pytest.raises(ValueError) as err:
            read(path)
        message = str(err.value)
        assert message.startswith(str(path)) and "pickle" not in message.lower() and "weights_only" not in message
    with pytest.raises(SystemExit) as stop:  # the CLI: one line naming the file, no traceback
        _run(tmp_path / "new", "--steps", "60", "--demos", str(demos))
    assert str(demos) in str(stop.value) and "pickle" not in str(stop.value).lower()
    with pytest.raises(SystemExit, match="checkpoint.pt: not a readable harc checkpoint"):
        _run(run, "--resume", "--steps", "200")


def test_resume_without_config_json_uses_the_checkpoints_copy(finished_run, tmp_path):
    run = _copy(finished_run, tmp_path / "r")
    (run / "config.json").unlink()
    result = _run(run, "--resume", "--steps", "130")
    assert result["env_steps"] == 130 and (run / "config.json").exists()


@pytest.mark.parametrize(
    "flags, message",
    [
        (["--image-size", "5"], "--image-size must be an int in \\[16, 480\\]"),
        (["--buffer-capacity", "100"], "--buffer-capacity 100 cannot hold 1 demonstrations"),
        (["--device", "cuda"], "cuda"),
        (["--env", "nope_v0"], "invalid choice: 'nope_v0'"),
    ],
)
def test_bad_config_stops_before_any_folder_or_demo(tmp_path, flags, message, capsys):
    import torch

    if flags[:2] == ["--device", "cuda"] and torch.cuda.is_available():
        pytest.skip("a CUDA device is present")
    out = tmp_path / "run"
    with pytest.raises(SystemExit) as stop:
        _run(out, "--steps", "60", *flags)
    assert re.search(message, str(stop.value) + capsys.readouterr().err)
    assert not out.exists()


def test_presets_refuse_an_explicit_flag_they_override(tmp_path, capsys):
    with pytest.raises(SystemExit):
        hilserl_cli.main(["--help"])
    assert re.search(r"--norm \{rms,layer\}\s+[^\n]*\(default: layer\)", capsys.readouterr().out)  # --help: layer
    with pytest.raises(
        SystemExit, match="norm=.rms. \\(method .hilserl. is defined with .layer.\\): leave these flags out"
    ):
        hilserl_cli.main(["--out", str(tmp_path / "h"), *QUICK, "--steps", "60", "--norm", "rms"])
    assert not (tmp_path / "h").exists()


def _parsers(module_main, argv=("--help",)):
    """The ArgumentParser a CLI builds, captured at parse time."""
    import argparse

    seen = []
    original = argparse.ArgumentParser.parse_args

    def capture(self, args=None, namespace=None):
        seen.append(self)
        raise _CapturedError

    argparse.ArgumentParser.parse_args = capture
    try:
        module_main(list(argv))
    except _CapturedError:
        pass
    finally:
        argparse.ArgumentParser.parse_args = original
    return seen


class _CapturedError(Exception):
    pass


def test_every_cli_shows_its_defaults_and_has_help_on_every_flag():
    import argparse
    import importlib.util

    mains = {"trainers.harc": harc_cli.main, "trainers.hilserl": hilserl_cli.main}
    from trainers import evaluate, record_demos

    mains.update({"trainers.evaluate": evaluate.main, "trainers.record_demos": record_demos.main})
    for path in [*Path("benchmarks").glob("*.py"), *Path("scripts").glob("*.py")]:
        spec = importlib.util.spec_from_file_location(path.stem, path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        mains[str(path)] = module.main
    for name, main in mains.items():
        parsers = _parsers(main)
        assert parsers, name
        parser = parsers[0]
        assert issubclass(parser.formatter_class, argparse.ArgumentDefaultsHelpFormatter), name
        for action in parser._actions:
            if action.dest != "help":
                assert action.help, f"{name}: {action.option_strings or action.dest} has no help"


def test_library_api_train_then_load_run(tmp_path):
    """`train(cfg)` from a RunConfig (no CLI) and `load_run(dir)`, as the README's library example."""
    import numpy as np

    from harc_marl.config import RunConfig
    from harc_marl.runtime.trainer import load_run
    from trainers.common import train

    cfg = RunConfig()
    cfg.train.env, cfg.train.steps, cfg.train.out, cfg.train.progress = (
        "tennis_ball_pnp_v0",
        60,
        str(tmp_path / "r"),
        False,
    )
    cfg.train.num_demos, cfg.train.training_starts, cfg.train.eval_episodes = 1, 50, 1
    cfg.agent.hidden_dim, cfg.agent.batch_size, cfg.agent.vector_features = 32, 32, 16
    result = train(cfg)
    assert result["env_steps"] == 60 and cfg.train.steps == 60  # the caller's config is not modified
    run = load_run(tmp_path / "r")
    assert run.cfg.env.obs_mode == "state" and run.cfg.train.steps == 60
    obs = {k: np.zeros(s, np.float32) for k, s in run.spec.obs_shapes.items()}
    a_c, a_d = run.policy.act(obs, obs)
    assert a_c.shape == (6,) and a_d in (0, 1, 2)


def test_two_writers_of_one_file_at_once_each_rename_a_whole_file_and_a_failed_write_keeps_the_old(tmp_path):
    """Two runs that record the same demo set at once write one path together (safe_io.write_atomic)."""
    import threading

    from harc_marl.data.safe_io import write_atomic

    path, halfway = tmp_path / "demos_s200.npz", threading.Barrier(2)

    def writer(byte: bytes):
        def write(f):
            f.write(byte * 1000)
            f.flush()
            halfway.wait(timeout=10)  # both writers are halfway through before either goes on
            f.write(byte * 1000)

        return threading.Thread(target=write_atomic, args=(path, write))

    threads = [writer(b"a"), writer(b"b")]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert path.read_bytes() in (b"a" * 2000, b"b" * 2000)  # one writer's whole file, not a mix
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demos_s200.npz"]  # no temp file left

    def broken(f):
        f.write(b"half")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        write_atomic(path, broken)
    assert path.read_bytes() in (b"a" * 2000, b"b" * 2000) and len(list(tmp_path.iterdir())) == 1
