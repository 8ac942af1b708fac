"""Writing run files: crash-safe, never overwriting, never through a link, with the data
checksum.

A run file is written to a new temporary file under a random name
(:func:`hoid.atomic.temp_file`: ``O_CREAT | O_EXCL | O_NOFOLLOW``) and linked into place
only if its name is free (:func:`hoid.atomic.link_no_clobber`), so a link planted in the
data folder, under the temporary or the final name, is never written through.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from hoid import atomic
from hoid.atomic import check_not_link, fsync_dir

from .format import (COLUMN_NAMES, COLUMNS, FORMAT_NAME, FORMAT_VERSION, META_KEYS, PHASES,
                     STATUSES, RunFileError, column_arrays, data_checksum, parse_run_filename,
                     run_filename, run_schema)

__all__ = ["write_run", "link_no_clobber", "complete_meta", "rephase_run", "temp_name"]


def temp_name(final: Path) -> Path:
    """The pattern of temporary names next to ``final`` (``.<name>.<random hex>.tmp``);
    the files themselves come from :func:`hoid.atomic.temp_file`."""
    return final.with_name(f".{final.name}.*{atomic.TEMP_SUFFIX}")


def link_no_clobber(tmp: Path, final: Path) -> None:
    """Move ``tmp`` to ``final`` atomically, refusing if ``final`` exists (a file or a
    link); see :func:`hoid.atomic.link_no_clobber`."""
    try:
        atomic.link_no_clobber(tmp, final)
    except FileExistsError:
        raise RunFileError(f"run file {final} already exists; run files are never "
                           "overwritten") from None


def complete_meta(meta: Mapping[str, Any], columns: Mapping[str, np.ndarray] | None
                  ) -> dict[str, Any]:
    """All :data:`META_KEYS` (missing ones ``None``), format fields, ``n_samples`` and
    the checksum of ``columns`` (``None`` for a journal header) filled in."""
    out = {k: None for k in META_KEYS}
    out.update(meta)
    out["format"] = FORMAT_NAME
    out["format_version"] = FORMAT_VERSION
    out["n_samples"] = int(len(columns["k"])) if columns is not None else 0
    out["data_sha256"] = data_checksum(columns) if columns is not None else None
    if out.get("phase") not in PHASES:
        raise RunFileError(f"run metadata phase={out.get('phase')!r}; allowed: {PHASES}")
    if out.get("status") not in STATUSES:
        raise RunFileError(f"run metadata status={out.get('status')!r}; allowed: {STATUSES}")
    return out


def write_run(path: str | os.PathLike, columns: Mapping[str, Any],
              meta: Mapping[str, Any]) -> Path:
    """Write one run to ``path`` (Parquet), crash-safely and never overwriting.

    Parameters
    ----------
    path : path-like
        Final file name (see :func:`run_filename`).
    columns : mapping of str to array
        All of :data:`COLUMN_NAMES`, equal lengths.
    meta : mapping
        Run metadata; the keys of :data:`META_KEYS` (missing ones are stored as
        ``None``; ``format``, ``format_version``, ``n_samples`` and ``data_sha256`` are
        filled in).

    Returns
    -------
    Path
        The path written.

    Raises
    ------
    RunFileError
        A column is missing or mis-shaped, ``phase``/``status`` is not allowed, or the
        file already exists.
    OSError
        The file could not be written (disk full, read-only folder); no temporary file
        is left behind.
    """
    path = Path(path)
    check_not_link(path, "run file", error=RunFileError)
    if os.path.lexists(path):
        raise RunFileError(f"run file {path} already exists; run files are never overwritten")
    cols = column_arrays(columns)
    meta = complete_meta(meta, cols)
    table = pa.Table.from_arrays([pa.array(cols[n], type=t) for n, t, _, _ in COLUMNS],
                                 schema=run_schema(meta))
    fd, tmp = atomic.temp_file(path)
    try:
        with os.fdopen(fd, "wb") as f:
            pq.write_table(table, f, compression="zstd")
            f.flush()
            os.fsync(f.fileno())
        link_no_clobber(tmp, path)
    except BaseException:
        if os.path.lexists(tmp):
            os.unlink(tmp)
        raise
    return path


def rephase_run(path: str | os.PathLike, phase: str) -> Path:
    """Re-file a run under another phase (training -> measurement), never overwriting.

    The steady-performance rule picks the measurement runs after they were recorded as
    training runs.  The run is written to a new file whose name and ``phase`` carry the
    new phase (``meta["recorded_phase"]`` keeps the old one) and the old file is removed
    only after the new one is in place and its columns compare equal.  Calling it again
    after a crash between the two steps finishes the job.

    Returns
    -------
    Path
        The new file.
    """
    from .reader import read_run

    path = Path(path)
    info = parse_run_filename(path.name)
    new = path.with_name(run_filename(info["subject"], info["condition"], phase,
                                      info["run_index"]))
    if new == path:
        return path
    if not new.exists():
        run = read_run(path)
        meta = dict(run.meta)
        meta["recorded_phase"] = run.meta.get("recorded_phase") or run.meta["phase"]
        meta["phase"] = phase
        write_run(new, run.columns, meta)
    if path.exists():
        a, b = read_run(path), read_run(new)
        if not all(np.array_equal(a[c], b[c], equal_nan=True) for c in COLUMN_NAMES):
            raise RunFileError(f"{new} exists but its data differ from {path}; not removing either")
        path.unlink()
        fsync_dir(path.parent)
    return new
