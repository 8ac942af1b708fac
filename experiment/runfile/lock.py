"""One writer per subject folder: an advisory lock held for a session's whole life.

``experiment session`` (new or ``--resume``) and ``experiment recover`` take the lock of
the subject folder before they read or write anything in it, and hold it until they
end.  A second one is refused at once with one line that names the holder (pid, host,
command, start time); the exit status is 6 (output not writable: the folder is in use).

The lock is ``flock(LOCK_EX | LOCK_NB)`` on ``<subject>/.session.lock``.  The operating
system releases it when the holder's process ends, however it ends (SIGKILL and power
loss included), so a lock left by a dead process is never mistaken for a live one and
is taken over safely: no pid guessing decides it.  The file also holds a JSON record of
the holder, written after the lock is taken and emptied when it is released, so a
record found in an unlocked file tells that its holder died without releasing it.
On NFS, ``flock`` is carried by the server's byte-range locks (Linux NFS clients since
2.6.12); on file systems without locks the lock cannot be held and the command stops.
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import socket
import stat
import sys
import time
from pathlib import Path
from typing import Any

from hoid.atomic import check_not_link
from hoid.errors import DataError, OutputError

__all__ = ["LOCK_NAME", "SubjectLock", "SubjectBusyError", "lock_holder"]

#: the lock file inside a subject folder
LOCK_NAME = ".session.lock"

_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)


class SubjectBusyError(OutputError):
    """The subject folder is in use by another session, resume or recovery (exit 6)."""

    def __init__(self, message: str, holder: dict[str, Any]):
        super().__init__(message)
        self.holder = holder


def _describe(holder: dict[str, Any]) -> str:
    if not holder:
        return "another process (its record is not readable)"
    return (f"pid {holder.get('pid')} on host {holder.get('host')} "
            f"({holder.get('command') or 'unknown command'}, since {holder.get('started_utc')})")


def _read_record(fd: int) -> dict[str, Any]:
    try:
        raw = os.pread(fd, 4096, 0)
        rec = json.loads(raw.decode("utf-8")) if raw.strip() else {}
    except (OSError, UnicodeDecodeError, ValueError):
        return {"unreadable": True}
    return rec if isinstance(rec, dict) else {"unreadable": True}


def lock_holder(folder: str | os.PathLike) -> dict[str, Any] | None:
    """The record of the process holding ``folder``'s lock, ``None`` when it is free."""
    try:
        with SubjectLock(folder, command="probe", create=False):
            return None
    except SubjectBusyError as exc:
        return exc.holder
    except FileNotFoundError:
        return None


class SubjectLock:
    """The advisory lock of one subject folder (a context manager).

    Parameters
    ----------
    folder : path-like
        The subject folder (created if missing, unless ``create=False``).
    command : str
        What takes the lock (``"experiment session"``, ``"experiment recover"``), named
        to whoever is refused.
    create : bool
        Create the folder when missing (the lock file is created in any case).

    Attributes
    ----------
    stale : dict or None
        After :meth:`acquire`: the record of an earlier holder that died while holding
        the lock (its process ended without releasing it), else ``None``.
    """

    def __init__(self, folder: str | os.PathLike, *, command: str = "experiment",
                 create: bool = True):
        self.folder = Path(folder)
        self.path = self.folder / LOCK_NAME
        self.command = command
        self.create = create
        self.stale: dict[str, Any] | None = None
        self._fd: int | None = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def _open(self) -> int:
        check_not_link(self.folder, "subject folder")
        check_not_link(self.path, "session lock")
        if self.create:
            self.folder.mkdir(parents=True, exist_ok=True)
        flags = os.O_RDWR | os.O_CREAT | _NOFOLLOW | os.O_CLOEXEC | os.O_NONBLOCK
        try:
            fd = os.open(self.path, flags, 0o644)
        except OSError as exc:
            if exc.errno == errno.ELOOP:
                check_not_link(self.path, "session lock")
            if isinstance(exc, FileNotFoundError) and not self.create:
                raise  # the folder is gone
            raise OutputError(f"{self.path}: cannot open the session lock "
                              f"({exc.strerror or exc}); allowed: a writable subject "
                              "folder") from None
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            os.close(fd)
            raise DataError(f"{self.path}: the session lock is not a regular file; "
                            "allowed: a regular file (remove what is there)")
        return fd

    def acquire(self) -> "SubjectLock":
        """Take the lock or raise :class:`SubjectBusyError` naming its holder."""
        if self._fd is not None:
            return self
        for _ in range(10):
            fd = self._open()
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = _read_record(fd)
                os.close(fd)
                raise SubjectBusyError(
                    f"{self.folder}: in use by {_describe(holder)}; one session, resume or "
                    "recover per subject at a time; allowed: wait until it ends (or stop "
                    "it), then run this again", holder) from None
            except OSError as exc:
                os.close(fd)
                raise OutputError(f"{self.path}: the file system refuses the session lock "
                                  f"({exc.strerror or exc}); allowed: a data folder on a "
                                  "file system with file locks") from None
            # the file may have been removed or replaced between open and flock: the
            # lock must be on the file that has the name now
            try:
                same = os.stat(self.path, follow_symlinks=False).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        else:
            raise OutputError(f"{self.path}: the session lock keeps being replaced; allowed: "
                              "a subject folder nobody else removes files from")
        old = _read_record(fd)
        self.stale = old or None
        record = {"pid": os.getpid(), "host": socket.gethostname(), "command": self.command,
                  "argv": sys.argv[:8],
                  "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
        data = json.dumps(record).encode("utf-8")
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, data, 0)
            os.fsync(fd)
        except OSError as exc:
            os.close(fd)
            raise OutputError(f"{self.path}: cannot write the session lock "
                              f"({exc.strerror or exc}); allowed: a writable folder with "
                              "free space") from None
        self._fd = fd
        return self

    def stale_line(self) -> str | None:
        """One line about a lock taken over from a dead holder, ``None`` if there was none."""
        if not self.stale:
            return None
        return (f"{self.folder}: took over the session lock left by {_describe(self.stale)}, "
                "which ended without releasing it")

    def release(self, *, remove_folder: bool = False) -> None:
        """Empty the holder record and release the lock.

        The file stays; with ``remove_folder`` (a folder this holder created and left
        empty) the lock file and the folder are removed while the lock is still held:
        whoever opened the old file meanwhile sees in :meth:`acquire` that it is no
        longer the file of that name and starts again.
        """
        fd, self._fd = self._fd, None
        if fd is None:
            return
        try:
            if remove_folder and [p.name for p in self.folder.iterdir()] == [LOCK_NAME]:
                os.unlink(self.path)
                os.rmdir(self.folder)
            else:
                os.ftruncate(fd, 0)
                os.fsync(fd)
        except OSError:
            pass  # the record is only informational; the OS lock goes with the close
        finally:
            os.close(fd)

    def __enter__(self) -> "SubjectLock":
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()
