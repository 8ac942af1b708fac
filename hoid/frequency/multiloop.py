"""Open-loop describing functions by the multi-loop Fourier-coefficient method.

Prelim. Sec. 2.3.1, Eqs. 2.1–2.4 (Wasicko et al. 1966; van Paassen & Mulder 1998).  At
the target frequencies ω_t the TX structure gives ``U = H_ot F_t − H_ox X`` (Eq. 2.1).
Interpolating the Fourier coefficients of the *other* set (those at the disturbance
frequencies ω_d) to ω_t gives a second equation with ``Ũ, F̃_t, X̃``; solving the 2×2
system (Eq. 2.2) gives

    H_ot = (Ũ X − U X̃)/(F̃_t X − F_t X̃),   H_ox = (Ũ F_t − U F̃_t)/(F̃_t X − F_t X̃)

(Eqs. 2.3–2.4), and likewise at ω_d with the ω_t coefficients interpolated.  The DFs are
thus known at the 2N_f frequencies ω_t ∪ ω_d (Paper II Eq. 5).

Points of one set that lie outside the frequency range of the other set need
*extrapolated* coefficients; they are unreliable (Prelim. Sec. 7.3.4, Fig. 7.8) and get
weight 0, as in van der El et al. (2016).  Their DF values are still returned (computed
with the nearest coefficient held constant) for plotting.

This is a pure function of a :class:`hoid.frequency.data.FrequencyData`; ``analysis`` uses it
too (one implementation in the suite).
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from hoid.errors import DataError, check_option

__all__ = ["multiloop_fc", "interpolate_coefficients"]


def interpolate_coefficients(omega_from: np.ndarray, values: np.ndarray, omega_to: np.ndarray,
                             interpolation: Literal["linear", "polar"] = "linear") -> np.ndarray:
    """Interpolate complex coefficients along frequency.

    Parameters
    ----------
    omega_from : ndarray (m,)
        Increasing frequencies of ``values``, rad/s.
    values : ndarray complex (..., m)
        Coefficients; frequency on the last axis.
    omega_to : ndarray (k,)
        Target frequencies, rad/s.
    interpolation : {"linear", "polar"}
        ``linear`` interpolates real and imaginary parts (the classical choice);
        ``polar`` interpolates magnitude and unwrapped phase (Prelim. Sec. 7.3.4 proposes
        it to avoid cutting corners where the phase turns quickly).  Outside the range of
        ``omega_from`` the end values are held.

    Returns
    -------
    ndarray complex (..., k)
    """
    check_option("interpolation", interpolation, ("linear", "polar"))
    values = np.asarray(values, dtype=complex)

    def interp(v):
        return np.apply_along_axis(lambda r: np.interp(omega_to, omega_from, r), -1, v)

    if interpolation == "linear":
        return interp(values.real) + 1j * interp(values.imag)
    mag = interp(np.abs(values))
    ph = interp(np.unwrap(np.angle(values), axis=-1))
    return mag * np.exp(1j * ph)


def _coef(data, signal: str, which: str) -> np.ndarray:
    try:
        return np.asarray(data.coef(signal, which), dtype=complex)
    except (KeyError, ValueError) as exc:
        raise DataError(f"frequency data lack the {signal} coefficients at omega_{which}: {exc}") from None


def multiloop_fc(data, interpolation: Literal["linear", "polar"] = "linear", *, normalise: bool = True
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Open-loop DFs ``H_ot`` and ``H_ox`` at ω_t ∪ ω_d (Prelim. Eqs. 2.1–2.4).

    Parameters
    ----------
    data : FrequencyData
        Data with target *and* disturbance forcing (coefficients of f_t, u, x at ω_t
        and ω_d).
    interpolation : {"linear", "polar"}
        How the other set's coefficients are interpolated (see
        :func:`interpolate_coefficients`).
    normalise : bool
        True (default): each set's coefficients are divided by that set's own forcing
        coefficient (F_t at ω_t, F_d at ω_d) before they are interpolated, so that smooth
        transfer functions (X/F_d, U/F_d, ...) are interpolated instead of coefficients
        that carry every sine's random phase.  Eqs. 2.3–2.4 are homogeneous in each
        set's scale, so this changes only the interpolation; on the shipped 10-sine
        forcing it cuts the interpolation error below 2 rad/s from ~9 % to ~0.6 % (SI)
        and from ~29 % to ~6 % (DI) (docs/analysis.md).  False: the literal reading,
        raw coefficients interpolated.

    Returns
    -------
    omega : ndarray (2N_f,)
        ω_t ∪ ω_d sorted ascending, rad/s.
    H_ot, H_ox : ndarray complex (2N_f,)
        The describing functions.
    weights : ndarray (2N_f,)
        1 for interpolated points, 0 for the outer, extrapolated ones.

    Raises
    ------
    DataError
        No disturbance forcing, fewer than two frequencies in a set, or a singular
        2×2 system (e.g. identical coefficient vectors).
    """
    if not getattr(data, "has_disturbance", False):
        raise DataError("the multi-loop FC method (OLDF) needs data with a disturbance forcing "
                        "function f_d; these frequency data have none (omega_d is empty)")
    w_t = np.asarray(data.omega_t, dtype=float)
    w_d = np.asarray(data.omega_d, dtype=float)
    for name, w in (("omega_t", w_t), ("omega_d", w_d)):
        if w.size < 2 or np.any(np.diff(w) <= 0):
            raise DataError(f"{name} must hold at least two strictly increasing frequencies, got {w!r}")
    scale = {"t": _coef(data, "f_t", "t"), "d": _coef(data, "f_d", "d")}
    if not normalise:
        scale = {k: np.ones_like(v) for k, v in scale.items()}
    sets = {}
    for own, other, w_own, w_oth in (("t", "d", w_t, w_d), ("d", "t", w_d, w_t)):
        U, Ft, X = (_coef(data, s, own) for s in ("u", "f_t", "x"))
        Ui, Fti, Xi = (interpolate_coefficients(w_oth, _coef(data, s, other) / scale[other], w_own, interpolation)
                       for s in ("u", "f_t", "x"))
        det = Fti * X - Ft * Xi
        if np.any(np.abs(det) == 0) or not np.all(np.isfinite(det)):
            k = int(np.flatnonzero((np.abs(det) == 0) | ~np.isfinite(det))[0])
            raise DataError(f"multi-loop FC system is singular at omega_{own}[{k}] = {w_own[k]:g} rad/s; "
                            "the two forcing functions must excite independent responses")
        H_ot = (Ui * X - U * Xi) / det
        H_ox = (Ui * Ft - U * Fti) / det
        inside = (w_own >= w_oth[0]) & (w_own <= w_oth[-1])
        sets[own] = (w_own, H_ot, H_ox, inside.astype(float))
    omega = np.concatenate([sets["t"][0], sets["d"][0]])
    order = np.argsort(omega, kind="stable")
    pick = lambda i: np.concatenate([sets["t"][i], sets["d"][i]])[order]  # noqa: E731
    return omega[order], pick(1), pick(2), pick(3)
