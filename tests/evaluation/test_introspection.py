"""Introspection study: AUROC on constructed data with a known answer, the trajectory
bootstrap, the streak rule, the tiny run's files and keys, determinism, bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import norm
from sklearn.metrics import roc_auc_score

from sa_gym.data.collect import collect_demonstrations
from sa_gym.evaluation import introspection as intro


def test_auroc_known_answers():
    assert intro.auroc([2.0, 3.0], [0.0, 1.0]) == 1.0
    assert intro.auroc([0.0, 1.0], [2.0, 3.0]) == 0.0
    # pairs (u, k): (1, 1) tie = 1/2, (1, 0), (2, 1), (2, 0) = 1 each -> 3.5 / 4
    assert intro.auroc([1.0, 2.0], [1.0, 0.0]) == pytest.approx(0.875)
    # two unit-variance normals a distance d apart: AUROC = Phi(d / sqrt(2)); n = 20000 each,
    # the sampling std of the estimate is ~0.003
    rng = np.random.default_rng(0)
    d = 1.0
    a = intro.auroc(rng.normal(d, 1.0, 20000), rng.normal(0.0, 1.0, 20000))
    assert a == pytest.approx(norm.cdf(d / np.sqrt(2.0)), abs=0.015)


def _constructed_pairs(seed=0, shift=1.0, n_traj=(4, 4)):
    """Two 'pairs', each with unknown trajectories shifted up by ``shift``."""
    rng = np.random.default_rng(seed)
    out = {}
    for p in ("A+B", "C+D"):
        scores, unknown, traj = [], [], []
        for t in range(sum(n_traj)):
            unk = t < n_traj[0]
            n = 30
            scores.append(rng.normal(shift if unk else 0.0, 1.0, n))
            unknown += [unk] * n
            traj += [t] * n
        s = np.concatenate(scores)
        out[p] = {"scores": {"good": s, "noise": rng.normal(size=s.size)}, "unknown": np.array(unknown),
                  "trajectory": np.array(traj)}
    return out


def test_score_aurocs_per_pair_mean_and_intervals():
    pairs = _constructed_pairs()
    r = intro.score_aurocs(pairs, n_bootstrap=200, seed=1)
    for p, d in pairs.items():
        u = d["unknown"]
        assert r["pairs"][p]["good"]["auroc"] == roc_auc_score(u, d["scores"]["good"])
        lo, hi = r["pairs"][p]["good"]["ci"]
        assert lo < r["pairs"][p]["good"]["auroc"] < hi
    assert r["mean"]["good"]["auroc"] == pytest.approx(np.mean([r["pairs"][p]["good"]["auroc"] for p in pairs]))
    assert r["mean"]["good"]["auroc"] > 0.7 and abs(r["mean"]["noise"]["auroc"] - 0.5) < 0.15
    assert r["mean"]["good"]["ci"][0] > 0.5  # a real difference: the interval excludes chance
    # seeded: same seed, same intervals; another seed, others
    assert intro.score_aurocs(pairs, n_bootstrap=200, seed=1) == r
    assert intro.score_aurocs(pairs, n_bootstrap=200, seed=2)["mean"]["good"]["ci"] != r["mean"]["good"]["ci"]


def test_bootstrap_replicates_equal_sklearns_auroc():
    # one trajectory of each kind: every replicate resamples the same points, so the fast
    # rank formula of the replicates must give roc_auc_score's value (ties included)
    rng = np.random.default_rng(3)
    s = np.round(rng.normal(size=60), 1)  # rounded: many ties
    pairs = {"X+Y": {"scores": {"s": s}, "unknown": np.arange(60) < 25, "trajectory": (np.arange(60) >= 25) * 1}}
    r = intro.score_aurocs(pairs, n_bootstrap=5, seed=0)["pairs"]["X+Y"]["s"]
    assert r["ci"] == pytest.approx([r["auroc"], r["auroc"]], abs=1e-12)


def test_bad_input_raises_clear_errors():
    with pytest.raises(ValueError, match="auroc needs way points of both kinds"):
        intro.auroc([], [1.0])
    with pytest.raises(ValueError, match="NaN or inf"):
        intro.auroc([np.nan], [1.0])
    pairs = _constructed_pairs()
    with pytest.raises(ValueError, match=r"n_bootstrap=-1 must be a non-negative integer"):
        intro.score_aurocs(pairs, n_bootstrap=-1)
    with pytest.raises(ValueError, match="pairs is empty"):
        intro.score_aurocs({})
    bad = {"A+B": {**pairs["A+B"], "trajectory": np.zeros(pairs["A+B"]["unknown"].size, int)}}
    with pytest.raises(ValueError, match="both unknown and known way points"):
        intro.score_aurocs(bad, n_bootstrap=2)
    with pytest.raises(ValueError, match=r"size='huge' is not a study size"):
        intro.run_introspection(None, size="huge")
    with pytest.raises(TypeError, match="IntrospectionConfig has no setting"):
        intro.IntrospectionConfig.preset("tiny", n_boot=3)
    with pytest.raises(ValueError, match=r"false_alarm=1.5 must be a fraction in \(0, 1\)"):
        intro.IntrospectionConfig(false_alarm=1.5)
    with pytest.raises(ValueError, match=r"ablation=.*must start with 'baseline'"):
        intro.IntrospectionConfig(ablation=("noise_0.1",))
    with pytest.raises(ValueError, match=r"episodes_per_task=1 must be an integer >= 2"):
        intro.IntrospectionConfig(episodes_per_task=1)
    with pytest.raises(ValueError, match=r"seed=-1 must be a non-negative integer"):
        intro.run_introspection(None, size="tiny", seed=-1)
    with pytest.raises(ValueError, match=r"split=\(1, 0, 1\) must be three positive"):
        intro.active_learning(seeds=[0], split=(1, 0, 1))
    with pytest.raises(ValueError, match=r"assist_episodes=-1 must be an integer >= 0"):
        intro.IntrospectionConfig(assist_episodes=-1)
    with pytest.raises(ValueError, match=r"assist_operator='robot' is unknown; choose from"):
        intro.IntrospectionConfig(assist_operator="robot")
    with pytest.raises(ValueError, match=r"assist_episodes=1.5 must be a number of episodes >= 0"):
        intro.active_learning(seeds=[0], assist_episodes=1.5)


def test_streak_rule_is_the_wrappers():
    u = np.full((10, 3), 0.5)
    u[4] = 0.0  # no command: neither extends nor breaks
    novel = np.array([1, 1, 1, 0, 1, 1, 1, 1, 0, 0], bool)
    # streaks: steps 0-2 (3), broken at 3; step 4 skipped; steps 5-7 (3)
    assert intro._streak_flag(novel, u, demo_steps=3, min_command=0.05)
    assert not intro._streak_flag(novel, u, demo_steps=4, min_command=0.05)
    u[3] = 0.0  # now step 3 is skipped too: one streak 0-2, 5-7 of 6 steps
    assert intro._streak_flag(novel, u, demo_steps=6, min_command=0.05)
    assert not intro._streak_flag(novel, u, demo_steps=7, min_command=0.05)


def test_loop_combinations():
    combos = intro._loop_combos(None)
    assert len(combos) == 12 and len(set(combos)) == 12
    for pair, new in combos:
        assert new not in pair
    half = intro._loop_combos(6)
    assert len({p for p, _ in half}) == 6  # every known pair once
    assert sorted(n for _, n in half) == ["DC", "OB", "OB", "OI", "WF", "WF"] or len({n for _, n in half}) == 4


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("introspection")
    return out, intro.run_introspection(out, size="tiny", seed=0, progress=False)


def test_tiny_run_writes_the_files_and_keys(tiny):
    out, res = tiny
    for f in ("introspection.json", "introspection.md", "introspection_roc.png", "introspection_acr.png"):
        assert (out / f).stat().st_size > 0
    data = json.loads((out / "introspection.json").read_text())
    assert set(data["pairs"]) == {"WF+OB", "OI+OB", "OI+WF", "DC+OB", "DC+WF", "DC+OI"}
    for pair in data["pairs"].values():
        assert set(pair) == set(intro.SCORES)
        for e in pair.values():
            assert 0.0 <= e["auroc"] <= 1.0 and len(e["ci"]) == 2 and e["ci"][0] <= e["ci"][1]
    for k in ("acr_before", "acr_after", "known_acr_before", "known_acr_after", "success_unassisted",
              "success_before", "success_after", "known_success_before", "known_success_after"):
        assert 0.0 <= data["active_learning"][k] <= 1.0
    for unit in data["active_learning"]["units"]:
        if not unit["flagged"]:  # nothing requested: the closed loop's "after" is its "before"
            assert unit["success_after"] == unit["success_before"]
            assert unit["acr_after"] == unit["acr_before"]
    assert data["best_score"] in intro.SCORES
    assert set(data["targets"]) == {"best_mean_auroc", "new_task_acr_after", "known_acr_drop"}
    assert "baseline" in data["ablation"]["evaluation"] and data["ablation"]["chosen_on_tuning"]
    md = (out / "introspection.md").read_text()
    assert "## Introspection" in md and "Active-learning loop" in md and "introspection_roc.png" in md
    assert "Assisted success (operator `novice`" in md


def test_assisted_success_measures_the_episodes():
    # the expert completes a doorway crossing unassisted (the measure reads the env's success),
    # and the same seed gives the same episode; a zero-step budget cannot succeed
    one = intro._assisted_success(None, ("DC",), 1, 0, "expert", assisted=False)
    assert one == 1.0
    assert intro._assisted_success(None, ("DC",), 1, 0, "expert", assisted=False) == one
    assert intro._assisted_success(None, ("DC",), 1, 0, "expert", assisted=False, max_episode_steps=5) == 0.0


def test_assisted_episodes_hold_the_assistance_while_the_alarm_is_on():
    # the assisted condition is confidence arbitration with the novelty hold: an alarm that is
    # always on gives alpha = 0 at every step, one that never fires lets the arbitration act
    from sa_gym.assist import TaskRecognizer

    rng = np.random.default_rng(0)
    labels = np.repeat([0, 1, 2], 60)
    X = rng.normal(size=(180, 6)) + 1.5 * labels[:, None]
    rec = TaskRecognizer(random_state=0).fit(X, cluster_labels=labels).fit_novelty(X, score="entropy")
    rec.novelty_alarm_threshold_ = -np.inf
    held = intro._assisted_episodes(rec, ("DC",), 1, 0, "novice", max_episode_steps=60)
    rec.novelty_alarm_threshold_ = np.inf
    free = intro._assisted_episodes(rec, ("DC",), 1, 0, "novice", max_episode_steps=60)
    assert held[0]["alpha"] == 0.0 and free[0]["alpha"] > 0.0


def test_reproduce_runs_the_introspection_stage(tiny, tmp_path, monkeypatch):
    import sa_gym.reproduce as rp

    out, res = tiny
    seen = []

    def fake(out_dir, config, *, seed, progress):
        seen.append((config, seed))
        (Path(out_dir) / "introspection.md").write_text((out / "introspection.md").read_text())
        return res

    monkeypatch.setattr(intro, "run_introspection", fake)
    got = rp.reproduce(tmp_path, size="tiny", seed=4, stages=["introspection"], progress=False)
    assert got["ok"] and seen == [(rp.stage_settings("introspection", "tiny", 4), 4)]
    data = json.loads((tmp_path / "results.json").read_text())
    assert data["introspection"]["best_score"] == res["best_score"]
    assert data["stages"]["introspection"]["status"] == "done"
    report = (tmp_path / "report.md").read_text()
    assert "(`introspection`)" in report and "Active-learning loop" in report


def test_same_seed_same_scores(tiny):
    # the tiny run's tuning = evaluation data is seed 0's collection; computed again it gives
    # the same AUROCs and intervals (same code path in one process: exact)
    _, res = tiny
    sz = intro.IntrospectionConfig.preset("tiny")
    ds = collect_demonstrations("office", intro.OFFICE_TASKS, sz.episodes_per_task, "expert", 0, progress=False,
                                max_episode_steps=sz.max_episode_steps)
    again = intro.score_aurocs(intro.pair_scores(ds, seed=0, config="tiny")["baseline"],
                               n_bootstrap=sz.n_bootstrap, seed=0)
    assert again["pairs"] == res["pairs"]
    assert again["mean"] == res["mean"]


def test_cli_evaluate_introspection_calls_the_study(tiny, monkeypatch, capsys):
    import argparse

    from sa_gym.cli import add_evaluate_parser

    out, res = tiny
    calls = []

    def fake(out_dir, *, size, seed, progress):
        calls.append((str(out_dir), size, seed, progress))
        return res

    monkeypatch.setattr(intro, "run_introspection", fake)
    parser = argparse.ArgumentParser()
    add_evaluate_parser(parser.add_subparsers())
    args = parser.parse_args(["evaluate", "introspection", "--quick", "--out", str(out), "--seed", "3",
                              "--no-progress"])
    assert args.func(args) == 0
    assert calls == [(str(out), "quick", 3, False)]
    assert "## Introspection" in capsys.readouterr().out
