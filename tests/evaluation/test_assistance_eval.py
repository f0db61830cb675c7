"""The assistance evaluation: protocol bookkeeping (cells, paired claims, intervals, seeds
apart from the training seeds), outputs, configuration errors and the CLI parser."""

from __future__ import annotations

import argparse
import json
import warnings

import numpy as np
import pytest
from scipy import stats

from sa_gym import cli
from sa_gym.assist import TaskRecognizer
from sa_gym.data.collect import collect_demonstrations, episode_seeds
from sa_gym.evaluation.assistance import (
    AssistEvalConfig,
    _t_ci,
    evaluate_assistance,
    fit_assistance_models,
    tune_confidence,
)
from sa_gym.features import task_features
from sa_gym.learning import MotionClusterer, SOGPClassifier

CFG = AssistEvalConfig(operators=("novice",), latencies=(0.3,), policies=("none", "confidence+safety"),
                       tasks={"office": ("DC",)}, n_seeds=2, train_episodes_per_task=2, n_jobs=1, bench_steps=50)


@pytest.fixture(scope="module")
def demos():
    return collect_demonstrations("office", ("DC", "OB"), 2, "expert", seed=CFG.train_seed, progress=False)


@pytest.fixture(scope="module")
def recognizer(demos):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return TaskRecognizer(
            clusterer=MotionClusterer(truncations=(5, 10), n_restarts=1, max_iter=100, random_state=0),
            classifier=SOGPClassifier(capacity=100, n_hyperparameter_samples=150, refresh_every=50, shuffle=True,
                                      random_state=0), random_state=0).fit(task_features(demos).X)


@pytest.fixture(scope="module")
def result(recognizer, tmp_path_factory):
    out = tmp_path_factory.mktemp("assist_eval")
    return evaluate_assistance(CFG, out_dir=out, recognizer=recognizer, progress=False), out


def test_outputs_and_cells(result):
    res, out = result
    assert len(res["cells"]) == 2 and len(res["records"]) == 2 * 2 * 1
    loaded = json.loads((out / "assist_eval.json").read_text())
    assert loaded["cells"][0]["operator"] == "novice"
    md = (out / "assist_eval.md").read_text()
    assert "Paired differences to no assistance" in md and "| novice | 0.3 | confidence+safety |" in md
    assert (out / "assist_eval.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    b = res["bench"]
    assert b["ratio"] == pytest.approx(b["assisted_steps_per_s"] / b["bare_steps_per_s"])
    for r in res["records"]:
        assert 0.0 <= r["success"] <= 1.0 and r["time_s"] == pytest.approx(r["steps"] * 0.1)
        assert r["effort"] > 0 and r["path_m"] > 0
        assert (r["alpha"] == 0.0) == (r["policy"] == "none")


def test_cells_are_means_over_seeds_with_t_intervals(result):
    res, _ = result
    for cell in res["cells"]:
        rows = sorted((r for r in res["records"] if r["policy"] == cell["policy"]), key=lambda r: r["seed_index"])
        v = np.array([r["collisions"] for r in rows])  # one task: per-seed value = the episode's
        lo, hi = stats.t.interval(0.95, len(v) - 1, loc=v.mean(), scale=stats.sem(v)) if v.std() > 0 else (
            v.mean(), v.mean())
        assert cell["collisions"]["mean"] == pytest.approx(v.mean())
        # the t-interval, clipped to the metric's range (a count is never negative)
        np.testing.assert_allclose(cell["collisions"]["ci95"], [max(lo, 0.0), hi], rtol=1e-9, atol=1e-12)
        for m in ("success", "alpha"):
            lo_c, hi_c = cell[m]["ci95"]
            assert 0.0 <= lo_c <= cell[m]["mean"] <= hi_c <= 1.0


def test_claims_are_paired_differences(result):
    res, _ = result
    (claim,) = res["claims"]
    cells = {c["policy"]: c for c in res["cells"]}
    for m in ("success", "collisions", "time_s", "effort"):
        assert claim[f"delta_{m}"]["mean"] == pytest.approx(cells["confidence+safety"][m]["mean"]
                                                            - cells["none"][m]["mean"])
    # paired: the same env seeds in both conditions
    seeds = {p: [r["env_seed"] for r in res["records"] if r["policy"] == p] for p in ("none", "confidence+safety")}
    assert seeds["none"] == seeds["confidence+safety"]


def test_test_episodes_are_not_training_episodes(result, demos):
    res, _ = result
    train = {ep.seed for ep in demos}
    assert train == {episode_seeds(CFG.train_seed, t, i)[0] for t in ("DC", "OB") for i in range(2)}
    assert not train & {r["env_seed"] for r in res["records"]}


def test_tune_confidence_on_tuning_seeds(recognizer):
    """A ramp with alpha_max=0 is no assistance (same seeds, same rollouts, so the same numbers
    as the reference); eligibility follows the expert rule; the best is a grid entry; the
    tuning seed must differ from the evaluation's seeds."""
    grid = ({"alpha_max": 0.0, "low": 0.1, "high": 0.4}, {"measure": "probability", "low": 0.1, "high": 0.4})
    res = tune_confidence(recognizer, CFG, grid=grid, operators=("novice",), n_seeds=1, progress=False)
    ref, rows = res["reference"], res["rows"]
    assert len(rows) == 2 and res["best"] in [dict(g) for g in grid] and res["tuning_seed"] == 2000
    for key in ("success", "collisions", "time_s"):
        assert rows[0]["per_operator"]["novice"][key] == ref["novice"][key]
        assert rows[0]["per_operator"]["expert"][key] == ref["expert"][key]
    assert rows[0]["per_operator"]["novice"]["alpha"] == 0.0 and rows[0]["eligible"]
    e = rows[1]["per_operator"]["expert"]
    assert rows[1]["eligible"] == (e["success"] >= ref["expert"]["success"]
                                   and e["time_s"] - ref["expert"]["time_s"] <= 1.0)
    with pytest.raises(ValueError, match="tuning_seed=1000"):
        tune_confidence(recognizer, CFG, grid=grid, tuning_seed=CFG.test_seed, progress=False)


def test_t_interval_reference():
    v = np.array([0.2, 0.5, 0.4, 0.9])
    m, lo, hi = _t_ci(v)
    want = stats.t.interval(0.95, 3, loc=v.mean(), scale=stats.sem(v))
    assert m == pytest.approx(v.mean())
    np.testing.assert_allclose([lo, hi], want, rtol=1e-12)
    assert np.isnan(_t_ci(np.array([1.0]))[1])


def test_config_errors():
    with pytest.raises(ValueError, match="equals train_seed"):
        AssistEvalConfig(test_seed=0, train_seed=0).validate()
    with pytest.raises(ValueError, match=r"policies \['bold'\] are unknown"):
        AssistEvalConfig(policies=("none", "bold")).validate()
    with pytest.raises(ValueError, match="n_seeds=0"):
        AssistEvalConfig(n_seeds=0).validate()
    with pytest.raises(ValueError, match="size='huge'"):
        AssistEvalConfig.preset("huge")
    q = AssistEvalConfig.preset("quick", n_seeds=3)
    assert q.n_seeds == 3 and "confidence+safety" in q.policies and "none" in q.policies


def test_parser():
    parser = argparse.ArgumentParser(prog="sa-gym")
    cli.add_assist_eval_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["assist-eval", "--quick", "--seeds", "3", "--out", "x"])
    assert args.func is cli._cmd_assist_eval and args.size == "quick" and args.seeds == 3 and args.out == "x"
    args = parser.parse_args(["assist-eval"])
    assert args.size == "full" and args.seeds is None and args.out == "results/assist"
    assert parser.parse_args(["assist-eval", "--size", "tiny"]).size == "tiny"


@pytest.mark.slow
def test_fit_on_demonstrations_end_to_end(tmp_path):
    cfg = AssistEvalConfig.preset("tiny")
    rec, ds, _ = fit_assistance_models(cfg)
    assert all(ep.operator_profile == "expert" for ep in ds) and len(ds) == 4
    assert {ep.seed for ep in ds}.isdisjoint(
        {episode_seeds(cfg.test_seed, t, i)[0] for ts in cfg.tasks.values() for t in ts for i in range(cfg.n_seeds)})
    res = evaluate_assistance(cfg, out_dir=tmp_path, recognizer=rec, progress=False)
    assert len(res["cells"]) == 2
