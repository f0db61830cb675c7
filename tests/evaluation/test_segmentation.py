"""Segmentation evaluation: metrics by hand, and a miniature protocol end to end (schema)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sa_gym.evaluation.segmentation import (
    change_point_f1,
    evaluate_segmentation,
    key_poses_found,
    reidentification_rate,
    segmentation_metrics,
)


def test_change_point_f1_matches_one_to_one_within_the_tolerance():
    # true 100, 200; predicted 95 and 104 (both near 100: only one may match), 250 (too far)
    r = change_point_f1([95, 104, 250], [100, 200], tolerance=10)
    assert r["tp"] == 1
    assert r["precision"] == pytest.approx(1 / 3) and r["recall"] == pytest.approx(1 / 2)
    assert r["f1"] == pytest.approx(2 * (1 / 3) * (1 / 2) / (1 / 3 + 1 / 2))
    # the matching maximises the matches: 105 -> 100 and 112 -> 115 (not 105 -> 115)
    assert change_point_f1([105, 112], [100, 115], tolerance=10)["tp"] == 2
    assert change_point_f1([], [10])["f1"] == 0.0
    assert change_point_f1([], [])["f1"] == 1.0
    with pytest.raises(ValueError, match="tolerance=-1"):
        change_point_f1([1], [1], tolerance=-1)


def test_reidentification_rate_by_hand():
    phases = np.array([0] * 5 + [1] * 5 + [0] * 5 + [1] * 5 + [0] * 5)
    labels = np.array([3] * 5 + [4] * 5 + [3] * 4 + [4] + [5] * 5 + [3] * 5)
    # repeats: phase 0 twice (both cluster 3: 2 hits), phase 1 once (cluster 5 != 4: miss)
    assert reidentification_rate(labels, phases) == pytest.approx(2 / 3)
    assert np.isnan(reidentification_rate([0, 0, 1], [0, 0, 1]))
    m = segmentation_metrics(labels, phases, tolerance=1)
    assert m["n_models"] == 3 and m["n_true"] == 4
    assert segmentation_metrics(phases, phases)["f1"] == 1.0
    assert segmentation_metrics(phases, phases)["ari"] == pytest.approx(1.0)


def test_key_poses_found():
    keys = np.array([[0.3, 0.5, 0.0, -2.0], [0.3, 0.5, 1.5, -2.0]])
    r = key_poses_found(keys[:1] + 0.01, keys)
    assert r["found"] == 1 and r["of"] == 2


def test_miniature_evaluation_end_to_end(tmp_path):
    res = evaluate_segmentation(tmp_path, quick=True, n_episodes=1, variants=["two_cycles_30s", "one_cycle_30s"])
    data = json.loads((tmp_path / "segmentation.json").read_text())
    assert set(data["maps"]) == {"paper", "levers"}
    for fmap, r in data["maps"].items():
        assert set(r["variants"]) == {"two_cycles_30s", "one_cycle_30s"}
        for m in r["variants"].values():
            for key in ("f1", "precision", "recall", "ari", "n_models", "reidentification_rate", "key_poses_found"):
                assert key in m
            assert 0.0 <= m["f1"] <= 1.0
        assert set(r["summary"]["checks"]) == {"f1_ge_0.8", "n_models_stable_pm1", "reidentification_ge_0.9"}
        assert r["throughput_samples_per_s"] > 0
    md = (tmp_path / "segmentation.md").read_text()
    assert "| levers | two_cycles_30s |" in md
    for name in ("fig5_paper.png", "fig7_paper.png", "fig5_levers.png", "fig7_levers.png"):
        assert (tmp_path / name).read_bytes()[:4] == b"\x89PNG"
    assert res["settings"]["eval_seed"] != res["settings"]["tuning_seed"]
    with pytest.raises(ValueError, match="never tune on the evaluation data"):
        evaluate_segmentation(None, quick=True, eval_seed=0, tuning_seed=0)
