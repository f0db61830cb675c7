"""Wrapper overhead benchmarks: the steps/s of an env bare and wrapped (recorder, assistance),
measured side by side in one process and reported as a ratio."""

from __future__ import annotations

from typing import Any, NamedTuple

from sa_gym.bench.envs import paired_steps_per_second

__all__ = ["PairedBench", "bench_assistance", "bench_recording"]


class PairedBench(NamedTuple):
    """Steps per second of the bare and of the wrapped environment (same process)."""

    bare_steps_per_s: float
    wrapped_steps_per_s: float

    @property
    def ratio(self) -> float:
        """wrapped / bare throughput (1.0 = no overhead)."""
        return self.wrapped_steps_per_s / self.bare_steps_per_s


def bench_recording(env_id: str, steps: int = 2000, *, seed: int = 0, repeats: int = 3, chunk: int = 100,
                    **env_kwargs: Any) -> PairedBench:
    """The recording overhead: steps/s of ``gym.make(env_id)`` bare and wrapped in a
    :class:`~sa_gym.data.DemonstrationRecorder`, driven by the same seeded random actions
    (:func:`~sa_gym.bench.paired_steps_per_second`: alternating chunks of ``chunk`` steps, so
    a change of machine load hits both alike; the best of ``repeats`` runs)."""
    from sa_gym.data.recorder import DemonstrationRecorder

    return PairedBench(*paired_steps_per_second(env_id, DemonstrationRecorder, steps, seed=seed, repeats=repeats,
                                                chunk=chunk, env_kwargs=env_kwargs))


def bench_assistance(recognizer, env_id: str = "sa_gym/IndoorTeleop-v0", steps: int = 2000, *, seed: int = 0,
                     repeats: int = 3, chunk: int = 100, env_kwargs: dict[str, Any] | None = None,
                     **wrapper_kwargs: Any) -> PairedBench:
    """Steps/s of ``gym.make(env_id)`` bare and wrapped in an
    :class:`~sa_gym.wrappers.AssistanceWrapper` (``wrapper_kwargs``, default confidence-based
    arbitration, no safety), driven by the same seeded random actions, measured as
    :func:`bench_recording` does (the target ratio is >= 0.3)."""
    from sa_gym.wrappers.assistance import AssistanceWrapper

    return PairedBench(*paired_steps_per_second(
        env_id, lambda env: AssistanceWrapper(env, recognizer, **wrapper_kwargs), steps, seed=seed,
        repeats=repeats, chunk=chunk, env_kwargs=env_kwargs))
