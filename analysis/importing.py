"""Bring your own data: recordings (CSV, NPZ, MATLAB .mat) to run files, from a TOML mapping.

``python -m analysis import MAPPING.toml --out DATA_DIR`` writes ``DATA_DIR/<subject>/``
with one run file per recording (docs/run-format.md) and a session manifest, so that
``analysis subject`` and ``analysis batch`` read them like recorded runs.  The mapping
(worked example in docs/analysis.md):

.. code-block:: toml

    subject = "P01"
    fs = 60.0                     # Hz
    run_in = 5.0                  # s, dropped before the measurement window
    measurement = 120.0           # s, one base period of the forcing
    preview_time = 0.5            # s (0: pursuit display)
    plant = { num = [1.0], den = [1.0, 0.0] }      # or { kind = "SI", gain = 1.5 }
    operator_model = "SI"         # only needed for a plant that is not gain/SI/DI

    [columns]                     # recording column -> signal; scale to inch, sign
    f_t = { name = "target" }
    x = { name = "pos", scale = 39.37 }           # m -> inch
    u = { name = "stick" }
    f_d = { name = "dist" }                       # optional
    # e = ...                                     # optional; default f_t - x

    [forcing.target]              # or  set = "vanderel2016"  (realisation per run)
    harmonics = [...]; amplitudes = [...]; phases = [...]     # inch, rad
    [forcing.disturbance]         # optional
    harmonics = [...]; amplitudes = [...]; phases = [...]
    scaling = "plant_input"       # or "output_equivalent"

    [[runs]]
    file = "run01.csv"            # relative to the mapping file
    condition = "SI-td"
    realisation = 1               # target phase set of a shipped forcing set
    disturbance_sign = 1          # -1: this run's disturbance had the opposite sign

A num/den plant equal to a gain, 1/s or 1/s² (any gain) is stored as that kind.  Every
fault is reported as one :class:`hoid.errors.DataError` naming the file, key and value.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from hoid.errors import DataError
from hoid.models.plants import OPERATOR_PLANT_KINDS

__all__ = ["canonical_plant", "import_recordings", "read_recording", "OPERATOR_MODELS"]

#: Operator equalisations that can be named for a plant of another kind.
OPERATOR_MODELS = OPERATOR_PLANT_KINDS
_SIGNALS = ("f_t", "f_d", "x", "u", "e")


def canonical_plant(plant):
    """A num/den plant equal to ``K``, ``K/s`` or ``K/s²`` as that standard kind; else as is."""
    from hoid.models.plants import double_integrator, gain, single_integrator

    if plant.kind != "tf":
        return plant
    num = np.trim_zeros(np.asarray(plant.num, float), "f")
    den = np.trim_zeros(np.asarray(plant.den, float), "f")
    if num.size != 1 or den.size == 0 or num[0] == 0:
        return plant
    K = float(num[0] / den[0])
    tail = den[1:] / den[0]
    if np.any(tail != 0):
        return plant
    return {0: gain, 1: single_integrator, 2: double_integrator}.get(den.size - 1, lambda k: plant)(K)


def _err(where: str, key: str, value: Any, allowed: str) -> DataError:
    return DataError(f"{where}: {key} = {value!r}; {allowed}")


def read_recording(path: Path) -> dict[str, np.ndarray]:
    """Columns of a CSV (header row), NPZ or MATLAB .mat file as float arrays."""
    suf = path.suffix.lower()
    if not path.is_file():
        raise DataError(f"{path}: no such recording")
    try:
        if suf == ".csv":
            import pandas as pd

            df = pd.read_csv(path)
            return {str(c): df[c].to_numpy(float) for c in df.columns}
        if suf == ".npz":
            with np.load(path) as z:
                return {k: np.asarray(z[k], float).reshape(-1) for k in z.files}
        if suf == ".mat":
            from scipy.io import loadmat

            m = loadmat(path, squeeze_me=True)
            return {k: np.asarray(v, float).reshape(-1) for k, v in m.items()
                    if not k.startswith("__") and np.asarray(v).dtype.kind in "fiu"}
    except (ValueError, OSError, KeyError) as exc:
        raise DataError(f"{path}: cannot read the recording ({exc})") from None
    raise DataError(f"{path}: recording type {suf!r} is not supported; use .csv, .npz or .mat")


def _plant(m: Mapping[str, Any], where: str):
    from hoid.models.plants import from_spec

    spec = m.get("plant")
    if not isinstance(spec, Mapping):
        raise _err(where, "plant", spec, "give { num = [...], den = [...] } or { kind = \"SI\", gain = 1.5 }")
    try:
        spec = dict(spec)
        if "kind" in spec and "type" not in spec:
            spec["type"] = spec.pop("kind")
        return canonical_plant(from_spec(spec))
    except (ValueError, TypeError) as exc:
        raise _err(where, "plant", m.get("plant"), str(exc)) from None


def _forcing(m: Mapping[str, Any], where: str, base_period: float):
    """(target(realisation) -> dict, disturbance dict or None, scaling)."""
    from hoid.forcing import load_forcing

    f = m.get("forcing")
    if not isinstance(f, Mapping) or "target" not in f:
        raise _err(where, "forcing", f, "needs a [forcing.target] table (harmonics/amplitudes/phases or set)")

    def sine_table(t: Mapping[str, Any], key: str) -> dict[str, Any]:
        if "set" in t:
            try:
                fs = load_forcing(str(t["set"]))
            except (ValueError, OSError) as exc:
                raise _err(where, f"{key}.set", t["set"], str(exc)) from None
            return {"set": fs}
        try:
            h = np.asarray(t["harmonics"], int)
            a = np.asarray(t["amplitudes"], float)
            p = np.asarray(t.get("phases", np.zeros(h.size)), float)
        except KeyError as exc:
            raise _err(where, f"{key}.{exc.args[0]}", None, "required (harmonics, amplitudes, phases)") from None
        if not (h.shape == a.shape == p.shape) or h.ndim != 1 or h.size == 0 or np.any(h <= 0):
            raise _err(where, key, {"harmonics": h.size, "amplitudes": a.size, "phases": p.size},
                       "harmonics (positive integers of the base period), amplitudes and phases of equal length")
        return {"harmonics": h, "amplitude": a, "phase": p}

    tgt = sine_table(f["target"], "forcing.target")
    dist = sine_table(f["disturbance"], "forcing.disturbance") if "disturbance" in f else None
    scaling = str((f.get("disturbance") or {}).get("scaling", "plant_input"))
    if scaling not in ("plant_input", "output_equivalent"):
        raise _err(where, "forcing.disturbance.scaling", scaling, "allowed: plant_input, output_equivalent")
    return tgt, dist, scaling


def _sines_meta(t: Mapping[str, Any], which: str, realisation: int | None, base_period: float,
                sign: float = 1.0, source: Mapping[str, Any] | None = None) -> dict[str, Any]:
    if "set" in t:
        fs = t["set"]
        ms = fs.target(realisation or 1) if which == "target" else fs.disturbance
        h, a, p = np.asarray(ms.harmonics), np.asarray(ms.amplitudes), np.asarray(ms.phases)
        name, T = fs.name, float(ms.base_period)
    else:
        h, a, p = t["harmonics"], t["amplitude"], t["phase"]
        name, T = "imported", base_period
    p = np.asarray(p, float) + (np.pi if sign < 0 else 0.0)
    return {"name": f"{name}:{which}", "harmonics": np.asarray(h).tolist(),
            "omega": (2 * np.pi * np.asarray(h) / T).tolist(), "amplitude": np.asarray(a, float).tolist(),
            "phase": p.tolist(), "base_period": T, "realisation": realisation,
            "source": dict(source or {})}


def import_recordings(mapping: str | Path, out: str | Path) -> Path:
    """Write the recordings a TOML mapping describes as run files; returns the subject folder."""
    from experiment.runfile import run_filename, write_run

    mapping = Path(mapping)
    where = str(mapping)
    try:
        m = tomllib.loads(mapping.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise DataError(f"{mapping}: cannot read the mapping ({exc})") from None
    for key in ("subject", "fs", "measurement", "columns", "runs"):
        if key not in m:
            raise _err(where, key, None, "required")
    fs, T = float(m["fs"]), float(m["measurement"])
    run_in = float(m.get("run_in", 0.0))
    tau_p = float(m.get("preview_time", 0.0))
    if not fs > 0 or not T > 0 or run_in < 0 or tau_p < 0:
        raise _err(where, "fs/measurement/run_in/preview_time", (fs, T, run_in, tau_p), "fs, measurement > 0; run_in, preview_time >= 0")
    plant = _plant(m, where)
    op = m.get("operator_model")
    if op is not None and op not in OPERATOR_MODELS:
        raise _err(where, "operator_model", op, f"allowed: {', '.join(OPERATOR_MODELS)}")
    tgt, dist, scaling = _forcing(m, where, T)
    cols = m["columns"]
    for need in ("f_t", "x", "u"):
        if need not in cols:
            raise _err(where, f"columns.{need}", None, "required (f_t, x, u; f_d and e optional)")
    bad = [k for k in cols if k not in _SIGNALS]
    if bad:
        raise _err(where, f"columns.{bad[0]}", cols[bad[0]], f"allowed signals: {', '.join(_SIGNALS)}")
    subject = str(m["subject"])
    folder = Path(out) / subject
    folder.mkdir(parents=True, exist_ok=True)
    runs_meta, conds = [], {}
    order: list[str] = []
    for i, r in enumerate(m["runs"], start=1):
        rw = f"{where}: runs[{i - 1}]"
        if "file" not in r or "condition" not in r:
            raise _err(rw, "file/condition", None, "each [[runs]] entry needs file and condition")
        rec = read_recording((mapping.parent / r["file"]).resolve())
        sig = {}
        for s, spec in cols.items():
            spec = spec if isinstance(spec, Mapping) else {"name": spec}
            name = spec.get("name")
            if name not in rec:
                raise _err(f"{rw} ({r['file']})", f"columns.{s}.name", name, f"not a column; have {', '.join(rec)}")
            sig[s] = rec[name] * float(spec.get("scale", 1.0)) * float(spec.get("sign", 1.0))
        n = len(sig["u"])
        if any(len(v) != n for v in sig.values()):
            raise DataError(f"{rw} ({r['file']}): columns have different lengths")
        sig.setdefault("f_d", np.zeros(n))
        sig.setdefault("e", sig["f_t"] - sig["x"])
        need = int(round(run_in * fs)) + int(round(T * fs))
        if n < need:
            raise DataError(f"{rw} ({r['file']}): {n} samples ({n / fs:.2f} s) but run-in {run_in} s + "
                            f"measurement {T} s need {need}")
        cond = str(r["condition"])
        if cond not in order:
            order.append(cond)
        has_d = dist is not None and bool(r.get("disturbance", True))
        sign = float(r.get("disturbance_sign", 1.0))
        if sign not in (1.0, -1.0):
            raise _err(rw, "disturbance_sign", r["disturbance_sign"], "allowed: 1 or -1")
        real = r.get("realisation")
        fmeta = {"target": _sines_meta(tgt, "target", real, T),
                 "disturbance": _sines_meta(dist, "disturbance", None, T, sign, {"scaling": scaling})
                 if has_d else None}
        t = np.arange(n) / fs
        meta = {"subject": subject, "session": f"{subject}-imported", "run_index": i,
                "condition_run_index": sum(1 for x in runs_meta if x["condition"] == cond) + 1,
                "phase": "measurement", "status": "complete",
                "protocol": {"name": "imported", "sha256": None, "path": None},
                "condition": {"name": cond, "index": order.index(cond), "label": cond, "disturbance": has_d,
                              "display": "preview" if tau_p > 0 else "pursuit"},
                "plant": plant.to_dict(), "preview_time": tau_p,
                "display_mode": "preview" if tau_p > 0 else "pursuit", "forcing": fmeta,
                "fs": fs, "run_in": run_in, "measurement": T, "duration": n / fs,
                "input": {"kind": "imported", "source_file": str(r["file"])},
                "extra": {"imported_from": str(r["file"]), "operator_model": op}}
        columns = {"k": np.arange(n), "t": t, "raw": sig["u"], "t_wall": t, "lateness": np.zeros(n),
                   **{s: sig[s] for s in _SIGNALS}}
        name = run_filename(subject, cond, "measurement", i)
        write_run(folder / name, columns, meta)
        runs_meta.append({"run_index": i, "condition": cond, "phase": "measurement", "file": name,
                          "status": "complete"})
        conds.setdefault(cond, {"done": True, "measurement_runs": []})["measurement_runs"].append(name)
    manifest = {"format": "manctl-session", "version": 1, "subject": subject, "session": f"{subject}-imported",
                "plan": {"order": order}, "conditions": conds, "runs": runs_meta}
    (folder / "session.json").write_text(json.dumps(manifest, indent=1))
    return folder
