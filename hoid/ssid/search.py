"""Driver of the preview-model SSID search: tables, streamed chunks, exact refinement.

The pool is walked in chunks of "rational combos" (K_e, T_L, ω_nms, ζ_nms — everything
that fixes |L| and hence the gain crossovers); τ_v is looped inside a combo and T_lf, τ_f
inside the cost kernel.  Per chunk: (1) the stability mask (combos × τ_v), (2) the fused
cost kernel keeping a top-K of (Q, entry).  Peak memory is one mask of
``chunk × n(τ_v)`` booleans plus the K-lists, independent of the pool size.

Exactness: the screen (float32 or float64) has an error bounded by
``δ/2 = 2(2N_f + 4)·ε·Ω0`` (Cauchy–Schwarz bounds |Re c|² / Ω2 ≤ Ω0).  Every screened
candidate within δ of the best screened value is re-evaluated with the float64
reference (:func:`hoid.ssid.reference.entry_costs`), and the answer is the minimum of
those, ties to the lowest canonical (entry, ψ) index — the same rule as the brute-force
reference.  If more than K candidates fall within δ the search is repeated with a
larger K.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any

import numba as nb
import numpy as np

from hoid.errors import DataError, ParameterError, check_option
from hoid.ssid.kernel import cost_chunk, merge_topk, stability_chunk
from hoid.ssid.kernel_fused import fused_chunk
from hoid.ssid.partial import HEAD, bound_order, checkpoints
from hoid.ssid.pool import CandidatePool
from hoid.ssid.reference import entry_costs
from hoid.ssid.stability import KIND_CODE, plant_order

__all__ = ["ALGORITHMS", "Tables", "SearchOutcome", "build_tables", "search_pool", "refine", "combo_count"]

#: "bound-first": :mod:`hoid.ssid.kernel_fused` with partial-frequency bounds before
#: stability (frequencies in :func:`bound_order`, threshold seeded by a sub-pool scan);
#: "group-bound": the same kernel with the τ_v-group and entry bounds over all
#: frequencies instead (the previous default, kept as a benchmark baseline);
#: "baseline": the separate stability mask and cost kernel of :mod:`hoid.ssid.kernel`.
#: All three return the same answer.
ALGORITHMS = ("bound-first", "group-bound", "baseline")
_BOUND_ALGORITHMS = ("bound-first", "group-bound")


@dataclass
class Tables:
    kind: int
    r: int
    K: float
    ke: np.ndarray
    tl: np.ndarray
    tv: np.ndarray
    wn: np.ndarray
    zt: np.ndarray
    margin: float
    omega: np.ndarray
    hr: np.ndarray
    hi: np.ndarray
    cer: np.ndarray
    cei: np.ndarray
    er: np.ndarray
    ei: np.ndarray
    MM: np.ndarray
    q: np.ndarray
    n_lf: int
    n_psi: int
    omega0: float
    alpha_pos: bool
    n_combos: int
    habs: np.ndarray
    pabs: np.ndarray
    prune: bool = True
    algorithm: str = "bound-first"
    qT: np.ndarray | None = None        # |P|² as (nf, n_lf), for the bound-first kernel
    pabsT: np.ndarray | None = None     # |P| as (nf, n_lf)
    seed_threshold: float = np.inf      # K-th best screened Q of a sub-pool (an upper bound)
    MMc: np.ndarray | None = None       # MM at the coarse τ_f nodes (bound-first kernel)
    sk: np.ndarray | None = None        # 2 sin(ω_k d/2): largest change of e^{jω_k ψ} between nodes
    sk2: np.ndarray | None = None       # min(h²ω_k²/8, 2): interpolation error between nodes
    nodes: np.ndarray | None = None     # indices of the coarse τ_f nodes
    MMt: np.ndarray | None = None       # MM transposed (n_lf·n_psi, 2 N_f)
    erT: np.ndarray | None = None       # er, ei as (N_f, n_tv) (partial bounds)
    eiT: np.ndarray | None = None
    h2c: np.ndarray | None = None       # cumulative sums of |H_k|² in the tables' order
    segs: np.ndarray | None = None      # frequency counts after which a partial bound is tested
    freq_order: np.ndarray | None = None  # the tables' frequencies as indices into the data's
    cache_stability: bool = False       # keep the stability results (stability_cache)


def combo_count(pool: CandidatePool) -> int:
    g = pool.grids
    return len(g["K_e"]) * pool.lead_lag().size * len(g["omega_nms"]) * len(g["zeta_nms"])


def build_tables(omega, H, plant, pool: CandidatePool, *, phase_margin: float = 0.0,
                 alpha_pos: bool = False, dtype: str = "float64", prune: bool = True,
                 algorithm: str = "bound-first", freq_order: np.ndarray | None = None) -> Tables:
    """Precompute everything the kernels need (all tiny: N_f × n_lf × n_ψ at most).

    The tables hold the frequencies in ``freq_order`` (indices into ``omega``; default
    :func:`bound_order` for "bound-first", else as given): every cost is a sum over the
    frequencies, so the order changes the screened values only by rounding, which the
    screen tolerance covers; the refinement uses the data as given.
    """
    check_option("algorithm", algorithm, ALGORITHMS)
    omega = np.ascontiguousarray(omega, dtype=float)
    H = np.ascontiguousarray(H, dtype=complex)
    if omega.ndim != 1 or omega.shape != H.shape or omega.size < 2:
        raise DataError(f"SSID needs 1-D omega and H of equal length >= 2; got shapes "
                        f"{omega.shape} and {H.shape}")
    if not (np.all(np.isfinite(omega)) and np.all(omega > 0) and np.all(np.isfinite(H))):
        raise DataError("SSID frequency data must be finite with omega > 0 rad/s")
    check_option("dtype", dtype, ("float32", "float64"))
    if not (phase_margin >= 0 and math.isfinite(phase_margin)):
        raise ParameterError(f"phase_margin={phase_margin!r} must be finite and >= 0 (rad)")
    if freq_order is None:
        freq_order = np.arange(omega.size)
        if algorithm == "bound-first" and prune and omega.size > HEAD:
            freq_order = bound_order(build_tables(omega, H, plant, pool, phase_margin=phase_margin,
                                                  alpha_pos=alpha_pos, dtype=dtype,
                                                  freq_order=freq_order))
    freq_order = np.asarray(freq_order, dtype=np.int64)
    if not np.array_equal(np.sort(freq_order), np.arange(omega.size)):
        raise ParameterError(f"freq_order must be a permutation of 0..{omega.size - 1}")
    omega, H = np.ascontiguousarray(omega[freq_order]), np.ascontiguousarray(H[freq_order])
    r, K = plant_order(plant)
    ce = plant.freqresp(omega)
    g = pool.grids
    tv = np.ascontiguousarray(g["tau_v"])
    E = np.exp(-1j * tv[:, None] * omega[None, :])
    psi = pool.psi
    if pool.display == "preview":
        wlf = 1.0 / g["T_lf"]
        P = 1.0 / (1j * omega[None, :] + wlf[:, None])                     # (n_lf, nf)
    else:
        P = np.ones((1, omega.size), dtype=complex)
    M = P[:, None, :] * np.exp(1j * omega[None, None, :] * psi[None, :, None])  # (lf, psi, nf)
    M = M.reshape(-1, omega.size).T                                          # (nf, lf*psi)
    MM = np.ascontiguousarray(np.concatenate([M.real, M.imag], axis=0), dtype=dtype)
    MMc, nodes, sk, sk2 = _coarse_psi(MM, psi, omega, n_lf=P.shape[0])
    return Tables(
        kind=KIND_CODE[pool.plant_kind], r=r, K=K,
        ke=np.ascontiguousarray(g["K_e"]), tl=np.ascontiguousarray(pool.lead_lag()), tv=tv,
        wn=np.ascontiguousarray(g["omega_nms"]), zt=np.ascontiguousarray(g["zeta_nms"]),
        margin=float(phase_margin), omega=omega, hr=H.real.copy(), hi=H.imag.copy(),
        cer=ce.real.copy(), cei=ce.imag.copy(), er=E.real.copy(), ei=E.imag.copy(), MM=MM,
        q=np.ascontiguousarray(np.abs(P) ** 2), n_lf=pool.n_lf, n_psi=pool.n_psi,
        omega0=float(np.sum(np.abs(H) ** 2)), alpha_pos=bool(alpha_pos),
        n_combos=combo_count(pool), habs=np.abs(H), pabs=np.ascontiguousarray(np.abs(P)),
        prune=bool(prune), algorithm=algorithm,
        qT=np.ascontiguousarray((np.abs(P) ** 2).T), pabsT=np.ascontiguousarray(np.abs(P).T),
        MMc=MMc, sk=sk, sk2=sk2, nodes=nodes, MMt=np.ascontiguousarray(MM.T),
        erT=np.ascontiguousarray(E.real.T), eiT=np.ascontiguousarray(E.imag.T),
        h2c=np.cumsum(np.abs(H) ** 2), segs=checkpoints(omega.size), freq_order=freq_order)


#: stride of the coarse τ_f nodes of the bound-first kernel (every 6th value and the
#: last; measured faster than 3 on the full DI pool: fewer node columns, and the
#: interpolation bound keeps the intervals to evaluate few)
PSI_STRIDE = 6


def _coarse_psi(MM: np.ndarray, psi: np.ndarray, omega: np.ndarray, *, n_lf: int):
    """Columns of ``MM`` at the coarse τ_f nodes, the node indices, ``2 sin(min(ω_k d/2,
    π/2))`` (first-order change from the nearest node) and ``min(h²ω_k²/8, 2)`` (error
    of the linear interpolant between nodes)."""
    n = psi.size
    nodes = np.unique(np.r_[np.arange(0, n, PSI_STRIDE), n - 1]) if n >= 2 * PSI_STRIDE else np.arange(n)
    d = float(np.max(np.min(np.abs(psi[:, None] - psi[nodes][None, :]), axis=1))) if n else 0.0
    cols = (np.arange(n_lf)[:, None] * n + nodes[None, :]).ravel()
    sk = 2.0 * np.sin(np.minimum(omega * d / 2.0, np.pi / 2))
    h = float(np.max(np.diff(psi[nodes]))) if nodes.size > 1 else 0.0
    sk2 = np.minimum(h * h * omega ** 2 / 8.0, 2.0)
    # a tiny relative margin: sk bounds a distance the screen computes in floating point
    return (np.ascontiguousarray(MM[:, cols]), np.ascontiguousarray(nodes, dtype=np.int64),
            np.ascontiguousarray(sk * (1 + 1e-12) + 1e-300),
            np.ascontiguousarray(sk2 * (1 + 1e-12) + 1e-300))


#: pools (with plant and margin) whose stability results are kept by the bound-first
#: search, most recently used last; 8 bytes per rational combo (24 MB for the full DI pool)
STABILITY_CACHE_SIZE = 4
_stability_caches: OrderedDict = OrderedDict()
_stability_lock = threading.Lock()


def stability_cache(tables: Tables) -> np.ndarray | None:
    """The stability results of the pool and plant of ``tables`` kept by this process,
    or None where n(τ_v) > 62: int64 per rational combo, bit i set where the loop is
    stable at τ_v index i, bit :data:`hoid.ssid.kernel_fused.CACHED` once the word is
    known, 0 while it is not.  Stability depends only on the feedback parameters, the
    plant and the margin, not on the data, so successive searches of one pool (a study's
    realisations) find most of it computed."""
    t = tables
    if t.tv.size > 62:
        return None
    key = (t.kind, t.r, float(t.K), float(t.margin),
           *(np.ascontiguousarray(g, dtype=float).tobytes() for g in (t.ke, t.tl, t.tv, t.wn, t.zt)))
    with _stability_lock:
        arr = _stability_caches.pop(key, None)
        if arr is None:
            arr = np.zeros(t.n_combos, dtype=np.int64)
        _stability_caches[key] = arr
        while len(_stability_caches) > STABILITY_CACHE_SIZE:
            _stability_caches.popitem(last=False)
    return arr


def screen_tolerance(tables: Tables) -> float:
    """δ: twice the bound on the screen's absolute error in Q."""
    eps = float(np.finfo(tables.MM.dtype).eps)
    return 4.0 * (2 * tables.omega.size + 4) * eps * tables.omega0


@dataclass
class SearchOutcome:
    """Raw outcome of a pool scan (before conversion to an IdentificationResult)."""

    top_q: np.ndarray          # screened Q of the k best (entry) candidates
    top_idx: np.ndarray        # canonical entry indices
    stable_feedback: int       # stable feedback entries (each × n_lf pool entries)
    stability_s: float
    cost_s: float
    chunks: int
    extra: dict[str, Any] = field(default_factory=dict)


def _progress(total: int, enabled: bool | None):
    if enabled is None:
        enabled = sys.stderr.isatty()
    if not enabled:
        return None
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency
        return None
    return tqdm(total=total, unit="combo", desc="SSID pool", file=sys.stderr)


def scan_range(tables: Tables, c0: int, c1: int, k: int, *, chunk: int | None = None,
               parallel: bool = True, progress: bool | None = False,
               threshold: float = np.inf) -> SearchOutcome:
    """Scan rational combos ``[c0, c1)``; stream chunks, merge their top-k.

    ``tables.prune`` False disables the lower-bound pruning (every stable entry is
    evaluated; used by the benchmark to report the data-independent worst case).
    """
    if chunk is None:
        chunk = max(256, (1 << 18) // max(1, tables.tv.size))
    if tables.algorithm in _BOUND_ALGORITHMS and tables.prune:
        return _scan_bound_first(tables, c0, c1, k, chunk=chunk, parallel=parallel,
                                 progress=progress, threshold=min(threshold, tables.seed_threshold))
    bar = _progress(c1 - c0, progress)
    tq = np.empty(0)
    ti = np.empty(0, dtype=np.int64)
    nst = 0
    npruned = 0
    delta = screen_tolerance(tables) if tables.prune else np.inf
    ts = tc = 0.0
    nch = 0
    try:
        for a in range(c0, c1, chunk):
            b = min(c1, a + chunk)
            t0 = time.perf_counter()
            mask = stability_chunk(a, b, tables, parallel=parallel)
            t1 = time.perf_counter()
            thr = tq[-1] if tq.size == k else threshold
            q, i, n, npr = cost_chunk(a, b, mask, tables, k, parallel=parallel,
                                      threshold=min(thr, threshold), delta=delta)
            npruned += npr
            t2 = time.perf_counter()
            ts += t1 - t0
            tc += t2 - t1
            nst += n
            nch += 1
            tq, ti = merge_topk(np.concatenate([tq, q]), np.concatenate([ti, i]), k)
            if bar is not None:
                bar.update(b - a)
    finally:
        if bar is not None:
            bar.close()
    return SearchOutcome(tq, ti, nst, ts, tc, nch, {"pruned_feedback_entries": npruned})


def _scan_bound_first(tables: Tables, c0: int, c1: int, k: int, *, chunk: int, parallel: bool,
                      progress: bool | None, threshold: float) -> SearchOutcome:
    bar = _progress(c1 - c0, progress)
    tq = np.empty(0)
    ti = np.empty(0, dtype=np.int64)
    nst = ntest = nskip = nch = nfine = 0
    delta = screen_tolerance(tables)
    partial = tables.algorithm == "bound-first"
    scache = stability_cache(tables) if partial and tables.cache_stability else None
    t0 = time.perf_counter()
    try:
        for a in range(c0, c1, chunk):
            b = min(c1, a + chunk)
            thr = tq[-1] if tq.size == k else np.inf
            q, i, n, nt, nsk, nfi = fused_chunk(a, b, tables, k, parallel=parallel,
                                                threshold=min(thr, threshold), delta=delta,
                                                partial=partial, stability_cache=scache)
            nst += n
            ntest += nt
            nskip += nsk
            nfine += nfi
            nch += 1
            tq, ti = merge_topk(np.concatenate([tq, q]), np.concatenate([ti, i]), k)
            if bar is not None:
                bar.update(b - a)
    finally:
        if bar is not None:
            bar.close()
    n_tv = tables.tv.size
    return SearchOutcome(tq, ti, nst, 0.0, time.perf_counter() - t0, nch,
                         {"tested_feedback_entries": ntest,
                          ("partial_skipped_feedback_entries" if partial
                           else "group_skipped_feedback_entries"): nskip,
                          "fine_entries": nfine,
                          "pruned_feedback_entries": (c1 - c0) * n_tv - ntest})


def _seed_threshold(omega, H, plant, pool: CandidatePool, k: int, *, phase_margin: float,
                    alpha_pos: bool, dtype: str, parallel: bool, algorithm: str = "bound-first",
                    freq_order: np.ndarray | None = None) -> float:
    """K-th best screened Q of a sub-pool (every 3rd value of each feedback grid, all
    T_lf and τ_f): its entries are pool entries, so it bounds the pool's K-th best from
    above and lets the full scan prune from its first chunk."""
    sub = pool.subset(**{n: slice(None, None, 3) for n in pool.names if n != "T_lf"})
    t = build_tables(omega, H, plant, sub, phase_margin=phase_margin, alpha_pos=alpha_pos,
                     dtype=dtype, algorithm=algorithm, freq_order=freq_order)
    out = scan_range(t, 0, t.n_combos, k, parallel=parallel, progress=False)
    return float(out.top_q[-1]) if out.top_q.size == k else np.inf


def refine(omega, H, plant, pool: CandidatePool, entries: np.ndarray, *,
           alpha_pos: bool = False):
    """Exact float64 Q(ψ) of candidate entries; returns (Q (n, n_psi), α (n, n_psi))."""
    params = {}
    for e in entries:
        for nm, v in pool.entry(int(e)).items():
            params.setdefault(nm, []).append(v)
    return entry_costs(omega, H, plant, pool.plant_kind, pool.display,
                       {k: np.asarray(v) for k, v in params.items()}, pool.psi,
                       alpha_pos=alpha_pos)


def finish(omega, H, plant, pool: CandidatePool, tables: Tables, out: SearchOutcome, k: int,
           *, alpha_pos: bool):
    """Refine the screened candidates; returns (best dict, k-best list) or raises
    ``_Overflow`` when more than k candidates lie within the screen tolerance."""
    if out.top_q.size == 0:
        raise ParameterError("no stable candidate with a feasible α in the pool "
                             "(check the limits, the plant and the alpha>0 filter)")
    delta = screen_tolerance(tables)
    within = out.top_q <= out.top_q[0] + delta
    if within.all() and out.top_q.size == k and k < out.stable_feedback * pool.n_lf:
        raise _Overflow
    cand = out.top_idx  # refine all k (the extra ones cost nothing and give the k-best list)
    Q, A = refine(omega, H, plant, pool, cand, alpha_pos=alpha_pos)
    jbest = np.argmin(Q, axis=1)
    qbest = Q[np.arange(cand.size), jbest]
    order = np.lexsort((jbest, cand, qbest))
    # the exact argmin is among the candidates within δ; those are all in `cand`
    best_row = order[0]
    kbest = [{"entry": int(cand[i]), "psi_index": int(jbest[i]), "cost": float(qbest[i]),
              "alpha": float(A[i, jbest[i]]), "screen_cost": float(out.top_q[i]),
              **pool.entry(int(cand[i])), **({"tau_f": float(pool.psi[jbest[i]])}
                                              if pool.display == "preview" else {})}
             for i in order if np.isfinite(qbest[i])]
    return kbest[0] if kbest else None, kbest, int(within.sum()), best_row


class _Overflow(Exception):
    pass


#: pools smaller than this (feedback entries) are scanned without the seeding sub-pool
_SEED_MIN_FEEDBACK = 200_000


def search_pool(omega, H, plant, pool: CandidatePool, *, phase_margin: float = 0.0,
                alpha_pos: bool = False, dtype: str = "float64", k_best: int = 16,
                parallel: bool = True, progress: bool | None = None,
                chunk: int | None = None, scan=None, prune: bool = True,
                algorithm: str = "bound-first") -> dict[str, Any]:
    """Full SSID search of ``pool`` on closed-loop data ``H`` = X/F_t at ``omega``.

    ``algorithm`` is one of :data:`ALGORITHMS` (same answer; "group-bound" and
    "baseline" are the slower searches kept for the benchmarks).  With "bound-first" and
    "group-bound", ``stable_entries`` counts the stable entries among those
    stability-tested (entries bounded away are not tested); ``tested_entries`` says how
    many were.  "bound-first" keeps the stability results of the pool for later searches
    of the same pool and plant in this process (:func:`stability_cache`).

    ``scan(tables, k)`` may replace the local scan (the Dask path passes one).
    Returns a dict: ``best`` (entry dict with cost, α, parameters), ``k_best``,
    ``entries``, ``stable_entries``, ``stability_s``, ``cost_s``, ``refine_s``, ...
    """
    t_all = time.perf_counter()
    tables = build_tables(omega, H, plant, pool, phase_margin=phase_margin,
                          alpha_pos=alpha_pos, dtype=dtype, prune=prune, algorithm=algorithm)
    tables.cache_stability = True
    # float32 screens have a ~1e-5·Ω0 tolerance, so dense pools put many candidates
    # within it; start with a long candidate list instead of rescanning
    k = max(int(k_best), 16 if dtype == "float64" else 1024)
    t_seed = 0.0
    if algorithm in _BOUND_ALGORITHMS and prune and pool.n_feedback >= _SEED_MIN_FEEDBACK:
        t_s = time.perf_counter()
        tables.seed_threshold = _seed_threshold(omega, H, plant, pool, k, phase_margin=phase_margin,
                                                alpha_pos=alpha_pos, dtype=dtype, parallel=parallel,
                                                algorithm=algorithm, freq_order=tables.freq_order)
        t_seed = time.perf_counter() - t_s
    rescans = 0
    while True:
        if scan is None:
            out = scan_range(tables, 0, tables.n_combos, k, chunk=chunk, parallel=parallel,
                             progress=progress)
        else:
            out = scan(tables, k)
        t_ref = time.perf_counter()
        try:
            best, kbest, n_within, _ = finish(omega, H, plant, pool, tables, out, k,
                                              alpha_pos=alpha_pos)
            break
        except _Overflow:
            k *= 8
            rescans += 1
            tables.seed_threshold = np.inf   # it bounded the old k-th best, not the new one
    if best is None:
        raise ParameterError("no stable candidate with a feasible α in the pool")
    t_end = time.perf_counter()
    return {
        "best": best, "k_best": kbest[:k_best], "entries": pool.n_entries,
        "feedback_entries": pool.n_feedback, "psi_values": pool.n_psi,
        "stable_feedback_entries": out.stable_feedback,
        "stable_entries": out.stable_feedback * pool.n_lf,
        "stability_s": out.stability_s, "cost_s": out.cost_s,
        "refine_s": t_end - t_ref, "wall_s": t_end - t_all, "chunks": out.chunks,
        "pruned_feedback_entries": out.extra.get("pruned_feedback_entries", 0),
        "screen_dtype": dtype, "screen_tolerance": screen_tolerance(tables),
        "algorithm": algorithm if prune else "baseline", "seed_scan_s": t_seed,
        "seed_threshold": float(tables.seed_threshold),
        "tested_entries": (out.extra["tested_feedback_entries"] if algorithm in _BOUND_ALGORITHMS and prune
                           else out.stable_feedback) * pool.n_lf,
        "group_skipped_feedback_entries": out.extra.get("group_skipped_feedback_entries", 0),
        "partial_skipped_feedback_entries": out.extra.get("partial_skipped_feedback_entries", 0),
        "freq_order": [int(x) for x in tables.freq_order],
        "fine_entries": out.extra.get("fine_entries", 0),
        "candidates_within_tolerance": n_within, "screen_k": k, "rescans": rescans, "threads": nb.get_num_threads() if parallel else 1,
    }
