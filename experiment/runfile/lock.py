"""One writer per subject folder: an advisory lock held for a session's whole life.

``experiment session`` (new or ``--resume``), ``experiment recover`` and ``analysis
import`` take the lock of the subject folder before they read or write anything in it,
and hold it until they end.  A second one is refused at once with one line that names
the holder (pid, host, command, start time); the exit status is 6 (output not writable:
the folder is in use).  :func:`lock_holder` only looks (``analysis import --dry-run``):
it creates and writes nothing.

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

__all__ = ["LOCK_NAME", "SubjectLock", "SubjectBusyError", "lock_holder", "describe_holder"]

#: the lock file inside a subject folder
LOCK_NAME = ".session.lock"

_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)


class SubjectBusyError(OutputError):
    """The subject folder is in use by another session, resume, recovery or import (exit 6)."""

    def __init__(self, message: str, holder: dict[str, Any]):
        super().__init__(message)
        self.holder = holder


def describe_holder(holder: dict[str, Any]) -> str:
    """``pid P on host H (COMMAND, since START)``: a lock holder's record in words."""
    if not holder or holder.get("unreadable"):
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
    """The record of the process holding ``folder``'s lock, ``None`` when it is free.

    Only looks: no folder or lock file is created and no record written.  The probe
    holds a shared lock for microseconds; a holder starting in that instant retries
    (:meth:`SubjectLock.acquire`).

    Raises
    ------
    DataError
        The lock file is a link, a FIFO or a device.
    """
    path = Path(folder) / LOCK_NAME
    check_not_link(path, "session lock")
    try:
        fd = os.open(path, os.O_RDONLY | _NOFOLLOW | os.O_CLOEXEC | os.O_NONBLOCK)
    except (FileNotFoundError, NotADirectoryError):
        return None  # every holder has the file: no file, no holder
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            check_not_link(path, "session lock")
        raise OutputError(f"{path}: cannot open the session lock ({exc.strerror or exc}); "
                          "allowed: a readable subject folder") from None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise DataError(f"{path}: the session lock is not a regular file; "
                            "allowed: a regular file (remove what is there)")
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return _read_record(fd)
        except OSError:
            return None  # no file locks here: nobody can hold one either
        return None
    finally:
        os.close(fd)


class SubjectLock:
    """The advisory lock of one subject folder (a context manager).

    Parameters
    ----------
    folder : path-like
        The subject folder (created if missing, unless ``create=False``).
    command : str
        What takes the lock (``"experiment session"``, ``"experiment recover"``,
        ``"analysis import"``), named to whoever is refused.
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
        busy_tries = 0
        for _ in range(20):
            fd = self._open()
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = _read_record(fd)
                os.close(fd)
                if not holder and busy_tries < 5:
                    # no record yet: a holder between its flock and its record, or a
                    # probe (lock_holder) that lets go within microseconds
                    busy_tries += 1
                    time.sleep(0.02)
                    continue
                raise SubjectBusyError(
                    f"{self.folder}: in use by {describe_holder(holder)}; one session, resume, "
                    "recover or import per subject at a time; allowed: wait until it ends (or "
                    "stop it), then run this again", holder) from None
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
        return (f"{self.folder}: took over the session lock left by {describe_holder(self.stale)}, "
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
