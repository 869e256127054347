"""The run's files, written and read safely (DESIGN §3.5): every file is written through one atomic writer
(a temp file beside it, fsync, rename), and read so that a damaged or foreign file is one clear error
naming it. Every archive is opened with `allow_pickle=False`: nothing here ever unpickles data.
"""

from __future__ import annotations

import json
import os
import uuid
import zipfile
import zlib
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import BinaryIO

import numpy as np

# what a truncated or corrupted .npz raises while its members are read
_DAMAGE = (KeyError, EOFError, OSError, zipfile.BadZipFile, zlib.error, json.JSONDecodeError, UnicodeDecodeError)


def write_atomic(path: str | os.PathLike, write: Callable[[BinaryIO], object]) -> Path:
    """`write(f)` into a temp file of its own beside `path`, fsync, then rename over `path`: a reader sees
    the old file or the new one, never half of one, and two writers of the same path at once (two runs
    recording one demo set) each rename a whole file. A failed write leaves the old file and no temp file."""
    path = Path(path)
    tmp = path.with_name(f"{path.name}.{uuid.uuid4().hex[:12]}.tmp")  # "x": a name no other writer holds
    try:
        with open(tmp, "xb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_json_atomic(path: str | os.PathLike, value) -> Path:
    return write_atomic(path, lambda f: f.write(json.dumps(value, indent=2).encode()))


@contextmanager
def open_npz(path: str | os.PathLike, what: str) -> Iterator[np.lib.npyio.NpzFile]:
    """`np.load` of an .npz archive; a missing, foreign, truncated or damaged file raises ValueError."""
    if not os.path.exists(path):
        raise ValueError(f"{path}: no such file")
    try:
        archive = np.load(path, allow_pickle=False)
    except (ValueError, *_DAMAGE) as err:
        raise ValueError(f"{path}: not a readable {what} (not an .npz archive, or truncated)") from err
    if not isinstance(archive, np.lib.npyio.NpzFile):
        raise ValueError(f"{path}: not a {what} (a single .npy array, not an .npz archive)")
    try:
        with archive:
            yield archive
    except _DAMAGE as err:
        raise ValueError(f"{path}: damaged {what} ({type(err).__name__}: {err})") from err
