"""Reference tables of the thesis, shipped in ``data/reference/*.toml``, loaded and validated.

Every file records its ``source`` (thesis part and table) and ``notes`` on
inconsistencies; ``data/README.md`` lists them all.  Kinds of table:

``parameters``   operator parameter sets per condition (Paper I Table III, Paper II
                 Table II, App. Tables 4.1 and 5.1, Prelim. Table 7.2)
``limits``       parameter limits [min, max] (+ pool step counts / sizes)
                 (Paper II Table III, Paper I Table IV, App. Table 1.3)
``pools``        limits and per-pool step counts and sizes (App. Table 2.1)
``pool_sizes``   candidate-pool sizes (App. Table 2.2)

Public names
------------
PARAMETER_NAMES
available_tables() -> tuple[str, ...]
load_table(name) -> ReferenceTable            (validated, cached)
conditions(table) -> tuple[str, ...]
condition(table, cond) -> ReferenceCondition  (plant, preview time, params, printed plant)
parameter_set(table, cond) -> dict[str, float]
limits(table, column="limits") -> dict[str, (min, max)]
pool_steps(table, pool=None, *, density=None) -> dict[str, int]
step_sizes(table, pool=None) -> dict[str, float]      (as printed)
pool_vector(lo, hi, n) -> ndarray                       (Paper I Eq. 21)
pool_sizes(table="app_table2_2", *, corrected=True) -> dict[pool, {"SI": n, "DI": n}]

Parameter names are those of :mod:`hoid.models.operator`: K_e, T_Le, T_le, tau_v,
omega_nms, zeta_nms, K_f, tau_f, T_lf, K_n, tau_n, T_ln.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping

import numpy as np

from hoid.errors import DataError, HoidError
from hoid.models.parameters import PARAMETER_NAMES
from hoid.models.plants import ControlledElement, from_spec
from hoid.resources import reference_dir
from hoid.tomlfile import read_toml

__all__ = [
    "PARAMETER_NAMES",
    "ReferenceTable",
    "ReferenceCondition",
    "available_tables",
    "load_table",
    "conditions",
    "condition",
    "parameter_set",
    "limits",
    "pool_steps",
    "step_sizes",
    "pool_vector",
    "pool_sizes",
]


_KINDS = ("parameters", "limits", "pools", "pool_sizes")
_COMMON = {"kind", "source", "description", "notes"}


@dataclass(frozen=True)
class ReferenceCondition:
    """One condition (column) of a parameter table."""

    id: str
    params: Mapping[str, float]
    plant: ControlledElement | None
    plant_printed: str
    preview_time: float | None


@dataclass(frozen=True)
class ReferenceTable:
    """A validated reference table; ``data`` is the file content (read-only)."""

    name: str
    path: Path
    kind: str
    source: str
    description: str
    notes: tuple[str, ...]
    data: Mapping[str, Any] = field(repr=False)
    conditions: Mapping[str, ReferenceCondition] = field(default_factory=dict, repr=False)


def _err(path: Path, key: str, value: Any, allowed: str) -> DataError:
    return DataError(f"{path}: key '{key}' = {value!r} is invalid: {allowed}")


def _num(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _check_keys(path: Path, prefix: str, d: Mapping[str, Any], allowed: set[str]) -> None:
    for k in d:
        if k not in allowed:
            raise _err(path, prefix + k, d[k], f"unknown key; allowed: {', '.join(sorted(allowed))}")


def _check_names(path: Path, prefix: str, d: Any, *, value_check, what: str) -> dict[str, Any]:
    if not isinstance(d, Mapping):
        raise _err(path, prefix.rstrip("."), d, f"must be a table of parameter name = {what}")
    for k, v in d.items():
        if k not in PARAMETER_NAMES:
            raise _err(path, prefix + k, v, f"unknown parameter; allowed: {', '.join(PARAMETER_NAMES)}")
        if not value_check(v):
            raise _err(path, prefix + k, v, f"must be {what}")
    return dict(d)


def _limit_ok(v: Any) -> bool:
    return isinstance(v, list) and len(v) == 2 and all(_num(x) for x in v) and v[0] < v[1]


def _steps_ok(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 2


def _pos_ok(v: Any) -> bool:
    return _num(v) and v > 0


def _validate(name: str, path: Path, d: Mapping[str, Any]) -> ReferenceTable:
    kind = d.get("kind")
    if kind not in _KINDS:
        raise _err(path, "kind", kind, f"one of {', '.join(_KINDS)}")
    if not isinstance(d.get("source"), str) or not d["source"].strip():
        raise _err(path, "source", d.get("source"), "a non-empty string naming the thesis part and table (e.g. \"Paper II Table III\")")
    notes = d.get("notes", [])
    if not isinstance(notes, list) or not all(isinstance(n, str) for n in notes):
        raise _err(path, "notes", notes, "a list of strings")
    conds: dict[str, ReferenceCondition] = {}
    if kind == "parameters":
        _check_keys(path, "", d, _COMMON | {"conditions"})
        cs = d.get("conditions")
        if not isinstance(cs, Mapping) or not cs:
            raise _err(path, "conditions", cs, "a non-empty table of conditions")
        for cid, c in cs.items():
            p = f"conditions.{cid}."
            if not isinstance(c, Mapping):
                raise _err(path, p.rstrip("."), c, "a table with params (and plant, preview_time)")
            _check_keys(path, p, c, {"params", "plant", "plant_printed", "preview_time"})
            if "params" not in c:
                raise _err(path, p + "params", None, "missing; a table of parameter name = number >= 0")
            params = _check_names(path, p + "params.", c["params"], value_check=lambda v: _num(v) and v >= 0,
                                  what="a number >= 0")
            plant = None
            if "plant" in c:
                try:
                    plant = from_spec(c["plant"])
                except HoidError as exc:
                    raise _err(path, p + "plant", c["plant"], str(exc)) from None
            tp = c.get("preview_time")
            if tp is not None and not (_num(tp) and tp >= 0):
                raise _err(path, p + "preview_time", tp, "a number >= 0 (s)")
            conds[cid] = ReferenceCondition(cid, MappingProxyType({k: float(v) for k, v in params.items()}),
                                            plant, str(c.get("plant_printed", "")),
                                            None if tp is None else float(tp))
    elif kind == "limits":
        _check_keys(path, "", d, _COMMON | {"limits", "pool_steps", "step_sizes", "initial_steps",
                                            "combined_SI", "combined_DI"})
        if "limits" not in d:
            raise _err(path, "limits", None, "missing; a table of name = [min, max]")
        for sec in ("limits", "combined_SI", "combined_DI"):
            if sec in d:
                _check_names(path, sec + ".", d[sec], value_check=_limit_ok, what="[min, max] with min < max")
        for sec in ("pool_steps", "initial_steps"):
            if sec in d:
                _check_names(path, sec + ".", d[sec], value_check=lambda v: _steps_ok(v) or v == 1 and sec == "initial_steps",
                             what="an integer >= 2" if sec == "pool_steps" else "an integer >= 1")
        if "step_sizes" in d:
            _check_names(path, "step_sizes.", d["step_sizes"], value_check=_pos_ok, what="a number > 0")
    elif kind == "pools":
        _check_keys(path, "", d, _COMMON | {"limits", "pools"})
        _check_names(path, "limits.", d.get("limits"), value_check=_limit_ok, what="[min, max] with min < max")
        pools = d.get("pools")
        if not isinstance(pools, Mapping) or not pools:
            raise _err(path, "pools", pools, "a non-empty table of pools")
        for pid, pdef in pools.items():
            if not isinstance(pdef, Mapping):
                raise _err(path, f"pools.{pid}", pdef, "a table with steps and step_sizes")
            _check_keys(path, f"pools.{pid}.", pdef, {"steps", "step_sizes"})
            _check_names(path, f"pools.{pid}.steps.", pdef.get("steps"), value_check=_steps_ok,
                         what="an integer >= 2")
            if "step_sizes" in pdef:
                _check_names(path, f"pools.{pid}.step_sizes.", pdef["step_sizes"], value_check=_pos_ok,
                             what="a number > 0")
    else:  # pool_sizes
        _check_keys(path, "", d, _COMMON | {"sizes", "columns_swapped"})
        if not isinstance(d.get("columns_swapped", False), bool):
            raise _err(path, "columns_swapped", d["columns_swapped"], "true or false")
        sizes = d.get("sizes")
        if not isinstance(sizes, Mapping) or not sizes:
            raise _err(path, "sizes", sizes, "a non-empty table pool = {SI = n, DI = n}")
        for pid, s in sizes.items():
            if not isinstance(s, Mapping) or set(s) != {"SI", "DI"} or not all(_pos_ok(v) for v in s.values()):
                raise _err(path, f"sizes.{pid}", s, "a table with SI and DI sizes > 0")
    return ReferenceTable(name, path, kind, d["source"], str(d.get("description", "")), tuple(notes),
                          MappingProxyType(dict(d)), MappingProxyType(conds))


def available_tables() -> tuple[str, ...]:
    """Names of the shipped reference tables."""
    return tuple(sorted(p.stem for p in reference_dir().glob("*.toml")))


@lru_cache(maxsize=None)
def _load_path(path: Path) -> ReferenceTable:
    d, _ = read_toml(path, what="reference table")
    return _validate(path.stem, path, d)


def load_table(name: str | Path) -> ReferenceTable:
    """Load and validate a table by name (e.g. ``"paper2_table2"``) or ``.toml`` path."""
    s = str(name)
    path = Path(s) if (isinstance(name, Path) or s.endswith(".toml")) else reference_dir() / f"{s}.toml"
    if not path.is_file():
        raise DataError(f"unknown reference table {s!r}; shipped tables: {', '.join(available_tables())}")
    return _load_path(path.resolve())


def _need(t: ReferenceTable, kinds: tuple[str, ...], what: str) -> None:
    if t.kind not in kinds:
        raise DataError(f"reference table {t.name!r} ({t.path}) is of kind {t.kind!r}; {what} needs a table of "
                        f"kind {' or '.join(kinds)}")


def conditions(table: str) -> tuple[str, ...]:
    """Condition ids of a parameter table (e.g. ``("SI", "DI")``)."""
    t = load_table(table)
    _need(t, ("parameters",), "conditions()")
    return tuple(t.conditions)


def condition(table: str, cond: str) -> ReferenceCondition:
    """One condition of a parameter table."""
    t = load_table(table)
    _need(t, ("parameters",), "condition()")
    if cond not in t.conditions:
        raise DataError(f"reference table {t.name!r} has no condition {cond!r}; it has {', '.join(t.conditions)}")
    return t.conditions[cond]


def parameter_set(table: str, cond: str) -> dict[str, float]:
    """Operator parameters of one condition, e.g. ``parameter_set("paper2_table2", "DI")``."""
    return dict(condition(table, cond).params)


def limits(table: str, column: str = "limits") -> dict[str, tuple[float, float]]:
    """Parameter limits ``name -> (min, max)``; ``column`` selects e.g. ``"combined_DI"``
    of App. Table 1.3."""
    t = load_table(table)
    _need(t, ("limits", "pools"), "limits()")
    if column not in t.data or column in ("pool_steps", "step_sizes", "initial_steps"):
        cols = [c for c in ("limits", "combined_SI", "combined_DI") if c in t.data]
        raise DataError(f"reference table {t.name!r} has no limits column {column!r}; it has {', '.join(cols)}")
    return {k: (float(v[0]), float(v[1])) for k, v in t.data[column].items()}


def pool_steps(table: str, pool: str | None = None, *, density: int | None = None) -> dict[str, int]:
    """Candidate-pool step counts ``n_theta``.

    Parameters
    ----------
    table : str
        ``"paper2_table3"`` (one pool), ``"app_table2_1"`` (give ``pool``, e.g.
        ``"CP5"``) or ``"paper1_table4"`` (give ``density`` d_CP: n = n_theta,1·d_CP,
        Paper I Eq. 20).
    """
    t = load_table(table)
    _need(t, ("limits", "pools"), "pool_steps()")
    if t.kind == "pools":
        pools = t.data["pools"]
        if pool not in pools:
            raise DataError(f"reference table {t.name!r}: pool={pool!r} unknown; pools: {', '.join(pools)}")
        return dict(pools[pool]["steps"])
    if "pool_steps" in t.data:
        return dict(t.data["pool_steps"])
    if "initial_steps" in t.data:
        if isinstance(density, bool) or not isinstance(density, int) or density < 1:
            raise DataError(f"reference table {t.name!r} holds initial steps n_theta,1: give density "
                            f"(d_CP, an integer >= 1), got {density!r}")
        return {k: int(v) * density for k, v in t.data["initial_steps"].items()}
    raise DataError(f"reference table {t.name!r} has no pool steps")


def step_sizes(table: str, pool: str | None = None) -> dict[str, float]:
    """Step sizes as printed (rounded) — compare :func:`pool_vector`."""
    t = load_table(table)
    _need(t, ("limits", "pools"), "step_sizes()")
    if t.kind == "pools":
        pools = t.data["pools"]
        if pool not in pools:
            raise DataError(f"reference table {t.name!r}: pool={pool!r} unknown; pools: {', '.join(pools)}")
        return {k: float(v) for k, v in pools[pool].get("step_sizes", {}).items()}
    if "step_sizes" not in t.data:
        raise DataError(f"reference table {t.name!r} prints no step sizes")
    return {k: float(v) for k, v in t.data["step_sizes"].items()}


def pool_vector(lo: float, hi: float, n: int) -> np.ndarray:
    """Candidate values of one parameter, Paper I Eq. 21: ``lo + (hi − lo)/(n − 1)·[0..n−1]``."""
    if not (isinstance(n, (int, np.integer)) and n >= 2) or not lo < hi:
        raise DataError(f"pool_vector: need lo < hi and n >= 2, got lo={lo!r}, hi={hi!r}, n={n!r}")
    return lo + (hi - lo) / (n - 1) * np.arange(n)


def pool_sizes(table: str = "app_table2_2", *, corrected: bool = True) -> dict[str, dict[str, float]]:
    """Candidate-pool sizes per pool, ``{"CP1": {"SI": ..., "DI": ...}, ...}``.

    With ``corrected`` (default) the swapped columns of App. Table 2.2 are put right
    (``columns_swapped = true`` in the file); ``corrected=False`` gives them as printed.
    """
    t = load_table(table)
    _need(t, ("pool_sizes",), "pool_sizes()")
    swap = corrected and bool(t.data.get("columns_swapped", False))
    out = {}
    for pid, s in t.data["sizes"].items():
        si, di = float(s["SI"]), float(s["DI"])
        out[pid] = {"SI": di, "DI": si} if swap else {"SI": si, "DI": di}
    return out
