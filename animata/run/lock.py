"""One process at a time per run directory: an exclusive lock on DIR/run.lock.

The lock is an OS-level ``flock(LOCK_EX | LOCK_NB)`` on the open file ``run.lock``, held for the
life of the run (evolve, resume, render). The kernel drops it on any exit (return, exception,
SIGKILL, crash), so a ``run.lock`` left behind by a dead process is stale and simply taken over:
staleness is recognised by the flock succeeding, never by guessing from pids or times.

The file holds JSON ``{"pid": int, "host": str, "started": float (unix time), "command": str}``
describing the holder, for messages and for ``holder()``. It is written in place (not renamed:
the lock belongs to the inode, a rename would give a second process a fresh, unlocked file),
and only by the process that holds the lock.

API: ``acquire(dir, command) -> handle`` (UserError naming the live pid if held),
``release(handle)``, ``holder(dir) -> dict | None`` (None if nobody holds it; never disturbs a
live holder).
"""
from __future__ import annotations

import fcntl
import json
import os
import socket
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from animata.errors import UserError

LOCK_NAME = "run.lock"


@dataclass
class Handle:
    path: Path
    fd: int | None
    key: str = ""


# this process's locks: realpath of the directory -> [handle, depth]. A second acquire of a
# directory this process already holds nests (evolve's final render runs under evolve's lock):
# flock is per open file, so a second descriptor of our own would be refused.
_HELD: dict[str, list] = {}


def _read(fd: int) -> dict | None:
    try:
        os.lseek(fd, 0, os.SEEK_SET)
        raw = b""
        while chunk := os.read(fd, 65536):
            raw += chunk
        doc = json.loads(raw.decode() or "null")
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    return doc if isinstance(doc, dict) else None


def _describe(info: dict | None) -> str:
    if not info:
        return "another process (its run.lock is not readable)"
    pid = info.get("pid", "?")
    host = info.get("host")
    since = info.get("started")
    when = ""
    if isinstance(since, (int, float)):
        when = f" since {time.strftime('%Y-%m-%d %H:%M:%S', time.localtime(since))}"
    cmd = info.get("command")
    return f"pid {pid}{f' on {host}' if host else ''}{when}{f' ({cmd})' if cmd else ''}"


def default_command() -> str:
    import shlex
    argv = list(sys.argv)
    if argv and argv[0].endswith(("__main__.py", "/animata")):
        argv[0] = "animata"
    return " ".join(shlex.quote(a) for a in argv)


def acquire(run_dir: str | Path, command: str | None = None) -> Handle:
    """Take the run directory's lock (creating the file); UserError if a live process holds it."""
    d = Path(run_dir)
    path = d / LOCK_NAME
    key = os.path.realpath(d)
    if key in _HELD:
        _HELD[key][1] += 1
        return Handle(path, None, key)
    if path.is_symlink():  # writing the lock record through it would overwrite whatever it points at
        raise UserError(f"{path} is a symbolic link (to {os.readlink(path)}); a run's lock is a plain file that "
                        "animata writes: remove the link and try again")
    try:  # O_NOFOLLOW: a link put there after the check above is refused too, never written through
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC | os.O_NOFOLLOW, 0o666)
    except OSError as e:
        import errno
        if e.errno == errno.ELOOP:
            raise UserError(f"{path} is a symbolic link; a run's lock is a plain file that animata writes: "
                            "remove the link and try again") from None
        if e.errno not in (errno.EROFS, errno.EACCES, errno.EPERM):
            raise UserError(f"cannot lock run directory {d} ({e.strerror})") from None
        # a folder nobody can write to (read-only mount, no permission): nobody can change it
        # either, so a reader (render to elsewhere) goes on with what locks there are
        try:
            fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC | os.O_NOFOLLOW)
        except OSError:
            return Handle(path, None, "")
    for attempt in range(5):  # a holder() probe holds a shared lock for microseconds: retry briefly
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            break
        except OSError:
            if attempt == 4:
                info = _read(fd)
                os.close(fd)
                raise UserError(f"{d} is in use by {_describe(info)}; wait for it to finish "
                                "or stop it first") from None
            time.sleep(0.02)
    doc = {"pid": os.getpid(), "host": socket.gethostname(), "started": time.time(),
           "command": command if command is not None else default_command()}
    try:
        data = json.dumps(doc).encode()
        os.ftruncate(fd, 0)
        os.pwrite(fd, data, 0)
        os.fsync(fd)
    except OSError as e:
        import errno
        if e.errno not in (errno.EBADF, errno.EINVAL, errno.EROFS):  # EBADF: opened read-only above
            os.close(fd)
            raise UserError(f"cannot lock run directory {d} ({e.strerror})") from None
    h = Handle(path, fd, key)
    _HELD[key] = [h, 1]
    return h


def release(handle: Handle | None) -> None:
    """Give the lock back. The file stays (unlinking it could race with a process taking it)."""
    if handle is None:
        return
    held = _HELD.get(handle.key)
    if held is None:
        return
    held[1] -= 1
    if held[1] > 0:
        return
    del _HELD[handle.key]
    top = held[0]
    fd, top.fd = top.fd, None
    if fd is None:
        return
    try:
        os.ftruncate(fd, 0)  # no live holder: nothing to describe
    except OSError:
        pass
    try:
        fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


def holder(run_dir: str | Path) -> dict | None:
    """The live holder's record, or None when nobody holds the lock (no file, or a stale one).
    A live holder whose record cannot be read (it is being written) gives all four keys as None.

    Probes with a shared non-blocking flock on a separate descriptor, which fails while an
    exclusive holder lives and is dropped at once otherwise; it never writes the file."""
    path = Path(run_dir) / LOCK_NAME
    try:
        fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC)
    except OSError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except OSError:
            return _read(fd) or {"pid": None, "host": None, "started": None, "command": None}
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


class locked:
    """``with locked(dir, command):`` acquire on entry, release on exit."""

    def __init__(self, run_dir: str | Path, command: str | None = None):
        self.run_dir, self.command, self.handle = run_dir, command, None

    def __enter__(self) -> Handle:
        self.handle = acquire(self.run_dir, self.command)
        return self.handle

    def __exit__(self, *exc) -> bool:
        release(self.handle)
        return False
