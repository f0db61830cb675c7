"""Runs cannot destroy each other or themselves; the CLI reports OS errors in one line.

The output-directory lock (one run per folder, stale locks taken over), forced reruns that
fail keep the finished stage, every recorded path exists, interrupted runs say how to resume,
workers die with their parent, and read-only / full output paths give exit status 1 without
a traceback.
"""

from __future__ import annotations

import errno
import json
import os
import re
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from sa_gym import _lock
from sa_gym import reproduce as rp
from sa_gym.cli import describe_os_error, main

ALL = list(rp.STAGES)


def _fake(name, calls):
    def fn(ctx):
        calls.append(name)
        (ctx.work / "out.txt").write_text(f"{name} seed {ctx.seed}\n")
        return {"stage": name, "seed": ctx.seed}, f"# {name}"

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


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


@pytest.fixture
def holder(tmp_path):
    """Start a process that holds the lock of a folder (through the lock API); yields
    ``start(directory) -> Popen``."""
    procs = []

    def start(directory: Path, record: dict | None = None):
        code = textwrap.dedent(f"""
            import json, os, sys, time, fcntl
            from sa_gym._lock import DirectoryLock
            record = {record!r}
            if record is None:
                DirectoryLock({str(directory)!r}, command="sa-gym reproduce --out X").acquire()
            else:  # hold the flock but record another (dead) owner
                os.makedirs({str(directory)!r}, exist_ok=True)
                fd = os.open(os.path.join({str(directory)!r}, ".sa_gym.lock"), os.O_RDWR | os.O_CREAT)
                fcntl.flock(fd, fcntl.LOCK_EX)
                os.write(fd, json.dumps(record).encode())
            print("ready", flush=True)
            time.sleep(600)
        """)
        p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
        procs.append(p)
        assert p.stdout.readline().strip() == "ready"
        return p

    yield start
    for p in procs:
        p.kill()
        p.wait()


# ------------------------------------------------------------------------------ the lock
def test_second_lock_on_a_folder_is_refused_with_the_owner(tmp_path):
    with _lock.lock_directory(tmp_path / "d", command="first run") as lock:
        assert lock.held and (tmp_path / "d" / _lock.LOCK_NAME).is_file()
        record = json.loads((tmp_path / "d" / _lock.LOCK_NAME).read_text())
        assert record["pid"] == os.getpid() and record["host"] == socket.gethostname()
        with pytest.raises(_lock.DirectoryBusyError, match=rf"in use by another run \(PID {os.getpid()} .*first run"):
            _lock.DirectoryLock(tmp_path / "d").acquire()
    assert not (tmp_path / "d" / _lock.LOCK_NAME).exists()  # released: the file is gone
    with _lock.lock_directory(tmp_path / "d"):  # and can be taken again
        pass


def test_stale_lock_of_a_dead_run_is_taken_over(tmp_path):
    d = tmp_path / "d"
    d.mkdir()
    (d / _lock.LOCK_NAME).write_text(json.dumps({"pid": _dead_pid(), "host": socket.gethostname()}))
    with _lock.lock_directory(d):
        assert json.loads((d / _lock.LOCK_NAME).read_text())["pid"] == os.getpid()


def test_lock_held_by_a_leftover_of_a_dead_run_is_taken_over(tmp_path, holder):
    d = tmp_path / "d"
    holder(d, {"pid": _dead_pid(), "host": socket.gethostname(), "command": "killed run"})
    with _lock.lock_directory(d):
        assert json.loads((d / _lock.LOCK_NAME).read_text())["pid"] == os.getpid()
    # a lock recorded by a live process, or on another host, is never taken over
    other = tmp_path / "e"
    holder(other, {"pid": _dead_pid(), "host": "another-host"})
    with pytest.raises(_lock.DirectoryBusyError, match="on another-host"):
        _lock.DirectoryLock(other).acquire()


@pytest.mark.parametrize("command", [
    ["reproduce", "--size", "tiny", "--no-progress"],
    ["evaluate", "table1", "--size", "tiny", "--no-progress"],
    ["assist-eval", "--quick", "--no-progress"],
    pytest.param(["train", "excavator", "--steps", "64", "--no-progress"], marks=pytest.mark.slow),  # imports torch
])
def test_cli_refuses_a_folder_another_run_holds(tmp_path, holder, capsys, fakes, command):
    out = tmp_path / "out"
    p = holder(out)
    assert main([*command, "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert f"PID {p.pid}" in err and str(out) in err and "Traceback" not in err
    assert fakes == [] and sorted(x.name for x in out.iterdir()) == [_lock.LOCK_NAME]  # nothing touched


def test_two_reproduce_processes_one_waits_for_nothing(tmp_path, holder, fakes):
    out = tmp_path / "out"
    p = holder(out)
    with pytest.raises(_lock.DirectoryBusyError, match=f"PID {p.pid}"):
        rp.reproduce(out, size="tiny", progress=False)
    assert main(["reproduce", "--out", str(out), "--size", "tiny", "--no-progress"]) == 1


# ------------------------------------------------------------------------------ reruns
def test_failing_forced_rerun_keeps_the_finished_stage(tmp_path, fakes, monkeypatch, capsys):
    rp.reproduce(tmp_path, size="tiny", stages=["segmentation"], progress=False)
    marker = (tmp_path / "segmentation" / "done.json").read_text()
    monkeypatch.setitem(rp.STAGE_FUNCS, "segmentation", _raiser(RuntimeError("new attempt broke")))
    res = rp.reproduce(tmp_path, size="tiny", seed=5, stages=["segmentation"], force=True, progress=False)
    assert not res["ok"]
    st = res["stages"]["segmentation"]
    assert st["status"] == "done" and st["this_run"] == "failed" and "new attempt broke" in st["error"]
    assert (tmp_path / "segmentation" / "done.json").read_text() == marker
    assert (tmp_path / "segmentation" / "out.txt").read_text() == "segmentation seed 0\n"
    assert not (tmp_path / "segmentation" / "half.txt").exists()
    assert "new attempt broke" in (tmp_path / ".segmentation.partial" / "error.txt").read_text()
    assert res["segmentation"] == {"stage": "segmentation", "seed": 0}  # the kept result is reported
    # the kept stage is still reused by a plain run with its settings
    fakes.clear()
    monkeypatch.setitem(rp.STAGE_FUNCS, "segmentation", _fake("segmentation", fakes))
    again = rp.reproduce(tmp_path, size="tiny", stages=["segmentation"], progress=False)
    assert again["ok"] and fakes == [] and again["stages"]["segmentation"]["this_run"] == "reused"
    # and a forced rerun that succeeds replaces it
    assert rp.reproduce(tmp_path, size="tiny", seed=5, stages=["segmentation"], force=True, progress=False)["ok"]
    assert (tmp_path / "segmentation" / "out.txt").read_text() == "segmentation seed 5\n"
    assert not list(tmp_path.glob(".segmentation.*"))


def test_swap_interrupted_by_a_crash_is_undone(tmp_path, fakes):
    rp.reproduce(tmp_path, size="tiny", stages=["guidance"], progress=False)
    # a crash between "finished stage -> .old" and "new stage -> guidance/" (no marker yet)
    os.replace(tmp_path / "guidance", tmp_path / ".guidance.old")
    (tmp_path / "guidance").mkdir()
    (tmp_path / "guidance" / "out.txt").write_text("unfinished")
    fakes.clear()
    res = rp.reproduce(tmp_path, size="tiny", stages=["guidance"], progress=False)
    assert res["ok"] and fakes == [] and res["stages"]["guidance"]["this_run"] == "reused"
    assert (tmp_path / "guidance" / "out.txt").read_text() == "guidance seed 0\n"
    assert not (tmp_path / ".guidance.old").exists()


# ------------------------------------------------------------------------------ recorded paths
class _StandInHint(gym.Wrapper):
    """A cheap stand-in for the flash-card wrapper: obs['hint'] = target pose or zeros."""

    def __init__(self, env, mode: str = "pose"):
        super().__init__(env)
        self.mode = mode
        self.observation_space = spaces.Dict({**env.observation_space.spaces,
                                              "hint": spaces.Box(-20.0, 20.0, (4,), np.float32)})

    def _emit(self, obs, info):
        hint = np.zeros(4, np.float32) if self.mode == "none" else np.asarray(info["target_pose"], np.float32)
        return {**obs, "hint": hint}

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        return self._emit(obs, info), info

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(action)
        return self._emit(obs, info), r, term, trunc, info


def _path_like(text: str) -> bool:
    return ("/" in text and re.fullmatch(r"[\w.\-/]+", text) is not None and text not in gym.registry
            and not text.startswith(("http", "sa_gym/")))


def _strings(obj):
    if isinstance(obj, dict):
        for v in obj.values():
            yield from _strings(v)
    elif isinstance(obj, list):
        for v in obj:
            yield from _strings(v)
    elif isinstance(obj, str):
        yield obj


@pytest.mark.slow
def test_every_recorded_path_of_a_tiny_rl_stage_exists(tmp_path, monkeypatch):
    pytest.importorskip("stable_baselines3")
    import sa_gym.training as T

    monkeypatch.setitem(T.GUIDANCE_WRAPPERS, "hint",
                        T.WrapperFactory("hint", _StandInHint, retention_kwargs={"mode": "none"}))
    recipe = T.load_recipe("ppo_excavator_1cycle").replace(
        n_envs=1, hyperparameters={"n_steps": 32, "batch_size": 32, "n_epochs": 1}, eval_every=32,
        eval_episodes=1, max_episode_steps=20, total_timesteps=32)
    (tmp_path / "tiny.json").write_text(json.dumps(recipe.to_dict()))
    out = tmp_path / "out"
    params = {"rl": {"recipe": str(tmp_path / "tiny.json"), "total_timesteps": 32, "eval_every": 32,
                     "eval_episodes": 1}}
    res = rp.reproduce(out, size="tiny", stages=["rl"], progress=False, params=params)
    assert res["ok"], res["stages"]["rl"]
    files = [out / "results.json", out / "rl" / "result.json", *out.glob("rl/*/summary.json"),
             *out.glob("rl/*/seed_*/result.json")]
    assert len(files) == 6
    checked = 0
    for f in files:
        for s in _strings(json.loads(f.read_text())):
            if _path_like(s):
                assert (out / s).exists() or Path(s).exists(), f"{f.relative_to(out)} records {s!r}, which does not exist"
                assert ".partial" not in s
                checked += 1
    assert checked >= 8  # model and logs of both conditions, at least
    summary = json.loads((out / "rl" / "excavator_none" / "summary.json").read_text())
    assert summary["seeds"]["0"]["model"] == "rl/excavator_none/seed_0/model.zip"
    # a resumed stage (seeds reused) records the same paths
    assert not list(out.glob(".rl.*")) and not list(out.rglob(_lock.LOCK_NAME))


# ------------------------------------------------------------------------------ interruption
def test_interrupted_run_prints_the_command_that_resumes_it(tmp_path, fakes, monkeypatch, capsys):
    monkeypatch.setitem(rp.STAGE_FUNCS, "segmentation", _raiser(KeyboardInterrupt()))
    argv = ["reproduce", "--out", str(tmp_path / "my out"), "--size", "tiny", "--no-progress"]
    assert main(argv) == 130
    err = capsys.readouterr().err
    assert "run the same command again to resume: sa-gym reproduce --out " in err
    assert f"'{tmp_path / 'my out'}' --size tiny --no-progress" in err  # quoted, pasteable
    assert not (tmp_path / "my out" / _lock.LOCK_NAME).exists()  # the lock went with the run


def test_sigterm_is_an_interruption_too(tmp_path, fakes, monkeypatch, capsys):
    def terminated(ctx):
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(30)  # the handler interrupts the sleep
        raise AssertionError("SIGTERM did not interrupt the stage")

    monkeypatch.setitem(rp.STAGE_FUNCS, "assistance", terminated)
    before = signal.getsignal(signal.SIGTERM)
    assert main(["reproduce", "--out", str(tmp_path), "--size", "tiny", "--no-progress"]) == 128 + signal.SIGTERM
    assert "resume: sa-gym reproduce --out" in capsys.readouterr().err
    assert signal.getsignal(signal.SIGTERM) is before  # restored
    data = json.loads((tmp_path / "results.json").read_text())
    assert data["stages"]["assistance"]["this_run"] == "interrupted"
    assert data["stages"]["segmentation"]["status"] == "done"


# ------------------------------------------------------------------------------ workers
def test_watched_process_exits_when_its_parent_dies(tmp_path):
    child = ("from sa_gym._workers import watch_parent; import time; watch_parent(0.1); "
             "print('ready', flush=True); time.sleep(600)")
    parent = (f"import subprocess, sys; p = subprocess.Popen([sys.executable, '-c', {child!r}], "
              f"stdout=subprocess.PIPE, text=True); assert p.stdout.readline().strip() == 'ready'; "
              f"print(p.pid, flush=True); import time; time.sleep(600)")
    mid = subprocess.Popen([sys.executable, "-c", parent], stdout=subprocess.PIPE, text=True)
    try:
        pid = int(mid.stdout.readline())
        mid.kill()
        mid.wait()
        for _ in range(300):  # generous: the child polls every 0.1 s
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                break
            time.sleep(0.1)
        else:
            os.kill(pid, signal.SIGKILL)
            pytest.fail("the watched process outlived its parent by 30 s")
    finally:
        mid.kill()


@pytest.mark.slow
def test_joblib_workers_inside_watched_workers_watch_their_parent():
    joblib = pytest.importorskip("joblib")
    from sa_gym._workers import watched_workers

    code = textwrap.dedent("""
        import threading
        from joblib import Parallel, delayed
        from sa_gym._workers import watched_workers
        def names(i):
            return sorted(t.name for t in threading.enumerate())
        with watched_workers():
            print(all("sa_gym-parent-watch" in n for n in Parallel(n_jobs=2)(delayed(names)(i) for i in range(2))))
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "True"
    with watched_workers():  # sequential joblib calls are unaffected
        assert joblib.Parallel(n_jobs=1)(joblib.delayed(abs)(-i) for i in range(3)) == [0, 1, 2]


# ------------------------------------------------------------------------------ OS errors
def _under_a_file(tmp_path: Path, *parts: str) -> Path:
    (tmp_path / "file.txt").write_text("a regular file, not a folder")
    return tmp_path.joinpath("file.txt", *parts)


def _one_line_error(capsys, path) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert str(path) in err, err
    return err


@pytest.mark.parametrize("command, target", [
    (["reproduce", "--size", "tiny", "--no-progress", "--out"], ("sub",)),
    (["train", "excavator", "--steps", "64", "--no-progress", "--out"], ("sub",)),
    (["evaluate", "table1", "--size", "tiny", "--no-progress", "--out"], ("sub",)),
    (["collect", "--tasks", "GC", "--scenario", "cluttered", "--episodes", "1", "--no-progress", "--out"],
     ("sub", "d.npz")),
    (["map", "office", "--out"], ("sub", "m.png")),
    (["rollout", "sa_gym/GapCrossing-v0", "--episodes", "1", "--no-progress", "--save-frame"], ("sub", "f.png")),
])
def test_unwritable_output_is_one_line_and_status_1(tmp_path, capsys, fakes, monkeypatch, command, target):
    import sa_gym.data.collect as collect

    def never(*a, **k):
        raise AssertionError("recorded before checking that the output can be written")

    monkeypatch.setattr(collect, "collect_demonstrations", never)
    monkeypatch.setattr(collect, "collect_paper_dataset", never)
    path = _under_a_file(tmp_path, *target)
    assert main([*command, str(path)]) == 1
    err = _one_line_error(capsys, path)
    assert "Not a directory" in err and fakes == []


@pytest.mark.parametrize("code, reason", [(errno.ENOSPC, "No space left on device"),
                                          (errno.EROFS, "Read-only file system")])
def test_full_or_read_only_disk_names_the_users_path_not_the_temp_file(tmp_path, capsys, fakes, monkeypatch,
                                                                        code, reason):
    out = tmp_path / "results"

    def failing_write(path, data):
        tmp = Path(path).with_name(f".{Path(path).name}.x1y2.tmp")
        raise OSError(code, os.strerror(code), str(tmp))

    monkeypatch.setattr(rp, "_atomic_write", failing_write)
    monkeypatch.setattr(rp, "_write_json", lambda path, obj: failing_write(path, b""))
    assert main(["reproduce", "--out", str(out), "--size", "tiny", "--no-progress"]) == 1
    err = _one_line_error(capsys, out)
    assert reason in err and ".tmp" not in err
    # the map: the error from the figure writer names --out
    import sa_gym.envs.indoor.mapview as mapview

    png = tmp_path / "m.png"
    monkeypatch.setattr(mapview, "save_scenario_figure", lambda scenario, path, **kw: failing_write(path, b""))
    assert main(["map", "office", "--out", str(png)]) == 1
    err = _one_line_error(capsys, png)
    assert reason in err and ".tmp" not in err


def test_full_disk_inside_a_stage_stops_the_run_in_one_line(tmp_path, capsys, fakes, monkeypatch):
    def full(ctx):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(ctx.work / "fig5.png"))

    monkeypatch.setitem(rp.STAGE_FUNCS, "segmentation", full)
    out = tmp_path / "results"
    assert main(["reproduce", "--out", str(out), "--size", "tiny", "--no-progress"]) == 1
    err = _one_line_error(capsys, out)
    assert "No space left on device" in err and ".partial" not in err
    assert fakes == ["demos", "paper_tables"]  # the later stages were not started to fail the same way
    assert "No space left" in (out / "segmentation" / "error.txt").read_text()
    assert (out / "demos" / "done.json").exists() and not (out / _lock.LOCK_NAME).exists()


def test_collect_on_a_full_disk_fails_before_recording(tmp_path, capsys, monkeypatch):
    import shutil
    from collections import namedtuple

    import sa_gym.data.collect as collect

    def never(*a, **k):
        raise AssertionError("recorded on a full disk")

    monkeypatch.setattr(collect, "collect_demonstrations", never)
    monkeypatch.setattr(shutil, "disk_usage", lambda p: namedtuple("usage", "total used free")(10**9, 10**9, 0))
    out = tmp_path / "d.npz"
    assert main(["collect", "--scenario", "cluttered", "--tasks", "GC", "--out", str(out), "--no-progress"]) == 1
    assert "No space left on device" in _one_line_error(capsys, out) and not out.exists()


def test_describe_os_error():
    tmp = "/data/run/.results.json.abc.tmp"
    assert describe_os_error(OSError(errno.ENOSPC, "No space left on device", tmp), ["/data/run/results.json"]) == \
        "/data/run/results.json: No space left on device (free some space or write elsewhere)"
    assert describe_os_error(OSError(errno.EROFS, "Read-only file system", "/data/run/x/y.png"), ["/data/run"]) == \
        "/data/run: Read-only file system"
    assert describe_os_error(OSError(errno.ENOSPC, "No space left on device"), ["out"]).startswith("out: No space")
    assert describe_os_error(OSError(errno.EACCES, "Permission denied", "/etc/x"), ["/data"]) == \
        "/etc/x: Permission denied"
    # the probe file of a writability check beside an output file
    assert describe_os_error(OSError(errno.EACCES, "Permission denied", "/ro/tmpab12cd"), ["/ro/d.npz"]) == \
        "/ro/d.npz: Permission denied"
    assert describe_os_error(FileExistsError(errno.EEXIST, "File exists", "out"), ["out"]) == \
        "out: File exists (a file stands where a folder is needed)"


def test_output_suffixes_are_refused_not_ignored(tmp_path, capsys):
    assert main(["rollout", "sa_gym/GapCrossing-v0", "--save-frame", str(tmp_path / "frame.jpg")]) == 2
    assert "save_frame=" in capsys.readouterr().err and not (tmp_path / "frame.jpg").exists()
    assert main(["map", "office", "--out", str(tmp_path / "m.jpg")]) == 2
    assert "must end in .png" in capsys.readouterr().err and not (tmp_path / "m.jpg").exists()


def test_missing_input_stays_a_usage_error(tmp_path, capsys):
    assert main(["map", str(tmp_path / "nope.json"), "--out", str(tmp_path / "m.png")]) == 2
    assert "nope.json" in capsys.readouterr().err


def test_version(capsys):
    import sa_gym

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0 and capsys.readouterr().out.strip() == f"sa-gym {sa_gym.__version__}"


def test_interrupted_assist_eval_resumes_with_its_finished_cells(tmp_path, monkeypatch, capsys):
    import functools

    from sa_gym.evaluation import assistance as ae

    argv = ["assist-eval", "--size", "tiny", "--jobs", "1", "--no-progress"]
    assert main(argv + ["--out", str(tmp_path / "whole")]) == 0
    real, calls = ae._cell_unit, []

    @functools.wraps(real)
    def counted(*args, **kwargs):
        calls.append(args[0])
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(ae, "_cell_unit", counted)
    out = tmp_path / "resumed"
    assert main(argv + ["--out", str(out)]) == 130
    assert "run the same command again to resume: sa-gym assist-eval --size tiny" in capsys.readouterr().err
    assert (out / ".assist-eval.units").is_dir() and not (out / "assist_eval.json").exists()
    assert main(argv + ["--out", str(out)]) == 0
    first = calls[0]
    assert calls.count(first) == 1 and len(calls) >= 3  # the finished cell was not run again

    def cells(path):
        return json.loads((path / "assist_eval.json").read_text())["cells"]

    assert cells(out) == cells(tmp_path / "whole") and not (out / ".assist-eval.units").exists()
