"""Settings and shared checks of the property-based fuzz suite.

Two hypothesis profiles:

* ``sa_gym-fuzz`` (loaded here, the default): few examples, derandomized and without an
  example database, so the default run is quick and the same on every run and machine;
* ``sa_gym-fuzz-deep``: many more, randomized examples, used by the ``@pytest.mark.slow``
  variants of each property (``pytest -m slow tests/fuzz``).

``deadline=None`` everywhere: building an environment takes ~0.1 s and the first MuJoCo call
of a process longer, which would trip hypothesis' per-example deadline. The quick profile is
loaded when this directory is collected, so it is hypothesis' default for the whole run; a
property test elsewhere should state its own ``@settings``.

A failing example prints a ``@reproduce_failure(...)`` blob to paste above the test.
"""

from __future__ import annotations

import contextlib
import resource
import types
from collections.abc import Mapping

import numpy as np
import pytest
from hypothesis import HealthCheck, settings

import sa_gym  # noqa: F401  (registers the ids)

_COMMON = dict(
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                           HealthCheck.filter_too_much],
    print_blob=True,
)
settings.register_profile("sa_gym-fuzz", max_examples=12, derandomize=True, database=None, **_COMMON)
settings.register_profile("sa_gym-fuzz-deep", max_examples=200, database=None, **_COMMON)
settings.load_profile("sa_gym-fuzz")


def nonfinite_paths(tree, path: str = "") -> list[str]:
    """Where ``tree`` (nested mappings, sequences, arrays, numbers) holds a NaN or inf."""
    bad: list[str] = []
    if isinstance(tree, Mapping):
        for k, v in tree.items():
            bad += nonfinite_paths(v, f"{path}/{k}")
    elif isinstance(tree, np.ndarray):
        if tree.dtype.kind in "fc" and not np.all(np.isfinite(tree)):
            bad.append(path)
        elif tree.dtype.kind == "O":
            for i, v in enumerate(tree.ravel().tolist()):
                bad += nonfinite_paths(v, f"{path}[{i}]")
    elif isinstance(tree, (list, tuple)):
        for i, v in enumerate(tree):
            bad += nonfinite_paths(v, f"{path}[{i}]")
    elif isinstance(tree, (float, np.floating, complex, np.complexfloating)):
        if not np.isfinite(tree):
            bad.append(path)
    return bad


def assert_clear_error(exc: BaseException, *names: str) -> None:
    """A clear error is a ValueError or TypeError whose message names what was wrong (one of
    ``names``, case-insensitive)."""
    assert isinstance(exc, (ValueError, TypeError)), f"{type(exc).__name__} is not ValueError/TypeError: {exc}"
    msg = str(exc).lower()
    assert any(n.lower() in msg for n in names), (
        f"the error does not name {' or '.join(map(repr, names))}: {type(exc).__name__}: {exc}")


@contextlib.contextmanager
def memory_cap(extra: int = 2 << 30):
    """Cap this process's address space at its current size + ``extra`` bytes while the block
    runs, so that an input which makes the code allocate without bound raises MemoryError here
    instead of waking the kernel's OOM killer on a shared machine."""
    with open("/proc/self/statm") as fh:
        size = int(fh.read().split()[0]) * resource.getpagesize()
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    cap = size + extra if hard == resource.RLIM_INFINITY else min(hard, size + extra)
    resource.setrlimit(resource.RLIMIT_AS, (cap, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


@pytest.fixture(scope="session")
def fuzz_helpers():
    """The shared checks, for test modules (which cannot import this file)."""
    return types.SimpleNamespace(nonfinite_paths=nonfinite_paths, assert_clear_error=assert_clear_error,
                                 memory_cap=memory_cap)
