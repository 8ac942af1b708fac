r"""Basic SSID of Zhang & Hoagg (2016a) on the ET structure, s-domain (Prelim. Sec. 3.2).

Structure (Prelim. Fig. 3.2, Eq. 3.4), G0 known, G1 feedforward, G2 feedback::

    G̃ = N0 (N1 D2 + N2 D1) / (D1 (N0 N2 + D0 D2))

Parameters (Eqs. 3.5–3.6): β = coefficients of N1 (n1 + 1, highest first); ϕ stacks the
non-leading coefficients of the monic D1 (d1), all of N2 (n2 + 1) and the non-leading
coefficients of the monic D2 (d2).  For each pool entry ϕ (Eqs. 3.7–3.20)::

    Ñ1 = N0 D2 Γ_{n1}ᵀ,  Ñ2 = N0 D1 N2,  D̃ = D1 (D0 D2 + N0 N2)
    Ω0 = Σ|Ñ2/D̃ − H|²,  Ω1 = 2 Re Σ (Ñ1/D̃)ᴴ (Ñ2/D̃ − H),  Ω2 = Re Σ (Ñ1/D̃)ᴴ (Ñ1/D̃)
    β = −½ Ω2⁻¹ Ω1,     J = Ω0 − ¼ Ω1ᵀ Ω2⁻¹ Ω1

The pool is Π ∩ S_ρ (Sec. 3.2.1): entries whose D̃(s + ρ) is Hurwitz, i.e. every
closed-loop pole has Re λ < ρ (ρ ≤ 0; ρ = 0 is plain asymptotic stability).  Tested by
the Routh array of each factor D1(s + ρ) and D0 D2 + N0 N2 at s + ρ (exact for real
coefficients; a zero in the first column counts as not Hurwitz).

The kernel evaluates several data sets at once (Examples 3–4 run 20 noise levels on
one pool); the data-independent Ñ1/D̃, Ñ2/D̃ and Ω2 are shared.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from hoid.errors import DataError, ParameterError, check_option

__all__ = ["ETStructure", "BasicResult", "basic_ssid", "example_structure", "example_pool",
           "zhang_hoagg_noise", "example_data", "BETA_TRUE", "PHI_TRUE"]

#: Prelim. Eq. 4.1: G0 = 4/(s+2), G1 = (2.1 s + 3)/(s + 6.5), G2 = 5.4/(s + 7.1).
BETA_TRUE = np.array([2.1, 3.0])
PHI_TRUE = np.array([6.5, 5.4, 7.1])


@dataclass(frozen=True)
class ETStructure:
    """Known G0 = N0/D0 (coefficients highest first) and the degrees of G1, G2."""

    N0: tuple[float, ...]
    D0: tuple[float, ...]
    n1: int
    d1: int
    n2: int
    d2: int

    @property
    def n_phi(self) -> int:
        return self.d1 + self.n2 + 1 + self.d2

    def split(self, phi: np.ndarray):
        """(D1, N2, D2) coefficient arrays (highest first, monic D's) of one ϕ."""
        phi = np.asarray(phi, float)
        D1 = np.concatenate([[1.0], phi[:self.d1]])
        N2 = phi[self.d1:self.d1 + self.n2 + 1]
        D2 = np.concatenate([[1.0], phi[self.d1 + self.n2 + 1:]])
        return D1, N2, D2

    def closed_loop(self, beta, phi, s):
        """G̃(s) of Eq. 3.4 (any complex s array)."""
        D1, N2, D2 = self.split(phi)
        N0, D0 = np.polyval(self.N0, s), np.polyval(self.D0, s)
        n1, d1, n2, d2 = (np.polyval(c, s) for c in (beta, D1, N2, D2))
        return N0 * (n1 * d2 + n2 * d1) / (d1 * (N0 * n2 + D0 * d2))


@dataclass(frozen=True)
class BasicResult:
    beta: np.ndarray       # (nH, n1+1)
    phi: np.ndarray        # (nH, n_phi)
    cost: np.ndarray       # (nH,)
    index: np.ndarray      # (nH,) canonical flat index into the product grid
    entries: int
    stable_entries: int


@nb.njit(cache=True, inline="always")
def _horner(c, n, sr, si):
    """Polynomial ``c`` (degree ``n``, highest first) at ``s = sr + j si``: (real, imag)."""
    vr = c[0]
    vi = 0.0
    for i in range(1, n + 1):
        vr, vi = vr * sr - vi * si + c[i], vr * si + vi * sr
    return vr, vi


@nb.njit(cache=True)
def _shift(c, n, rho, out):
    """Coefficients of p(s + rho) (highest first) by repeated synthetic division."""
    for i in range(n + 1):
        out[i] = c[i]
    for k in range(n):
        for i in range(1, n + 1 - k):
            out[i] += rho * out[i - 1]
    return out


@nb.njit(cache=True)
def _hurwitz(c, n, work):
    """Routh test: all roots of the real polynomial c (degree n) in Re s < 0."""
    if n == 0:
        return c[0] != 0.0
    lead = c[0]
    if lead == 0.0:
        return False
    for i in range(n + 1):
        if c[i] / lead <= 0.0:
            return False          # necessary condition: all coefficients of one sign
    # Routh rows stored in work (2 rows of length n//2 + 1)
    m = n // 2 + 1
    for i in range(m):
        work[0, i] = c[2 * i] / lead if 2 * i <= n else 0.0
        work[1, i] = c[2 * i + 1] / lead if 2 * i + 1 <= n else 0.0
    for r in range(n - 1):
        a0 = work[0, 0]
        b0 = work[1, 0]
        if b0 <= 0.0:
            return False
        for i in range(m - 1):
            newv = (b0 * work[0, i + 1] - a0 * work[1, i + 1]) / b0
            work[0, i] = work[1, i]
            work[1, i] = newv
        work[0, m - 1] = work[1, m - 1]
        work[1, m - 1] = 0.0
    return work[1, 0] > 0.0


@nb.njit(cache=True)
def _solve_small(A, b, a, x):
    """x = A⁻¹ b for a small SPD A (Gaussian elimination, no pivoting needed)."""
    M = A.copy()
    y = b.copy()
    for i in range(a):
        for j in range(i + 1, a):
            f = M[j, i] / M[i, i]
            for k in range(i, a):
                M[j, k] -= f * M[i, k]
            y[j] -= f * y[i]
    for i in range(a - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, a):
            s -= M[i, k] * x[k]
        x[i] = s / M[i, i]


@nb.njit(parallel=True, cache=True)
def _basic_kernel(grids, lens, n1, d1, n2, d2, N0, D0, omega, Hr, Hi, rho, nparts,
                  bestJ, bestI, nstable):
    """Scan the basic-SSID product pool (Zhang & Hoagg 2016a) in ``nparts`` parts.

    Arguments in order: ``grids`` (n_ϕ, max len) ϕ grids, zero-padded, ``lens`` their
    lengths; the degrees ``n1, d1, n2, d2`` of G1 and G2; the known ``G0`` coefficients
    ``N0, D0`` (s, highest first); data ``omega`` (rad/s) and ``Hr, Hi`` (nH, N) (one or
    more closed-loop data sets Y/R sharing the pool); the stability margin ``rho`` ≤ 0
    (all closed-loop poles Re λ < ρ); ``nparts``; outputs per part and data set
    ``bestJ`` (lowest cost), ``bestI`` (its flat pool index) and per part ``nstable``.
    """
    nphi = lens.size
    total = 1
    for i in range(nphi):
        total *= lens[i]
    nH = Hr.shape[0]
    nf = omega.size
    a = n1 + 1
    nN0 = N0.size - 1
    nD0 = D0.size - 1
    per = (total + nparts - 1) // nparts
    for p in nb.prange(nparts):
        phi = np.empty(nphi)
        D1 = np.empty(d1 + 1)
        N2 = np.empty(n2 + 1)
        D2 = np.empty(d2 + 1)
        nF = max(nD0 + d2, nN0 + n2)
        F = np.empty(nF + 1)
        sh = np.empty(max(nF, d1) + 1)
        work = np.empty((2, max(nF, d1) // 2 + 2))
        Y1r = np.empty((nf, a))
        Y1i = np.empty((nf, a))
        Y2r = np.empty(nf)
        Y2i = np.empty(nf)
        O2 = np.empty((a, a))
        O1 = np.empty(a)
        x = np.empty(a)
        cnt = 0
        lo = p * per
        hi = min(total, lo + per)
        for idx in range(lo, hi):
            t = idx
            for c in range(nphi - 1, -1, -1):
                phi[c] = grids[c, t % lens[c]]
                t //= lens[c]
            D1[0] = 1.0
            for i in range(d1):
                D1[1 + i] = phi[i]
            for i in range(n2 + 1):
                N2[i] = phi[d1 + i]
            D2[0] = 1.0
            for i in range(d2):
                D2[1 + i] = phi[d1 + n2 + 1 + i]
            # F = D0 D2 + N0 N2, aligned at the constant term
            for i in range(nF + 1):
                F[i] = 0.0
            for i in range(nD0 + 1):
                for j in range(d2 + 1):
                    F[nF - (nD0 - i) - (d2 - j)] += D0[i] * D2[j]
            for i in range(nN0 + 1):
                for j in range(n2 + 1):
                    F[nF - (nN0 - i) - (n2 - j)] += N0[i] * N2[j]
            if F[0] == 0.0:
                continue
            _shift(D1, d1, rho, sh)
            if d1 > 0 and not _hurwitz(sh, d1, work):
                continue
            _shift(F, nF, rho, sh)
            if not _hurwitz(sh, nF, work):
                continue
            cnt += 1
            for k in range(nf):
                w = omega[k]
                n0r, n0i = _horner(N0, nN0, 0.0, w)
                d0r, d0i = _horner(D0, nD0, 0.0, w)
                a1r, a1i = _horner(D1, d1, 0.0, w)
                b2r, b2i = _horner(N2, n2, 0.0, w)
                a2r, a2i = _horner(D2, d2, 0.0, w)
                # D̃ = D1 (D0 D2 + N0 N2)
                fr = d0r * a2r - d0i * a2i + n0r * b2r - n0i * b2i
                fi = d0r * a2i + d0i * a2r + n0r * b2i + n0i * b2r
                Dr = a1r * fr - a1i * fi
                Di = a1r * fi + a1i * fr
                dd = Dr * Dr + Di * Di
                # Ñ2 = N0 D1 N2
                t1r = n0r * a1r - n0i * a1i
                t1i = n0r * a1i + n0i * a1r
                m2r = t1r * b2r - t1i * b2i
                m2i = t1r * b2i + t1i * b2r
                Y2r[k] = (m2r * Dr + m2i * Di) / dd
                Y2i[k] = (m2i * Dr - m2r * Di) / dd
                # Ñ1 = N0 D2 s^{n1-c}
                qr = n0r * a2r - n0i * a2i
                qi = n0r * a2i + n0i * a2r
                pr, pi_ = 1.0, 0.0
                for c in range(a - 1, -1, -1):
                    vr = qr * pr - qi * pi_
                    vi = qr * pi_ + qi * pr
                    Y1r[k, c] = (vr * Dr + vi * Di) / dd
                    Y1i[k, c] = (vi * Dr - vr * Di) / dd
                    pr, pi_ = -pi_ * w, pr * w       # times jω
            for i in range(a):
                for j in range(a):
                    s = 0.0
                    for k in range(nf):
                        s += Y1r[k, i] * Y1r[k, j] + Y1i[k, i] * Y1i[k, j]
                    O2[i, j] = s
            for h in range(nH):
                O0 = 0.0
                for i in range(a):
                    O1[i] = 0.0
                for k in range(nf):
                    er = Y2r[k] - Hr[h, k]
                    ei = Y2i[k] - Hi[h, k]
                    O0 += er * er + ei * ei
                    for i in range(a):
                        O1[i] += 2.0 * (Y1r[k, i] * er + Y1i[k, i] * ei)
                _solve_small(O2, O1, a, x)
                J = O0
                for i in range(a):
                    J -= 0.25 * O1[i] * x[i]
                if J < bestJ[p, h] or (J == bestJ[p, h] and idx < bestI[p, h]):
                    bestJ[p, h] = J
                    bestI[p, h] = idx
        nstable[p] = cnt
    return 0


def basic_ssid(omega, H, structure: ETStructure, grids, *, rho: float = 0.0) -> BasicResult:
    """Basic SSID (Zhang & Hoagg 2016a) over the product pool of ``grids``.

    Parameters
    ----------
    omega : (N,) rad/s
    H : (N,) or (nH, N) complex closed-loop data Y/R; several data sets share one pool.
    structure : ETStructure
    grids : sequence of 1-D arrays, one per ϕ component (``structure.n_phi``)
    rho : float
        Stability margin ρ ≤ 0: keep ϕ whose closed-loop poles all have Re λ < ρ.
    """
    omega = np.ascontiguousarray(omega, float)
    H = np.atleast_2d(np.asarray(H, complex))
    if H.shape[1] != omega.size:
        raise DataError(f"H has {H.shape[1]} frequencies but omega has {omega.size}")
    if len(grids) != structure.n_phi:
        raise ParameterError(f"basic SSID needs {structure.n_phi} grids (d1 + n2 + 1 + d2), "
                             f"got {len(grids)}")
    if not (rho <= 0 and math.isfinite(rho)):
        raise ParameterError(f"stability margin rho={rho!r} must be <= 0")
    lens = np.array([len(g) for g in grids], dtype=np.int64)
    G = np.zeros((len(grids), lens.max()))
    for i, g in enumerate(grids):
        G[i, :len(g)] = g
    total = int(np.prod(lens))
    nparts = 64
    bestJ = np.full((nparts, H.shape[0]), np.inf)
    bestI = np.full((nparts, H.shape[0]), np.iinfo(np.int64).max, dtype=np.int64)
    nst = np.zeros(nparts, dtype=np.int64)
    _basic_kernel(G, lens, structure.n1, structure.d1, structure.n2, structure.d2,
                  np.asarray(structure.N0, float), np.asarray(structure.D0, float), omega,
                  np.ascontiguousarray(H.real), np.ascontiguousarray(H.imag), float(rho),
                  nparts, bestJ, bestI, nst)
    if nst.sum() == 0:
        raise ParameterError("no candidate of the pool satisfies the stability margin")
    betas, phis, costs, idxs = [], [], [], []
    for h in range(H.shape[0]):
        order = np.lexsort((bestI[:, h], bestJ[:, h]))
        idx = int(bestI[order[0], h])
        ix = np.unravel_index(idx, tuple(lens))
        phi = np.array([grids[c][i] for c, i in enumerate(ix)])
        beta = _beta_of(omega, H[h], structure, phi)
        betas.append(beta)
        phis.append(phi)
        costs.append(bestJ[order[0], h])
        idxs.append(idx)
    return BasicResult(np.array(betas), np.array(phis), np.array(costs), np.array(idxs),
                       total, int(nst.sum()))


def _beta_of(omega, H, st: ETStructure, phi):
    """β = −½ Ω2⁻¹ Ω1 (Eq. 3.19) for one ϕ, in plain numpy."""
    s = 1j * omega
    D1, N2, D2 = st.split(phi)
    N0, D0 = np.polyval(st.N0, s), np.polyval(st.D0, s)
    d1, n2, d2 = np.polyval(D1, s), np.polyval(N2, s), np.polyval(D2, s)
    Dt = d1 * (D0 * d2 + N0 * n2)
    Y1 = (N0 * d2 / Dt)[:, None] * s[:, None] ** np.arange(st.n1, -1, -1)[None, :]
    e = N0 * d1 * n2 / Dt - H
    O2 = np.real(np.conj(Y1).T @ Y1)
    O1 = 2 * np.real(np.conj(Y1).T @ e)
    return -0.5 * np.linalg.solve(O2, O1)


# ----------------------------------------------------------------------------- examples
def example_structure() -> ETStructure:
    """Prelim. Eq. 4.1 (Zhang & Hoagg 2016a examples): G0 = 4/(s + 2), first-order G1, G2."""
    return ETStructure(N0=(4.0,), D0=(1.0, 2.0), n1=1, d1=1, n2=0, d2=1)


def example_omega() -> np.ndarray:
    """N = 20 frequencies ω_k = 0.2πk rad/s (Prelim. Sec. 4.1)."""
    return 0.2 * np.pi * np.arange(1, 21)


def example_pool(j: int = 0) -> list[np.ndarray]:
    """Φ0 (Eq. 4.2: −8 + 0.1k, k = 0..160) for j = 0, else Π_j of Eq. 4.3
    (−8 + 16k/(5 + 10(j−1)), k = 0..5 + 10(j−1)), the same vector for all 3 components."""
    if j == 0:
        v = -8.0 + 0.1 * np.arange(161)
    else:
        n = 5 + 10 * (j - 1)
        v = -8.0 + 16.0 / n * np.arange(n + 1)
    return [v, v, v]


def zhang_hoagg_noise(i: int | np.ndarray, *, seed: int = 0, mode: str = "fft"):
    """Noise σ_r,i and σ_y,i of Prelim. Sec. 4.2.1 at the 20 example frequencies.

    ``mode="fft"``: DFT (numpy, unnormalised) of one Gaussian white-noise record of
    T = 10 s at f_s = 4.2 Hz (42 samples; bins 1..20 are ω_k = 0.2πk), scaled to the
    variance 4^−i.  ``mode="analytic"``: the constant magnitude √42 · 2^−i (real), the
    thesis' second option.  One realisation per seed; the noise levels differ only by
    the scale 2^−i, as in the thesis.
    """
    i = np.atleast_1d(np.asarray(i, float))
    scale = 2.0 ** (-i)[:, None]
    if mode == "fft":
        rng = np.random.default_rng(seed)
        wr = np.fft.fft(rng.standard_normal(42))[1:21]
        wy = np.fft.fft(rng.standard_normal(42))[1:21]
    elif mode == "analytic":
        wr = wy = np.full(20, np.sqrt(42.0), dtype=complex)
    else:
        check_option("noise mode", mode, ("fft", "analytic"))
    return scale * wr[None, :], scale * wy[None, :]


def example_data(i=None, *, seed: int = 0, mode: str = "fft", r: float = 0.18):
    """Frequency data H_i = G̃ + (G̃σ_r,i + σ_y,i)/r (Eqs. 4.4–4.5) and R_i (Eq. 4.6).

    ``i=None`` gives the noiseless data (1, 20).  ``r`` = 0.18 is the thesis' constant
    input spectrum (Sec. 4.2.1).  Returns (omega, H (n_i, 20), R (n_i,)).
    """
    w = example_omega()
    G = example_structure().closed_loop(BETA_TRUE, PHI_TRUE, 1j * w)
    if i is None:
        return w, G[None, :], np.zeros(1)
    sr, sy = zhang_hoagg_noise(i, seed=seed, mode=mode)
    sig = (G[None, :] * sr + sy) / r
    return w, G[None, :] + sig, np.mean(np.abs(sig / G[None, :]), axis=1)
