"""The one background writer of a run's crash journal.

A thread beside the control loop (in the window process, or in the single-thread loop's
process) journals the rows the control step has finished: every 0.1 s it appends each
complete block of ``batch`` rows (~1 s) below ``K_DONE − 1`` to the run's
:class:`experiment.runfile.Journal` and fsyncs it, so a slow disk never delays a control
step (``os.fsync`` releases the GIL).  A row is read one step after it was published,
as the control process writes shared memory the writer reads.  The first failed write
sets ``STOP`` to :data:`~experiment.control_step.STOP_IO`, so the control loop ends the
run at once; :attr:`JournalWriter.error` keeps it.

A fast-mode run (simulation or replay, no real-time clock) has no step to protect from
the disk and finishes a minute of steps in well under the thread's 0.1 s poll: its
writer runs unthreaded and the loop hands it each complete block itself
(:meth:`JournalWriter.poll`), so a failed write stops the run at that block whatever the
machine's speed.
"""

from __future__ import annotations

import threading
from typing import Mapping, Sequence

import numpy as np

from experiment import runfile as rf
from experiment.control_step import CONTROL_COLUMNS, K_DONE, STOP, STOP_IO

__all__ = ["JournalWriter"]


class JournalWriter:
    """Journals what the control loop finished (module docstring).

    Parameters
    ----------
    journal : experiment.runfile.Journal
        The run's journal, just created.
    state : numpy.ndarray
        The run's shared state (:mod:`experiment.control_step`).
    fixed : mapping of str to numpy.ndarray
        Columns known before the run (``k``, ``t``, ``f_t``, ``f_d``).
    ctrl : sequence of numpy.ndarray
        The arrays of :data:`~experiment.control_step.CONTROL_COLUMNS`, in that order
        (the rows of a shared block, or separate arrays).
    batch : int
        Rows per journal block.
    threaded : bool
        Write from a background thread (real time); False: the caller journals with
        :meth:`poll` (fast mode).
    """

    def __init__(self, journal: rf.Journal, state: np.ndarray, fixed: Mapping[str, np.ndarray],
                 ctrl: Sequence[np.ndarray], batch: int, *, threaded: bool = True):
        self.journal, self.state, self.fixed, self.ctrl = journal, state, fixed, ctrl
        self.batch = batch
        self.flushed = 0
        self.error: OSError | rf.JournalWriteError | None = None
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._work, name="run-journal", daemon=True) if threaded else None
        if self._t is not None:
            self._t.start()

    def _rows(self, a: int, b: int) -> dict[str, np.ndarray]:
        cols = {c: v[a:b] for c, v in self.fixed.items()}
        cols.update({c: self.ctrl[i][a:b] for i, c in enumerate(CONTROL_COLUMNS)})
        return cols

    def _write(self, upto: int, whole_blocks: bool) -> None:
        while self.error is None and upto - self.flushed >= (self.batch if whole_blocks else 1):
            b = min(upto, self.flushed + self.batch)
            try:
                self.journal.append_block(self._rows(self.flushed, b))
            except (OSError, rf.JournalWriteError) as exc:
                self.error = exc
                self.state[STOP] = STOP_IO
                return
            self.flushed = b

    def _work(self) -> None:
        while not self._stop.wait(0.1):
            self._write(int(self.state[K_DONE]) - 1, True)

    def poll(self, n_done: int) -> None:
        """Journal the complete blocks of the first ``n_done`` rows, in the caller's
        thread (an unthreaded writer; a failed write sets ``STOP`` as the thread does)."""
        self._write(n_done, True)

    def finish(self, n_done: int) -> None:
        """After the control loop ended: journal the rest and close (not delete); after
        a failed write, release the journal as it is on disk."""
        self._stop.set()
        if self._t is not None:
            self._t.join()
        self._write(n_done, False)
        if self.error is None:
            try:
                self.journal.close()
            except (OSError, rf.JournalWriteError) as exc:
                self.error = exc
        if self.error is not None:
            # what reached the disk stays as it is, for ``recover`` (a torn last block
            # is dropped when it is read)
            self.journal.abandon()

    def io_error(self) -> dict[str, str] | None:
        """``{"path", "error"}`` of the failed write, None when every write succeeded."""
        if self.error is None:
            return None
        path = str(self.journal.path)
        error = str(self.error)
        if error.startswith(f"{path}: "):  # the path is given once, as "path"
            error = error[len(path) + 2:]
        return {"path": path, "error": error}

