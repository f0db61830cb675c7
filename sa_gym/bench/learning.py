"""Learning benchmark: SOGP classifier vs SVC fit time, recognition latency, accuracy,
DP-GMM model-selection time.

Library side of ``scripts/bench_learning.py`` (the script only parses arguments and prints);
the learners themselves (``sa_gym.learning``) need neither gymnasium nor MuJoCo, this module
records demonstrations and may.
:func:`run_paper_benchmark` runs on the REAL office features of the paper's collection
(``collect_paper_dataset``: 11,032 way points with our operators; Gao et al. 2016 had 14,471),
with DP-GMM cluster labels as classes and per-way-point recognition over all 23 candidates;
:func:`run_learning_benchmark` on synthetic paper-size data (``make_synthetic_task_features``)
or any (X, y, groups).
"""

from __future__ import annotations

import math
import time

import numpy as np

from sa_gym.learning.dpgmm import MotionClusterer
from sa_gym.learning.sogp import SOGPClassifier
from sa_gym.learning.svm import SVMBaseline

__all__ = [
    "bench_model_selection",
    "make_synthetic_task_features",
    "split_by_trajectory",
    "bench_classifiers",
    "recognition_latency",
    "bench_clustering_and_segmentation",
    "bench_vgpnbc_stream",
    "make_segmentation_stream",
    "paper_office_features",
    "recognizer_latency",
    "run_learning_benchmark",
    "run_paper_benchmark",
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


def bench_clustering_and_segmentation(X, y=None, seed: int = 0, **clusterer_kwargs):
    """DP-GMM model selection on X, timed (target: <= 60 s at paper size).

    One ``MotionClusterer(random_state=seed, n_jobs=2, **clusterer_kwargs).fit(X)`` over its
    default (truncation, restart) grid, as :func:`sa_gym.learning.dpgmm.bench_model_selection`.
    ``y`` is unused (kept for the shared signature; the VGP-NBC segmentation throughput can be
    added here). Returns the figures and, under ``"_labels"``, the cluster labels.
    """

    kwargs = {"random_state": seed, "n_jobs": 2, **clusterer_kwargs}
    t0 = time.perf_counter()
    clu = MotionClusterer(**kwargs).fit(X)
    seconds = time.perf_counter() - t0
    return {
        "dpgmm_model_selection_s": seconds,
        "dpgmm_target_s": 60.0,
        "dpgmm_n_points": int(len(X)),
        "dpgmm_n_fits": int(clu.selection_["elbo"].size),
        "dpgmm_truncations": sorted({int(k) for k in clu.selection_["truncation"]}),
        "dpgmm_n_clusters": int(clu.n_clusters_),
        "dpgmm_n_jobs": int(kwargs["n_jobs"] or 1),
        "_labels": clu.labels_,
    }


def make_segmentation_stream(n: int = 2000, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Smooth 4-D input path; four regimes A, B, C, A of 4-D observations plus noise (the
    excavator paper's shapes: 4-D pose in, 4-D observation out)."""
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


def bench_vgpnbc_stream(n_samples: int = 2000, max_dictionary: int = 30, seed: int = 0, repeats: int = 3):
    """VGP-NBC throughput (target: >= 1000 samples/s = 100x real time at 10 Hz) on
    :func:`make_segmentation_stream`: ``partial_fit`` one row at a time (the online use) and
    one ``fit`` call; the best of ``repeats``."""
    from sklearn.gaussian_process.kernels import RBF

    from sa_gym.learning.vgp_nbc import VGPNBC

    X, Y = make_segmentation_stream(n_samples, seed)

    def model():
        return VGPNBC(kernel=RBF(1.0), noise=0.01, max_dictionary=max_dictionary)

    best_online = best_batch = np.inf
    mb = None
    for _ in range(repeats):
        m = model()
        t0 = time.perf_counter()
        for i in range(len(X)):
            m.partial_fit(X[i: i + 1], Y[i: i + 1])
        best_online = min(best_online, time.perf_counter() - t0)
        t0 = time.perf_counter()
        mb = model().fit(X, Y)
        best_batch = min(best_batch, time.perf_counter() - t0)
    return {"samples": int(len(X)), "online_samples_per_s": len(X) / best_online,
            "batch_samples_per_s": len(X) / best_batch, "target_samples_per_s": 1000.0,
            "n_models": int(mb.n_models_), "n_change_points": int(len(mb.change_points_))}


def recognizer_latency(recognizer, candidate_features, n_repeats: int = 300, seed: int = 0):
    """Per-way-point recognition over ALL candidates: ``TaskRecognizer.recognize(points (M, 2),
    u (3,))`` (features, classification, score, entropy) at random way points of
    ``candidate_features`` (N, M, 6). Median and 95th percentile in milliseconds."""
    rng = np.random.default_rng(seed)
    F = np.asarray(candidate_features, dtype=np.float64)
    recognizer.recognize(F[0, :, :2], F[0, 0, 3:])  # warm caches
    times = np.empty(n_repeats)
    for i, row in enumerate(rng.integers(0, len(F), n_repeats)):
        pts, u = F[row, :, :2], F[row, 0, 3:]
        t0 = time.perf_counter()
        recognizer.recognize(pts, u)
        times[i] = time.perf_counter() - t0
    return {"median_ms": float(np.median(times) * 1e3),
            "p95_ms": float(np.percentile(times, 95) * 1e3),
            "n_candidates": int(F.shape[1]), "target_median_ms": 2.0}


def paper_office_features(dataset=None, seed: int = 0, progress: bool = False):
    """Office task features of the paper's collection: ``(X (n, 6) ground-truth-target
    features, F (n, M, 6) features of all M candidates, groups (n,) trajectory ids)``.
    ``dataset``: a DemoDataset (default: ``collect_paper_dataset(seed)``, 12 expert
    trajectories per task type, about 10 s)."""
    from sa_gym.features import task_features

    if dataset is None:
        from sa_gym.data.collect import collect_paper_dataset

        dataset = collect_paper_dataset(seed=seed, progress=progress)
    office = dataset.filter(scenario="office")
    gt = task_features(office, "ground_truth")
    cand = task_features(office, "candidates")
    return gt.X, cand.X, gt.episode


def run_paper_benchmark(dataset=None, seed: int = 0, test_fraction: float = 0.25,
                        latency_repeats: int = 300, progress: bool = False):
    """The benchmark on REAL paper-size features (office demonstrations of
    ``collect_paper_dataset``), one run, one dataset: DP-GMM model selection time (its labels
    are the classes), SOGP vs SVC fit time on the training trajectories, and per-way-point
    recognition over all candidates with :class:`~sa_gym.assist.TaskRecognizer` for both."""
    from sklearn.frozen import FrozenEstimator

    from sa_gym.assist import TaskRecognizer

    X, F, groups = paper_office_features(dataset, seed, progress)
    clustering = bench_clustering_and_segmentation(X, seed=seed)
    y = clustering.pop("_labels")
    train = split_by_trajectory(groups, test_fraction, seed)
    result = bench_classifiers(X[train], y[train], X[~train], y[~train], groups=groups[train],
                               seed=seed, sogp_kwargs={"shuffle": True})
    models = result.pop("_models")
    result["data"] = "paper office demonstrations (collect_paper_dataset)"
    result["n_points"] = int(len(X))
    result["n_points_paper"] = 14_471
    for name, model in zip(("sogp", "svm"), models):
        rec = TaskRecognizer(classifier=FrozenEstimator(model)).fit(X[train], cluster_labels=y[train])
        result[f"latency_{name}"] = recognizer_latency(rec, F[~train], latency_repeats, seed)
        result[f"predict_proba_latency_{name}"] = recognition_latency(
            model, X[~train], n_candidates=F.shape[1], n_repeats=latency_repeats, seed=seed)
    result["clustering"] = clustering
    return result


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
    clustering = bench_clustering_and_segmentation(X, y, seed=seed)
    clustering.pop("_labels")
    result["clustering"] = clustering
    return result


def bench_model_selection(X, repeats: int = 1, **kwargs) -> float:
    """Seconds for one full DP-GMM model selection ``MotionClusterer(**kwargs).fit(X)`` (best
    of ``repeats``), for ``scripts/bench_learning.py``. Defaults: the default grid,
    ``n_jobs=2``, ``random_state=0``."""
    kwargs.setdefault("random_state", 0)
    kwargs.setdefault("n_jobs", 2)
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        MotionClusterer(**kwargs).fit(X)
        best = min(best, time.perf_counter() - t0)
    return best
