"""Worker processes never outlive their run.

joblib's loky workers do not notice that their parent died: killed with SIGKILL, a run left
its workers computing their current task and then idling for loky's idle timeout (300 s).
:func:`watched_workers` makes every loky worker started inside it run :func:`watch_parent`
first: a daemon thread that ends the worker (``os._exit``) within ``WATCH_INTERVAL`` seconds
of its parent's death (its parent PID changes when it is re-parented). Idle workers also
exit after ``IDLE_TIMEOUT`` seconds instead of 300.
"""

from __future__ import annotations

import contextlib
import os
import threading
import time
from collections.abc import Iterator

#: seconds between two looks at the parent PID in a worker
WATCH_INTERVAL = 0.5
#: seconds an idle loky worker waits for work before it exits
IDLE_TIMEOUT = 60


def _watch(parent: int, interval: float) -> None:
    while True:
        time.sleep(interval)
        if os.getppid() != parent:
            os._exit(1)


def watch_parent(interval: float = WATCH_INTERVAL) -> None:
    """Start (once per process) a daemon thread that exits this process when its parent dies."""
    if getattr(watch_parent, "_started", False):
        return
    watch_parent._started = True  # type: ignore[attr-defined]
    threading.Thread(target=_watch, args=(os.getppid(), float(interval)), name="sa_gym-parent-watch",
                     daemon=True).start()


@contextlib.contextmanager
def watched_workers() -> Iterator[None]:
    """Inside the block, ``joblib.Parallel`` with the (default) loky backend starts workers
    that watch their parent (:func:`watch_parent`). Without joblib it does nothing.

    The block names loky explicitly, so a ``Parallel(prefer="threads")`` with ``n_jobs > 1``
    inside it runs in processes too (sequential calls, ``n_jobs=1``, are unaffected; the
    package's own parallel loops use processes anyway)."""
    try:
        from joblib import parallel_config
    except ImportError:  # pragma: no cover - joblib comes with scikit-learn
        yield
        return
    with parallel_config(backend="loky", initializer=watch_parent, idle_worker_timeout=IDLE_TIMEOUT):
        yield


__all__ = ["IDLE_TIMEOUT", "WATCH_INTERVAL", "watch_parent", "watched_workers"]
