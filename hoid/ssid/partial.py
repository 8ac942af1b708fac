r"""Partial-frequency lower bounds of the bound-first SSID search: kernel helpers, frequency order.

Step 2' of :mod:`hoid.ssid.kernel_fused`.

With ``h_k = |H_k|`` and ``x_k = |T_k||P_k|`` (one T_lf), the entry bound of the
search is ``Ω0 − (Σ h_k x_k)²/Σ x_k² = min_α Σ_k (h_k − α x_k)²``.  Over a subset S of
the frequencies, ``Σ_S h_k² − (Σ_S h_k x_k)²/Σ_S x_k²`` is the minimum of fewer
non-negative terms: it is at most the entry bound and grows as frequencies are added,
so an entry whose bound over the first few frequencies already exceeds the threshold
at every T_lf can be skipped.  Which frequencies come first decides how early that
happens; :func:`bound_order` chooses them on a sample of the pool.
"""

from __future__ import annotations

import itertools
import math
from typing import TYPE_CHECKING

import numba as nb
import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from hoid.ssid.search import Tables

__all__ = ["FASTMATH", "HEAD", "bound_order", "checkpoints", "sample_t"]

# fastmath of these helpers and of the fused kernel: as in hoid.ssid.kernel; the bounds are
# compared with the threshold plus the screen tolerance δ, which covers any rounding of
# their sums.
# The flags leave out "nnan"/"ninf": a bound may be infinite (|R_k| = 1) and must compare
# as such.  error_model="numpy": a division by zero gives inf or nan instead of raising
# (no test in the loops, which lets them vectorise); an infinite or nan bound never
# compares below the threshold, so such an entry is kept, never skipped.
FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}

#: frequencies in the first partial bound: the fused kernel bounds all τ_v of a combo over
#: these together, in one loop (:mod:`hoid.ssid.kernel_fused`, step 2')
HEAD = 4


@nb.njit(cache=True, fastmath=FASTMATH, nogil=True, error_model="numpy", inline="always")
def _loop_response(kind, g, tl_i, w0, z0, omega, cer, cei, Rr, Ri, ra):
    """R_k = H_ce(jω_k)·H_eq(jω_k)·H_nms(jω_k) (the loop without e^{−jω_kτ_v}) and |R_k|,
    for ``g`` = K_e·ω_nms² and lead/lag ``tl_i``."""
    for k in range(omega.size):
        w = omega[k]
        dr = w0 * w0 - w * w          # 1/H_nms = (w0² − w²) + j 2ζ w0 w
        di = 2.0 * z0 * w0 * w
        if kind == 2:                 # K_e ω²(1 + j T_L ω)
            nr, ni = g, g * tl_i * w
        elif kind == 0:               # K_e ω² / (1 + j T_le ω)
            den = 1.0 + (tl_i * w) ** 2
            nr, ni = g / den, -g * tl_i * w / den
        else:
            nr, ni = g, 0.0
        xr = cer[k] * nr - cei[k] * ni
        xi = cer[k] * ni + cei[k] * nr
        dd = dr * dr + di * di
        Rr[k] = (xr * dr + xi * di) / dd
        Ri[k] = (xi * dr - xr * di) / dd
        ra[k] = math.sqrt(Rr[k] * Rr[k] + Ri[k] * Ri[k])


@nb.njit(cache=True, fastmath=FASTMATH, nogil=True, error_model="numpy", inline="always")
def _t_rows(k0, k1, Rr, Ri, ra, habs, erT, eiT, At, Bt):
    """``At[k, j] = |H_k||T_k|``, ``Bt[k, j] = |T_k|²`` for frequencies ``k0 <= k < k1``
    and every τ_v (index j), ``|T_k| = |R_k|/|1 + R_k e^{−jω_kτ_v}|``."""
    for k in range(k0, k1):
        rr = Rr[k]
        ri = Ri[k]
        rk = ra[k]
        hk = habs[k]
        for j in range(erT.shape[1]):   # contiguous over τ_v: vectorised
            Lr = rr * erT[k, j] - ri * eiT[k, j]
            Li = rr * eiT[k, j] + ri * erT[k, j]
            sr = 1.0 + Lr
            tt = rk / math.sqrt(sr * sr + Li * Li)
            At[k, j] = hk * tt
            Bt[k, j] = tt * tt


@nb.njit(cache=True, fastmath=FASTMATH, nogil=True, error_model="numpy", inline="always")
def _partial_sums(s1, s2, pabsT, qT, At, Bt, j, k0, k1, need):
    """``s1 += Σ_k At[k, j]·|P_k|``, ``s2 += Σ_k Bt[k, j]·|P_k|²`` (all T_lf) over
    ``k0 <= k < k1``, up to 4 frequencies per pass over T_lf (so the sums stay in
    registers between them); returns how many T_lf fail ``s1² >= need·s2``."""
    n = s1.size
    k = k0
    nfail = 0
    while k < k1:
        m = min(4, k1 - k)
        nfail = 0
        if m == 4:
            a0 = At[k, j]
            a1 = At[k + 1, j]
            a2 = At[k + 2, j]
            a3 = At[k + 3, j]
            b0 = Bt[k, j]
            b1 = Bt[k + 1, j]
            b2 = Bt[k + 2, j]
            b3 = Bt[k + 3, j]
            for i in range(n):
                v1 = s1[i] + a0 * pabsT[k, i] + a1 * pabsT[k + 1, i] + a2 * pabsT[k + 2, i] \
                    + a3 * pabsT[k + 3, i]
                v2 = s2[i] + b0 * qT[k, i] + b1 * qT[k + 1, i] + b2 * qT[k + 2, i] \
                    + b3 * qT[k + 3, i]
                s1[i] = v1
                s2[i] = v2
                nfail += v1 * v1 < need * v2
        elif m == 3:
            a0 = At[k, j]
            a1 = At[k + 1, j]
            a2 = At[k + 2, j]
            b0 = Bt[k, j]
            b1 = Bt[k + 1, j]
            b2 = Bt[k + 2, j]
            for i in range(n):
                v1 = s1[i] + a0 * pabsT[k, i] + a1 * pabsT[k + 1, i] + a2 * pabsT[k + 2, i]
                v2 = s2[i] + b0 * qT[k, i] + b1 * qT[k + 1, i] + b2 * qT[k + 2, i]
                s1[i] = v1
                s2[i] = v2
                nfail += v1 * v1 < need * v2
        elif m == 2:
            a0 = At[k, j]
            a1 = At[k + 1, j]
            b0 = Bt[k, j]
            b1 = Bt[k + 1, j]
            for i in range(n):
                v1 = s1[i] + a0 * pabsT[k, i] + a1 * pabsT[k + 1, i]
                v2 = s2[i] + b0 * qT[k, i] + b1 * qT[k + 1, i]
                s1[i] = v1
                s2[i] = v2
                nfail += v1 * v1 < need * v2
        else:
            a0 = At[k, j]
            b0 = Bt[k, j]
            for i in range(n):
                v1 = s1[i] + a0 * pabsT[k, i]
                v2 = s2[i] + b0 * qT[k, i]
                s1[i] = v1
                s2[i] = v2
                nfail += v1 * v1 < need * v2
        k += m
    return nfail


def _sample_t_impl(kind, ke, tl, tv, wn, zt, omega, cer, cei, habs, erT, eiT, idx, At, Bt):
    """|H_k||T_k| and |T_k|² (rows of ``At``, ``Bt``, (n, nf)) of the feedback entries
    ``idx`` (n, 5) = (K_e, T_L, τ_v, ω_nms, ζ_nms) grid indices (for the frequency order)."""
    nf = omega.size
    Rr = np.empty(nf)
    Ri = np.empty(nf)
    ra = np.empty(nf)
    a1 = np.empty((nf, erT.shape[1]))
    b1 = np.empty((nf, erT.shape[1]))
    for e in range(idx.shape[0]):
        w0 = wn[idx[e, 3]]
        _loop_response(kind, ke[idx[e, 0]] * w0 * w0, tl[idx[e, 1]], w0, zt[idx[e, 4]], omega,
                       cer, cei, Rr, Ri, ra)
        _t_rows(0, nf, Rr, Ri, ra, habs, erT, eiT, a1, b1)
        for k in range(nf):
            At[e, k] = a1[k, idx[e, 2]]
            Bt[e, k] = b1[k, idx[e, 2]]
    return 0


_sample_t = nb.njit(cache=True, fastmath=FASTMATH, nogil=True, error_model="numpy")(_sample_t_impl)


def sample_t(tables: "Tables", idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(|H||T|, |T|²)`` per frequency of the tables, (n, nf) each, of the feedback
    entries ``idx`` (n, 5): grid indices of K_e, T_L, τ_v, ω_nms, ζ_nms."""
    t = tables
    n = idx.shape[0]
    At = np.empty((n, t.omega.size))
    Bt = np.empty((n, t.omega.size))
    _sample_t(t.kind, t.ke, t.tl, t.tv, t.wn, t.zt, t.omega, t.cer, t.cei, t.habs, t.erT, t.eiT,
              np.ascontiguousarray(idx, dtype=np.int64), At, Bt)
    return At, Bt


def checkpoints(nf: int) -> np.ndarray:
    """Frequency counts after which the partial bound is tested: HEAD, HEAD + 1, ...,
    HEAD + 3 and N_f (on paper2 DI data, of the entries the entry bound skips, 85–99 % are
    skipped after 4 of the 10 frequencies and 94–100 % after 5; more or fewer check
    points measured no faster)."""
    return np.array(sorted({min(nf, HEAD + i) for i in range(4)} | {nf}), dtype=np.int64)


#: entries sampled by :func:`bound_order`, and the share of them whose entry bound the
#: threshold it optimises for lets pass (on paper2 DI data at NR 0–0.75 the 2 % and 5 %
#: quantiles and thresholds near the search's final one gave the same first frequencies,
#: or sets that skip as many entries)
ORDER_SAMPLE = 3000
ORDER_QUANTILE = 0.02


def bound_order(tables: "Tables", *, n: int = ORDER_SAMPLE, seed: int = 0) -> np.ndarray:
    """Frequency order for the partial bounds of the "bound-first" search, as indices
    into the frequencies of ``tables`` (:class:`hoid.ssid.search.Tables`).

    On a seeded random sample of feedback entries of the pool, the threshold is the
    :data:`ORDER_QUANTILE` quantile of their entry bounds; the first :data:`HEAD`
    frequencies are the subset whose partial bound skips most of the sample at that
    threshold (all subsets for N_f <= 11, else the best pair extended greedily), the next
    three are added greedily, the rest keep their order.  Only the speed depends on it.
    """
    t = tables
    nf = t.omega.size
    if nf <= HEAD:
        return np.arange(nf)
    rng = np.random.default_rng(seed)
    idx = np.stack([rng.integers(0, g.size, n) for g in (t.ke, t.tl, t.tv, t.wn, t.zt)], axis=1)
    a, b = sample_t(t, idx)
    h2 = t.habs ** 2

    def bound(S):
        S = list(S)
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            s1, s2 = a[:, S] @ t.pabsT[S], b[:, S] @ t.qT[S]
            return h2[S].sum() - s1 * s1 / s2          # (n, n_lf); nan where undefined

    full = bound(range(nf))
    lb = np.where(np.isnan(full), np.inf, full).min(axis=1)
    lb = lb[np.isfinite(lb)]
    if lb.size == 0:
        return np.arange(nf)
    thr = float(np.quantile(lb, ORDER_QUANTILE))

    def skipped(S):
        with np.errstate(invalid="ignore"):
            return int(np.sum(np.all(bound(S) > thr, axis=1)))

    if math.comb(nf, HEAD) <= 330:
        order = list(max(itertools.combinations(range(nf), HEAD), key=skipped))
    else:
        order = list(max(itertools.combinations(range(nf), 2), key=skipped))
    while len(order) < min(nf, HEAD + 3):
        order.append(max((k for k in range(nf) if k not in order), key=lambda k: skipped(order + [k])))
    return np.array(order + [k for k in range(nf) if k not in order], dtype=np.int64)
