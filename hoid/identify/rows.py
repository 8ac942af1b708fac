"""The cost rows of the frequency-domain methods of Paper II Table I (App. Table 8.1).

=========  ==========  =========================================  ====================
name       forcing     cost-function data (Paper II Eq.)          frequencies
=========  ==========  =========================================  ====================
CLDF_t     f_t         X/F_t (Eqs. 1–2)                           ω_t
CLDF_td    f_t, f_d    X/F_t and X/F_d (Eqs. 3–4)                 ω_t; ω_d
OLDF       f_t, f_d    H_ot^DF, H_ox^DF, multi-loop FC (Eqs. 5–7) ω_t ∪ ω_d (outer 0)
U1_t       f_t         U (Eq. 8)                                  ω_t
U2_td      f_t, f_d    U (Eq. 8)                                  ω_t ∪ ω_d
U1_n       f_t         U (Eq. 8)                                  ω_t ∪ ω_n ≤ ω_max
U2_n       f_t, f_d    U (Eq. 8)                                  ω_t ∪ ω_d ∪ ω_n ≤ ω_max
=========  ==========  =========================================  ====================

The data terms come from the frequency layer (:mod:`hoid.frequency`: the U-method terms,
the closed-loop DFs of :class:`~hoid.frequency.data.FrequencyData`, the multi-loop FC
DFs); this module turns them into :class:`~hoid.identify.cost.CostRows`.  The
Nelder–Mead family fits every row set; SSID uses the CLDF_t rows for the curvature of
its fits.  ``ω_max`` defaults to the highest forcing frequency of the data.

Weights ``W_k`` default to 1 at every row (the thesis does not state others), except
OLDF's outer, extrapolated points, which get 0 (Prelim. Sec. 7.3.4).  ``weights`` may be
``"uniform"``, ``"inverse_omega"`` (W = 1/ω, flattens the emphasis on high frequencies),
``"sml"`` (the U methods only: each row's residual divided by its own standard deviation
at θ, from the run-to-run scatter of U and X — the sample-maximum-likelihood form of
Eq. 8, :mod:`hoid.identify.cost`; needs the per-run coefficients of at least three
runs), a callable ``omega -> W`` or an array with one weight per row (rows ordered as the
method lists them: ω_t block first, then ω_d, then ω_n; OLDF: ω_t ∪ ω_d sorted, H_ot rows
then H_ox rows).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from hoid.errors import DataError, ParameterError, check_option
from hoid.frequency.multiloop import multiloop_fc
from hoid.frequency.umethod import u_terms
from hoid.identify.cost import KINDS, CostRows

__all__ = ["METHODS", "MethodInfo", "U_METHODS", "U_WEIGHTS", "build_rows"]

#: The methods fitted on U (Paper II Eq. 8); ``weights="sml"`` applies to these.
U_METHODS: tuple[str, ...] = ("U1_t", "U2_td", "U1_n", "U2_n")
#: Row weights of the U methods as the analysis and the studies offer them: Eq. 8 as
#: printed, or sample maximum likelihood (module docstring).
U_WEIGHTS: tuple[str, ...] = ("uniform", "sml")

_K = {k: i for i, k in enumerate(KINDS)}


@dataclass(frozen=True)
class MethodInfo:
    """Static description of one method."""

    name: str
    needs_disturbance: bool
    data_used: str


METHODS: dict[str, MethodInfo] = {m.name: m for m in (
    MethodInfo("CLDF_t", False, "H_cl,t = X/F_t at omega_t"),
    MethodInfo("CLDF_td", True, "H_cl,t = X/F_t at omega_t and H_cl,d = X/F_d at omega_d"),
    MethodInfo("OLDF", True, "H_ot and H_ox (multi-loop FC) at omega_t and omega_d, outer points weight 0"),
    MethodInfo("U1_t", False, "U at omega_t"),
    MethodInfo("U2_td", True, "U at omega_t and omega_d"),
    MethodInfo("U1_n", False, "U at omega_t and remnant frequencies omega_n <= omega_max"),
    MethodInfo("U2_n", True, "U at omega_t, omega_d and remnant frequencies omega_n <= omega_max"),
)}


def _c(data, sig: str, s: str) -> np.ndarray:
    return np.asarray(data.coef(sig, s), dtype=complex)


def _check_set(data, s: str, method: str) -> None:
    w = np.asarray(data.omega(s), dtype=float)
    for sig in ("f_t", "f_d", "u", "x"):
        v = _c(data, sig, s)
        if v.shape != w.shape:
            raise DataError(f"{method}: {sig} at omega_{s} has {v.size} values but omega_{s} has "
                            f"{w.size} frequencies (mismatched frequency vectors)")
        bad = ~np.isfinite(v)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise DataError(f"{method}: {sig} at omega_{s}[{i}] = {w[i]:g} rad/s is {v[i].item()!r} "
                            "(not finite); repair or drop that frequency")
    if w.size == 0 and s == "t":
        raise DataError(f"{method}: the data have no target frequencies (omega_t is empty)")


def _weights(weights, omega: np.ndarray, base: np.ndarray, method: str) -> np.ndarray:
    if weights is None or (isinstance(weights, str) and weights in ("uniform", "sml")):
        w = np.ones_like(omega)
    elif isinstance(weights, str) and weights == "inverse_omega":
        w = 1.0 / omega
    elif isinstance(weights, str):
        raise ParameterError(f"weights={weights!r} is not allowed; choose 'uniform', 'inverse_omega', "
                             "'sml' (U methods), a callable of omega (rad/s) or an array with one "
                             "weight per row")
    elif callable(weights):
        w = np.asarray(weights(omega.copy()), dtype=float)
        if w.shape != omega.shape:
            raise ParameterError(f"{method}: weights(omega) returned shape {w.shape}, expected {omega.shape}")
    else:
        w = np.asarray(weights, dtype=float)
        if w.shape != omega.shape:
            raise ParameterError(f"{method}: weights has {w.size} entries; this method fits "
                                 f"{omega.size} rows")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ParameterError(f"{method}: weights must be finite and >= 0")
    return w * base


def _closed_loop_rows(data, method: str) -> tuple[np.ndarray, ...]:
    """CLDF rows: the closed-loop DFs ``X/F_t`` (and ``X/F_d``) of the data."""
    parts = []
    for s in ["t"] + (["d"] if method == "CLDF_td" else []):
        F = _c(data, "f_t" if s == "t" else "f_d", s)
        if np.any(F == 0):
            raise DataError(f"{method}: the forcing function has no power at some omega_{s}; "
                            "the closed-loop DF X/F is undefined there")
        w = np.asarray(data.omega(s), dtype=float)
        parts.append((w, data.H_cl_t if s == "t" else data.H_cl_d,
                      np.full(w.size, _K["CLt" if s == "t" else "CLd"]), np.asarray(data.k[s])))
    om, y, kind, h = (np.concatenate(v) for v in zip(*parts))
    a = np.asarray(data.plant.freqresp(om), dtype=complex)
    return om, y, kind, h, a, np.zeros_like(a), np.ones(om.size)


def _oldf_rows(data, interpolation: str, wb: float, normalise: bool = True) -> tuple[np.ndarray, ...]:
    """OLDF rows: H_ot then H_ox of the multi-loop FC method at ω_t ∪ ω_d, the
    extrapolated outer points with base weight 0 (``normalise``: see
    :func:`hoid.frequency.multiloop.multiloop_fc`)."""
    w2, Hot, Hox, wk = multiloop_fc(data, interpolation, normalise=normalise)
    hh = np.rint(w2 / wb).astype(np.int64)
    y = np.concatenate([Hot, Hox])
    if not np.all(np.isfinite(y)):
        raise DataError("OLDF: the multi-loop FC describing functions are not finite")
    kind = np.concatenate([np.full(w2.size, _K["OLt"]), np.full(w2.size, _K["OLx"])])
    return (np.concatenate([w2, w2]), y, kind, np.concatenate([hh, hh]), np.zeros_like(y),
            np.zeros_like(y), np.concatenate([wk, wk]))


def build_rows(method: str, data, *, weights=None, omega_max: float | None = None,
               interpolation: Literal["linear", "polar"] = "linear", normalise: bool = True) -> CostRows:
    """The cost rows of ``method`` on ``data`` (see the module table)."""
    check_option("NM method", method, METHODS)
    info = METHODS[method]
    if info.needs_disturbance and not data.has_disturbance:
        raise DataError(f"{method} needs data with a disturbance forcing function f_d (two forcing "
                        f"functions); these data have none. Single-forcing methods: "
                        f"{', '.join(m for m, i in METHODS.items() if not i.needs_disturbance)}")
    sets = ["t"] + (["d"] if data.has_disturbance else [])
    for s in sets + (["n"] if method.endswith("_n") else []):
        _check_set(data, s, method)
    if omega_max is None:
        omega_max = float(max(np.max(data.omega(s)) for s in sets))
    elif not omega_max > 0:
        raise ParameterError(f"omega_max={omega_max!r} rad/s must be > 0")
    wb = 2.0 * np.pi / data.base_period
    sml = isinstance(weights, str) and weights == "sml"
    if sml and method not in U_METHODS:
        raise ParameterError(f"{method}: weights='sml' weights the U rows of Eq. 8 by their noise; "
                             f"it applies to {', '.join(U_METHODS)}")
    noise = {}
    if method in U_METHODS:
        use = {"U1_t": ["t"], "U2_td": ["t", "d"], "U1_n": ["t", "n"], "U2_n": ["t", "d", "n"]}[method]
        r = u_terms(data, use, omega_max, scatter=sml)
        om, y, a, b, h = r["omega"], r["y"], r["a"], r["b"], r["h"]
        kind, base = np.full(om.size, _K["U"]), np.ones(om.size)
        if sml:
            if not np.all(r["s_uu"] > 0):
                i = int(np.flatnonzero(~(r["s_uu"] > 0))[0])
                raise DataError(f"{method}: weights='sml' needs run-to-run scatter of U at every row; "
                                f"U is the same in every run at {om[i]:g} rad/s")
            noise = {"s_uu": r["s_uu"], "s_xx": r["s_xx"], "c_xu": r["c_xu"]}
    elif method in ("CLDF_t", "CLDF_td"):
        om, y, kind, h, a, b, base = _closed_loop_rows(data, method)
    else:  # OLDF
        om, y, kind, h, a, b, base = _oldf_rows(data, interpolation, wb, normalise)
    W = _weights(weights, om, base, method)
    harmonic_ok = np.allclose(h * wb, om, rtol=1e-9, atol=0.0)
    return CostRows(kind=np.asarray(kind, np.int64), omega=om, y=y, a=a, b=b, weight=W,
                    harmonic=np.asarray(h, np.int64) if harmonic_ok else None,
                    omega_base=wb if harmonic_ok else 0.0, **noise)
