"""The forcing of each imported run, as run metadata (docs/run-format.md).

Where a run's forcing comes from, first match wins:

1. ``forcing = "NAME"`` in its ``[[runs]]`` entry, then in ``[conditions.<condition>]``:
   a table ``[forcing.sets.NAME]`` of the mapping, else a shipped forcing set
   (:func:`hoid.forcing.load_forcing`; its realisation from ``realisation``);
2. the mapping's ``[forcing.target]`` / ``[forcing.disturbance]``.

A sine table is ``set = "NAME"`` (a shipped set), or ``harmonics``, ``amplitudes``,
``phases`` (inch, rad, sine form ``A sin(ω t + φ)`` from the start of the measurement
window), each a list or the path of an array in the file (``"forcing.k_t"``), or
``from_signal = true``: the lines of the recorded ``f_t`` (``f_d``) over the measurement
window, with their amplitudes and phases.  ``target_sign``/``disturbance_sign = -1`` add
π to the phases of that run's forcing.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from analysis.importing.mapping import ImportMapping, RunSpec
from analysis.importing.readers import Recording
from hoid.errors import DataError

__all__ = ["run_forcing"]

_SCALINGS = ("plant_input", "output_equivalent")


def _tables(m: ImportMapping, run: RunSpec, where: str) -> tuple[str, Mapping[str, Any]]:
    name = run.forcing or (m.conditions.get(run.condition) or {}).get("forcing")
    if name is None:
        if "target" not in m.forcing:
            raise DataError(f"{where}: no forcing for condition {run.condition!r}; give "
                            "[forcing.target], [conditions.NAME] forcing = \"SET\" or forcing in [[runs]]")
        return "mapping", m.forcing
    if not isinstance(name, str):
        raise DataError(f"{m.path}: conditions.{run.condition}.forcing = {name!r}; allowed: a string")
    if name in m.sets:
        if "target" not in m.sets[name]:
            raise DataError(f"{m.path}: forcing.sets.{name} lacks target; allowed: target = {{...}} "
                            "(and disturbance)")
        return name, m.sets[name]
    from hoid.forcing import load_forcing

    try:
        fs = load_forcing(name)
    except (DataError, OSError, ValueError) as exc:
        raise DataError(f"{where}: forcing = {name!r} is neither a [forcing.sets] table of the "
                        f"mapping nor a shipped set ({str(exc).splitlines()[0]})") from None
    t = {"target": {"set": name}}
    if fs.has_disturbance:
        t["disturbance"] = {"set": name}
    return name, t


def _numbers(v: Any, rec: Recording, trial: int | None, key: str, where: str, kind: type) -> np.ndarray:
    if isinstance(v, str):
        if rec.tree is None:
            raise DataError(f"{where}: {key} = {v!r}: arrays by path exist in NPZ/.mat files only")
        a = rec.column(name=v, trial=trial, key=key)
    else:
        try:
            a = np.asarray(v, float)
        except (TypeError, ValueError):
            raise DataError(f"{where}: {key} = {str(v)[:60]}; allowed: a list of numbers or the "
                            "path of an array in the file") from None
    a = np.ravel(a)
    if kind is int:
        if not np.all(a == np.round(a)):
            raise DataError(f"{where}: {key} = {a[:8].tolist()}; allowed: integers (harmonics of "
                            "the measurement window)")
        return a.astype(np.int64)
    return a


def _sines(t: Mapping[str, Any], which: str, label: str, m: ImportMapping, run: RunSpec,
           rec: Recording, signals: Mapping[str, np.ndarray], fs: float, where: str) -> dict[str, Any]:
    from hoid.forcing import load_forcing
    from hoid.frequency.spectral import fourier_coefficients

    T = m.measurement
    key = f"forcing.{which}" if label == "mapping" else f"forcing.sets.{label}.{which}"
    if not isinstance(t, Mapping):
        raise DataError(f"{m.path}: {key} = {t!r}; allowed: a table")
    real = None
    if "set" in t:
        set_name = str(t["set"])
        try:
            s = load_forcing(set_name)
        except (DataError, OSError, ValueError) as exc:
            raise DataError(f"{m.path}: {key}.set = {set_name!r}: {str(exc).splitlines()[0]}") from None
        if abs(s.base_period - T) > 1e-9 * T:
            raise DataError(f"{m.path}: {key}.set = {set_name!r} has base period {s.base_period:g} s; "
                            f"measurement = {T:g} s must be one base period")
        if which == "target":
            real = run.realisation or 1
            try:
                ms = s.target(real)
            except Exception as exc:                         # ParameterError: realisation range
                raise DataError(f"{where}: realisation = {real}: {exc}") from None
        else:
            ms = s.disturbance
            if ms is None:
                raise DataError(f"{m.path}: {key}.set = {set_name!r} has no disturbance")
        h, a, p = np.asarray(ms.harmonics), np.asarray(ms.amplitudes, float), np.asarray(ms.phases, float)
        name = s.name
    elif t.get("from_signal"):
        from hoid.frequency.presence import recorded_lines

        sig = "f_t" if which == "target" else "f_d"
        if sig not in signals:
            raise DataError(f"{m.path}: {key}.from_signal = true needs columns.{sig}")
        i0, n = int(round(m.run_in * fs)), int(round(T * fs))
        x = signals[sig][i0:i0 + n]
        h = recorded_lines(x)
        if h.size == 0:
            raise DataError(f"{where}: {key}.from_signal: the recorded {sig} has no line spectrum "
                            f"over the measurement window {m.run_in:g}-{m.run_in + T:g} s")
        X = fourier_coefficients(x, fs, h)
        a, p = np.abs(X), np.angle(X) + np.pi / 2
        name = "recorded"
    else:
        missing = [k for k in ("harmonics", "amplitudes") if k not in t]
        if missing:
            raise DataError(f"{m.path}: {key}.{missing[0]} is required (harmonics, amplitudes, "
                            "phases; or set = \"NAME\"; or from_signal = true)")
        h = _numbers(t["harmonics"], rec, run.trial, f"{key}.harmonics", where, int)
        a = _numbers(t["amplitudes"], rec, run.trial, f"{key}.amplitudes", where, float)
        p = (_numbers(t["phases"], rec, run.trial, f"{key}.phases", where, float) if "phases" in t
             else np.zeros(h.size))
        if not (h.shape == a.shape == p.shape) or h.size == 0 or np.any(h <= 0):
            raise DataError(f"{m.path}: {key}: harmonics ({h.size}), amplitudes ({a.size}) and phases "
                            f"({p.size}): allowed: equal-length lists, harmonics positive integers of "
                            "the measurement window")
        name = "imported" if label == "mapping" else label
    sign = run.target_sign if which == "target" else run.disturbance_sign
    p = np.asarray(p, float) + (np.pi if sign < 0 else 0.0)
    out = {"name": f"{name}:{which}", "harmonics": np.asarray(h).astype(int).tolist(),
           "omega": (2 * np.pi * np.asarray(h) / T).tolist(), "amplitude": np.asarray(a, float).tolist(),
           "phase": p.tolist(), "base_period": T, "realisation": real, "sign": sign,
           "source": {"from": label}}
    if which == "disturbance":
        scaling = str(t.get("scaling", "plant_input"))
        if scaling not in _SCALINGS:
            raise DataError(f"{m.path}: {key}.scaling = {scaling!r}; allowed: {', '.join(_SCALINGS)}")
        out["source"]["scaling"] = scaling
    return out


def run_forcing(m: ImportMapping, run: RunSpec, rec: Recording, signals: Mapping[str, np.ndarray],
                fs: float, where: str) -> tuple[dict[str, Any], str]:
    """The run's ``forcing`` metadata (target, disturbance or None) and where it came from."""
    label, tables = _tables(m, run, where)
    target = _sines(tables["target"], "target", label, m, run, rec, signals, fs, where)
    dist = None
    if "disturbance" in tables and run.disturbance:
        dist = _sines(tables["disturbance"], "disturbance", label, m, run, rec, signals, fs, where)
        common = set(target["harmonics"]) & set(dist["harmonics"])
        if common:
            raise DataError(f"{where}: target and disturbance share harmonics {sorted(common)[:8]}; "
                            "allowed: disjoint harmonics")
    return {"target": target, "disturbance": dist}, label
