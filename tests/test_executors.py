"""The executor seam (:mod:`sa_gym.executors`): local and Ray give the same results in unit order;
a failing unit is reported while the others finish; a killed Ray worker is retried; Ctrl-C
cancels the outstanding tasks; a tiny study's ``results.json`` is the same under both.

The Ray part runs against one real local Ray instance (2 CPUs) per module and is skipped
when Ray is not installed (``pip install -e ".[ray]"``)."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from sa_gym.executors import (Executor, LocalExecutor, RayExecutor, UnitFailure, UnitsFailed, current_executor,
                              default_executor, make_executor, record_units, resume_units, use_executor)

#: keys of results.json that hold durations, dates or the machine: they differ between any two runs
TIMING_KEYS = ("seconds", "fit_seconds", "duration_s", "elapsed_s", "generated", "machine", "timings")


def square_plus(unit, offset=0):
    return unit * unit + offset


def fails_on_three(unit, offset=0):
    if unit == 3:
        raise ValueError(f"unit {unit} is broken")
    return unit + offset


def record_and_fail_on_one(unit, folder):
    Path(folder, f"ran_{unit}").write_text("x")
    if unit == 1:
        raise RuntimeError("deterministic failure")
    return unit


def die_once(unit, marker_dir):
    """Kill this worker process on the unit's first attempt (a marker file remembers it)."""
    marker = Path(marker_dir, f"attempt_{unit}")
    if not marker.exists():
        marker.write_text(str(os.getpid()))
        os.kill(os.getpid(), signal.SIGKILL)
    return {"unit": unit, "value": unit * 10}


def sleep_long(unit):
    time.sleep(60)
    return unit


# ------------------------------------------------------------------------------------- local
@pytest.mark.parametrize("n_jobs", [1, 2])
def test_local_map_is_in_unit_order_with_shared(n_jobs):
    assert LocalExecutor(n_jobs).map(square_plus, range(6), shared={"offset": 1}) == [1, 2, 5, 10, 17, 26]


@pytest.mark.parametrize("n_jobs", [1, 2])
def test_local_failure_is_reported_after_the_others_finish(n_jobs, tmp_path):
    with pytest.raises(UnitsFailed, match=r"1 of 3 units failed: unit 1 \(1\): RuntimeError: deterministic") as err:
        LocalExecutor(n_jobs).map(record_and_fail_on_one, range(3), shared={"folder": str(tmp_path)})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ran_0", "ran_1", "ran_2"]
    assert err.value.results[0] == 0 and err.value.results[2] == 2
    assert isinstance(err.value.results[1], UnitFailure) and "Traceback" in err.value.failures[0].traceback


@pytest.mark.parametrize("n_jobs", [1, 2])
def test_default_executor_stops_at_the_first_failure_with_its_own_exception(n_jobs, tmp_path):
    """A study's default (no executor given): the unit's own exception, the later units not run."""
    ex = default_executor(n_jobs)
    assert ex.fail_fast and ex.n_jobs == n_jobs
    with pytest.raises(ValueError, match="unit 3 is broken"):
        ex.map(fails_on_three, range(5))
    if n_jobs == 1:
        with pytest.raises(RuntimeError, match="deterministic failure"):
            ex.map(record_and_fail_on_one, range(3), shared={"folder": str(tmp_path)})
        assert sorted(p.name for p in tmp_path.iterdir()) == ["ran_0", "ran_1"]
    assert ex.map(square_plus, range(4), shared={"offset": 1}, progress=True, desc="units") == [1, 2, 5, 10]
    assert isinstance(ex.map(fails_on_three, range(5), on_error="collect")[3], UnitFailure)
    with use_executor(LocalExecutor()) as current:
        assert default_executor(n_jobs) is current


def test_cli_reports_failed_units_one_line_each(monkeypatch, capsys, tmp_path):
    import sa_gym.cli as cli

    def fails(args):
        return LocalExecutor().map(fails_on_three, range(5))

    monkeypatch.setattr(cli, "_cmd_assist_eval", fails)
    assert cli.main(["assist-eval", "--size", "tiny", "--out", str(tmp_path)]) == 2  # a ValueError: bad input
    err = capsys.readouterr().err
    assert "error: 1 of 5 units failed:\n  unit 3 (3): ValueError: unit 3 is broken" in err
    assert "Traceback" not in err


def sleep_for(unit):
    time.sleep(unit)
    return unit


def maps_inside(unit):
    """A unit that runs a map of its own (part of this unit's duration, not recorded apart)."""
    return sum(LocalExecutor().map(sleep_for, [unit, unit]))


def _check_record(maps, durations, executor, resources=None):
    assert [m["units"] for m in maps] == [len(durations)]
    m = maps[0]
    assert m["executor"] == executor and m["desc"] == "units" and m["function"].endswith(".sleep_for")
    assert m["resources"] == (resources or {})
    assert len(m["unit_s"]) == len(durations)
    for got, slept in zip(m["unit_s"], durations):  # a unit lasts at least its sleep
        assert got >= slept
    assert m["wall_s"] >= max(durations)
    assert len(m["peak_rss_mb"]) == len(durations) and all(mb > 10 for mb in m["peak_rss_mb"])


@pytest.mark.parametrize("n_jobs", [1, 2])
@pytest.mark.parametrize("fail_fast", [False, True])
def test_record_units_gives_each_units_duration(n_jobs, fail_fast):
    durations = [0.05, 0.0, 0.2]
    with record_units() as maps:
        LocalExecutor(n_jobs, fail_fast=fail_fast).map(sleep_for, durations, desc="units",
                                                       resources={"num_cpus": 2})
    _check_record(maps, durations, "local", {"num_cpus": 2})
    with record_units() as inner:
        assert LocalExecutor(n_jobs).map(maps_inside, [0.05, 0.1]) == [0.1, 0.2]
    assert [m["units"] for m in inner] == [2] and inner[0]["unit_s"][1] >= 0.2  # the inner maps are the unit's
    with record_units() as failed:
        LocalExecutor(n_jobs).map(fails_on_three, range(5), on_error="collect")
    assert failed[0]["units"] == 5 and all(t is not None for t in failed[0]["unit_s"])
    with record_units() as closed:
        pass
    assert LocalExecutor(n_jobs).map(square_plus, range(3)) == [0, 1, 4] and closed == []  # recorded in a block only


def counted(unit, folder, stop_at=None):
    """``unit * 10``, leaving a file per run of a unit; raises at ``stop_at`` while its flag exists."""
    Path(folder, f"ran_{unit}_{len(list(Path(folder).glob(f'ran_{unit}_*')))}").write_text("x")
    if unit == stop_at and Path(folder, "stop").exists():
        raise KeyboardInterrupt if Path(folder, "stop").read_text() == "interrupt" else RuntimeError("stopped")
    return {"unit": unit, "value": unit * 10}


def _runs(folder):
    return sorted(p.name for p in Path(folder).glob("ran_*"))


@pytest.mark.parametrize("n_jobs", [1, 2])
def test_resume_units_takes_the_finished_units_again(n_jobs, tmp_path):
    calls, kept = tmp_path / "calls", tmp_path / "kept"
    calls.mkdir()
    (calls / "stop").write_text("error")
    expected = [{"unit": u, "value": u * 10} for u in range(5)]
    with resume_units(kept):  # the study's default executor stops at unit 3
        with pytest.raises(RuntimeError, match="stopped"):
            default_executor(n_jobs).map(counted, range(5), shared={"folder": str(calls), "stop_at": 3})
    if n_jobs == 1:
        assert _runs(calls) == ["ran_0_0", "ran_1_0", "ran_2_0", "ran_3_0"]
    (calls / "stop").unlink()
    before = set(_runs(calls))
    with resume_units(kept), record_units() as maps:
        assert default_executor(n_jobs).map(counted, range(5), shared={"folder": str(calls), "stop_at": 3}) == expected
    again = sorted({n.split("_")[1] for n in set(_runs(calls)) - before})
    # in this process every unit before the failed one was kept; joblib may raise before it has
    # handed back finished units, which then run again
    assert again == ["3", "4"] if n_jobs == 1 else {"3", "4"} <= set(again)
    assert maps[0]["resumed"] == 5 - len(again) and all(t is not None for t in maps[0]["unit_s"])
    shared = {"folder": str(calls), "stop_at": 3}
    with resume_units(kept):  # everything kept: nothing runs
        assert LocalExecutor(n_jobs).map(counted, range(5), shared=shared) == expected
    assert len(_runs(calls)) == len(before) + len(again)
    before = set(_runs(calls))
    with resume_units(kept):  # other units at the same places run again
        assert LocalExecutor(n_jobs).map(counted, [7, 0, 2], shared=shared) == [
            {"unit": 7, "value": 70}, {"unit": 0, "value": 0}, {"unit": 2, "value": 20}]
    assert sorted(n.split("_")[1] for n in set(_runs(calls)) - before) == ["0", "7"]  # unit 2: at its place


def test_resume_units_keeps_what_finished_before_ctrl_c_and_not_the_failures(tmp_path):
    calls, kept = tmp_path / "calls", tmp_path / "kept"
    calls.mkdir()
    (calls / "stop").write_text("interrupt")
    with resume_units(kept), pytest.raises(KeyboardInterrupt):
        LocalExecutor().map(counted, range(4), shared={"folder": str(calls), "stop_at": 2})
    (calls / "stop").write_text("error")
    with resume_units(kept):  # units 0 and 1 kept; 2 fails (not kept), 3 runs
        out = LocalExecutor().map(counted, range(4), shared={"folder": str(calls), "stop_at": 2}, on_error="collect")
    assert isinstance(out[2], UnitFailure) and out[3] == {"unit": 3, "value": 30}
    (calls / "stop").unlink()
    with resume_units(kept):
        assert LocalExecutor().map(counted, range(4), shared={"folder": str(calls), "stop_at": 2})[2] == {
            "unit": 2, "value": 20}
    assert _runs(calls) == ["ran_0_0", "ran_1_0", "ran_2_0", "ran_2_1", "ran_2_2", "ran_3_0"]
    for _ in range(2):  # two maps of a block are kept apart: the second runs its own unit 5, once
        with resume_units(tmp_path / "two"):
            for _ in range(2):
                assert LocalExecutor().map(counted, [5], shared={"folder": str(calls)}) == [{"unit": 5, "value": 50}]
    assert [n for n in _runs(calls) if n.startswith("ran_5")] == ["ran_5_0", "ran_5_1"]


def unpicklable_result(unit):
    return (lambda: unit) if unit == 1 else unit


def test_resume_units_takes_a_unit_only_for_the_same_function_and_identity(tmp_path):
    calls, kept = tmp_path / "calls", tmp_path / "kept"
    calls.mkdir()

    def run(identity=None):
        with resume_units(kept, identity):
            return LocalExecutor().map(counted, [0], shared={"folder": str(calls)})

    assert not kept.exists()  # nothing is written before a unit is kept
    run()
    run()
    assert _runs(calls) == ["ran_0_0"] and (kept / "identity.json").exists()
    run(identity={"size": "tiny"})  # another identity: the folder is emptied
    run(identity={"size": "tiny"})
    assert _runs(calls) == ["ran_0_0", "ran_0_1"]
    with resume_units(kept, {"size": "tiny"}):  # another function at the same place of the block
        assert LocalExecutor().map(square_plus, [0], shared={"offset": 1}) == [1]
    with resume_units(tmp_path / "other"), pytest.warns(RuntimeWarning, match="cannot be pickled"):
        out = LocalExecutor().map(unpicklable_result, range(3))
    assert out[0] == 0 and out[1]() == 1 and out[2] == 2  # the study goes on; only units 0 and 2 are kept
    assert sorted(p.name for p in (tmp_path / "other").glob("map_*/*.pkl")) == ["unit_00000.pkl", "unit_00002.pkl"]


def test_record_units_covers_local_sweeps():
    from sa_gym.executors import tune_grid

    with record_units() as maps:
        assert tune_grid(sleep_for, [0.05, 0.1], desc="units") == [0.05, 0.1]
    _check_record(maps, [0.05, 0.1], "local")


def test_local_collect_puts_the_failure_in_its_place():
    out = LocalExecutor().map(fails_on_three, range(5), on_error="collect")
    assert [r for i, r in enumerate(out) if i != 3] == [0, 1, 2, 4]
    assert isinstance(out[3], UnitFailure) and out[3].index == 3 and "unit 3 is broken" in out[3].error


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="on_error='ignore' must be 'raise'"):
        LocalExecutor().map(square_plus, [1], on_error="ignore")
    with pytest.raises(ValueError, match="n_jobs=0 must be a positive integer"):
        LocalExecutor(0)
    with pytest.raises(ValueError, match="n_jobs=2.0 must be a positive integer"):
        LocalExecutor(2.0)
    assert LocalExecutor(np.int64(2)).n_jobs == 2
    with pytest.raises(ValueError, match="executor='dask' is unknown; choose from"):
        make_executor("dask")
    with pytest.raises(ValueError, match="address='auto' is a Ray option"):
        make_executor("local", "auto")
    with pytest.raises(ValueError, match="ray address='nohost' must be 'auto' or 'HOST:PORT'"):
        make_executor("ray", "nohost")
    with pytest.raises(ValueError, match="max_retries=-1 must be an integer >= 0"):
        RayExecutor(max_retries=-1)
    with pytest.raises(TypeError, match="must be an Executor"):
        with use_executor("ray"):
            pass


def test_use_executor_sets_the_current_one():
    assert current_executor() is None
    ex = LocalExecutor()
    with use_executor(ex):
        assert current_executor() is ex
    assert current_executor() is None
    assert isinstance(make_executor("local"), Executor) and make_executor("ray", "10.0.0.1:6379").address


def test_cli_executor_options(tmp_path):
    from sa_gym.cli import build_parser, executor_context, main

    for cmd in (["reproduce"], ["train", "excavator"], ["evaluate", "guidance"], ["assist-eval"]):
        args = build_parser().parse_args(cmd + ["--executor", "ray", "--ray-address", "auto"])
        assert (args.executor, args.ray_address) == ("ray", "auto")
        assert build_parser().parse_args(cmd).executor == "local"
    with executor_context(build_parser().parse_args(["reproduce"])):
        assert current_executor() is None  # local: each study keeps its own default
    assert main(["assist-eval", "--ray-address", "auto", "--size", "tiny", "--out", str(tmp_path)]) == 2


# --------------------------------------------------------------------------------------- ray
@pytest.fixture(scope="module")
def ray_executor():
    pytest.importorskip("ray", reason="the Ray executor needs the ray extra: pip install -e '.[ray]'")
    import ray

    os.environ.setdefault("MUJOCO_GL", "egl")
    ex = RayExecutor(num_cpus=2)
    ex.start()
    assert ray.is_initialized()
    yield ex
    ex.close()
    assert not ray.is_initialized()


def test_ray_map_matches_local_and_puts_shared_once(ray_executor, monkeypatch):
    import ray

    puts = []
    real_put = ray.put
    monkeypatch.setattr(ray, "put", lambda v, **kw: puts.append(v) or real_put(v, **kw))
    assert ray_executor.map(square_plus, range(8), shared={"offset": 3}) == LocalExecutor().map(
        square_plus, range(8), shared={"offset": 3})
    assert puts == [3]  # one object in the store for eight tasks


def test_ray_records_each_units_duration_on_its_worker(ray_executor):
    durations = [0.1, 0.0, 0.3]
    with record_units() as maps:
        assert ray_executor.map(sleep_for, durations, desc="units") == durations
    _check_record(maps, durations, "ray", {"num_cpus": 1})


def test_ray_resumes_the_finished_units(ray_executor, tmp_path):
    calls, kept = tmp_path / "calls", tmp_path / "kept"
    calls.mkdir()
    (calls / "stop").write_text("error")
    with resume_units(kept):
        out = ray_executor.map(counted, range(4), shared={"folder": str(calls), "stop_at": 1}, on_error="collect")
    assert isinstance(out[1], UnitFailure)
    (calls / "stop").unlink()
    with resume_units(kept), record_units() as maps:
        assert ray_executor.map(counted, range(4), shared={"folder": str(calls), "stop_at": 1}) == [
            {"unit": u, "value": u * 10} for u in range(4)]
    assert _runs(calls) == ["ran_0_0", "ran_1_0", "ran_1_1", "ran_2_0", "ran_3_0"] and maps[0]["resumed"] == 3


def test_ray_failure_is_reported_while_the_others_finish(ray_executor, tmp_path):
    out = ray_executor.map(fails_on_three, range(5), on_error="collect")
    assert [r for i, r in enumerate(out) if i != 3] == [0, 1, 2, 4]
    assert isinstance(out[3], UnitFailure) and "ValueError: unit 3 is broken" in out[3].error
    with pytest.raises(UnitsFailed, match="unit 1 \\(1\\): RuntimeError: deterministic failure"):
        ray_executor.map(record_and_fail_on_one, range(3), shared={"folder": str(tmp_path)})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ran_0", "ran_1", "ran_2"]


def test_ray_killed_worker_is_retried_with_the_same_result(ray_executor, tmp_path):
    out = ray_executor.map(die_once, range(3), shared={"marker_dir": str(tmp_path)})
    assert out == [{"unit": u, "value": u * 10} for u in range(3)]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["attempt_0", "attempt_1", "attempt_2"]
    no_retry = RayExecutor(max_retries=0)  # joins the running instance
    out = no_retry.map(die_once, [7], shared={"marker_dir": str(tmp_path)}, on_error="collect")
    assert isinstance(out[0], UnitFailure) and "died" in out[0].error.lower()


def test_ray_ctrl_c_cancels_the_outstanding_tasks(ray_executor, monkeypatch):
    import ray

    cancelled = []
    real_cancel = ray.cancel
    monkeypatch.setattr(ray, "cancel", lambda ref, **kw: cancelled.append(ref) or real_cancel(ref, **kw))

    def interrupted(*a, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(ray, "wait", interrupted)
    with pytest.raises(KeyboardInterrupt):
        ray_executor.map(sleep_long, range(2))
    monkeypatch.undo()
    assert len(cancelled) == 2
    for ref in cancelled:
        with pytest.raises((ray.exceptions.TaskCancelledError, ray.exceptions.WorkerCrashedError)):
            ray.get(ref, timeout=30)


def _results(path: Path) -> dict:
    def strip(o):
        if isinstance(o, dict):
            return {k: strip(v) for k, v in o.items() if k not in TIMING_KEYS}
        if isinstance(o, list):
            return [strip(v) for v in o]
        return o

    return strip(json.loads(path.read_text()))


def test_tiny_study_results_are_the_same_under_local_and_ray(ray_executor, tmp_path):
    from sa_gym.reproduce import reproduce

    local = reproduce(tmp_path / "local", "tiny", stages="guidance", progress=False)
    on_ray = reproduce(tmp_path / "ray", "tiny", stages="guidance", progress=False, executor=ray_executor)
    assert local["ok"] and on_ray["ok"]
    a, b = _results(tmp_path / "local" / "results.json"), _results(tmp_path / "ray" / "results.json")
    assert a["guidance"]["guided"]["completion_time"]  # the study ran
    assert a == b
    assert (_results(tmp_path / "local" / "guidance" / "guidance.json")
            == _results(tmp_path / "ray" / "guidance" / "guidance.json"))


def test_segmentation_units_on_ray_give_the_same_results(ray_executor, tmp_path):
    """The demonstrations per variant and every (map, variant) segmentation as Ray units."""
    from sa_gym.evaluation.segmentation import evaluate_segmentation

    kw = dict(variants=("one_cycle_30s", "two_cycles_30s"), feature_maps=("paper", "levers"))
    local = evaluate_segmentation(tmp_path / "local", "tiny", **kw)
    with use_executor(ray_executor):
        on_ray = evaluate_segmentation(tmp_path / "ray", "tiny", **kw)
    def strip(r):  # as JSON text: a one-cycle variant's re-identification rate is NaN
        return json.dumps({**r, "elapsed_s": None, "maps": {
            m: {k: v for k, v in x.items() if k != "throughput_samples_per_s"} for m, x in r["maps"].items()}})

    assert set(local["maps"]) == {"paper", "levers"} and len(local["maps"]["levers"]["variants"]) == 2
    assert strip(local) == strip(on_ray)
    assert local["figures"] == on_ray["figures"] == ["fig5_paper.png", "fig7_paper.png", "fig5_levers.png",
                                                     "fig7_levers.png"]


def test_active_learning_units_on_ray_give_the_same_loop(ray_executor):
    """The loop's data and its seed x known pair units (one pair with two new tasks) on Ray."""
    from sa_gym.evaluation import introspection as intro

    kw = dict(seeds=[2], config="tiny", split=(1, 1, 1), budget=1, combos=7, assist_episodes=1, max_episode_steps=30)
    local = intro.active_learning(**kw)
    with use_executor(ray_executor):
        on_ray = intro.active_learning(**kw)
    assert [(u["known"], u["new"]) for u in local["units"]][-1] == (["DC", "OI"], "OB")  # DC+OI's second new task
    assert json.dumps(local) == json.dumps(on_ray)


# ------------------------------------------------------------------------------- ray cluster
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_ray_start_head_and_ray_address(tmp_path):
    """``ray start --head`` in its own process, the study run from the command line with
    ``--ray-address``: the same results.json as the local run."""
    pytest.importorskip("ray", reason="needs the ray extra")
    ray_bin = Path(sys.executable).with_name("ray")
    port = _free_port()
    # token authentication off for this single-machine cluster (a real one shares the token)
    env = {**os.environ, "MUJOCO_GL": "egl", "RAY_AUTH_MODE": "disabled"}
    head = subprocess.Popen([str(ray_bin), "start", "--head", f"--port={port}", "--num-cpus=2", "--block",
                             "--include-dashboard=false"], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        time.sleep(15)  # the head's GCS and raylet come up
        assert head.poll() is None, head.stdout.read().decode()[-2000:]
        cli = [sys.executable, "-m", "sa_gym", "reproduce", "--size", "tiny", "--stages", "guidance", "--no-progress"]
        subprocess.run(cli + ["--out", str(tmp_path / "local")], env=env, check=True)
        subprocess.run(cli + ["--out", str(tmp_path / "ray"), "--executor", "ray", "--ray-address",
                              f"127.0.0.1:{port}"], env=env, check=True)
        assert _results(tmp_path / "local" / "results.json") == _results(tmp_path / "ray" / "results.json")
    finally:
        head.send_signal(signal.SIGTERM)  # --block: the head stops its own processes
        try:
            head.wait(60)
        except subprocess.TimeoutExpired:
            head.kill()


# ------------------------------------------------------------------------------ Ray Tune sweeps
def test_tune_grid_local_and_ray_give_the_same_results(ray_executor):
    from sa_gym.executors import tune_grid

    cands = [{"a": 1}, {"a": 2}, {"a": 5}]
    local = tune_grid(sweep_candidate, cands, shared={"scale": 0.5, "config": "c"})  # "config" is a name Tune uses
    assert local == tune_grid(sweep_candidate, cands, shared={"scale": 0.5, "config": "c"}, backend="ray")
    assert [r["value"] for r in local] == [0.5, 1.0, 2.5]
    with record_units() as maps:
        tune_grid(sleep_for, [0.05, 0.1], desc="units", backend="ray")
    _check_record(maps, [0.05, 0.1], "ray tune", {"cpu": 1})
    with pytest.raises(ValueError, match="backend='dask' must be one of"):
        tune_grid(sweep_candidate, cands, backend="dask")


def sweep_candidate(candidate, scale, config=None):
    return {"value": candidate["a"] * scale, "name": f"a={candidate['a']}", "config": config}


@pytest.mark.slow
def test_segmenter_search_on_ray_tune_chooses_the_same_settings(ray_executor):
    from sa_gym.evaluation import segmentation as sg

    tuning = {"one_cycle_30s": sg.collect_expert_demos("one_cycle_30s", 1, 0, progress=False)}
    grid = {"length_scale": (1.0, 4.0), "min_segment": (0, 5)}
    best_l, table_l = sg.tune_segmenter("paper", tuning, grid=grid)
    best_r, table_r = sg.tune_segmenter("paper", tuning, grid=grid, backend="ray")
    assert best_l == best_r
    assert json.dumps(table_l) == json.dumps(table_r)
    assert len(table_l) == 4 and table_l[0]["objective"] >= table_l[-1]["objective"]


@pytest.mark.slow
def test_confidence_tuning_on_ray_tune_chooses_the_same_ramp(ray_executor):
    from sa_gym.evaluation.assistance import AssistEvalConfig, fit_assistance_models, tune_confidence

    cfg = AssistEvalConfig.preset("tiny")
    recognizer, _, _ = fit_assistance_models(cfg)
    grid = ({"measure": "probability", "low": 0.1, "high": 0.4}, {"measure": "entropy", "low": 0.3, "high": 0.75})
    kw = dict(grid=grid, operators=("novice",), n_seeds=1, progress=False)
    local = tune_confidence(recognizer, cfg, **kw)
    on_ray = tune_confidence(recognizer, cfg, backend="ray", **kw)
    assert local["best"] == on_ray["best"]
    assert json.dumps(local) == json.dumps(on_ray)


@pytest.mark.slow
def test_rl_seeds_on_ray_give_the_same_runs(ray_executor, tmp_path):
    """The reproduce ``rl`` stage with conditions x seeds as Ray units: the same results.json
    (curves, final evaluations) as the local run; the driver wrote the summaries."""
    from sa_gym.reproduce import reproduce

    assert reproduce(tmp_path / "local", "tiny", stages="rl", progress=False)["ok"]
    assert reproduce(tmp_path / "ray", "tiny", stages="rl", progress=False, executor=ray_executor)["ok"]
    a, b = _results(tmp_path / "local" / "results.json"), _results(tmp_path / "ray" / "results.json")
    for cond in ("unguided", "guided"):
        for run in (a, b):  # the per-seed training speed is a timing figure too
            for seed in run["rl"]["excavator"][cond]["seeds"].values():
                seed.pop("steps_per_second")
                seed.pop("wall_seconds", None)
                seed.pop("eval_seconds", None)
    assert a["rl"]["excavator"]["guided"]["seeds"]  # trained
    assert a == b
    assert (tmp_path / "ray" / "rl" / "excavator_hint" / "summary.json").exists()


@pytest.mark.slow
def test_paper_table_repetitions_on_ray_give_the_same_tables(ray_executor, tmp_path):
    """Table 1's test fractions and Table 3's training pairs as Ray units: the same tables."""
    from sa_gym.reproduce import reproduce

    assert reproduce(tmp_path / "local", "tiny", stages="paper_tables", progress=False)["ok"]
    assert reproduce(tmp_path / "ray", "tiny", stages="paper_tables", progress=False, executor=ray_executor)["ok"]
    a, b = _results(tmp_path / "local" / "results.json"), _results(tmp_path / "ray" / "results.json")
    assert a["table1"] and a["table3"]
    assert a == b
