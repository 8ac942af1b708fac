"""The run-file format itself: columns, metadata keys, names, checksum, validation.

Columns (one row per control step, all float64 unless stated)

============  ======  =====================================================================
name          unit    meaning
============  ======  =====================================================================
``k``         -       sample index (int64), 0 at the start of the run (run-in included)
``t``         s       nominal time of the sample, ``k / fs``
``f_t``       inch    target forcing function at ``t``
``f_d``       inch    disturbance forcing function at ``t`` (0 when switched off)
``u``         inch    control output (the calibrated, scaled input held over the step)
``x``         inch    plant output, ``x = H_ce·(u + f_d)``
``e``         inch    tracking error, ``e = f_t − x``
``raw``       device  raw input value before calibration (joystick axis in [−1, 1], mouse
                      pixels, keyboard level, virtual operator: u)
``t_wall``    s       measured wall-clock time of the step since the run's ``t0``
                      (monotonic clock); ``t0`` as Unix time is ``timing.t0_unix``
``lateness``  s       ``t_wall − t``: how late the step ran against its absolute schedule
============  ======  =====================================================================

Metadata: the schema metadata key ``manctl.run`` holds one JSON object; its keys are
listed in :data:`META_KEYS` and described in ``docs/run-format.md``.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from pathlib import Path
from typing import Any, Literal, Mapping

import numpy as np
import pyarrow as pa

from hoid.errors import DataError, OutputError
from hoid.names import ID_RULE, check_name_length, is_id

__all__ = [
    "FORMAT_NAME", "FORMAT_VERSION", "META_KEY", "META_KEYS", "COLUMNS", "COLUMN_NAMES",
    "PHASES", "STATUSES", "JOURNAL_SUFFIX", "RunFileError", "JournalWriteError",
    "run_schema", "data_checksum", "validate_meta", "timing_stats", "measurement_slice",
    "run_filename", "parse_run_filename", "journal_path", "run_path_of_journal",
]

FORMAT_NAME = "manctl-run"
#: version written by this code; files of every version from 1 on are read
FORMAT_VERSION = 2
META_KEY = b"manctl.run"
JOURNAL_SUFFIX = ".journal.arrows"

Phase = Literal["familiarisation", "training", "measurement"]
Status = Literal["complete", "aborted", "invalid", "partial", "timing"]
PHASES: tuple[str, ...] = ("familiarisation", "training", "measurement")
STATUSES: tuple[str, ...] = ("complete", "aborted", "invalid", "partial", "timing")
_PHASE_TAG = {"familiarisation": "fam", "training": "train", "measurement": "meas"}
_TAG_PHASE = {v: k for k, v in _PHASE_TAG.items()}

#: (name, arrow type, unit, description)
COLUMNS: tuple[tuple[str, pa.DataType, str, str], ...] = (
    ("k", pa.int64(), "-", "sample index from the start of the run"),
    ("t", pa.float64(), "s", "nominal sample time k/fs"),
    ("f_t", pa.float64(), "inch", "target forcing function"),
    ("f_d", pa.float64(), "inch", "disturbance forcing function (0 when off)"),
    ("u", pa.float64(), "inch", "control output held over the step"),
    ("x", pa.float64(), "inch", "plant output x = H_ce (u + f_d)"),
    ("e", pa.float64(), "inch", "tracking error e = f_t - x"),
    ("raw", pa.float64(), "device", "raw input value before calibration"),
    ("t_wall", pa.float64(), "s", "measured wall-clock time of the step since t0"),
    ("lateness", pa.float64(), "s", "t_wall - t, lateness against the absolute schedule"),
)
COLUMN_NAMES: tuple[str, ...] = tuple(c[0] for c in COLUMNS)
_DTYPES = {n: (np.dtype("<i8") if t == pa.int64() else np.dtype("<f8")) for n, t, _, _ in COLUMNS}

#: Top-level metadata keys (all present in every file; ``None`` where not applicable).
#: ``data_sha256`` exists from format version 2 on.
META_KEYS: tuple[str, ...] = (
    "format", "format_version",
    "subject", "session", "run_index", "condition_run_index", "phase", "recorded_phase",
    "status",
    "status_reason", "protocol", "condition", "plant", "preview_time", "display_mode",
    "forcing", "fs", "run_in", "measurement", "duration", "n_samples",
    "input", "display", "software", "timing", "started_utc", "ended_utc", "extra",
    "data_sha256",
)


class RunFileError(DataError):
    """A run file or journal is missing, malformed or would be overwritten.

    The message names the file, the key or value and what is allowed.
    """


class JournalWriteError(RunFileError, OutputError):
    """Writing or fsyncing the crash journal of a run failed (disk full, I/O error).

    Raised on the first failed write so that the run can stop at once; ``path`` is the
    journal, ``rows_saved`` the rows safely on disk before the failure.
    """

    def __init__(self, message: str, path: Path, rows_saved: int):
        super().__init__(message)
        self.path = Path(path)
        self.rows_saved = int(rows_saved)


# --------------------------------------------------------------------------- schema
def run_schema(meta: Mapping[str, Any] | None = None) -> pa.Schema:
    """Arrow schema of a run: the columns with per-column units, plus ``meta`` as JSON."""
    fields = [pa.field(n, t, nullable=False,
                       metadata={b"unit": u.encode(), b"description": d.encode()})
              for n, t, u, d in COLUMNS]
    schema = pa.schema(fields)
    if meta is not None:
        schema = schema.with_metadata({META_KEY: dumps_meta(meta)})
    return schema


def dumps_meta(meta: Mapping[str, Any]) -> bytes:
    """The metadata as stored: JSON, keys sorted."""
    return json.dumps(meta, sort_keys=True, allow_nan=True, default=_json_default).encode()


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"metadata value {o!r} of type {type(o).__name__} is not JSON-serialisable")


def column_arrays(columns: Mapping[str, Any]) -> dict[str, np.ndarray]:
    """The columns as contiguous arrays of their format dtypes, checked for equal length."""
    missing = [n for n in COLUMN_NAMES if n not in columns]
    if missing:
        raise RunFileError(f"run columns {missing} missing; a run needs {list(COLUMN_NAMES)}")
    n = len(np.asarray(columns["k"]))
    out = {}
    for name in COLUMN_NAMES:
        a = np.ascontiguousarray(np.asarray(columns[name], dtype=_DTYPES[name]))
        if a.shape != (n,):
            raise RunFileError(f"run column {name!r} has shape {a.shape}, expected ({n},)")
        out[name] = a
    return out


def data_checksum(columns: Mapping[str, Any]) -> str:
    """SHA-256 of a run's column buffers, as stored in ``data_sha256`` (format >= 2).

    The digest runs over the columns in format order (:data:`COLUMN_NAMES`); for each:
    its name in UTF-8, one NUL byte, then its ``n_samples`` values as little-endian
    int64 (``k``) or IEEE-754 float64 (all others), bit for bit (NaN payloads and the
    sign of zero included).  Returned as 64 lower-case hex digits.
    """
    h = hashlib.sha256()
    for name, a in column_arrays(columns).items():
        h.update(name.encode() + b"\0")
        h.update(a.tobytes())
    return h.hexdigest()


# --------------------------------------------------------------------------- validation
_HEX64 = re.compile(r"[0-9a-f]{64}")
_NUMBERS = {"fs": "> 0", "run_in": ">= 0", "measurement": ">= 0", "duration": ">= 0",
            "preview_time": ">= 0"}
_INTS = {"n_samples": 0, "run_index": 0, "condition_run_index": 0}
_OBJECTS = ("protocol", "condition", "plant", "forcing", "input", "display", "software",
            "timing", "timing_verdict", "extra")
_STRINGS = ("session", "status_reason", "display_mode", "started_utc", "ended_utc")


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def shown(value: Any) -> str:
    """``repr(value)`` for an error line, cut to 80 characters."""
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def validate_meta(meta: Any, where: Any, *, journal: bool = False) -> dict[str, Any]:
    """Check run metadata as read from a file; return it as a dict.

    Types are checked strictly (a number is a JSON number, not a string; an integer is
    not a float or a boolean); keys that may be ``null`` are listed in
    ``docs/run-format.md``.  ``journal=True`` for a journal header (no checksum yet).

    Raises
    ------
    RunFileError
        Naming ``where`` (the file), the key, the value and what is allowed.
    """
    def bad(key: str, allowed: str) -> RunFileError:
        return RunFileError(f"{where}: run metadata {key} = {shown(meta.get(key))}; "
                            f"allowed: {allowed}")

    if not isinstance(meta, dict):
        raise RunFileError(f"{where}: run metadata is a JSON {type(meta).__name__}, not an "
                           "object; allowed: one JSON object (docs/run-format.md)")
    if meta.get("format") != FORMAT_NAME:
        raise bad("format", repr(FORMAT_NAME))
    v = meta.get("format_version")
    if not _is_int(v) or v < 1:
        raise bad("format_version", f"an integer 1..{FORMAT_VERSION}")
    if v > FORMAT_VERSION:
        raise RunFileError(f"{where}: format_version={v} is newer than this reader "
                           f"({FORMAT_VERSION}); allowed: 1..{FORMAT_VERSION}, update the software")
    if meta.get("phase") not in PHASES:
        raise bad("phase", ", ".join(PHASES))
    if meta.get("recorded_phase") is not None and meta["recorded_phase"] not in PHASES:
        raise bad("recorded_phase", "null or " + ", ".join(PHASES))
    if meta.get("status") not in STATUSES:
        raise bad("status", ", ".join(STATUSES))
    if meta.get("subject") is not None and not is_id(meta["subject"]):
        raise bad("subject", ID_RULE)
    for key in _OBJECTS:
        if meta.get(key) is not None and not isinstance(meta[key], dict):
            raise bad(key, "null or a JSON object")
    cond = meta.get("condition")
    if cond is not None:
        if "name" in cond and not is_id(cond["name"]):
            raise RunFileError(f"{where}: run metadata condition.name = {cond['name']!r}; "
                               f"allowed: {ID_RULE}")
        if cond.get("index") is not None and (not _is_int(cond["index"]) or cond["index"] < 0):
            raise RunFileError(f"{where}: run metadata condition.index = {cond['index']!r}; "
                               "allowed: null or an integer >= 0")
    for key in _STRINGS:
        if meta.get(key) is not None and not isinstance(meta[key], str):
            raise bad(key, "null or a string")
    for key, rule in _NUMBERS.items():
        x = meta.get(key)
        if x is None:
            continue
        ok = _is_number(x) and math.isfinite(x) and (x > 0 if rule == "> 0" else x >= 0)
        if not ok:
            raise bad(key, f"null or a finite number {rule} (a JSON number, not a string)")
    for key, lo in _INTS.items():
        x = meta.get(key)
        if key == "n_samples" and not _is_int(x):
            raise bad(key, "an integer >= 0 (the file's row count)")
        if x is not None and (not _is_int(x) or x < lo):
            raise bad(key, f"null or an integer >= {lo}")
    if not journal and v >= 2:
        x = meta.get("data_sha256")
        if not isinstance(x, str) or not _HEX64.fullmatch(x):
            raise bad("data_sha256", "64 lower-case hex digits (SHA-256 of the column "
                                     "buffers; required from format version 2)")
    return meta


# --------------------------------------------------------------------------- timing
def timing_stats(lateness: np.ndarray, fs: float, t_wall: np.ndarray | None = None
                 ) -> dict[str, Any]:
    """Timing statistics of a run's control steps.

    Parameters
    ----------
    lateness : ndarray
        Lateness of each step against the absolute schedule, s.
    fs : float
        Sample rate, Hz.
    t_wall : ndarray, optional
        Wall-clock time of each step since t0, s (default ``k/fs + lateness``).

    Returns
    -------
    dict
        ``steps``; ``missed_steps`` (schedule slots ``[k/fs, (k+1)/fs)`` in which no
        step ran) and ``doubled_steps`` (steps beyond the first in a slot) -- both 0
        when every step ran within its own period; lateness p50, p99, max and mean in ms.
    """
    late = np.asarray(lateness, dtype=float)
    n = late.size
    out: dict[str, Any] = {"steps": int(n), "missed_steps": 0, "doubled_steps": 0,
                           "lateness_p50_ms": 0.0, "lateness_p99_ms": 0.0,
                           "lateness_max_ms": 0.0, "lateness_mean_ms": 0.0}
    if n == 0:
        return out
    if t_wall is None:
        t_wall = np.arange(n) / fs + late
    slot = np.floor(np.asarray(t_wall, dtype=float) * fs + 1e-9).astype(np.int64)
    counts = np.bincount(np.clip(slot, 0, None), minlength=n)[:max(n, 1)]
    out["missed_steps"] = int(np.count_nonzero(counts[:n] == 0))
    out["doubled_steps"] = int(np.sum(np.maximum(counts[:n] - 1, 0))
                               + np.count_nonzero(slot >= n))
    ms = late * 1e3
    out["lateness_p50_ms"] = float(np.percentile(ms, 50))
    out["lateness_p99_ms"] = float(np.percentile(ms, 99))
    out["lateness_max_ms"] = float(ms.max())
    out["lateness_mean_ms"] = float(ms.mean())
    return out


def measurement_slice(meta: Mapping[str, Any]) -> slice:
    """Samples of the measurement part: ``[run_in·fs, (run_in + measurement)·fs)``."""
    fs = float(meta["fs"])
    i0 = int(round(float(meta["run_in"]) * fs))
    i1 = i0 + int(round(float(meta["measurement"]) * fs))
    return slice(i0, i1)


# --------------------------------------------------------------------------- names
_SAFE = re.compile(r"[^A-Za-z0-9.+-]+")


def _safe(s: str) -> str:
    out = _SAFE.sub("-", str(s)).strip("-").lstrip(".")
    if not out:
        raise RunFileError(f"name {s!r} has no file-name-safe characters; allowed: {ID_RULE}")
    return out


def run_filename(subject: str, condition: str, phase: str, run_index: int) -> str:
    """File name of a run: ``<subject>_<condition>_<fam|train|meas>_r<NNN>.parquet``.

    ``run_index`` is the 1-based index of the run within the session; characters other
    than letters, digits, ``.``, ``+`` and ``-`` in subject and condition become ``-``
    (ids that follow :mod:`hoid.names` are used unchanged).
    """
    if phase not in _PHASE_TAG:
        raise RunFileError(f"phase={phase!r}; allowed: {PHASES}")
    name = f"{_safe(subject)}_{_safe(condition)}_{_PHASE_TAG[phase]}_r{int(run_index):03d}.parquet"
    return check_name_length(name)


_NAME_RE = re.compile(r"^(?P<subject>[^_]+)_(?P<condition>[^_]+)_(?P<tag>fam|train|meas)"
                      r"_r(?P<index>\d+)\.parquet$")


def parse_run_filename(name: str) -> dict[str, Any]:
    """Inverse of :func:`run_filename`: subject, condition, phase, run_index."""
    m = _NAME_RE.match(Path(name).name)
    if not m:
        raise RunFileError(f"{name!r} is not a run file name "
                           "(<subject>_<condition>_<fam|train|meas>_r<NNN>.parquet)")
    return {"subject": m["subject"], "condition": m["condition"], "phase": _TAG_PHASE[m["tag"]],
            "run_index": int(m["index"])}


def journal_path(run_path: Any) -> Path:
    """Journal of a run in progress: ``<run file>.journal.arrows`` (hidden)."""
    p = Path(run_path)
    return p.with_name(f".{p.name}{JOURNAL_SUFFIX}")


def run_path_of_journal(journal: Any) -> Path:
    """Run file that a journal belongs to."""
    p = Path(journal)
    name = p.name
    run = name[1:-len(JOURNAL_SUFFIX)] if name.endswith(JOURNAL_SUFFIX) else ""
    if not (name.startswith(".") and run.endswith(".parquet") and len(run) > len(".parquet")):
        raise RunFileError(f"{p} is not a journal of a run; allowed: .<run>.parquet"
                           f"{JOURNAL_SUFFIX} (it is left in place)")
    return p.with_name(run)
