"""One run per output directory: an exclusive lock on ``DIR/.sa_gym.lock``.

Two runs writing into one folder destroy each other's work (a stage folder replaced under
a running stage, interleaved rows in a log). Every command that writes an output directory
takes :func:`lock_directory` first; a second run on the same folder fails at once with
:class:`DirectoryBusyError`, which names the folder and the other run's PID, host and command.

The lock is ``fcntl.flock`` on a file inside the folder, holding the owner's PID, host,
command and start time (JSON). The kernel releases it when its process ends, however it
ends, so a lock file left by a killed run is simply taken over. A lock still held although
its recorded process is gone (a child that inherited the descriptor outlived the run) is
taken over too when the recorded host is this one: the file is replaced by a new one.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import shlex
import socket
import sys
from collections.abc import Iterator, Sequence
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

#: name of the lock file inside the locked directory
LOCK_NAME = ".sa_gym.lock"


class DirectoryBusyError(RuntimeError):
    """Another live run holds the lock of the output directory (``directory``, ``owner``)."""

    def __init__(self, directory: Path, owner: dict[str, Any]):
        self.directory = Path(directory)
        self.owner = dict(owner)
        pid = owner.get("pid", "unknown")
        host = owner.get("host") or "unknown host"
        cmd = owner.get("command")
        since = owner.get("started")
        super().__init__(
            f"output directory {str(directory)!r} is in use by another run (PID {pid} on {host}"
            + (f", started {since}" if since else "") + (f": {cmd}" if cmd else "") + "); "
            "wait for it to finish or stop it, or write to another output directory")


def _pid_alive(pid: Any) -> bool:
    if isinstance(pid, bool) or not isinstance(pid, int) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


def _read_owner(fd: int) -> dict[str, Any]:
    try:
        os.lseek(fd, 0, os.SEEK_SET)
        text = os.read(fd, 65536).decode("utf-8", errors="replace")
        owner = json.loads(text) if text.strip() else {}
    except (OSError, ValueError):
        owner = {}
    return owner if isinstance(owner, dict) else {}


def default_command() -> str:
    """The running command line (``sa-gym train ...``), for the lock file and messages."""
    argv = list(sys.argv)
    if argv and Path(argv[0]).name in ("sa-gym", "sa_gym"):
        argv[0] = "sa-gym"
    return shlex.join(argv)


class DirectoryLock:
    """An exclusive lock on an output directory (created when missing).

    ``acquire()`` raises :class:`DirectoryBusyError` when a live run holds it; ``release()``
    removes the lock file. Also a context manager. Locks are not re-entrant: a second
    :class:`DirectoryLock` on the same folder in the same process is refused like any other.
    """

    def __init__(self, directory: str | os.PathLike, command: str | None = None):
        self.directory = Path(directory)
        self.path = self.directory / LOCK_NAME
        self.command = default_command() if command is None else str(command)
        self._fd: int | None = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def _open_locked(self) -> tuple[int, dict[str, Any] | None]:
        """Open the lock file and try to lock it: ``(fd, None)`` when locked, else
        ``(fd, owner)`` with the holder's record (fd still open)."""
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return fd, _read_owner(fd)
        except BaseException:
            os.close(fd)
            raise
        return fd, None

    def _same_file(self, fd: int) -> bool:
        try:
            st = os.stat(self.path)
        except FileNotFoundError:
            return False
        fs = os.fstat(fd)
        return (st.st_dev, st.st_ino) == (fs.st_dev, fs.st_ino)

    def acquire(self) -> DirectoryLock:
        if self._fd is not None:
            raise RuntimeError(f"the lock of {str(self.directory)!r} is already held by this object")
        self.directory.mkdir(parents=True, exist_ok=True)
        host = socket.gethostname()
        for _ in range(20):  # the file may be replaced between open and flock: retry
            fd, owner = self._open_locked()
            if owner is None:
                if not self._same_file(fd):  # released (unlinked) or taken over meanwhile
                    os.close(fd)
                    continue
                break
            stale = owner.get("host") == host and not _pid_alive(owner.get("pid")) and "pid" in owner
            if not stale:
                os.close(fd)
                raise DirectoryBusyError(self.directory, owner)
            # held by a process other than the recorded (dead) owner: replace the file; the
            # holder keeps its lock on the old, now nameless file
            with contextlib.suppress(FileNotFoundError):
                if self._same_file(fd):
                    os.unlink(self.path)
            os.close(fd)
        else:  # pragma: no cover - only under a pathological race
            raise OSError(errno.EAGAIN, f"could not lock {self.path}: it keeps being replaced")
        record = {"pid": os.getpid(), "host": host, "command": self.command,
                  "started": datetime.now(timezone.utc).isoformat(timespec="seconds")}
        try:
            os.ftruncate(fd, 0)
            os.lseek(fd, 0, os.SEEK_SET)
            os.write(fd, (json.dumps(record) + "\n").encode("utf-8"))
        except BaseException:
            os.close(fd)
            raise
        self._fd = fd
        return self

    def release(self) -> None:
        fd, self._fd = self._fd, None
        if fd is None:
            return
        try:
            if self._same_file(fd):
                with contextlib.suppress(OSError):
                    os.unlink(self.path)  # before unlocking: a waiting run then locks a new file
        finally:
            os.close(fd)  # releases the flock

    def __enter__(self) -> DirectoryLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


@contextlib.contextmanager
def lock_directory(directory: str | os.PathLike, command: str | None = None) -> Iterator[DirectoryLock]:
    """``with lock_directory(out): ...``: hold the output directory's lock for the block."""
    lock = DirectoryLock(directory, command)
    lock.acquire()
    try:
        yield lock
    finally:
        lock.release()


def command_line(prog: str, argv: Sequence[str] | None) -> str:
    """``prog`` (e.g. ``"sa-gym train"``) and the arguments (default ``sys.argv[1:]``),
    shell-quoted: the exact command to run again."""
    args = list(sys.argv[1:] if argv is None else argv)
    return " ".join([prog, shlex.join(args)]) if args else prog


__all__ = ["LOCK_NAME", "DirectoryBusyError", "DirectoryLock", "command_line", "default_command",
           "lock_directory"]
