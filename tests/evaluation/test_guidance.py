"""Guidance study with scripted novices (excavator paper Fig. 8): statistics helpers on
hand-computable inputs, time-out handling, and a miniature study end to end."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from sa_gym.evaluation import guidance as gd

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


# ------------------------------------------------------------------ statistics by hand
def test_cycle_claim_reaches_and_does_not_reach():
    n = 12
    g1 = [10.0 + i for i in range(n)]
    per = lambda c1, c2: {m: [[a, b] for a, b in zip(c1, c2)] for m in gd.METRICS}  # noqa: E731
    # unguided cycle 2 = guided cycle 1 (shifted by one novice): reaches
    same = gd.cycle_claim(per(g1, [5.0] * n), per([30.0 + i for i in range(n)], [10.5 + i for i in range(n)]))
    assert same["reaches_all"]
    assert same["metrics"]["n_errors"]["unguided_c2_vs_c1"]["x_better"]  # unguided improved
    # unguided cycle 2 clearly slower than guided cycle 1: does not reach
    worse = gd.cycle_claim(per(g1, [5.0] * n), per([40.0 + i for i in range(n)], [30.0 + i for i in range(n)]))
    assert not worse["reaches_all"] and not worse["metrics"]["completion_time"]["reaches"]


def test_pilot_objective():
    g = [{"completion_time": 1, "n_actions": 5, "n_errors": 2}, {"completion_time": 9, "n_actions": 5, "n_errors": 0}]
    u = [{"completion_time": 2, "n_actions": 5, "n_errors": 1}, {"completion_time": 3, "n_actions": 6, "n_errors": 1}]
    # time: win, loss -> 0.5; actions: tie, win -> 0.75; errors: loss, win -> 0.5
    assert gd.pilot_objective(g, u) == pytest.approx((0.5 + 0.75 + 0.5) / 3)
    with pytest.raises(ValueError, match="same non-zero number"):
        gd.pilot_objective(g, u[:1])


# ------------------------------------------------------------------ time-outs
def _counters(**kw):
    c = {"time": 300.0, "completion_time": None, "actions": 50, "erroneous_actions": 9, "wrong_direction": 5,
         "collisions": 3, "spills": 1, "cycle_times": (), "cycle_actions": (), "cycle_erroneous": (),
         "current_cycle_time": 300.0, "current_cycle_actions": 50, "current_cycle_erroneous": 9}
    c.update(kw)
    return c


def test_timeouts_count_as_failures_at_the_time_limit():
    # one cycle done, the second still running at the limit
    m = gd.episode_measures(_counters(cycle_times=(120.0,), cycle_actions=(30,), cycle_erroneous=(4,),
                                      current_cycle_time=180.0, current_cycle_actions=20,
                                      current_cycle_erroneous=5), success=False, time_limit=300.0)
    assert not m["success"] and m["completion_time"] == 300.0
    assert (m["n_actions"], m["n_errors"]) == (50, 9)
    assert m["per_cycle"]["completion_time"] == [120.0, 180.0]
    assert m["per_cycle"]["n_actions"] == [30, 20] and m["per_cycle"]["n_errors"] == [4, 5]
    assert m["per_cycle_completed"] == [True, False]
    # no cycle finished: the first is running, the second never started
    m = gd.episode_measures(_counters(), success=False, time_limit=300.0)
    assert m["per_cycle"]["completion_time"] == [300.0, None] and m["per_cycle_completed"] == [False, False]
    # success after three dumps: the first two cycles are reported, the task time is the counters'
    m = gd.episode_measures(_counters(completion_time=95.5, cycle_times=(40.0, 30.0, 25.5), cycle_actions=(9, 8, 7),
                                      cycle_erroneous=(2, 1, 0)), success=True, time_limit=300.0)
    assert m["success"] and m["completion_time"] == 95.5 and m["per_cycle"]["completion_time"] == [40.0, 30.0]
    with pytest.raises(ValueError, match="time_limit=0"):
        gd.episode_measures(_counters(), success=False, time_limit=0)


def test_time_limit_none_counts_a_timeout_as_none_and_n_cycles_none_the_completed_cycles():
    """The RL summaries' rule (sa_gym.training.run.fig8_metrics)."""
    m = gd.episode_measures(_counters(cycle_times=(120.0,), cycle_actions=(30,), cycle_erroneous=(4,),
                                      current_cycle_time=180.0, current_cycle_actions=20,
                                      current_cycle_erroneous=5), success=False, time_limit=None, n_cycles=None)
    assert not m["success"] and m["completion_time"] is None and m["cycles_completed"] == 1
    assert m["per_cycle"] == {"completion_time": [120.0], "n_actions": [30], "n_errors": [4]}
    m = gd.episode_measures(_counters(completion_time=95.5, cycle_times=(40.0, 30.0, 25.5), cycle_actions=(9, 8, 7),
                                      cycle_erroneous=(2, 1, 0)), success=True, time_limit=None, n_cycles=None)
    assert m["completion_time"] == 95.5 and m["per_cycle"]["completion_time"] == [40.0, 30.0, 25.5]
    assert m["per_cycle_completed"] == [True, True, True]
    for bad in (True, -1.0, float("nan"), "300"):
        with pytest.raises(ValueError, match=r"time_limit=.* must be a positive number of seconds, or None"):
            gd.episode_measures(_counters(), success=False, time_limit=bad)
    for bad in (-1, 1.5, True):
        with pytest.raises(ValueError, match=r"n_cycles=.* must be a non-negative integer, or None"):
            gd.episode_measures(_counters(), success=False, time_limit=300.0, n_cycles=bad)


def test_seeds_are_disjoint_and_deterministic():
    a = gd.novice_seeds(0, 20)
    assert a == gd.novice_seeds(0, 20) and len(set(a)) == 20
    assert not {e for e, _ in a} & {e for e, _ in gd.novice_seeds(0, 20, "guidance-tuning")}


# ------------------------------------------------------------------ bad input
def test_bad_arguments():
    with pytest.raises(ValueError, match="n_novices=1"):
        gd.guidance_study(n_novices=1, progress=False)
    with pytest.raises(ValueError, match="hint_mode='none'"):
        gd.guidance_study(n_novices=3, hint_mode="none", progress=False)
    with pytest.raises(ValueError, match="unknown novice profile"):
        gd.guidance_study(n_novices=3, profile="grandmaster", progress=False)
    with pytest.raises(ValueError, match="fitted TaskStructure"):
        from sa_gym.assist import TaskStructure

        gd.guidance_study(n_novices=3, structure=TaskStructure(), progress=False)
    with pytest.raises(ValueError, match="condition='expert'"):
        gd.run_novice(0, 0, "expert")
    with pytest.raises(ValueError, match="needs a fitted TaskStructure"):
        gd.run_novice(0, 0, "guided")


# ------------------------------------------------------------------ miniature study
@pytest.fixture(scope="module")
def mini(tmp_path_factory):
    out = tmp_path_factory.mktemp("guidance")
    # 60 s limit: some novices time out, so the failure path is exercised
    res = gd.guidance_study(out, "quick", n_novices=3, oracle=True, progress=False, max_episode_steps=600,
                            phase_diagnostic=True)
    return out, res


def test_miniature_study_schema_files_and_timeouts(mini):
    out, res = mini
    assert {"guided", "unguided", "oracle", "guided_phases", "stats", "cycle_claim", "checks", "pipeline"} <= set(res)
    assert "guided_phases_vs_unguided" in res["stats"] and "guided_default" not in res  # no selection in quick
    for cond in ("guided", "unguided", "oracle", "guided_phases"):
        c = res[cond]
        for m in gd.METRICS:
            assert len(c[m]) == 3 and len(c["per_cycle"][m]) == 3
            assert all(len(v) == 2 for v in c["per_cycle"][m])
        for ok, t in zip(c["success"], c["completion_time"]):
            assert t <= 60.0 + 1e-9 and (ok or t == 60.0)
        assert c["success_rate"] == np.mean(c["success"])
    assert not all(res["unguided"]["success"])  # the time-out path was taken
    for m in gd.METRICS:
        r = res["stats"]["guided_vs_unguided"][m]
        assert 0.0 <= r["mann_whitney"]["p"] <= 1.0 and -1.0 <= r["cliffs_delta"] <= 1.0
    assert res["checks"]["n_novices_ge_20"] is False and res["checks"]["must_be_true"] is False
    # the guided condition followed the learned cards, not the ground truth
    assert res["pipeline"]["selected"] is False and res["pipeline"]["given_structure"] is False
    assert all(e is not None and e > 0 for e in res["guided"]["hint_pose_error"])
    on_disk = json.loads((out / "guidance.json").read_text())
    assert on_disk["guided"]["completion_time"] == res["guided"]["completion_time"]
    for name in ("fig8a_completion_time.png", "fig8b_actions_errors.png", "fig8c_cycles.png"):
        assert (out / name).read_bytes()[:8] == PNG_MAGIC
    md = (out / "guidance.md").read_text()
    assert "upper bound" in md and "reaches guided cycle 1" in md
    assert not list(out.glob(".*.tmp"))  # atomic writes leave no temporary file


def test_same_seed_same_episode_and_pairing(mini):
    _, res = mini
    e, o = res["settings"]["novice_seeds"][0]
    again = gd.run_novice(e, o, "unguided", max_episode_steps=600)
    assert again["completion_time"] == res["unguided"]["completion_time"][0]
    assert again["n_actions"] == res["unguided"]["n_actions"][0]
    assert again["per_cycle"]["n_errors"] == res["unguided"]["per_cycle"]["n_errors"][0]


def test_pilot_selection_uses_only_pilot_seeds():
    from sa_gym.evaluation.segmentation import DEFAULT_SEGMENTERS

    base = DEFAULT_SEGMENTERS["levers"]
    cands = gd.candidate_segmenter_configs("levers", base=base, grid={"eta": (1.0, 2.0)})
    assert cands[0] == base and len(cands) in (2, 3)
    res = gd.guidance_study(n_novices=2, progress=False, select=True, n_tuning=1, n_demos=2,
                            candidate_configs=cands[:2], max_episode_steps=150, oracle=False)
    pilot = res["pipeline"]["pilot"]
    assert pilot["n_candidates"] == 2 and {r["index"] for r in pilot["table"]} == {0, 1}
    assert not {tuple(s) for s in res["settings"]["pilot_seeds"]} & {tuple(s) for s in res["settings"]["novice_seeds"]}
    assert res["pipeline"]["segmenter_config"] == json.loads(json.dumps(cands[pilot["chosen_index"]], default=repr))


def test_evaluate_cli_dispatches_guidance(monkeypatch, tmp_path):
    from sa_gym import cli

    seen = {}

    def fake(out_dir, config, **kw):
        seen.update(kw, out_dir=out_dir, config=config)
        return {"fake": True}

    monkeypatch.setattr(gd, "guidance_study", fake)
    monkeypatch.setattr(gd, "format_markdown", lambda res: "report")
    parser = argparse.ArgumentParser()
    cli.add_evaluate_parser(parser.add_subparsers())
    args = parser.parse_args(["evaluate", "guidance", "--out", str(tmp_path), "--quick", "--seed", "3", "--no-progress"])
    assert args.func(args) == 0
    assert seen == {"out_dir": str(tmp_path), "config": "quick", "seed": 3, "progress": False}


def test_candidate_configs_apply_feature_keys_of_the_grid():
    cands = gd.candidate_segmenter_configs("velocity", grid={"features.velocity_floor": (0.02, 0.2), "eta": (1.0,)})
    floors = sorted(c["features"]["velocity_floor"] for c in cands)
    assert floors == [0.02, 0.2] and all("features.velocity_floor" not in c["vgpnbc"] for c in cands)


@pytest.mark.slow
def test_full_study_guided_novices_beat_unguided_on_all_three_metrics(tmp_path):
    """The issue's target at the reproduce size (20 novices, pilot selection; ~90 s)."""
    res = gd.guidance_study(tmp_path, "full", progress=False, figures=False)
    gvu = res["stats"]["guided_vs_unguided"]
    for m in gd.METRICS:
        assert gvu[m]["x_better"] and gvu[m]["mann_whitney"]["p"] < 0.05, (m, gvu[m]["mann_whitney"])
    assert res["checks"]["must_be_true"]
