"""Throughput of online segmentation (VGPNBC) on a 4-D input / 4-D output stream and on
recorded expert excavator demonstrations (target: >= 1000 samples/s, i.e. >= 100x
real time at 10 Hz). ``scripts/bench_learning.py`` prints the same figures after the
recognition benchmark. Run: ``python scripts/bench_segmentation.py``.
"""

from __future__ import annotations

from sa_gym.bench.segmentation import throughput_report

if __name__ == "__main__":
    print("\n".join(throughput_report()[1]))
