"""Compiled (numba) evaluation of the row costs of :mod:`hoid.nm.cost`.

One fused loop per parameter vector evaluates the reduced preview model at every row and
accumulates ``W_k |eps_k|²`` without temporaries.  The delays ``e^{−jωτ_v}`` and the
look-ahead ``e^{jωτ_f}`` are complex exponentials of ``ω·τ``; on a harmonic grid
(``ω_k = h_k·ω_base``, the frequency data of this suite) they are assembled as
``r^h = T1[h mod 32]·T2[h div 32]`` from two short tables of powers of
``r = e^{∓jω_base τ}`` built once per parameter vector (about 45 complex products), so
each row costs one complex product instead of a sine and a cosine and rows stay
independent.  The product chains are at most ~45 long: rounding error ~1e-14.
The U rows use the model written over one common denominator (one real division); U
rows whose target coefficient is exactly 0 (ω_d, ω_n) skip the prefilter, which cancels.

The formulas are those of :class:`hoid.models.operator.PreviewModel`; the tests compare
the two backends on random parameters for every model variant and row kind.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

__all__ = ["prepare", "cost"]

# rotation e^{jωhτ} = T1[h mod 32]·T2[h div 32]; 32 = 2**5, the kernel uses h & 31, h >> 5
_TAB = 32


def prepare(rows) -> tuple:
    """Arrays of ``rows`` (sorted by frequency) plus harmonic numbers (−1: not on a grid)
    and the rows' noise model (``CostRows.noise``, zeros for plain rows)."""
    omega = np.asarray(rows.omega, dtype=float)
    order = np.argsort(omega, kind="stable")
    if rows.harmonic is not None and rows.omega_base > 0:
        h = np.asarray(rows.harmonic, dtype=np.int64)[order]
        wb = float(rows.omega_base)
    else:
        h = np.full(omega.size, -1, dtype=np.int64)
        wb = 0.0
    nq = int(max(0, h.max()) // _TAB + 1)
    c = lambda v: np.ascontiguousarray(np.asarray(v)[order])  # noqa: E731
    return (c(omega), c(np.asarray(rows.kind, dtype=np.int64)), c(np.asarray(rows.a, dtype=complex)),
            c(np.asarray(rows.b, dtype=complex)), c(np.asarray(rows.y, dtype=complex)),
            c(np.asarray(rows.weight, dtype=float)), np.ascontiguousarray(h), (wb, nq),
            np.ascontiguousarray(np.asarray(rows.noise, dtype=float)[order]))


def cost(theta: np.ndarray, slot: np.ndarray, eq: int, disp: int, prep: tuple) -> np.ndarray:
    """Unnormalised ``Σ W |eps|²`` for each row of ``theta`` (B, n_par)."""
    omega, kind, a, b, y, w, h, grid, nz = prep
    return _cost(theta, slot, eq, disp, omega, kind, a, b, y, w, h, grid, nz)


@njit(cache=True, fastmath={"contract"})
def _var(hoe, suu, sxx, cr, ci):  # pragma: no cover - compiled
    """Variance of a U row's residual at the model response ``hoe``:
    ``s_uu + |H_oe|² s_xx + 2 Re(H_oe c_xu)`` (``c_xu = cr + j ci``)."""
    return suu + (hoe.real * hoe.real + hoe.imag * hoe.imag) * sxx + 2.0 * (hoe.real * cr - hoe.imag * ci)


@njit(cache=True, fastmath={"contract"})  # FMA contraction only: no NaN/inf or reordering licence
def _cost(theta, slot, eq, disp, omega, kind, a, b, y, w, h, grid, nz):  # pragma: no cover - compiled
    """Unnormalised ``Σ W|eps|²`` per parameter vector.

    Arguments in order: ``theta`` (B, n_par); ``slot`` (index of each of
    ``hoid.nm.cost._SLOTS`` in theta, −1 if absent); equalisation code ``eq`` (0 gain,
    1 SI, 2 DI); display code ``disp`` (0 preview, 1 pursuit, 2 compensatory); then the
    arrays of :func:`prepare`: ``omega`` (rad/s), row ``kind``, coefficients ``a, b``,
    data ``y``, weights ``w``, harmonics ``h`` (−1 off-grid), ``grid`` =
    (ω_base, number of 32-blocks of the rotation tables) and the noise model ``nz``
    (K, 4) = ``s_uu, s_xx, Re c_xu, Im c_xu``: a U row with ``s_uu > 0`` is divided by
    its residual's variance ``s_uu + |H_oe|² s_xx + 2 Re(H_oe c_xu)`` at θ.
    """
    B = theta.shape[0]
    K = omega.shape[0]
    wb, nq = grid
    out = np.empty(B)
    t1v = np.empty(_TAB, dtype=np.complex128)
    t1f = np.empty(_TAB, dtype=np.complex128)
    t2v = np.empty(nq, dtype=np.complex128)
    t2f = np.empty(nq, dtype=np.complex128)
    for ib in range(B):
        p = theta[ib]
        Ke = p[slot[0]]
        TLe = p[slot[1]] if slot[1] >= 0 else 0.0
        Tle = p[slot[2]] if slot[2] >= 0 else 0.0
        tv = p[slot[3]]
        wn = p[slot[4]]
        ze = p[slot[5]]
        Kf = p[slot[6]] if slot[6] >= 0 else 1.0
        tf = p[slot[7]] if slot[7] >= 0 else 0.0
        Tlf = p[slot[8]] if slot[8] >= 0 else 0.0
        # rotation tables (short product chains: error ~40 ulp, no loop-carried work per row)
        t1v[0] = 1.0
        t1f[0] = 1.0
        t1v[1] = complex(math.cos(wb * tv), -math.sin(wb * tv))
        t1f[1] = complex(math.cos(wb * tf), math.sin(wb * tf))
        for m in range(2, _TAB):
            t1v[m] = t1v[m - 1] * t1v[1]
            t1f[m] = t1f[m - 1] * t1f[1]
        t2v[0] = 1.0
        t2f[0] = 1.0
        if nq > 1:
            t2v[1] = complex(math.cos(_TAB * wb * tv), -math.sin(_TAB * wb * tv))
            t2f[1] = complex(math.cos(_TAB * wb * tf), math.sin(_TAB * wb * tf))
        for q in range(2, nq):
            t2v[q] = t2v[q - 1] * t2v[1]
            t2f[q] = t2f[q - 1] * t2f[1]
        wn2 = wn * wn
        acc = 0.0
        for k in range(K):
            om = omega[k]
            hk = h[k]
            kd = kind[k]
            if hk < 0:
                zv = complex(math.cos(om * tv), -math.sin(om * tv))
            else:
                zv = t1v[hk & 31] * t2v[hk >> 5]
            if kd == 0 and a[k] == 0:
                # U row without target power (ω_d, ω_n): U_mod = −H_oe X, the prefilter
                # and its lag cancel; D = (wn² − ω² + 2jζ wn ω)(1 + jT_le ω)
                dn = complex(wn2 - om * om, 2.0 * ze * wn * om) * complex(1.0, Tle * om)
                g = (Ke * wn2) * complex(1.0, TLe * om) * zv
                nn = g * b[k]
                r = nn - y[k] * dn
                d2 = dn.real * dn.real + dn.imag * dn.imag
                if nz[k, 0] > 0.0:
                    d2 *= _var(g / dn, nz[k, 0], nz[k, 1], nz[k, 2], nz[k, 3])
                acc += w[k] * (r.real * r.real + r.imag * r.imag) / d2
                continue
            if hk < 0:
                zf = complex(math.cos(om * tf), math.sin(om * tf))
            else:
                zf = t1f[hk & 31] * t2f[hk >> 5]
            if kd == 0:
                # U row, one real division: U_mod - U = (N - U·D)/D with
                # N = K_e wn² (1 + jT_Le ω)·e^{-jωτv}·[K_f e^{jωτf} F_t - (1 + jT_lf ω) X]
                # D = (wn² - ω² + 2jζ wn ω)(1 + jT_lf ω)(1 + jT_le ω)
                lf = complex(1.0, Tlf * om)
                doe = complex(wn2 - om * om, 2.0 * ze * wn * om) * complex(1.0, Tle * om)
                dn = doe * lf
                g = (Ke * wn2) * complex(1.0, TLe * om) * zv
                nn = g * (Kf * zf * a[k] + lf * b[k])
                r = nn - y[k] * dn
                d2 = dn.real * dn.real + dn.imag * dn.imag
                if nz[k, 0] > 0.0:
                    d2 *= _var(g / doe, nz[k, 0], nz[k, 1], nz[k, 2], nz[k, 3])
                acc += w[k] * (r.real * r.real + r.imag * r.imag) / d2
                continue
            s = complex(0.0, om)
            if eq == 1:
                heq = complex(Ke, 0.0)
            elif eq == 2:
                heq = Ke * (1.0 + TLe * s)
            else:
                heq = Ke / (1.0 + Tle * s)
            hoe = heq * (wn2 / complex(wn2 - om * om, 2.0 * ze * wn * om)) * zv
            if disp == 0:
                hop = Kf / (1.0 + Tlf * s) * zf
            elif disp == 1:
                hop = complex(Kf, 0.0)
            else:
                hop = 1.0 + 0.0j
            if kd == 1:
                e = a[k] * hop * hoe / (1.0 + a[k] * hoe) - y[k]
            elif kd == 2:
                e = a[k] / (1.0 + a[k] * hoe) - y[k]
            elif kd == 3:
                e = hop * hoe - y[k]
            else:
                e = hoe - y[k]
            acc += w[k] * (e.real * e.real + e.imag * e.imag)
        out[ib] = acc
    return out


@njit(cache=True)
def _cost1(p, slot, eq, disp, omega, kind, a, b, y, w, h, grid, nz):  # pragma: no cover - compiled
    """Cost of one parameter vector (same arithmetic as :func:`_cost`)."""
    return _cost(p.reshape(1, p.size), slot, eq, disp, omega, kind, a, b, y, w, h, grid, nz)[0]


@njit(cache=True)
def _fz(z, lo, half, slot, eq, disp, omega, kind, a, b, y, w, h, grid, nz):  # pragma: no cover
    """Cost at unbounded ``z`` (sine map ``theta = lo + half·(1 + sin z)``); other
    arguments as :func:`_cost`."""
    p = lo + half * (1.0 + np.sin(z))
    f = _cost1(p, slot, eq, disp, omega, kind, a, b, y, w, h, grid, nz)
    return f if np.isfinite(f) else np.inf


@njit(cache=True)
def _sort(sim, fsim):  # pragma: no cover - compiled
    """Stable insertion sort of the vertices by cost, in place (= a stable argsort)."""
    n1, n = sim.shape
    row = np.empty(n)
    for j in range(1, n1):
        f = fsim[j]
        if not f < fsim[j - 1]:
            continue
        row[:] = sim[j]
        i = j - 1
        while i >= 0 and f < fsim[i]:
            fsim[i + 1] = fsim[i]
            sim[i + 1] = sim[i]
            i -= 1
        fsim[i + 1] = f
        sim[i + 1] = row


def _nm_rows(sims, lo, half, scale, slot, eq, disp, omega, kind, a, b, y, w, h, grid, nz,
            xatol, fatol, maxiter):  # pragma: no cover - compiled
    """Nelder–Mead on each simplex of ``sims`` (B, n+1, n) in z, cost scaled by ``scale``.

    The same rules, expressions and order as ``hoid.nm.optimizer.nelder_mead_batch``
    (and scipy): reflection, expansion, outside/inside contraction, shrink; stable sort;
    stop when max|sim[1:]-sim[0]| <= xatol and max|f0 - f[1:]| <= fatol, or at maxiter.
    """
    B, n1, n = sims.shape
    xs = np.empty((B, n))
    fs = np.empty(B)
    nits = np.empty(B, dtype=np.int64)
    convs = np.zeros(B, dtype=np.bool_)
    nfevs = np.zeros(B, dtype=np.int64)
    for ib in prange(B):
        nfev = 0
        sim = sims[ib].copy()
        fsim = np.empty(n1)
        for j in range(n1):
            fsim[j] = scale * _fz(sim[j], lo, half, slot, eq, disp, omega, kind, a, b, y, w, h, grid, nz)
        nfev += n1
        _sort(sim, fsim)
        it = 1
        conv = False
        xbar = np.empty(n)
        while it < maxiter:
            dx = 0.0
            df = 0.0
            for j in range(1, n1):
                df = max(df, abs(fsim[0] - fsim[j]))
                for i in range(n):
                    dx = max(dx, abs(sim[j, i] - sim[0, i]))
            if dx <= xatol and df <= fatol:
                conv = True
                break
            for i in range(n):
                s = 0.0
                for j in range(n1 - 1):
                    s += sim[j, i]
                xbar[i] = s / n
            xr = 2.0 * xbar - 1.0 * sim[n1 - 1]
            fr = scale * _fz(xr, lo, half, slot, eq, disp, omega, kind, a, b, y, w, h, grid, nz)
            nfev += 1
            shrink = False
            if fr < fsim[0]:
                xe = 3.0 * xbar + (-2.0) * sim[n1 - 1]
                fe = scale * _fz(xe, lo, half, slot, eq, disp, omega, kind, a, b, y, w, h, grid, nz)
                nfev += 1
                if fe < fr:
                    sim[n1 - 1] = xe
                    fsim[n1 - 1] = fe
                else:
                    sim[n1 - 1] = xr
                    fsim[n1 - 1] = fr
            elif fr < fsim[n1 - 2]:
                sim[n1 - 1] = xr
                fsim[n1 - 1] = fr
            elif fr < fsim[n1 - 1]:
                xc = 1.5 * xbar + (-0.5) * sim[n1 - 1]
                fc = scale * _fz(xc, lo, half, slot, eq, disp, omega, kind, a, b, y, w, h, grid, nz)
                nfev += 1
                if fc <= fr:
                    sim[n1 - 1] = xc
                    fsim[n1 - 1] = fc
                else:
                    shrink = True
            else:
                xcc = 0.5 * xbar + 0.5 * sim[n1 - 1]
                fcc = scale * _fz(xcc, lo, half, slot, eq, disp, omega, kind, a, b, y, w, h, grid, nz)
                nfev += 1
                if fcc < fsim[n1 - 1]:
                    sim[n1 - 1] = xcc
                    fsim[n1 - 1] = fcc
                else:
                    shrink = True
            if shrink:
                for j in range(1, n1):
                    sim[j] = sim[0] + 0.5 * (sim[j] - sim[0])
                    fsim[j] = scale * _fz(sim[j], lo, half, slot, eq, disp, omega, kind, a, b, y, w,
                                          h, grid, nz)
                nfev += n1 - 1
            it += 1
            _sort(sim, fsim)
        xs[ib] = sim[0]
        fs[ib] = fsim.min()
        nits[ib] = it
        convs[ib] = conv
        nfevs[ib] = nfev
    return xs, fs, nits, convs, nfevs.sum()


# one source, two compilations: serial, and threaded over the starts (same results)
_nm_serial = njit(cache=True)(_nm_rows)
# (not cached: numba keys its cache by function, so a cached twin could load the serial build)
_nm_parallel = njit(parallel=True)(_nm_rows)


def nm_rows(*args, threads: int = 1):
    """Per-start Nelder–Mead fused with the row cost (see ``_nm_rows``); ``threads`` > 1
    runs the starts on that many numba threads."""
    if threads <= 1:
        return _nm_serial(*args)
    import numba

    old = numba.get_num_threads()
    numba.set_num_threads(min(int(threads), numba.config.NUMBA_NUM_THREADS))
    try:
        return _nm_parallel(*args)
    finally:
        numba.set_num_threads(old)
