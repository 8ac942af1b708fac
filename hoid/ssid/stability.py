r"""Exact closed-loop stability of the compensatory loop with its delay (Nyquist).

The loop is ``L(s) = H_ce(s)·H_oe*(s)·H_nms(s)·e^{−sτ_v}`` with ``H_ce = K/s^r``
(r = 0, 1, 2 for gain, SI, DI; K > 0).  The prefilter pole ``−ω_lf`` is always stable,
so the stability of a pool entry depends only on the feedback parameters.

Method (documented in docs/ssid.md)
-----------------------------------
Write ``Θ(ω)`` for the continuous argument of ``1 + L(jω)`` on ``ω ∈ (0, ∞)``.  With the
Nyquist contour indented around the r origin poles, the number of closed-loop poles in
the closed right half plane is ``Z = r/2 − (Θ(∞) − Θ(0+))/π`` (equivalently Stépán's
formula for the characteristic quasi-polynomial ``D_ce·D_e + N_ce·N_e·e^{−sτ}``, which is
of retarded type because ``L`` is strictly proper).  ``Θ(0+) = −rπ/2`` and ``Θ(∞) = 2πM``,
so ``Z = −2M`` and the loop is stable iff ``M = 0``.

``|L(jω)|`` does not depend on τ_v.  Where ``|L| < 1``, ``1 + L`` stays in the open right
half plane, so Θ only winds inside intervals where ``|L| > 1``; there
``Θ = φ + arg(1 + 1/L)`` with the continuous phase φ of L.  Following Θ across the gain
crossover frequencies ``ω_1 < … < ω_m`` (the positive roots of the polynomial
``p(x) = |D(j√x)|² − |N(j√x)|²`` in ``x = ω²``) gives

    M = Σ_i s_i · k_i,   k_i = floor((φ(ω_i) + π) / 2π),

with ``s_i = +1`` where |L| falls through 1 and ``−1`` where it rises.  A single
crossover reduces to the familiar "phase margin > 0".  The crossovers depend on
(K_e, T_L, ω_nms, ζ_nms) only; each τ_v then costs one floor per crossover.

The roots of ``p`` (degree ≤ 4) are isolated exactly by the roots of its derivatives
and refined by safeguarded Newton–bisection inside each sign-change bracket.  A root of
even multiplicity (|L| touching 1) contributes nothing, which is correct.

Margin: with ``phase_margin > 0`` (rad) an entry must also keep every crossover at
least that far from −1 in phase, ``|pv(φ(ω_i) + π)| ≥ phase_margin`` (Paper I Sec. IV-D
filters "by looking at the phase margins").
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from hoid.errors import ParameterError, check_option

__all__ = ["KIND_CODE", "plant_order", "crossovers", "closed_loop_stable", "stability_margins"]

#: Internal codes of the equalisation forms.
KIND_CODE = {"gain": 0, "SI": 1, "DI": 2}
_TWO_PI = 2.0 * math.pi


def plant_order(plant) -> tuple[int, float]:
    """``(r, K)`` of a plant ``K/s^r`` (``ControlledElement`` of kind gain/SI/DI)."""
    num = np.trim_zeros(np.asarray(plant.num, float), "f")
    den = np.trim_zeros(np.asarray(plant.den, float), "f")
    r = len(den) - 1
    if len(num) != 1 or r > 2 or np.any(den[1:] != 0.0):
        raise ParameterError(f"SSID needs a plant K/s^r with r in 0..2; got num={tuple(num)}, "
                             f"den={tuple(den)}")
    K = float(num[0] / den[0])
    if K <= 0:
        raise ParameterError(f"SSID needs a positive plant gain K, got {K}")
    return r, K


@nb.njit(cache=True, inline="always")
def _peval(c, n, x):
    """Polynomial ``c`` (degree ``n``, highest first) at real ``x`` (Horner)."""
    v = c[0]
    for i in range(1, n + 1):
        v = v * x + c[i]
    return v


@nb.njit(cache=True)
def _refine(c, n, dc, a, b, fa):
    """Root of c (degree n) in [a, b] with a sign change; dc is its derivative."""
    x = 0.5 * (a + b)
    for _ in range(200):
        f = _peval(c, n, x)
        if f == 0.0:
            return x
        if (f < 0.0) == (fa < 0.0):
            a = x
        else:
            b = x
        d = _peval(dc, n - 1, x)
        xn = x - f / d if d != 0.0 else 0.5 * (a + b)
        if not (a < xn < b):
            xn = 0.5 * (a + b)
        if abs(xn - x) <= 1e-15 * abs(x) or b - a <= 1e-15 * abs(b):
            return xn
        x = xn
    return x


@nb.njit(cache=True)
def _pos_roots(c, n, out_x, out_s):
    """Sign-changing roots of ``c`` (degree n ≤ 4, c[0] > 0) in (0, B).

    Returns the count; ``out_s[i]`` is the sign of c just above root i (+1/-1).
    """
    # derivative chain: der[m] has degree n - m, stored highest first
    der = np.zeros((n + 1, n + 1))
    for i in range(n + 1):
        der[0, i] = c[i]
    for m in range(1, n + 1):
        deg = n - m + 1
        for i in range(deg):
            der[m, i] = der[m - 1, i] * (deg - i)
    bound = 0.0
    for i in range(1, n + 1):
        bound = max(bound, abs(c[i] / c[0]))
    hi = 1.0 + bound
    crit = np.empty(n + 2)
    roots = np.empty(n + 2)
    nroots = 0
    # level n-1 is linear: a x + b
    a1 = der[n - 1, 0]
    b1 = der[n - 1, 1]
    r0 = -b1 / a1
    if 0.0 < r0 < hi:
        roots[0] = r0
        nroots = 1
    nsig = 0
    for m in range(n - 2, -1, -1):
        deg = n - m
        ncrit = nroots
        for i in range(ncrit):
            crit[i] = roots[i]
        nroots = 0
        nsig = 0
        left = 0.0
        fl = _peval(der[m], deg, left)
        for i in range(ncrit + 1):
            right = crit[i] if i < ncrit else hi
            fr = _peval(der[m], deg, right)
            if (fl < 0.0 and fr > 0.0) or (fl > 0.0 and fr < 0.0):
                x = _refine(der[m], deg, der[m + 1], left, right, fl)
                roots[nroots] = x
                if m == 0:
                    out_x[nsig] = x
                    out_s[nsig] = 1.0 if fr > 0.0 else -1.0
                    nsig += 1
                nroots += 1
            left = right
            fl = fr
    return nsig


@nb.njit(cache=True)
def crossover_poly(kind, r, K, ke, tl, wn, zt, c):
    """Coefficients (highest first, monic) of p(x) = |D|² − |N|²; returns the degree."""
    b = (4.0 * zt * zt - 2.0) * wn * wn
    w4 = wn ** 4
    G2 = (K * ke * wn * wn) ** 2
    if kind == 0:  # gain: (1 + T² x)(x² + b x + w⁴)/x^r... r = 0 expected
        t2 = tl * tl
        # x^r (1+t2 x)(x²+bx+w4) - G2, r in {0,1,2}
        q0 = t2
        q1 = t2 * b + 1.0
        q2 = t2 * w4 + b
        q3 = w4
        deg = 3 + r
        for i in range(deg + 1):
            c[i] = 0.0
        c[0] = q0
        c[1] = q1
        c[2] = q2
        c[3] = q3
        c[deg] -= G2
    elif kind == 1:  # SI equalisation: x^r (x² + b x + w4) - G2
        deg = 2 + r
        for i in range(deg + 1):
            c[i] = 0.0
        c[0] = 1.0
        c[1] = b
        c[2] = w4
        c[deg] -= G2
    else:  # DI equalisation: x^r (x² + b x + w4) - G2 (1 + T² x)
        deg = 2 + r
        for i in range(deg + 1):
            c[i] = 0.0
        c[0] = 1.0
        c[1] = b
        c[2] = w4
        c[deg] -= G2
        c[deg - 1] -= G2 * tl * tl
    lead = c[0]
    for i in range(deg + 1):
        c[i] /= lead
    return deg


@nb.njit(cache=True, inline="always")
def rational_phase(kind, r, tl, wn, zt, w):
    """Continuous phase (rad) of H_ce·H_oe*·H_nms at w > 0, without the delay."""
    ph = -0.5 * math.pi * r - math.atan2(2.0 * zt * wn * w, wn * wn - w * w)
    if kind == 2:
        ph += math.atan(tl * w)
    elif kind == 0:
        ph -= math.atan(tl * w)
    return ph


@nb.njit(cache=True)
def crossovers(kind, r, K, ke, tl, wn, zt, wc, phc, sc):
    """Gain crossovers of the loop: frequencies (rad/s), delay-free phases, signs."""
    c = np.empty(8)
    xs = np.empty(8)
    deg = crossover_poly(kind, r, K, ke, tl, wn, zt, c)
    n = _pos_roots(c, deg, xs, sc)
    for i in range(n):
        w = math.sqrt(xs[i])
        wc[i] = w
        phc[i] = rational_phase(kind, r, tl, wn, zt, w)
    return n


@nb.njit(cache=True, inline="always")
def stable_given_crossovers(n, wc, phc, sc, tau, margin):
    """Nyquist count M = Σ s_i k_i == 0, and every crossover at least ``margin`` from −1."""
    M = 0.0
    for i in range(n):
        ph = phc[i] - wc[i] * tau
        k = math.floor((ph + math.pi) / _TWO_PI)
        M += sc[i] * k
        if margin > 0.0:
            pm = ph + math.pi - _TWO_PI * k  # in [0, 2π)
            d = min(pm, _TWO_PI - pm)
            if d < margin:
                return False
    return M == 0.0


@nb.njit(cache=True)
def _stable_many(kind, r, K, ke, tl, tv, wn, zt, margin, out, pm_out):
    """Stability of many loops, one per entry of the parameter arrays.

    ``kind``, ``r``, ``K``: plant code, order and gain; ``ke, tl, tv, wn, zt``: K_e,
    T_L (or 0), τ_v (s), ω_nms (rad/s), ζ_nms per entry; ``margin``: required phase
    margin, rad.  Writes ``out[i]`` (stable with the margin) and ``pm_out[i]``: the
    smallest distance of a crossover's phase from −180°, rad.
    """
    wc = np.empty(8)
    phc = np.empty(8)
    sc = np.empty(8)
    for i in range(ke.size):
        n = crossovers(kind, r, K, ke[i], tl[i], wn[i], zt[i], wc, phc, sc)
        out[i] = zt[i] > 0.0 and wn[i] > 0.0 and stable_given_crossovers(
            n, wc, phc, sc, tv[i], margin)
        d = np.inf
        for j in range(n):
            ph = phc[j] - wc[j] * tv[i] + math.pi
            pm = ph - _TWO_PI * math.floor(ph / _TWO_PI)
            d = min(d, min(pm, _TWO_PI - pm))
        pm_out[i] = d


def _broadcast(plant_kind, params):
    need = {"gain": "T_le", "DI": "T_Le", "SI": None}[plant_kind]
    keys = ["K_e", "tau_v", "omega_nms", "zeta_nms"] + ([need] if need else [])
    miss = [k for k in keys if k not in params]
    if miss:
        raise ParameterError(f"stability of a {plant_kind} loop needs {', '.join(keys)}; "
                             f"missing {', '.join(miss)}")
    arrs = [np.asarray(params[k], float) for k in keys]
    tl = arrs[4] if need else np.zeros(())
    out = np.broadcast_arrays(arrs[0], tl, arrs[1], arrs[2], arrs[3])
    return [np.ascontiguousarray(a, dtype=float).ravel() for a in out], out[0].shape


def closed_loop_stable(plant, plant_kind: str, params, *, phase_margin: float = 0.0) -> np.ndarray:
    """Exact stability of ``1 + H_ce·H_oe`` with delay, elementwise over parameter arrays.

    Parameters
    ----------
    plant : ControlledElement
        ``K/s^r`` plant (r ≤ 2, K > 0).
    plant_kind : {"gain", "SI", "DI"}
        Equalisation form of H_oe*.
    params : mapping
        ``K_e, tau_v (s), omega_nms (rad/s), zeta_nms`` and ``T_Le``/``T_le`` (s); arrays
        broadcast together.
    phase_margin : float
        Required distance (rad) of every crossover phase from −180°; 0 for none.

    Returns
    -------
    ndarray of bool, the broadcast shape.
    """
    check_option("plant_kind", plant_kind, KIND_CODE)
    if phase_margin < 0 or not math.isfinite(phase_margin):
        raise ParameterError(f"phase_margin={phase_margin!r} must be finite and >= 0 (rad)")
    r, K = plant_order(plant)
    (ke, tl, tv, wn, zt), shape = _broadcast(plant_kind, params)
    out = np.empty(ke.size, dtype=np.bool_)
    pm = np.empty(ke.size)
    _stable_many(KIND_CODE[plant_kind], r, K, ke, tl, tv, wn, zt, float(phase_margin), out, pm)
    return out.reshape(shape)


def stability_margins(plant, plant_kind: str, params) -> np.ndarray:
    """Smallest phase distance (rad) of any gain crossover from −180°; inf if none."""
    r, K = plant_order(plant)
    (ke, tl, tv, wn, zt), shape = _broadcast(plant_kind, params)
    out = np.empty(ke.size, dtype=np.bool_)
    pm = np.empty(ke.size)
    _stable_many(KIND_CODE[plant_kind], r, K, ke, tl, tv, wn, zt, 0.0, out, pm)
    return pm.reshape(shape)
