"""Where a study's independent units run: here (sequentially or with joblib) or on a Ray cluster.

A study computes each unit from the unit alone (a novice's seeds and condition, an assistance
cell, an RL seed): the executor only decides *where* it runs, so every executor gives the same
results in the same order. Seeds come from the unit, never from the worker.

* :class:`LocalExecutor` -- today's behaviour: a plain loop (``n_jobs=1``) or joblib's loky
  processes (``n_jobs > 1``).
* :class:`RayExecutor` -- one Ray task per unit (``ray.remote`` on the plain unit function),
  the objects every unit needs (``shared``: fitted models, task structures) put into the object
  store once with ``ray.put`` and passed to each task by reference, results collected in unit
  order. A worker process that dies mid-unit (killed, out of memory, its node lost) is retried
  up to ``max_retries`` times; an exception raised by the unit is not retried (it would raise
  again) but reported while the other units finish. Ctrl-C cancels the outstanding tasks.
  Without an address the executor starts a local Ray instance and shuts it down at the end
  (use it as a context manager); ``address="auto"`` or ``"HOST:PORT"`` joins a running cluster
  (``ray start --head`` on one machine, ``ray start --address HOST:PORT`` on the others).

:meth:`Executor.map` runs ``fn(unit, **shared)`` for every unit. With ``on_error="raise"`` (the
default) the remaining units still finish, then :class:`UnitsFailed` names every failed unit
with its error (``.results`` holds the others); with ``on_error="collect"`` a failed unit's
place in the returned list holds a :class:`UnitFailure`.

:func:`use_executor` makes an executor the current one for a block (:func:`current_executor`;
``None`` outside one): the studies' functions take ``executor=None`` and
use the current one, so ``sa-gym reproduce --executor ray`` reaches every stage. Outside such a
block a study runs its units with :func:`default_executor`: here, one after the other (or on
its ``n_jobs`` joblib processes), stopping at the first unit that raises with that unit's own
exception (``fail_fast``), as a plain loop would.

This module imports only the standard library at import time; joblib, tqdm and Ray are imported
when used (``pip install "sa_gym[ray]"`` for Ray).
"""

from __future__ import annotations

import contextlib
import contextvars
import hashlib
import operator
import os
import pickle
import sys
import time
import traceback
from pathlib import Path
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

__all__ = [
    "EXECUTORS",
    "Executor",
    "LocalExecutor",
    "RayExecutor",
    "UnitFailure",
    "UnitsFailed",
    "current_executor",
    "default_executor",
    "make_executor",
    "record_units",
    "resume_units",
    "source_digest",
    "tune_grid",
    "use_executor",
]

#: the backends of :func:`tune_grid` (the sweeps' ``backend=``)
TUNE_BACKENDS = ("local", "ray")

#: the executor names of :func:`make_executor` (the command line's ``--executor``)
EXECUTORS = ("local", "ray")
_ON_ERROR = ("raise", "collect")


@dataclass(frozen=True)
class UnitFailure:
    """A unit that raised: its position in the units, the unit, the error's repr and traceback."""

    index: int
    unit: Any
    error: str
    traceback: str = ""

    def __str__(self) -> str:
        return f"unit {self.index} ({self.unit!r}): {self.error}"


class UnitsFailed(RuntimeError):
    """Some units raised (the others finished): ``failures`` lists them, ``results`` holds every
    unit's result in unit order (a :class:`UnitFailure` in a failed unit's place)."""

    def __init__(self, failures: Sequence[UnitFailure], results: Sequence[Any]):
        self.failures = list(failures)
        self.results = list(results)
        shown = "; ".join(str(f) for f in self.failures[:5])
        more = f" (and {len(self.failures) - 5} more)" if len(self.failures) > 5 else ""
        super().__init__(f"{len(self.failures)} of {len(self.results)} units failed: {shown}{more}. "
                         f"The first traceback:\n{self.failures[0].traceback}")


def _check_on_error(on_error: str) -> None:
    if on_error not in _ON_ERROR:
        raise ValueError(f"on_error={on_error!r} must be 'raise' (report the failed units after the others "
                         "finish) or 'collect' (return a UnitFailure in their place)")


def _finish(results: list, on_error: str) -> list:
    failures = [r for r in results if isinstance(r, UnitFailure)]
    if failures and on_error == "raise":
        raise UnitsFailed(failures, results)
    return results


#: the maps recorded by the enclosing :func:`record_units` block (``None``: not recording)
_UNIT_LOG: contextvars.ContextVar[list | None] = contextvars.ContextVar("sa_gym_unit_log", default=None)


@contextlib.contextmanager
def record_units() -> Iterator[list[dict[str, Any]]]:
    """Record what every :meth:`Executor.map` inside the block ran: the yielded list receives one
    dict per map, in order -- ``desc``, ``function``, ``executor``, ``workers`` (how many units
    ran at a time here; ``None`` on Ray: as many as the cluster fits), ``units`` (how many),
    ``resources`` (what one unit declared), ``wall_s`` (the map, start to last result),
    ``unit_s`` (each unit's own duration where it ran, in unit order) and ``peak_rss_mb`` (the
    peak resident memory of the process that ran it, when the unit ended: the driver's own
    for units run in this process); ``None`` for a unit whose worker died. Maps inside a unit
    are part of that unit's duration and are not recorded again. ``sa-gym reproduce`` writes each stage's record to ``<stage>/units.json``; the scaling
    projection (``scripts/project_scaling.py``) reads it."""
    log: list[dict[str, Any]] = []
    token = _UNIT_LOG.set(log)
    try:
        yield log
    finally:
        _UNIT_LOG.reset(token)


def _log_map(executor: str, fn: Callable[..., Any], desc: str | None, resources: Mapping[str, Any] | None,
             t0: float, costs: Sequence[tuple], workers: int | None = None, resumed: int = 0) -> None:
    log = _UNIT_LOG.get()
    if log is not None:
        log.append({"desc": desc, "function": f"{getattr(fn, '__module__', '?')}.{getattr(fn, '__qualname__', fn)}",
                    "executor": executor, "workers": workers, "units": len(costs), "resumed": resumed,
                    "resources": dict(resources or {}),
                    "wall_s": time.perf_counter() - t0, "unit_s": [c[0] for c in costs],
                    "peak_rss_mb": [c[1] for c in costs]})


def _peak_rss_mb() -> float | None:
    """The peak resident memory of this process so far, in MB (``None`` where it is unknown).
    A worker that runs several units reports its peak over all of them so far."""
    try:
        import resource
    except ImportError:  # pragma: no cover - not POSIX
        return None
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 2**20 if sys.platform == "darwin" else peak / 1024.0  # bytes on macOS, KiB on Linux


#: the finished units kept by the enclosing :func:`resume_units` block (``None``: none kept)
_UNIT_STORE: contextvars.ContextVar["_UnitStore | None"] = contextvars.ContextVar("sa_gym_unit_store", default=None)


def _digest(*objs: Any) -> str | None:
    """SHA-256 of the objects' pickles (``None`` when one cannot be pickled)."""
    h = hashlib.sha256()
    try:
        for o in objs:
            h.update(pickle.dumps(o, protocol=4))
    except Exception:  # an unpicklable object: nothing is kept for it
        return None
    return h.hexdigest()


def source_digest() -> str:
    """SHA-256 over the installed ``sa_gym`` package's Python sources: units kept by one version
    of the code are never taken by another."""
    h = hashlib.sha256()
    root = Path(__file__).resolve().parent
    for path in sorted(root.rglob("*.py")):
        h.update(path.relative_to(root).as_posix().encode())
        h.update(path.read_bytes())
    return h.hexdigest()


class _UnitStore:
    """Finished units on disk, one folder per map in the order the maps run; ``identity.json``
    is written with the first kept unit."""

    def __init__(self, folder: Path, identity_text: str):
        self.folder, self.identity_text = folder, identity_text
        self.maps = 0
        self.warned = False

    def open(self, fn: Callable[..., Any], units: Sequence[Any]) -> "_MapStore | None":
        k, self.maps = self.maps, self.maps + 1
        # a unit is taken again only by the same function at the same place of the block, for a
        # unit with the same pickle at the same index. The shared objects are not compared: fitted
        # models carry their fit times, so they differ from one run to the next; the block's
        # identity stands for what they are computed from.
        map_key = _digest(k, f"{getattr(fn, '__module__', '?')}.{getattr(fn, '__qualname__', repr(fn))}")
        keys = [_digest(u) for u in units]
        if map_key is None or None in keys:
            return None
        return _MapStore(self, self.folder / f"map_{k:03d}_{getattr(fn, '__name__', 'fn')}", map_key, keys)

    def claim(self) -> None:
        from sa_gym._io import atomic_write

        mark = self.folder / "identity.json"
        if not mark.exists():
            atomic_write(mark, self.identity_text)


class _MapStore:
    def __init__(self, store: _UnitStore, folder: Path, map_key: str, keys: Sequence[str]):
        self.store, self.folder, self.map_key, self.keys = store, folder, map_key, list(keys)

    def _path(self, i: int) -> Path:
        return self.folder / f"unit_{i:05d}.pkl"

    def get(self, i: int) -> tuple[Any, tuple] | None:
        path = self._path(i)
        if not path.exists():
            return None
        try:
            rec = pickle.loads(path.read_bytes())
            if rec["map"] != self.map_key or rec["unit"] != self.keys[i]:
                return None
            return rec["result"], tuple(rec["cost"])
        except Exception:  # unreadable (another version's classes, a damaged file): run the unit again
            return None

    def put(self, i: int, result: Any, cost: tuple) -> None:
        from sa_gym._io import atomic_write

        try:
            data = pickle.dumps({"map": self.map_key, "unit": self.keys[i], "result": result, "cost": list(cost)},
                                protocol=4)
        except Exception as exc:  # the result cannot be kept: the study goes on, this unit would run again
            if not self.store.warned:
                import warnings

                warnings.warn(f"resume_units: a result of {self.folder.name} cannot be pickled ({exc}); such "
                              f"units are not kept and run again after an interruption", RuntimeWarning,
                              stacklevel=2)
                self.store.warned = True
            return
        self.store.claim()
        atomic_write(self._path(i), data)  # a unit is kept whole or not at all


@contextlib.contextmanager
def resume_units(folder: str | os.PathLike, identity: Mapping[str, Any] | None = None) -> Iterator[Path]:
    """Keep every finished unit of the maps inside the block in ``folder`` (the driver writes
    each one atomically as it arrives), and take the units already there instead of running
    them again: a study interrupted (Ctrl-C, a crash, a lost driver) and run again inside the
    same block resumes where it stopped, with the same results.

    A kept unit is taken only by a map at the same place in the block (the maps run one after
    the other on the driver thread), with the same unit function and the same unit at the same
    index (compared by their pickles); anything else runs again. The ``shared`` objects are not
    compared (fitted models carry their fit times): ``identity`` must name everything they are
    computed from -- the study's settings and inputs. A failed unit is not kept, nor a result
    that cannot be pickled (a warning says so). Maps inside a unit are part of it; sweeps
    (:func:`tune_grid`) are not kept. A run resumed on another machine mixes units computed on
    both (their BLAS may differ in the last bits).

    ``identity`` (JSON-able) and :func:`source_digest` of the package are written to
    ``folder/identity.json``; a folder holding another identity or another version's units is
    emptied first. Nothing is written before the first unit is kept.
    The caller removes the folder once the study's results are written (``sa-gym reproduce``
    keeps one per stage, ``DIR/.<stage>.units/``; ``assist-eval`` and ``evaluate`` one per
    command in ``OUT/``).
    """
    import json
    import shutil

    folder = Path(folder)
    text = json.dumps({"identity": identity, "sa_gym_source": source_digest()}, sort_keys=True, default=str)
    mark = folder / "identity.json"
    if folder.exists() and (not mark.exists() or mark.read_text() != text):
        shutil.rmtree(folder)
    token = _UNIT_STORE.set(_UnitStore(folder, text))
    try:
        yield folder
    finally:
        _UNIT_STORE.reset(token)


class _MapRun:
    """One map's bookkeeping: the units still to run (those not kept by :func:`resume_units`),
    the results and costs in unit order, each finished unit kept as it arrives, the record."""

    def __init__(self, executor: str, fn: Callable[..., Any], units: Sequence[Any], desc: str | None,
                 resources: Mapping[str, Any] | None, workers: int | None):
        self.t0 = time.perf_counter()
        self.executor, self.fn, self.desc, self.resources, self.workers = executor, fn, desc, resources, workers
        self.results: list[Any] = [None] * len(units)
        self.costs: list[tuple] = [_UNKNOWN] * len(units)
        store = _UNIT_STORE.get()
        self.store = store.open(fn, units) if store is not None and units else None
        self.todo = []
        for i in range(len(units)):
            kept = self.store.get(i) if self.store is not None else None
            if kept is None:
                self.todo.append(i)
            else:
                self.results[i], self.costs[i] = kept

    def done(self, i: int, result: Any, cost: tuple) -> None:
        self.results[i], self.costs[i] = result, cost
        if self.store is not None and not isinstance(result, UnitFailure):
            self.store.put(i, result, cost)

    def bar(self, progress: bool):
        from tqdm.auto import tqdm

        return tqdm(total=len(self.results), initial=len(self.results) - len(self.todo), desc=self.desc,
                    disable=not progress)

    def finish(self, on_error: str) -> list[Any]:
        _log_map(self.executor, self.fn, self.desc, self.resources, self.t0, self.costs, self.workers,
                 resumed=len(self.results) - len(self.todo))
        return _finish(self.results, on_error)


class _Timed:
    """``fn(*args, **kwargs)`` as ``(result, (seconds, peak RSS MB of the process that ran it))``,
    with no unit log inside it (picklable: it crosses to joblib and Ray workers)."""

    def __init__(self, fn: Callable[..., Any]):
        self.fn = fn

    def __call__(self, *args: Any, **kwargs: Any) -> tuple[Any, tuple[float, float | None]]:
        log, store = _UNIT_LOG.set(None), _UNIT_STORE.set(None)  # a map inside a unit is part of the unit
        t = time.perf_counter()
        try:
            return self.fn(*args, **kwargs), (time.perf_counter() - t, _peak_rss_mb())
        finally:
            _UNIT_STORE.reset(store)
            _UNIT_LOG.reset(log)


class _Catching(_Timed):
    """:class:`_Timed` ``fn(unit, **shared)`` with an exception turned into a :class:`UnitFailure`."""

    def __call__(self, index: int, unit: Any, shared: Mapping[str, Any]) -> tuple[Any, tuple[float, float | None]]:
        t = time.perf_counter()
        try:
            return super().__call__(unit, **shared)
        except Exception as exc:  # reported by the driver with the unit it belongs to
            return (UnitFailure(index, unit, f"{type(exc).__name__}: {exc}", traceback.format_exc()),
                    (time.perf_counter() - t, _peak_rss_mb()))


_UNKNOWN = (None, None)  # the cost of a unit whose worker died


def _split(timed: Sequence[tuple[Any, tuple]]) -> tuple[list[Any], list[tuple]]:
    return [r for r, _ in timed], [c for _, c in timed]


class Executor:
    """Runs independent units (base class: a sequential loop). Subclasses override :meth:`map`.

    Args:
        fail_fast: with ``on_error="raise"``, stop at the first unit that raises and raise its
            own exception (a study's default when no executor is given: a bad setting found in a
            unit surfaces as the ``ValueError`` it is, before the other units spend their time),
            instead of finishing the others and raising :class:`UnitsFailed`.
    """

    name = "local"

    def __init__(self, *, fail_fast: bool = False):
        self.fail_fast = bool(fail_fast)

    def map(self, fn: Callable[..., Any], units: Iterable[Any], *, shared: Mapping[str, Any] | None = None,
            resources: Mapping[str, Any] | None = None, on_error: str = "raise", progress: bool = False,
            desc: str | None = None) -> list[Any]:
        """``[fn(unit, **shared) for unit in units]``, in unit order, wherever the executor runs them.

        Args:
            fn: a module-level function (it is pickled to the workers).
            units: the units; each carries everything that makes it differ from the others
                (its seeds above all).
            shared: keyword arguments every unit gets (fitted models): sent to the workers once.
            resources: what one unit needs, Ray's names (``num_cpus``, ``memory`` in bytes,
                ``num_gpus``, custom ``resources``); local executors ignore them.
            on_error: ``"raise"`` (:class:`UnitsFailed` after the other units finish) or
                ``"collect"`` (a :class:`UnitFailure` in a failed unit's place).
            progress, desc: a tqdm bar over the finished units.
        """
        _check_on_error(on_error)
        units = list(units)
        shared = dict(shared or {})
        run = _MapRun(self.name, fn, units, desc, resources, workers=1)
        fast = self._fails_fast(on_error)  # the first failed unit's own exception, the rest not run
        timed, call = _Timed(fn), _Catching(fn)
        with run.bar(progress) as bar:
            for i in run.todo:
                run.done(i, *(timed(units[i], **shared) if fast else call(i, units[i], shared)))
                bar.update(1)
        return run.finish(on_error)

    def _fails_fast(self, on_error: str) -> bool:
        return self.fail_fast and on_error == "raise"

    def close(self) -> None:
        """Release what the executor started (nothing here)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def is_local(self) -> bool:
        """True when units run on this machine in this process or its joblib workers."""
        return True

    def describe(self) -> dict[str, Any]:
        """What the run's report records about where it ran (no result depends on it)."""
        return {"executor": self.name}


class LocalExecutor(Executor):
    """Today's behaviour: a plain loop (``n_jobs=1``) or joblib's loky processes (``n_jobs > 1``;
    results do not depend on ``n_jobs``)."""

    name = "local"

    def __init__(self, n_jobs: int = 1, *, fail_fast: bool = False):
        super().__init__(fail_fast=fail_fast)
        try:  # Python and NumPy integers, not bools or floats
            n = -1 if isinstance(n_jobs, bool) else operator.index(n_jobs)
        except TypeError:
            n = -1
        if n < 1:
            raise ValueError(f"n_jobs={n_jobs!r} must be a positive integer (1: run the units in this process)")
        self.n_jobs = n

    def map(self, fn, units, *, shared=None, resources=None, on_error="raise", progress=False, desc=None):
        if self.n_jobs == 1:
            return super().map(fn, units, shared=shared, resources=resources, on_error=on_error,
                               progress=progress, desc=desc)
        _check_on_error(on_error)
        from joblib import Parallel, delayed

        units, shared = list(units), dict(shared or {})
        run = _MapRun(self.name, fn, units, desc, resources, workers=self.n_jobs)
        parallel = Parallel(n_jobs=self.n_jobs, return_as="generator")  # results in unit order, as they come
        if self._fails_fast(on_error):  # joblib raises the first failed unit's own exception
            jobs = (delayed(_Timed(fn))(units[i], **shared) for i in run.todo)
        else:
            call = _Catching(fn)
            jobs = (delayed(call)(i, units[i], shared) for i in run.todo)
        with run.bar(progress) as bar:
            for i, (result, cost) in zip(run.todo, parallel(jobs) if run.todo else ()):
                run.done(i, result, cost)
                bar.update(1)
        return run.finish(on_error)

    def describe(self) -> dict[str, Any]:
        return {"executor": self.name, "n_jobs": self.n_jobs}


def _import_ray():
    try:
        import ray
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise ImportError("executor='ray' needs Ray: pip install \"sa_gym[ray]\" "
                          "(or pip install \"ray[default,tune]\")") from exc
    return ray


def _check_address(address: str | None) -> str | None:
    if address is None or address == "auto":
        return address
    if not isinstance(address, str):
        raise TypeError(f"ray address={address!r} must be None, 'auto' or 'HOST:PORT'")
    host, sep, port = address.rpartition(":")
    if address.startswith("ray://"):
        return address
    if not sep or not host or not port.isdigit():
        raise ValueError(f"ray address={address!r} must be 'auto' or 'HOST:PORT' (e.g. 10.0.0.1:6379, the "
                         "address `ray start --head` prints)")
    return address


class RayExecutor(Executor):
    """One Ray task per unit (module docstring).

    Args:
        address: ``None`` (start a local Ray instance, shut it down in :meth:`close`),
            ``"auto"`` (the cluster this machine belongs to) or ``"HOST:PORT"`` of a head node.
        num_cpus: CPUs of the local instance (``None``: all); ignored with an address.
        max_retries: re-runs of a unit whose worker process died.
        num_cpus_per_unit: the default ``num_cpus`` of a unit (a ``resources`` argument of
            :meth:`map` overrides it).
        init_kwargs: further :func:`ray.init` arguments (``runtime_env``, ...).
    """

    name = "ray"

    def __init__(self, address: str | None = None, num_cpus: int | None = None, *, max_retries: int = 3,
                 num_cpus_per_unit: float = 1, init_kwargs: Mapping[str, Any] | None = None):
        super().__init__()
        self.address = _check_address(address)
        if num_cpus is not None and (isinstance(num_cpus, bool) or not isinstance(num_cpus, int) or num_cpus < 1):
            raise ValueError(f"num_cpus={num_cpus!r} must be a positive integer or None (all CPUs)")
        if isinstance(max_retries, bool) or not isinstance(max_retries, int) or max_retries < 0:
            raise ValueError(f"max_retries={max_retries!r} must be an integer >= 0")
        self.num_cpus = num_cpus
        self.max_retries = max_retries
        self.num_cpus_per_unit = num_cpus_per_unit
        self.init_kwargs = dict(init_kwargs or {})
        self._started = False

    @property
    def is_local(self) -> bool:
        return False

    def start(self) -> "RayExecutor":
        """Connect to (or start) Ray; nothing happens when Ray is already initialised."""
        ray = _import_ray()
        if not ray.is_initialized():
            kw = dict(self.init_kwargs)
            kw.setdefault("log_to_driver", True)
            kw.setdefault("include_dashboard", False)
            # the workers see the driver's package path and headless rendering choice
            env_vars = {k: os.environ[k] for k in ("MUJOCO_GL", "PYOPENGL_PLATFORM") if k in os.environ}
            if env_vars:
                rt = dict(kw.get("runtime_env") or {})
                rt["env_vars"] = {**env_vars, **dict(rt.get("env_vars") or {})}
                kw["runtime_env"] = rt
            if self.address is None:  # "local": a new instance, even when another one runs here
                ray.init(address="local", num_cpus=self.num_cpus, **kw)
            else:
                ray.init(address=self.address, **kw)
            self._started = True
        return self

    def __enter__(self):
        return self.start()

    def close(self) -> None:
        """Shut down the Ray instance this executor started (one it joined stays up)."""
        if self._started:
            ray = _import_ray()
            ray.shutdown()
            self._started = False

    def map(self, fn, units, *, shared=None, resources=None, on_error="raise", progress=False, desc=None):
        _check_on_error(on_error)
        self.start()
        ray = _import_ray()
        units, shared = list(units), dict(shared or {})
        opts = {"num_cpus": self.num_cpus_per_unit, **dict(resources or {})}
        run = _MapRun(self.name, fn, units, desc, opts, workers=None)
        if not run.todo:
            return run.finish(on_error)
        task = ray.remote(_ray_unit).options(max_retries=self.max_retries, retry_exceptions=False, **opts)
        # every shared object goes to the object store once; the tasks get its reference
        shared_refs = {k: ray.put(v) for k, v in shared.items()}
        call = _Catching(fn)
        index = {task.remote(call, i, units[i], *shared_refs.values(), names=tuple(shared_refs)): i for i in run.todo}
        pending = list(index)
        with run.bar(progress) as bar:
            try:
                while pending:
                    # a timeout, so that Ctrl-C (a Python signal handler) is seen within a second,
                    # not only when the next unit finishes
                    done, pending = ray.wait(pending, num_returns=1, timeout=1.0)
                    for r in done:
                        i = index[r]
                        try:
                            run.done(i, *ray.get(r))
                        except ray.exceptions.RayError as exc:  # the worker died more than max_retries times
                            run.done(i, UnitFailure(i, units[i], f"{type(exc).__name__}: {exc}", ""), _UNKNOWN)
                        bar.update(1)
            except BaseException:  # Ctrl-C, or the driver failed to keep a result: stop the outstanding tasks
                for r in pending:
                    ray.cancel(r, force=True)
                raise
        return run.finish(on_error)

    def describe(self) -> dict[str, Any]:
        out = {"executor": self.name, "address": self.address}
        with contextlib.suppress(Exception):
            ray = _import_ray()
            if ray.is_initialized():
                res = ray.cluster_resources()
                out.update(nodes=len([n for n in ray.nodes() if n.get("Alive")]), cpus=res.get("CPU"))
        return out


def _ray_unit(call: _Catching, index: int, unit: Any, *shared_values: Any, names: tuple[str, ...] = ()) -> Any:
    """The body of a Ray task: the shared objects arrive resolved from the object store."""
    return call(index, unit, dict(zip(names, shared_values)))


def make_executor(name: str = "local", address: str | None = None, *, n_jobs: int = 1,
                  num_cpus: int | None = None, **kwargs: Any) -> Executor:
    """``"local"`` (:class:`LocalExecutor` with ``n_jobs``) or ``"ray"`` (:class:`RayExecutor`
    at ``address``: ``None`` starts a local instance with ``num_cpus``, ``"auto"`` or
    ``"HOST:PORT"`` joins a cluster)."""
    if name == "local":
        if address is not None:
            raise ValueError(f"address={address!r} is a Ray option; use executor='ray' with it")
        return LocalExecutor(n_jobs=n_jobs)
    if name == "ray":
        return RayExecutor(address, num_cpus=num_cpus, **kwargs)
    raise ValueError(f"executor={name!r} is unknown; choose from {list(EXECUTORS)}")


class _Trial:
    """A Ray Tune function trainable: candidate ``config["index"]`` of the grid; its result
    travels as JSON (Tune flattens and filters nested metrics; the driver ranks, not Tune)."""

    def __init__(self, fn: Callable[..., Any], candidates: Sequence[Any]):
        self.fn, self.candidates = fn, list(candidates)

    def __call__(self, tune_config: Mapping[str, Any], /, **shared: Any) -> None:
        import json

        from ray import tune

        i = int(tune_config["index"])
        result, (seconds, rss) = _Timed(self.fn)(self.candidates[i], **shared)
        tune.report({"index": i, "result_json": json.dumps(result), "unit_seconds": seconds, "unit_peak_rss_mb": rss})


def tune_grid(fn: Callable[..., Any], candidates: Sequence[Any], *, shared: Mapping[str, Any] | None = None,
              backend: str = "local", resources: Mapping[str, Any] | None = None, name: str = "sa_gym_sweep",
              progress: bool = False, desc: str | None = None) -> list[Any]:
    """A sweep: ``[fn(candidate, **shared) for candidate in candidates]`` in candidate order.

    ``backend="local"`` runs them here, one after the other; ``"ray"`` runs them as one Ray Tune
    experiment (``tune.Tuner`` with a grid over the candidates, ``shared`` put in the object
    store once with ``tune.with_parameters``), on the Ray instance already running or a local
    one it starts and shuts down. ``fn`` must return JSON-able results (they are compared and
    ranked by the caller, so both backends choose the same candidate).
    """
    if backend not in TUNE_BACKENDS:
        raise ValueError(f"backend={backend!r} must be one of {list(TUNE_BACKENDS)}")
    candidates = list(candidates)
    shared = dict(shared or {})
    t0 = time.perf_counter()
    if backend == "local" or not candidates:
        from tqdm.auto import tqdm

        timed = _Timed(fn)
        results, costs = _split([timed(c, **shared) for c in tqdm(candidates, desc=desc, disable=not progress)])
        _log_map("local", fn, desc, resources, t0, costs, workers=1)
        return results
    import json
    import tempfile

    ray = _import_ray()
    from ray import tune

    started = not ray.is_initialized()
    if started:
        RayExecutor().start()
    try:
        with tempfile.TemporaryDirectory(prefix="sa_gym_tune_") as storage:
            trainable = tune.with_resources(tune.with_parameters(_Trial(fn, candidates), **shared),
                                            dict(resources or {"cpu": 1}))
            tuner = tune.Tuner(trainable, param_space={"index": tune.grid_search(list(range(len(candidates))))},
                               tune_config=tune.TuneConfig(reuse_actors=False),
                               run_config=tune.RunConfig(name=name, storage_path=storage,
                                                         verbose=1 if progress else 0))
            grid = tuner.fit()
            errors = [str(r.error) for r in grid if r.error is not None]
            if errors:
                raise RuntimeError(f"{len(errors)} of {len(candidates)} sweep candidates failed: {errors[0]}")
            out: list[Any] = [None] * len(candidates)
            costs: list[tuple] = [_UNKNOWN] * len(candidates)
            for r in grid:
                i = int(r.metrics["index"])
                out[i] = json.loads(r.metrics["result_json"])
                costs[i] = (r.metrics.get("unit_seconds"), r.metrics.get("unit_peak_rss_mb"))
            _log_map("ray tune", fn, desc, resources or {"cpu": 1}, t0, costs)
            return out
    finally:
        if started:
            ray.shutdown()


_CURRENT: contextvars.ContextVar[Executor | None] = contextvars.ContextVar("sa_gym_executor", default=None)


def default_executor(n_jobs: int = 1) -> Executor:
    """The executor a study uses: the current one (:func:`use_executor`), else units here, one
    after the other (or on ``n_jobs`` joblib processes), stopping at the first unit that raises
    with its own exception (``fail_fast``)."""
    return _CURRENT.get() or LocalExecutor(n_jobs, fail_fast=True)


def current_executor() -> Executor | None:
    """The executor of the enclosing :func:`use_executor` block (``None`` outside one: each study
    then keeps its own local default)."""
    return _CURRENT.get()


@contextlib.contextmanager
def use_executor(executor: Executor | None) -> Iterator[Executor | None]:
    """Make ``executor`` the one the studies use inside the block (``None``: their defaults)."""
    if executor is not None and not isinstance(executor, Executor):
        raise TypeError(f"executor={executor!r} must be an Executor (make_executor('local'|'ray')) or None")
    token = _CURRENT.set(executor)
    try:
        yield executor
    finally:
        _CURRENT.reset(token)
