"""Reading run files: the one reader of the suite (experiment, replay and analysis).

Every file is validated as it is read: the metadata strictly
(:func:`~experiment.runfile.format.validate_meta`), the columns, the row count and, from
format version 2 on, the data checksum.  Files of every earlier format version stay
readable.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from hoid.atomic import check_not_link, open_regular

from .format import (COLUMN_NAMES, COLUMNS, META_KEY, RunFileError, data_checksum,
                     measurement_slice, validate_meta)

__all__ = ["Run", "read_meta", "read_run", "find_runs", "meta_of_schema"]


@dataclass(frozen=True)
class Run:
    """One run read back: the columns as float64/int64 arrays and the metadata dict.

    ``run["u"]`` returns a column; ``run.frame()`` a pandas DataFrame; ``run.path`` the
    file.  Metadata shortcuts: ``fs``, ``phase``, ``status``, ``condition``, ``subject``.
    ``checksum`` says what the data checksum check found: ``"ok"``, or ``"none"`` for a
    file of format version 1 (written before checksums).
    """

    columns: dict[str, np.ndarray]
    meta: dict[str, Any]
    path: Path | None = None
    checksum: str = "ok"

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.columns[name]
        except KeyError:
            raise KeyError(f"run has no column {name!r}; columns: {list(self.columns)}") from None

    def __len__(self) -> int:
        return len(self.columns["k"])

    @property
    def fs(self) -> float:
        fs = self.meta.get("fs")
        if fs is None:
            raise RunFileError(f"{self.path}: run metadata fs is missing; allowed: the sample "
                               "rate, a number > 0 (Hz)")
        return float(fs)

    @property
    def phase(self) -> str:
        return self.meta["phase"]

    @property
    def status(self) -> str:
        return self.meta["status"]

    @property
    def condition(self) -> dict[str, Any]:
        return self.meta["condition"]

    @property
    def subject(self) -> str:
        return self.meta["subject"]

    def measurement(self) -> "Run":
        """The measurement part (after the run-in), as a new :class:`Run`."""
        sl = measurement_slice(self.meta)
        return Run({k: v[sl] for k, v in self.columns.items()}, self.meta, self.path,
                   self.checksum)

    def frame(self):
        """The columns as a pandas DataFrame (index: sample)."""
        import pandas as pd

        return pd.DataFrame(self.columns)

    def units(self) -> dict[str, str]:
        """Unit of each column."""
        return {n: u for n, _, u, _ in COLUMNS}


def meta_of_schema(schema: pa.Schema, where: Path, *, journal: bool = False) -> dict[str, Any]:
    """The validated run metadata of an Arrow schema (Parquet footer or journal header)."""
    raw = (schema.metadata or {}).get(META_KEY)
    if raw is None:
        raise RunFileError(f"{where}: not a run file: schema metadata "
                           f"{META_KEY.decode()!r} missing")
    try:
        meta = json.loads(raw)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise RunFileError(f"{where}: run metadata is not valid JSON ({exc}); allowed: one "
                           "JSON object") from None
    except RecursionError:
        raise RunFileError(f"{where}: run metadata is nested too deeply; allowed: one JSON "
                           "object (docs/run-format.md)") from None
    return validate_meta(meta, where, journal=journal)


def _read_parquet(path: Path, reader: Callable[[Path], Any]) -> Any:
    """``reader(path)`` (schema or table) with one clear error for a missing or bad file."""
    check_not_link(path, "run file", error=RunFileError)
    if not path.is_file():
        raise RunFileError(f"{path}: no such run file")
    try:
        with open_regular(path, "run file", error=RunFileError) as f:  # never a link, a FIFO or a device
            return reader(f)
    except (pa.ArrowException, OSError) as exc:
        raise RunFileError(f"{path}: not a Parquet file or truncated (no valid Parquet "
                           f"footer): {exc}") from None


def read_meta(path: str | os.PathLike) -> dict[str, Any]:
    """Only the metadata of a run file (reads the footer, not the data), validated."""
    path = Path(path)
    return meta_of_schema(_read_parquet(path, pq.read_schema), path)


def read_run(path: str | os.PathLike) -> Run:
    """Read a run file and check it.

    Returns
    -------
    Run
        Columns as numpy arrays (float64; ``k`` int64) and the metadata dict.

    Raises
    ------
    RunFileError
        Missing file, not a run file, invalid metadata, a newer format version, columns
        missing or of the wrong type, a row count other than ``n_samples``, or (format
        version 2 on) data that do not match the stored checksum.
    """
    path = Path(path)
    schema = _read_parquet(path, pq.read_schema)
    meta = meta_of_schema(schema, path)
    missing = [n for n in COLUMN_NAMES if n not in schema.names]
    if missing:
        raise RunFileError(f"{path}: columns {', '.join(missing)} missing; a run has "
                           f"{', '.join(COLUMN_NAMES)}")
    for name, typ, _, _ in COLUMNS:
        got = schema.field(name).type
        if got != typ:
            raise RunFileError(f"{path}: column {name!r} is {got}; allowed: {typ}")
    table = _read_parquet(path, pq.read_table)
    if table.num_rows != meta["n_samples"]:
        raise RunFileError(f"{path}: {table.num_rows} rows but metadata n_samples="
                           f"{meta['n_samples']}; the file is damaged")
    try:
        cols = {n: table.column(n).to_numpy() for n in table.column_names}
    except pa.ArrowException as exc:  # nulls in a column
        raise RunFileError(f"{path}: unreadable column values ({exc})") from None
    checksum = "none"
    if meta["format_version"] >= 2:
        got = data_checksum(cols)
        if got != meta["data_sha256"]:
            raise RunFileError(f"{path}: data checksum mismatch (stored data_sha256 "
                               f"{meta['data_sha256'][:12]}..., data give {got[:12]}...): the "
                               "file was changed or damaged after it was written")
        checksum = "ok"
    return Run(cols, meta, path, checksum)


def find_runs(directory: str | os.PathLike, *, phase: str | None = None,
              status: str | None = "complete", condition: str | None = None,
              subject: str | None = None) -> list[Path]:
    """Run files under a data directory (its subject folders) or one subject folder.

    Filters on the metadata (only the footers are read); ``None`` accepts any value.
    The default keeps complete runs only.  Sorted by subject, then run index.

    Examples
    --------
    >>> find_runs("data", phase="measurement", condition="DI-td")  # doctest: +SKIP
    """
    d = Path(directory)
    if not d.is_dir():
        raise RunFileError(f"directory {d} does not exist")
    out = []
    for p in sorted(d.glob("*.parquet")) + sorted(d.glob("*/*.parquet")):
        if p.name.startswith("."):
            continue
        try:
            m = read_meta(p)
        except RunFileError:
            continue  # not a run file (e.g. frequency data next to the runs)
        if ((phase is None or m["phase"] == phase) and (status is None or m["status"] == status)
                and (condition is None or (m.get("condition") or {}).get("name") == condition)
                and (subject is None or m.get("subject") == subject)):
            out.append((str(m.get("subject")), int(m.get("run_index") or 0), p))
    return [p for _, _, p in sorted(out)]
