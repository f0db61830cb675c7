"""scripts/project_scaling.py: a reproduce run's measured units scheduled onto a cluster."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def ps():
    spec = importlib.util.spec_from_file_location("project_scaling", ROOT / "scripts" / "project_scaling.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _write(path: Path, obj) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(obj))


def _stage(run: Path, name: str, duration: float, maps, params=None) -> None:
    _write(run / name / "done.json", {"duration_s": duration, "params": params or {}})
    _write(run / name / "units.json", {"stage": name, "duration_s": duration, "maps": maps})


def _map(function, unit_s, *, num_cpus=1, workers=1, wall=None, desc="units"):
    return {"desc": desc, "function": function, "executor": "local", "workers": workers, "units": len(unit_s),
            "resources": {"num_cpus": num_cpus}, "wall_s": sum(unit_s) if wall is None else wall,
            "unit_s": unit_s, "peak_rss_mb": [300.0] * len(unit_s)}


@pytest.fixture
def run(tmp_path):
    _write(tmp_path / "results.json", {"machine": {"usable_cores": 2}})
    # 4 fits of 2 cores each, one at a time, plus 2 s on the driver
    _stage(tmp_path, "paper_tables", 12.0, [_map("m._paper_unit", [4.0, 3.0, 2.0, 1.0], num_cpus=2)])
    _stage(tmp_path, "assistance", 31.0, [_map("m._cell_unit", [10.0, 20.0], workers=2, wall=20.0)],
           params={"n_seeds": 5})
    # a resumed RL stage: the units of reused seeds lasted nothing; the seeds' files hold their cost
    _stage(tmp_path, "rl", 5.0, [_map("m._seed_unit", [0.01, 0.01, 0.01], wall=0.03)])
    for cond, costs in {"excavator_none": (100.0, 200.0), "excavator_hint": (300.0,)}.items():
        for s, wall in enumerate(costs):
            _write(tmp_path / "rl" / cond / f"seed_{s}" / "result.json",
                   {"wall_seconds": wall, "pretrain": {"seconds": 10.0}})
    return tmp_path


def test_longest_first_scheduling(ps):
    assert ps.makespan([], 4) == 0.0
    assert ps.makespan([3.0, 1.0, 2.0], 8) == 3.0
    assert ps.makespan([5.0, 4.0, 3.0, 3.0, 3.0], 2) == 10.0  # 5+3 | 4+3+3
    assert ps.makespan([1.0] * 10, 1) == 10.0


def test_projection_of_a_run(ps, run, tmp_path, capsys):
    out = tmp_path / "projection.json"
    assert ps.main([str(run), "--nodes", "1", "2", "--task-overhead-ms", "0", "--ray-start-s", "0",
                    "--out", str(out)]) == 0
    proj = json.loads(out.read_text())
    st = {r["stage"]: r for r in proj["stages"]}
    pt = st["paper_tables"]
    assert pt["driver_s"] == 2.0 and pt["units"] == 4 and pt["unit_seconds"] == 10.0
    assert pt["model_measured_cores_s"] == 12.0  # as it ran: one unit at a time
    assert pt["nodes"] == {"1": 6.0, "2": 6.0}  # 8 two-core slots per node: the longest fit
    a = st["assistance"]
    assert a["driver_s"] == 11.0 and a["model_measured_cores_s"] == 31.0 and a["nodes"]["1"] == 31.0
    rl = st["rl"]  # 110, 210 and 310 s, from the seeds' files
    assert rl["units"] == 3 and rl["unit_seconds"] == 630.0 and rl["longest_unit_s"] == 310.0
    assert rl["driver_s"] == pytest.approx(4.97)
    assert rl["model_measured_cores_s"] == pytest.approx(4.97 + 630.0)  # one seed at a time, as run
    assert rl["nodes"]["1"] == pytest.approx(4.97 + 310.0)
    assert proj["missing"] == ["demos", "segmentation", "guidance", "introspection"]
    text = capsys.readouterr().out
    assert "| `paper_tables` | 12 s | 12 s | 2 s | 4 | 10 s | 4 s | 6 s | 6 s |" in text
    assert "Not in this run (no finished stage with units.json): demos, segmentation" in text


def test_what_each_unit_cost(ps, run, tmp_path, capsys):
    _stage(run, "segmentation", 9.0, [_map("m._collect_unit", [1.0, 3.0], desc="demonstrations"),
                                      {**_map("m.candidate", [2.0], desc=None), "executor": "ray tune"},
                                      {**_map("m.candidate", [4.0, 6.0], desc=None), "executor": "ray tune"}])
    costs = {(u["stage"], u["desc"] or u["unit"]): u for u in ps.unit_costs(run)}
    assert costs[("paper_tables", "units")] == {
        "stage": "paper_tables", "unit": "_paper_unit", "desc": "units", "executor": "local", "num_cpus": 2,
        "count": 4, "median_s": 2.5, "min_s": 1.0, "max_s": 4.0, "peak_rss_mb": 300.0}
    tune = costs[("segmentation", "candidate")]  # the two sweeps' trials pooled
    assert (tune["count"], tune["median_s"], tune["min_s"], tune["max_s"]) == (3, 4.0, 2.0, 6.0)
    # the RL seeds per condition from their own files (the resumed units lasted 0.01 s)
    assert costs[("rl", "excavator_none seeds")]["count"] == 2
    assert costs[("rl", "excavator_none seeds")]["median_s"] == 160.0
    assert costs[("rl", "excavator_hint seeds")]["max_s"] == 310.0
    assert ("rl", "units") not in costs
    assert ps.main([str(run), "--nodes", "1"]) == 0
    assert "| `segmentation` | Ray Tune trials (`candidate`) | 3 | 1 | 4.0 s | 2.0 s - 6.0 s | 300 MB |" \
        in capsys.readouterr().out


def test_larger_studies(ps, run, tmp_path):
    out = tmp_path / "projection.json"
    assert ps.main([str(run), "--nodes", "1", "--cores-per-node", "2", "--rl-seeds", "4", "--assistance-seeds", "30",
                    "--task-overhead-ms", "0", "--ray-start-s", "0", "--out", str(out)]) == 0
    st = {r["stage"]: r for r in json.loads(out.read_text())["stages"]}
    assert st["assistance"]["unit_seconds"] == 180.0  # 10 and 20 s at 5 seeds: 60 and 120 s at 30
    assert st["assistance"]["nodes"]["1"] == 11.0 + 120.0
    # 4 seeds per condition, the measured ones repeated: 110, 210, 110, 210 and 4 x 310
    assert st["rl"]["units"] == 8 and st["rl"]["unit_seconds"] == 640.0 + 1240.0
    assert st["rl"]["nodes"]["1"] == pytest.approx(4.97 + ps.makespan([110, 210, 110, 210] + [310] * 4, 2))


def test_errors_name_the_problem(ps, run, tmp_path, capsys):
    assert ps.main([str(tmp_path / "empty")]) == 2
    assert "names no usable_cores; pass --measured-cores N" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert ps.main([str(tmp_path / "empty"), "--measured-cores", "2"]) == 2
    assert "holds no finished stage with a units.json" in capsys.readouterr().err
    with pytest.raises(SystemExit, match="num_cpus=2, more than --cores-per-node = 1"):
        ps.main([str(run), "--cores-per-node", "1"])
    with pytest.raises(SystemExit, match=r"num_cpus=2, more than the measured run's cores \(--measured-cores\) = 1"):
        ps.main([str(run), "--measured-cores", "1"])
    for bad, said in ((["--nodes", "0"], "--nodes 0: every node count must be at least 1"),
                      (["--rl-seeds", "0"], "--rl-seeds 0: must be at least 1"),
                      (["--task-overhead-ms", "-1"], "must be >= 0")):
        with pytest.raises(SystemExit):
            ps.main([str(run), *bad])
        assert said in capsys.readouterr().err


def test_each_training_map_is_scheduled_in_turn_and_a_resumed_stage_is_flagged(ps, run, tmp_path):
    _stage(run, "rl", 5.0, [_map("m._seed_unit", [0.01] * 3, wall=0.03), _map("m._seed_unit", [0.01] * 2, wall=0.02)])
    for cond, costs in {"indoor_none": (100.0,), "indoor_blend": (200.0,)}.items():
        _write(run / "rl" / cond / "seed_0" / "result.json", {"wall_seconds": costs[0], "pretrain": {}})
    _write(run / "rl" / "indoor_none" / "summary.json", {"seeds": {"0": {"skipped": True}}})
    out = tmp_path / "projection.json"
    assert ps.main([str(run), "--nodes", "64", "--task-overhead-ms", "0", "--out", str(out)]) == 0
    rl = {r["stage"]: r for r in json.loads(out.read_text())["stages"]}["rl"]
    # the excavator seeds (longest 310 s), then the indoor ones (longest 200 s): not side by side
    assert rl["nodes"]["64"] == pytest.approx(5.0 - 0.05 + 310.0 + 200.0)
    assert rl["units"] == 5 and rl["resumed"] == 1 and "resumed with 1 units of an earlier attempt" in rl["note"]
    # each map projected alone: the indoor seeds' part of the stage, without the driver's
    maps = {m["desc"]: m for m in rl["maps"]}
    assert maps["indoor seeds"]["units"] == 2 and maps["indoor seeds"]["nodes"]["64"] == pytest.approx(200.0)
    assert maps["indoor seeds"]["model_measured_cores_s"] == pytest.approx(300.0)  # one at a time, as run
    assert sum(m["nodes"]["64"] for m in rl["maps"]) + rl["driver_s"] == pytest.approx(rl["nodes"]["64"])


def test_ray_tune_trials_hold_their_slot_longer(ps, run, tmp_path):
    tune = {**_map("m.candidate", [1.0, 1.0, 1.0, 1.0], wall=6.0), "executor": "ray tune", "workers": None}
    _stage(run, "segmentation", 6.0, [tune])
    out = tmp_path / "projection.json"
    assert ps.main([str(run), "--nodes", "1", "--tune-trial-s", "2", "--task-overhead-ms", "0",
                    "--out", str(out)]) == 0
    seg = {r["stage"]: r for r in json.loads(out.read_text())["stages"]}["segmentation"]
    assert seg["model_measured_cores_s"] == 6.0  # 4 trials of 1 + 2 s on 2 cores, as measured
    assert seg["nodes"]["1"] == 3.0  # 16 slots: one trial


def test_an_rl_stage_still_training_is_costed_from_its_finished_seeds(ps, tmp_path, capsys):
    _write(tmp_path / "results.json", {"machine": {"usable_cores": 2}})
    _stage(tmp_path, "guidance", 3.0, [_map("m._novice_unit", [1.0, 1.0])])
    for cond, costs in {"excavator_none": (40.0, 80.0), "excavator_hint": (60.0,)}.items():
        for s, wall in enumerate(costs):
            _write(tmp_path / ".rl.partial" / cond / f"seed_{s}" / "result.json", {"wall_seconds": wall})
    (tmp_path / ".rl.partial" / "excavator_hint" / "seed_1").mkdir()  # training: no result yet
    out = tmp_path / "projection.json"
    assert ps.main([str(tmp_path), "--nodes", "1", "--rl-seeds", "3", "--task-overhead-ms", "0",
                    "--out", str(out)]) == 0
    rl = {r["stage"]: r for r in json.loads(out.read_text())["stages"]}["rl"]
    assert rl["measured_s"] is None and rl["driver_s"] == 0.0
    assert rl["units"] == 6 and rl["unit_seconds"] == 40 + 80 + 40 + 3 * 60  # 3 seeds each, repeated
    assert rl["model_measured_cores_s"] == ps.makespan([40, 80, 40, 60, 60, 60], 2)
    assert "still training, from the seeds finished so far (excavator_hint: 1, excavator_none: 2)" in rl["note"]
    text = capsys.readouterr().out
    assert "| `rl` | excavator_none seeds (`_seed_unit`) | 2 | 1 | 60 s | 40 s - 80 s | - |" in text
    assert "| **all** | 3 s (finished stages) |" in text
