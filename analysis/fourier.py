"""From run samples to frequency data: measurement window, Fourier coefficients and the
phase-corrected run average.

Pure functions on arrays; no file I/O.  The DFT is :mod:`hoid.frequency.spectral`'s (through
:func:`hoid.frequency.data.from_time_signals`) and the phase-corrected average is
:func:`hoid.frequency.data.average_runs`; this module chooses the window and the harmonic sets.

Definitions (Paper II Sec. IV-B5, Prelim. Sec. 7.1.3)
-----------------------------------------------------
* Measurement window: samples ``[round(run_in·fs), round(run_in·fs) + T·fs)`` — the run-in
  is dropped and exactly one base period ``T`` (120 s) is kept.
* Harmonic sets: ``k_t`` (target), ``k_d`` (disturbance; empty when the disturbance is
  off), and the remnant harmonics ``k_n`` = every other harmonic ``1 ≤ k < N/2`` (up to a
  limit ``omega_max`` when given).  DC is never used.
* Averaging: at ``ω_t`` each run's coefficients are rotated by minus that run's target
  phase, so that the different target realisations add coherently (a noiseless system
  gives identical corrected runs, whose mean is each of them).  At ``ω_d`` nothing is
  rotated: the disturbance realisation is the same in every run and every window starts
  the same time after the run start, so the runs already share their phases.  At
  ``ω_n`` nothing is rotated (remnant has no deterministic phase); remnant *power* is
  taken from per-run powers (:mod:`analysis.remnant`), never from the complex average.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from hoid.errors import DataError
from hoid.frequency.data import SIGNALS, FrequencyData, average_runs, from_time_signals
from hoid.models.plants import ControlledElement

__all__ = ["SIGNALS", "measurement_window", "run_frequency_data", "average_condition",
           "target_phase_offset"]


def measurement_window(x: np.ndarray, fs: float, run_in: float, base_period: float) -> np.ndarray:
    """The samples of exactly one base period after the run-in (last axis).

    Parameters
    ----------
    x : ndarray
        Samples of the whole run on the last axis.
    fs : float
        Sample rate, Hz.
    run_in : float
        Run-in time dropped at the start, s.
    base_period : float
        Measurement time, s (one base period of the multisines).

    Raises
    ------
    DataError
        The run is shorter than ``run_in + base_period``, or ``T·fs`` is not an integer.
    """
    x = np.asarray(x)
    n_meas = base_period * fs
    if abs(n_meas - round(n_meas)) > 1e-6 * max(1.0, n_meas):
        raise DataError(f"base period {base_period} s × sample rate {fs} Hz = {n_meas} samples "
                        "is not an integer; the measurement window must hold whole samples")
    n_meas = int(round(n_meas))
    i0 = int(round(run_in * fs))
    if x.shape[-1] < i0 + n_meas:
        raise DataError(f"run has {x.shape[-1]} samples ({x.shape[-1] / fs:.3f} s) but run-in "
                        f"{run_in} s + measurement {base_period} s needs {i0 + n_meas} samples")
    return x[..., i0:i0 + n_meas]


def run_frequency_data(signals: Mapping[str, np.ndarray], *, fs: float, run_in: float,
                       base_period: float, k_t: Sequence[int], k_d: Sequence[int] = (),
                       plant: ControlledElement, preview_time: float = 0.0,
                       omega_max: float | None = None,
                       meta: Mapping[str, Any] | None = None) -> FrequencyData:
    """Frequency data (one run, per-run coefficients kept) from a whole run's samples.

    Parameters
    ----------
    signals : mapping
        ``f_t, f_d, u, x, e`` samples of the whole run, display units (inch); a missing
        ``f_d`` is taken as zero.
    fs : float
        Sample rate, Hz.
    run_in, base_period : float
        Run-in and measurement time, s.
    k_t, k_d : sequence of int
        Target and disturbance harmonics of the base period.
    plant : ControlledElement
    preview_time : float
        τ_p, s.
    omega_max : float, optional
        Highest remnant frequency kept, rad/s (default: all below Nyquist).
    """
    n_total = len(np.asarray(signals["u"]))
    window = {}
    for sig in SIGNALS:
        a = signals.get(sig)
        if a is None:
            if sig != "f_d":
                raise DataError(f"signal {sig!r} is missing; need {SIGNALS}")
            a = np.zeros(n_total)
        window[sig] = measurement_window(np.asarray(a, dtype=float), fs, run_in, base_period)
    return from_time_signals(window, fs=fs, base_period=base_period, k_t=np.asarray(k_t, int),
                             k_d=np.asarray(k_d, int), omega_max=omega_max, plant=plant,
                             preview_time=preview_time, meta=meta)


def average_condition(runs: Sequence[FrequencyData], *,
                      meta: Mapping[str, Any] | None = None) -> FrequencyData:
    """Phase-corrected average of the measurement runs of one condition.

    Thin wrapper of :func:`hoid.frequency.data.average_runs` (which rotates each run at ω_t by
    minus its target phase, measured from its own ``F_t``); kept here so analysis code
    has one entry point and so the rule is stated in this package's docs.
    """
    if len(runs) == 0:
        raise DataError("no measurement runs to average")
    return average_runs(list(runs), meta=meta)


def target_phase_offset(fd: FrequencyData, declared_phase: Sequence[float], run_in: float) -> float:
    """Largest difference (rad) between measured and declared target phases of one run.

    A sine ``A·sin(ω t + φ)`` sampled from ``t = run_in`` has coefficient
    ``A·exp(j(φ + ω·run_in − π/2))``; the difference to that, wrapped to (−π, π], tells
    whether the ``f_t`` column matches the forcing in the metadata.
    """
    Ft = fd.coef("f_t", "t") if fd.per_run is None else fd.per_run["t"]["f_t"][0]
    expect = np.asarray(declared_phase, float) + fd.omega_t * run_in - np.pi / 2
    d = np.angle(Ft * np.exp(-1j * expect))
    return float(np.max(np.abs(d))) if d.size else 0.0
