r"""Bound-first SSID kernel: exact lower bounds before stability and before the costs.

Same closed form and same screened values as :mod:`hoid.ssid.kernel` (per entry
``Q(ψ) = Ω0 − (Re c(ψ))²/Ω2``), but the work is ordered so that little of the pool is
touched at all (see docs/ssid.md, "Bound-first search"):

1. **Group bound** (per rational combo K_e, T_L, ω_nms, ζ_nms and group of
   :data:`TV_GROUP` consecutive τ_v).  τ_v only rotates the loop,
   ``L_k = R_k·e^{−jω_kτ_v}``: over a group the phase of ``L_k`` sweeps a known arc, so
   ``|1 + L_k|² = 1 + r_k² + 2 r_k cos φ`` lies between the extremes of cos on that arc
   and ``t⁻_k ≤ |T_k| = r_k/|1 + L_k| ≤ t⁺_k`` for every τ_v of the group.  With
   ``a_k = |H_k||P_k|``, ``b_k = |P_k|²``

       Q ≥ Ω0 − (Σ a_k |T_k|)² / Σ b_k |T_k|²  ≥  Ω0 − (Σ a_k t⁺_k)² / Σ b_k (t⁻_k)²,

   minimised over T_lf.  A group whose bound exceeds the current threshold is skipped
   without a stability test.
2. **Entry bound** per τ_v: the same with the exact ``|T_k|`` (triangle inequality on
   Re c, the bound of :mod:`hoid.ssid.kernel`), computed for all T_lf at once with
   T_lf innermost (contiguous, vectorised).

2'. **Partial bounds** (``partial=True``, the default search; replaces steps 1–2).  With
   ``h_k = |H_k|`` and ``x_k = |T_k||P_k|``, the entry bound is
   ``Ω0 − (Σ h_k x_k)²/Σ x_k² = min_α Σ_k (h_k − α x_k)²``; over a subset S of the
   frequencies the same expression, ``Σ_S h_k² − (Σ_S h_k x_k)²/Σ_S x_k²``, is the
   minimum of fewer non-negative terms: it is at most the entry bound, and grows as
   frequencies are added (:mod:`hoid.ssid.partial`).  The tables hold the frequencies in an order chosen on a sample
   of the pool (:func:`hoid.ssid.partial.bound_order`); the partial bound over the first
   :data:`HEAD` of them is tested for all τ_v of a combo at once (contiguous loops over
   τ_v), and the survivors' after each further frequency up to HEAD + 3, then over all
   N_f, which is the entry bound of step 2.  An entry whose partial bound exceeds the
   threshold at every T_lf is skipped.
3. **Stability** (Nyquist count of :mod:`hoid.ssid.stability`) only for the entries
   left; the crossovers of a combo are computed once, when the first τ_v survives (with
   a stability cache, once per process for all τ_v of the combo: stability depends on
   the feedback parameters and the plant only, so later searches of the same pool read
   it).
4. The screened costs of the survivors, coarse to fine in ψ: Re c at every third τ_f
   (and the last), 4 entries per pass; between nodes ``|c(ψ) − c(ψ_i)| ≤
   Σ_k |g_k|·2 sin(ω_k d/2)`` (``g_k = conj(H_k) T_k P_k``, d the largest distance of
   a τ_f from its nearest node), and ``|Re c(ψ)| ≤ max(|Re c(ψ_i)|, |Re c(ψ_{i+1})|) +
   Σ_k |g_k|·min(h²ω_k²/8, 2)`` (error of the linear interpolant of each cosine, h the
   node spacing); with the smaller of the two, only the intervals between nodes whose end values
   plus that change can exceed both the node maximum and the threshold's level are
   evaluated at their inner τ_f; the exact maximum over τ_f is known whenever the
   pair can enter the top-K.

Every skipped entry has an exact lower bound above the threshold (the K-th best
screened cost plus the screen tolerance δ), so the top-K list — and the argmin after
the float64 refinement — is that of the full scan.  A partial bound is formed from the
same |T_k| as the entry bound, by the same three sums of non-negative terms over fewer
frequencies, and is compared with the same threshold, so its rounding error bound (a
relative (m + 3)·ε on each sum of m terms, in any order) is below the entry bound's,
which the screen tolerance covers; the order of the frequencies changes no bound by
more than that rounding.  Entries bounded away are never
stability-tested, so the kernel counts the stable entries among those tested only.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from hoid.ssid.kernel import merge_topk
from hoid.ssid.partial import FASTMATH as _FM
from hoid.ssid.partial import HEAD, _loop_response, _partial_sums, _t_rows
from hoid.ssid.stability import crossovers, stable_given_crossovers

__all__ = ["fused_chunk", "TV_GROUP", "CACHED"]

#: τ_v values per group of the group bound (step 1)
TV_GROUP = 6


#: flag bit of a filled stability-cache word (bits 0 .. n(τ_v) − 1: stable at τ_v)
CACHED = np.int64(1) << 62


@nb.njit(cache=True, fastmath=True, nogil=True)
def _gemm4_cols(W, MM, acc, j0, j1):
    """acc[e, j0:j1] = W[e, :] @ MM[:, j0:j1] for 4 entries (one T_lf block of columns)."""
    nw = MM.shape[0]
    for j in range(j0, j1):
        acc[0, j] = 0.0
        acc[1, j] = 0.0
        acc[2, j] = 0.0
        acc[3, j] = 0.0
    for i in range(nw):
        u0 = W[0, i]
        u1 = W[1, i]
        u2 = W[2, i]
        u3 = W[3, i]
        for j in range(j0, j1):
            x = MM[i, j]
            acc[0, j] += u0 * x
            acc[1, j] += u1 * x
            acc[2, j] += u2 * x
            acc[3, j] += u3 * x


def _fused_impl(c0, c1, kind, r, K_plant, ke, tl, tv, wn, zt, margin, omega, hr, hi, cer, cei,
                er, ei, MMt, MMc, nodes, sk, sk2, qT, pabsT, habs, n_lf, n_psi, omega0, alpha_pos, thr0, delta,
                topq, topi, nstable, ntested, nskip_group, nfine, nparts, partial, erT, eiT, h2c, segs,
                scache):
    """Scan rational combos ``[c0, c1)`` in ``nparts`` parts; per part a top-K.

    Argument order (all arrays C-contiguous): combo range ``c0, c1``; plant ``kind``
    code, order ``r``, gain ``K_plant``; grids ``ke, tl, tv, wn, zt``; phase ``margin``
    (rad); data ``omega`` (rad/s), ``hr, hi`` (H), ``cer, cei`` (plant response);
    τ_v rotations ``er, ei`` (n_tv, nf); ψ table transposed ``MMt`` (n_lf·n_psi, 2nf),
    its columns at the coarse ψ nodes ``MMc`` (2nf, n_lf·n_c), the node indices
    ``nodes`` (n_c,) into the τ_f grid; ``sk`` = 2 sin(ω_k d/2) and
    ``sk2`` = min(h²ω_k²/8, 2) (h: longest node interval, s)
    (d: largest distance of a ψ from its nearest node, s); ``qT`` =
    |P|² and ``pabsT`` = |P| as (nf, n_lf); ``habs`` = |H|; sizes ``n_lf, n_psi``;
    ``omega0`` = Σ|H|²; ``alpha_pos``; threshold ``thr0`` and tolerance ``delta``;
    outputs ``topq, topi`` (nparts, K), ``nstable, ntested, nskip_group, nfine`` (nparts,);
    ``partial``: bound with the partial sums of step 2' instead of steps 1–2, with the
    τ_v rotations ``erT, eiT`` as (nf, n_tv), ``h2c`` the cumulative sums of |H_k|² and
    ``segs`` the frequency counts after which a partial bound is tested (increasing,
    the last = nf); ``nskip_group`` then counts the feedback entries that a partial
    bound skipped.  ``scache``: the stability of every τ_v of combo c as the bits of
    ``scache[c]`` (bit :data:`CACHED` set once they are known; filled here), or an empty
    array for no cache.
    """
    n_tl, n_wn, n_zt = tl.size, wn.size, zt.size
    n_tv = tv.size
    nf = omega.size
    nw = 2 * nf
    n_c = MMc.shape[1] // n_lf
    use_coarse = n_c < n_psi
    K = topq.shape[1]
    total = c1 - c0
    per = (total + nparts - 1) // nparts
    dt = MMc.dtype
    for p in nb.prange(nparts):
        W = np.empty((4, nw), dtype=dt)
        t2 = np.empty((4, nf))
        Rr = np.empty(nf)
        Ri = np.empty(nf)
        ra = np.empty(nf)
        tk = np.empty(nf)
        tlo = np.empty(nf)
        s1 = np.empty(n_lf)
        s2 = np.empty(n_lf)
        At = np.empty((nf, n_tv))
        Bt = np.empty((nf, n_tv))
        nfl = np.empty(n_tv, dtype=np.int64)
        itvs = np.empty(n_tv + 4, dtype=np.int64)
        lfok = np.zeros((n_tv, n_lf), dtype=np.bool_)
        accc = np.empty((4, MMc.shape[1]), dtype=dt)
        wc = np.empty(8)
        phc = np.empty(8)
        sc = np.empty(8)
        a = c0 + p * per
        b = min(c1, a + per)
        cnt = 0
        tested = 0
        skipc = 0
        fine_n = 0
        for c in range(a, b):
            izt = c % n_zt
            t = c // n_zt
            iwn = t % n_wn
            t = t // n_wn
            itl = t % n_tl
            ike = t // n_tl
            if not zt[izt] > 0.0:          # undamped neuromuscular system: never stable
                continue
            w0 = wn[iwn]
            z0 = zt[izt]
            _loop_response(kind, ke[ike] * w0 * w0, tl[itl], w0, z0, omega, cer, cei, Rr, Ri, ra)
            thr = min(thr0, topq[p, K - 1]) + delta
            need = omega0 - thr
            ns = 0
            if partial:
                # 2'. partial bounds.  For a frequency subset S (the first m of the table's
                #     order), Ω0_S − (Σ_S a_k|T_k|)²/Σ_S b_k|T_k|² = min_α Σ_S |h_k − α x_k|²
                #     (h_k = |H_k|, x_k = |T_k||P_k|) only grows as frequencies are added
                #     and ends at the entry bound, so it bounds Q from below too: an entry
                #     whose partial bound exceeds the threshold at every T_lf is skipped
                #     after m of the N_f frequencies.  First the HEAD frequencies for all
                #     τ_v at once (long contiguous loops), then the survivors one by one.
                m0 = segs[0]
                _t_rows(0, m0, Rr, Ri, ra, habs, erT, eiT, At, Bt)
                need0 = h2c[m0 - 1] - thr
                head = m0 == HEAD and m0 < nf and need0 > 0.0
                nleft = n_tv
                if head:
                    for j in range(n_tv):
                        nfl[j] = 0
                    for ilf in range(n_lf):
                        p0 = pabsT[0, ilf]
                        p1 = pabsT[1, ilf]
                        p2 = pabsT[2, ilf]
                        p3 = pabsT[3, ilf]
                        q0 = qT[0, ilf]
                        q1 = qT[1, ilf]
                        q2 = qT[2, ilf]
                        q3 = qT[3, ilf]
                        for j in range(n_tv):
                            v1 = p0 * At[0, j] + p1 * At[1, j] + p2 * At[2, j] + p3 * At[3, j]
                            v2 = q0 * Bt[0, j] + q1 * Bt[1, j] + q2 * Bt[2, j] + q3 * Bt[3, j]
                            nfl[j] += v1 * v1 < need0 * v2
                    nleft = 0
                    for j in range(n_tv):
                        nleft += nfl[j] < n_lf
                    skipc += n_tv - nleft
                if nleft == 0:
                    continue
                _t_rows(m0, nf, Rr, Ri, ra, habs, erT, eiT, At, Bt)
                for itv in range(n_tv):
                    if head and nfl[itv] == n_lf:
                        continue
                    for ilf in range(n_lf):
                        s1[ilf] = 0.0
                        s2[ilf] = 0.0
                    k0 = 0
                    nfail = 0
                    for sg in range(segs.size):
                        k1 = segs[sg]
                        last = sg == segs.size - 1
                        need_p = need if last else h2c[k1 - 1] - thr
                        nfail = _partial_sums(s1, s2, pabsT, qT, At, Bt, itv, k0, k1, need_p)
                        k0 = k1
                        if not last and need_p > 0.0 and nfail == n_lf:
                            break
                    if k0 < nf:             # skipped by a partial bound
                        skipc += 1
                        continue
                    if nfail < n_lf:        # the entry bound passes at some T_lf
                        for ilf in range(n_lf):
                            lfok[itv, ilf] = not s1[ilf] * s1[ilf] < need * s2[ilf]
                        itvs[ns] = itv
                        ns += 1
            for g0 in range(0, 0 if partial else n_tv, TV_GROUP):
                g1 = min(n_tv, g0 + TV_GROUP)
                # 1. group bound over τ_v in [tv[g0], tv[g1-1]]: the phase of L_k sweeps an
                #    arc; cos over that arc gives the extremes of |1 + L_k|² = 1 + r² + 2 r cos
                if g1 - g0 > 1:
                    for ilf in range(n_lf):
                        s1[ilf] = 0.0
                        s2[ilf] = 0.0
                    for k in range(nf):
                        rk = ra[k]
                        if rk == 0.0:
                            continue
                        La = Rr[k] * er[g0, k] - Ri[k] * ei[g0, k]        # smallest τ_v:
                        Ia = Rr[k] * ei[g0, k] + Ri[k] * er[g0, k]        # largest phase
                        Lb = Rr[k] * er[g1 - 1, k] - Ri[k] * ei[g1 - 1, k]
                        Ib = Rr[k] * ei[g1 - 1, k] + Ri[k] * er[g1 - 1, k]
                        if omega[k] * (tv[g1 - 1] - tv[g0]) < math.pi:
                            # a short arc, swept counter-clockwise from b to a, crosses the
                            # positive real axis upwards and the negative one downwards
                            cmax = rk if (Ib <= 0.0 and Ia >= 0.0) else max(La, Lb)
                            cmin = -rk if (Ib >= 0.0 and Ia <= 0.0) else min(La, Lb)
                        else:
                            cmax = rk
                            cmin = -rk
                        base = 1.0 + rk * rk
                        dlo = base + 2.0 * cmin
                        thi = rk / math.sqrt(dlo) if dlo > 0.0 else np.inf
                        tlo_k = rk / math.sqrt(base + 2.0 * cmax)
                        ah = habs[k] * thi
                        bl = tlo_k * tlo_k
                        for ilf in range(n_lf):
                            s1[ilf] += ah * pabsT[k, ilf]
                            s2[ilf] += bl * qT[k, ilf]
                    keep = False
                    for ilf in range(n_lf):
                        if not s1[ilf] * s1[ilf] < need * s2[ilf]:
                            keep = True
                            break
                    if not keep:
                        skipc += g1 - g0
                        continue
                # 2. entry bound per τ_v
                for itv in range(g0, g1):
                    for ilf in range(n_lf):
                        s1[ilf] = 0.0
                        s2[ilf] = 0.0
                    for k in range(nf):
                        Lr = Rr[k] * er[itv, k] - Ri[k] * ei[itv, k]
                        Li = Rr[k] * ei[itv, k] + Ri[k] * er[itv, k]
                        sr = 1.0 + Lr
                        tt = ra[k] / math.sqrt(sr * sr + Li * Li)       # |T_k|
                        ah = habs[k] * tt
                        bl = tt * tt
                        for ilf in range(n_lf):
                            s1[ilf] += ah * pabsT[k, ilf]
                            s2[ilf] += bl * qT[k, ilf]
                    ok = False
                    for ilf in range(n_lf):
                        f = not s1[ilf] * s1[ilf] < need * s2[ilf]
                        lfok[itv, ilf] = f
                        ok = ok or f
                    if ok:
                        itvs[ns] = itv
                        ns += 1
            if ns == 0:
                continue
            # 3. stability of the survivors only
            tested += ns
            nk = 0
            if scache.size:
                # stability depends on the feedback parameters only: known from an
                # earlier search of the same pool and plant, or found now for all τ_v
                word = scache[c]
                if word == 0:
                    n_x = crossovers(kind, r, K_plant, ke[ike], tl[itl], w0, z0, wc, phc, sc)
                    word = CACHED
                    for itv in range(n_tv):
                        if stable_given_crossovers(n_x, wc, phc, sc, tv[itv], margin):
                            word |= np.int64(1) << itv
                    scache[c] = word
                for e in range(ns):
                    itv = itvs[e]
                    if (word >> itv) & 1:
                        itvs[nk] = itv
                        nk += 1
            else:
                n_x = crossovers(kind, r, K_plant, ke[ike], tl[itl], w0, z0, wc, phc, sc)
                for e in range(ns):
                    itv = itvs[e]
                    if stable_given_crossovers(n_x, wc, phc, sc, tv[itv], margin):
                        itvs[nk] = itv
                        nk += 1
            ns = nk
            cnt += ns
            # 4. screened costs of the survivors, 4 entries per pass: first Re c at the
            #    coarse ψ nodes, then all ψ only where the node values plus the largest
            #    change between nodes (D) can still beat the threshold
            for blk in range(0, ns, 4):
                nb_ = min(4, ns - blk)
                for e in range(4):
                    itv = itvs[blk + min(e, nb_ - 1)]
                    for k in range(nf):
                        Lr = Rr[k] * er[itv, k] - Ri[k] * ei[itv, k]
                        Li = Rr[k] * ei[itv, k] + Ri[k] * er[itv, k]
                        sr = 1.0 + Lr
                        ss = sr * sr + Li * Li
                        Tr = (Lr * sr + Li * Li) / ss
                        Ti = (Li * sr - Lr * Li) / ss
                        t2[e, k] = Tr * Tr + Ti * Ti
                        W[e, k] = hr[k] * Tr + hi[k] * Ti
                        W[e, nf + k] = hi[k] * Tr - hr[k] * Ti
                if use_coarse:
                    # Re c at the nodes, only for the T_lf some entry of the block needs
                    for ilf in range(n_lf):
                        u = False
                        for e in range(nb_):
                            u = u or lfok[itvs[blk + e], ilf]
                        if u:
                            _gemm4_cols(W, MMc, accc, ilf * n_c, (ilf + 1) * n_c)
                for e in range(nb_):
                    itv = itvs[blk + e]
                    fb = (((ike * n_tl + itl) * n_tv + itv) * n_wn + iwn) * n_zt + izt
                    if use_coarse:
                        for k in range(nf):
                            tk[k] = math.sqrt(t2[e, k]) * habs[k]
                    for ilf in range(n_lf):
                        if not lfok[itv, ilf]:      # its entry bound already fails
                            continue
                        om2 = 0.0
                        for k in range(nf):
                            om2 += t2[e, k] * qT[k, ilf]
                        thr = min(thr0, topq[p, K - 1]) + delta
                        need_l = (omega0 - thr) * om2
                        base = ilf * n_psi
                        if use_coarse:
                            d1 = 0.0
                            d2 = 0.0
                            for k in range(nf):
                                gk = tk[k] * pabsT[k, ilf]
                                d1 += gk * sk[k]
                                d2 += gk * sk2[k]
                            dmax = min(d1, d2)
                            cb = ilf * n_c
                            m = 0.0
                            for j in range(n_c):
                                v = accc[e, cb + j]
                                if alpha_pos:
                                    v = max(v, 0.0)
                                m = max(m, v * v)
                            # intervals between nodes whose bound can raise the maximum
                            # above both the node maximum and the threshold's level
                            for j in range(n_c - 1):
                                va = accc[e, cb + j]
                                vb = accc[e, cb + j + 1]
                                if alpha_pos:
                                    va = max(va, 0.0)
                                    vb = max(vb, 0.0)
                                ub = max(abs(va), abs(vb)) + dmax
                                ub2 = ub * ub
                                if ub2 < need_l or ub2 <= m:
                                    continue
                                fine_n += 1
                                for jj in range(nodes[j] + 1, nodes[j + 1]):
                                    row = MMt[base + jj]
                                    v = 0.0
                                    for i in range(nw):
                                        v += W[e, i] * row[i]
                                    if alpha_pos:
                                        v = max(v, 0.0)
                                    m = max(m, v * v)
                        else:
                            m = 0.0
                            for jj in range(n_psi):
                                row = MMt[base + jj]
                                v = 0.0
                                for i in range(nw):
                                    v += W[e, i] * row[i]
                                if alpha_pos:
                                    v = max(v, 0.0)
                                m = max(m, v * v)
                        if alpha_pos and not m > 0.0:
                            continue
                        Q = omega0 - m / om2
                        idx = fb * n_lf + ilf
                        if Q < topq[p, K - 1] or (Q == topq[p, K - 1] and idx < topi[p, K - 1]):
                            pos = K - 1
                            while pos > 0 and (topq[p, pos - 1] > Q or (
                                    topq[p, pos - 1] == Q and topi[p, pos - 1] > idx)):
                                topq[p, pos] = topq[p, pos - 1]
                                topi[p, pos] = topi[p, pos - 1]
                                pos -= 1
                            topq[p, pos] = Q
                            topi[p, pos] = idx
        nstable[p] = cnt
        ntested[p] = tested
        nskip_group[p] = skipc
        nfine[p] = fine_n
    return 0


_fused_par = nb.njit(parallel=True, cache=True, fastmath=_FM, error_model="numpy")(_fused_impl)
_fused_ser = nb.njit(cache=True, fastmath=_FM, nogil=True, error_model="numpy")(_fused_impl)


_NO_CACHE = np.zeros(0, dtype=np.int64)


def fused_chunk(c0: int, c1: int, tables, k: int, *, parallel: bool = True,
                threshold: float = np.inf, delta: float = 0.0, partial: bool = True,
                stability_cache: np.ndarray | None = None):
    """Top-``k`` (Q, canonical entry index) of combos ``c0..c1`` with bound-first pruning.

    ``partial``: bound with the partial sums (step 2') instead of the τ_v-group and entry
    bounds (steps 1–2).  Returns ``(q, idx, stable, tested, skipped, fine)``: the stable
    entries among those stability-tested, the feedback entries tested, the feedback
    entries skipped before the entry bound (by a partial bound, or by the group bound),
    and the (entry, T_lf) pairs evaluated at every τ_f.  ``stability_cache``: int64
    (n_combos,) of the pool and plant, zeros where unknown (see ``scache`` of
    :func:`_fused_impl`); it is filled in place.
    """
    t = tables
    nparts = max(1, min(c1 - c0, 4 * nb.get_num_threads())) if parallel else 1
    topq = np.full((nparts, k), np.inf)
    topi = np.full((nparts, k), np.iinfo(np.int64).max, dtype=np.int64)
    nst = np.zeros(nparts, dtype=np.int64)
    nte = np.zeros(nparts, dtype=np.int64)
    nsk = np.zeros(nparts, dtype=np.int64)
    nfi = np.zeros(nparts, dtype=np.int64)
    fn = _fused_par if parallel else _fused_ser
    fn(c0, c1, t.kind, t.r, t.K, t.ke, t.tl, t.tv, t.wn, t.zt, t.margin, t.omega, t.hr, t.hi,
       t.cer, t.cei, t.er, t.ei, t.MMt, t.MMc, t.nodes, t.sk, t.sk2, t.qT, t.pabsT, t.habs, t.n_lf, t.n_psi, t.omega0,
       t.alpha_pos, float(threshold), float(delta), topq, topi, nst, nte, nsk, nfi, nparts,
       bool(partial), t.erT, t.eiT, t.h2c, t.segs,
       _NO_CACHE if stability_cache is None else stability_cache)
    q, i = merge_topk(topq.ravel(), topi.ravel(), k)
    return q, i, int(nst.sum()), int(nte.sum()), int(nsk.sum()), int(nfi.sum())
