"""The study report on synthetic participants: known per-trial values -> known per-participant
values, summaries and statistics (Mann-Whitney, Wilcoxon paired by participant, effect sizes),
the NASA-TLX section, incomplete participants, the figures, and the errors."""

from __future__ import annotations

import json
import re

import pytest

from sa_gym._io import write_json
from sa_gym.evaluation.stats import compare
from sa_gym.study import load_protocol, parse_protocol, trial_plan
from sa_gym.study.protocol import condition_order
from sa_gym.study.report import study_report

SRC = {"name": "synthetic", "env": "sa_gym/ExcavatorTruckLoading-v0",
       "conditions": [{"name": "guided", "hints": "learned"}, {"name": "unguided"}],
       "trials_per_condition": 2, "practice_trials": 1, "questionnaire": "nasa_tlx"}
#: per participant i (1..5): guided trials at i +- 0.5 s, unguided at 10 + 2 i +- 0.5 s
GUIDED = [1.0, 2.0, 3.0, 4.0, 5.0]
UNGUIDED = [12.0, 14.0, 16.0, 18.0, 20.0]


def _metrics(t):
    return {"completion_time": t, "n_actions": 10, "n_errors": 2, "success": True,
            "per_cycle": {"completion_time": [t / 2, t / 2], "n_actions": [5, 5], "n_errors": [1, None]},
            "time_limit_s": 300.0}


def _write_participant(d, pid, i, proto, *, drop=(), tlx=None, src=SRC):
    folder = d / pid
    order = list(condition_order(proto, i))
    trials = []
    for t in trial_plan(proto, i):
        if t["id"] in drop:
            continue
        centre = GUIDED[i - 1] if t["condition"] == "guided" else UNGUIDED[i - 1]
        value = 999.0 if t["kind"] == "practice" else centre + (-0.5 if t["k"] == 0 else 0.5)
        trials.append({**t, "metrics": _metrics(value)})
    write_json(folder / "participant.json", {"participant": pid, "index": i, "protocol": src, "operator":
                                             {"kind": "simulated", "profile": "novice"}})
    write_json(folder / "results.json", {
        "participant": pid, "index": i, "order": order, "operator": {"kind": "simulated", "profile": "novice"},
        "trials": trials, "complete": not drop, "questionnaire": tlx or {},
        "questionnaire_note": "skipped (simulated participant)"})


@pytest.fixture(scope="module")
def proto():
    return parse_protocol(SRC)


def test_known_inputs_give_known_statistics(tmp_path, proto):
    for i in range(1, 6):
        _write_participant(tmp_path, f"P{i:02d}", i, proto)
    rep = study_report(tmp_path)
    # practice trials (999 s) left out; a participant's value is the mean of its two trials
    assert rep["values"]["guided"]["completion_time"] == GUIDED
    assert rep["values"]["unguided"]["completion_time"] == UNGUIDED
    assert rep["values"]["guided"]["cycle1/completion_time"] == [g / 2 for g in GUIDED]
    assert rep["values"]["guided"]["cycle2/n_errors"] == [None] * 5  # never counted: missing, not zero
    assert rep["summary"]["guided"]["completion_time"]["median"] == 3.0
    assert rep["summary"]["unguided"]["completion_time"]["median"] == 16.0
    st = rep["stats"]["guided_vs_unguided"]["completion_time"]
    assert st == {**compare(GUIDED, UNGUIDED), "better": st["x_better"]}
    # every guided value below every unguided: U = 0, Cliff's delta = -1, exact MW p = 2 / C(10, 5)
    assert st["mann_whitney"]["u"] == 0.0 and st["cliffs_delta"] == -1.0
    assert st["mann_whitney"]["p"] == pytest.approx(2 / 252)
    # paired by participant: 5 negative differences of distinct size: exact Wilcoxon p = 2 / 2^5
    assert st["wilcoxon"]["p"] == pytest.approx(2 / 32) and st["wilcoxon"]["rank_biserial"] == -1.0
    assert st["wilcoxon"]["n_pairs"] == 5
    assert not st["x_better"]  # the paired test does not reach 0.05 with 5 participants
    assert rep["stats"]["guided_vs_unguided"]["n_actions"]["cliffs_delta"] == 0.0
    assert rep["questionnaire"]["note"].startswith("not collected: skipped (simulated participant)")
    md = (tmp_path / "report.md").read_text(encoding="utf-8")
    assert "NASA-TLX not collected: skipped (simulated participant)" in md
    assert re.search(r"\| guided_vs_unguided +\| completion_time +\|", md)
    assert json.loads((tmp_path / "report.json").read_text(encoding="utf-8"))["participants"] == [
        "P01", "P02", "P03", "P04", "P05"]
    for name in rep["figures"]:
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # carry-over table: each position holds one condition of every participant
    assert rep["by_position"]["position1"]["n"] == 5 and rep["by_position"]["position2"]["n"] == 5


def test_incomplete_participant_enters_unpaired_only(tmp_path, proto):
    for i in range(1, 5):
        _write_participant(tmp_path, f"P{i:02d}", i, proto)
    unguided_ids = [t["id"] for t in trial_plan(proto, 5) if t["condition"] == "unguided"]
    _write_participant(tmp_path, "P05", 5, proto, drop=unguided_ids)
    rep = study_report(tmp_path, figures=False)
    assert rep["values"]["unguided"]["completion_time"] == UNGUIDED[:4] + [None]
    st = rep["stats"]["guided_vs_unguided"]["completion_time"]
    assert st["mann_whitney"]["n_x"] == 5 and st["mann_whitney"]["n_y"] == 4
    assert st["wilcoxon"]["n_pairs"] == 4
    assert rep["complete"]["P05"] is False
    assert "Incomplete participants (their finished trials are included): P05" in (
        tmp_path / "report.md").read_text(encoding="utf-8")


def test_tlx_is_aggregated_when_answered(tmp_path, proto):
    for i in range(1, 4):
        tlx = {"guided": {"raw_tlx": 20.0 + i}, "unguided": {"raw_tlx": 50.0 + 2 * i}}
        _write_participant(tmp_path, f"P{i:02d}", i, proto, tlx=tlx)
    rep = study_report(tmp_path, figures=False)
    q = rep["questionnaire"]
    assert q["values"] == {"guided": [21.0, 22.0, 23.0], "unguided": [52.0, 54.0, 56.0]}
    assert q["stats"]["guided_vs_unguided"] == compare([21.0, 22.0, 23.0], [52.0, 54.0, 56.0])


def test_success_rate_is_better_when_higher(tmp_path):
    from sa_gym.study.report import _compare

    hi, lo = [1.0, 1.0, 0.9, 1.0, 0.95, 1.0, 1.0, 0.9], [0.5, 0.4, 0.6, 0.3, 0.5, 0.45, 0.2, 0.35]
    assert _compare(hi, lo, "success", 0.05)["better"] and not _compare(lo, hi, "success", 0.05)["better"]
    assert _compare(lo, hi, "completion_time", 0.05)["better"]


def test_report_errors(tmp_path, proto):
    with pytest.raises(FileNotFoundError, match="does not exist; run `sa-gym study run"):
        study_report(tmp_path / "nothing")
    with pytest.raises(ValueError, match="holds no participant"):
        study_report(tmp_path)
    _write_participant(tmp_path, "P01", 1, proto)
    other = {**SRC, "trials_per_condition": 3}
    _write_participant(tmp_path, "P02", 2, parse_protocol(other), src=other)
    with pytest.raises(ValueError, match="'P02' was run with a different protocol"):
        study_report(tmp_path)


def test_indoor_report_metrics(tmp_path):
    src = load_protocol("assistance_latency").source
    proto = parse_protocol({**src, "trials_per_condition": 1, "practice_trials": 0})
    for i in range(4):
        folder = tmp_path / f"P{i}"
        trials = [{**t, "metrics": {"success": t["condition"].startswith("confidence"), "time_s": 10.0 + i,
                                    "collisions": i, "effort": 5.0, "path_m": 2.0, "alpha": 0.0}}
                  for t in trial_plan(proto, i)]
        write_json(folder / "participant.json", {"protocol": proto.source})
        write_json(folder / "results.json", {"participant": f"P{i}", "order": list(condition_order(proto, i)),
                                             "operator": {"kind": "simulated", "profile": "novice"},
                                             "trials": trials, "complete": True})
    rep = study_report(tmp_path, figures=False)
    assert rep["reference"] == "none@0s" and set(rep["stats"]) == {
        "none@0.3s_vs_none@0s", "confidence@0s_vs_none@0s", "confidence@0.3s_vs_none@0s"}
    assert rep["values"]["confidence@0s"]["success"] == [1.0] * 4
    assert rep["values"]["none@0s"]["collisions"] == [0.0, 1.0, 2.0, 3.0]
