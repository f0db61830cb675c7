"""The action contract shared by the envs and the wrappers: :func:`check_action`.

One rule for every place that receives an action from outside (an env's ``step``, a wrapper
that buffers, blends or forwards commands): a ``Box`` action is an array of real numbers of
the space's shape with no NaN or inf. Bool, complex, string and object values are refused
(numpy would coerce them silently: ``True`` -> 1.0, ``"1"`` -> 1.0); finite values outside the
bounds are accepted and left alone, because clipping them is the env's documented job (the
env then reports what it applied).
"""

from __future__ import annotations

import numbers

import numpy as np
from gymnasium import spaces

_REAL_KINDS = "fiu"  # float, signed and unsigned int


def check_action(action, space: spaces.Box, owner: str, dtype=np.float64) -> np.ndarray:
    """Return ``action`` as a new array of ``dtype`` and the shape of ``space``, or raise.

    Args:
        action: what the caller received (array, list, tuple or scalar).
        space: the ``Box`` it must fit (its shape; its bounds only appear in the messages).
        owner: the name of the receiver, put in every message (e.g. ``"CommandLatency"``).
        dtype: the float dtype of the returned copy.

    Raises:
        TypeError: bool, complex, string, object or other non-real values (not coerced).
        ValueError: a wrong shape (gymnasium's ``Action dimension mismatch. Expected (3,),
            found (2,)``), NaN or inf, or a finite value that overflows ``dtype``.
    """
    if type(action) is np.ndarray and action.dtype.kind in _REAL_KINDS:  # the hot path
        a = action
    else:
        _refuse_non_real_items(action, space, owner)
        try:
            a = np.asarray(action)
        except (TypeError, ValueError) as exc:  # ragged nesting and the like
            raise ValueError(f"{owner}: action {action!r} is not an array of numbers of shape {space.shape}; "
                             f"pass a float array of that shape") from exc
        if a.dtype.kind not in _REAL_KINDS:
            kind = _KIND_NAMES.get(a.dtype.kind, "not a real number")
            raise TypeError(f"{owner}: action {action!r} is {kind} (dtype {a.dtype}); actions must be real "
                            f"numbers and are not coerced: pass a float array of shape {space.shape}")
    if a.shape != space.shape:
        raise ValueError(f"Action dimension mismatch. Expected {space.shape}, found {a.shape} ({owner})")
    if a.dtype.kind == "f" and not np.isfinite(a).all():
        raise ValueError(f"{owner}: action {a.tolist()} contains NaN or inf; pass finite values in "
                         f"{_bounds(space)}")
    target = np.dtype(dtype)
    if a.dtype.kind == "f" and target.itemsize < a.dtype.itemsize and (np.abs(a) > np.finfo(target).max).any():
        raise ValueError(f"{owner}: action {a.tolist()} overflows {target.name} (it would become inf); pass "
                         f"values in {_bounds(space)}")
    return np.array(a, dtype=target)


_KIND_NAMES = {"b": "bool", "c": "complex", "U": "string", "S": "bytes", "O": "objects", "M": "datetime",
               "m": "timedelta", "V": "structured"}


def _refuse_non_real_items(action, space: spaces.Box, owner: str) -> None:
    """A bool among numbers in a list (``[1, True, 0]``) becomes an int array: catch it here."""
    if isinstance(action, (bool, np.bool_)):
        raise TypeError(f"{owner}: action {action!r} is a bool; actions must be real numbers of shape "
                        f"{space.shape} and are not coerced")
    if isinstance(action, (list, tuple)):
        for x in action:
            if isinstance(x, (list, tuple)):
                _refuse_non_real_items(x, space, owner)
            elif isinstance(x, (bool, np.bool_)) or not isinstance(x, (numbers.Real, np.ndarray)):
                raise TypeError(f"{owner}: action {action!r} holds {x!r} ({type(x).__name__}); actions must be "
                                f"real numbers of shape {space.shape} and are not coerced")


def _bounds(space: spaces.Box) -> str:
    lo, hi = np.asarray(space.low), np.asarray(space.high)
    if lo.size and (lo == lo.flat[0]).all() and (hi == hi.flat[0]).all():
        return f"[{lo.flat[0]:g}, {hi.flat[0]:g}]"
    return f"[{lo.tolist()}, {hi.tolist()}]"


__all__ = ["check_action"]
