"""Throughput of online segmentation (VGPNBC) on a 4-D input / 4-D output stream and on
recorded expert excavator demonstrations (issue 7 target: >= 1000 samples/s, i.e. >= 100x
real time at 10 Hz). ``scripts/bench_learning.py`` prints the same figures after the
recognition benchmark. Run: ``python scripts/bench_segmentation.py``.
"""

from __future__ import annotations

from sa_gym.evaluation.segmentation import segmentation_throughput
from sa_gym.learning.bench import bench_vgpnbc_stream


def report() -> dict:
    res = bench_vgpnbc_stream()
    print(f"VGPNBC 4-D in / 4-D out, {res['samples']} samples: {res['online_samples_per_s']:.0f} samples/s "
          f"(partial_fit one row at a time), {res['batch_samples_per_s']:.0f} samples/s (one fit call); "
          f"{res['n_models']} models, {res['n_change_points']} change points (target >= 1000 samples/s)")
    demos = segmentation_throughput()
    for fmap, r in demos.items():
        print(f"VGPNBC on expert excavator demos ({fmap} map): {r['samples']} samples, "
              f"{r['samples_per_s']:.0f} samples/s (target >= 1000), {r['n_models']} models")
    return {"stream": res, "demos": demos}


if __name__ == "__main__":
    report()
