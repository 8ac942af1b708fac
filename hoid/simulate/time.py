"""Time-domain simulation of the loop with remnant, at a fixed output rate, and the
remnant gain that gives a requested noise ratio."""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from hoid.errors import ParameterError, check_option
from hoid.frequency.data import SIGNALS, FrequencyData, average_runs, from_time_signals
from hoid.models.loop import responses
from hoid.models.plants import ControlledElement
from hoid.models.remnant import RemnantSpec
from hoid.frequency.spectral import all_coefficients, highest_harmonic, remnant_power
from hoid.simulate._loop import _run_loop, _steady_inputs
from hoid.simulate.frequency import _check_pair, _forcing_parts, _sines

__all__ = ["TimeRun", "simulate_time", "simulate_runs", "expected_remnant_gain"]


# ---------------------------------------------------------------------------- time domain
@dataclass(frozen=True)
class TimeRun:
    """One simulated run at the output rate ``fs``.

    Attributes are arrays over ``t`` (s): ``f_t, f_d, u, x, e`` (display units), ``n``
    (remnant as perceived, added to x at the operator's input) and ``u_n`` (the part of
    u caused by the remnant).  ``K_r`` is the remnant gain used (for unit-variance white
    noise at the internal rate), ``noise_ratio`` the reached σ²_un/σ²_u (spectral
    estimate, see module doc), ``noise_ratio_exact`` the true σ²(u_n)/σ²(u) over the
    measurement window.
    """

    t: np.ndarray
    f_t: np.ndarray
    f_d: np.ndarray
    u: np.ndarray
    x: np.ndarray
    e: np.ndarray
    n: np.ndarray
    u_n: np.ndarray
    fs: float
    run_in: float
    base_period: float
    k_t: np.ndarray
    k_d: np.ndarray
    plant: ControlledElement
    preview_time: float = 0.0
    K_r: float = 0.0
    noise_ratio: float = 0.0
    noise_ratio_exact: float = 0.0
    meta: Mapping[str, Any] = field(default_factory=dict)

    def window(self) -> slice:
        """Sample slice of the measurement window (one base period after the run-in)."""
        i0 = int(round(self.run_in * self.fs))
        return slice(i0, i0 + int(round(self.base_period * self.fs)))

    def to_frequency_data(self, *, omega_max: float | None = None) -> FrequencyData:
        """Fourier coefficients of the measurement window (the DFT analysis uses)."""
        w = self.window()
        sig = {s: getattr(self, s)[w] for s in SIGNALS}
        return from_time_signals(sig, fs=self.fs, base_period=self.base_period, k_t=self.k_t,
                                 k_d=self.k_d, omega_max=omega_max, plant=self.plant,
                                 preview_time=self.preview_time, meta=self.meta)


def _remnant_noise(rng, n_steps, h, T_lr, warmup):
    """Unit-gain remnant ``w → 1/(1 + T_lr s)`` sampled at step h, started stationary."""
    w = rng.standard_normal(n_steps + warmup)
    if T_lr <= 0:
        return w[warmup:]
    a = np.exp(-h / T_lr)
    from scipy.signal import lfilter

    n = lfilter([1.0 - a], [1.0, -a], w)
    return n[warmup:]


# The forcing-driven part of a run depends only on the loop and the forcing, not on the
# remnant seed: a study simulates it once per (cell, target phase set) and reuses it for
# every realisation.  Arrays in the cache are read-only.
_FORCED_CACHE: "OrderedDict[tuple, tuple[np.ndarray, ...]]" = OrderedDict()
_FORCED_CACHE_SIZE = 32


def _forcing_key(forcing) -> tuple | None:
    if forcing is None:
        return None
    k, A, ph, T = _forcing_parts(forcing)
    return (k.tobytes(), A.tobytes(), ph.tobytes(), T)


def _forced_part(plant, model, theta, p, forcing_t, forcing_d, fs, os_, run_in, initial):
    """(t, f_t, f_d, u, x) at the output rate of the noiseless, forcing-driven loop."""
    key = (plant, type(model).__name__, tuple(sorted((k, float(v)) for k, v in p.items())),
           _forcing_key(forcing_t), _forcing_key(forcing_d), float(fs), int(os_), float(run_in),
           initial)
    hit = _FORCED_CACHE.get(key)
    if hit is not None:
        _FORCED_CACHE.move_to_end(key)
        return hit
    T = _forcing_parts(forcing_t)[3]
    h = 1.0 / (fs * os_)
    n_int = int(round((run_in + T) * fs)) * os_ - (os_ - 1)
    ti = np.arange(n_int) * h
    # forcing evaluated at t − run_in: the measurement window starts at a whole base
    # period, so its Fourier coefficients equal those of simulate_frequency
    tf_ = ti - run_in
    r_f = _sines(forcing_t, tf_ + p["tau_f"])
    r_n = _sines(forcing_t, tf_ + p["tau_n"]) if p["K_n"] != 0.0 else None
    f_d_i = _sines(forcing_d, tf_) if forcing_d is not None else np.zeros(n_int)
    steady = None
    if initial == "steady":
        omega_s, W_s = _steady_inputs(plant, model, theta, p, forcing_t, forcing_d)
        steady = (omega_s, W_s, run_in)
    u_f, x_f = _run_loop(plant, p, h, r_f, r_n, f_d_i, None, steady)
    sl = slice(0, n_int, os_)
    t = ti[sl]
    out = (t, _sines(forcing_t, t - run_in), f_d_i[sl].copy(), u_f[sl].copy(), x_f[sl].copy())
    for a in out:
        a.setflags(write=False)
    _FORCED_CACHE[key] = out
    while len(_FORCED_CACHE) > _FORCED_CACHE_SIZE:
        _FORCED_CACHE.popitem(last=False)
    return out


def _capped_gain(K0: float, cf: np.ndarray, c1: np.ndarray, forcing_k, nr: float) -> float:
    """The remnant gain at which the analysis' estimate (remnant capped at each forcing
    bin's power, :func:`hoid.frequency.spectral.remnant_at`) of ``u = u_f + K·u_1`` is ``nr``.

    ``K0`` solves the uncapped estimate exactly; the cap only lowers the estimate, where
    the remnant exceeds a weak forcing sine, so the answer is ``K0`` or a little above.
    """
    from scipy.optimize import brentq

    def excess(K: float) -> float:
        est, tot = remnant_power(cf + K * c1, forcing_k)
        return est / tot - nr

    if excess(K0) >= -1e-12:
        return float(K0)
    hi = K0
    for _ in range(60):
        hi *= 1.25
        if excess(hi) > 0:
            return float(brentq(excess, K0, hi, xtol=1e-14 * K0, rtol=1e-14))
    raise ParameterError(f"noise ratio {nr} cannot be reached for this run")


def simulate_time(plant: ControlledElement, model, theta, forcing_t, forcing_d=None, *,
                  fs: float = 100.0, run_in: float = 8.0, remnant: RemnantSpec | None = None,
                  seed: int | np.random.Generator | None = None, oversample: int | None = None,
                  preview_time: float = 0.0, initial: str = "steady",
                  meta: Mapping[str, Any] | None = None,
                  remnant_gain: float | None = None) -> TimeRun:
    """Time-domain simulation of one run: run-in followed by one base period.

    Parameters
    ----------
    plant : ControlledElement
    model : PreviewModel or VanDerElModel
    theta : parameter vector or mapping
    forcing_t, forcing_d : Multisine
        Target and (optional) disturbance.
    fs : float
        Output sample rate (Hz).
    run_in : float
        Run-in time (s) before the measurement window.
    remnant : RemnantSpec, optional
        Requested noise ratio and remnant lag; None or ``noise_ratio=0`` for none.
    remnant_gain : float, optional
        A fixed remnant gain K_r instead of the one that gives this run exactly the
        requested noise ratio (needs ``remnant`` for the lag): the noise ratio then
        scatters from run to run as a subject's does (see
        :func:`expected_remnant_gain`).
    seed : int or Generator
        Seed of the remnant noise.
    oversample : int, optional
        Internal steps per output sample (default: enough for an internal step ≤ 1 ms).
    preview_time : float
        Display preview time (s), recorded in the output.
    initial : {"steady", "rest"}
        ``"steady"`` (default): the forcing-driven loop starts in its periodic steady
        state (states and the τ_v delay line initialised from the exact frequency
        response), so no start-up transient leaks into the measurement window;
        ``"rest"``: everything starts at zero, as a subject's run does, and the run-in
        must absorb the transient (for DI plants ~1e-3 of it is left after 8 s).
        The remnant-driven part always starts at rest with a stationary remnant.
    """
    check_option("initial", initial, ("steady", "rest"))
    kt, kd, T = _check_pair(forcing_t, forcing_d)
    if not fs > 0:
        raise ParameterError(f"fs={fs!r} Hz must be > 0")
    if run_in < 0:
        raise ParameterError(f"run_in={run_in!r} s must be >= 0")
    n_meas = T * fs
    if abs(n_meas - round(n_meas)) > 1e-6:
        raise ParameterError(f"base period {T} s is not an integer number of samples at fs={fs} Hz")
    os_ = int(oversample) if oversample else max(1, int(np.ceil(1000.0 / fs - 1e-9)))  # h <= 1 ms
    h = 1.0 / (fs * os_)
    p = model.full_parameters(theta)
    n_int = int(round((run_in + T) * fs)) * os_ - (os_ - 1)  # internal grid ends on the last output sample
    sl = slice(0, n_int, os_)
    t, f_t, f_d, u, x = (a.copy() for a in _forced_part(plant, model, theta, p, forcing_t, forcing_d,
                                                         fs, os_, run_in, initial))
    n_out_sig = np.zeros_like(t)
    u_n = np.zeros_like(t)
    K_r = 0.0
    i0 = int(round(run_in * fs))
    win = slice(i0, i0 + int(round(n_meas)))
    forcing_k = np.union1d(kt, kd)
    if remnant_gain is not None and not (np.isfinite(remnant_gain) and remnant_gain >= 0):
        raise ParameterError(f"remnant_gain={remnant_gain!r} must be finite and >= 0")
    if remnant is not None and (remnant.noise_ratio > 0 or remnant_gain):
        rng = np.random.default_rng(seed)
        T_lr = remnant.lag_for(plant.kind)
        warm = int(min(10 * T_lr, 200.0) / h) + 1
        n1 = _remnant_noise(rng, n_int, h, T_lr, warm)
        u1, x1 = _run_loop(plant, p, h, None, None, None, n1)
        u1s, x1s, n1s = u1[sl], x1[sl], n1[sl]
        # NR(K) = K² P1 / var(u_f + K u1)  with P1 the spectral remnant estimate of u1
        cf = all_coefficients(u[win])
        c1 = all_coefficients(u1s[win])
        P1, _ = remnant_power(c1, forcing_k, cap=False)  # linear in K²: the quadratic below
        top = highest_harmonic(win.stop - win.start) + 1  # the bins of every run variance
        pw = lambda a, b: float(0.5 * np.real(np.sum(a[1:top] * np.conj(b[1:top]))))  # noqa: E731
        a_ff, a_f1, a_11 = pw(cf, cf), pw(cf, c1), pw(c1, c1)
        nr = remnant.noise_ratio
        if remnant_gain is not None:
            K_r = float(remnant_gain)
        else:
            qa, qb, qc = P1 - nr * a_11, -2.0 * nr * a_f1, -nr * a_ff
            disc = qb * qb - 4 * qa * qc
            if qa <= 0 or disc < 0:
                raise ParameterError(f"noise ratio {nr} cannot be reached for this run")
            K_r = _capped_gain((-qb + np.sqrt(disc)) / (2 * qa), cf, c1, forcing_k, nr)
        u_n = K_r * u1s
        u = u + u_n
        x = x + K_r * x1s
        n_out_sig = K_r * n1s
    e = f_t - x
    cu = all_coefficients(u[win])
    est, tot = remnant_power(cu, forcing_k)
    nr_reached = est / tot if tot > 0 else 0.0
    du = u[win] - u[win].mean()
    dn = u_n[win] - u_n[win].mean()
    nr_exact = float(np.sum(dn * dn) / np.sum(du * du)) if np.any(du) else 0.0
    return TimeRun(t, f_t, f_d, u, x, e, n_out_sig, u_n, float(fs), float(run_in), T, kt, kd, plant,
                   float(preview_time), float(K_r), float(nr_reached), nr_exact, dict(meta or {}))


def simulate_runs(plant: ControlledElement, model, theta, targets: Sequence, disturbance=None, *,
                  remnant: RemnantSpec | None = None, seed: int | None = None, fs: float = 100.0,
                  run_in: float = 8.0, omega_max: float | None = None, preview_time: float = 0.0,
                  meta: Mapping[str, Any] | None = None,
                  remnant_gain: float | None = None) -> FrequencyData:
    """Simulate one run per target realisation and return their phase-corrected average.

    This is one "realisation" of the thesis' studies (Paper II Sec. IV-B5: 5 runs of
    120 s with the 5 target phase sets, frequency-averaged).  Each run gets its own
    remnant noise drawn from ``seed``; ``remnant_gain`` fixes K_r for every run
    (:func:`simulate_time`).
    """
    ss = np.random.SeedSequence(seed)
    children = ss.spawn(len(targets))
    singles = []
    for ft, child in zip(targets, children):
        run = simulate_time(plant, model, theta, ft, disturbance, fs=fs, run_in=run_in,
                            remnant=remnant, seed=np.random.default_rng(child),
                            preview_time=preview_time, meta=meta, remnant_gain=remnant_gain)
        singles.append(run.to_frequency_data(omega_max=omega_max))
    return average_runs(singles, meta=meta)


def expected_remnant_gain(plant: ControlledElement, model, theta, forcing_t, forcing_d, *,
                          noise_ratio: float, T_lr: float, fs: float) -> float:
    """Remnant gain K_r giving the requested *expected* noise ratio.

    For unit-variance white noise held over steps of ``1/fs`` s and filtered by
    ``1/(1 + T_lr s)``: expected σ²_un = ∫ |U/N|²·|H_r|²·S_w dω over 0..π·fs with
    ``S_w = 1/(π fs)`` (one-sided), and σ²_u = σ²_un + Σ_k A_k²/2·|U/F|² at the forcing
    frequencies.  Used by :class:`StepOperator`, which cannot tune per run.
    """
    if noise_ratio <= 0:
        return 0.0
    if not noise_ratio < 1:
        raise ParameterError(f"noise_ratio={noise_ratio!r} must be < 1")
    w = np.linspace(1e-4, np.pi * fs, 200001)
    r = responses(plant, model, theta, w)
    Hr = 1.0 / (1.0 + T_lr * 1j * w)
    s_un = np.trapezoid(np.abs(r.H_u_n * Hr) ** 2, w) / (np.pi * fs)
    var_f = 0.0
    for forcing, which in ((forcing_t, "t"), (forcing_d, "d")):
        if forcing is None:
            continue
        k, A, _, T = _forcing_parts(forcing)
        rr = responses(plant, model, theta, 2 * np.pi * k / T)
        H = rr.H_u_t if which == "t" else rr.H_u_d
        var_f += float(np.sum(0.5 * A**2 * np.abs(H) ** 2))
    # K² s_un = nr (var_f + K² s_un)
    return float(np.sqrt(noise_ratio * var_f / ((1 - noise_ratio) * s_un)))
