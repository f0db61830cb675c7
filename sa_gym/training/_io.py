"""JSON helpers of the training runner and its atomic writes (thin names over
:mod:`sa_gym._io`, the package's one atomic writer)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from sa_gym._io import atomic_write, atomic_write_stream


def jsonable(value: Any) -> Any:
    """``value`` with numpy scalars/arrays as Python numbers/lists, non-finite floats as
    ``None`` and anything else non-JSON as ``"<TypeName>"`` (for fingerprints and reports)."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if value is None or isinstance(value, str):
        return value
    return f"<{type(value).__name__}>"


def atomic_write_bytes(path: str | Path, write) -> Path:
    """Call ``write(fileobj)`` on a temporary file next to ``path``, then replace ``path``
    (:func:`sa_gym._io.atomic_write_stream`)."""
    return atomic_write_stream(path, write)


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (:func:`sa_gym._io.atomic_write`)."""
    if not isinstance(text, str):
        raise TypeError(f"atomic_write_text(text=...) takes str, got {type(text).__name__}")
    return atomic_write(path, text)


def atomic_write_json(path: str | Path, payload: Any) -> Path:
    return atomic_write_text(path, json.dumps(jsonable(payload), indent=2, sort_keys=True) + "\n")


def read_json(path: str | Path) -> Any:
    return json.loads(Path(path).read_text(encoding="utf-8"))
