"""LeRobot datasets (v3.0) out of and into harc (docs/design.md §3.5): the documented layout, exact round
trips of the frames' data, videos that decode to the cameras' shape, the gripper's command mapping, a
run's training and evaluation episodes, and `--demos DIR`.

The `lerobot` package cannot be installed beside this project's torch (lerobot 0.4 pins torch < 2.11), so
the files are checked against LeRobot's documented format, read here with pyarrow and PyAV."""

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from envs.interfaces import CLOSE, OPEN, STAY
from harc_marl.data.demos import read_episodes, read_header
from harc_marl.data.lerobot import gripper_from_lerobot, gripper_to_lerobot, read_info
from tests.agent_fixtures import SMALL_RUN_FLAGS
from trainers import export_lerobot
from trainers import harc as harc_cli
from trainers.common import record_demos

ENV = "tennis_ball_pnp_v0"


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    root = tmp_path_factory.mktemp("lerobot")
    return {
        mode: record_demos(ENV, 2, root / f"{mode}.npz", {"obs_mode": mode, "image_size": 32}, seed=0, verbose=False)
        for mode in ("state", "pixels")
    }


def test_the_gripper_command_maps_to_lerobots_convention():
    # LeRobot's HIL-SERL teleoperators: 0 close, 1 stay, 2 open
    assert gripper_to_lerobot(np.array([OPEN, STAY, CLOSE])).tolist() == [2, 1, 0]
    assert gripper_from_lerobot(np.array([0.0, 1.0, 2.0])).tolist() == [CLOSE, STAY, OPEN]
    with pytest.raises(ValueError, match="0 .close., 1 .stay. or 2 .open."):
        gripper_from_lerobot(np.array([3.0]))


def test_state_demos_round_trip_exactly_in_the_documented_layout(demos, tmp_path):
    out = export_lerobot.main([str(demos["state"]), "--out", str(tmp_path / "ds")])
    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["fps"] == 10 and info["total_episodes"] == 2
    assert info["data_path"] == "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
    assert info["features"]["action"]["shape"] == [7] and info["features"]["action"]["names"][-1] == "gripper"
    assert info["features"]["observation.state"]["shape"] == [18]
    data = pq.read_table(out / "data" / "chunk-000" / "file-000.parquet").to_pydict()
    for name in ("timestamp", "frame_index", "episode_index", "index", "task_index", "observation.state"):
        assert name in data and name in info["features"]
    assert data["index"] == list(range(info["total_frames"]))
    episodes = pq.read_table(out / "meta" / "episodes" / "chunk-000" / "file-000.parquet").to_pylist()
    assert [(e["dataset_from_index"], e["dataset_to_index"]) for e in episodes] == [
        (0, episodes[0]["length"]),
        (episodes[0]["length"], info["total_frames"]),
    ]
    assert pq.read_table(out / "meta" / "tasks.parquet").to_pydict()["task"] == [f"{ENV} demonstration"]
    stats = json.loads((out / "meta" / "stats.json").read_text())
    assert set(stats["action"]) == {"min", "max", "mean", "std", "count"}
    _, original = read_episodes(demos["state"])
    _, back = read_episodes(out)
    assert len(back) == len(original) == 2
    for a, b in zip(original, back, strict=True):
        for k in a.fields:
            np.testing.assert_array_equal(a.fields[k], b.fields[k], err_msg=k)
        for k in a.frames:
            np.testing.assert_array_equal(a.frames[k], b.frames[k], err_msg=k)
    actions = np.asarray(data["action"])
    stored = np.concatenate([e.fields["a_d"] for e in original])
    np.testing.assert_array_equal(actions[:, 6], 2 - stored)  # the gripper in LeRobot's convention


def test_camera_frames_become_h264_videos_of_the_right_shape(demos, tmp_path):
    import av

    out = export_lerobot.main([str(demos["pixels"]), "--out", str(tmp_path / "ds")])
    info = read_info(out)
    assert info["features"]["observation.images.wrist"]["dtype"] == "video"
    assert info["features"]["observation.images.wrist"]["info"]["video.codec"] == "h264"
    video = out / "videos" / "observation.images.wrist" / "chunk-000" / "file-000.mp4"
    with av.open(str(video)) as container:
        decoded = [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]
    _, original = read_episodes(demos["pixels"])
    assert len(decoded) == sum(len(e) + 1 for e in original)  # each episode's T + 1 observations
    assert decoded[0].shape == (32, 32, 3)
    _, back = read_episodes(out)
    for a, b in zip(original, back, strict=True):
        for k in a.fields:
            np.testing.assert_array_equal(a.fields[k], b.fields[k], err_msg=k)
        np.testing.assert_array_equal(a.frames["proprio"], b.frames["proprio"])
        for cam in ("side", "wrist"):
            assert b.frames[cam].shape == a.frames[cam].shape and b.frames[cam].dtype == np.uint8
            assert np.abs(a.frames[cam].astype(int) - b.frames[cam]).mean() < 10  # lossy H.264, crf 18


def test_a_runs_training_and_evaluation_episodes_and_demos_from_a_dataset(demos, tmp_path):
    run = tmp_path / "run"
    flags = [
        "--steps",
        "150",
        "--training-starts",
        "50",
        "--image-size",
        "32",
        "--eval-every",
        "0",
        "--eval-episodes",
        "1",
    ]
    harc_cli.main(["--out", str(run), "--demos", str(demos["state"]), *SMALL_RUN_FLAGS, *flags])
    out = export_lerobot.main([str(run), "--out", str(tmp_path / "ds"), "--eval-episodes", "1"])
    episodes = pq.read_table(out / "meta" / "episodes" / "chunk-000" / "file-000.parquet").to_pylist()
    sources = [e["harc/source"] for e in episodes]
    assert sources.count("demonstration") == 2 and sources.count("evaluation") == 1 and "training" in sources
    data = pq.read_table(out / "data" / "chunk-000" / "file-000.parquet").to_pydict()
    training = [i for i, e in enumerate(data["episode_index"]) if sources[e] == "training"]
    assert len(training) == 150  # every stored training step
    assert any(data["complementary_info.is_intervention"][i] for i in training)  # the scripted operator acted
    assert read_header(out)["transitions"] == read_header(demos["state"])["transitions"]  # demos only
    again = tmp_path / "again"  # the dataset as --demos: its demonstrations fill the demo buffer
    harc_cli.main(["--out", str(again), "--demos", str(out), *SMALL_RUN_FLAGS, *flags[:6]])
    assert (again / "checkpoint.pt").exists()


def test_a_dataset_harc_did_not_write_is_checked_by_feature_and_shape(demos, tmp_path):
    out = export_lerobot.main([str(demos["state"]), "--out", str(tmp_path / "ds")])
    info = json.loads((out / "meta" / "info.json").read_text())
    del info["harc"]  # as LeRobot's own recorder would write it: no harc block
    (out / "meta" / "info.json").write_text(json.dumps(info))
    header = read_header(out)
    assert header["env_id"] is None and header["episodes"] == 2
    with pytest.raises(ValueError, match="needs the env's observations"):
        read_episodes(out)
    info["features"]["observation.state"]["shape"] = [5]
    (out / "meta" / "info.json").write_text(json.dumps(info))
    run = tmp_path / "run"
    with pytest.raises(SystemExit, match="feature 'observation.state' has shape \\[5\\]"):
        harc_cli.main(["--out", str(run), "--demos", str(out), *SMALL_RUN_FLAGS, "--steps", "5"])


def test_export_errors_are_one_line(demos, tmp_path, capsys):
    for argv, message in (
        ([str(tmp_path / "nothing"), "--out", str(tmp_path / "x")], "neither a run folder"),
        ([str(demos["state"]), "--out", str(tmp_path)], "exists"),
        ([str(demos["state"]), "--out", str(tmp_path / "y"), "--eval-episodes", "-1"], "--eval-episodes must be"),
    ):
        with pytest.raises(SystemExit):
            export_lerobot.main(argv)
        assert message in capsys.readouterr().err
    old = tmp_path / "old"
    (old / "meta").mkdir(parents=True)
    (old / "meta" / "info.json").write_text(json.dumps({"codebase_version": "v2.1"}))
    with pytest.raises(ValueError, match="version 'v2.1'.*v3.0"):
        read_header(old)
