"""Segmentation evaluation: metrics by hand, and a miniature protocol end to end (schema)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sa_gym.evaluation.segmentation import (
    DEFAULT_SEGMENTERS,
    _aggregate,
    _evaluate_config,
    TUNING_GRIDS,
    change_point_f1,
    collect_expert_demos,
    evaluate_segmentation,
    format_markdown,
    key_poses_found,
    reidentification_rate,
    segmentation_metrics,
    target_checks,
    target_lines,
    tune_segmenter,
    tuning_objective,
    with_settings,
)
from sa_gym.features import EXCAVATOR_FEATURE_MAPS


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
    res = evaluate_segmentation(tmp_path, "quick", n_episodes=1, variants=["two_cycles_30s", "one_cycle_30s"])
    data = json.loads((tmp_path / "segmentation.json").read_text())
    assert set(data["maps"]) == {"paper", "levers", "velocity"}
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
    # every target is an explicit pass/fail line per map, matching the JSON checks
    for fmap, r in data["maps"].items():
        for line, ok in zip(target_lines(fmap, r["summary"]), r["summary"]["checks"].values()):
            assert line in md and line.endswith("**PASS**" if ok else "**FAIL**")
    for name in [f"fig{k}_{m}.png" for m in EXCAVATOR_FEATURE_MAPS for k in (5, 7)]:
        assert (tmp_path / name).read_bytes()[:4] == b"\x89PNG"
    assert res["settings"]["eval_seed"] != res["settings"]["tuning_seed"]
    with pytest.raises(ValueError, match="never tune on the evaluation data"):
        evaluate_segmentation(None, "quick", eval_seed=0, tuning_seed=0)
    with pytest.raises(TypeError, match="pass config='quick'"):
        evaluate_segmentation(None, quick=True)
    with pytest.raises(ValueError, match="n_episodes=0 must be a positive integer"):
        evaluate_segmentation(None, "tiny", n_episodes=0)


def _agg(min_f1, stable, reid, f1=None, ari=0.5):
    return {"min_f1": min_f1, "f1": min_f1 if f1 is None else f1, "ari": ari, "n_models_stable": stable,
            "reidentification_rate": reid, "n_models": [6, 6, 5] if stable else [4, 8, 5]}


def test_target_checks_and_the_targets_first_objective():
    assert target_checks(_agg(0.8, True, 0.9)) == {"f1_ge_0.8": True, "n_models_stable_pm1": True,
                                                  "reidentification_ge_0.9": True}
    assert target_checks(_agg(0.79, False, float("nan"))) == {"f1_ge_0.8": False, "n_models_stable_pm1": False,
                                                             "reidentification_ge_0.9": False}
    # a setting that meets more targets wins, whatever its margins
    barely = _agg(0.8, True, 0.9, f1=0.8, ari=0.0)
    strong_but_unstable = _agg(1.0, False, 1.0, ari=1.0)
    assert tuning_objective(barely) > tuning_objective(strong_but_unstable)
    assert tuning_objective(_agg(0.9, True, 0.95)) > tuning_objective(_agg(0.85, True, 0.95))
    assert tuning_objective(_agg(1.0, True, 1.0, ari=1.0)) == pytest.approx(3.75)
    # one model everywhere meets stability and re-identification trivially: it must not win
    trivial = {**_agg(0.0, True, 1.0, ari=0.0), "n_models": [1, 1, 1]}
    assert tuning_objective(trivial) == 0.0 < tuning_objective(_agg(0.2, True, 0.5, ari=0.1))
    lines = target_lines("velocity", {**_agg(0.79, True, 0.95), "checks": target_checks(_agg(0.79, True, 0.95))})
    assert len(lines) == 3
    assert lines[0].endswith("**FAIL**") and "0.79" in lines[0]
    assert lines[1].endswith("**PASS**") and lines[2].endswith("**PASS**")


def test_defaults_lie_in_their_tuning_grids():
    # the documented defaults are what the search on the tuning seed can re-find
    assert set(DEFAULT_SEGMENTERS) == set(TUNING_GRIDS) == set(EXCAVATOR_FEATURE_MAPS)
    for fmap, grid in TUNING_GRIDS.items():
        cfg = DEFAULT_SEGMENTERS[fmap]
        assert cfg["features"]["feature_map"] == fmap
        for key, values in grid.items():
            value = cfg["features"][key[9:]] if key.startswith("features.") else cfg["vgpnbc"][key]
            assert value in values, (fmap, key, value, values)


def test_tune_segmenter_grid_over_features_and_vgpnbc():
    ds = {"one_cycle_30s": collect_expert_demos("one_cycle_30s", 1, seed=0)}
    best, table = tune_segmenter("velocity", ds, grid={"features.velocity_floor": (0.05, 0.5), "eta": (1.0,)})
    assert len(table) == 2
    assert [r["objective"] for r in table] == sorted((r["objective"] for r in table), reverse=True)
    assert {r["config"]["features"]["velocity_floor"] for r in table} == {0.05, 0.5}
    assert best == table[0]["config"] and best["vgpnbc"]["eta"] == 1.0
    # the base config was not modified
    assert DEFAULT_SEGMENTERS["velocity"]["features"]["velocity_floor"] == 0.02
    with pytest.raises(ValueError, match="feature_map='x'"):
        tune_segmenter("x", ds)


@pytest.mark.parametrize("seed", [2, 3])
def test_default_velocity_segmenter_meets_the_three_targets_on_unseen_seeds(seed):
    # the targets on expert demonstrations the settings were not tuned on (tuning seed 0;
    # the full evaluation uses seed 1): 2 demonstrations per Fig. 7 variant
    data = {v: collect_expert_demos(v, 2, seed=seed) for v in ("two_cycles_50s", "two_cycles_30s", "one_cycle_30s")}
    agg = _aggregate(_evaluate_config(DEFAULT_SEGMENTERS["velocity"], data, tolerance=10))
    assert target_checks(agg) == {"f1_ge_0.8": True, "n_models_stable_pm1": True, "reidentification_ge_0.9": True}, agg
    # the paper's update-then-test order on the same data: "lower" merges into other phases
    paper_order = with_settings(DEFAULT_SEGMENTERS["velocity"], {"order": "update_then_test", "absorb_unlikely": True})
    assert not all(target_checks(_aggregate(_evaluate_config(paper_order, data, tolerance=10))).values())


def test_with_settings_sets_features_and_vgpnbc_keys_on_a_copy():
    cfg = with_settings(DEFAULT_SEGMENTERS["velocity"], {"features.velocity_floor": 0.5, "eta": 3.0})
    assert cfg["features"]["velocity_floor"] == 0.5 and cfg["vgpnbc"]["eta"] == 3.0
    assert DEFAULT_SEGMENTERS["velocity"]["features"]["velocity_floor"] == 0.02
    assert DEFAULT_SEGMENTERS["velocity"]["vgpnbc"]["eta"] == 1.0


@pytest.mark.slow
def test_full_evaluation_meets_the_targets_it_reached(tmp_path):
    """The full protocol (tuning search on seed 0, evaluation on seed 1): the targets that the
    tuned segmenters reached when this test was written; a regression fails here."""
    res = evaluate_segmentation(tmp_path, "full", figures=False)
    maps = res["maps"]
    assert res["settings"]["tuned"] and res["settings"]["n_tuning_episodes"] == res["settings"]["n_episodes"] == 6
    for fmap, r in maps.items():  # the search on the tuning seed re-finds the documented defaults
        assert r["config"] == json.loads(json.dumps(DEFAULT_SEGMENTERS[fmap])), fmap
    vel, lev = maps["velocity"]["summary"], maps["levers"]["summary"]
    assert vel["all_checks"], vel  # all three targets
    assert lev["checks"]["f1_ge_0.8"] and lev["checks"]["reidentification_ge_0.9"]
    assert not lev["checks"]["n_models_stable_pm1"]  # 3 / 6 / 3 models: phases share models
    md = format_markdown(res)
    assert md.count("**PASS**") + md.count("**FAIL**") == 3 * len(maps)
