"""One pipeline at a time on a reports folder: an advisory lock with its holder's name.

The lock is ``flock`` on ``OUT/.lock``: the kernel drops it when its holder dies, however it
dies, so a stale lock is simply taken over. The file says who holds it and since when, for the
one-line message a second pipeline stops with.
"""

from __future__ import annotations

import datetime as _dt
import fcntl
import os
from pathlib import Path

__all__ = ["LockHeld", "ReportsLock"]


class LockHeld(RuntimeError):
    """Another pipeline holds the lock: the message names its process and start time."""


class ReportsLock:
    """``ReportsLock(out).acquire()`` ... ``release()``; raises LockHeld at once if taken."""

    def __init__(self, out: Path):
        self.path = Path(out) / ".lock"
        self.fd: int | None = None

    def acquire(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 200, 0).decode(errors="replace").strip() or "another process"
            os.close(fd)
            raise LockHeld(f"{self.path.parent}: another pipeline is working on this folder "
                           f"({holder}); wait for it or stop it") from None
        since = _dt.datetime.now().astimezone().replace(microsecond=0).isoformat()
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()}, since {since}\n".encode(), 0)
        self.fd = fd

    def release(self) -> None:
        if self.fd is not None:
            os.ftruncate(self.fd, 0)
            os.close(self.fd)  # closing the descriptor drops the flock
            self.fd = None
