"""Is the declared forcing in the recording?  One check, used on import and on analysis.

A run is analysed at the harmonics its metadata declare: the describing functions divide
by the forcing signal's Fourier coefficients there (Paper II Sec. IV-B5).  When the
declared harmonics are not those of the recorded forcing (a wrong base period, a wrong
list, a measurement window that is not one base period), those coefficients are noise
and the DFs are absurd (``|H|`` of 1e15).  This module checks, with the suite's one DFT
(:mod:`hoid.frequency.spectral`), that each declared harmonic of a recorded forcing signal carries
power well above its neighbouring bins and that the declared harmonics hold the
signal's variance; when they do not, it finds the base period and harmonics that fit the
recording best, so that the refusal can name them.

Thresholds (:data:`MIN_RATIO_DB`, :data:`MIN_COVERAGE`) are loose on purpose: a forcing
signal recorded by a program (the target shown, the disturbance added) has nothing but
rounding between its harmonics, hundreds of dB below them; 10 dB and 90 % still pass a
signal recorded through a noisy or quantising channel, and fail any wrong declaration.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import gcd
from typing import Mapping, Sequence

import numpy as np

from hoid.errors import DataError
from hoid.frequency.spectral import all_coefficients, bin_power

__all__ = ["ForcingPresence", "ForcingMatch", "forcing_presence", "best_match", "check_forcing",
           "recorded_lines",
           "MIN_RATIO_DB", "MIN_COVERAGE"]

#: Power at each declared harmonic over the median of its neighbouring bins, dB.
MIN_RATIO_DB = 10.0
#: Fraction of the forcing signal's variance (DC excluded) at the declared harmonics.
MIN_COVERAGE = 0.9
#: Bins on each side of a harmonic that form its neighbourhood.
NEIGHBOURS = 3
_CAP_DB = 300.0


@dataclass(frozen=True)
class ForcingMatch:
    """The base period (s) and harmonics that describe a recorded forcing best."""

    base_period: float
    harmonics: tuple[int, ...]
    coverage: float        # fraction of the window's variance at these harmonics

    def text(self) -> str:
        h = self.harmonics
        return (f"base period {self.base_period:.6g} s, {len(h)} harmonics "
                f"[{', '.join(map(str, h[:40]))}{', ...' if len(h) > 40 else ''}]")


@dataclass(frozen=True)
class ForcingPresence:
    """Outcome of the check of one forcing signal against its declared harmonics.

    Attributes
    ----------
    signal : str
        Column checked (``f_t`` or ``f_d``).
    harmonics : tuple of int
        Declared harmonics of the measurement window.
    ratio_db : ndarray
        Per declared harmonic: its power over the median power of its neighbouring bins, dB.
    coverage : float
        Fraction of the signal's variance (DC excluded) at the declared harmonics.
    present : bool
        Every harmonic at least :data:`MIN_RATIO_DB`, coverage at least :data:`MIN_COVERAGE`,
        and no undeclared line of the window as strong as 1 % of the weakest declared one.
    match : ForcingMatch or None
        When not present: the best-matching base period and harmonics of the recording.
    undeclared : tuple of int
        Lines of the window that the declaration lacks.
    """

    signal: str
    harmonics: tuple[int, ...]
    ratio_db: np.ndarray
    coverage: float
    present: bool
    match: ForcingMatch | None = None
    undeclared: tuple[int, ...] = ()

    @property
    def weak(self) -> tuple[int, ...]:
        """Declared harmonics whose power does not stand above their neighbours."""
        return tuple(int(k) for k, r in zip(self.harmonics, self.ratio_db) if r < MIN_RATIO_DB)

    def text(self) -> str:
        """One line: ``f_t ok (min 213 dB over neighbours, 100 % of variance)`` or the fault."""
        lo = float(np.min(self.ratio_db)) if len(self.ratio_db) else float("nan")
        head = (f"{self.signal} at {len(self.harmonics)} declared harmonics: min {lo:.0f} dB over "
                f"neighbouring bins ({MIN_RATIO_DB:g} dB needed), {100 * self.coverage:.0f} % of "
                f"the variance ({100 * MIN_COVERAGE:g} % needed)")
        if self.present:
            return (f"{self.signal} ok (>= {lo:.0f} dB over neighbouring bins, {100 * self.coverage:.0f} % "
                    "of the variance)")
        weak = self.weak
        parts = [head]
        if weak:
            parts.append(f"no power at harmonics [{', '.join(map(str, weak[:12]))}"
                         f"{', ...' if len(weak) > 12 else ''}]")
        if self.undeclared:
            u = self.undeclared
            parts.append(f"power at undeclared harmonics [{', '.join(map(str, u[:12]))}"
                         f"{', ...' if len(u) > 12 else ''}]")
        if self.match is not None:
            parts.append(f"best match in the recording: {self.match.text()}")
        return "; ".join(parts)


def _power(x: np.ndarray) -> np.ndarray:
    p = bin_power(all_coefficients(x))
    if x.size % 2 == 0:
        p[-1] *= 0.5   # Nyquist bin counted once
    return p


def forcing_presence(x, harmonics: Sequence[int], *, signal: str = "f_t",
                     exclude: Sequence[int] = ()) -> ForcingPresence:
    """Check that ``x`` (one measurement window) carries power at ``harmonics``.

    Parameters
    ----------
    x : array_like
        Samples of the forcing signal over exactly the declared measurement window.
    harmonics : sequence of int
        Declared harmonics of that window.
    signal : str
        Name used in the text.
    exclude : sequence of int
        Further forcing harmonics (of the other forcing function) left out of every
        neighbourhood.
    """
    x = np.asarray(x, float)
    k = np.asarray(harmonics, int)
    p = _power(x)
    n_half = p.size - 1
    if k.size == 0 or k.min() < 1 or k.max() > n_half:
        raise DataError(f"{signal}: declared harmonics {k.min() if k.size else None}.."
                        f"{k.max() if k.size else None} outside 1..{n_half} of the window "
                        f"({x.size} samples)")
    total = float(p[1:].sum())
    forced = np.zeros(p.size, bool)
    forced[k] = True
    ex = np.asarray(exclude, int)
    forced[ex[(ex > 0) & (ex <= n_half)]] = True
    floor = max(total, np.finfo(float).tiny) * 1e-30
    ratios = []
    for kk in k:
        nb = np.arange(kk - NEIGHBOURS, kk + NEIGHBOURS + 1)
        nb = nb[(nb >= 1) & (nb <= n_half)]
        nb = nb[~forced[nb]]
        ref = float(np.median(p[nb])) if nb.size else 0.0
        ratios.append(min(_CAP_DB, 10 * np.log10(max(p[kk], floor) / max(ref, floor))))
    ratio = np.asarray(ratios)
    coverage = float(p[k].sum() / total) if total > 0 else 0.0
    # lines the declaration misses, as strong as 1 % of its weakest harmonic
    lines = _line_bins(p)
    extra = lines[~forced[lines] & (p[lines] >= 0.01 * p[k].min())] if lines.size else lines
    present = bool(np.all(ratio >= MIN_RATIO_DB) and coverage >= MIN_COVERAGE and extra.size == 0)
    return ForcingPresence(signal, tuple(int(v) for v in k), ratio, coverage, present,
                           undeclared=tuple(int(v) for v in extra))


def _concentration(p: np.ndarray, m: int) -> float:
    """Fraction of the power (DC excluded) in the ``m`` strongest bins."""
    q = p[1:]
    tot = q.sum()
    if tot <= 0:
        return 0.0
    m = min(m, q.size)
    return float(np.partition(q, q.size - m)[q.size - m:].sum() / tot)


def _line_bins(p: np.ndarray) -> np.ndarray:
    """Bins of a power spectrum that are lines: 20 dB above the median bin, within 80 dB
    of the strongest, and 10 dB above the median of their non-line neighbours (a
    leaking, smooth spectrum has none)."""
    q = p[1:]
    if q.sum() <= 0:
        return np.zeros(0, int)
    ks = np.flatnonzero((q >= 100 * np.median(q)) & (q >= 1e-8 * q.max())) + 1
    line = np.zeros(p.size, bool)
    line[ks] = True
    keep = []
    for k in ks:
        nb = np.arange(k - NEIGHBOURS, k + NEIGHBOURS + 1)
        nb = nb[(nb >= 1) & (nb < p.size)]
        nb = nb[~line[nb]]
        if nb.size and p[k] >= 10 ** (MIN_RATIO_DB / 10) * np.median(p[nb]):
            keep.append(k)
    return np.asarray(keep, int)


def recorded_lines(x) -> np.ndarray:
    """Harmonics of the lines of one window of a recorded forcing signal (see
    :func:`best_match`); empty when it has no line spectrum."""
    return _line_bins(_power(np.asarray(x, float)))


def _lines(x: np.ndarray, fs: float) -> ForcingMatch | None:
    """The lines of one window, reduced to the base period (None: no line spectrum)."""
    p = _power(x)
    ks = _line_bins(p)
    if ks.size == 0:
        return None
    g = 0
    for k in ks:
        g = gcd(g, int(k))
    g = max(g, 1)
    return ForcingMatch(x.size / fs / g, tuple(int(k) // g for k in ks), float(p[ks].sum() / p[1:].sum()))


def best_match(x, fs: float, *, declared_samples: int | None = None,
               min_period: float = 1.0) -> ForcingMatch | None:
    """The base period and harmonics of a periodic forcing recorded in ``x``.

    The base period is the shortest lag (from ``min_period`` to half the recording) at
    which the normalised autocorrelation of ``x`` comes within 1e-3 of its maximum (a
    multisine repeats itself exactly after one base period); its harmonics are the
    lines of one such window (bins 20 dB above the median bin).  A
    recording of less than two base periods shows no repetition; then the declared
    window's own lines are returned.

    Parameters
    ----------
    x : array_like
        The forcing signal from the start of the measurement window to the end of the
        recording.
    fs : float
        Sample rate, Hz.
    declared_samples : int, optional
        The declared window length, used when the recording is too short to repeat.

    Returns
    -------
    ForcingMatch or None
        None when the signal has no power or no line spectrum (under 99 % of the window's
        power in the lines found).
    """
    x = np.asarray(x, float)
    x = x - x.mean() if x.size else x
    n = x.size
    lo = max(2, int(round(min_period * fs)))
    hi = n // 2
    if n < 8 or not np.any(x != 0):
        return None
    L = None
    if hi > lo:
        f = np.fft.rfft(x, 2 * n)
        r = np.fft.irfft(f * np.conj(f), 2 * n)[:hi + 1]        # Σ x[i] x[i+τ]
        c = np.concatenate([[0.0], np.cumsum(x * x)])
        e_head = c[n - np.arange(hi + 1)]                         # Σ_{i<n-τ} x[i]²
        e_tail = c[n] - c[np.arange(hi + 1)]                      # Σ_{i≥τ} x[i]²
        rho = r / np.sqrt(np.maximum(e_head * e_tail, np.finfo(float).tiny))
        seg = rho[lo:]
        ok = np.flatnonzero(seg >= seg.max() - 1e-3)
        if ok.size and seg.max() > 0.99:
            L = int(lo + ok[0])
            # the exact lag: the best of the first run of near-maximal lags
            run = ok[:np.searchsorted(np.diff(ok), 2) + 1] + lo if ok.size > 1 else ok + lo
            L = int(run[np.argmax(rho[run])])
    if L is None:
        L = declared_samples if declared_samples and declared_samples <= n else None
    if L is None:
        return None
    m = _lines(x[:L], fs)
    return m if m is not None and m.coverage >= MIN_COVERAGE else None


def check_forcing(signals: Mapping[str, np.ndarray], *, fs: float, run_in: float,
                  measurement: float, k_t: Sequence[int], k_d: Sequence[int] = (),
                  where: str = "") -> list[ForcingPresence]:
    """Check a run's recorded ``f_t`` (and ``f_d``, when declared) against its forcing.

    Parameters
    ----------
    signals : mapping
        ``f_t`` and, when ``k_d`` is not empty, ``f_d``: the whole recording, inch.
    fs, run_in, measurement : float
        Hz, s, s: the measurement window is ``[run_in, run_in + measurement)``.
    k_t, k_d : sequence of int
        Declared harmonics of that window (``k_d`` empty: no disturbance).
    where : str
        The file, named in the refusal.

    Returns
    -------
    list of ForcingPresence
        One per signal checked, all present.

    Raises
    ------
    DataError
        One line naming ``where``, the signal, what was measured and the best match.
    """
    i0 = int(round(run_in * fs))
    n = int(round(measurement * fs))
    out = []
    for sig, k, other in (("f_t", k_t, k_d), ("f_d", k_d, k_t)):
        if len(k) == 0:
            continue
        x = np.asarray(signals[sig], float) if sig in signals else np.zeros(0)
        if not np.any(x):
            raise DataError(f"{where}: a {'target' if sig == 'f_t' else 'disturbance'} forcing is "
                            f"declared but the recording has no {sig} signal (all zero or missing)")
        res = forcing_presence(x[i0:i0 + n], k, signal=sig, exclude=other)
        if not res.present:
            match = best_match(x[i0:], fs, declared_samples=n)
            res = ForcingPresence(res.signal, res.harmonics, res.ratio_db, res.coverage, False,
                                  match, res.undeclared)
            what = "target" if sig == "f_t" else "disturbance"
            raise DataError(f"{where}: the declared {what} forcing is not in the recording "
                            f"(window {run_in:g}-{run_in + measurement:g} s): {res.text()}"
                            + ("" if match else "; no repeating forcing found in the recording"))
        out.append(res)
    return out
