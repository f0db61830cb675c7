"""`LazyDict`: a ``dict`` that computes some of its items the first time it is used.

An env's info may hold quantities most callers never read. The indoor env's candidate target
points (``info["candidates"]``) took a fifth of its step; an RL loop or a benchmark that never
looks at them need not pay for them. A :class:`LazyDict` holds the cheap items from the start
and computes the rest, once, when anything reads or changes it, so to Python code it is the
same plain dict the eager version was.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterable, Mapping
from typing import Any

#: one lock for every LazyDict's first computation (held only while a fill runs)
_RESOLVING = threading.RLock()


class LazyDict(dict):
    """A ``dict`` holding ``items`` from the start and the items ``fill()`` returns from the
    first time anything reads or changes it (they follow ``items`` in the key order).

    Every Python access resolves it first: indexing, ``get``, ``in``, ``len``, iteration,
    ``keys`` / ``values`` / ``items``, ``==`` (with a plain dict or another LazyDict on either
    side), ``repr``, ``|``, updates and deletions; ``dict(d)``, ``{**d}`` and ``json.dumps`` go
    through them too. ``copy()``, ``copy.copy``, ``copy.deepcopy`` and pickling give plain
    dicts. What sees only the eager items before the first access: C code that reads a dict's
    storage directly (``PyDict_Next``, as some third-party serialisers do; ``dict.__eq__(x,
    d)`` and ``==`` with another dict subclass such as ``OrderedDict`` or ``defaultdict`` on the
    left). Comparisons by type (gymnasium's ``data_equivalence`` checks ``type(a) is
    type(b)``) tell it from a plain dict, and ``pprint`` prints it on one line with its keys
    unsorted. Hand such code ``dict(d)``.

    ``fill`` must be a pure function of what it was given (it may run long after the step that
    made it) and must not return a key of ``items``. If it raises, nothing is changed and the
    next access calls it again. ``items`` must not be empty: C code such as ``json``'s encoder
    takes a dict whose storage is empty for ``{}`` without asking it.
    """

    __slots__ = ("_fill",)

    def __init__(self, items: Mapping[str, Any] | Iterable[tuple[str, Any]] = (),
                 fill: Callable[[], Mapping[str, Any]] | None = None):
        dict.__init__(self, items)
        if fill is not None and not dict.__len__(self):
            raise ValueError("LazyDict(items, fill): items is empty; give it at least one item computed now "
                             "(C code such as json's encoder reads an empty dict's storage as {})")
        self._fill = fill

    @property
    def resolved(self) -> bool:
        """Whether every item is computed."""
        return self._fill is None

    def resolve(self) -> LazyDict:
        """Compute the missing items now (once, also when several threads ask at the same time);
        returns ``self``."""
        if self._fill is not None:
            with _RESOLVING:
                fill = self._fill
                if fill is not None:
                    dict.update(self, fill())
                    self._fill = None  # only once the items are there
        return self

    def __eq__(self, other):
        if self._fill is not None:
            self.resolve()
        if isinstance(other, LazyDict):
            other.resolve()
        return dict.__eq__(self, other)

    def __ne__(self, other):
        result = self.__eq__(other)
        return result if result is NotImplemented else not result

    __hash__ = None  # type: ignore[assignment]  # a dict: unhashable

    def __reduce_ex__(self, protocol):
        return dict, (dict.copy(self.resolve()),)

    def __reduce__(self):
        return self.__reduce_ex__(2)


def _resolving(name: str):
    method = getattr(dict, name)

    def resolved(self, *args, **kwargs):
        if self._fill is not None:
            self.resolve()
        return method(self, *args, **kwargs)

    resolved.__name__, resolved.__qualname__, resolved.__doc__ = name, f"LazyDict.{name}", method.__doc__
    return resolved


# every dict method that reads or changes the items (the C-level fast paths of dict(d),
# {**d}, json and dict_or take the generic path for a subclass that overrides __iter__)
for _name in ("__getitem__", "__setitem__", "__delitem__", "__contains__", "__iter__", "__reversed__",
              "__len__", "__repr__", "__or__", "__ror__", "__ior__", "get", "keys", "values", "items",
              "copy", "pop", "popitem", "setdefault", "update", "clear"):
    setattr(LazyDict, _name, _resolving(_name))
del _name

__all__ = ["LazyDict"]
