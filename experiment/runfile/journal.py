"""The crash journal of a run in progress: an fsynced, append-only Arrow IPC stream.

A write or fsync that fails (disk full, I/O error) raises
:class:`~experiment.runfile.format.JournalWriteError` at once, naming the journal, so
the run loop can stop the run instead of recording into nothing; the batches fsynced
before the failure stay in the journal and are recovered like after a crash.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np
import pyarrow as pa

from hoid.atomic import check_not_link, fsync_dir, link_no_clobber, open_regular, temp_file

from .format import COLUMN_NAMES, COLUMNS, JournalWriteError, RunFileError, run_schema
from .reader import meta_of_schema
from .writer import complete_meta

__all__ = ["Journal", "read_journal"]


class Journal:
    """Append-only crash journal of a run in progress (Arrow IPC stream, fsynced).

    Parameters
    ----------
    path : path-like
        Journal file (see :func:`~experiment.runfile.format.journal_path`); must not exist.
    meta : mapping
        Run metadata known at the start (status is stored as ``partial``).
    batch_rows : int
        Rows buffered before a batch is written and fsynced (use ~1 s of samples).

    Raises
    ------
    JournalWriteError
        The journal could not be created, or (from :meth:`append`, :meth:`flush`,
        :meth:`append_block`, :meth:`close`) a batch could not be written and fsynced.
    """

    def __init__(self, path: str | os.PathLike, meta: Mapping[str, Any], batch_rows: int):
        self.path = Path(path)
        check_not_link(self.path, "journal", error=RunFileError)
        if os.path.lexists(self.path):
            raise RunFileError(f"journal {self.path} already exists; run `python -m experiment "
                               f"recover {self.path.parent}` first")
        m = dict(meta)
        m["status"] = "partial"
        self._schema = run_schema(complete_meta(m, None))
        self.batch_rows = max(1, int(batch_rows))
        self.rows_written = 0
        self._failed: JournalWriteError | None = None
        # the header goes to a new file under a random name first (never through a link),
        # so a journal never lacks its header; it then gets its name only if the name is
        # free (a hard link: the open handle writes the same file)
        tmp: Path | None = None
        try:
            fd, tmp = temp_file(self.path)
            self._f = os.fdopen(fd, "wb")
            try:
                self._writer = pa.ipc.new_stream(self._f, self._schema)
                # the stream writer emits the schema lazily; an empty batch forces it out now
                self._writer.write_batch(pa.RecordBatch.from_arrays(
                    [pa.array([], type=t) for _, t, _, _ in COLUMNS], schema=self._schema))
                self._sync()
                link_no_clobber(tmp, self.path)
            except BaseException:
                self._f.close()
                raise
        except FileExistsError:
            raise RunFileError(f"journal {self.path} already exists; run `python -m experiment "
                               f"recover {self.path.parent}` first") from None
        except OSError as exc:
            if tmp is not None and os.path.lexists(tmp):
                os.unlink(tmp)
            raise JournalWriteError(f"{self.path}: cannot create the run's journal "
                                    f"({exc.strerror or exc}); allowed: a writable folder "
                                    "with free space", self.path, 0) from None
        fsync_dir(self.path.parent)
        self._buf: dict[str, list[float]] = {n: [] for n in COLUMN_NAMES}

    def _sync(self) -> None:
        self._f.flush()
        os.fsync(self._f.fileno())

    def append(self, row: Iterable[float]) -> None:
        """Append one row, values in :data:`COLUMN_NAMES` order; flushes full batches."""
        for name, v in zip(COLUMN_NAMES, row):
            self._buf[name].append(v)
        if len(self._buf["k"]) >= self.batch_rows:
            self.flush()

    def append_block(self, columns: Mapping[str, np.ndarray]) -> None:
        """Append many rows at once (fast mode): write and fsync them as one batch."""
        self.flush()
        n = len(columns["k"])
        if n:
            self._write({name: np.asarray(columns[name]) for name in COLUMN_NAMES})

    def flush(self) -> None:
        """Write buffered rows as one record batch and fsync."""
        if self._buf["k"]:
            self._write(self._buf)
            self._buf = {n: [] for n in COLUMN_NAMES}

    def _write(self, cols: Mapping[str, Any]) -> None:
        if self._failed is not None:  # a stream with a failed batch may be torn: no more
            raise self._failed
        arrays = [pa.array(np.asarray(cols[n], dtype=np.int64 if t == pa.int64() else np.float64),
                           type=t) for n, t, _, _ in COLUMNS]
        batch = pa.RecordBatch.from_arrays(arrays, schema=self._schema)
        try:
            self._writer.write_batch(batch)
            self._sync()
        except OSError as exc:
            self._failed = JournalWriteError(
                f"{self.path}: writing the run's journal failed after {self.rows_written} "
                f"saved rows ({exc.strerror or exc}); the run must stop; what was saved is "
                "recovered by `python -m experiment recover`", self.path, self.rows_written)
            raise self._failed from None
        self.rows_written += batch.num_rows

    def close(self) -> None:
        """Flush and close (the journal file stays until :meth:`discard`).

        After a failed write the file is closed without writing anything more and the
        failure is raised again.
        """
        if self._f.closed:
            return
        if self._failed is not None:
            self._close_quietly()
            raise self._failed
        try:
            self.flush()
            self._writer.close()
            self._sync()
        except JournalWriteError:
            self._close_quietly()
            raise
        except OSError as exc:
            self._close_quietly()
            raise JournalWriteError(f"{self.path}: closing the run's journal failed "
                                    f"({exc.strerror or exc})", self.path,
                                    self.rows_written) from None
        self._f.close()

    def abandon(self) -> None:
        """Release the file after a failed write without writing more: what reached the
        disk stays as it is, for ``recover`` (a torn last batch is dropped when read)."""
        self._close_quietly()

    def _close_quietly(self) -> None:
        if self._f.closed:
            return
        try:
            self._f.close()
        except OSError:  # the close flushes buffered bytes, which may fail again
            pass

    def discard(self) -> None:
        """Close and delete the journal (after the Parquet file is safely in place)."""
        self.close()
        self.path.unlink(missing_ok=True)
        fsync_dir(self.path.parent)


def read_journal(path: str | os.PathLike) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """All complete batches of a journal and its metadata; a torn last batch is dropped."""
    path = Path(path)
    try:
        f = open_regular(path, "journal", error=RunFileError)  # never a link; a FIFO is refused, not waited on
    except OSError as exc:
        raise RunFileError(f"journal {path} cannot be read ({exc.strerror or exc})") from None
    with f:
        try:
            reader = pa.ipc.open_stream(f)
        except (pa.ArrowException, OSError) as exc:
            raise RunFileError(f"journal {path} has no readable header ({exc}); it is kept "
                               "as it is; allowed: a journal written by the run loop") from None
        meta = meta_of_schema(reader.schema, path, journal=True)
        batches = []
        while True:
            try:
                batches.append(reader.read_next_batch())
            except StopIteration:
                break
            except (pa.ArrowException, OSError):  # torn write at the crash: keep what came before
                break
    if batches:
        try:
            table = pa.Table.from_batches(batches)
            cols = {n: table.column(n).to_numpy() for n in COLUMN_NAMES}
        except (pa.ArrowException, KeyError) as exc:
            raise RunFileError(f"journal {path}: batches do not hold the run columns "
                               f"({exc})") from None
    else:
        cols = {n: np.zeros(0, dtype=np.int64 if t == pa.int64() else np.float64)
                for n, t, _, _ in COLUMNS}
    return cols, meta
