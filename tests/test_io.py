"""sa_gym._io: the one atomic writer (failure rule, umask, temp files of killed writers)."""

import errno
import fcntl
import os
import signal
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import numpy as np
import pytest

from sa_gym._io import atomic_write, atomic_write_stream, remove_stale_temp_files
from sa_gym.training._io import atomic_write_bytes, atomic_write_json, atomic_write_text, read_json


@pytest.fixture
def umask():
    """Set the process umask for one test, restored afterwards."""
    old = os.umask(0o022)
    os.umask(old)
    yield lambda mask: os.umask(mask)
    os.umask(old)


def _dead_pid() -> int:
    """A PID no process can have (above the kernel's pid_max)."""
    try:
        return int(Path("/proc/sys/kernel/pid_max").read_text()) + 1
    except OSError:
        return 2**22 + 1


def _others(directory: Path, keep: str) -> list[str]:
    return sorted(n for n in os.listdir(directory) if n != keep)


def test_text_bytes_and_stream_round_trip(tmp_path):
    assert atomic_write(tmp_path / "a" / "b" / "t.md", "héllo\n").read_text(encoding="utf-8") == "héllo\n"
    assert atomic_write(tmp_path / "b.bin", b"\x00\xff").read_bytes() == b"\x00\xff"
    assert atomic_write_stream(tmp_path / "s.bin", lambda f: f.write(b"abc")).read_bytes() == b"abc"
    atomic_write_json(tmp_path / "j.json", {"x": [1, 2]})
    assert read_json(tmp_path / "j.json") == {"x": [1, 2]}
    assert atomic_write_text(tmp_path / "t.txt", "t").read_text() == "t"
    assert atomic_write_bytes(tmp_path / "s2.bin", lambda f: f.write(b"z")).read_bytes() == b"z"
    assert not list(tmp_path.rglob("*.tmp"))


@pytest.mark.parametrize("mask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_written_files_honour_the_umask(tmp_path, umask, mask, mode):
    umask(mask)
    paths = [atomic_write(tmp_path / "report.md", "# r\n"),
             atomic_write_stream(tmp_path / "fig.png", lambda f: f.write(b"png")),
             atomic_write_json(tmp_path / "results.json", {})]
    atomic_write(tmp_path / "report.md", "# again\n")  # replacing a file: the new one follows the umask too
    assert [p.stat().st_mode & 0o777 for p in paths] == [mode] * 3


def test_temp_file_is_named_after_the_target_and_the_pid(tmp_path):
    seen = []
    atomic_write_stream(tmp_path / "demos.npz", lambda f: seen.append(_others(tmp_path, "demos.npz")))
    assert seen == [[f".demos.npz.{os.getpid()}.tmp"]]
    long_name = "x" * 250 + ".npz"  # a valid name whose temp name would be too long unshortened
    assert atomic_write(tmp_path / long_name, "ok").read_text() == "ok"
    assert _others(tmp_path, long_name) == ["demos.npz"]


@pytest.mark.parametrize("error", [RuntimeError("boom"), KeyboardInterrupt()])
def test_a_failed_write_removes_its_temp_file_and_keeps_the_previous_file(tmp_path, error):
    path = atomic_write(tmp_path / "results.json", "old")

    def write(f):
        f.write(b"half of the new cont")
        raise error

    with pytest.raises(type(error)):
        atomic_write_stream(path, write)
    assert path.read_text() == "old"
    assert os.listdir(tmp_path) == ["results.json"]
    with pytest.raises(type(error)):
        atomic_write_stream(tmp_path / "new.json", write)
    assert os.listdir(tmp_path) == ["results.json"]


@pytest.mark.parametrize("raised, kind", [(OSError(errno.ENOSPC, "No space left on device"), OSError),
                                          (PermissionError(errno.EACCES, "Permission denied"), PermissionError)])
def test_an_oserror_names_the_target_and_keeps_its_errno(tmp_path, raised, kind):
    path = atomic_write(tmp_path / "model.zip", b"old")

    def write(f):
        raise raised

    with pytest.raises(kind, match=r"\[Errno \d+\] .*: '.*model\.zip'$") as err:
        atomic_write_stream(path, write)
    assert err.value.errno == raised.errno and err.value.filename == str(path)
    assert err.value.__cause__ is raised
    assert path.read_bytes() == b"old" and os.listdir(tmp_path) == ["model.zip"]
    with pytest.raises(OSError, match=r"disk full \(writing '.*model\.zip'\)"):
        atomic_write_stream(path, lambda f: (_ for _ in ()).throw(OSError("disk full")))


def test_a_real_write_error_names_the_target_not_the_temp_file(tmp_path):
    """A file-size limit (EFBIG) hits the temp file mid-write, in a subprocess."""
    path = atomic_write(tmp_path / "demos.npz", b"old")
    script = textwrap.dedent(f"""
        import resource, signal
        from sa_gym._io import atomic_write
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))
        try:
            atomic_write({str(path)!r}, b"x" * 100_000)
        except OSError as e:
            print(type(e).__name__, e.errno, e.filename)
    """)
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["OSError", str(errno.EFBIG), str(path)]
    assert path.read_bytes() == b"old" and os.listdir(tmp_path) == ["demos.npz"]


def test_bad_arguments_give_clear_errors(tmp_path):
    with pytest.raises(TypeError, match=r"atomic_write\(data=...\) takes str or bytes, got int; .*atomic_write_stream"):
        atomic_write(tmp_path / "x", 123)
    with pytest.raises(TypeError, match=r"atomic_write_stream\(write=...\) must be a callable .* got str"):
        atomic_write_stream(tmp_path / "x", "text")
    with pytest.raises(TypeError, match=r"atomic_write_text\(text=...\) takes str, got bytes"):
        atomic_write_text(tmp_path / "x", b"bytes")
    with pytest.raises(IsADirectoryError, match=r"is a directory; pass a file name inside it: '.*'"):
        atomic_write(tmp_path, "x")
    (tmp_path / "file").write_text("")
    with pytest.raises(OSError, match="file"):
        atomic_write(tmp_path / "file" / "x.md", "x")  # a parent that is a file
    assert os.listdir(tmp_path) == ["file"]


def test_only_stale_temp_files_of_the_same_target_are_removed(tmp_path):
    dead, target = _dead_pid(), tmp_path / "curve.json"
    stale = [f".curve.json.{dead}.tmp", f".curve.json-2.{dead}.tmp"]
    kept = [f".curve.json.{os.getpid()}.tmp",  # this process: alive
            ".curve.json.1.tmp",  # PID 1 runs
            ".curve.json.abc.tmp", ".curve.json.tmp", "curve.json.tmp",  # not this module's names
            f".other.json.{dead}.tmp",  # another target
            f".curve.json.{dead + 1}.tmp"]  # dead PID, but its lock is held (below)
    for name in stale + kept:
        (tmp_path / name).write_bytes(b"partial")
    os.symlink(tmp_path / "elsewhere", tmp_path / f".curve.json-3.{dead}.tmp")  # not a regular file
    os.mkdir(tmp_path / f".curve.json-4.{dead}.tmp")
    kept += [f".curve.json-3.{dead}.tmp", f".curve.json-4.{dead}.tmp"]
    with open(tmp_path / f".curve.json.{dead + 1}.tmp", "rb") as held:
        fcntl.flock(held, fcntl.LOCK_EX)  # as a live writer in another PID namespace would
        removed = remove_stale_temp_files(target)
        assert sorted(p.name for p in removed) == sorted(stale)
        atomic_write(target, "[]")  # writing runs the same clean-up
    assert sorted(os.listdir(tmp_path)) == sorted(kept + ["curve.json"])


_KILLED_WRITER = """
import os, signal, sys
from sa_gym._io import atomic_write_stream
def write(f):
    f.write(b"x" * 1_000_000)
    f.flush()
    os.kill(os.getpid(), signal.SIGKILL)
atomic_write_stream(sys.argv[1], write)
"""


def test_temp_files_of_sigkilled_writers_do_not_pile_up(tmp_path):
    path = atomic_write(tmp_path / "demos.npz", b"old")
    for _ in range(2):
        proc = subprocess.Popen([sys.executable, "-c", _KILLED_WRITER, str(path)])
        assert proc.wait() == -signal.SIGKILL
        # the killed save left its temp file; the previous one was removed by this save
        assert _others(tmp_path, "demos.npz") == [f".demos.npz.{proc.pid}.tmp"]
        assert (tmp_path / f".demos.npz.{proc.pid}.tmp").stat().st_size == 1_000_000
        assert path.read_bytes() == b"old"
    atomic_write(path, b"new")
    assert os.listdir(tmp_path) == ["demos.npz"] and path.read_bytes() == b"new"


_SLOW_WRITER = """
import sys
from sa_gym._io import atomic_write_stream
def write(f):
    f.write(b"from the subprocess")
    f.flush()
    print("writing", flush=True)
    sys.stdin.readline()  # hold the write open until told to finish
atomic_write_stream(sys.argv[1], write)
"""


def test_a_live_concurrent_writer_keeps_its_temp_file(tmp_path):
    path = tmp_path / "report.md"
    proc = subprocess.Popen([sys.executable, "-c", _SLOW_WRITER, str(path)], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline() == "writing\n"
        atomic_write(path, "from the test")
        assert _others(tmp_path, "report.md") == [f".report.md.{proc.pid}.tmp"]
        assert path.read_text() == "from the test"
        proc.stdin.write("go\n")
        proc.stdin.close()
        assert proc.wait() == 0
    finally:
        proc.kill()
        proc.wait()
    assert os.listdir(tmp_path) == ["report.md"] and path.read_text() == "from the subprocess"


def test_two_threads_writing_one_target_use_two_temp_files(tmp_path):
    path, both_open = tmp_path / "summary.json", threading.Barrier(2, timeout=30)
    names, errors = [], []

    def run(text):
        def write(f):
            f.write(text.encode())
            both_open.wait()  # both temp files exist now
            names.append(_others(tmp_path, "summary.json"))
            both_open.wait()
        try:
            atomic_write_stream(path, write)
        except BaseException as exc:  # reported below
            errors.append(exc)

    threads = [threading.Thread(target=run, args=(t,)) for t in ("one", "two")]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    pid = os.getpid()
    assert names[0] == names[1] == sorted([f".summary.json.{pid}.tmp", f".summary.json-1.{pid}.tmp"])
    assert os.listdir(tmp_path) == ["summary.json"] and path.read_text() in ("one", "two")


def test_one_json_rule_for_numpy_and_non_finite_values():
    from sa_gym._io import dumps_json, to_json

    obj = {"nan": float("nan"), "np_nan": np.float64("nan"), "inf": -np.inf, 3: np.int64(4),
           "arr": np.array([1.5, np.nan]), "flag": np.bool_(True), "t": (1, 2), "p": Path("a/b")}
    assert to_json(obj) == {"nan": None, "np_nan": None, "inf": None, "3": 4, "arr": [1.5, None],
                            "flag": True, "t": [1, 2], "p": "a/b"}
    text = dumps_json(obj)
    assert "NaN" not in text and "Infinity" not in text and text.endswith("\n")
    assert to_json(object, fallback=lambda v: "<x>") == "<x>"
