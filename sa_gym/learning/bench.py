"""Learning benchmark (issue 4): SOGP classifier vs SVC fit time, recognition latency, accuracy.

Library side of ``scripts/bench_learning.py``: the script only parses arguments and prints.
``make_synthetic_task_features`` makes paper-size data (Gao et al. 2016 use ~14.5k way points
of 6-D task features); swap in real demonstration features by passing any (X, y, groups).
"""

from __future__ import annotations

import time

import numpy as np

from sa_gym.learning.sogp import SOGPClassifier
from sa_gym.learning.svm import SVMBaseline

__all__ = [
    "make_synthetic_task_features",
    "split_by_trajectory",
    "bench_classifiers",
    "recognition_latency",
    "bench_clustering_and_segmentation",
    "run_learning_benchmark",
]

# Feature scales of q = (x_eta [m], y_eta [m], theta [rad], v_x, v_y, v_omega [joystick, -1..1])
_FEATURE_SCALE = np.array([3.0, 3.0, np.pi / 2, 0.6, 0.6, 0.6])


def make_synthetic_task_features(n: int = 14_500, n_clusters: int = 16, seed: int = 0,
                                 waypoints_per_trajectory: int = 100):
    """Synthetic task features: ``n`` 6-D points from ``n_clusters`` Gaussians, in trajectories.

    Each cluster has a random mean (within the feature scales above) and a random diagonal
    spread (0.15-0.4 of the scale, so neighbouring clusters overlap somewhat). Way points come
    in trajectories of ``waypoints_per_trajectory`` points, each trajectory made of 1-3
    segments of one cluster (streamed in order, like demonstrations).
    Returns X (n, 6), y (n,) cluster labels, groups (n,) trajectory ids.
    """
    rng = np.random.default_rng(seed)
    means = rng.uniform(-1.0, 1.0, (n_clusters, 6)) * _FEATURE_SCALE
    spreads = rng.uniform(0.15, 0.4, (n_clusters, 6)) * _FEATURE_SCALE
    y = np.empty(n, dtype=int)
    groups = np.empty(n, dtype=int)
    start, traj = 0, 0
    while start < n:
        length = min(waypoints_per_trajectory, n - start)
        n_seg = rng.integers(1, 4)
        cuts = np.sort(rng.choice(np.arange(1, length), size=min(n_seg - 1, length - 1),
                                  replace=False)) if length > 1 else np.array([], int)
        bounds = np.r_[0, cuts, length]
        for a, b in zip(bounds[:-1], bounds[1:]):
            y[start + a : start + b] = rng.integers(n_clusters)
        groups[start : start + length] = traj
        start += length
        traj += 1
    X = means[y] + spreads[y] * rng.standard_normal((n, 6))
    return X, y, groups


def split_by_trajectory(groups, test_fraction: float = 0.25, seed: int = 0):
    """Boolean train mask: a random ``test_fraction`` of the trajectories is held out."""
    rng = np.random.default_rng(seed)
    ids = np.unique(groups)
    n_test = max(1, int(round(test_fraction * ids.size)))
    test_ids = rng.choice(ids, size=n_test, replace=False)
    return ~np.isin(groups, test_ids)


def bench_classifiers(X_train, y_train, X_test, y_test, groups=None, seed: int = 0,
                      sogp_kwargs=None, svm_kwargs=None):
    """Fit SOGPClassifier and SVMBaseline on the same data; times, sparsity and accuracy."""
    sogp = SOGPClassifier(random_state=seed, **(sogp_kwargs or {}))
    t0 = time.perf_counter()
    sogp.fit(X_train, y_train)
    sogp_total = time.perf_counter() - t0
    svm = SVMBaseline(random_state=seed, **(svm_kwargs or {}))
    svm.fit(X_train, y_train, groups=groups)
    svm_total = svm.grid_search_time_ + svm.refit_time_
    return {
        "n_train": int(len(y_train)),
        "n_test": int(len(y_test)),
        "n_classes": int(np.unique(y_train).size),
        "sogp_fit_s": sogp_total,
        "sogp_hyperparameter_s": sogp.fit_timings_["hyperparameters"],
        "sogp_stream_s": sogp.fit_timings_["sogp"],
        "sogp_capacity": sogp.capacity,
        "sogp_n_basis": sogp.n_basis_,
        "svm_grid_search_s": svm.grid_search_time_,
        "svm_refit_s": svm.refit_time_,
        "svm_total_s": svm_total,
        "svm_best_params": svm.best_params_,
        "svm_n_support": svm.n_support_,
        "ratio_sogp_over_svm_refit": sogp_total / svm.refit_time_,
        "ratio_sogp_over_svm_total": sogp_total / svm_total,
        "sogp_accuracy": float(np.mean(sogp.predict(X_test) == y_test)),
        "svm_accuracy": float(np.mean(svm.predict(X_test) == y_test)),
        "svm_accuracy_argmax_proba": float(
            np.mean(svm.classes_[svm.predict_proba(X_test).argmax(axis=1)] == y_test)
        ),
        "_models": (sogp, svm),
    }


def recognition_latency(model, X, n_candidates: int = 20, n_repeats: int = 300,
                        seed: int = 0):
    """Per-way-point recognition: ``predict_proba`` on an (n_candidates, d) batch.

    Batches are random rows of X (the candidate components' features at one way point).
    Returns median and 95th percentile in milliseconds.
    """
    rng = np.random.default_rng(seed)
    X = np.asarray(X, dtype=np.float64)
    model.predict_proba(X[:n_candidates])  # warm caches
    times = np.empty(n_repeats)
    for i in range(n_repeats):
        batch = X[rng.integers(0, len(X), n_candidates)]
        t0 = time.perf_counter()
        model.predict_proba(batch)
        times[i] = time.perf_counter() - t0
    return {"median_ms": float(np.median(times) * 1e3),
            "p95_ms": float(np.percentile(times, 95) * 1e3),
            "n_candidates": int(n_candidates)}


def bench_clustering_and_segmentation(X, y):
    """PLACEHOLDER for the other learning benchmarks, same data, same run.

    To be filled by the DP-GMM and VGP-NBC owners: DP-GMM model-selection time on X
    (target <= 60 s, issue 4) and VGP-NBC segmentation throughput. Return a dict of
    figures; ``run_learning_benchmark`` merges it into its result under "clustering".
    """
    return {}


def run_learning_benchmark(n: int = 14_500, n_clusters: int = 16, seed: int = 0,
                           test_fraction: float = 0.25, data=None, latency_repeats: int = 300):
    """The whole benchmark on one dataset: ``data=(X, y, groups)`` or synthetic data."""
    if data is None:
        data = make_synthetic_task_features(n, n_clusters, seed)
    X, y, groups = data
    train = split_by_trajectory(groups, test_fraction, seed)
    result = bench_classifiers(X[train], y[train], X[~train], y[~train],
                               groups=groups[train], seed=seed)
    sogp, svm = result.pop("_models")
    result["latency_sogp"] = recognition_latency(sogp, X[~train], n_repeats=latency_repeats,
                                                 seed=seed)
    result["latency_svm"] = recognition_latency(svm, X[~train], n_repeats=latency_repeats,
                                                seed=seed)
    result["clustering"] = bench_clustering_and_segmentation(X, y)
    return result
