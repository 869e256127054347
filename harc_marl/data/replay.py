"""Replay buffers and the 50/50 demo/online sampler (DESIGN §3.5).

Observations of both agents (the union of their keys) are stored once per *frame*: transition t
points at the frames of s_t and s_{t+1}, so the next observation is never stored twice (a new frame
per step, plus one at each episode start). Images stay uint8. Frames and transitions are both FIFO
rings; when a frame slot is overwritten, the (oldest) transitions that point at it are dropped.
Save/load use `numpy.savez` with a JSON header: no pickle anywhere.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from harc_marl.data.safe_io import open_npz, write_atomic

FORMAT = "harc-replay"
VERSION = 1
FIELDS = {  # per-transition arrays: dtype, shape after the batch axis
    "a_c": (np.float32, (6,)),
    "a_d": (np.int64, ()),
    "r_task": (np.float32, ()),
    "potential": (np.float32, ()),
    "next_potential": (np.float32, ()),
    "switch_penalty": (np.float32, ()),
    "terminated": (np.bool_, ()),
    "truncated": (np.bool_, ()),
    "intervened": (np.bool_, ()),
}


class ReplayBuffer:
    """FIFO transition buffer with de-duplicated frames."""

    def __init__(
        self, capacity: int, obs_spec: dict[str, tuple[tuple[int, ...], np.dtype]], frame_capacity: int | None = None
    ):
        """`frame_capacity` defaults to capacity + 10 %: room for one extra frame per episode start."""
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self.capacity = int(capacity)
        self.obs_spec = {k: (tuple(s), np.dtype(d)) for k, (s, d) in sorted(obs_spec.items())}
        self.frame_capacity = int(frame_capacity or self.capacity + max(2, self.capacity // 10))
        if self.frame_capacity < self.capacity + 2:
            raise ValueError(f"frame_capacity must be >= capacity + 2, got {self.frame_capacity}")
        self.frames = {k: np.zeros((self.frame_capacity, *s), d) for k, (s, d) in self.obs_spec.items()}
        self.data = {k: np.zeros((self.capacity, *s), d) for k, (d, s) in FIELDS.items()}
        self.obs_idx = np.zeros(self.capacity, np.int64)
        self.next_idx = np.zeros(self.capacity, np.int64)
        self.head = 0  # next transition slot
        self.size = 0
        self.frame_head = 0  # next frame slot
        self.frames_written = 0
        self._current = -1  # frame slot of the current (latest) observation, -1 before an episode

    def __len__(self) -> int:
        return self.size

    # ------------------------------------------------------------------ writing
    def _check_obs(self, obs: dict) -> None:
        missing = set(self.obs_spec) - set(obs)
        if missing:
            raise ValueError(f"observation lacks keys {sorted(missing)}")
        for k, (shape, dtype) in self.obs_spec.items():
            v = np.asarray(obs[k])
            if v.shape != shape:
                raise ValueError(f"observation {k!r} has shape {v.shape}, expected {shape}")
            if np.issubdtype(dtype, np.floating) and not np.all(np.isfinite(v)):
                raise ValueError(f"observation {k!r} has NaN or inf")

    def _write_frame(self, obs: dict) -> int:
        slot = self.frame_head
        # drop the oldest transitions that still point at this slot
        while self.size > 0:
            tail = (self.head - self.size) % self.capacity
            if self.obs_idx[tail] == slot or self.next_idx[tail] == slot:
                self.size -= 1
            else:
                break
        for k in self.obs_spec:
            self.frames[k][slot] = obs[k]
        self.frame_head = (slot + 1) % self.frame_capacity
        self.frames_written += 1
        return slot

    def start_episode(self, obs: dict) -> None:
        """Store the first observation of an episode."""
        self._check_obs(obs)
        self._current = self._write_frame(obs)

    def add(self, next_obs: dict, **fields) -> None:
        """Store a transition from the current observation to `next_obs` (which becomes current)."""
        if self._current < 0:
            raise ValueError("add() before start_episode()")
        self._check_obs(next_obs)
        unknown = set(fields) - set(FIELDS)
        if unknown or set(fields) != set(FIELDS):
            raise ValueError(f"transition fields must be exactly {sorted(FIELDS)}; got {sorted(fields)}")
        values = {}
        for k, (dtype, shape) in FIELDS.items():
            v = np.asarray(fields[k], dtype=dtype)
            if v.shape != shape:
                raise ValueError(f"field {k!r} has shape {v.shape}, expected {shape}")
            if np.issubdtype(dtype, np.floating) and not np.all(np.isfinite(v)):
                raise ValueError(f"field {k!r} has NaN or inf")
            values[k] = v
        obs_slot = self._current
        next_slot = self._write_frame(next_obs)
        i = self.head
        for k, v in values.items():
            self.data[k][i] = v
        self.obs_idx[i], self.next_idx[i] = obs_slot, next_slot
        self.head = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)
        self._current = next_slot

    # ------------------------------------------------------------------ reading
    def sample_indices(self, n: int, rng: np.random.Generator) -> np.ndarray:
        if self.size == 0:
            raise ValueError("cannot sample from an empty buffer")
        offsets = rng.integers(0, self.size, size=n)
        return (self.head - self.size + offsets) % self.capacity

    def gather(self, idx: np.ndarray) -> dict:
        """Transitions at `idx` as a dict: obs/next_obs dicts, the fields of FIELDS, and the actions
        executed at s' (`next_a_c`, `next_a_d`; `has_next` 0 where s' ended the stored episode) and whether
        the operator executed it (`next_intervened`: it took over at s')."""
        out = {k: self.data[k][idx] for k in FIELDS}
        oi, ni = self.obs_idx[idx], self.next_idx[idx]
        succ = (idx + 1) % self.capacity
        age = (idx - (self.head - self.size)) % self.capacity  # 0 for the oldest stored transition
        has_next = (age < self.size - 1) & (self.obs_idx[succ] == ni)
        out["next_a_c"], out["next_a_d"] = self.data["a_c"][succ], self.data["a_d"][succ]
        out["has_next"] = has_next.astype(np.float32)
        out["next_intervened"] = self.data["intervened"][succ] & has_next
        out["obs"] = {k: self.frames[k][oi] for k in self.obs_spec}
        out["next_obs"] = {k: self.frames[k][ni] for k in self.obs_spec}
        return out

    def sample(self, n: int, rng: np.random.Generator) -> dict:
        return self.gather(self.sample_indices(n, rng))

    def transitions(self) -> dict:
        """All stored transitions, oldest first."""
        return self.gather((self.head - self.size + np.arange(self.size)) % self.capacity)

    def episodes(self) -> list[tuple[dict, dict]]:
        """The stored transitions as episodes, oldest first: ({key: T + 1 frames}, {field: T values}); a
        stored episode ends where the next transition does not start at its last observation (the oldest
        may begin mid-way: the buffer is a FIFO; the newest may still be running)."""
        if not self.size:
            return []
        t = self.transitions()
        out, start = [], 0
        for end in np.flatnonzero(t["has_next"] == 0):
            span = slice(start, end + 1)
            frames = {k: np.concatenate([t["obs"][k][span], t["next_obs"][k][end : end + 1]]) for k in self.obs_spec}
            out.append((frames, {k: t[k][span] for k in FIELDS}))
            start = end + 1
        return out

    # ------------------------------------------------------------------ save / load
    def _header(self) -> dict:
        return {
            "format": FORMAT,
            "version": VERSION,
            "capacity": self.capacity,
            "frame_capacity": self.frame_capacity,
            "obs_spec": {k: [list(s), d.str] for k, (s, d) in self.obs_spec.items()},
            "head": self.head,
            "size": self.size,
            "frame_head": self.frame_head,
            "frames_written": self.frames_written,
            "current": self._current,
        }

    def save(self, path: str | os.PathLike) -> None:
        """Write atomically (temp file + rename) as .npz with a JSON header."""
        path = Path(path)
        # before the rings wrap, only their filled prefix is written
        nf = min(self.frames_written, self.frame_capacity)
        nt = self.capacity if self.frames_written > self.frame_capacity or self.head < self.size else self.head
        arrays = {f"frame/{k}": v[:nf] for k, v in self.frames.items()}
        arrays.update({f"data/{k}": v[:nt] for k, v in self.data.items()})
        arrays["obs_idx"], arrays["next_idx"] = self.obs_idx[:nt], self.next_idx[:nt]
        arrays["header"] = np.frombuffer(json.dumps(self._header()).encode(), np.uint8)
        write_atomic(path, lambda f: np.savez(f, **arrays))

    @classmethod
    def load(cls, path: str | os.PathLike) -> ReplayBuffer:
        with open_npz(path, f"{FORMAT} buffer file") as z:
            header = json.loads(z["header"].tobytes().decode())
            if header.get("format") != FORMAT or header.get("version") != VERSION:
                raise ValueError(f"{path}: not a {FORMAT} v{VERSION} file")
            spec = {k: (tuple(s), np.dtype(d)) for k, (s, d) in header["obs_spec"].items()}
            buf = cls(header["capacity"], spec, frame_capacity=header["frame_capacity"])
            for k in spec:
                part = z[f"frame/{k}"]
                buf.frames[k][: len(part)] = part
            for k in FIELDS:
                part = z[f"data/{k}"]
                buf.data[k][: len(part)] = part
            n = len(z["obs_idx"])
            buf.obs_idx[:n], buf.next_idx[:n] = z["obs_idx"], z["next_idx"]
        buf.head, buf.size, buf.frame_head = header["head"], header["size"], header["frame_head"]
        buf.frames_written, buf._current = header["frames_written"], header["current"]
        return buf


class MixedSampler:
    """RLPD batches: `demo_fraction` of each batch from the demo buffer, the rest from the policy buffer
    (`from_demo` marks the rows of the demo buffer: demonstrations and interventions).

    With an empty demo buffer (or `demo_fraction` 0) the whole batch comes from the policy buffer,
    and vice versa while the policy buffer is empty.
    """

    def __init__(
        self, demo: ReplayBuffer, policy: ReplayBuffer, batch_size: int, demo_fraction: float, rng: np.random.Generator
    ):
        self.demo, self.policy, self.batch_size = demo, policy, batch_size
        self.demo_fraction, self.rng = demo_fraction, rng

    def split(self) -> tuple[int, int]:
        n_demo = int(round(self.batch_size * self.demo_fraction))
        if len(self.demo) == 0:
            n_demo = 0
        elif len(self.policy) == 0:
            n_demo = self.batch_size
        return n_demo, self.batch_size - n_demo

    def sample(self) -> dict:
        n_demo, n_pol = self.split()
        parts = []
        if n_demo:
            parts.append({**self.demo.sample(n_demo, self.rng), "from_demo": np.ones(n_demo, np.bool_)})
        if n_pol:
            parts.append({**self.policy.sample(n_pol, self.rng), "from_demo": np.zeros(n_pol, np.bool_)})
        return concat_batches(parts)


def concat_batches(parts: list[dict]) -> dict:
    if len(parts) == 1:
        return parts[0]
    out = {}
    for k, v in parts[0].items():
        if isinstance(v, dict):
            out[k] = {kk: np.concatenate([p[k][kk] for p in parts]) for kk in v}
        else:
            out[k] = np.concatenate([p[k] for p in parts])
    return out
