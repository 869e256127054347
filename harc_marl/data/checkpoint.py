"""Checkpoints: written atomically, loaded with `torch.load(..., weights_only=True)` (no unpickling of code).

numpy arrays (env snapshots, observations) are stored as tensors and come back as numpy arrays.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch

from harc_marl.data.safe_io import write_atomic

_ND = "__ndarray__"


def to_saveable(obj):
    if isinstance(obj, np.ndarray):
        return {_ND: torch.from_numpy(np.ascontiguousarray(obj).copy())}
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, dict):
        return {k: to_saveable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_saveable(v) for v in obj]
    return obj


def from_saveable(obj):
    if isinstance(obj, dict):
        if set(obj) == {_ND}:
            return obj[_ND].numpy()
        return {k: from_saveable(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [from_saveable(v) for v in obj]
    return obj


def previous(path: str | os.PathLike) -> Path:
    """Where `save(..., keep_previous=True)` keeps the checkpoint it replaced: checkpoint.prev.pt."""
    path = Path(path)
    return path.with_name(path.stem + ".prev" + path.suffix)


def save(path: str | os.PathLike, payload: dict, keep_previous: bool = False) -> None:
    """torch.save to a temp file in the same folder, fsync, then rename over `path`; with `keep_previous`
    the file it replaces becomes `previous(path)` (a fallback if the new one is ever damaged)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if keep_previous and path.exists():
        os.replace(path, previous(path))  # a crash before the next line leaves the previous one to resume from
    write_atomic(path, lambda f: torch.save(payload, f))


def load(path: str | os.PathLike, map_location="cpu") -> dict:
    """The checkpoint at `path`; a missing, empty, truncated or foreign file raises ValueError naming it."""
    if not os.path.exists(path):
        raise ValueError(f"{path}: no such checkpoint")
    try:
        payload = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as err:  # torch raises RuntimeError / EOFError / UnpicklingError for damaged files
        raise ValueError(
            f"{path}: not a readable harc checkpoint (empty, truncated or damaged file; {type(err).__name__})"
        ) from None
    if not isinstance(payload, dict):
        raise ValueError(f"{path}: not a harc checkpoint (holds a {type(payload).__name__})")
    return payload


FORMAT = "harc-checkpoint"


def load_run_checkpoint(path: str | os.PathLike, map_location="cpu") -> dict:
    """`load` of a training run's checkpoint: also refuses a readable file of another kind."""
    payload = load(path, map_location)
    if payload.get("format") != FORMAT:
        raise ValueError(f"{path} is not a harc checkpoint (format {payload.get('format')!r})")
    return payload
