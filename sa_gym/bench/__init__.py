"""Every throughput benchmark of the package, measured in the same process as its reference
and reported as a ratio (never asserted: machines are shared): env steps/s against gymnasium
reference envs (:mod:`~sa_gym.bench.envs`), the recorder's and the assistance wrapper's
overhead (:mod:`~sa_gym.bench.wrappers`), the learners (:mod:`~sa_gym.bench.learning`) and
online segmentation (:mod:`~sa_gym.bench.segmentation`). ``sa-gym bench`` and ``scripts/``
print them."""

from sa_gym.bench.envs import (
    REFERENCES,
    BenchRow,
    bench_envs,
    format_bench,
    paired_steps_per_second,
    reference_for,
    steps_per_second,
)
from sa_gym.bench.wrappers import PairedBench, bench_assistance, bench_recording

__all__ = [
    "REFERENCES",
    "BenchRow",
    "PairedBench",
    "bench_assistance",
    "bench_envs",
    "bench_recording",
    "format_bench",
    "paired_steps_per_second",
    "reference_for",
    "steps_per_second",
]
