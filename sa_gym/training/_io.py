"""JSON helpers of the training runner and its atomic writes (thin names over
:mod:`sa_gym._io`, the package's one atomic writer)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any


from sa_gym._io import atomic_write, atomic_write_stream, to_json


def jsonable(value: Any) -> Any:
    """:func:`sa_gym._io.to_json` of ``value`` (NumPy types as Python ones, non-finite floats as
    ``None``), anything else non-JSON as ``"<TypeName>"``: stable across processes, so run
    fingerprints and reports never hold a memory address."""
    return to_json(value, fallback=lambda v: f"<{type(v).__name__}>")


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
