"""Describing functions (DFs) from frequency data, and their spread over runs.

* Closed loop (Paper II Sec. III): ``H_cl,t = X/F_t`` at ω_t, ``H_cl,d = X/F_d`` at ω_d.
* Open loops used for crossover: ``H_ol,t = X/E`` at ω_t and
  ``H_ol,d = −U/(U + F_d)`` (= ``H_ox·H_ce``) at ω_d.
* Subsystem DFs ``H_ot``, ``H_ox`` at ω_t ∪ ω_d by the multi-loop Fourier-coefficient
  method (Prelim. Eqs. 2.1–2.4), computed by the suite's one implementation,
  :func:`hoid.frequency.multiloop.multiloop_fc` (linear or polar interpolation; end points,
  which need extrapolation, are held constant and flagged).

Option ``normalise`` (default True; measured in ``docs/analysis.md``): before the other
set's coefficients are interpolated, every set is divided by the forcing coefficient of
its own set (ω_t rows by ``F_t``, ω_d rows by ``F_d``).  Scaling a row of Eq. 2.2 leaves
Eqs. 2.3–2.4 unchanged, but the quotients ``X/F_d, U/F_d`` are smooth closed-loop
responses of ω, whereas the raw coefficients carry each sine's random phase, so their
interpolation mixes neighbouring points with random complex weights.  ``normalise=False``
is the literal reading (interpolate the raw coefficients).

Spread (Paper II Eqs. 10–11): ``σ_k = sqrt(Σ_i ρ_i,k |Ĥ_i,k − μ̂_k|²/N_runs)`` with ``μ̂_k``
the plain mean of the per-run DFs, ``ρ_i,k = 1 − Ŝ_uu,n/S_uu`` of run i at ω_k
(:func:`hoid.metrics.snr_weights`), and ``μ_σ = mean_k σ_k`` — computed by the suite's one
implementation, :func:`hoid.metrics.df_spread`.  Readings chosen: the
complex difference is taken as a squared magnitude (as for Eqs. 13–14; data/README.md, "Known inconsistencies") and
μ̂ is unweighted.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from hoid.errors import DataError, check_option
from hoid.frequency.data import SETS, SIGNALS, FrequencyData
from hoid.frequency.response import FrequencyResponse
from hoid.metrics import df_spread, snr_weights
from hoid.frequency.multiloop import multiloop_fc

__all__ = ["INTERPOLATIONS", "closed_loop_dfs", "open_loop_dfs",
           "single_run", "describing_functions", "DescribingFunctions"]

Interpolation = Literal["linear", "polar"]
INTERPOLATIONS: tuple[str, ...] = ("linear", "polar")


def single_run(fd: FrequencyData, run: int) -> FrequencyData:
    """Run ``run`` of frequency data that hold per-run coefficients, as its own data."""
    if fd.per_run is None:
        raise DataError("these frequency data hold no per-run coefficients")
    if not 0 <= run < fd.n_runs:
        raise DataError(f"run {run} does not exist; the data hold runs 0..{fd.n_runs - 1}")
    coefs = {s: {sig: fd.per_run[s][sig][run] for sig in SIGNALS} for s in SETS}
    return FrequencyData(fd.k, coefs, fd.base_period, fd.plant, fd.preview_time, 1, None, fd.meta)


def closed_loop_dfs(fd: FrequencyData) -> dict[str, np.ndarray]:
    """``H_cl_t`` at ω_t and, with a disturbance, ``H_cl_d`` at ω_d."""
    out = {"H_cl_t": fd.coefs["t"]["x"] / fd.coefs["t"]["f_t"]}
    if fd.has_disturbance:
        out["H_cl_d"] = fd.coefs["d"]["x"] / fd.coefs["d"]["f_d"]
    return out


def open_loop_dfs(fd: FrequencyData, *, interpolation: Interpolation = "linear",
                  normalise: bool = True) -> dict[str, np.ndarray]:
    """Open loops and multi-loop FC subsystem DFs of (averaged or single-run) data.

    Returns ``H_ol_t`` (ω_t) and, with a disturbance, ``H_ol_d`` (ω_d), ``H_ot_t``,
    ``H_ox_t`` (ω_t), ``H_ot_d``, ``H_ox_d`` (ω_d) and ``extrapolated_t``/``_d`` (bool
    flags of points that needed extrapolation).
    """
    check_option("interpolation", interpolation, INTERPOLATIONS)
    c = fd.coefs
    out = {"H_ol_t": c["t"]["x"] / c["t"]["e"]}
    if not fd.has_disturbance:
        return out
    out["H_ol_d"] = -c["d"]["u"] / (c["d"]["u"] + c["d"]["f_d"])
    omega, H_ot, H_ox, w = multiloop_fc(fd, interpolation, normalise=normalise)
    for s in ("t", "d"):
        sel = np.isin(omega, fd.omega(s))
        out[f"H_ot_{s}"], out[f"H_ox_{s}"] = H_ot[sel], H_ox[sel]
        out[f"extrapolated_{s}"] = w[sel] == 0
    return out


@dataclass(frozen=True)
class DescribingFunctions:
    """All DFs of one condition.

    ``values[name]`` is the DF of the run-averaged data at ``omega[name]`` (rad/s);
    ``per_run[name]`` (n_runs, n) the per-run DFs; ``sigma[name]`` σ_k of Eq. 10 and
    ``spread[name]`` μ_σ of Eq. 11 (NaN with fewer than 2 runs).  Names: ``H_cl_t``,
    ``H_cl_d``, ``H_ol_t``, ``H_ol_d``, ``H_ot_t``, ``H_ox_t``, ``H_ot_d``, ``H_ox_d``
    (suffix = frequency set).
    """

    omega: dict[str, np.ndarray]
    values: dict[str, np.ndarray]
    extrapolated: dict[str, np.ndarray] = field(default_factory=dict)
    per_run: dict[str, np.ndarray] = field(default_factory=dict)
    sigma: dict[str, np.ndarray] = field(default_factory=dict)
    spread: dict[str, float] = field(default_factory=dict)
    interpolation: str = "linear"
    normalise: bool = True

    def response(self, name: str) -> FrequencyResponse:
        """DF ``name`` of the run-averaged data as a :class:`~hoid.frequency.response.FrequencyResponse`;
        ``"H_ot"``/``"H_ox"`` give the subsystem DF at ω_t ∪ ω_d, sorted by frequency."""
        if name in ("H_ot", "H_ox"):
            if f"{name}_t" not in self.values:
                raise DataError(f"{name} needs a disturbance (multi-loop FC); these data have none")
            w = np.concatenate([self.omega[f"{name}_t"], self.omega[f"{name}_d"]])
            v = np.concatenate([self.values[f"{name}_t"], self.values[f"{name}_d"]])
            o = np.argsort(w)
            return FrequencyResponse(w[o], v[o], name)
        if name not in self.values:
            raise DataError(f"no describing function {name!r}; these data have {', '.join(self.values)}")
        return FrequencyResponse(self.omega[name], self.values[name], name)


def _split(d: dict[str, np.ndarray]) -> tuple[dict, dict]:
    vals = {k: v for k, v in d.items() if k.startswith("H_")}
    flags = {k.split("_")[-1]: v for k, v in d.items() if k.startswith("extrapolated_")}
    return vals, flags


def describing_functions(fd: FrequencyData, *, interpolation: Interpolation = "linear",
                         normalise: bool = True) -> DescribingFunctions:
    """Closed/open-loop DFs of averaged data with their per-run spreads (Eqs. 10–11)."""
    values, flags = _split({**closed_loop_dfs(fd),
                            **open_loop_dfs(fd, interpolation=interpolation, normalise=normalise)})
    omega = {n: fd.omega(n[-1]) for n in values}
    extrap = {n: flags[n[-1]] for n in values if n[-1] in flags and n.startswith(("H_ot", "H_ox"))}
    per_run: dict[str, np.ndarray] = {}
    sigma: dict[str, np.ndarray] = {}
    spread: dict[str, float] = {n: float("nan") for n in values}
    if fd.per_run is not None and fd.n_runs >= 2:
        rows: dict[str, list[np.ndarray]] = {n: [] for n in values}
        for i in range(fd.n_runs):
            one = single_run(fd, i)
            v, _ = _split({**closed_loop_dfs(one),
                           **open_loop_dfs(one, interpolation=interpolation, normalise=normalise)})
            for n in values:
                rows[n].append(v[n])
        pr = fd.per_run
        rho = {s: snr_weights(pr[s]["u"], fd.k[s], pr["n"]["u"], fd.k["n"]) for s in ("t", "d") if fd.k[s].size}
        for n in values:
            per_run[n] = np.array(rows[n])
            sigma[n], spread[n] = df_spread(per_run[n], rho[n[-1]])
    return DescribingFunctions(omega, values, extrap, per_run, sigma, spread, interpolation, normalise)
