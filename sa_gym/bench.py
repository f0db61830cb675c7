"""Environment throughput benchmark: single-env steps/s of our ids and of reference envs,
measured in the same process, reported as ratios (never asserted: machines are shared)."""

from __future__ import annotations

import time
from dataclasses import dataclass

import gymnasium as gym

import sa_gym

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


def steps_per_second(env_id: str, seconds: float = 3.0, seed: int = 0, make_kwargs: dict | None = None) -> float:
    """Random-action steps/s of one env (resets included), after a short warm-up."""
    env = gym.make(env_id, **(make_kwargs or {}))
    env.reset(seed=seed)
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(1024)]
    for a in actions[:50]:  # warm-up
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for a in actions[:100]:
            _, _, term, trunc, _ = env.step(a)
            n += 1
            if term or trunc:
                env.reset()
    rate = n / (time.perf_counter() - t0)
    env.close()
    return rate


def _reference_available(env_id: str) -> bool:
    if env_id.startswith("PointMaze"):
        try:
            import gymnasium_robotics

            gym.register_envs(gymnasium_robotics)
        except ImportError:
            return False
    return env_id in gym.registry


def bench_envs(ids: tuple[str, ...] | None = None, seconds: float = 3.0, include_references: bool = True) -> list[BenchRow]:
    """Measure every id (default: all of ours) and the references, interleaved in one run."""
    ids = tuple(ids or sa_gym.ENV_IDS)
    rates: dict[str, float] = {}
    refs = [r for r in REFERENCES if include_references and _reference_available(r)]
    for env_id in (*refs, *ids):
        rates[env_id] = steps_per_second(env_id, seconds)
    rows = []
    for env_id in ids:
        ref = reference_for(env_id) if reference_for(env_id) in rates else None
        rows.append(BenchRow(env_id, rates[env_id], ref, rates[env_id] / rates[ref] if ref else None))
    rows += [BenchRow(r, rates[r]) for r in refs]
    return rows


def format_bench(rows: list[BenchRow]) -> str:
    from sa_gym.cli import format_table

    body = [(r.env_id, f"{r.steps_per_s:,.0f}", r.reference or "-", f"{r.ratio:.2f}x" if r.ratio else "-")
            for r in rows]
    return format_table(("env", "steps/s", "reference", "ratio"), body)
