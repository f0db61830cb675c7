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

Each figure also gives its *ceiling* (:attr:`RatioRow.ceiling`), run in the same alternations
against the same reference: for an env figure the MuJoCo calls of an env-step alone on one
thread (:class:`_FloorRunner`), for an assistance figure the bare env plus the one batched
recognition call per step (:class:`_RecognitionFloor`). It is the ratio an implementation with
no Python around those calls would reach, so it tells a target that faster Python can reach
from one it cannot. The native env figures also give the ceiling on the native env's threads
(:attr:`RatioRow.ceiling_threads`, :class:`_BatchFloorRunner`): the MuJoCo calls of its
env-steps made as it makes them, in one ``mujoco.batch.Batch`` call per substep and indoors one
``Batch.ray`` call for the laser of all envs, with nothing between them.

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
from sa_gym.envs._params import real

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
    #: the ratio the subject would reach with no Python around its numerical core (an env-step's
    #: MuJoCo calls on one thread, :class:`_FloorRunner`; for assistance the bare env plus the
    #: batched recognition call, :class:`_RecognitionFloor`), alternated with the contenders;
    #: ``None`` where no floor applies
    ceiling: float | None = None
    #: the same on the native env's threads (:class:`_BatchFloorRunner`): its MuJoCo calls as it
    #: makes them, nothing between them (for PPO: PPO on those calls alone,
    #: :class:`~sa_gym.training.vec.FloorVecEnv`); ``None`` for figures that do not run a native env
    ceiling_threads: float | None = None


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
        """Chunks of 5 steps (at least one) until ``seconds`` have passed."""
        step, steps, t0 = self._step, 0, time.perf_counter()
        while True:
            for _ in range(5):
                step()
                self.k += 1
            steps += 5 * self.n
            elapsed = time.perf_counter() - t0
            if elapsed >= seconds:
                return steps, elapsed

    def _step(self) -> None:
        out = self.env.step(self.actions[self.k % 64])
        if not self.vector and (out[2] or out[3]):
            self.env.reset()

    def close(self) -> None:
        self.env.close()


def _native(env_id: str, n: int, threads: int | None = None) -> _Runner:
    return _Runner(gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", num_threads=threads),
                   vector=True)


def _sync(env_id: str, n: int) -> _Runner:
    return _Runner(gym.make_vec(env_id, num_envs=n, vectorization_mode="sync"), vector=True)


def _single(env_id: str) -> _Runner:
    return _Runner(gym.make(env_id), vector=False)


class _FloorRunner:
    """The MuJoCo calls of an env-step and nothing else, run like :class:`_Runner`: for the
    indoor env its substeps (``mj_step`` with the command of a random action, held in the world
    frame) and one ``mj_multiRay`` of the laser; for the excavator its substeps (one
    ``mj_step(m, d, n_sub)`` with random levers). Every 50 env-steps the start state is
    restored, so the robot stays in free motion near its start, as the measured envs mostly are."""

    RESTORE_EVERY = 50

    def __init__(self, env_id: str, seed: int = 0):
        env = gym.make(env_id).unwrapped
        env.reset(seed=seed)
        self.env = env
        m, d = env.model, env.data
        rng = np.random.default_rng(seed)
        self._ctrl = rng.uniform(-1.0, 1.0, (64, m.nu))
        self._start = (d.qpos.copy(), d.qvel.copy(), d.act.copy(), float(d.time))
        self.k, self.n = 0, 1  # env-steps so far; env-steps per step
        if hasattr(env, "_laser_z"):  # the indoor env: substeps one by one, then the laser
            self._ctrl[:, :2] *= env.max_linear_speed
            self._ctrl[:, 2:] *= env.max_angular_speed
            beams = len(env.beam_angles)
            env._ray_vec[:, 0], env._ray_vec[:, 1] = env._beam_cos, env._beam_sin
            pnt = np.array([d.qpos[env._qadr[0]], d.qpos[env._qadr[1]], env._laser_z])
            n_sub, args = env.n_substeps, (env._ray_flat, env._geomgroup, 1, env._robot_body, env._ray_geom,
                                            env._ray_dist, None, beams, env.laser_range)

            def once() -> None:
                for _ in range(n_sub):
                    mujoco.mj_step(m, d)
                mujoco.mj_multiRay(m, d, pnt, *args)
        else:  # the excavator: its substeps in one call
            n_sub = env._n_sub

            def once() -> None:
                mujoco.mj_step(m, d, n_sub)
        self._once = once
        self.run(0.05)  # warm-up

    run = _Runner.run
    close = _Runner.close

    def _step(self) -> None:
        d = self.env.data
        if self.k % self.RESTORE_EVERY == 0:
            qpos, qvel, act, t = self._start
            d.qpos[:], d.qvel[:], d.act[:], d.time = qpos, qvel, act, t
        d.ctrl[:] = self._ctrl[self.k % 64]
        self._once()


class _BatchFloorRunner:
    """The MuJoCo calls of ``n`` env-steps as the native vector env makes them, on its
    ``threads`` threads, with nothing between them: the substeps of every env in one
    ``mujoco.batch.Batch`` call each (the excavator: one call of all its substeps), with the
    commands of random actions held in the world frame, and indoors the laser of every env in one
    call of the env's ray batch. Every 50 env-steps the start states are restored,
    as in :class:`_FloorRunner`."""

    RESTORE_EVERY = 50

    def __init__(self, env_id: str, n: int, threads: int | None = None, seed: int = 0):
        self.env = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", num_threads=threads)
        self.env.reset(seed=seed)
        vec = self.env.unwrapped  # its batch holds the reset states
        first, b = vec._env_list[0], vec._batch
        self._start = b.state.copy()
        self._ctrl = np.random.default_rng(seed).uniform(-1.0, 1.0, (64, n, first.model.nu))
        self.k, self.n, self._vec = 0, n, vec
        if hasattr(first, "_laser_z"):  # indoors: the substeps one by one, then the laser
            self._ctrl[..., :2] *= first.max_linear_speed
            self._ctrl[..., 2:] *= first.max_angular_speed
            n_sub, beams = first.n_substeps, len(first.beam_angles)
            vecs = np.zeros((beams, 3))
            vecs[:, 0], vecs[:, 1] = first._beam_cos, first._beam_sin
            qadr = first._qadr_t
            pnts = np.array([[[env.data.qpos[qadr[0]], env.data.qpos[qadr[1]], env._laser_z]]
                             for env in vec._env_list])
            rb, group, body = vec._ray_batch, first._geomgroup, first._robot_body
            self.ranges = np.full((n, beams), np.nan)  # the last cast, (n, beams)

            def once() -> None:
                for _ in range(n_sub):
                    b.step()
                self.ranges = rb.ray(pnts, vecs, geomgroup=group, flg_static=True, bodyexclude=body)[0]
        else:  # the excavator: its substeps in one call
            n_sub = first._n_sub

            def once() -> None:
                b.step(nstep=n_sub)
        self._once = once
        self.run(0.05)  # warm-up

    run = _Runner.run
    close = _Runner.close

    def step(self) -> None:
        """One step of the calls, counted (as ``run`` counts them)."""
        self._step()
        self.k += 1

    def _step(self) -> None:
        vec = self._vec
        if self.k % self.RESTORE_EVERY == 0:
            vec._batch.state[:] = self._start
        vec._b_ctrl[:] = self._ctrl[self.k % 64]
        self._once()


def alternate(runners: dict[str, _Runner], seconds: float, rounds: int) -> list[dict[str, float]]:
    """Rates (env-steps/s) of each runner per alternation: every round runs each for ``seconds``."""
    if rounds < 3:
        raise ValueError(f"rounds={rounds!r}: medians need at least 3 alternations")
    real("seconds", seconds, low=0.0, low_open=True, high=3600.0, fix="seconds per runner and alternation")
    out = []
    for _ in range(rounds):
        rates = {}
        for name, r in runners.items():
            n, t = r.run(seconds)
            rates[name] = n / t
        out.append(rates)
    return out


def _row(figure: str, rates: list[dict[str, float]], subject: str, reference: str, target: float | None,
         floor: str | None = None, floor_threads: str | None = None) -> RatioRow:
    def ceiling(name: str | None) -> float | None:
        return None if name is None else statistics.median(r[name] / r[reference] for r in rates)

    return RatioRow(figure, statistics.median(r[subject] for r in rates),
                    statistics.median(r[reference] for r in rates),
                    statistics.median(r[subject] / r[reference] for r in rates), target, len(rates), ceiling(floor),
                    ceiling(floor_threads))


def bench_vector(num_envs: int = 16, seconds: float = 0.5, rounds: int = 3, threads: int | None = None,
                 progress: Callable[[str], None] | None = None) -> list[RatioRow]:
    """The env figures (see the module docstring); PointMaze rows only with the
    ``bench`` extra (gymnasium-robotics) installed."""
    say = progress or (lambda _msg: None)
    rows = []
    maze = _reference_available(POINTMAZE)
    say("indoor: native vs sync vector env" + (" vs PointMaze" if maze else ""))
    runners = {"native": _native(INDOOR, num_envs, threads), "sync": _sync(INDOOR, num_envs),
               "single": _single(INDOOR), "floor": _FloorRunner(INDOOR),
               "floor_threads": _BatchFloorRunner(INDOOR, num_envs, threads)}
    if maze:
        runners["maze"] = _single(POINTMAZE)
    rates = alternate(runners, seconds, rounds)
    rows.append(_row(f"native IndoorTeleop N={num_envs} / SyncVectorEnv of {num_envs}", rates, "native", "sync", 4.0,
                     "floor", "floor_threads"))
    if maze:
        rows.append(_row(f"native IndoorTeleop N={num_envs} / one {POINTMAZE}", rates, "native", "maze", 1.0,
                         "floor", "floor_threads"))
        rows.append(_row(f"single IndoorTeleop / one {POINTMAZE}", rates, "single", "maze", 0.5, "floor"))
    for r in runners.values():
        r.close()
    say("excavator: native vs sync vector env")
    runners = {"native": _native(EXCAVATOR, num_envs, threads), "sync": _sync(EXCAVATOR, num_envs),
               "floor": _FloorRunner(EXCAVATOR), "floor_threads": _BatchFloorRunner(EXCAVATOR, num_envs, threads)}
    rates = alternate(runners, seconds, rounds)
    rows.append(_row(f"native excavator N={num_envs} / SyncVectorEnv of {num_envs}", rates, "native", "sync", 3.0,
                     "floor", "floor_threads"))
    for r in runners.values():
        r.close()
    return rows


def bench_vector_assistance(recognizer, num_envs: int = 16, seconds: float = 0.5, rounds: int = 3,
                            threads: int | None = None, **kwargs) -> RatioRow:
    """Batched assisted / bare native ``IndoorTeleop`` (env-steps/s, target >= 0.5x):
    :class:`~sa_gym.wrappers.vector_assistance.VectorAssistance` with ``recognizer`` (and the
    wrapper ``kwargs``) over one native env, the bare native env beside it."""
    from sa_gym.wrappers.vector_assistance import VectorAssistance

    def native():
        return gym.make_vec(INDOOR, num_envs=num_envs, vectorization_mode="vector_entry_point", num_threads=threads)

    assisted = VectorAssistance(native(), recognizer, **kwargs)
    runners = {"assisted": _Runner(assisted, vector=True), "bare": _Runner(native(), vector=True),
               "floor": _RecognitionFloor(native(), recognizer, kwargs.get("recognize_every", 1),
                                          kwargs.get("max_candidates"))}
    rates = alternate(runners, seconds, rounds)
    for r in runners.values():
        r.close()
    label = ", ".join(f"{k}={v}" for k, v in kwargs.items())
    return _row(f"VectorAssistance / bare native IndoorTeleop N={num_envs}" + (f" ({label})" if label else ""),
                rates, "assisted", "bare", 0.5, "floor")


class _RecognitionFloor(_Runner):
    """The bare native env plus the one batched recognition call of every recognising step
    (:meth:`~sa_gym.assist.TaskRecognizer.recognize_batch` on all envs' candidates, the
    ``max_candidates`` nearest if given, every ``recognize_every`` steps) and nothing else of
    the wrapper: the most :class:`~sa_gym.wrappers.vector_assistance.VectorAssistance` could
    give with the classifier as it is (its kernel and matrix products)."""

    def __init__(self, env, recognizer, recognize_every: int = 1, max_candidates: int | None = None):
        self.recognizer, self.every, self.max_candidates = recognizer, int(recognize_every), max_candidates
        self._info = None
        super().__init__(env, vector=True)

    def _step(self) -> None:
        u = self.actions[self.k % 64]
        if self._info is not None and self.k % self.every == 0:
            cand = self._info["candidates"]
            pts = cand["points"]
            if self.max_candidates is not None and pts.shape[1] > self.max_candidates:
                near = np.argsort(cand["distances"], axis=1, kind="stable")[:, : self.max_candidates]
                pts = np.take_along_axis(pts, near[..., None], axis=1)
            self.recognizer.recognize_batch(pts, np.asarray(u, dtype=np.float64))
        self._info = self.env.step(u)[4]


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


def physics_floor(env_id: str = INDOOR, seconds: float = 0.2, seed: int = 0, num_envs: int | None = None,
                  threads: int | None = None) -> float:
    """Microseconds per env-step of the MuJoCo work alone (the substeps and, indoors, one
    ``mj_multiRay`` of the laser), no observation, task, reward or info: on one thread
    (:class:`_FloorRunner`), or with ``num_envs`` as the native vector env of that size makes
    the calls on ``threads`` threads (:class:`_BatchFloorRunner`; ``None``: one per core). The
    best of three runs of ``seconds``."""
    runner = _FloorRunner(env_id, seed) if num_envs is None else _BatchFloorRunner(env_id, num_envs, threads, seed)
    try:
        return min(t / n for n, t in (runner.run(seconds) for _ in range(3))) * 1e6
    finally:
        runner.close()


def format_ratios(rows: list[RatioRow]) -> str:
    def rate(x: float) -> str:
        return f"{x:,.0f}" if x >= 100 else f"{x:.3g}"

    def reach(r: RatioRow, ceiling: float | None) -> str:
        if ceiling is None:
            return "-"
        verdict = "" if r.target is None else (" (not ruled out)" if ceiling >= r.target else " (out of reach)")
        return f"{ceiling:.2f}x{verdict}"

    body = [(r.figure, rate(r.subject_rate), rate(r.reference_rate), f"{r.ratio:.2f}x",
             f">= {r.target:g}x" if r.target is not None else "-",
             "met" if r.target is not None and r.ratio >= r.target else ("missed" if r.target is not None else "-"),
             reach(r, r.ceiling), reach(r, r.ceiling_threads))
            for r in rows]
    return format_table(("figure", "subject/s", "reference/s", "ratio (median)", "target", "",
                         "ceiling (1 thread)", "ceiling (its threads)"), body)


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
