"""Throughput of the native vector envs, as ratios measured in the same run.

Every figure alternates its contenders in short chunks (``rounds`` >= 3 alternations); a
ratio is computed within each alternation, under the same machine load, and the median over
the alternations is reported (never asserted: machines are shared). Figures
(:func:`bench_vector`):

* native ``IndoorTeleop`` N=16 vs gymnasium's ``SyncVectorEnv`` of 16 ``gym.make`` envs
  (env-steps/s; target >= 4x) and vs one ``PointMaze_UMaze-v3`` (target >= 1x);
* native excavator N=16 vs ``SyncVectorEnv`` of 16 (target >= 3x);
* one ``IndoorTeleop`` vs one ``PointMaze_UMaze-v3`` (target >= 0.5x);
* batched assisted / bare native ``IndoorTeleop`` N=16 (:func:`bench_vector_assistance`,
  target >= 0.5x);
* scripted operators on a native vector env against one env after another
  (:func:`bench_scripted_novices`, no target: whether a study with per-env Python operators
  gains from it).

:func:`bench_scaling` gives env-steps/s for N = 1, 4, 16, 64 and 1 or 2 threads, and
:func:`physics_floor` the machine's limit for this work: microseconds per env-step of the
physics substeps plus the laser cast alone (the MuJoCo calls, no observation, task or info).
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

import sa_gym  # noqa: F401  (registers the ids)
from sa_gym._io import format_table
from sa_gym.bench.envs import _reference_available

INDOOR = "sa_gym/IndoorTeleop-v0"
EXCAVATOR = "sa_gym/ExcavatorTruckLoading-v0"
POINTMAZE = "PointMaze_UMaze-v3"


@dataclass(frozen=True)
class RatioRow:
    """One figure: ``ratio`` = median over alternations of ``subject / reference`` rates."""

    figure: str
    subject_rate: float
    reference_rate: float
    ratio: float
    target: float | None
    rounds: int


class _Runner:
    """Steps a single env or a vector env with pre-sampled actions; ``run(seconds)`` returns
    (env-steps, elapsed seconds)."""

    def __init__(self, env, vector: bool, seed: int = 0):
        self.env, self.vector = env, vector
        env.reset(seed=seed)
        space = env.action_space
        space.seed(seed)
        self.actions = [space.sample() for _ in range(64)]
        self.n = env.num_envs if vector else 1
        self.k = 0
        self.run(0.05)  # warm-up

    def run(self, seconds: float) -> tuple[int, float]:
        env, actions, steps, t0 = self.env, self.actions, 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            for _ in range(5):
                out = env.step(actions[self.k % 64])
                self.k += 1
                steps += self.n
                if not self.vector and (out[2] or out[3]):
                    env.reset()
        return steps, time.perf_counter() - t0

    def close(self) -> None:
        self.env.close()


def _native(env_id: str, n: int, threads: int | None = None) -> _Runner:
    return _Runner(gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", num_threads=threads),
                   vector=True)


def _sync(env_id: str, n: int) -> _Runner:
    return _Runner(gym.make_vec(env_id, num_envs=n, vectorization_mode="sync"), vector=True)


def _single(env_id: str) -> _Runner:
    return _Runner(gym.make(env_id), vector=False)


def alternate(runners: dict[str, _Runner], seconds: float, rounds: int) -> list[dict[str, float]]:
    """Rates (env-steps/s) of each runner per alternation: every round runs each for ``seconds``."""
    if rounds < 3:
        raise ValueError(f"rounds={rounds!r}: medians need at least 3 alternations")
    out = []
    for _ in range(rounds):
        rates = {}
        for name, r in runners.items():
            n, t = r.run(seconds)
            rates[name] = n / t
        out.append(rates)
    return out


def _row(figure: str, rates: list[dict[str, float]], subject: str, reference: str, target: float | None) -> RatioRow:
    return RatioRow(figure, statistics.median(r[subject] for r in rates),
                    statistics.median(r[reference] for r in rates),
                    statistics.median(r[subject] / r[reference] for r in rates), target, len(rates))


def bench_vector(num_envs: int = 16, seconds: float = 0.5, rounds: int = 3, threads: int | None = None,
                 progress: Callable[[str], None] | None = None) -> list[RatioRow]:
    """The issue's env figures (see the module docstring); PointMaze rows only with the
    ``bench`` extra (gymnasium-robotics) installed."""
    say = progress or (lambda _msg: None)
    rows = []
    maze = _reference_available(POINTMAZE)
    say("indoor: native vs sync vector env" + (" vs PointMaze" if maze else ""))
    runners = {"native": _native(INDOOR, num_envs, threads), "sync": _sync(INDOOR, num_envs),
               "single": _single(INDOOR)}
    if maze:
        runners["maze"] = _single(POINTMAZE)
    rates = alternate(runners, seconds, rounds)
    rows.append(_row(f"native IndoorTeleop N={num_envs} / SyncVectorEnv of {num_envs}", rates, "native", "sync", 4.0))
    if maze:
        rows.append(_row(f"native IndoorTeleop N={num_envs} / one {POINTMAZE}", rates, "native", "maze", 1.0))
        rows.append(_row(f"single IndoorTeleop / one {POINTMAZE}", rates, "single", "maze", 0.5))
    for r in runners.values():
        r.close()
    say("excavator: native vs sync vector env")
    runners = {"native": _native(EXCAVATOR, num_envs, threads), "sync": _sync(EXCAVATOR, num_envs)}
    rates = alternate(runners, seconds, rounds)
    rows.append(_row(f"native excavator N={num_envs} / SyncVectorEnv of {num_envs}", rates, "native", "sync", 3.0))
    for r in runners.values():
        r.close()
    return rows


def bench_vector_assistance(recognizer, num_envs: int = 16, seconds: float = 0.5, rounds: int = 3,
                            threads: int | None = None, **kwargs) -> RatioRow:
    """Batched assisted / bare native ``IndoorTeleop`` (env-steps/s, target >= 0.5x):
    :class:`~sa_gym.wrappers.vector_assistance.VectorAssistance` with ``recognizer`` (and the
    wrapper ``kwargs``) over one native env, the bare native env beside it."""
    from sa_gym.wrappers.vector_assistance import VectorAssistance

    bare = gym.make_vec(INDOOR, num_envs=num_envs, vectorization_mode="vector_entry_point", num_threads=threads)
    assisted = VectorAssistance(gym.make_vec(INDOOR, num_envs=num_envs, vectorization_mode="vector_entry_point",
                                             num_threads=threads), recognizer, **kwargs)
    runners = {"assisted": _Runner(assisted, vector=True), "bare": _Runner(bare, vector=True)}
    rates = alternate(runners, seconds, rounds)
    for r in runners.values():
        r.close()
    label = ", ".join(f"{k}={v}" for k, v in kwargs.items())
    return _row(f"VectorAssistance / bare native IndoorTeleop N={num_envs}" + (f" ({label})" if label else ""),
                rates, "assisted", "bare", 0.5)


def bench_scaling(sizes: tuple[int, ...] = (1, 4, 16, 64), threads: tuple[int, ...] = (1, 2),
                  seconds: float = 0.3, rounds: int = 3, env_id: str = INDOOR) -> list[tuple[int, int, float]]:
    """(N, threads, median env-steps/s) of the native env, each size's thread counts alternated."""
    out = []
    for n in sizes:
        runners = {t: _native(env_id, n, t) for t in threads}
        rates = alternate(runners, seconds, rounds)
        out += [(n, t, statistics.median(r[t] for r in rates)) for t in threads]
        for r in runners.values():
            r.close()
    return out


# ------------------------------------------------------------------------ scripted operators
def single_episodes(env_id: str, make_op: Callable[[Any, int], Any], seeds: Sequence[tuple[int, int]],
                    env_kwargs: Mapping[str, Any] | None = None) -> list[int]:
    """Steps of each episode ``(env_seed, op_seed)`` of ``seeds``, one after another on one
    ``gym.make`` env, driven by ``make_op(env, op_seed)`` (a scripted operator) -- the way the
    studies run them (:func:`~sa_gym.operators.base.play_episode`)."""
    from sa_gym.operators.base import play_episode

    env = gym.make(env_id, **dict(env_kwargs or {}))
    steps = []
    try:
        for env_seed, op_seed in seeds:
            op = make_op(env.unwrapped, op_seed)
            obs, info = env.reset(seed=int(env_seed))
            op.reset(seed=int(op_seed))
            steps.append(play_episode(env, op, obs, info).steps)
    finally:
        env.close()
    return steps


def vector_episodes(env_id: str, make_op: Callable[[Any, int], Any], seeds: Sequence[tuple[int, int]],
                    num_envs: int, env_kwargs: Mapping[str, Any] | None = None,
                    stats: dict[str, int] | None = None) -> list[int]:
    """:func:`single_episodes` on one native vector env of ``num_envs``: every env runs an
    episode of the queue, and an env whose episode ends is reset at once (``reset_mask``) with
    the next episode's seed; each operator gets its env's row of the observation and its info
    as a single-env dict (:func:`~sa_gym.envs._vector.info_row`). Gives the same steps as
    :func:`single_episodes`: env ``i`` is the single env, seeded alike, and a reset clears its
    step count and its pending autoreset. Once the queue is empty, an env whose episode ended
    is stepped idle until the last one ends; ``stats`` (a dict) receives ``env_steps`` (all the
    envs stepped) and ``idle_env_steps`` (those)."""
    from sa_gym.envs._vector import info_row

    n = min(int(num_envs), len(seeds))
    v = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", num_threads=1,
                     **dict(env_kwargs or {}))
    base = v.unwrapped.envs[0]
    slot, ops = list(range(n)), [make_op(base, seeds[i][1]) for i in range(n)]
    obs, infos = v.reset(seed=[int(seeds[i][0]) for i in range(n)])
    for i in range(n):
        ops[i].reset(seed=int(seeds[i][1]))
    rows = [info_row(infos, i) for i in range(n)]
    steps, active, queued, stepped = [0] * len(seeds), np.ones(n, np.bool_), n, 0
    idle = np.zeros(v.single_action_space.shape, v.single_action_space.dtype)
    try:
        while active.any():
            actions = np.stack([ops[i].act({k: o[i] for k, o in obs.items()}, rows[i]) if active[i] else idle
                                for i in range(n)])
            obs, _, terminated, truncated, infos = v.step(actions)
            stepped += n
            rows = [info_row(infos, i) if active[i] else {} for i in range(n)]
            for i in np.flatnonzero(active):
                steps[slot[i]] += 1
            for i in np.flatnonzero(active & (terminated | truncated)):
                if queued == len(seeds):
                    active[i] = False  # stepped on idle (its autoresets ignored) until the others end
                    continue
                env_seed, op_seed = seeds[queued]
                mask = np.zeros(n, np.bool_)
                mask[i] = True
                fresh, fresh_info = v.reset(seed=[int(env_seed) if j == i else None for j in range(n)],
                                            options={"reset_mask": mask})
                for k in obs:
                    obs[k][i] = fresh[k][i]
                rows[i] = info_row(fresh_info, i)
                ops[i] = make_op(base, op_seed)
                ops[i].reset(seed=int(op_seed))
                slot[i], queued = queued, queued + 1
    finally:
        v.close()
    if stats is not None:
        stats.update(env_steps=stepped, idle_env_steps=stepped - sum(steps))
    return steps


def bench_scripted_novices(num_envs: int = 16, episodes: int = 48, rounds: int = 3, seed: int = 0) -> RatioRow:
    """Unguided scripted novices as in the guidance study (excavator, 2 cycles; env and
    operator seeds drawn from ``seed``): episodes/s of
    :func:`vector_episodes` on a native vector env of ``num_envs`` against
    :func:`single_episodes`, alternated ``rounds`` times; both must give the same steps per
    episode (else ``RuntimeError``). No target: it shows whether the native env helps a study
    whose operators act per env in Python. The figure's name gives the share of the vector
    env's env-steps spent idle at the end (see :func:`vector_episodes`)."""
    from sa_gym.operators.excavator import ExcavatorNovice

    if rounds < 3:
        raise ValueError(f"rounds={rounds!r}: medians need at least 3 alternations")
    seeds = [(int(a), int(b)) for a, b in np.random.default_rng(seed).integers(0, 2**31 - 1, (int(episodes), 2))]

    def novice(env, op_seed):
        return ExcavatorNovice("novice", control_dt=env.control_dt, max_speed=env.hydraulics.max_speed, seed=op_seed)

    kw = {"n_cycles": 2}
    rates, reference, stats = [], None, {}
    for _ in range(rounds):
        rate = {}
        for name, run in (("single", lambda: single_episodes(EXCAVATOR, novice, seeds, kw)),
                          ("vector", lambda: vector_episodes(EXCAVATOR, novice, seeds, num_envs, kw, stats))):
            t0 = time.perf_counter()
            steps = run()
            rate[name] = len(seeds) / (time.perf_counter() - t0)
            if reference is None:
                reference = steps
            elif steps != reference:
                raise RuntimeError(f"{name}: steps per episode {steps[:8]}... differ from {reference[:8]}...")
        rates.append(rate)
    idle = stats["idle_env_steps"] / stats["env_steps"]
    return _row(f"scripted novices, episodes/s: native excavator N={num_envs} / one env after another "
                f"({len(seeds)} episodes; {idle:.0%} of the vector env-steps idle)", rates, "vector", "single", None)


def physics_floor(env_id: str = INDOOR, steps: int = 300, seed: int = 0) -> float:
    """Microseconds per env-step of the MuJoCo work alone: the substeps (``mj_step`` with a
    fixed command) and one ``mj_multiRay`` of the laser, on one thread, no observation, task,
    reward or info. The best of three runs."""
    env = gym.make(env_id).unwrapped
    env.reset(seed=seed)
    m, d = env.model, env.data
    d.ctrl[:] = 0.2
    pnt = np.array([d.qpos[0], d.qpos[1], env._laser_z])
    c, s = 1.0, 0.0
    env._ray_vec[:, 0] = env._beam_cos * c - env._beam_sin * s
    env._ray_vec[:, 1] = env._beam_sin * c + env._beam_cos * s
    n_sub, beams, rng = env.n_substeps, len(env.beam_angles), env.laser_range
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(steps):
            for _ in range(n_sub):
                mujoco.mj_step(m, d)
            mujoco.mj_multiRay(m, d, pnt, env._ray_flat, env._geomgroup, 1, env._robot_body, env._ray_geom,
                               env._ray_dist, None, beams, rng)
        best = min(best, (time.perf_counter() - t0) / steps * 1e6)
    env.close()
    return best


def format_ratios(rows: list[RatioRow]) -> str:
    def rate(x: float) -> str:
        return f"{x:,.0f}" if x >= 100 else f"{x:.3g}"

    body = [(r.figure, rate(r.subject_rate), rate(r.reference_rate), f"{r.ratio:.2f}x",
             f">= {r.target:g}x" if r.target is not None else "-",
             "met" if r.target is not None and r.ratio >= r.target else ("missed" if r.target is not None else "-"))
            for r in rows]
    return format_table(("figure", "subject/s", "reference/s", "ratio (median)", "target", ""), body)


def format_scaling(rows: list[tuple[int, int, float]], floor_us: float | None = None) -> str:
    body = []
    for n, t, rate in rows:
        us = 1e6 / rate
        cells = [str(n), str(t), f"{rate:,.0f}", f"{us:,.0f}"]
        if floor_us is not None:
            cells.append(f"{us / floor_us:.1f}x")
        body.append(tuple(cells))
    head = ("N", "threads", "env-steps/s", "us/env-step") + (("vs physics+laser floor",) if floor_us else ())
    return format_table(head, body)


__all__ = ["RatioRow", "alternate", "bench_scaling", "bench_scripted_novices", "bench_vector", "bench_vector_assistance",
           "format_ratios", "format_scaling", "physics_floor", "single_episodes", "vector_episodes"]
