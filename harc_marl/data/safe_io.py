"""Reading the run's files (demos, buffers) so that a damaged or foreign file is one clear error naming it.

Every archive is opened with `allow_pickle=False`: nothing here ever unpickles data (DESIGN §3.5).
"""

from __future__ import annotations

import json
import os
import zipfile
import zlib
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np

# what a truncated or corrupted .npz raises while its members are read
_DAMAGE = (KeyError, EOFError, OSError, zipfile.BadZipFile, zlib.error, json.JSONDecodeError, UnicodeDecodeError)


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
