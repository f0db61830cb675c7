"""Environment throughput benchmark: single-env steps/s of our ids and of reference envs,
measured in the same process, reported as ratios (never asserted: machines are shared)."""

from __future__ import annotations

import importlib
import json
import os
import platform
import time
from importlib import metadata
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym

import sa_gym
from sa_gym._io import atomic_write, format_table
from sa_gym.envs._params import integer, real

#: reference envs measured in the same run (targets: indoor ids >= 0.5x PointMaze_UMaze-v3,
#: the excavator >= 0.5x Reacher-v5; Ant-v5 is printed for scale)
REFERENCES = ("PointMaze_UMaze-v3", "Reacher-v5", "Ant-v5")


def reference_for(env_id: str) -> str:
    """The reference env an id is compared with."""
    return "Reacher-v5" if "Excavator" in env_id else "PointMaze_UMaze-v3"


@dataclass(frozen=True)
class BenchRow:
    env_id: str
    steps_per_s: float
    reference: str | None = None
    ratio: float | None = None


class _Stepper:
    """Steps one env with pre-sampled random actions (resets included)."""

    def __init__(self, env_id: str, seed: int = 0, make_kwargs: dict | None = None):
        self.env = gym.make(env_id, **(make_kwargs or {}))
        self.env.reset(seed=seed)
        self.env.action_space.seed(seed)
        self.actions = [self.env.action_space.sample() for _ in range(256)]
        self.k = 0
        self.run_for(0.05)  # warm-up

    def run_for(self, seconds: float) -> tuple[int, float]:
        n, t0 = 0, time.perf_counter()
        env, actions = self.env, self.actions
        while n == 0 or time.perf_counter() - t0 < seconds:  # at least one chunk of 50 steps
            for _ in range(50):
                _, _, term, trunc, _ = env.step(actions[self.k % 256])
                self.k += 1
                n += 1
                if term or trunc:
                    env.reset()
        return n, time.perf_counter() - t0

    def close(self) -> None:
        self.env.close()


def steps_per_second(env_id: str, seconds: float = 3.0, seed: int = 0, make_kwargs: dict | None = None) -> float:
    """Random-action steps/s of one env (resets included), after a short warm-up."""
    stepper = _Stepper(env_id, seed, make_kwargs)
    n, t = stepper.run_for(seconds)
    stepper.close()
    return n / t


def _reference_available(env_id: str) -> bool:
    """Whether the reference env ``env_id`` can be made here: registered, and its entry point's
    module importable (gymnasium's MuJoCo envs need ``imageio``, PointMaze needs
    gymnasium-robotics: both come with the ``bench`` extra)."""
    if env_id.startswith("PointMaze"):
        try:
            import gymnasium_robotics

            gym.register_envs(gymnasium_robotics)
        except ImportError:
            return False
    if env_id not in gym.registry:
        return False
    entry = gym.spec(env_id).entry_point
    if isinstance(entry, str):
        try:
            importlib.import_module(entry.split(":")[0])
        except ImportError:
            return False
    return True


def missing_references() -> list[str]:
    """The reference envs that cannot be made here (``pip install "sa_gym[bench]"`` adds them)."""
    return [r for r in REFERENCES if not _reference_available(r)]


def bench_envs(ids: tuple[str, ...] | None = None, seconds: float = 3.0, include_references: bool = True,
               rounds: int = 10) -> list[BenchRow]:
    """Measure every id (default: all of ours) against its reference.

    Each id and its reference run in alternating short chunks (``rounds`` each, ``seconds``
    in total per env), so that the ratio compares the two under the same machine load.
    """
    seconds = real("seconds", seconds, low=0.0, low_open=True, high=3600.0, fix="seconds of measuring per env")
    rounds = integer("rounds", rounds, low=1, fix="alternations of each env with its reference")
    ids = tuple(ids or sa_gym.ENV_IDS)
    refs = [r for r in REFERENCES if include_references and _reference_available(r)]
    steppers = {env_id: _Stepper(env_id) for env_id in (*refs, *ids)}
    totals = {env_id: [0, 0.0] for env_id in steppers}
    chunk = seconds / rounds
    for _ in range(rounds):
        for env_id in ids:
            pair = [env_id] + ([reference_for(env_id)] if reference_for(env_id) in steppers else [])
            for e in pair:
                n, t = steppers[e].run_for(chunk / len(pair) * 2 if e != env_id else chunk)
                totals[e][0] += n
                totals[e][1] += t
        for r in refs:
            if not any(reference_for(i) == r for i in ids):
                n, t = steppers[r].run_for(chunk)
                totals[r][0] += n
                totals[r][1] += t
    for s in steppers.values():
        s.close()
    rates = {e: n / t for e, (n, t) in totals.items() if t > 0}
    rows = []
    for env_id in ids:
        ref = reference_for(env_id) if reference_for(env_id) in rates else None
        rows.append(BenchRow(env_id, rates[env_id], ref, rates[env_id] / rates[ref] if ref else None))
    rows += [BenchRow(r, rates[r]) for r in refs if r in rates]
    return rows


def paired_steps_per_second(env_id: str, wrap, steps: int = 2000, *, seed: int = 0, repeats: int = 3,
                            chunk: int = 100, env_kwargs: dict | None = None) -> tuple[float, float]:
    """Steps/s of ``gym.make(env_id)`` bare and wrapped by ``wrap(env)``, driven by the same
    seeded random actions.

    The two environments run side by side in one process, alternating chunks of ``chunk``
    steps, so a change of machine load hits both alike; each rate is total steps over the
    summed time of its chunks, the best of ``repeats`` runs. Returns (bare, wrapped).
    """
    for name, value in (("steps", steps), ("repeats", repeats), ("chunk", chunk)):
        if isinstance(value, bool) or int(value) != value or value < 1:
            raise ValueError(f"{name}={value!r} must be a positive integer")
    envs = [gym.make(env_id, **dict(env_kwargs or {})) for _ in range(2)]
    envs[1] = wrap(envs[1])
    space = envs[0].action_space
    space.seed(seed)
    actions = [space.sample() for _ in range(int(steps))]
    best = [0.0, 0.0]
    for _ in range(int(repeats)):
        elapsed = [0.0, 0.0]
        for e in envs:
            e.reset(seed=seed)
        for start in range(0, len(actions), int(chunk)):
            block = actions[start:start + int(chunk)]
            for i, e in enumerate(envs):
                t0 = time.perf_counter()
                for a in block:
                    _, _, terminated, truncated, _ = e.step(a)
                    if terminated or truncated:
                        e.reset()
                elapsed[i] += time.perf_counter() - t0
        best = [max(b, len(actions) / t) for b, t in zip(best, elapsed)]
    for e in envs:
        e.close()
    return best[0], best[1]


def format_bench(rows: list[BenchRow]) -> str:
    body = [(r.env_id, f"{r.steps_per_s:,.0f}", r.reference or "-", f"{r.ratio:.2f}x" if r.ratio else "-")
            for r in rows]
    return format_table(("env", "steps/s", "reference", "ratio"), body)


# ------------------------------------------------------------------------------ saved results
def machine_info() -> dict[str, Any]:
    """What a benchmark's figures belong to: the CPU, its cores and SIMD level, the Python and
    the versions of the packages that do the work."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            cpu = next((line.split(":", 1)[1].strip() for line in f if line.startswith("model name")), cpu)
    except OSError:
        pass
    try:
        available = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        available = os.cpu_count()
    try:
        from numpy._core._multiarray_umath import __cpu_features__ as features
    except ImportError:
        try:  # NumPy 1.x
            from numpy.core._multiarray_umath import __cpu_features__ as features
        except ImportError:
            features = {}
    versions = {}
    for dist in ("numpy", "scipy", "mujoco", "gymnasium", "torch", "stable-baselines3", "scikit-learn"):
        try:
            versions[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            pass
    return {"cpu": cpu, "machine": platform.machine(), "cpu_count": os.cpu_count(), "available_cores": available,
            "simd": [k for k in ("AVX2", "FMA3", "AVX512F", "AVX512_SKX") if features.get(k)],
            "python": platform.python_version(), "platform": platform.platform(),
            "sa_gym": getattr(sa_gym, "__version__", "?"), "versions": versions,
            "written_at": time.strftime("%Y-%m-%dT%H:%M:%S%z")}


def check_results_path(path: str | os.PathLike, name: str = "--out") -> Path:
    """``path`` if it names a ``.json`` file that can be written (its nearest existing folder
    is writable); else ``ValueError`` naming ``name``. Check it before a benchmark runs, so a
    long run never ends on a path it cannot write."""
    text = os.fspath(path)
    p = Path(text)
    if text.endswith(("/", os.sep)) or p.is_dir():
        raise ValueError(f"{name}={text!r} is a folder; pass a .json file inside it, e.g. "
                         f"{str(p / 'bench.json')!r}")
    if p.suffix.lower() != ".json":
        raise ValueError(f"{name}={text!r} must be a .json file name (e.g. bench.json): the figures "
                         "are written there as JSON")
    parent = p.absolute().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise ValueError(f"{name}={text!r}: {str(parent)!r} is a file, not a folder; choose another path")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f"{name}={text!r}: the folder {str(parent)!r} is not writable; choose another path")
    return p


def write_results(path: str | os.PathLike, benchmark: str, results: dict[str, Any]) -> Path:
    """Write ``results`` of ``benchmark`` to the JSON file ``path`` atomically (an earlier file
    stays whole if this fails), with :func:`machine_info`; returns the path."""
    payload = {"benchmark": benchmark, "machine": machine_info(), **results}
    return atomic_write(check_results_path(path, "path"), json.dumps(payload, indent=2, allow_nan=False) + "\n")


def bench_results(rows: list[BenchRow], seconds: float, include_references: bool) -> dict[str, Any]:
    """:func:`bench_envs` rows as a JSON-ready dict (``rows``: the :class:`BenchRow` fields)."""
    return {"rows": [asdict(r) for r in rows],
            "settings": {"seconds": seconds, "include_references": include_references},
            "missing_references": missing_references() if include_references else []}
