"""Parametric bootstrap of a fit: refits on data simulated from the fitted loop with the
measured remnant.

The jackknife (:mod:`hoid.identify.resampling`) sees only how the estimate scatters from
run to run; an error that every run shares — the remnant in the measured X that the U
costs take as exact, the interpolation of OLDF's multi-loop FC describing functions
(Paper II Sec. III-B) — moves every fold the same way and is invisible to it.  The
bootstrap asks instead: *if the operator were the fitted model, how far would this
method's estimate land from it?*  Each replicate is a new set of measurement runs:

* at the forcing frequencies ω_t and ω_d, the noiseless coefficients of the loop with the
  fitted operator (``U = H_u,t F_t + H_u,d F_d``, ``X = H_cl,t F_t + H_cl,d F_d``,
  Paper II Eqs. 2–7), from the data's own forcing coefficients;
* in every run and at every frequency of the data (ω_t, ω_d and the remnant frequencies
  ω_n), a new remnant drawn as circular complex Gaussian with the power the data show
  there (:func:`remnant_power`); the remnant's part of X is the plant's response to it
  (``X_n = H_ce U_n``: the remnant enters the loop at the operator's output, so this
  holds whatever the operator), and ``E = F_t − X``;

the runs are averaged and the method refitted.  The standard error is the root-mean-
square distance of the refits from the fitted values,

    se_b = √(1/B · Σ_b (θ*_b − θ̂)²),

which holds the bias of the method (the mean of θ*_b − θ̂) as well as its scatter: a
method whose estimate is pulled the same way in every replicate gets an interval wide
enough to contain that pull.  The interval is ``θ̂ ± t_{B, 0.975}·se_b``.

The remnant power per frequency is the data's: at ω_t and ω_d the scatter of the
phase-corrected per-run coefficients about their mean (``Σ_i |U_i − Ū|²/(n − 1)``: the
forcing is the same in every run, so what differs is remnant), at ω_n the mean power
``Σ_i |U_i|²/n`` (only remnant is there).  No remnant model is assumed, so the bootstrap
reads a subject's remnant as it is; it needs at least two runs.

Cost.  Each replicate is a Nelder–Mead refit started at the fitted values plus
``fold_starts − 1`` random starts (the fold fits' local search,
:func:`hoid.identify.resampling.fold_options`); with the default :data:`REPLICATES` and
5 starts that is 200 starts, twice the method's own 100.  Only the Nelder–Mead methods
are bootstrapped (SSID's pool search per replicate would take minutes).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

__all__ = ["REPLICATES", "Replicates", "remnant_power", "replicate", "bootstrap_fits", "supports"]

#: Replicates of a bootstrap: 40 puts the t quantile of the interval within 3 % of the
#: normal one and the root-mean-square within ± 22 % (95 %) of its limit.
REPLICATES = 40


@dataclass(frozen=True)
class Replicates:
    """The bootstrap refits of one method on one condition.

    Attributes
    ----------
    method : str
    names : tuple of str
        Parameter names (columns of ``estimates``).
    centre : ndarray (n_par,)
        The fitted values the replicates were simulated from.
    estimates : ndarray (n_replicates, n_par)
        Refit estimates; a row of NaN where a refit failed.
    errors : tuple of str
        ``""`` per replicate, or why its refit failed.
    options : mapping
        Settings (replicates, starts, seed).
    """

    method: str
    names: tuple[str, ...]
    centre: np.ndarray
    estimates: np.ndarray
    errors: tuple[str, ...]
    options: Mapping[str, Any] = field(default_factory=dict)

    @property
    def n(self) -> int:
        """Replicates whose refit succeeded."""
        return int(np.sum(np.all(np.isfinite(self.estimates), axis=1)))

    def stderr(self) -> dict[str, float]:
        """Root-mean-square distance of the refits from the fitted values, per parameter
        (module docstring); empty with fewer than 2 successful replicates."""
        ok = np.all(np.isfinite(self.estimates), axis=1)
        if int(ok.sum()) < 2:
            return {}
        d = self.estimates[ok] - self.centre[None, :]
        return {k: float(v) for k, v in zip(self.names, np.sqrt(np.mean(d * d, axis=0)))}

    def to_dict(self) -> dict[str, Any]:
        ok = np.all(np.isfinite(self.estimates), axis=1)
        return {"method": self.method, "names": list(self.names), "replicates": int(len(ok)),
                "succeeded": int(ok.sum()),
                "bias": dict(zip(self.names, map(float, np.nanmean(self.estimates[ok] - self.centre, axis=0))))
                if ok.any() else {},
                "errors": sorted({e for e in self.errors if e}),
                "options": {k: v for k, v in self.options.items() if isinstance(v, (int, float, str, bool))}}


def supports(method) -> bool:
    """Whether ``method`` (a registered method object) can be bootstrapped: it takes
    explicit starts and bounds (the Nelder–Mead family)."""
    return bool(method.accepts("x0") and method.accepts("bounds"))


def remnant_power(data) -> dict[str, np.ndarray]:
    """Per-run remnant power of U at each frequency of each set (module docstring).

    Returns a mapping set -> array of ``E|U_n|²`` per frequency (the coefficients' units
    squared).  Needs per-run coefficients of at least two runs.
    """
    data.need_runs(2, "the bootstrap")
    per, n = data.per_run, int(data.n_runs)
    out = {}
    for s, k in data.k.items():
        u = np.asarray(per[s]["u"], complex)
        if k.size == 0:
            out[s] = np.zeros(0)
        elif s == "n":
            out[s] = np.mean(np.abs(u) ** 2, axis=0)
        else:
            out[s] = np.sum(np.abs(u - u.mean(axis=0)) ** 2, axis=0) / (n - 1)
    return out


def replicate(data, model, theta, power: Mapping[str, np.ndarray], rng: np.random.Generator):
    """One bootstrap data set: ``data.n_runs`` runs of the loop with operator ``theta``
    and a fresh remnant of ``power`` per run and frequency, averaged (FrequencyData with
    per-run coefficients)."""
    from hoid.models.loop import responses

    n = int(data.n_runs)
    per: dict[str, dict[str, np.ndarray]] = {}
    for s, k in data.k.items():
        w = data.omega(s)
        ft = np.asarray(data.coef("f_t", s), complex)
        fd = np.asarray(data.coef("f_d", s), complex)
        if k.size:
            r = responses(data.plant, model, theta, w)
            u0 = r.H_u_t * ft + r.H_u_d * fd
            x0 = r.H_cl_t * ft + r.H_cl_d * fd
            h_ce = r.H_ce
        else:
            u0 = x0 = h_ce = np.zeros(0, complex)
        scale = np.sqrt(np.asarray(power[s], float) / 2.0)
        un = scale * (rng.standard_normal((n, k.size)) + 1j * rng.standard_normal((n, k.size)))
        u = u0[None, :] + un
        x = x0[None, :] + h_ce[None, :] * un
        per[s] = {"f_t": np.broadcast_to(ft, (n, k.size)).copy(), "f_d": np.broadcast_to(fd, (n, k.size)).copy(),
                  "u": u, "x": x, "e": ft[None, :] - x}
    coefs = {s: {sig: v.mean(axis=0) for sig, v in d.items()} for s, d in per.items()}
    return dataclasses.replace(data, coefs=coefs, per_run=per, meta={**data.meta, "bootstrap": True})


def bootstrap_fits(method: str, data, result, options: Mapping[str, Any] | None = None, *,
                   replicates: int = REPLICATES, fold_starts: int | None = None,
                   seed: int | None = None) -> Replicates:
    """Refit ``method`` on ``replicates`` data sets simulated from ``result``.

    Parameters
    ----------
    method : str
        Registered Nelder–Mead method name (:func:`supports`).
    data : FrequencyData
        The data the fit used (per-run coefficients of >= 2 runs).
    result : IdentificationResult
        The fit; its parameters are the replicates' operator.
    options : mapping
        The fit's options (a model given there is used; starts are replaced).
    replicates : int
        Number of replicates B (:data:`REPLICATES`).
    fold_starts : int, optional
        Starts of a refit (default :data:`hoid.identify.resampling.FOLD_STARTS`).
    seed : int, optional
        Seed of the remnant draws and the random starts (default: the fit's seed, else 0).
    """
    from hoid.errors import ParameterError
    from hoid.identify.registry import get_method
    from hoid.identify.resampling import FOLD_STARTS, _model_of, fold_options

    m = get_method(method)
    if not supports(m):
        raise ParameterError(f"method {method!r} cannot be bootstrapped (only the Nelder–Mead methods)")
    if isinstance(replicates, bool) or int(replicates) < 2:
        raise ParameterError(f"replicates={replicates!r} must be an integer >= 2")
    options = dict(options or {})
    if seed is None:
        seed = int(options.get("seed") or 0)
    power = remnant_power(data)
    model = _model_of(data, options)
    names = tuple(result.params)
    centre = np.array([float(result.params[k]) for k in names])
    theta = model.vector({k: float(v) for k, v in result.params.items()})
    fs = FOLD_STARTS if fold_starts is None else int(fold_starts)
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, 0x424F4F54])  # "BOOT"
    est = np.full((int(replicates), len(names)), np.nan)
    errors = []
    for b in range(int(replicates)):
        syn = replicate(data, model, theta, power, rng)
        opts = fold_options(m, result, options, fold_starts=fs, seed=int(seed) * 1009 + b + 1)
        try:
            r = m(syn, **opts)
        except Exception as exc:  # noqa: BLE001 - one failed refit is recorded, not fatal
            errors.append(f"{type(exc).__name__}: {exc}")
            continue
        errors.append("")
        est[b] = [float(r.params.get(k, np.nan)) for k in names]
    return Replicates(method, names, centre, est, tuple(errors),
                      {"replicates": int(replicates), "starts": fs, "seed": int(seed)})
