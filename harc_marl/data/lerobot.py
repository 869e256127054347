"""Episodes to and from a LeRobot dataset, format v3.0 (docs/design.md §3.5; the `lerobot` extra: pyarrow, av).

The layout LeRobot documents: `meta/info.json` (features, fps, path templates), `meta/stats.json`,
`meta/tasks.parquet`, `meta/episodes/chunk-000/file-000.parquet` (one row per episode: its length,
offsets into the data file and into each video), `data/chunk-000/file-000.parquet` (one row per frame)
and `videos/<key>/chunk-000/file-000.mp4` (H.264, every episode one after another). This module writes
one file of each (it splits nothing: a harc run holds at most a few hundred MB of frames).

A harc episode (T transitions, T + 1 observations) becomes T LeRobot frames: frame t holds observation
t, the action taken there and what it brought (`next.reward`, `next.done`). The observation after the
last action, which LeRobot's frames have no row for, is kept as the episode's last video frame and, for
vector observations, in the episode row (`harc/final/<key>`), so the transitions come back whole.

Names: `proprio` is `observation.state`, `scene_state` `observation.environment_state` (LeRobot's name
for privileged object features), any other vector `observation.<key>`, a camera
`observation.images.<key>`. `action` is [the arm's 6-D delta pose, the gripper command] with the gripper
in LeRobot's HIL-SERL convention (its gamepad and keyboard teleoperators: 0 close, 1 stay, 2 open;
harc's gripper agent has 0 open, 1 stay, 2 close): `lerobot = 2 - harc`. Per frame also:
`complementary_info.discrete_penalty` (the gripper's switch penalty, LeRobot's name),
`complementary_info.is_intervention` (a human or scripted operator acted), and harc's own
`complementary_info.potential`, `.next_potential` (the grasp potential Phi(s), Phi(s')) and `.truncated`.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from harc_marl.data.replay import FIELDS
from harc_marl.data.safe_io import write_json_atomic

CODEBASE_VERSION = "v3.0"
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-000/file-000.parquet"
TASKS_PATH = "meta/tasks.parquet"
ARM_NAMES = ["dx", "dy", "dz", "droll", "dpitch", "dyaw"]
SOURCES = ("demonstration", "training", "evaluation")  # harc/source of an episode row


@dataclass
class Episode:
    """One episode: `frames` {obs key: (T + 1, ...)}, `fields` {harc_marl.data.replay.FIELDS: (T, ...)}."""

    frames: dict[str, np.ndarray]
    fields: dict[str, np.ndarray]
    source: str = "demonstration"
    extra: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.fields["a_d"])


def gripper_to_lerobot(a_d: np.ndarray) -> np.ndarray:
    """harc's gripper action (0 open, 1 stay, 2 close) as LeRobot's (0 close, 1 stay, 2 open)."""
    return 2 - np.asarray(a_d)


def gripper_from_lerobot(command: np.ndarray) -> np.ndarray:
    """LeRobot's gripper command (0 close, 1 stay, 2 open; rounded) as harc's gripper action."""
    command = np.rint(np.asarray(command, np.float64)).astype(np.int64)
    if command.size and (command.min() < 0 or command.max() > 2):
        raise ValueError(f"gripper commands must be 0 (close), 1 (stay) or 2 (open), got {sorted(set(command))}")
    return 2 - command


def feature_name(key: str, is_image: bool) -> str:
    if is_image:
        return f"observation.images.{key}"
    return {"proprio": "observation.state", "scene_state": "observation.environment_state"}.get(
        key, f"observation.{key}"
    )


def _require():
    try:
        import av
        import pyarrow
        import pyarrow.parquet
    except ImportError as err:  # pragma: no cover - the extra is part of dev
        raise RuntimeError(f"LeRobot datasets need pyarrow and av: pip install 'harc-marl[lerobot]' ({err})") from None
    return pyarrow, pyarrow.parquet, av


# ---------------------------------------------------------------------------------------------- writing
def write_dataset(
    out: str | Path,
    episodes: list[Episode],
    obs_spec: dict,
    fps: int,
    env_id: str,
    env_options: dict,
    robot_type: str | None = None,
) -> Path:
    """Write `episodes` as a LeRobot v3.0 dataset in the new folder `out` (refused if it exists)."""
    pa, pq, _ = _require()
    out = Path(out)
    if out.exists():
        raise ValueError(f"{out} exists: the export writes a new dataset folder")
    if not episodes:
        raise ValueError("no episodes to export")
    spec = {k: (tuple(s), np.dtype(d)) for k, (s, d) in obs_spec.items()}
    images = sorted(k for k, (s, _) in spec.items() if len(s) == 3)
    vectors = sorted(k for k in spec if k not in images)
    tmp = out.with_name(out.name + ".partial")
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        tasks = [f"{env_id} {s}" for s in SOURCES if any(e.source == s for e in episodes)]
        columns, rows = _frames_table(episodes, vectors, fps, tasks, env_id)
        (tmp / "data/chunk-000").mkdir(parents=True)
        pq.write_table(pa.table(_arrow_columns(pa, columns)), tmp / DATA_PATH.format(chunk_index=0, file_index=0))
        video_rows = {
            k: _write_video(
                tmp / VIDEO_PATH.format(video_key=feature_name(k, True), chunk_index=0, file_index=0), episodes, k, fps
            )
            for k in images
        }
        for i, ep in enumerate(episodes):
            for k in images:
                rows[i].update(video_rows[k][i])
            for k in vectors:
                rows[i][f"harc/final/{k}"] = ep.frames[k][-1].astype(np.float32).tolist()
        (tmp / "meta/episodes/chunk-000").mkdir(parents=True)
        pq.write_table(pa.Table.from_pylist(rows), tmp / EPISODES_PATH)
        pq.write_table(pa.table({"task_index": list(range(len(tasks))), "task": tasks}), tmp / TASKS_PATH)
        features = _features(spec, images, vectors, fps)
        info = {
            "codebase_version": CODEBASE_VERSION,
            "robot_type": robot_type,
            "total_episodes": len(episodes),
            "total_frames": int(sum(len(e) for e in episodes)),
            "total_tasks": len(tasks),
            "chunks_size": 1000,
            "data_files_size_in_mb": 100,
            "video_files_size_in_mb": 200,
            "fps": int(fps),
            "splits": {"train": f"0:{len(episodes)}"},
            "data_path": DATA_PATH,
            "video_path": VIDEO_PATH if images else None,
            "features": features,
            # what harc needs to use the dataset as demos: the env and its observation layout
            "harc": {
                "env_id": env_id,
                "env_options": env_options,
                "obs_spec": {k: [list(s), d.str] for k, (s, d) in sorted(spec.items())},
            },
        }
        write_json_atomic(tmp / "meta/info.json", info)
        write_json_atomic(tmp / "meta/stats.json", _stats(columns, episodes, images, features))
        tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def _frames_table(episodes: list[Episode], vectors: list[str], fps: int, tasks: list[str], env_id: str):
    cols: dict[str, list] = {}
    rows = []
    index = 0
    for e, ep in enumerate(episodes):
        n = len(ep)
        f = ep.fields
        action = np.concatenate([f["a_c"].astype(np.float32), gripper_to_lerobot(f["a_d"])[:, None]], 1)
        per_frame = {
            **{feature_name(k, False): ep.frames[k][:n].astype(np.float32) for k in vectors},
            "action": action.astype(np.float32),
            "next.reward": f["r_task"].astype(np.float32),
            "next.done": (f["terminated"] | f["truncated"]).astype(bool),
            "complementary_info.discrete_penalty": f["switch_penalty"].astype(np.float32),
            "complementary_info.is_intervention": f["intervened"].astype(bool),
            "complementary_info.potential": f["potential"].astype(np.float32),
            "complementary_info.next_potential": f["next_potential"].astype(np.float32),
            "complementary_info.truncated": f["truncated"].astype(bool),
            "timestamp": (np.arange(n) / fps).astype(np.float32),
            "frame_index": np.arange(n, dtype=np.int64),
            "episode_index": np.full(n, e, np.int64),
            "index": np.arange(index, index + n, dtype=np.int64),
            "task_index": np.full(n, tasks.index(f"{env_id} {ep.source}"), np.int64),
        }
        for k, v in per_frame.items():
            cols.setdefault(k, []).append(v)
        rows.append(
            {
                "episode_index": e,
                "tasks": [f"{env_id} {ep.source}"],
                "length": n,
                "data/chunk_index": 0,
                "data/file_index": 0,
                "dataset_from_index": index,
                "dataset_to_index": index + n,
                "meta/episodes/chunk_index": 0,
                "meta/episodes/file_index": 0,
                "harc/source": ep.source,
                "harc/terminated": bool(f["terminated"][-1]),
            }
        )
        index += n
    return {k: np.concatenate(v) for k, v in cols.items()}, rows


def _arrow_columns(pa, columns: dict) -> dict:
    """numpy columns as typed Arrow arrays: a vector feature a list<float32> per frame."""
    out = {}
    for k, v in columns.items():
        if v.ndim == 2:
            out[k] = pa.ListArray.from_arrays(
                pa.array(np.arange(0, v.size + 1, v.shape[1], dtype=np.int32)), pa.array(v.reshape(-1))
            )
        else:
            out[k] = pa.array(v)
    return out


def _write_video(path: Path, episodes: list[Episode], key: str, fps: int) -> list[dict]:
    """Every episode's T + 1 frames of camera `key` one after another in one H.264 mp4; per episode its
    span in the file (LeRobot's from / to timestamps over its T frames, the extra last frame after)."""
    _, _, av = _require()
    path.parent.mkdir(parents=True, exist_ok=True)
    h, w = episodes[0].frames[key].shape[1:3]
    spans, start = [], 0
    with av.open(str(path), "w") as container:
        stream = container.add_stream("libx264", rate=int(fps))
        stream.width, stream.height, stream.pix_fmt = w, h, "yuv420p"
        stream.options = {"crf": "18", "g": "2"}  # LeRobot's key-frame spacing: fast random access
        for ep in episodes:
            for frame in ep.frames[key]:
                for packet in stream.encode(av.VideoFrame.from_ndarray(np.ascontiguousarray(frame), format="rgb24")):
                    container.mux(packet)
            name = feature_name(key, True)
            spans.append(
                {
                    f"videos/{name}/chunk_index": 0,
                    f"videos/{name}/file_index": 0,
                    f"videos/{name}/from_timestamp": start / fps,
                    f"videos/{name}/to_timestamp": (start + len(ep)) / fps,
                }
            )
            start += len(ep) + 1
        for packet in stream.encode():
            container.mux(packet)
    return spans


def _features(spec: dict, images: list[str], vectors: list[str], fps: int) -> dict:
    features: dict[str, dict] = {}
    for k in images:
        h, w, c = spec[k][0]
        features[feature_name(k, True)] = {
            "dtype": "video",
            "shape": [h, w, c],
            "names": ["height", "width", "channels"],
            "info": {
                "video.height": h,
                "video.width": w,
                "video.codec": "h264",
                "video.pix_fmt": "yuv420p",
                "video.is_depth_map": False,
                "video.fps": int(fps),
                "video.channels": c,
                "has_audio": False,
            },
        }
    for k in vectors:
        features[feature_name(k, False)] = {"dtype": "float32", "shape": list(spec[k][0]), "names": None}
    features["action"] = {"dtype": "float32", "shape": [7], "names": [*ARM_NAMES, "gripper"]}
    features["next.reward"] = {"dtype": "float32", "shape": [1], "names": None}
    features["next.done"] = {"dtype": "bool", "shape": [1], "names": None}
    for name, dtype in (
        ("discrete_penalty", "float32"),
        ("is_intervention", "bool"),
        ("potential", "float32"),
        ("next_potential", "float32"),
        ("truncated", "bool"),
    ):
        features[f"complementary_info.{name}"] = {"dtype": dtype, "shape": [1], "names": [name]}
    for name, dtype in (
        ("timestamp", "float32"),
        ("frame_index", "int64"),
        ("episode_index", "int64"),
        ("index", "int64"),
        ("task_index", "int64"),
    ):
        features[name] = {"dtype": dtype, "shape": [1], "names": None}
    return features


def _stats(columns: dict, episodes: list[Episode], images: list[str], features: dict) -> dict:
    """meta/stats.json: min, max, mean, std and count per numeric feature; cameras per channel in [0, 1]."""
    out = {}
    for name, values in columns.items():
        if features[name]["dtype"] not in ("float32", "int64", "bool"):
            continue
        a = values.astype(np.float64).reshape(len(values), -1)
        out[name] = {
            "min": a.min(0).tolist(),
            "max": a.max(0).tolist(),
            "mean": a.mean(0).tolist(),
            "std": a.std(0).tolist(),
            "count": [len(a)],
        }
    for k in images:
        px = np.concatenate([ep.frames[k][: len(ep)] for ep in episodes]).reshape(-1, 3).astype(np.float64) / 255
        out[feature_name(k, True)] = {
            s: [[[float(v)]] for v in fn(px, 0)]
            for s, fn in (("min", np.min), ("max", np.max), ("mean", np.mean), ("std", np.std))
        } | {"count": [len(px)]}
    return out


# ---------------------------------------------------------------------------------------------- reading
def is_dataset(path: str | Path) -> bool:
    return (Path(path) / "meta" / "info.json").is_file()


def read_info(path: str | Path) -> dict:
    info_path = Path(path) / "meta" / "info.json"
    try:
        info = json.loads(info_path.read_text())
    except (OSError, ValueError) as err:
        raise ValueError(f"{path}: not a readable LeRobot dataset ({err})") from None
    if info.get("codebase_version") != CODEBASE_VERSION:
        raise ValueError(
            f"{path}: LeRobot dataset version {info.get('codebase_version')!r}; this reader takes {CODEBASE_VERSION}"
            " (convert older datasets with lerobot's convert_dataset_v21_to_v30)"
        )
    return info


def read_dataset(path: str | Path, obs_spec: dict, sources: tuple[str, ...] | None = None) -> list[Episode]:
    """The dataset's episodes as harc episodes with observations of `obs_spec` (the env's); `sources`
    keeps only episodes of those `harc/source` values (a dataset harc did not write has none: all count).
    A feature the env observes but the dataset lacks, or one of another shape, is an error naming it."""
    pa, pq, _ = _require()
    path = Path(path)
    info = read_info(path)
    spec = {k: (tuple(s), np.dtype(d)) for k, (s, d) in obs_spec.items()}
    feats = info["features"]
    for k, (shape, _) in spec.items():
        name = feature_name(k, len(shape) == 3)
        if name not in feats:
            raise ValueError(f"{path}: the env observes {k!r} but the dataset has no feature {name!r}")
        theirs = tuple(feats[name]["shape"])
        if theirs != shape:
            raise ValueError(f"{path}: feature {name!r} has shape {list(theirs)}, the env's {k!r} {list(shape)}")
    if tuple(feats.get("action", {}).get("shape", ())) != (7,):
        raise ValueError(f"{path}: action must be [6-D delta pose, gripper] (shape [7])")
    data = pq.read_table(path / info["data_path"].format(chunk_index=0, file_index=0)).to_pydict()
    rows = pq.read_table(path / EPISODES_PATH).to_pylist()
    videos = {
        k: _read_video(path / info["video_path"].format(video_key=feature_name(k, True), chunk_index=0, file_index=0))
        for k, (s, _) in spec.items()
        if len(s) == 3
    }
    episodes = []
    for row in rows:
        source = row.get("harc/source")
        if sources is not None and source is not None and source not in sources:
            continue
        lo, hi = int(row["dataset_from_index"]), int(row["dataset_to_index"])
        n = hi - lo
        action = np.asarray(data["action"][lo:hi], np.float32)
        done = np.asarray(data["next.done"][lo:hi], bool)
        truncated = np.asarray(data.get("complementary_info.truncated", [False] * n)[lo:hi], bool)
        fields = {
            "a_c": action[:, :6],
            "a_d": gripper_from_lerobot(action[:, 6]),
            "r_task": np.asarray(data["next.reward"][lo:hi], np.float32),
            "potential": _column(data, "complementary_info.potential", lo, hi, 0.0),
            "next_potential": _column(data, "complementary_info.next_potential", lo, hi, 0.0),
            "switch_penalty": _column(data, "complementary_info.discrete_penalty", lo, hi, 0.0),
            "terminated": done & ~truncated,
            "truncated": truncated,
            "intervened": _column(data, "complementary_info.is_intervention", lo, hi, False).astype(bool),
        }
        frames = {}
        for k, (shape, dtype) in spec.items():
            name = feature_name(k, len(shape) == 3)
            if len(shape) == 3:
                first = round(float(row[f"videos/{name}/from_timestamp"]) * info["fps"])
                frames[k] = videos[k][first : first + n + 1].astype(dtype)
                if len(frames[k]) != n + 1:  # a dataset LeRobot wrote has no frame after the last action
                    frames[k] = np.concatenate([frames[k], frames[k][-1:]])[: n + 1]
            else:
                final = row.get(f"harc/final/{k}")
                obs = np.asarray(data[name][lo:hi], dtype)
                last = np.asarray(final, dtype)[None] if final is not None else obs[-1:]
                frames[k] = np.concatenate([obs, last]).reshape(n + 1, *shape)
        episodes.append(
            Episode(frames, {k: v.astype(FIELDS[k][0]) for k, v in fields.items()}, source or "demonstration")
        )
    return episodes


def _column(data: dict, name: str, lo: int, hi: int, default) -> np.ndarray:
    values = data.get(name)
    return np.asarray(values[lo:hi] if values is not None else [default] * (hi - lo))


def _read_video(path: Path) -> np.ndarray:
    _, _, av = _require()
    if not path.is_file():
        raise ValueError(f"{path}: missing video file")
    with av.open(str(path)) as container:
        return np.stack([f.to_ndarray(format="rgb24") for f in container.decode(video=0)])
