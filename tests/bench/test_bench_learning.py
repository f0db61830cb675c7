"""The learning benchmark's library functions (data generator, split, one small run)."""

import numpy as np

from sa_gym.bench.learning import (
    bench_model_selection,
    bench_vgpnbc_stream,
    make_segmentation_stream,
    make_synthetic_task_features,
    run_learning_benchmark,
    split_by_trajectory,
)


def test_synthetic_features_are_seeded_and_grouped():
    X, y, g = make_synthetic_task_features(1000, 5, seed=3, waypoints_per_trajectory=50)
    X2, y2, g2 = make_synthetic_task_features(1000, 5, seed=3, waypoints_per_trajectory=50)
    np.testing.assert_array_equal(X, X2)
    assert X.shape == (1000, 6) and set(np.unique(y)) <= set(range(5))
    assert np.bincount(g).tolist() == [50] * 20
    train = split_by_trajectory(g, 0.25, seed=0)
    assert not set(g[train]) & set(g[~train])  # whole trajectories are held out
    assert len(set(g[~train])) == 5


def test_small_benchmark_run_reports_every_figure():
    r = run_learning_benchmark(n=600, n_clusters=4, seed=0, latency_repeats=5)
    for key in ("sogp_fit_s", "svm_grid_search_s", "svm_refit_s", "ratio_sogp_over_svm_refit",
                "sogp_accuracy", "svm_accuracy", "latency_sogp", "latency_svm", "clustering"):
        assert key in r
    assert r["sogp_accuracy"] > 0.7 and r["svm_accuracy"] > 0.7
    assert r["latency_sogp"]["median_ms"] > 0


def test_vgpnbc_stream_benchmark_reports_throughput_and_finds_the_regimes():
    X, Y = make_segmentation_stream(400, seed=0)
    X2, Y2 = make_segmentation_stream(400, seed=0)
    np.testing.assert_array_equal(X, X2)
    np.testing.assert_array_equal(Y, Y2)
    assert X.shape == Y.shape == (400, 4)
    r = bench_vgpnbc_stream(n_samples=400, repeats=1)
    assert r["samples"] == 400 and r["online_samples_per_s"] > 0 and r["batch_samples_per_s"] > 0
    assert r["target_samples_per_s"] == 1000.0
    assert r["n_change_points"] >= 2  # the regime changes A -> B -> C -> A are seen


def test_bench_model_selection_returns_seconds():
    X = np.random.default_rng(0).normal(size=(200, 2)) + np.repeat([[0.0, 0.0], [5.0, 5.0]], 100, axis=0)
    sec = bench_model_selection(X, truncations=(1, 4), n_restarts=1, n_jobs=1)
    assert isinstance(sec, float) and sec > 0
