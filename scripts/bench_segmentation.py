"""Throughput of online segmentation (VGPNBC) on a 4-D input / 4-D output stream.

Prints samples per second for ``partial_fit`` one row at a time (the online use) and for
one ``fit`` call. Target (issue 7): >= 1000 samples/s, i.e. >= 100x real time at 10 Hz.
Run: ``python scripts/bench_segmentation.py``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from sklearn.gaussian_process.kernels import RBF

from sa_gym.learning.vgp_nbc import VGPNBC


@dataclass
class Args:
    n_samples: int = 2000
    """stream length (4 regimes, the first repeated at the end)"""
    max_dictionary: int = 30
    """KRLS dictionary cap per model"""
    seed: int = 0
    """stream seed"""
    repeats: int = 3
    """timing repeats (the best is reported)"""


def make_stream(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Smooth 4-D input path; four regimes A, B, C, A of 4-D observations plus noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(n)
    w = rng.uniform(0.02, 0.08, 4)
    X = 0.9 * np.sin(w * t[:, None] + rng.uniform(0, 2 * np.pi, 4))
    regime = np.minimum(4 * t // n, 3) % 3
    x0, x1, x2, x3 = X.T
    maps = [
        np.c_[x0**2, x1 - x2, np.sin(2 * x3), 0.5 * x0 * x1],
        np.c_[x0**2 + 0.6, x1 - x2 - 0.5, np.sin(2 * x3) + 0.4, 0.5 * x0 * x1 + 0.5],
        np.c_[-x0, x2**2, np.cos(2 * x1), x3 - 0.3],
    ]
    Y = np.choose(regime[:, None], maps) + 0.1 * rng.normal(size=(n, 4))
    return X, Y


def bench(args: Args) -> dict:
    X, Y = make_stream(args.n_samples, args.seed)

    def model():
        return VGPNBC(kernel=RBF(1.0), noise=0.01, max_dictionary=args.max_dictionary)

    best_online = best_batch = np.inf
    for _ in range(args.repeats):
        m = model()
        t0 = time.perf_counter()
        for i in range(len(X)):
            m.partial_fit(X[i : i + 1], Y[i : i + 1])
        best_online = min(best_online, time.perf_counter() - t0)
        t0 = time.perf_counter()
        mb = model().fit(X, Y)
        best_batch = min(best_batch, time.perf_counter() - t0)
    return {
        "samples": len(X),
        "online_samples_per_s": len(X) / best_online,
        "batch_samples_per_s": len(X) / best_batch,
        "n_models": mb.n_models_,
        "n_change_points": len(mb.change_points_),
    }


def main(args: Args | None = None) -> dict:
    res = bench(args or Args())
    print(
        f"VGPNBC 4-D in / 4-D out, {res['samples']} samples: "
        f"{res['online_samples_per_s']:.0f} samples/s (partial_fit one row at a time), "
        f"{res['batch_samples_per_s']:.0f} samples/s (one fit call); "
        f"{res['n_models']} models, {res['n_change_points']} change points"
    )
    return res



def bench_excavator_demos(n_episodes: int = 2, seed: int = 1) -> dict:
    """VGPNBC throughput on recorded expert excavator demonstrations, per feature map
    (the settings of ``sa_gym.evaluation.segmentation.DEFAULT_SEGMENTERS``)."""
    from sa_gym.evaluation.segmentation import DEFAULT_SEGMENTERS, collect_expert_demos, segment_demos

    ds = collect_expert_demos("two_cycles_50s", n_episodes, seed)
    out = {}
    for fmap, cfg in DEFAULT_SEGMENTERS.items():
        t0 = time.perf_counter()
        seg, fs, _ = segment_demos(ds, cfg)
        dt = time.perf_counter() - t0
        out[fmap] = {"samples": int(fs.X.shape[0]), "samples_per_s": fs.X.shape[0] / dt, "n_models": seg.n_models_}
        print(f"VGPNBC on expert excavator demos ({fmap} map): {fs.X.shape[0]} samples, "
              f"{out[fmap]['samples_per_s']:.0f} samples/s (target >= 1000), {seg.n_models_} models")
    return out


if __name__ == "__main__":
    main()
    bench_excavator_demos()
