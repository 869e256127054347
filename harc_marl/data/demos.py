"""The demonstration file format, `harc-demos` v1 (DESIGN §3.5).

One `.npz` (loaded with `allow_pickle=False`) holding:
- `header`: UTF-8 JSON as uint8 — format, version, env_id, env_options (the env's constructor arguments), obs_spec
  {key: [shape, dtype]}, arm_keys, gripper_keys, episodes, transitions;
- `frame/<key>`: every observation of every episode, episode after episode (T + 1 frames each);
- `field/<name>`: per-transition arrays of `harc_marl.data.replay.FIELDS`, episodes concatenated;
- `episode_lengths`: int64, transitions per episode.

Wherever a demo file is read (`--demos`), a LeRobot dataset folder is accepted too (`harc_marl.data.lerobot`).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from harc_marl.data import lerobot
from harc_marl.data.replay import FIELDS, ReplayBuffer
from harc_marl.data.safe_io import open_npz, write_atomic

FORMAT, VERSION = "harc-demos", 1


class DemoWriter:
    """Collects episodes (observation dicts + transition fields) and writes one demo file."""

    def __init__(self, env_id: str, env_options: dict, obs_spec: dict, arm_keys, gripper_keys):
        self.meta = {
            "env_id": env_id,
            "env_options": dict(env_options),  # the env's constructor arguments, whole
            "obs_mode": env_options.get("obs_mode", "pixels"),
            "image_size": int(env_options.get("image_size", 128)),
            "obs_spec": {k: [list(s), np.dtype(d).str] for k, (s, d) in sorted(obs_spec.items())},
            "arm_keys": list(arm_keys),
            "gripper_keys": list(gripper_keys),
        }
        self.frames: dict[str, list] = {k: [] for k in self.meta["obs_spec"]}
        self.fields: dict[str, list] = {k: [] for k in FIELDS}
        self.lengths: list[int] = []

    def add_episode(self, observations: list[dict], transitions: list[dict]) -> None:
        if len(observations) != len(transitions) + 1 or not transitions:
            raise ValueError("an episode needs T >= 1 transitions and T + 1 observations")
        for k in self.frames:
            self.frames[k].extend(np.asarray(o[k]) for o in observations)
        for k in FIELDS:
            self.fields[k].extend(np.asarray(t[k], dtype=FIELDS[k][0]) for t in transitions)
        self.lengths.append(len(transitions))

    def save(self, path: str | os.PathLike) -> None:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        header = {
            "format": FORMAT,
            "version": VERSION,
            **self.meta,
            "episodes": len(self.lengths),
            "transitions": int(sum(self.lengths)),
        }
        arrays = {f"frame/{k}": np.stack(v) for k, v in self.frames.items()}
        arrays.update({f"field/{k}": np.stack(v) for k, v in self.fields.items()})
        arrays["episode_lengths"] = np.asarray(self.lengths, np.int64)
        arrays["header"] = np.frombuffer(json.dumps(header).encode(), np.uint8)
        write_atomic(path, lambda f: np.savez_compressed(f, **arrays))


def read_header(path: str | os.PathLike) -> dict:
    """The demo file's header; for a LeRobot dataset folder (`harc_marl.data.lerobot`) the same keys
    from its meta/info.json, counting its demonstration episodes."""
    if lerobot.is_dataset(path):
        return lerobot_header(path)
    with open_npz(path, f"{FORMAT} file") as z:
        if "header" not in z:
            raise ValueError(f"{path}: not a {FORMAT} file (no header)")
        header = json.loads(z["header"].tobytes().decode())
    if header.get("format") != FORMAT:
        raise ValueError(f"{path}: not a {FORMAT} file (format {header.get('format')!r})")
    if header.get("version") != VERSION:
        raise ValueError(f"{path}: {FORMAT} version {header.get('version')} is not supported (need {VERSION})")
    return header


def lerobot_header(path: str | os.PathLike) -> dict:
    """A LeRobot dataset's demonstration episodes as a demo header (env and shapes where harc wrote it)."""
    import pyarrow.parquet as pq

    info = lerobot.read_info(path)
    rows = pq.read_table(Path(path) / lerobot.EPISODES_PATH, columns=None).to_pylist()
    demos = [r for r in rows if r.get("harc/source", "demonstration") == "demonstration"]
    harc = info.get("harc", {})
    return {
        "format": "lerobot",
        "env_id": harc.get("env_id"),
        "env_options": harc.get("env_options", {}),
        "obs_spec": harc.get("obs_spec"),
        "episodes": len(demos),
        "transitions": int(sum(int(r["length"]) for r in demos)),
        "fps": info["fps"],
    }


def read_episodes(path: str | os.PathLike, obs_spec: dict | None = None) -> tuple[dict, list[lerobot.Episode]]:
    """The header and every episode of a demo file (or a LeRobot dataset's demonstrations, read with
    the observations of `obs_spec`, by default the ones its header names)."""
    header = read_header(path)
    spec = obs_spec or {k: (tuple(s), np.dtype(d)) for k, (s, d) in (header["obs_spec"] or {}).items()}
    if header["format"] == "lerobot":
        if not spec:
            raise ValueError(f"{path}: a LeRobot dataset harc did not write needs the env's observations")
        return header, lerobot.read_dataset(path, spec, sources=("demonstration",))
    episodes = []
    with open_npz(path, f"{FORMAT} file") as z:
        frames = {k: z[f"frame/{k}"] for k in header["obs_spec"]}
        fields = {k: z[f"field/{k}"] for k in FIELDS}
        f = t = 0
        for n in (int(n) for n in z["episode_lengths"]):
            episodes.append(
                lerobot.Episode(
                    {k: v[f : f + n + 1] for k, v in frames.items()}, {k: v[t : t + n] for k, v in fields.items()}
                )
            )
            f, t = f + n + 1, t + n
    return header, episodes


def _check_options(path, recorded: dict, env_options: dict) -> None:
    connection = {"robot_url", "cameras", "classifier"}  # where the data came from, not what it is
    differ = sorted(k for k in recorded if k in env_options and k not in connection and recorded[k] != env_options[k])
    if differ:
        what = ", ".join(f"{k} {recorded[k]!r} (the run: {env_options[k]!r})" for k in differ)
        raise ValueError(f"{path}: demos were recorded with other env options: {what}")


def load_demos(path: str | os.PathLike, buffer: ReplayBuffer, env_id: str, env_options: dict) -> dict:
    """Fill `buffer` with the file's episodes after checking they were recorded on this env, with these
    env options (`env_options`: the run's env constructor arguments) and these shapes; `path` may also be
    a LeRobot dataset folder (its demonstration episodes; one harc did not write is checked by its
    feature names and shapes only). The header it returns has `episode_lengths`."""
    header = read_header(path)
    if header["format"] == "lerobot":
        return _load_lerobot(path, header, buffer, env_id, env_options)
    if header["env_id"] != env_id:
        raise ValueError(f"{path}: demos were recorded on {header['env_id']!r}, not {env_id!r}")
    _check_options(path, header.get("env_options", {"obs_mode": header["obs_mode"]}), env_options)
    spec = {k: (tuple(s), np.dtype(d)) for k, (s, d) in header["obs_spec"].items()}
    if spec != buffer.obs_spec:
        theirs = {k: v[0] for k, v in spec.items()}
        ours = {k: v[0] for k, v in buffer.obs_spec.items()}
        raise ValueError(f"{path}: observation shapes {theirs} do not match the env's {ours}")
    with open_npz(path, f"{FORMAT} file") as z:
        frames = {k: z[f"frame/{k}"] for k in spec}
        fields = {k: z[f"field/{k}"] for k in FIELDS}
        lengths = z["episode_lengths"]
        n_frames = int(lengths.sum() + len(lengths))
        for k, v in frames.items():
            if v.shape != (n_frames, *spec[k][0]):
                raise ValueError(f"{path}: frame/{k} has shape {v.shape}, expected {(n_frames, *spec[k][0])}")
        for k, (_, shape) in FIELDS.items():
            if fields[k].shape != (int(lengths.sum()), *shape):
                raise ValueError(f"{path}: field/{k} has shape {fields[k].shape}")
        f = t = 0
        for n in lengths:
            buffer.start_episode({k: frames[k][f] for k in spec})
            for i in range(int(n)):
                buffer.add({k: frames[k][f + i + 1] for k in spec}, **{k: fields[k][t + i] for k in FIELDS})
            f += int(n) + 1
            t += int(n)
    return {**header, "episode_lengths": [int(n) for n in lengths]}


def _load_lerobot(path, header: dict, buffer: ReplayBuffer, env_id: str, env_options: dict) -> dict:
    if header["env_id"] is not None and header["env_id"] != env_id:
        raise ValueError(f"{path}: demos were recorded on {header['env_id']!r}, not {env_id!r}")
    _check_options(path, header["env_options"], env_options)
    if header["obs_spec"] is not None:
        spec = {k: (tuple(s), np.dtype(d)) for k, (s, d) in header["obs_spec"].items()}
        if spec != buffer.obs_spec:
            theirs, ours = {k: v[0] for k, v in spec.items()}, {k: v[0] for k, v in buffer.obs_spec.items()}
            raise ValueError(f"{path}: observation shapes {theirs} do not match the env's {ours}")
    _, episodes = read_episodes(path, buffer.obs_spec)
    for ep in episodes:
        buffer.start_episode({k: v[0] for k, v in ep.frames.items()})
        for i in range(len(ep)):
            buffer.add({k: v[i + 1] for k, v in ep.frames.items()}, **{k: v[i] for k, v in ep.fields.items()})
    return {**header, "episodes": len(episodes), "episode_lengths": [len(ep) for ep in episodes]}
