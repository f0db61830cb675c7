"""sa-gym reproduce: miniature end-to-end run, resume, interruption, failure isolation, CLI."""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

import numpy as np
import pytest

from sa_gym import cli
from sa_gym import reproduce as rp
from sa_gym.cli import main

ALL = list(rp.STAGES)


def _fake(name, calls, result=None):
    """A stage function that records its call, writes a file and a figure, returns a result."""

    def fn(ctx):
        calls.append(name)
        (ctx.work / "out.txt").write_text(f"{name} seed {ctx.seed}\n")
        (ctx.work / "fig.png").write_bytes(b"\x89PNG fake")
        return (result if result is not None else {"stage": name, "seed": ctx.seed}), f"# {name}\n\n![f](fig.png)"

    return fn


def _raiser(exc):
    def fn(ctx):
        (ctx.work / "half.txt").write_text("partial")
        raise exc

    return fn


@pytest.fixture
def fakes(monkeypatch):
    calls: list[str] = []
    for name in ALL:
        monkeypatch.setitem(rp.STAGE_FUNCS, name, _fake(name, calls))
    return calls


def test_the_command_lines_executor_reaches_the_stages(monkeypatch, tmp_path):
    """``sa-gym reproduce --executor X``: the stages run inside X's block (reproduce() with
    executor=None keeps the enclosing executor instead of resetting it)."""
    from sa_gym.executors import LocalExecutor, current_executor, use_executor

    seen = []

    def stage(ctx):
        seen.append(current_executor())
        return {}, "# segmentation"

    monkeypatch.setitem(rp.STAGE_FUNCS, "segmentation", stage)
    ex = LocalExecutor()
    with use_executor(ex):
        assert rp.reproduce(tmp_path / "a", "tiny", stages="segmentation", progress=False)["ok"]
    other = LocalExecutor()
    with use_executor(ex):
        rp.reproduce(tmp_path / "b", "tiny", stages="segmentation", progress=False, executor=other)
    assert rp.reproduce(tmp_path / "c", "tiny", stages="segmentation", progress=False)["ok"]
    assert seen == [ex, other, None]
    made = []
    monkeypatch.setattr("sa_gym.executors.make_executor", lambda name, address=None: made.append(name) or ex)
    assert main(["reproduce", "--size", "tiny", "--stages", "segmentation", "--executor", "ray", "--no-progress",
                 "--out", str(tmp_path / "d")]) == 0
    assert made == ["ray"] and seen[-1] is ex


def _no_temp_files(out: Path):
    return [p for p in out.rglob("*") if p.name.endswith(".tmp")]


def test_runs_every_stage_and_writes_results_and_report(tmp_path, fakes):
    res = rp.reproduce(tmp_path, size="tiny", progress=False)
    assert res["ok"] and fakes == ALL
    data = json.loads((tmp_path / "results.json").read_text())
    for key in ("table1", "table2", "table3", "assistance", "segmentation", "guidance", "introspection", "rl",
                "machine"):
        assert key in data
    assert data["guidance"] == {"stage": "guidance", "seed": 0}
    for name in ALL:
        marker = json.loads((tmp_path / name / "done.json").read_text())
        assert marker["size"] == "tiny" and marker["seed"] == 0 and marker["stage"] == name
        assert (tmp_path / name / "out.txt").exists()
    report = (tmp_path / "report.md").read_text()
    # figures linked relative to the report, and the files exist
    links = re.findall(r"!\[[^\]]*\]\(([^)]+\.png)\)", report)
    assert len(links) == len(ALL) and all((tmp_path / link).exists() for link in links)
    assert "usable cores" in report and "numpy" in report
    assert not _no_temp_files(tmp_path) and not list(tmp_path.glob(".*.partial"))


def test_second_run_reuses_finished_stages(tmp_path, fakes, monkeypatch):
    rp.reproduce(tmp_path, size="tiny", progress=False)
    before = {n: (tmp_path / n / "done.json").read_text() for n in ALL}
    for name in ALL:
        monkeypatch.setitem(rp.STAGE_FUNCS, name, _raiser(AssertionError(f"{name} recomputed")))
    res = rp.reproduce(tmp_path, size="tiny", progress=False)
    assert res["ok"]
    assert all(res["stages"][n]["this_run"] == "reused" for n in ALL)
    assert {n: (tmp_path / n / "done.json").read_text() for n in ALL} == before


def test_interrupted_stage_leaves_no_marker_and_resumes(tmp_path, fakes, monkeypatch):
    good = rp.STAGE_FUNCS["segmentation"]
    monkeypatch.setitem(rp.STAGE_FUNCS, "segmentation", _raiser(KeyboardInterrupt()))
    with pytest.raises(KeyboardInterrupt):
        rp.reproduce(tmp_path, size="tiny", progress=False)
    assert fakes == ["demos", "paper_tables"]
    assert (tmp_path / "demos" / "done.json").exists() and (tmp_path / "paper_tables" / "done.json").exists()
    assert not (tmp_path / "segmentation").exists()  # nothing half-done in the stage folder
    assert not _no_temp_files(tmp_path)
    data = json.loads((tmp_path / "results.json").read_text())  # rebuilt, valid JSON
    assert data["stages"]["segmentation"]["this_run"] == "interrupted"
    assert data["stages"]["demos"]["status"] == "done"
    # resume: the finished stages are not called again
    monkeypatch.setitem(rp.STAGE_FUNCS, "segmentation", good)
    for name in ("demos", "paper_tables"):
        monkeypatch.setitem(rp.STAGE_FUNCS, name, _raiser(AssertionError(f"{name} recomputed")))
    fakes.clear()
    res = rp.reproduce(tmp_path, size="tiny", progress=False)
    assert res["ok"] and fakes == ["segmentation", "assistance", "guidance", "introspection", "rl"]
    assert not (tmp_path / "segmentation" / "half.txt").exists()  # the stale partial work was discarded


def test_failing_stage_is_isolated_and_reported(tmp_path, fakes, monkeypatch, capsys):
    monkeypatch.setitem(rp.STAGE_FUNCS, "assistance", _raiser(RuntimeError("no recogniser here")))
    res = rp.reproduce(tmp_path, size="tiny", progress=False)
    assert not res["ok"]
    assert fakes == ["demos", "paper_tables", "segmentation", "guidance", "introspection", "rl"]
    assert res["stages"]["assistance"]["status"] == "failed"
    assert res["assistance"] is None and res["guidance"] == {"stage": "guidance", "seed": 0}
    err = (tmp_path / "assistance" / "error.txt").read_text()
    assert "no recogniser here" in err and "Traceback" in err
    assert not (tmp_path / "assistance" / "done.json").exists()
    report = (tmp_path / "report.md").read_text()
    assert "FAILED" in report and "no recogniser here" in report
    # the CLI exits non-zero and re-runs only the failed stage
    monkeypatch.setitem(rp.STAGE_FUNCS, "assistance", _raiser(RuntimeError("still broken")))
    fakes.clear()
    assert main(["reproduce", "--out", str(tmp_path), "--size", "tiny", "--no-progress"]) == 1
    assert fakes == []
    assert "still broken" in (tmp_path / "assistance" / "error.txt").read_text()


def test_failed_dependency_skips_dependent_stage(tmp_path, fakes, monkeypatch):
    monkeypatch.setitem(rp.STAGE_FUNCS, "demos", _raiser(ValueError("collection broke")))
    res = rp.reproduce(tmp_path, size="tiny", stages="demos,paper_tables", progress=False)
    assert fakes == [] and not res["ok"]
    assert res["stages"]["paper_tables"]["this_run"] == "skipped"
    # a selected stage's unfinished dependency is added
    monkeypatch.setitem(rp.STAGE_FUNCS, "demos", _fake("demos", fakes))
    res = rp.reproduce(tmp_path, size="tiny", stages=["paper_tables"], progress=False)
    assert res["ok"] and fakes == ["demos", "paper_tables"]


def test_changed_settings_are_refused_without_force(tmp_path, fakes, monkeypatch):
    rp.reproduce(tmp_path, size="tiny", stages=["segmentation"], progress=False)
    with pytest.raises(ValueError, match=r"segmentation.*force"):
        rp.reproduce(tmp_path, size="tiny", seed=3, stages=["segmentation"], progress=False)
    with pytest.raises(ValueError, match="force"):
        rp.reproduce(tmp_path, size="quick", stages=["segmentation"], progress=False)
    res = rp.reproduce(tmp_path, size="tiny", seed=3, stages=["segmentation"], force=True, progress=False)
    assert res["ok"] and fakes == ["segmentation", "segmentation"]
    assert json.loads((tmp_path / "segmentation" / "done.json").read_text())["seed"] == 3
    assert (tmp_path / "segmentation" / "out.txt").read_text() == "segmentation seed 3\n"


def test_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="stages=.*choose from"):
        rp.reproduce(tmp_path, stages="demos,tables", progress=False)
    with pytest.raises(ValueError, match="size='huge'"):
        rp.reproduce(tmp_path, size="huge", progress=False)
    with pytest.raises(ValueError, match="seed=-1"):
        rp.reproduce(tmp_path, seed=-1, progress=False)
    with pytest.raises(ValueError, match="params has unknown stages"):
        rp.reproduce(tmp_path, params={"nope": {}}, progress=False)


def test_parser_registers_reproduce():
    parser = argparse.ArgumentParser(prog="sa-gym")
    cli.add_reproduce_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["reproduce", "--quick", "--out", "X", "--seed", "2", "--stages", "demos,rl", "--force"])
    assert (args.size, args.out, args.seed, args.stages, args.force) == ("quick", "X", 2, "demos,rl", True)
    assert parser.parse_args(["reproduce"]).size == "full"
    with pytest.raises(SystemExit):  # one size
        parser.parse_args(["reproduce", "--quick", "--size", "tiny"])
    assert args.func is cli._cmd_reproduce


def test_miniature_real_run_end_to_end(tmp_path, monkeypatch):
    """The real demos and paper-table stages at the tiny size, then a resume that must not
    recompute them."""
    res = rp.reproduce(tmp_path, size="tiny", stages=["demos", "paper_tables"], progress=False)
    assert res["ok"], res["stages"]
    assert (tmp_path / "demos" / "demos.npz").exists()
    t1 = res["table1"]
    assert set(t1) == {"0.25", "0.5", "0.75"}
    for entry in t1.values():
        assert entry["n_train"] > 0 and entry["n_clusters"] >= 1
        assert 0.0 <= entry["sogp"]["acr"] <= 1.0 and 0.0 <= entry["svm"]["acr"] <= 1.0
        assert "capacity" in entry["sogp"] and "n_support" in entry["svm"]
    assert len(res["table3"]) == 6
    for entry in res["table3"].values():
        assert 0.0 <= entry["sogp"]["entropy_mean"] <= 1.0 and "micad" in entry["svm"]
    report = (tmp_path / "report.md").read_text()
    assert "paper (Gao et al. 2016)" in report and "Table 3" in report
    units = json.loads((tmp_path / "paper_tables" / "units.json").read_text())  # the 10 fits of one map
    assert units["stage"] == "paper_tables" and [m["units"] for m in units["maps"]] == [10]
    timings = res["stages"]["paper_tables"]["timings"]
    assert timings["units"] == 10 and timings["unit_seconds"] == pytest.approx(sum(units["maps"][0]["unit_s"]))
    assert re.search(r"\| `paper_tables` \| done \| done \| [0-9.]+ \| 10, [0-9]+, [0-9]+ \|", report)
    for link in re.findall(r"!\[[^\]]*\]\(([^)]+\.png)\)", report):
        assert (tmp_path / link).exists(), link
    assert res["stages"]["rl"]["status"] == "missing" and res["rl"] is None
    for name in ("demos", "paper_tables"):
        monkeypatch.setitem(rp.STAGE_FUNCS, name, _raiser(AssertionError(f"{name} recomputed")))
    again = rp.reproduce(tmp_path, size="tiny", stages=["demos", "paper_tables"], progress=False)
    assert again["ok"] and again["table1"] == res["table1"]


@pytest.mark.slow
def test_every_real_stage_tiny(tmp_path):
    res = rp.reproduce(tmp_path, size="tiny", progress=False)
    assert res["ok"], {n: s["error"] for n, s in res["stages"].items() if s["error"]}
    g = res["guidance"]
    for cond in ("guided", "unguided"):
        for key in ("completion_time", "n_actions", "n_errors"):
            assert len(g[cond][key]) == 2 and key in g[cond]["per_cycle"]
    assert (tmp_path / "rl" / "learning_curves.png").exists()


def _unit_times_ten(unit, folder):
    Path(folder, f"ran_{unit}_{len(list(Path(folder).glob(f'ran_{unit}_*')))}").write_text("x")
    if unit == 2 and Path(folder, "interrupt").exists():
        raise KeyboardInterrupt
    return unit * 10


def test_an_interrupted_stage_resumes_with_its_finished_units(tmp_path, fakes, monkeypatch):
    from sa_gym.executors import LocalExecutor

    calls = tmp_path / "calls"
    calls.mkdir()

    def stage(ctx):
        return {"values": LocalExecutor().map(_unit_times_ten, range(4), shared={"folder": str(calls)})}, "# a"

    def ran():
        return sorted(p.name for p in calls.glob("ran_*"))

    monkeypatch.setitem(rp.STAGE_FUNCS, "assistance", stage)
    out = tmp_path / "out"
    (calls / "interrupt").write_text("")
    with pytest.raises(KeyboardInterrupt):
        rp.reproduce(out, size="tiny", stages=["assistance"], progress=False)
    assert ran() == ["ran_0_0", "ran_1_0", "ran_2_0"] and (out / ".assistance.units").is_dir()
    with pytest.raises(KeyboardInterrupt):  # other settings: the kept units are not theirs
        rp.reproduce(out, size="tiny", stages=["assistance"], progress=False, params={"assistance": {"n_seeds": 3}})
    assert ran() == ["ran_0_0", "ran_0_1", "ran_1_0", "ran_1_1", "ran_2_0", "ran_2_1"]
    with pytest.raises(KeyboardInterrupt):
        rp.reproduce(out, size="tiny", stages=["assistance"], progress=False)
    (calls / "interrupt").unlink()
    before = ran()
    res = rp.reproduce(out, size="tiny", stages=["assistance"], progress=False)
    assert res["ok"] and res["assistance"] == {"values": [0, 10, 20, 30]}
    assert sorted(set(ran()) - set(before)) == ["ran_2_3", "ran_3_0"]  # units 0 and 1 were kept
    units = json.loads((out / "assistance" / "units.json").read_text())
    assert units["maps"][0]["resumed"] == 2 and not (out / ".assistance.units").exists()


def test_kept_units_go_when_the_inputs_change_or_with_force(tmp_path, fakes, monkeypatch):
    from sa_gym.executors import LocalExecutor

    calls = tmp_path / "calls"
    calls.mkdir()

    def stage(ctx):
        return {"values": LocalExecutor().map(_unit_times_ten, range(4), shared={"folder": str(calls)})}, "# t"

    def ran(unit):
        return len(list(calls.glob(f"ran_{unit}_*")))

    monkeypatch.setitem(rp.STAGE_FUNCS, "paper_tables", stage)
    out = tmp_path / "out"
    (calls / "interrupt").write_text("")
    with pytest.raises(KeyboardInterrupt):  # demos runs first, then paper_tables stops at unit 2
        rp.reproduce(out, size="tiny", stages=["paper_tables"], progress=False)
    rp.reproduce(out, size="tiny", stages=["demos"], progress=False, force=True)  # new demonstrations
    with pytest.raises(KeyboardInterrupt):
        rp.reproduce(out, size="tiny", stages=["paper_tables"], progress=False)
    assert ran(0) == 2  # the units made from the old demonstrations were not taken
    with pytest.raises(KeyboardInterrupt):
        rp.reproduce(out, size="tiny", stages=["paper_tables"], progress=False, force=True)
    assert ran(0) == 3  # force: nothing from an earlier attempt
    (calls / "interrupt").unlink()
    assert rp.reproduce(out, size="tiny", stages=["paper_tables"], progress=False)["ok"]
    assert ran(0) == 3 and ran(3) == 1


def test_a_real_stage_resumed_gives_the_results_of_an_uninterrupted_run(tmp_path, monkeypatch):
    import functools

    from sa_gym.evaluation import guidance as gd

    whole = rp.reproduce(tmp_path / "whole", "tiny", stages="guidance", progress=False)
    real, calls = gd._novice_unit, []

    @functools.wraps(real)
    def interrupted_at_the_third(*args, **kwargs):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(gd, "_novice_unit", interrupted_at_the_third)
    with pytest.raises(KeyboardInterrupt):
        rp.reproduce(tmp_path / "resumed", "tiny", stages="guidance", progress=False)
    monkeypatch.setattr(gd, "_novice_unit", real)
    resumed = rp.reproduce(tmp_path / "resumed", "tiny", stages="guidance", progress=False)
    units = json.loads((tmp_path / "resumed" / "guidance" / "units.json").read_text())
    assert units["maps"][-1]["resumed"] == 2
    def results(r):  # the study's results, timing aside
        return {k: v for k, v in r["guidance"].items() if k != "elapsed_s"}

    assert resumed["ok"] and results(resumed) == results(whole) and "elapsed_s" in whole["guidance"]


def test_rl_work_folder_is_kept_for_resume(tmp_path, fakes, monkeypatch):
    seen = []

    def rl(ctx):
        seen.append(sorted(p.name for p in ctx.work.iterdir()))
        (ctx.work / "seed_0.done").write_text("trained")
        if len(seen) == 1:
            raise KeyboardInterrupt
        return {"ok": True}, "rl"

    monkeypatch.setitem(rp.STAGE_FUNCS, "rl", rl)
    with pytest.raises(KeyboardInterrupt):
        rp.reproduce(tmp_path, size="tiny", stages=["rl"], progress=False)
    assert not (tmp_path / "rl" / "done.json").exists()
    res = rp.reproduce(tmp_path, size="tiny", stages=["rl"], progress=False)
    assert res["ok"] and "seed_0.done" in seen[1] and res["rl"] == {"ok": True}


def test_set_values_parse():
    parse = cli.stage_setting
    assert parse("rl.seeds=0..3") == ("rl", "seeds", [0, 1, 2, 3])
    assert parse("rl.seeds=[5, 7]") == ("rl", "seeds", [5, 7])
    assert parse("rl.seeds=5,7") == ("rl", "seeds", [5, 7])
    assert parse("assistance.n_seeds=10") == ("assistance", "n_seeds", 10)
    assert parse("rl.indoor=false") == ("rl", "indoor", False)
    assert parse("rl.recipe=ppo_excavator_bc") == ("rl", "recipe", "ppo_excavator_bc")
    assert parse("guidance.alpha=0.01") == ("guidance", "alpha", 0.01)
    assert parse("rl.seeds=1..3,7, 9") == ("rl", "seeds", [1, 2, 3, 7, 9])
    assert parse("rl.seeds=-2..1") == ("rl", "seeds", [-2, -1, 0, 1])
    for bad, match in (("rl=1", "STAGE.SETTING=VALUE"), ("rl.seeds", "STAGE.SETTING=VALUE"),
                       ("tables.seeds=1", "'tables' is not a stage"), ("rl.seeds=4..2", "empty"),
                       ("rl.recipe= ", "no value")):
        with pytest.raises(argparse.ArgumentTypeError, match=match):
            parse(bad)


def test_set_changes_a_stage_and_the_report_says_so(tmp_path, fakes, capsys):
    argv = ["reproduce", "--out", str(tmp_path), "--size", "tiny", "--stages", "rl", "--no-progress",
            "--set", "rl.seeds=0..4", "--set", "rl.total_timesteps=4096"]
    assert main(argv) == 0 and fakes == ["rl"]
    marker = json.loads((tmp_path / "rl" / "done.json").read_text())
    assert marker["params"]["seeds"] == [0, 1, 2, 3, 4] and marker["params"]["total_timesteps"] == 4096
    assert rp.changed_settings("rl", marker) == {"seeds": [0, 1, 2, 3, 4], "total_timesteps": 4096}
    report = (tmp_path / "report.md").read_text()
    assert "changed from the size: `seeds` = 0..4, `total_timesteps` = 4096" in report
    results = json.loads((tmp_path / "results.json").read_text())
    assert results["stages"]["rl"]["changed_settings"]["seeds"] == [0, 1, 2, 3, 4]
    assert "changed_settings" not in results["stages"]["demos"]
    # the same settings again: reused; other settings: refused without --force, named
    fakes.clear()
    assert main(argv) == 0 and fakes == []
    capsys.readouterr()
    assert main(argv[:-2]) == 2
    err = capsys.readouterr().err
    assert "force" in err and "total_timesteps: 4096 -> 2048" in err
    assert main(argv[:-2] + ["--force"]) == 0 and fakes == ["rl"]
    assert rp.changed_settings("rl", json.loads((tmp_path / "rl" / "done.json").read_text())) == {
        "seeds": [0, 1, 2, 3, 4]}


def test_set_errors_name_the_setting(tmp_path, fakes, capsys):
    assert main(["reproduce", "--out", str(tmp_path), "--size", "tiny", "--stages", "rl", "--no-progress",
                 "--set", "rl.seedz=1"]) == 2
    err = capsys.readouterr().err
    assert "--set" in err and "'seedz'" in err and "seeds" in err and fakes == []
    with pytest.raises(SystemExit):
        main(["reproduce", "--out", str(tmp_path), "--set", "rl=1"])
    assert "STAGE.SETTING=VALUE" in capsys.readouterr().err


def test_set_values_are_checked_against_the_setting_types():
    check = rp.check_setting
    assert check("rl", "seeds", 5) == (5,)  # one value for a list setting: a one-element tuple
    assert check("rl", "seeds", [0, 1]) == (0, 1)
    assert check("rl", "seeds", [np.int64(2)]) == (2,) and type(check("rl", "seeds", [np.int64(2)])[0]) is int
    assert check("assistance", "operators", "expert") == ("expert",)
    assert check("guidance", "alpha", 1) == 1.0 and isinstance(check("guidance", "alpha", 1), float)
    assert check("rl", "eval_every", None) is None
    assert check("rl", "total_timesteps", 1e5) == 100_000 and type(check("rl", "total_timesteps", 1e5)) is int
    assert check("paper_tables", "svm", {"C": 2.0}) == {"C": 2.0}
    assert check("introspection", "loop_split", [3, 1, 2]) == (3, 1, 2)
    for stage, name, value, match in (
            ("rl", "seeds", "abc", r"rl.seeds=\"abc\" is not a list of integers"),
            ("rl", "seeds", [0, True], "rl.seeds"),
            ("rl", "total_timesteps", 1.5, "is not an integer"),
            ("rl", "indoor", "yes", "is not true or false"),
            ("rl", "total_timesteps", None, "is not an integer"),
            ("introspection", "loop_split", [3, 1], "loop_split"),
            ("paper_tables", "svm", [1], "svm"),
            ("rl", "size", "quick", "the size is --size"),
            ("rl", "seed", 3, "the master seed is --seed")):
        with pytest.raises(ValueError, match=match):
            check(stage, name, value)
    # the guidance study's own seed is a setting: it wins over the one derived from --seed
    assert rp.stage_settings("guidance", "tiny", 0, seed=5).seed == 5


def test_set_on_a_stage_not_selected_is_refused(tmp_path, fakes, capsys):
    assert main(["reproduce", "--out", str(tmp_path), "--size", "tiny", "--stages", "rl", "--no-progress",
                 "--set", "guidance.n_novices=3"]) == 2
    assert "not among --stages rl" in capsys.readouterr().err and fakes == []


def test_changed_settings_ignore_markers_of_other_versions():
    marker = {"stage": "guidance", "size": "full", "seed": 0, "params": {"preset": "full", "quick": False},
              "schema_version": rp.SCHEMA_VERSION - 1}
    assert rp.changed_settings("guidance", marker) == {}
    assert rp.changed_settings("guidance", {**marker, "schema_version": rp.SCHEMA_VERSION, "params": "x"}) == {}
