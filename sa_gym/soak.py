"""Soak test: many steps of one env with resets, random and scripted actions.

:func:`soak` steps one registered id for ``steps`` steps, alternating episodes of random
actions (the seeded action space) and of the scripted expert operator
(:func:`sa_gym.operators.make_operator`), and counts what must never happen over a long run:
non-finite values in observations, rewards or ``info``; observations outside the observation
space; physics errors (``info["physics_error"]``); exceptions from ``reset``/``step``. It
samples the process's resident memory (RSS) after a warm-up and every ``every`` steps, so a
leak shows as a steady growth per 100k steps. ``scripts/soak.py`` is the command line.

One seed drives everything: episode ``k`` is reset with ``seed + k`` (env and operator), and
the action space is seeded with ``seed``.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import sa_gym  # noqa: F401  (registers the ids)
from sa_gym._io import atomic_write, json_numpy

POLICIES = ("random", "scripted")


@dataclass
class SoakResult:
    """Figures of one soak run (counts are numbers of *steps* on which the problem occurred)."""

    env_id: str
    steps: int
    episodes: int = 0
    seconds: float = 0.0
    steps_per_s: float = 0.0
    steps_by_policy: dict[str, int] = field(default_factory=dict)
    warmup_steps: int = 0
    rss_warmup_mb: float | None = None
    #: (steps done, RSS MB) at the end of the warm-up and every ``every`` steps after it
    rss_samples: list[tuple[int, float]] = field(default_factory=list)
    #: least-squares slope of RSS over the samples after warm-up, in MB per 100k steps
    rss_mb_per_100k: float | None = None
    #: the same for the anonymous (private) part of the RSS: heap growth, what a leak makes;
    #: file-backed pages (shared libraries) are dropped and re-read with the page cache
    anon_warmup_mb: float | None = None
    anon_samples: list[tuple[int, float]] = field(default_factory=list)
    anon_mb_per_100k: float | None = None
    nonfinite_obs: int = 0
    nonfinite_reward: int = 0
    nonfinite_info: int = 0
    out_of_space: int = 0
    physics_errors: int = 0
    exceptions: int = 0
    #: the first few messages of each kind (physics errors, exceptions, out-of-space keys)
    examples: dict[str, list[str]] = field(default_factory=dict)

    @property
    def problems(self) -> int:
        """Sum of every count that must stay zero."""
        return (self.nonfinite_obs + self.nonfinite_reward + self.nonfinite_info + self.out_of_space
                + self.physics_errors + self.exceptions)


def rss_mb(anonymous: bool = False) -> float:
    """Resident set size of this process in MB (``/proc/self/statm``; peak RSS elsewhere).

    ``anonymous=True``: only the anonymous (non file-backed) resident pages (Linux; elsewhere
    the same as the total).
    """
    try:
        with open("/proc/self/statm") as f:
            fields = f.read().split()
        pages = int(fields[1]) - (int(fields[2]) if anonymous else 0)
        return pages * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):  # pragma: no cover - non-Linux
        import resource
        import sys

        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        return peak / 2**20 if sys.platform == "darwin" else peak / 2**10


def all_finite(x: Any) -> bool:
    """True when every number in ``x`` (arrays, scalars, nested dicts / lists / tuples) is finite.

    Strings, booleans, integers and ``None`` are finite by definition.
    """
    t = type(x)
    if t in _ALWAYS_FINITE:
        return True
    if t is float:
        return math.isfinite(x)
    if t is dict:
        return all(all_finite(v) for v in x.values())
    if t is np.ndarray:
        return x.dtype.kind not in "fc" or bool(np.isfinite(x).all())
    if t in (list, tuple):
        return all(all_finite(v) for v in x)
    if isinstance(x, (np.floating, np.complexfloating, complex)):
        return bool(np.isfinite(x))
    if isinstance(x, np.ndarray):
        return all_finite(np.asarray(x))
    if isinstance(x, Mapping):
        return all(all_finite(v) for v in x.values())
    if isinstance(x, (list, tuple)):
        return all(all_finite(v) for v in x)
    return True


_ALWAYS_FINITE = frozenset({bool, int, str, type(None), np.bool_, np.int64, np.int32})


def _out_of_space_keys(space: gym.Space, obs: Any) -> str:
    """Which part of ``obs`` is outside ``space`` (for the examples)."""
    if isinstance(space, gym.spaces.Dict) and isinstance(obs, Mapping):
        bad = [k for k, s in space.spaces.items() if k not in obs or not s.contains(obs[k])]
        extra = sorted(set(obs) - set(space.spaces))
        return f"keys {bad}" + (f", unexpected keys {extra}" if extra else "")
    return f"shape {np.shape(obs)}"


def _check_positive(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name}={value!r} must be an integer >= 1")
    return int(value)


def soak(
    env_id: str,
    steps: int = 1_000_000,
    seed: int = 0,
    every: int = 100_000,
    warmup: int | None = None,
    policies: Sequence[str] = POLICIES,
    profile: str = "expert",
    env_kwargs: dict[str, Any] | None = None,
    progress: bool = True,
    report: Callable[[str], None] | None = print,
    make_env: Callable[[], gym.Env] | None = None,
) -> SoakResult:
    """Step ``env_id`` for ``steps`` steps and count problems; see the module docstring.

    Args:
        env_id: a registered id (``sa-gym envs``).
        steps: total environment steps (resets do not count as steps).
        seed: drives env, action sampling and operator (episode ``k`` uses ``seed + k``).
        every: RSS sampling interval in steps after the warm-up.
        warmup: steps before the first RSS sample (default ``min(every, steps // 10)``, at
            least 1): allocator pools, caches and lazy imports settle first.
        policies: the per-episode cycle of action sources, ``"random"`` and/or ``"scripted"``.
        profile: the operator profile of the scripted episodes.
        env_kwargs: passed to ``gym.make``.
        progress: show a tqdm progress bar.
        report: called with one line per RSS sample (``None``: silent).
        make_env: build the env with this callable instead of ``gym.make(env_id)`` (tests).
    """
    steps = _check_positive("steps", steps)
    every = _check_positive("every", every)
    warmup = max(1, min(every, steps // 10)) if warmup is None else _check_positive("warmup", warmup)
    if warmup > steps:
        raise ValueError(f"warmup={warmup} must be <= steps={steps}; lower --warmup or raise --steps")
    if isinstance(policies, str) or not policies or any(p not in POLICIES for p in policies):
        raise ValueError(f"policies={policies!r} must be a non-empty sequence of {POLICIES}")
    if make_env is None and env_id not in gym.registry:
        raise ValueError(f"env_id={env_id!r} is not registered; see `sa-gym envs` for the ids")

    env = make_env() if make_env is not None else gym.make(env_id, **dict(env_kwargs or {}))
    operator = None
    if "scripted" in policies:
        from sa_gym.operators import make_operator

        operator = make_operator(env, profile=profile)
    env.action_space.seed(seed)
    space = env.observation_space
    res = SoakResult(env_id=env_id, steps=steps, warmup_steps=warmup,
                     steps_by_policy={p: 0 for p in dict.fromkeys(policies)})

    def note(kind: str, msg: str) -> None:
        ex = res.examples.setdefault(kind, [])
        if len(ex) < 5:
            ex.append(f"step {done}: {msg}")

    def check_obs(obs: Any) -> None:
        if not all_finite(obs):
            res.nonfinite_obs += 1
        if not space.contains(obs):
            res.out_of_space += 1
            note("out_of_space", _out_of_space_keys(space, obs))

    def start_episode() -> tuple[Any, dict]:
        nonlocal policy
        s = seed + res.episodes
        policy = policies[res.episodes % len(policies)]
        res.episodes += 1
        obs, info = env.reset(seed=s)
        if operator is not None and policy == "scripted":
            operator.reset(seed=s)
        check_obs(obs)
        if not all_finite(info):
            res.nonfinite_info += 1
        return obs, info

    from tqdm.auto import tqdm

    bar = tqdm(total=steps, disable=not progress, desc=env_id, unit="step", unit_scale=True,
               mininterval=1.0, smoothing=0.05)
    done, policy = 0, policies[0]
    next_sample = warmup
    t0 = time.perf_counter()
    try:
        obs, info = start_episode()
        while done < steps:
            where = "operator"
            try:
                action = env.action_space.sample() if policy == "random" else operator.act(obs, info)
                where = "env"
                obs, reward, terminated, truncated, info = env.step(action)
            except Exception as exc:  # noqa: BLE001 - a soak records every failure and goes on
                done += 1
                res.exceptions += 1
                note("exceptions", f"{where}: {type(exc).__name__}: {exc}")
                if done < steps:
                    obs, info = start_episode()
                continue
            done += 1
            res.steps_by_policy[policy] += 1
            check_obs(obs)
            if not (isinstance(reward, (int, float, np.integer, np.floating)) and math.isfinite(float(reward))):
                res.nonfinite_reward += 1
            if not all_finite(info):
                res.nonfinite_info += 1
            if info.get("physics_error"):
                res.physics_errors += 1
                note("physics_errors", str(info["physics_error"]))
            if done - bar.n >= 1000:
                bar.update(done - bar.n)
                bar.set_postfix(problems=res.problems, rss=f"{rss_mb():.0f}MB", refresh=False)
            if done >= next_sample:  # >=: a step that raised skips this check
                mb, anon = rss_mb(), rss_mb(anonymous=True)
                if not res.rss_samples:
                    res.rss_warmup_mb, res.anon_warmup_mb = mb, anon
                    line = f"{env_id}: {done:,} steps (warm-up done): RSS {mb:.1f} MB, anonymous {anon:.1f} MB"
                else:
                    (prev_step, prev), prev_anon = res.rss_samples[-1], res.anon_samples[-1][1]
                    line = (f"{env_id}: {done:,} steps: RSS {mb:.1f} MB ({mb - prev:+.2f} MB since {prev_step:,}), "
                            f"anonymous {anon:.1f} MB ({anon - prev_anon:+.2f} MB)")
                res.rss_samples.append((done, mb))
                res.anon_samples.append((done, anon))
                next_sample += every
                if report is not None:
                    bar.clear()
                    report(f"{line}, {done / (time.perf_counter() - t0):,.0f} steps/s, non-finite obs/reward/info "
                           f"{res.nonfinite_obs}/{res.nonfinite_reward}/{res.nonfinite_info}, out of space "
                           f"{res.out_of_space}, physics errors {res.physics_errors}, exceptions {res.exceptions}")
            if done < steps and (terminated or truncated):
                obs, info = start_episode()
    finally:
        bar.update(done - bar.n)
        bar.close()
        env.close()
    res.seconds = time.perf_counter() - t0
    res.steps_per_s = done / res.seconds if res.seconds > 0 else float("nan")
    res.rss_mb_per_100k = _slope_per_100k(res.rss_samples)
    res.anon_mb_per_100k = _slope_per_100k(res.anon_samples)
    return res


def _slope_per_100k(samples: list[tuple[int, float]]) -> float | None:
    """Least-squares slope of RSS (MB) over steps, scaled to 100k steps; None with < 2 samples."""
    if len(samples) < 2:
        return None
    x = np.array([s for s, _ in samples], dtype=float)
    y = np.array([m for _, m in samples], dtype=float)
    return float(np.polyfit(x, y, 1)[0] * 100_000)


def soak_many(
    env_ids: Sequence[str],
    json_out: str | os.PathLike | None = None,
    **kwargs: Any,
) -> list[SoakResult]:
    """:func:`soak` every id in turn; with ``json_out`` the results so far are written
    atomically after each id (an interrupted run keeps the finished ids). Every id is checked
    before the first one runs."""
    if isinstance(env_ids, str):
        raise ValueError(f"env_ids={env_ids!r} must be a sequence of ids, e.g. [{env_ids!r}]")
    unknown = [e for e in env_ids if e not in gym.registry]
    if unknown or not env_ids:
        raise ValueError(f"env_ids={list(env_ids)!r}: " + (f"{unknown} not registered" if unknown else "empty")
                         + "; see `sa-gym envs` for the ids")
    results: list[SoakResult] = []
    for env_id in env_ids:
        results.append(soak(env_id, **kwargs))
        if json_out is not None:
            write_json(results, json_out)
    return results


def write_json(results: Sequence[SoakResult], path: str | os.PathLike) -> Path:
    """The results as a JSON list (atomic write)."""
    rows = [asdict(r) | {"problems": r.problems} for r in results]
    return atomic_write(path, json.dumps(rows, indent=2, default=json_numpy) + "\n")


def format_results(results: Sequence[SoakResult]) -> str:
    """One Markdown table row per id."""
    head = ("| id | steps | episodes | steps/s | RSS MB at warm-up (anonymous) | MB per 100k (anonymous) "
            "| non-finite obs/reward/info | out of space | physics errors | exceptions |\n"
            "|---|---|---|---|---|---|---|---|---|---|")

    def mb(x, fmt):
        return "-" if x is None else format(x, fmt)

    rows = []
    for r in results:
        warm = f"{mb(r.rss_warmup_mb, '.1f')} ({mb(r.anon_warmup_mb, '.1f')})"
        slope = f"{mb(r.rss_mb_per_100k, '+.2f')} ({mb(r.anon_mb_per_100k, '+.2f')})"
        rows.append(f"| {r.env_id} | {r.steps:,} | {r.episodes:,} | {r.steps_per_s:,.0f} | {warm} | {slope} "
                    f"| {r.nonfinite_obs}/{r.nonfinite_reward}/{r.nonfinite_info} | {r.out_of_space} "
                    f"| {r.physics_errors} | {r.exceptions} |")
    return "\n".join([head, *rows])
