"""Checks for the settings of the environments and of their parameter dataclasses.

One rule for every numeric setting: a Python or NumPy real number (``0.5``,
``np.float32(0.5)``, ``np.int64(3)``), finite, within its documented range. A bool, a
string, a complex number or ``None`` where a number belongs raises ``TypeError``; NaN, inf
and out-of-range values raise ``ValueError``. Every message names the setting, the value
and the fix. The checked value comes back as a plain ``float`` / ``int`` / ``bool`` /
``tuple``, so NumPy scalars never leak into the models.

:func:`params` turns ``None``, a dataclass instance or a dict of its fields (what
``--env-kwargs`` JSON gives) into the dataclass, refusing unknown keys by name.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import fields
from typing import Any, TypeVar

import numpy as np

T = TypeVar("T")
_REAL_TYPES = (int, float, np.integer, np.floating)


def _is_real(value: Any) -> bool:
    if isinstance(value, (bool, np.bool_)):
        return False
    if isinstance(value, _REAL_TYPES):
        return True
    return isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iuf"


def _range_text(low, high, low_open: bool, high_open: bool) -> str:
    if low is not None and high is not None:
        return f"in {'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
    if low is not None:
        return f"{'>' if low_open else '>='} {low:g}"
    if high is not None:
        return f"{'<' if high_open else '<='} {high:g}"
    return ""


def real(name: str, value: Any, *, low: float | None = None, high: float | None = None,
         low_open: bool = False, high_open: bool = False, fix: str = "") -> float:
    """``value`` as a finite ``float`` within ``[low, high]`` (open ends with ``*_open``).

    ``fix`` is appended to the message (units, or what the setting means).
    """
    hint = f"; {fix}" if fix else ""
    rng = _range_text(low, high, low_open, high_open)
    if not _is_real(value):
        raise TypeError(f"{name}={value!r} ({type(value).__name__}) must be a real number"
                        f"{' ' + rng if rng else ''}{hint}")
    try:
        x = float(value)
    except OverflowError:  # an int beyond the float range
        x = math.inf
    if not math.isfinite(x):
        raise ValueError(f"{name}={value!r} must be a finite number{' ' + rng if rng else ''}{hint}")
    if (low is not None and (x < low or (low_open and x == low))) or (
            high is not None and (x > high or (high_open and x == high))):
        raise ValueError(f"{name}={value!r} must be {_range_text(low, high, low_open, high_open)}{hint}")
    return x


def integer(name: str, value: Any, *, low: int | None = None, high: int | None = None,
            fix: str = "") -> int:
    """``value`` as an ``int`` within ``[low, high]``; integral floats (``2.0``) are accepted."""
    hint = f"; {fix}" if fix else ""
    what = f"an integer {_range_text(low, high, False, False)}".rstrip()
    if not _is_real(value):
        raise TypeError(f"{name}={value!r} ({type(value).__name__}) must be {what}{hint}")
    if isinstance(value, (int, np.integer)) or (isinstance(value, np.ndarray) and value.dtype.kind in "iu"):
        n = int(value)
    else:
        x = float(value)
        if not (math.isfinite(x) and x.is_integer()):
            raise ValueError(f"{name}={value!r} must be {what}{hint}")
        n = int(x)
    if (low is not None and n < low) or (high is not None and n > high):
        raise ValueError(f"{name}={value!r} must be {what}{hint}")
    return n


def flag(name: str, value: Any) -> bool:
    """``value`` as a ``bool``; only ``True``/``False`` (or NumPy bools) are accepted."""
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name}={value!r} ({type(value).__name__}) must be True or False")
    return bool(value)


def reals(name: str, value: Any, n: int | None = None, **bounds) -> tuple[float, ...]:
    """A sequence of ``n`` real numbers (any length when ``n`` is None), each checked by
    :func:`real` with ``bounds``; returned as a tuple of floats."""
    if isinstance(value, (str, bytes, Mapping)) or not hasattr(value, "__len__") or _is_real(value):
        raise TypeError(f"{name}={value!r} ({type(value).__name__}) must be a sequence of "
                        f"{n if n is not None else ''} real numbers".replace("  ", " "))
    if n is not None and len(value) != n:
        raise ValueError(f"{name}={value!r} must hold {n} numbers, not {len(value)}")
    return tuple(real(f"{name}[{i}]", v, **bounds) for i, v in enumerate(value))


def choice(name: str, value: Any, options: tuple) -> Any:
    """``value`` if it is one of ``options`` (compared by equality, hashable values only)."""
    try:
        ok = value in options
    except TypeError:
        ok = False
    if not ok:
        raise ValueError(f"{name}={value!r} is not supported; use one of {list(options)}")
    return value


def _tuplify(v: Any) -> Any:
    return tuple(_tuplify(x) for x in v) if isinstance(v, list) else v


def params(name: str, value: Any, cls: type[T]) -> T:
    """``None`` -> ``cls()``; an instance of ``cls`` as is; a dict of its fields -> ``cls(**value)``
    (lists become tuples; unknown keys are refused naming the known ones)."""
    if value is None:
        return cls()
    if isinstance(value, cls):
        return value
    known = [f.name for f in fields(cls)]
    if isinstance(value, Mapping):
        unknown = sorted(str(k) for k in value if k not in known)
        if unknown:
            raise ValueError(f"{name} has unknown field(s) {unknown}; the fields of {cls.__name__} are {known}")
        try:
            return cls(**{k: _tuplify(v) for k, v in value.items()})
        except (TypeError, ValueError) as exc:
            raise type(exc)(f"{name}: {exc}") from None
    raise TypeError(f"{name}={value!r} ({type(value).__name__}) must be a {cls.__name__}, None or a dict "
                    f"of its fields {known}")


def set_fields(obj: Any, **values: Any) -> None:
    """Store checked values on a frozen dataclass (inside its ``__post_init__``)."""
    for k, v in values.items():
        object.__setattr__(obj, k, v)


__all__ = ["choice", "flag", "integer", "params", "real", "reals", "set_fields"]
