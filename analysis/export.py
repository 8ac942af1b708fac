"""A subject's results out to the tools labs already use: MATLAB/Octave and tidy tables.

``python -m analysis export DATA_DIR/<subject> --out OUT`` analyses the subject (the same
options as ``analysis subject``) and writes ``OUT/<subject>/export/``:

* ``<subject>.mat`` — MATLAB v5 (:func:`scipy.io.savemat`; loads in MATLAB, Octave and
  :func:`scipy.io.loadmat`), one struct ``S``::

      S.subject, S.software
      S.runs{i}          .file .condition .fs .run_in .measurement .t .f_t .f_d .x .u .e
      S.conditions{j}    .name .plant_num .plant_den .preview_time .n_runs .files
                         .freq  .k_t .omega_t .k_d .omega_d .k_n .omega_n, .t/.d/.n coefficients
                                (complex, averaged; .per_run_* with one row per run)
                         .dfs.<H_cl_t ...>  .omega .H (complex) .sigma .per_run (a row per run)
                         .summary           one field per column of the summary table
                         .fits{k}           .method .status .message .params .stderr .vaf
                                            .omega_c_t .phase_margin_t .omega_c_d .phase_margin_d
                                            .model  .omega .H_ox .H_ot .H_ol_t .H_ol_d .H_ce
      S.tables.<name>    every tidy table below, column by column (struct2table(S.tables.dfs))

* tidy tables (``--format csv,parquet``): ``runs`` (one row per sample), ``frequency``
  (per condition, run, set, harmonic: Fourier coefficients of every signal; run −1 is the
  average), ``dfs``, ``fits``, ``summary`` (as ``analysis subject`` writes them),
  ``models`` (per fit and frequency: the fitted operator and loops, evaluated exactly,
  time delays included).

Frequencies rad/s, times s, signals inch, phases deg in tables (complex values as re/im).
The fitted model as a python-control system: :mod:`analysis.export_control`.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np
import pandas as pd

from hoid.errors import DataError

__all__ = ["export_subject", "export_tables", "mat_struct", "MODEL_OMEGA", "FORMATS"]

#: Frequencies (rad/s) at which fitted models are tabulated: 2000 points, 0.01–100 rad/s.
MODEL_OMEGA = np.logspace(-2, 2, 2000)
FORMATS = ("mat", "csv", "parquet")


def _model_rows(res) -> list[dict[str, Any]]:
    from analysis.export_control import fitted_loops

    rows = []
    for c in res.conditions:
        for f in c.fits:
            loops = fitted_loops(c, f, MODEL_OMEGA)
            if loops is None:
                continue
            for i, w in enumerate(MODEL_OMEGA):
                r = {"subject": res.subject, "condition": c.condition, "method": f.method, "omega": float(w)}
                for name, H in loops.items():
                    r[f"{name}_re"], r[f"{name}_im"] = float(H[i].real), float(H[i].imag)
                rows.append(r)
    return rows


def export_tables(res, runs) -> dict[str, pd.DataFrame]:
    """The tidy tables of a subject result and its runs (see module docstring)."""
    from analysis.tables import subject_tables

    base = subject_tables(res)
    group_of = {f: c.condition for c in res.conditions for f in c.files}
    rows = []
    for rs in runs.runs.values():
        for r in rs:
            s = r.signals
            n = s["t"].size
            i0, m = int(round(r.run_in * r.fs)), int(round(r.measurement * r.fs))
            win = np.zeros(n, bool)
            win[i0:i0 + m] = True
            rows.append(pd.DataFrame({"subject": res.subject, "condition": group_of.get(r.path.name, r.condition),
                                      "file": r.path.name, "sample": np.arange(n), "t": s["t"],
                                      **{k: s[k] for k in ("f_t", "f_d", "x", "u", "e")},
                                      "in_window": win}))
    series = pd.concat(rows, ignore_index=True) if rows else pd.DataFrame()
    freq = []
    for c in res.conditions:
        df = c.data.to_frame()
        df.insert(0, "condition", c.condition)
        df.insert(0, "subject", res.subject)
        freq.append(df)
    return {"runs": series, "frequency": pd.concat(freq, ignore_index=True) if freq else pd.DataFrame(),
            "dfs": base["dfs"], "fits": base["fits"], "summary": base["summary"],
            "models": pd.DataFrame(_model_rows(res))}


# --- MATLAB -----------------------------------------------------------------------------


def _cell(items: Iterable[Any]) -> np.ndarray:
    items = list(items)
    a = np.empty((1, len(items)), dtype=object)
    for i, v in enumerate(items):
        a[0, i] = v
    return a


def _clean(v: Any) -> Any:
    """A value savemat writes: None -> NaN, str lists -> cellstr, nested dicts kept."""
    if v is None:
        return np.nan
    if isinstance(v, dict):
        return {_field(k): _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)) and v and all(isinstance(x, str) for x in v):
        return _cell(v)
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    return v


def _field(name: str) -> str:
    """A MATLAB field name (letters, digits, underscores; a letter first; ≤ 63 chars)."""
    s = "".join(ch if ch.isalnum() or ch == "_" else "_" for ch in str(name))
    if not s or not s[0].isalpha():
        s = "x" + s
    return s[:63]


def _table_struct(df: pd.DataFrame) -> dict[str, Any]:
    out = {}
    for c in df.columns:
        v = df[c]
        if v.dtype == object or str(v.dtype) in ("string", "category"):
            out[_field(c)] = _cell("" if x is None or (isinstance(x, float) and np.isnan(x)) else str(x)
                                   for x in v)
        else:
            out[_field(c)] = v.to_numpy(dtype=float, na_value=np.nan).reshape(-1, 1) \
                if str(v.dtype) in ("boolean", "Int64") else v.to_numpy().reshape(-1, 1)
    return out


def mat_struct(res, runs, tables: dict[str, pd.DataFrame]) -> dict[str, Any]:
    """The struct ``S`` of the ``.mat`` file (see module docstring), as savemat takes it."""
    from analysis.export_control import fitted_loops
    from hoid import __version__

    runs_c = []
    for rs in runs.runs.values():
        for r in rs:
            runs_c.append({"file": r.path.name, "condition": r.condition, "fs": r.fs, "run_in": r.run_in,
                           "measurement": r.measurement,
                           **{k: r.signals[k].reshape(-1, 1) for k in ("t", "f_t", "f_d", "x", "u", "e")}})
    conds = []
    summary = tables["summary"]
    for c in res.conditions:
        fd = c.data
        freq: dict[str, Any] = {}
        for s in ("t", "d", "n"):
            freq[f"k_{s}"] = np.asarray(fd.k[s], float)
            freq[f"omega_{s}"] = fd.omega(s)
            for sig, v in fd.coefs[s].items():
                freq[f"{sig}_{s}"] = v
                if fd.per_run is not None:
                    freq[f"per_run_{sig}_{s}"] = fd.per_run[s][sig]
        dfs = {}
        for n in c.dfs.names:
            resp = c.dfs.response(n)
            dfs[_field(n)] = {"omega": resp.omega, "H": resp.H, "sigma": c.dfs.sigma_at(n)}
            if n in c.dfs.per_run:
                dfs[_field(n)]["per_run"] = c.dfs.per_run[n].H
        row = summary[summary["condition"] == c.condition]
        srow = {_field(k): (str(v) if not isinstance(v, (int, float, np.number, bool, np.bool_)) else v)
                for k, v in (row.iloc[0].to_dict().items() if len(row) else [])}
        fits = []
        for f in c.fits:
            r = f.result
            fit = {"method": f.method, "status": f.status, "message": f.message or "",
                   "params": {_field(k): float(v) for k, v in (r.params.items() if r else [])},
                   "stderr": {_field(k): float(r.stderr.get(k, np.nan)) for k in (r.params if r else [])},
                   "vaf": f.vaf_forcing, "vaf_all": f.vaf_all,
                   "omega_c_t": f.margins_t.omega_c if f.margins_t else np.nan,
                   "phase_margin_t": f.margins_t.phase_margin if f.margins_t else np.nan,
                   "omega_c_d": f.margins_d.omega_c if f.margins_d else np.nan,
                   "phase_margin_d": f.margins_d.phase_margin if f.margins_d else np.nan}
            loops = fitted_loops(c, f, MODEL_OMEGA)
            if loops is not None:
                fit["model"] = {"omega": MODEL_OMEGA, **loops}
            fits.append(_clean(fit))
        conds.append({"name": c.condition, "plant_num": np.asarray(fd.plant.num, float),
                      "plant_den": np.asarray(fd.plant.den, float), "plant": fd.plant.describe(),
                      "preview_time": fd.preview_time, "n_runs": fd.n_runs, "files": _cell(c.files),
                      "freq": freq, "dfs": dfs, "summary": srow, "fits": _cell(fits), "model": c.model})
    return {"S": {"subject": res.subject, "software": f"manctl {__version__}",
                  "runs": _cell(_clean(r) for r in runs_c), "conditions": _cell(_clean(c) for c in conds),
                  "tables": {n: _table_struct(df) for n, df in tables.items() if n != "runs" and len(df)}}}


def export_subject(folder: str | os.PathLike, out: str | os.PathLike, *,
                   formats: Sequence[str] = FORMATS, progress=None, **options: Any) -> tuple[Path, list[Path]]:
    """Analyse one subject folder and write its export (see module docstring).

    Parameters
    ----------
    folder : path
        ``DATA_DIR/<subject>``.
    out : path
        ``OUT/<subject>/export/`` is written (files replaced atomically).
    formats : sequence of {"mat", "csv", "parquet"}
    **options
        As :func:`analysis.subject.analyse_subject` (methods, interpolation, ...).

    Returns
    -------
    (folder written, files written)
    """
    from scipy.io import savemat

    from analysis.loading import select_runs
    from analysis.output import apply_umask
    from analysis.subject import analyse_runs
    from hoid.atomic import atomic_file
    from hoid.names import safe_path

    formats = list(formats)
    bad = [f for f in formats if f not in FORMATS]
    if bad or not formats:
        raise DataError(f"--format {','.join(formats)!r}; allowed: a comma-separated list of "
                        f"{', '.join(FORMATS)}")
    include = bool(options.pop("include_incomplete", False))
    runs = select_runs(folder, include_incomplete=include)
    if not runs.runs:
        detail = "; ".join(f"{f}: {m}" for f, m in runs.errors + runs.skipped) or "no measurement runs found"
        raise DataError(f"{folder}: no usable measurement runs ({detail})")
    res = analyse_runs(runs, progress=progress, **options)
    tables = export_tables(res, runs)
    dest = safe_path(out, res.subject, "export")
    dest.mkdir(parents=True, exist_ok=True)
    written = []
    if "mat" in formats:
        p = safe_path(dest, f"{res.subject}.mat")
        with atomic_file(p) as fh:
            savemat(fh, mat_struct(res, runs, tables), do_compression=True, long_field_names=True)
        written.append(p)
    for name, df in tables.items():
        for fmt in ("csv", "parquet"):
            if fmt in formats:
                p = safe_path(dest, f"{name}.{fmt}")
                with atomic_file(p) as fh:
                    if fmt == "csv":
                        fh.write(df.to_csv(index=False).encode())
                    else:
                        df.to_parquet(fh, index=False)
                written.append(p)
    apply_umask(dest)        # the modes of plain new files, not the temporary files' 0600
    return dest, written
