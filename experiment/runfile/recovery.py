"""After a crash: journals turned into run files, temporary files removed.

:func:`recover_all` recovers every journal it can under a data directory and reports
each failure separately, so one unreadable journal never keeps the others (other
subjects' included) from being recovered.
"""

from __future__ import annotations

import os
import re
import stat
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from hoid.atomic import fsync_dir

from .format import JOURNAL_SUFFIX, RunFileError, run_path_of_journal, timing_stats
from .journal import read_journal
from .writer import write_run

__all__ = ["recover_journal", "find_journals", "find_temp_files", "clean_temp_files",
           "recover_all", "Recovered"]

#: temporary files of run files and journal headers of earlier versions: ``.<name>.tmp-<pid>``
_PID_TMP = re.compile(r"^\..+\.tmp-(?P<pid>\d+)$")
#: temporary files of every write (:func:`hoid.atomic.temp_file`): ``.<name>.<random>.tmp``
_ATOMIC_TMP = re.compile(r"^\..+\.[A-Za-z0-9_]+\.tmp$")
#: a write takes milliseconds to seconds; older temporary files are left over
_ATOMIC_TMP_AGE_S = 60.0


def _expected_samples(meta: dict) -> int | None:
    fs = meta.get("fs")
    dur = meta.get("duration")
    if dur is None and meta.get("run_in") is not None and meta.get("measurement") is not None:
        dur = meta["run_in"] + meta["measurement"]
    if not fs or dur is None:
        return None
    return int(round(float(dur) * float(fs)))


def recover_journal(journal: str | os.PathLike) -> tuple[Path, str]:
    """Turn a leftover journal into a run file; delete the journal.

    The run is marked ``complete`` when every sample of the run had been saved (the
    crash came during or after the final write), otherwise ``partial``.  If the run file
    already exists (the crash came after the Parquet was in place but before the
    journal was removed) the journal is only deleted.

    Returns
    -------
    (Path, str)
        The run file and what was done: ``"recovered"`` (partial), ``"recovered-complete"``,
        ``"already-complete"``, or ``"empty"`` (an empty journal, deleted; no run file).

    Raises
    ------
    RunFileError
        The journal is unreadable (it is left in place).
    OSError
        The run file could not be written (the journal is left in place).
    """
    journal = Path(journal)
    run_path = run_path_of_journal(journal)
    st = os.lstat(journal)
    if not stat.S_ISREG(st.st_mode):  # a link or a FIFO named like a journal: never opened
        raise RunFileError(f"{journal}: named like a journal but not a regular file (a link, "
                           "FIFO or device); it is left in place; allowed: a journal written "
                           "by the run loop")
    if os.path.lexists(run_path):
        journal.unlink()
        fsync_dir(journal.parent)
        return run_path, "already-complete"
    try:
        cols, meta = read_journal(journal)
    except RunFileError:
        if st.st_size > 0:
            raise
        journal.unlink()  # created but never written: nothing to recover
        fsync_dir(journal.parent)
        return run_path, "empty"
    n = len(cols["k"])
    whole = (n > 0 and n == _expected_samples(meta)
             and np.array_equal(cols["k"], np.arange(n)))
    if whole:
        meta["status"] = "complete"
        meta["status_reason"] = (f"recovered from the crash journal; all {n} samples had "
                                 "been saved")
    else:
        meta["status"] = "partial"
        meta["status_reason"] = ("recovered from the crash journal; the last second may be "
                                 "missing")
    meta["timing"] = {**(meta.get("timing") or {}),
                      **timing_stats(cols["lateness"], float(meta["fs"]), cols["t_wall"])}
    write_run(run_path, cols, meta)
    journal.unlink()
    fsync_dir(journal.parent)
    return run_path, "recovered-complete" if whole else "recovered"


def _folders(directory: Path) -> list[Path]:
    if not directory.is_dir():
        raise RunFileError(f"{directory}: not a folder; allowed: a data directory or a "
                           "subject folder")
    return [directory] + sorted(p for p in directory.iterdir()
                                if p.is_dir() and not p.name.startswith("."))


def find_journals(directory: str | os.PathLike) -> list[Path]:
    """Journals left in ``directory`` and its subject folders (one level down)."""
    d = Path(directory)
    if not d.is_dir():
        raise RunFileError(f"directory {d} does not exist")
    return sorted(d.glob(f".*{JOURNAL_SUFFIX}")) + sorted(d.glob(f"*/.*{JOURNAL_SUFFIX}"))


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return False  # ours, but from a write that failed and was not cleaned
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, OSError):
        return True
    return True


def find_temp_files(directory: str | os.PathLike, *, depth: int = 1) -> list[Path]:
    """Temporary files left by interrupted writes in ``directory`` and (``depth=1``) its
    subject folders.

    Those of a process still running are not listed (its writes are in progress).
    """
    now = time.time()
    out = []
    for folder in _folders(Path(directory)) if depth else [Path(directory)]:
        for p in sorted(folder.iterdir()):
            if not p.is_file():
                continue
            m = _PID_TMP.match(p.name)
            if m:
                if not _pid_alive(int(m["pid"])):
                    out.append(p)
            elif _ATOMIC_TMP.match(p.name):
                try:
                    if now - p.stat().st_mtime > _ATOMIC_TMP_AGE_S:
                        out.append(p)
                except OSError:
                    pass
    return out


def clean_temp_files(directory: str | os.PathLike, *, depth: int = 1) -> list[Path]:
    """Delete the temporary files :func:`find_temp_files` lists; returns them.

    They never hold the only copy of data: a run file's temporary copy is written while
    its journal still exists, a journal header's before any sample, a manifest's next to
    the previous complete manifest.
    """
    removed = []
    for p in find_temp_files(directory, depth=depth):
        try:
            p.unlink()
            removed.append(p)
        except FileNotFoundError:
            pass
    for folder in {p.parent for p in removed}:
        fsync_dir(folder)
    return removed


@dataclass(frozen=True)
class Recovered:
    """Outcome for one journal: the run file and what was done, or the error."""

    journal: Path
    run_path: Path | None
    what: str  # recovered, recovered-complete, already-complete, empty, removed, failed
    error: BaseException | None = None

    def line(self) -> str:
        if self.what == "removed":
            return f"removed temporary file: {self.journal}"
        if self.error is None:
            return f"{self.what}: {self.run_path}"
        msg = str(self.error).splitlines()[0] if str(self.error) else type(self.error).__name__
        if isinstance(self.error, OSError) and not isinstance(self.error, RunFileError):
            msg = f"{self.journal}: writing the run file failed ({self.error.strerror or msg})"
        return f"failed: {msg}"


def recover_all(directory: str | os.PathLike, *, lock: bool = True,
                on_folder: Callable[[Path, list[Recovered]], None] | None = None,
                clean: bool = False) -> list[Recovered]:
    """Recover every journal under ``directory`` (and its subject folders).

    Never stops at a failure: each journal's outcome is returned, failures with their
    error (the journal is then left in place).  With ``lock`` each folder is recovered
    while holding its session lock (:class:`~experiment.runfile.lock.SubjectLock`): a
    folder in use by a session is not touched, and reported once (its error a
    :class:`~experiment.runfile.lock.SubjectBusyError`).  ``on_folder(folder, results)``
    runs for each folder still under its lock (to bring its manifest in step); with
    ``clean`` its leftover temporary files are removed first.
    """
    from .lock import SubjectBusyError, SubjectLock

    by_folder: dict[Path, list[Path]] = {}
    for j in find_journals(directory):
        by_folder.setdefault(j.parent, []).append(j)
    if clean:
        for folder in _folders(Path(directory)):
            by_folder.setdefault(folder, [])
    out: list[Recovered] = []
    for folder in sorted(by_folder):
        held = None
        if lock:
            try:
                held = SubjectLock(folder, command="experiment recover", create=False).acquire()
            except SubjectBusyError as exc:
                out.append(Recovered(folder, None, "failed", exc))
                continue
            except FileNotFoundError:  # removed meanwhile
                continue
        try:
            if clean:
                out += [Recovered(p, None, "removed") for p in clean_temp_files(folder, depth=0)]
            mine = []
            for j in by_folder[folder]:
                try:
                    path, what = recover_journal(j)
                    mine.append(Recovered(j, path, what))
                except (RunFileError, OSError, ValueError) as exc:
                    mine.append(Recovered(j, None, "failed", exc))
            out += mine
            if on_folder is not None:
                on_folder(folder, mine)
        finally:
            if held is not None:
                held.release()
    return out
