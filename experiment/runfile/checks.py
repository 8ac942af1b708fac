"""Consistency of a run's samples with its own metadata: the one place for the checks
that replay and analysis both make.

* ``k`` is ``0, 1, …, n−1`` (no gap, no repeat);
* ``t, f_t, f_d, u, x, e`` are finite;
* ``e = f_t − x`` (Paper II Sec. II sign convention), to ``rtol`` of the signals' peak;
* ``f_t`` is the target forcing the metadata declare (sum of sines from
  ``forcing.target.omega``, ``phase``, ``amplitude``), to ``FT_RTOL`` of the summed
  amplitudes: a file whose forcing metadata (phases, amplitudes) were changed after the
  run no longer matches its own ``f_t``.

The plant re-simulation (``x = H_ce·(u + f_d)``) needs the plant stepper and is made by
:mod:`experiment.replay` only.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .format import RunFileError

__all__ = ["SignalCheck", "target_from_meta", "signal_check", "check_signals",
           "E_RTOL", "FT_RTOL"]

#: e = f_t − x: the writer computes e with exactly this subtraction (deviation 0); the
#: tolerance admits float64 round-off of files written by other software
E_RTOL = 1e-12
#: f_t against the declared sum of sines, relative to Σ|A|: the run and this check
#: evaluate the same formula, possibly in another summation order (~1e-15 relative);
#: 1e-9 leaves room for that and refuses any change of a phase or amplitude above it
FT_RTOL = 1e-9

_FINITE = ("t", "f_t", "f_d", "u", "x", "e")


@dataclass(frozen=True)
class SignalCheck:
    """Largest deviations (inch) and the tolerances they are held to."""

    n: int
    max_de: float
    max_df_t: float
    tol_e: float
    tol_f_t: float

    @property
    def ok(self) -> bool:
        return self.max_de <= self.tol_e and self.max_df_t <= self.tol_f_t


def target_from_meta(meta: Mapping[str, Any], t: np.ndarray, path: Any
                     ) -> tuple[np.ndarray, float]:
    """The target forcing at ``t`` (s) from the metadata, inch, and Σ|A| (inch)."""
    tg = (meta.get("forcing") or {}).get("target")
    try:
        omega, phase, amp = (np.asarray(tg[k], dtype=float)
                             for k in ("omega", "phase", "amplitude"))
        if not omega.shape == phase.shape == amp.shape or omega.ndim != 1:
            raise ValueError("omega, phase and amplitude differ in length")
        if not (np.all(np.isfinite(omega)) and np.all(np.isfinite(phase))
                and np.all(np.isfinite(amp))):
            raise ValueError("a value is not finite")
    except (TypeError, KeyError, ValueError) as exc:
        raise RunFileError(f"{path}: run metadata forcing.target is invalid ({exc}); "
                           "allowed: an object with equal-length lists of finite numbers "
                           "omega (rad/s), phase (rad), amplitude (inch)") from None
    return np.sin(np.multiply.outer(t, omega) + phase) @ amp, float(np.sum(np.abs(amp)))


def signal_check(columns: Mapping[str, np.ndarray], meta: Mapping[str, Any], path: Any,
                 *, rtol: float = E_RTOL) -> SignalCheck:
    """Check ``k``, finiteness, and measure ``e − (f_t − x)`` and ``f_t`` − forcing.

    Raises
    ------
    RunFileError
        No samples, a gap or repeat in ``k``, or a NaN/inf sample (naming the column
        and the first row).
    """
    k = np.asarray(columns["k"])
    n = len(k)
    if n == 0:
        raise RunFileError(f"{path}: the run has no samples; allowed: a run with samples")
    if not np.array_equal(k, np.arange(n)):
        i = int(np.argmax(k != np.arange(n)))
        raise RunFileError(f"{path}: column 'k' is not 0, 1, …, {n - 1}: row {i} holds "
                           f"{int(k[i])}; samples are missing or repeated")
    for c in _FINITE:
        bad = ~np.isfinite(np.asarray(columns[c], dtype=float))
        if bad.any():
            raise RunFileError(f"{path}: column {c!r} has {int(bad.sum())} NaN/inf samples "
                               f"(first at row {int(np.argmax(bad))}); allowed: finite values")
    f_t, x, e = (np.asarray(columns[c], dtype=float) for c in ("f_t", "x", "e"))
    scale = max(1.0, float(np.max(np.abs(f_t))), float(np.max(np.abs(x))))
    de = float(np.max(np.abs(e - (f_t - x))))
    ft, amp = target_from_meta(meta, np.asarray(columns["t"], dtype=float), path)
    dft = float(np.max(np.abs(ft - f_t)))
    return SignalCheck(n, de, dft, rtol * scale, FT_RTOL * max(1.0, amp))


def check_signals(columns: Mapping[str, np.ndarray], meta: Mapping[str, Any],
                  path: str | Path, *, forcing: bool = True) -> SignalCheck:
    """:func:`signal_check`, raising :class:`RunFileError` (one line naming the file) when
    ``e ≠ f_t − x`` or (with ``forcing``) ``f_t`` is not the declared target forcing.

    ``forcing=False`` for recordings imported from other software, whose time origin is
    their own (their forcing is checked by power, :mod:`analysis.importing`)."""
    res = signal_check(columns, meta, path)
    if res.max_de > res.tol_e:
        raise RunFileError(f"{path}: e is not f_t − x (max deviation {res.max_de:.3g} inch, "
                           f"tolerance {res.tol_e:.3g}); allowed: e = f_t − x (the sign "
                           "convention of docs/run-format.md)")
    if forcing and res.max_df_t > res.tol_f_t:
        raise RunFileError(f"{path}: f_t is not the target forcing its metadata declare (max "
                           f"deviation {res.max_df_t:.3g} inch, tolerance {res.tol_f_t:.3g}); "
                           "the forcing metadata (phases, amplitudes) or the data were changed")
    return res
