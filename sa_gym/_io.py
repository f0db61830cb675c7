"""File writing shared by the whole package: one atomic writer, one JSON rule (:func:`to_json`:
NumPy types as Python ones, NaN and inf as ``null``), :func:`save_figure`,
:func:`check_writable` and :func:`format_table` (the Markdown tables of every report).

Every file sa_gym writes goes through :func:`atomic_write_stream` (:func:`atomic_write` for text
and bytes calls it). The rules:

* **Atomic.** The data goes to a temporary file beside the target, ``.NAME.<pid>.tmp``
  (``.NAME-<k>.<pid>.tmp`` when that name is taken; ``NAME`` is shortened when the temporary
  name would pass the 255-byte file-name limit), is flushed and ``fsync``-ed, then moved over
  the target with ``os.replace`` and the directory is ``fsync``-ed. A crash never leaves a
  half-written target.
* **One failure rule.** A failed write (an exception from the caller's ``write``, a full disk,
  ``KeyboardInterrupt``) removes its temporary file and leaves the previous target intact. An
  ``OSError`` is re-raised with the *target* path as its ``filename`` (same type, same
  ``errno``; the original is chained), never the temporary file's name.
* **Permissions.** The final file has the mode a plain ``open(path, "w")`` gives: ``0o666``
  minus the umask (the temporary file is created with mode ``0o666`` and the kernel applies
  the umask, or the directory's default ACL, atomically: nothing reads or changes the
  process-wide umask). An existing target's own mode is not carried over.
* **No pile of temporary files.** Before each write, temporary files of the same target left
  by killed writers are removed (:func:`remove_stale_temp_files`): those whose PID no longer
  runs *and* whose lock is free. Every writer holds an exclusive ``flock`` on its temporary
  file until the rename, so a live writer's file is never removed, not even by a process in
  another PID namespace sharing the directory. (POSIX only; elsewhere nothing is removed.)
"""

from __future__ import annotations

import errno
import json
import math
import os
import re
import stat
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX
    fcntl = None  # type: ignore[assignment]

_NAME_MAX = 255  # bytes in one file name (Linux, macOS)
# room for "-<k>.<pid>.tmp" after ".NAME": k < 10**6, a PID of at most 10 digits
_TEMP_SUFFIX_ROOM = len("-999999.") + 10 + len(".tmp")
_MAX_TEMP_TRIES = 1000


def atomic_write(path: str | os.PathLike, data: str | bytes) -> Path:
    """Write ``data`` (text as UTF-8, or bytes) to ``path`` atomically; returns the path.
    Creates missing parent directories. See the module docstring for the rules."""
    if isinstance(data, str):
        payload = data.encode("utf-8")
    elif isinstance(data, (bytes, bytearray, memoryview)):
        payload = bytes(data)
    else:
        raise TypeError(f"atomic_write(data=...) takes str or bytes, got {type(data).__name__}; to stream "
                        "into the file, use atomic_write_stream(path, write) with write(fileobj)")
    return atomic_write_stream(path, lambda f: f.write(payload))


def atomic_write_stream(path: str | os.PathLike, write: Callable[[IO[bytes]], Any]) -> Path:
    """Call ``write(f)`` with ``f`` a binary file object open on a temporary file beside
    ``path``, then move it over ``path`` atomically (npz archives, PNG figures, model zips);
    returns the path. ``write`` must not close ``f``. Creates missing parent directories.
    See the module docstring for the rules."""
    if not callable(write):
        raise TypeError(f"atomic_write_stream(write=...) must be a callable taking a binary file object, "
                        f"got {type(write).__name__}; for str or bytes use atomic_write(path, data)")
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(errno.EISDIR, "is a directory; pass a file name inside it", str(path))
    path.parent.mkdir(parents=True, exist_ok=True)  # its errors name the directory
    remove_stale_temp_files(path)
    fd, tmp = _create_temp(path)
    try:
        f = os.fdopen(fd, "wb")
    except BaseException:
        os.close(fd)
        _unlink_quietly(tmp)
        raise
    try:
        try:
            write(f)
            f.flush()
            os.fsync(f.fileno())
            if os.name == "posix":
                os.replace(tmp, path)  # still holding the lock: the file is never unlocked before the rename
        finally:
            f.close()
        if os.name != "posix":  # pragma: no cover - an open file cannot be renamed there
            os.replace(tmp, path)
    except OSError as exc:
        _unlink_quietly(tmp)
        raise _naming_target(exc, path, tmp) from exc
    except BaseException:
        _unlink_quietly(tmp)
        raise
    _fsync_dir(path.parent)
    return path


def save_figure(fig, path: str | os.PathLike, *, close: bool = True, **savefig_kwargs: Any) -> Path:
    """Save a Matplotlib figure to ``path`` atomically, in the format its suffix names (one of
    Matplotlib's: ``.png``, ``.pdf``, ``.svg``, ...); ``savefig_kwargs`` go to ``fig.savefig``
    (e.g. ``dpi``). Closes the figure afterwards unless ``close=False``."""
    path = Path(path)
    fmt = path.suffix.lstrip(".").lower()
    supported = fig.canvas.get_supported_filetypes()
    if fmt not in supported:
        raise ValueError(f"cannot save a figure as {str(path)!r}: suffix {path.suffix!r} is not a "
                         f"Matplotlib format; use one of {sorted('.' + k for k in supported)}")
    try:
        return atomic_write_stream(path, lambda f: fig.savefig(f, format=fmt, **savefig_kwargs))
    finally:
        if close:
            import matplotlib.pyplot as plt

            plt.close(fig)


def check_writable(path: str | os.PathLike) -> None:
    """Raise the ``OSError`` that writing the file ``path`` would raise, before long work that
    ends in writing it (its folder is created; a probe file is written there and removed)."""
    import tempfile

    parent = Path(path).parent
    parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryFile(dir=parent):
        pass


def format_table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """A Markdown table (readable in a terminal, pasteable into a report)."""
    widths = [max(len(str(h)), *(len(str(r[i])) for r in rows)) if rows else len(str(h))
              for i, h in enumerate(header)]

    def line(cells):
        return "| " + " | ".join(str(c).ljust(w) for c, w in zip(cells, widths)) + " |"

    sep = "|" + "|".join("-" * (w + 2) for w in widths) + "|"
    return "\n".join([line(header), sep, *(line(r) for r in rows)])


def remove_stale_temp_files(path: str | os.PathLike) -> list[Path]:
    """Remove the temporary files of target ``path`` left by writers that were killed before
    they could clean up (their PID no longer runs and nobody holds their lock); returns the
    removed paths. Files of live writers, other targets and anything not named like this
    module's temporary files are left alone. A no-op where POSIX locks are unavailable."""
    if os.name != "posix" or fcntl is None:  # pragma: no cover
        return []
    path = Path(path)
    base = _temp_base(path.name)
    pattern = re.compile(r"\." + re.escape(base) + r"(?:-\d+)?\.(\d+)\.tmp")
    prefix = "." + base
    removed = []
    try:
        entries = os.scandir(path.parent)
    except OSError:
        return []
    with entries:
        for entry in entries:
            if not entry.name.startswith(prefix):
                continue
            m = pattern.fullmatch(entry.name)
            if m and not _pid_alive(int(m.group(1))) and _unlink_if_unlocked(Path(entry.path)):
                removed.append(Path(entry.path))
    return removed


# ----------------------------------------------------------------------------------------
# internals
def _temp_base(name: str) -> str:
    """``name`` shortened so that ``.<base>-<k>.<pid>.tmp`` fits in one file name."""
    base = name
    while base and len(os.fsencode("." + base)) + _TEMP_SUFFIX_ROOM > _NAME_MAX:
        base = base[:-1]
    return base


def _create_temp(path: Path) -> tuple[int, str]:
    """Create (O_EXCL, mode 0o666 minus the umask) and lock this process's temporary file."""
    base, pid = _temp_base(path.name), os.getpid()
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_BINARY", 0)
    for k in range(_MAX_TEMP_TRIES):
        tmp = str(path.parent / (f".{base}.{pid}.tmp" if k == 0 else f".{base}-{k}.{pid}.tmp"))
        try:
            fd = os.open(tmp, flags, 0o666)
        except FileExistsError:  # another thread of this process, or a reused PID's leftover
            continue
        except OSError as exc:
            raise _naming_target(exc, path, tmp) from exc
        if fcntl is not None:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX)  # waits out a cleaner's brief look at the file
            except OSError:
                pass  # no lock support on this file system: the PID check alone protects it
            if os.fstat(fd).st_nlink == 0:  # a cleaner in another PID namespace removed it first
                os.close(fd)
                continue
        return fd, tmp
    raise FileExistsError(errno.EEXIST, f"no free temporary file name after {_MAX_TEMP_TRIES} tries "
                          f"(.{base}-<k>.{pid}.tmp); remove old temporary files beside it", str(path))


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid() or pid <= 0:
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OverflowError:  # no process can have this PID
        return False
    except OSError:  # EPERM: it runs under another user
        return True
    return True


def _unlink_if_unlocked(tmp: Path) -> bool:
    try:
        fd = os.open(tmp, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0)
                     | getattr(os, "O_CLOEXEC", 0))
    except OSError:
        return False
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            return False
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return False  # a live writer holds it
        except OSError:
            pass  # no lock support here: the dead PID decides
        try:
            now = os.lstat(tmp)
        except OSError:
            return False
        if (now.st_dev, now.st_ino) != (st.st_dev, st.st_ino):
            return False
        try:
            os.unlink(tmp)
        except OSError:
            return False
        return True
    finally:
        os.close(fd)


def _naming_target(exc: OSError, path: Path, tmp: str) -> OSError:
    """``exc`` as the same OSError type with the target path as its filename (errno kept)."""
    target = str(path)
    if exc.errno is None:
        message = str(exc)
        args: tuple = (f"{message} (writing {target!r})",)
    else:
        strerror = exc.strerror or os.strerror(exc.errno)
        if exc.filename not in (None, tmp, target):
            strerror = f"{strerror} ({exc.filename})"
        args = (exc.errno, strerror, target)
    try:
        new = type(exc)(*args)
    except Exception:  # an OSError subclass with its own constructor
        new = OSError(*args)
    return new


def _unlink_quietly(tmp: str) -> None:
    try:
        os.unlink(tmp)
    except OSError:
        pass


def _fsync_dir(directory: Path) -> None:
    """Make the rename durable (POSIX); a no-op where directories cannot be opened."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def to_json(obj: Any, *, fallback: Callable[[Any], Any] = repr) -> Any:
    """``obj`` as plain JSON data, by the package's one rule: mappings become objects with
    string keys; lists, tuples, sets and NumPy arrays become lists; NumPy scalars become Python
    numbers and booleans; a non-finite float (NaN, +-inf) becomes ``None`` (JSON has no NaN);
    paths become strings; anything else becomes ``fallback(obj)`` (default ``repr``: settings
    that hold kernels or profiles)."""
    if isinstance(obj, Mapping):
        return {str(k): to_json(v, fallback=fallback) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, set, frozenset)):
        return [to_json(v, fallback=fallback) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_json(obj.tolist(), fallback=fallback)
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if obj is None or isinstance(obj, str):
        return obj
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    return fallback(obj)


def dumps_json(obj: Any, *, indent: int | None = 2, sort_keys: bool = False,
               fallback: Callable[[Any], Any] = repr) -> str:
    """:func:`to_json` of ``obj`` as strict JSON text (never ``NaN``), ending in a newline."""
    return json.dumps(to_json(obj, fallback=fallback), indent=indent, sort_keys=sort_keys, allow_nan=False) + "\n"


def write_json(path: str | os.PathLike, obj: Any, **kwargs: Any) -> Path:
    """Write :func:`dumps_json` of ``obj`` to ``path`` atomically."""
    return atomic_write(path, dumps_json(obj, **kwargs))


def json_numpy(o: Any) -> Any:
    """``json.dumps(default=...)`` for NumPy scalars and arrays; anything else raises ``TypeError``."""
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def json_numpy_or_repr(o: Any) -> Any:
    """Like :func:`json_numpy`, but any other object is written as its ``repr`` (settings that
    hold kernels, profiles and the like)."""
    try:
        return json_numpy(o)
    except TypeError:
        return repr(o)
