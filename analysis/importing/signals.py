"""Signals of one imported trial: columns to inch, streams aligned, the time base checked.

Per signal (``[columns]``): ``scale`` (to inch) and ``sign``; ``shift = n`` says the
stream was recorded ``n`` samples late (its sample ``i + n`` belongs to instant ``i``),
so it is advanced by ``n`` and every stream is cut to the samples all of them cover.

A time column (``[time]``: ``name``/``index``, ``scale`` to s) must rise strictly and at
the declared rate (``fs``; when the mapping gives none, the median step sets it).  Its
jitter, the largest deviation from the constant-rate grid ``t_0 + i/fs`` (``t_0``
fitted), is measured
and recorded; beyond ``tolerance`` (default 0.1 sample) the trial is refused naming the
jitter, unless ``resample = true``: then every stream is interpolated linearly onto the
grid and the run's metadata say so.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from analysis.importing.mapping import ImportMapping, RunSpec
from analysis.importing.readers import Recording
from hoid.errors import DataError

__all__ = ["trial_signals"]


def trial_signals(m: ImportMapping, run: RunSpec, rec: Recording,
                  where: str) -> tuple[dict[str, np.ndarray], float, dict[str, Any]]:
    """``f_t, f_d, x, u, e`` (inch) of one trial, the sample rate (Hz) and what was done.

    Raises
    ------
    DataError
        Naming the file, the key and the value (length mismatch, rate, jitter).
    """
    raw: dict[str, np.ndarray] = {}
    shifts: dict[str, int] = {}
    for s, c in m.columns.items():
        v = rec.column(name=c.name, index=c.index, trial=run.trial, key=f"columns.{s}")
        raw[s] = v * c.scale * c.sign
        shifts[s] = c.shift
    if m.time is not None:
        tc = m.time
        raw["t"] = rec.column(name=tc.name, index=tc.index, trial=run.trial, key="time") * tc.scale
        shifts["t"] = 0
    for s, v in raw.items():
        bad = ~np.isfinite(v)
        if bad.any():
            raise DataError(f"{where}: {'time' if s == 't' else 'columns.' + s} has {int(bad.sum())} "
                            f"NaN/inf samples (first at sample {int(np.argmax(bad))})")
    lens = {s: v.size for s, v in raw.items()}
    if not any(shifts.values()) and len(set(lens.values())) > 1:
        raise DataError(f"{where}: streams have different lengths "
                        f"({', '.join(f'{s} {n}' for s, n in lens.items())}); give shift = N "
                        "per stream if they are offset")
    lo = max(0, max(-k for k in shifts.values()))
    hi = min(n - shifts[s] for s, n in lens.items())
    if hi - lo < 2:
        raise DataError(f"{where}: shifts {shifts} leave no samples common to all streams")
    sig = {s: v[lo + shifts[s]:hi + shifts[s]] for s, v in raw.items()}
    info: dict[str, Any] = {"shift": {s: k for s, k in shifts.items() if k}}
    fs = m.fs
    if "t" in sig:
        t = sig.pop("t")
        dt = np.diff(t)
        if np.any(dt <= 0):
            i = int(np.argmax(dt <= 0))
            raise DataError(f"{where}: time column does not rise at sample {i + 1} "
                            f"({t[i]:.6g} s then {t[i + 1]:.6g} s); allowed: strictly increasing times")
        i = np.arange(t.size)
        rate = 1.0 / float(np.polyfit(i, t, 1)[0])      # least squares: robust to clock jitter
        if fs is None:
            fs = rate
        elif abs(rate - fs) > 1e-3 * fs:
            raise DataError(f"{where}: time column runs at {rate:.6g} Hz (least-squares slope), fs = "
                            f"{fs:g} Hz in the mapping; allowed: within 0.1 %")
        t0 = float(np.mean(t - i / fs))
        jitter = float(np.max(np.abs(t - (t0 + i / fs))))
        tol = m.time.tolerance if m.time.tolerance is not None else 0.1 / fs
        info["time"] = {"jitter_s": jitter, "tolerance_s": tol, "rate_hz": rate, "resampled": False}
        if jitter > tol:
            if not m.time.resample:
                raise DataError(f"{where}: time column jitter {jitter * 1e3:.3g} ms (largest deviation "
                                f"from a constant {fs:g} Hz) exceeds time.tolerance = {tol * 1e3:.3g} ms; "
                                "set time.resample = true to interpolate onto a constant rate, or "
                                "raise time.tolerance")
            n = int(np.floor((t[-1] - t[0]) * fs + 1e-9)) + 1
            grid = t[0] + np.arange(n) / fs       # from the first sample, at the declared rate
            sig = {s: np.interp(grid, t, v) for s, v in sig.items()}
            info["time"]["resampled"] = True
            info["time"]["method"] = "linear interpolation onto t_0 + i/fs"
    assert fs is not None
    n = next(iter(sig.values())).size
    sig.setdefault("e", sig["f_t"] - sig["x"])
    if "f_d" not in sig:
        sig["f_d"] = np.zeros(n)
    return sig, float(fs), info
