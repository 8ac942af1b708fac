"""Reading and validating run files; selecting the measurement runs of a subject.

A run file (``docs/run-format.md``) is checked before it is used.  A bad file is refused
with one :class:`hoid.errors.DataError` that names the file and the fault:

* everything the run-file reader :func:`experiment.runfile.read_run` refuses: not
  Parquet or truncated, not a run file, a newer format version, metadata of the wrong
  type or range, columns missing, a row count other than ``n_samples``, data that do not
  match the stored checksum;
* metadata keys analysis needs missing, forcing metadata incomplete or mistyped;
* NaN or infinite samples in ``t, f_t, f_d, u, x, e``;
* sample rate not as declared: the ``t`` column is not ``k/fs`` (tolerance 1e-6 s);
* too short for run-in + measurement, or a measurement time that is not one base period
  of the forcing functions;
* a declared forcing that is not in the recorded ``f_t``/``f_d``
  (:func:`hoid.frequency.presence.check_forcing`: the refusal names the best-matching
  base period and harmonics), so that no DF is computed at harmonics without power.

Runs whose status is not ``complete`` (``partial``/``aborted``/``invalid``) are skipped
with an :class:`IncompleteRunWarning` unless ``include_incomplete=True``.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

from experiment.runfile import data_checksum, read_manifest, read_run
from experiment.runfile.checks import check_signals
from hoid.errors import DataError
from hoid.frequency.data import FrequencyData
from hoid.models.plants import ControlledElement
from hoid.frequency.presence import check_forcing

from analysis.checks import (refuse_duplicates, refuse_foreign, refuse_inconsistent,
                             unverifiable)

__all__ = [
    "IncompleteRunWarning",
    "MeasurementRun",
    "load_run",
    "select_runs",
    "SubjectRuns",
    "REQUIRED_META",
]

#: Metadata keys analysis needs (a subset of experiment.runfile.META_KEYS).
REQUIRED_META: tuple[str, ...] = ("subject", "phase", "status", "condition", "plant",
                                  "preview_time", "forcing", "fs", "run_in", "measurement",
                                  "n_samples")
_SIGNAL_COLUMNS = ("t", "f_t", "f_d", "u", "x", "e")
_MANIFEST = "session.json"


class IncompleteRunWarning(UserWarning):
    """A run that is not ``complete`` was skipped."""


@dataclass(frozen=True)
class MeasurementRun:
    """A validated run: its samples, metadata and the forcing it was driven with.

    Attributes
    ----------
    path : Path
    meta : dict
        The run metadata (``docs/run-format.md``).
    signals : dict of ndarray
        ``t, f_t, f_d, u, x, e`` (s, inch).
    fs, run_in, measurement : float
        Hz, s, s.
    k_t, k_d : ndarray of int
        Target / disturbance harmonics (``k_d`` empty when the disturbance is off).
    phase_t : ndarray
        Target phases of this run's realisation, rad.
    amp_t, amp_d : ndarray
        Forcing amplitudes, inch.
    plant : ControlledElement
    preview_time : float
        s.
    data_sha256 : str
        Checksum of the run's data (stored from format version 2, else computed): two
        files with the same one are the same run.
    """

    path: Path
    meta: dict[str, Any]
    signals: dict[str, np.ndarray]
    fs: float
    run_in: float
    measurement: float
    k_t: np.ndarray
    k_d: np.ndarray
    phase_t: np.ndarray
    amp_t: np.ndarray
    amp_d: np.ndarray
    plant: ControlledElement
    preview_time: float
    data_sha256: str = ""

    @property
    def subject(self) -> str:
        return str(self.meta["subject"])

    @property
    def condition(self) -> str:
        return str(self.meta["condition"]["name"])

    @property
    def status(self) -> str:
        return str(self.meta["status"])

    @property
    def base_period(self) -> float:
        return self.measurement

    def frequency_data(self, *, omega_max: float | None = None) -> FrequencyData:
        """Frequency data of this run (per-run coefficients kept)."""
        from analysis.fourier import run_frequency_data

        return run_frequency_data(
            self.signals, fs=self.fs, run_in=self.run_in, base_period=self.measurement,
            k_t=self.k_t, k_d=self.k_d, plant=self.plant, preview_time=self.preview_time,
            omega_max=omega_max,
            meta={"file": self.path.name, "subject": self.subject, "condition": self.condition,
                  "realisation": self.meta["forcing"]["target"].get("realisation")})


def _fault(path: Path, msg: str) -> DataError:
    return DataError(f"{path}: {msg}")


def _forcing(path: Path, f: Any, which: str, T: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    if not isinstance(f, Mapping):
        raise _fault(path, f"metadata forcing.{which} is {f!r}; expected an object with "
                           "harmonics, amplitude, phase, base_period")
    missing = [k for k in ("harmonics", "amplitude", "phase", "base_period") if k not in f]
    if missing:
        raise _fault(path, f"metadata forcing.{which} lacks {', '.join(missing)}")
    def numbers(key: str, kind: type | tuple[type, ...]) -> list:
        v = f[key]
        if not isinstance(v, list) or not all(isinstance(x, kind) and not isinstance(x, bool)
                                              for x in v):
            what = "integers" if kind is int else "numbers"
            raise _fault(path, f"metadata forcing.{which}.{key} = {str(v)[:60]}; allowed: a "
                               f"list of {what} (JSON numbers, not strings)")
        return v

    k = np.asarray(numbers("harmonics", int), dtype=np.int64)
    a = np.asarray(numbers("amplitude", (int, float)), dtype=float)
    ph = np.asarray(numbers("phase", (int, float)), dtype=float)
    T_f = f["base_period"]
    if isinstance(T_f, bool) or not isinstance(T_f, (int, float)):
        raise _fault(path, f"metadata forcing.{which}.base_period = {T_f!r}; allowed: a number, s")
    if not (k.shape == a.shape == ph.shape) or k.ndim != 1 or k.size == 0:
        raise _fault(path, f"metadata forcing.{which}: harmonics, amplitude and phase must be "
                           f"equal-length non-empty lists (got {k.size}, {a.size}, {ph.size})")
    if abs(float(f["base_period"]) - T) > 1e-9 * T:
        raise _fault(path, f"forcing.{which}.base_period={f['base_period']} s differs from the "
                           f"measurement time {T} s; the window must be exactly one base period")
    return k, a, ph


def load_run(path: str | os.PathLike) -> MeasurementRun:
    """Read and validate one run file.

    Raises
    ------
    DataError
        Naming the file and the fault (see module docstring).
    """
    path = Path(path)
    run = read_run(path)  # format, metadata types, columns, row count, data checksum
    meta = run.meta
    missing = [k for k in REQUIRED_META if meta.get(k) is None]
    if missing:
        raise _fault(path, f"run metadata lacks {', '.join(missing)}")
    if "name" not in meta["condition"]:
        raise _fault(path, "run metadata condition lacks name")
    sig = {c: run[c] for c in _SIGNAL_COLUMNS}
    # k without gaps, finite samples, e = f_t - x, f_t = declared forcing (as replay checks)
    check_signals(run.columns, meta, path,
                  forcing=(meta.get("input") or {}).get("kind") != "imported")
    fs = float(meta["fs"])  # > 0, checked by the reader
    n = len(sig["t"])  # = n_samples, checked by the reader
    dev = np.abs(sig["t"] - np.arange(n) / fs)
    if n and dev.max() > 1e-6:
        dt = np.median(np.diff(sig["t"])) if n > 1 else float("nan")
        raise _fault(path, f"sample rate not as declared: t column steps {dt:.6g} s "
                           f"({1 / dt if dt else float('nan'):.6g} Hz), metadata fs={fs} Hz")
    run_in, T = float(meta["run_in"]), float(meta["measurement"])
    need = int(round(run_in * fs)) + int(round(T * fs))
    if n < need:
        raise _fault(path, f"too short: {n} samples ({n / fs:.2f} s) but run-in {run_in} s + "
                           f"measurement {T} s need {need} samples")
    forcing = meta["forcing"]
    k_t, a_t, ph_t = _forcing(path, forcing.get("target"), "target", T)
    dist = forcing.get("disturbance")
    if dist is None:
        k_d, a_d = np.zeros(0, np.int64), np.zeros(0)
    else:
        k_d, a_d, _ = _forcing(path, dist, "disturbance", T)
    n_meas = int(round(T * fs))
    for which, k in (("target", k_t), ("disturbance", k_d)):
        if k.size and (k.min() < 1 or 2 * k.max() >= n_meas):
            raise _fault(path, f"metadata forcing.{which}.harmonics run from {int(k.min())} to "
                               f"{int(k.max())}; allowed: 1 to {(n_meas - 1) // 2} (below the "
                               f"Nyquist frequency of {n_meas} samples per base period)")
    check_forcing(sig, fs=fs, run_in=run_in, measurement=T, k_t=k_t, k_d=k_d, where=str(path))
    try:
        plant = ControlledElement.from_dict(meta["plant"])
    except (ValueError, TypeError) as exc:
        raise _fault(path, f"metadata plant {meta['plant']!r} is invalid: {exc}") from None
    digest = meta["data_sha256"] if run.checksum == "ok" else data_checksum(run.columns)
    return MeasurementRun(path, meta, sig, fs, run_in, T, k_t, k_d, ph_t, a_t, a_d, plant,
                          float(meta["preview_time"]), digest)


@dataclass
class SubjectRuns:
    """The measurement runs of one subject, by condition, and what was skipped.

    ``subject`` is the folder name (unique within a cohort root); the ids written in the
    runs' metadata are collected in ``metadata_subjects``.

    ``runs[condition]`` lists validated runs in run order; ``skipped`` lists
    ``(file, reason)`` for incomplete runs and ``errors`` ``(file, message)`` for bad files.
    ``order`` is the protocol's condition order (``condition.index`` of the metadata).
    """

    subject: str
    root: Path
    runs: dict[str, list[MeasurementRun]] = field(default_factory=dict)
    skipped: list[tuple[str, str]] = field(default_factory=list)
    errors: list[tuple[str, str]] = field(default_factory=list)
    source: str = "metadata"
    order: list[str] = field(default_factory=list)
    #: subject ids found in the runs' metadata (the folder name is the subject id used)
    metadata_subjects: set[str] = field(default_factory=set)
    #: condition order of the session (from the manifest; empty without one)
    session_order: list[str] = field(default_factory=list)
    #: ``(file, why)`` for runs used that cannot be verified (format version 1)
    unverifiable: list[tuple[str, str]] = field(default_factory=list)


def _manifest_files(folder: Path) -> tuple[dict[str, list[Path]], list[str]] | None:
    mpath = folder / _MANIFEST
    if not mpath.is_file():
        return None
    data = read_manifest(mpath)  # UTF-8 JSON object of the documented structure
    if data.get("subject") != folder.name:
        raise DataError(f"{mpath}: the session manifest is of subject {data.get('subject')!r}, "
                        f"but it is in folder {folder.name!r}; allowed: a subject's session in "
                        "the folder of its id (a copied or moved folder is not a new subject)")
    by_index = {r.get("run_index"): r for r in data.get("runs", [])}
    out: dict[str, list[Path]] = {}
    order = list(data.get("plan", {}).get("order", [])) or list(data.get("conditions", {}))
    for name, cond in data.get("conditions", {}).items():
        files = []
        for entry in cond.get("measurement_runs", []) or []:
            if isinstance(entry, Mapping):
                entry = entry.get("file", entry.get("run_index"))
            if isinstance(entry, (int, np.integer)):
                rec = by_index.get(int(entry))
                if rec is None or not rec.get("file"):
                    raise DataError(f"{mpath}: condition {name!r} lists run {entry}, which has no file")
                entry = rec["file"]
            files.append(folder / Path(str(entry)).name)
        if files:
            out[name] = files
    return out, order


def select_runs(folder: str | os.PathLike, *, include_incomplete: bool = False,
                strict: bool = False) -> SubjectRuns:
    """Validated measurement runs of one subject folder, grouped by condition.

    Uses the session manifest (``session.json``) when present; otherwise every
    ``*.parquet`` whose metadata says ``phase == "measurement"``.

    Parameters
    ----------
    folder : path
        ``DATA_DIR/<subject>``.
    include_incomplete : bool
        Keep runs whose status is not ``complete`` (default: skip them with a warning).
    strict : bool
        Raise on the first bad file instead of recording it in ``errors``.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise DataError(f"{folder}: not a subject folder")
    listed = _manifest_files(folder)
    result = SubjectRuns(subject=folder.name, root=folder)
    if listed is not None and listed[0]:
        candidates: Iterable[tuple[str | None, Path]] = [
            (c, p) for c, ps in listed[0].items() for p in ps]
        result.source = "manifest"
        result.order = listed[1]
    else:
        candidates = [(None, p) for p in sorted(folder.glob("*.parquet"))]
    for cond, p in candidates:
        try:
            if not p.is_file():
                raise _fault(p, "listed in the session manifest but missing")
            run = load_run(p)
        except DataError as exc:
            if strict:
                raise
            result.errors.append((p.name, str(exc)))
            continue
        if cond is None and run.meta["phase"] != "measurement":
            continue
        if run.status != "complete" and not include_incomplete:
            reason = run.meta.get("status_reason") or ""
            warnings.warn(f"{p}: skipped, status {run.status!r} {reason}".rstrip(),
                          IncompleteRunWarning, stacklevel=2)
            result.skipped.append((p.name, f"status {run.status}"))
            continue
        result.metadata_subjects.add(run.subject)
        foreign = refuse_foreign(run, folder.name)
        if foreign is not None:
            if strict:
                raise DataError(foreign)
            result.errors.append((p.name, foreign))
            continue
        result.runs.setdefault(run.condition if cond is None else cond, []).append(run)
    seen: dict[str, str] = {}
    for name in list(result.runs):
        runs = sorted(result.runs[name], key=lambda r: int(r.meta.get("run_index") or 0))
        runs, dup = refuse_duplicates(runs, seen)
        runs, bad = refuse_inconsistent(name, runs)
        if (dup or bad) and strict:
            raise DataError((dup + bad)[0][1])
        result.errors += dup + bad
        result.unverifiable += [(r.path.name, w) for r in runs
                                if (w := unverifiable(r)) is not None]
        if runs:
            result.runs[name] = runs
        else:
            del result.runs[name]
    # protocol order (condition index in the metadata), so that subjects with different
    # (Latin-square) session orders report their conditions in the same order
    result.session_order = [c for c in result.order if c in result.runs]
    result.order = sorted(result.runs, key=lambda c: (int(
        result.runs[c][0].meta["condition"].get("index") or 0), c))
    return result
