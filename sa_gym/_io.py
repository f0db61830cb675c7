"""File writing shared by the whole package: atomic writes (a crash never leaves a
half-written file, a failed write leaves the previous file intact)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np


def atomic_write(path: str | os.PathLike, data: str | bytes) -> Path:
    """Write ``data`` (text as UTF-8, or bytes) to a temporary file beside ``path``, fsync it,
    then ``os.replace`` it into place. Creates missing parent directories."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data.encode("utf-8") if isinstance(data, str) else data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def json_numpy(o: Any) -> Any:
    """``json.dumps(default=...)`` for NumPy scalars and arrays; anything else raises ``TypeError``."""
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def json_numpy_or_repr(o: Any) -> Any:
    """Like :func:`json_numpy`, but any other object is written as its ``repr`` (settings that
    hold kernels, profiles and the like)."""
    try:
        return json_numpy(o)
    except TypeError:
        return repr(o)
