"""Miniature Tables 1-3 and Fig. 2 end to end (2 trajectories per task), schema, files, CLI."""

import argparse
import json

import numpy as np
import pytest

from sa_gym.cli import add_evaluate_parser
from sa_gym.data.collect import collect_paper_dataset
from sa_gym.evaluation import (
    PAPER_DATASET,
    PAPER_TABLE1,
    PAPER_TABLE2,
    PAPER_TABLE3,
    EvalConfig,
    fig2,
    run_all,
    split_trajectories,
    table1,
    table2,
    table3,
)
from sa_gym.features import task_features

# the tiny preset's small truncation grid may saturate on the miniature data (expected)
pytestmark = pytest.mark.filterwarnings("ignore:MotionClusterer. the best fit uses all")


@pytest.fixture(scope="module")
def demos():
    return collect_paper_dataset(seed=0, episodes_per_task=2, progress=False)


@pytest.fixture(scope="module")
def tiny():
    return EvalConfig.preset("tiny")


def _office_points(demos, stride):
    fs = task_features(demos.filter(scenario="office"))
    return int(np.sum(fs.step % stride == 0))


def test_paper_constants_are_consistent():
    # Sec. 4.2 way points per task sum to Table 2's training size (all office data)
    assert sum(PAPER_DATASET.values()) == PAPER_TABLE2["n_train"] == 14471
    assert set(PAPER_TABLE1) == {"0.25", "0.5", "0.75"}
    assert len(PAPER_TABLE3) == 6
    for key in PAPER_TABLE3:  # keyed by two test task types in the order DC, OI, WF, OB
        a, b = key.split("+")
        assert ("DC", "OI", "WF", "OB").index(a) < ("DC", "OI", "WF", "OB").index(b)


def test_split_is_by_trajectory_and_stratified():
    ep_task = {i: t for i, t in enumerate(["DC"] * 12 + ["OI"] * 12 + ["WF"] * 12 + ["OB"] * 12)}
    for f, n in ((0.25, 3), (0.5, 6), (0.75, 9)):
        test = split_trajectories(ep_task, f, seed=0)
        assert len(set(test)) == 4 * n
        for t in ("DC", "OI", "WF", "OB"):
            assert sum(ep_task[e] == t for e in test) == n
    np.testing.assert_array_equal(split_trajectories(ep_task, 0.5, 3),
                                  split_trajectories(ep_task, 0.5, 3))
    assert not np.array_equal(split_trajectories(ep_task, 0.5, 3), split_trajectories(ep_task, 0.5, 4))
    with pytest.raises(ValueError, match="test fraction 1.0"):
        split_trajectories(ep_task, 1.0, 0)


def test_table1_miniature_schema_and_files(demos, tiny, tmp_path):
    res = table1(demos, seed=0, config=tiny, out_dir=tmp_path)
    assert set(res) == {"0.25", "0.5", "0.75"}
    total = _office_points(demos, tiny.step_stride)
    for key, e in res.items():
        assert e["n_train"] + e["n_test"] == total
        assert e["n_train_trajectories"] + e["n_test_trajectories"] == 8
        assert e["n_clusters"] >= 2
        for name in ("sogp", "svm"):
            assert 0.0 <= e[name]["acr"] <= 1.0 and e[name]["micad"] > 0
        assert e["sogp"]["capacity"] == 100 and e["sogp"]["n_basis"] <= 100
        assert e["sogp"]["invariants_ok"]  # finite alpha, diag(Q + C) > 0
        assert e["svm"]["n_support"] > 0
        assert set(e["t_test"]) == {"cr", "icad"}
        assert set(e["cluster_agreement"]) == {"ari", "nmi"}
    saved = json.loads((tmp_path / "table1.json").read_text())
    assert saved["paper_table1"] == PAPER_TABLE1 and saved["table1"]["0.5"]["n_train"] == res["0.5"]["n_train"]
    md = (tmp_path / "table1.md").read_text()
    assert "ACR (paper)" in md and "0.93" in md and "Gao et al. 2016" in md


def test_table2_miniature_schema_and_determinism(demos, tiny, tmp_path):
    res = table2(demos, seed=0, config=tiny, out_dir=tmp_path)
    assert res["n_train"] == _office_points(demos, tiny.step_stride)
    assert res["n_test_trajectories"] == 6
    assert set(res["sogp"]["acr_by_task"]) == {"WI", "RD", "GC"}
    for name in ("sogp", "svm"):
        assert 0.0 <= res[name]["acr"] <= 1.0 and res[name]["micad"] > 0
    again = table2(demos, seed=0, config=tiny)
    assert again["sogp"]["acr"] == res["sogp"]["acr"] and again["svm"]["micad"] == res["svm"]["micad"]
    assert json.loads((tmp_path / "table2.json").read_text())["paper_table2"] == PAPER_TABLE2


def test_table3_miniature_schema(demos, tiny, tmp_path):
    res = table3(demos, seed=0, config=tiny, out_dir=tmp_path)
    assert set(res) == set(PAPER_TABLE3)
    for key, e in res.items():
        assert set(e["train_tasks"]) | set(e["test_tasks"]) == {"DC", "OI", "WF", "OB"}
        assert "+".join(e["test_tasks"]) == key and not set(e["train_tasks"]) & set(e["test_tasks"])
        for name in ("sogp", "svm"):
            assert 0.0 <= e[name]["entropy_mean"] <= 1.0 and e[name]["entropy_std"] >= 0
            assert e[name]["micad"] > 0
        assert set(e["t_test"]) == {"entropy", "icad"}
    assert "normalised entropy" in (tmp_path / "table3.md").read_text()


def test_fig2_writes_a_png(demos, tiny, tmp_path):
    res = fig2(demos, seed=0, config=tiny, out_dir=tmp_path)
    assert (tmp_path / "fig2.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    counts = sum(sum(c.values()) for c in res["counts"].values())
    assert counts == res["n_points"] == sum(res["points_by_task"].values())
    assert not list(tmp_path.glob(".*"))  # no temporary files left behind


def _without_timings(o):
    if isinstance(o, dict):
        return {k: _without_timings(v) for k, v in o.items() if k not in ("timings", "seconds")}
    return o


def test_run_all_gives_the_tables_of_the_separate_calls(demos, tiny, tmp_path):
    """All fits as units of one map, Fig. 2 from Table 2's clustering: the same as one by one."""
    res = run_all(demos, seed=0, config=tiny, out_dir=tmp_path / "all")
    one = tmp_path / "one"
    separate = {"table1": table1(demos, seed=0, config=tiny, out_dir=one),
                "table2": table2(demos, seed=0, config=tiny, out_dir=one),
                "fig2": fig2(demos, seed=0, config=tiny, out_dir=one),
                "table3": table3(demos, seed=0, config=tiny, out_dir=one)}
    for name, value in separate.items():
        assert _without_timings(res[name]) == _without_timings(value), name
        a = json.loads((tmp_path / "all" / f"{name}.json").read_text())
        b = json.loads((one / f"{name}.json").read_text())
        assert _without_timings(a) == _without_timings(b), name
    assert (tmp_path / "all" / "fig2.png").read_bytes() == (one / "fig2.png").read_bytes()
    saved = json.loads((tmp_path / "all" / "results.json").read_text())
    assert list(saved) == ["table1", "table2", "fig2", "table3", "meta", "paper"]


def test_missing_scenario_raises(demos, tiny):
    with pytest.raises(ValueError, match="test fraction 1.0"):  # a unit's own error, not a wrapped one
        table1(demos, fractions=(1.0, 0.5), config=tiny)
    office_only = demos.filter(scenario="office")
    with pytest.raises(ValueError, match="no 'cluttered' episodes"):
        table2(office_only, config=tiny)
    with pytest.raises(ValueError, match="not a study size"):
        EvalConfig.preset("huge")


def test_cli_evaluate_table2(demos, tmp_path, capsys):
    path = tmp_path / "demos.npz"
    demos.save(path)
    parser = argparse.ArgumentParser(prog="sa-gym")
    add_evaluate_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["evaluate", "table2", "--demos", str(path), "--out",
                              str(tmp_path / "out"), "--size", "tiny", "--no-progress"])
    assert args.func(args) == 0
    assert "Table 2" in capsys.readouterr().out
    assert json.loads((tmp_path / "out" / "table2.json").read_text())["table2"]["n_clusters"] >= 2
    bad = parser.parse_args(["evaluate", "table1", "--demos", str(tmp_path / "x.csv")])
    with pytest.raises(ValueError, match="must be a .npz"):
        bad.func(bad)


def test_paper_findings_are_computed_from_results():
    from sa_gym.evaluation.paper_tables import format_findings, paper_findings

    def row(acr_s, acr_v, mic_s, mic_v):
        return {"sogp": {"acr": acr_s, "micad": mic_s}, "svm": {"acr": acr_v, "micad": mic_v}}

    res = {"table1": {"0.25": row(0.9, 0.8, 0.8, 1.0), "0.5": row(0.7, 0.8, 0.8, 1.0)},
           "table2": row(0.8, 0.7, 0.9, 1.1),
           "table3": {"A+B": {"sogp": {"entropy_mean": 0.9}, "svm": {"entropy_mean": 0.2}},
                      "C+D": {"sogp": {"entropy_mean": 0.9}, "svm": {"entropy_mean": 0.2}}}}
    holds = [h for _, h, _ in paper_findings(res)]
    assert holds == [False, True, True]  # fraction 0.5's ACR is worse
    assert "does NOT hold" in format_findings(res) and "fraction 0.5: ACR not better" in format_findings(res)
