"""Online segmentation throughput (VGP-NBC, target >= 1000 samples/s, i.e. >= 100x real time
at 10 Hz): on recorded expert excavator demonstrations per feature map, and the report lines
the benchmark scripts print."""

from __future__ import annotations

import time
from typing import Any

from sa_gym.assist.segmentation import DEFAULT_SEGMENTERS, make_segmenter, stream_demonstrations
from sa_gym.data.collect import collect_excavator_demos
from sa_gym.features import excavator_feature_set

__all__ = ["segmentation_throughput", "throughput_report"]


def segmentation_throughput(n_episodes: int = 2, seed: int = 1, variant: str = "two_cycles_50s") -> dict[str, Any]:
    """VGP-NBC samples/s on recorded expert demonstrations, per feature map of
    :data:`DEFAULT_SEGMENTERS` (features excluded from the timing: only the online pass)."""
    ds = collect_excavator_demos(variant, n_episodes, seed)
    out = {}
    for fmap, cfg in DEFAULT_SEGMENTERS.items():
        fs = excavator_feature_set(ds, **cfg["features"])
        seg = make_segmenter(cfg)
        t0 = time.perf_counter()
        stream_demonstrations(seg, fs)
        dt = time.perf_counter() - t0
        out[fmap] = {"samples": int(fs.X.shape[0]), "samples_per_s": float(fs.X.shape[0] / dt),
                     "n_models": int(seg.n_models_)}
    return out


def throughput_report(seed: int = 0) -> tuple[dict[str, Any], list[str]]:
    """Both VGP-NBC throughput benchmarks (:func:`~sa_gym.bench.bench_vgpnbc_stream` and
    :func:`segmentation_throughput`) and their report lines, for the benchmark scripts."""
    from sa_gym.bench.learning import bench_vgpnbc_stream

    v = bench_vgpnbc_stream(seed=seed)
    lines = [f"VGP-NBC stream ({v['samples']} samples, 4-D in / 4-D out): {v['online_samples_per_s']:.0f} samples/s "
             f"online (partial_fit per row), {v['batch_samples_per_s']:.0f} samples/s batch; {v['n_models']} models, "
             f"{v['n_change_points']} change points (target >= 1000 samples/s)"]
    demos = segmentation_throughput()
    lines += [f"VGP-NBC on expert excavator demos ({fmap} map): {d['samples']} samples, "
              f"{d['samples_per_s']:.0f} samples/s (target >= 1000), {d['n_models']} models" for fmap, d in demos.items()]
    return {"stream": v, "demos": demos}, lines
