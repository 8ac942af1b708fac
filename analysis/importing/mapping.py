"""The TOML mapping of an import, read and checked into value types.

Every fault is one :class:`hoid.errors.DataError` naming the mapping file, the key, the
value and what is allowed.  The keys are documented in docs/analysis.md ("Bring your own
data") and in :mod:`analysis.importing`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from analysis.importing.readers import FileFormat
from hoid.errors import DataError
from hoid.models.plants import OPERATOR_PLANT_KINDS
from hoid.tomlfile import read_toml

__all__ = ["ImportMapping", "ColumnSpec", "TimeSpec", "RunSpec", "read_mapping",
           "OPERATOR_MODELS", "SIGNALS"]

#: Operator equalisations that can be named for a plant of another kind.
OPERATOR_MODELS = OPERATOR_PLANT_KINDS
#: Signals a mapping can take from a recording.
SIGNALS = ("f_t", "f_d", "x", "u", "e")


def _err(where: Any, key: str, value: Any, allowed: str) -> DataError:
    return DataError(f"{where}: {key} = {value!r}; {allowed}")


@dataclass(frozen=True)
class ColumnSpec:
    """Where one signal is in a file and how to bring it to display units (inch)."""

    signal: str
    name: str | None = None      # column name or path (``data.trial.target``)
    index: int | None = None     # 0-based column of a table
    scale: float = 1.0
    sign: float = 1.0
    shift: int = 0               # samples this stream lags the others (it is advanced)


@dataclass(frozen=True)
class TimeSpec:
    """A time column: checked for a constant rate, resampled when asked."""

    name: str | None = None
    index: int | None = None
    scale: float = 1.0           # to s (0.001 for ms)
    tolerance: float | None = None   # s, largest deviation from a constant-rate grid
    resample: bool = False


@dataclass(frozen=True)
class RunSpec:
    """One ``[[runs]]`` entry, one trial of it."""

    position: int                # 0-based entry in [[runs]]
    file: str
    condition: str
    trial: int | None = None
    run_id: str | None = None
    forcing: str | None = None   # a [forcing.sets] name or a shipped set
    realisation: int | None = None
    target_sign: float = 1.0
    disturbance_sign: float = 1.0
    disturbance: bool = True
    trials: Any = None           # as written ("all", list) before expansion


@dataclass
class ImportMapping:
    """A whole mapping."""

    path: Path
    subject: str
    fs: float | None
    run_in: float
    measurement: float
    preview_time: float
    plant: Any
    operator_model: str | None
    fmt: FileFormat
    time: TimeSpec | None
    columns: dict[str, ColumnSpec]
    forcing: dict[str, Any]               # target/disturbance tables, scaling
    sets: dict[str, dict[str, Any]] = field(default_factory=dict)
    conditions: dict[str, dict[str, Any]] = field(default_factory=dict)
    runs: list[RunSpec] = field(default_factory=list)
    on_duplicate: str = "skip"
    raw: dict[str, Any] = field(default_factory=dict)

    @property
    def folder(self) -> Path:
        return self.path.parent


def _number(m: Mapping, key: str, where: Any, *, default: Any = None, positive: bool = False,
            nonneg: bool = False, name: str | None = None) -> Any:
    v = m.get(key, default)
    name = name or key
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
        raise _err(where, name, v, "allowed: a finite number")
    if positive and not v > 0:
        raise _err(where, name, v, "allowed: a number > 0")
    if nonneg and v < 0:
        raise _err(where, name, v, "allowed: a number >= 0")
    return float(v)


def _sign(v: Any, where: Any, key: str) -> float:
    if isinstance(v, bool) or v not in (1, -1, 1.0, -1.0):
        raise _err(where, key, v, "allowed: 1 or -1")
    return float(v)


def _plant(m: Mapping[str, Any], where: Any):
    from analysis.importing.plants import canonical_plant
    from hoid.models.plants import from_spec

    spec = m.get("plant")
    if not isinstance(spec, Mapping):
        raise _err(where, "plant", spec, "give { num = [...], den = [...] } or { kind = \"SI\", gain = 1.5 }")
    try:
        spec = dict(spec)
        if "kind" in spec and "type" not in spec:
            spec["type"] = spec.pop("kind")
        return canonical_plant(from_spec(spec))
    except (ValueError, TypeError, KeyError) as exc:
        raise _err(where, "plant", m.get("plant"), str(exc)) from None


def _column(sig: str, spec: Any, where: Any, key: str) -> ColumnSpec:
    if isinstance(spec, (str, int)) and not isinstance(spec, bool):
        spec = {"index": spec} if isinstance(spec, int) else {"name": spec}
    if not isinstance(spec, Mapping):
        raise _err(where, key, spec, "allowed: { name = \"col\" } or { index = 0 }, with optional "
                                     "scale, sign, shift")
    unknown = set(spec) - {"name", "index", "path", "scale", "sign", "shift"}
    if unknown:
        raise _err(where, f"{key}.{sorted(unknown)[0]}", spec[sorted(unknown)[0]],
                   "allowed keys: name (or path), index, scale, sign, shift")
    name = spec.get("name", spec.get("path"))
    idx = spec.get("index")
    if (name is None) == (idx is None):
        raise _err(where, key, dict(spec), "give exactly one of name (column or path) and index")
    if idx is not None and (isinstance(idx, bool) or not isinstance(idx, int) or idx < 0):
        raise _err(where, f"{key}.index", idx, "allowed: an integer >= 0 (first column: 0)")
    if name is not None and not isinstance(name, str):
        raise _err(where, f"{key}.name", name, "allowed: a string")
    shift = spec.get("shift", 0)
    if isinstance(shift, bool) or not isinstance(shift, int):
        raise _err(where, f"{key}.shift", shift, "allowed: an integer number of samples")
    scale = _number(spec, "scale", where, default=1.0, name=f"{key}.scale")
    if scale == 0:
        raise _err(where, f"{key}.scale", scale, "allowed: a non-zero number")
    return ColumnSpec(sig, name, idx, scale, _sign(spec.get("sign", 1), where, f"{key}.sign"), shift)


def _format(m: Mapping[str, Any], where: Any) -> FileFormat:
    f = m.get("format", {})
    if not isinstance(f, Mapping):
        raise _err(where, "format", f, "allowed: a table")
    unknown = set(f) - {"comment", "header", "delimiter", "allow_pickle"}
    if unknown:
        k = sorted(unknown)[0]
        raise _err(where, f"format.{k}", f[k], "allowed keys: comment, header, delimiter, allow_pickle")
    comment = f.get("comment")
    if comment is not None and (not isinstance(comment, str) or len(comment) != 1):
        raise _err(where, "format.comment", comment, "allowed: one character, e.g. \"#\" or \"%\"")
    for k in ("header", "allow_pickle"):
        if k in f and not isinstance(f[k], bool):
            raise _err(where, f"format.{k}", f[k], "allowed: true or false")
    delim = f.get("delimiter", ",")
    if delim not in (",", ";", "\t", "tab", " ", "whitespace"):
        raise _err(where, "format.delimiter", delim, "allowed: \",\", \";\", \"\\t\", \" \" (any whitespace)")
    return FileFormat(comment, bool(f.get("header", True)), delim, bool(f.get("allow_pickle", False)))


def _time(m: Mapping[str, Any], where: Any) -> TimeSpec | None:
    t = m.get("time")
    if t is None:
        return None
    if isinstance(t, str):
        t = {"name": t}
    if not isinstance(t, Mapping):
        raise _err(where, "time", t, "allowed: { name = \"t\" } or { index = 0 }, with optional "
                                     "scale, tolerance, resample")
    c = _column("time", {k: v for k, v in t.items() if k in ("name", "index", "path", "scale")}, where, "time")
    unknown = set(t) - {"name", "index", "path", "scale", "tolerance", "resample"}
    if unknown:
        k = sorted(unknown)[0]
        raise _err(where, f"time.{k}", t[k], "allowed keys: name, index, scale, tolerance, resample")
    if "resample" in t and not isinstance(t["resample"], bool):
        raise _err(where, "time.resample", t["resample"], "allowed: true or false")
    tol = _number(t, "tolerance", where, positive=True, name="time.tolerance")
    return TimeSpec(c.name, c.index, c.scale, tol, bool(t.get("resample", False)))


def _runs(m: Mapping[str, Any], where: Any) -> list[RunSpec]:
    runs = m.get("runs")
    if not isinstance(runs, list) or not runs or not all(isinstance(r, Mapping) for r in runs):
        raise _err(where, "runs", runs if not isinstance(runs, list) else len(runs),
                   "needs one or more [[runs]] tables with file and condition")
    out = []
    for i, r in enumerate(runs):
        w = f"runs[{i}]"
        unknown = set(r) - {"file", "condition", "trial", "trials", "run_id", "forcing", "realisation",
                            "target_sign", "disturbance_sign", "disturbance"}
        if unknown:
            k = sorted(unknown)[0]
            raise _err(where, f"{w}.{k}", r[k], "allowed keys: file, condition, trial, trials, run_id, "
                                                 "forcing, realisation, target_sign, disturbance_sign, disturbance")
        for k in ("file", "condition"):
            if not isinstance(r.get(k), str) or not r.get(k):
                raise _err(where, f"{w}.{k}", r.get(k), "required: a string")
        from hoid.names import is_id

        if not is_id(r["condition"]):
            raise _err(where, f"{w}.condition", r["condition"], "allowed: letters, digits, '-', '_' "
                                                                "(an id usable in file names)")
        trial, trials = r.get("trial"), r.get("trials")
        if trial is not None and (isinstance(trial, bool) or not isinstance(trial, int) or trial < 1):
            raise _err(where, f"{w}.trial", trial, "allowed: an integer >= 1 (MATLAB-style, first trial 1)")
        if trials is not None and trial is not None:
            raise _err(where, f"{w}.trials", trials, "give trial or trials, not both")
        if trials is not None and trials != "all" and not (
                isinstance(trials, list) and trials and all(isinstance(t, int) and not isinstance(t, bool)
                                                            and t >= 1 for t in trials)):
            raise _err(where, f"{w}.trials", trials, "allowed: \"all\" or a list of integers >= 1")
        real = r.get("realisation")
        if real is not None and (isinstance(real, bool) or not isinstance(real, int) or real < 1):
            raise _err(where, f"{w}.realisation", real, "allowed: an integer >= 1")
        if "disturbance" in r and not isinstance(r["disturbance"], bool):
            raise _err(where, f"{w}.disturbance", r["disturbance"], "allowed: true or false")
        for k in ("forcing", "run_id"):
            if k in r and not isinstance(r[k], str):
                raise _err(where, f"{w}.{k}", r[k], "allowed: a string")
        out.append(RunSpec(i, r["file"], r["condition"], trial, r.get("run_id"), r.get("forcing"), real,
                           _sign(r.get("target_sign", 1), where, f"{w}.target_sign"),
                           _sign(r.get("disturbance_sign", 1), where, f"{w}.disturbance_sign"),
                           bool(r.get("disturbance", True)), trials))
    return out


_TOP = {"subject", "fs", "run_in", "measurement", "preview_time", "plant", "operator_model", "format",
        "time", "columns", "forcing", "conditions", "runs", "on_duplicate"}


def read_mapping(path: str | Path) -> ImportMapping:
    """Read and check a mapping file.

    Raises
    ------
    DataError
        One line naming the mapping, key, value and what is allowed.
    """
    from hoid.names import is_id

    path = Path(path)
    m, _ = read_toml(path, what="import mapping")  # nesting and size limited, one line
    where = path
    unknown = set(m) - _TOP
    if unknown:
        k = sorted(unknown)[0]
        raise _err(where, k, m[k], f"not a mapping key; allowed: {', '.join(sorted(_TOP))}")
    for key in ("subject", "measurement", "columns", "runs", "plant"):
        if key not in m:
            raise _err(where, key, None, "required")
    if not isinstance(m["subject"], str) or not is_id(m["subject"]):
        raise _err(where, "subject", m["subject"], "allowed: letters, digits, '-', '_'")
    fs = _number(m, "fs", where, positive=True)
    if fs is None and "time" not in m:
        raise _err(where, "fs", None, "required (Hz), unless a [time] column gives the rate")
    T = _number(m, "measurement", where, positive=True)
    run_in = _number(m, "run_in", where, default=0.0, nonneg=True)
    tau_p = _number(m, "preview_time", where, default=0.0, nonneg=True)
    op = m.get("operator_model")
    if op is not None and op not in OPERATOR_MODELS:
        raise _err(where, "operator_model", op, f"allowed: {', '.join(OPERATOR_MODELS)}")
    cols = m["columns"]
    if not isinstance(cols, Mapping):
        raise _err(where, "columns", cols, "allowed: a table signal = { name = ... }")
    bad = [k for k in cols if k not in SIGNALS]
    if bad:
        raise _err(where, f"columns.{bad[0]}", cols[bad[0]], f"allowed signals: {', '.join(SIGNALS)}")
    for need in ("f_t", "x", "u"):
        if need not in cols:
            raise _err(where, f"columns.{need}", None, "required (f_t, x, u; f_d and e optional)")
    columns = {s: _column(s, spec, where, f"columns.{s}") for s, spec in cols.items()}
    dup = m.get("on_duplicate", "skip")
    if dup not in ("skip", "refuse"):
        raise _err(where, "on_duplicate", dup, "allowed: skip, refuse")
    f = m.get("forcing", {})
    if not isinstance(f, Mapping):
        raise _err(where, "forcing", f, "allowed: a table ([forcing.target], [forcing.sets.NAME])")
    sets = f.get("sets", {})
    if not isinstance(sets, Mapping) or not all(isinstance(v, Mapping) for v in sets.values()):
        raise _err(where, "forcing.sets", sets, "allowed: tables [forcing.sets.NAME] with target "
                                                "(and disturbance)")
    conds = m.get("conditions", {})
    if not isinstance(conds, Mapping) or not all(isinstance(v, Mapping) for v in conds.values()):
        raise _err(where, "conditions", conds, "allowed: tables [conditions.NAME] with forcing = \"NAME\"")
    for c, v in conds.items():
        unknown = set(v) - {"forcing"}
        if unknown:
            k = sorted(unknown)[0]
            raise _err(where, f"conditions.{c}.{k}", v[k], "allowed keys: forcing")
    return ImportMapping(path=path, subject=m["subject"], fs=fs, run_in=run_in, measurement=T,
                         preview_time=tau_p, plant=_plant(m, where), operator_model=op,
                         fmt=_format(m, where), time=_time(m, where), columns=columns,
                         forcing={k: v for k, v in f.items() if k != "sets"}, sets=dict(sets),
                         conditions=dict(conds), runs=_runs(m, where), on_duplicate=dup, raw=m)
