"""Describing functions (DFs) from frequency data, and their spread over runs.

* Closed loop (Paper II Sec. III): ``H_cl,t = X/F_t`` at ω_t, ``H_cl,d = X/F_d`` at ω_d
  (:attr:`FrequencyData.H_cl_t`, :attr:`FrequencyData.H_cl_d`: the one place they are
  formed).
* Open loops used for crossover: ``H_ol,t = X/E`` at ω_t and
  ``H_ol,d = −U/(U + F_d)`` (= ``H_ox·H_ce``) at ω_d.
* Subsystem DFs ``H_ot``, ``H_ox`` at ω_t ∪ ω_d by the multi-loop Fourier-coefficient
  method (Prelim. Eqs. 2.1–2.4), :func:`hoid.frequency.multiloop.multiloop_fc` (linear or
  polar interpolation; end points, which need extrapolation, are held constant and
  flagged).

Option ``normalise`` (default True; measured in ``docs/analysis.md``): before the other
set's coefficients are interpolated, every set is divided by the forcing coefficient of
its own set (ω_t rows by ``F_t``, ω_d rows by ``F_d``).  Scaling a row of Eq. 2.2 leaves
Eqs. 2.3–2.4 unchanged, but the quotients ``X/F_d, U/F_d`` are smooth closed-loop
responses of ω, whereas the raw coefficients carry each sine's random phase, so their
interpolation mixes neighbouring points with random complex weights.  It also makes
the DFs independent of the target-phase rotation of :func:`average_runs`, so a run's
DFs are the same from its own coefficients and from the rotated per-run coefficients.
``normalise=False`` is the literal reading (interpolate the raw coefficients).

The DF spread (Paper II Eqs. 10–11), the suite's one definition, used by subject
reports and studies alike::

    σ_k = sqrt(Σ_i ρ_i,k |Ĥ_i,k − μ̂_k|² / N_runs),      μ_σ = (1/N_DF) Σ_k σ_k

with ``Ĥ_i`` the DF of run i alone, ``μ̂_k`` the plain mean of the per-run DFs,
``ρ_i,k = 1 − Ŝ_uu,n/S_uu`` of run i at ω_k (:func:`hoid.frequency.spread.snr_weights`), the
complex difference taken as a squared magnitude (as for Eqs. 13–14; data/README.md,
"Known inconsistencies"), computed by :func:`hoid.frequency.spread.df_spread`.  The frequencies
of the average (``N_DF`` "estimated data points of the describing function"):

* ``H_cl_t``, ``H_ol_t``: ω_t; ``H_cl_d``, ``H_ol_d``: ω_d;
* ``H_ot``, ``H_ox``: ω_t ∪ ω_d pooled (the multi-loop FC estimates each subsystem DF at
  the 2N_f frequencies, Paper II Eq. 5), **without** the outer points that need
  extrapolation: those are not estimates of the DF (OLDF gives them weight 0, Prelim.
  Sec. 7.3.4), and their held-constant values would dominate the spread.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, Mapping

import numpy as np

from hoid.errors import DataError, check_option
from hoid.frequency.data import SETS, SIGNALS, FrequencyData
from hoid.frequency.multiloop import multiloop_fc
from hoid.frequency.response import FrequencyResponse
from hoid.frequency.spread import df_spread, snr_weights

__all__ = ["INTERPOLATIONS", "SPREADS", "closed_loop_dfs", "open_loop_dfs", "single_run",
           "describing_functions", "DescribingFunctions"]

Interpolation = Literal["linear", "polar"]
INTERPOLATIONS: tuple[str, ...] = ("linear", "polar")
#: The DFs whose spread μ_σ is reported (see the module docstring for their frequencies).
SPREADS: tuple[str, ...] = ("H_cl_t", "H_cl_d", "H_ol_t", "H_ol_d", "H_ot", "H_ox")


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
    out = {"H_cl_t": fd.H_cl_t}
    if fd.has_disturbance:
        out["H_cl_d"] = fd.H_cl_d
    return out


def open_loop_dfs(fd: FrequencyData, *, interpolation: Interpolation = "linear",
                  normalise: bool = True) -> dict[str, np.ndarray]:
    """Open loops and multi-loop FC subsystem DFs of (averaged or single-run) data.

    Returns ``H_ol_t`` (ω_t) and, with a disturbance, ``H_ol_d`` (ω_d) and ``H_ot``,
    ``H_ox`` at ω_t ∪ ω_d (sorted) with ``extrapolated`` (bool flags of the points that
    needed extrapolation).
    """
    check_option("interpolation", interpolation, INTERPOLATIONS)
    c = fd.coefs
    out = {"H_ol_t": c["t"]["x"] / c["t"]["e"]}
    if not fd.has_disturbance:
        return out
    out["H_ol_d"] = -c["d"]["u"] / (c["d"]["u"] + c["d"]["f_d"])
    _, out["H_ot"], out["H_ox"], w = multiloop_fc(fd, interpolation, normalise=normalise)
    out["extrapolated"] = w == 0
    return out


def _dfs(fd: FrequencyData, interpolation: Interpolation, normalise: bool) -> dict[str, np.ndarray]:
    return {**closed_loop_dfs(fd), **open_loop_dfs(fd, interpolation=interpolation, normalise=normalise)}


@dataclass(frozen=True)
class DescribingFunctions:
    """All DFs of one condition.

    Attributes
    ----------
    responses : mapping name → FrequencyResponse
        The DFs of the run-averaged data (``n_runs`` = the runs averaged).  Names:
        ``H_cl_t``, ``H_ol_t`` (ω_t), ``H_cl_d``, ``H_ol_d`` (ω_d), ``H_ot``, ``H_ox``
        (ω_t ∪ ω_d, sorted).
    per_run : mapping name → FrequencyResponse
        The DFs of each run alone (values of shape (n_runs, n)); empty with < 2 runs.
    extrapolated : ndarray of bool
        Points of ``H_ot``/``H_ox`` that needed extrapolation (empty without them).
    sigma : mapping name → ndarray
        σ_k of Eq. 10 at the frequencies of the spread (module docstring).
    spread : mapping name → float
        μ_σ of Eq. 11; NaN with fewer than 2 runs.
    set_omega : mapping set → ndarray
        ω_t (``"t"``) and ω_d (``"d"``), rad/s, to split a DF by frequency set.
    """

    responses: Mapping[str, FrequencyResponse]
    per_run: Mapping[str, FrequencyResponse] = field(default_factory=dict)
    extrapolated: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    sigma: Mapping[str, np.ndarray] = field(default_factory=dict)
    spread: Mapping[str, float] = field(default_factory=dict)
    interpolation: str = "linear"
    normalise: bool = True
    set_omega: Mapping[str, np.ndarray] = field(default_factory=dict)

    @property
    def names(self) -> tuple[str, ...]:
        """The DFs these data give."""
        return tuple(self.responses)

    def response(self, name: str) -> FrequencyResponse:
        """DF ``name`` of the run-averaged data."""
        if name not in self.responses:
            if name in ("H_ot", "H_ox"):
                raise DataError(f"{name} needs a disturbance (multi-loop FC); these data have none")
            raise DataError(f"no describing function {name!r}; these data have {', '.join(self.responses)}")
        return self.responses[name]

    def at_set(self, name: str, which: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        """``(omega, H, extrapolated, per_run)`` of DF ``name`` at the frequencies of set
        ``which`` ("t" or "d"); ``per_run`` is None without per-run DFs."""
        r = self.response(name)
        m = np.isin(r.omega, self.set_omega.get(which, np.zeros(0)))
        ex = self.extrapolated if name in ("H_ot", "H_ox") and self.extrapolated.size else np.zeros(len(r), bool)
        pr = self.per_run.get(name)
        return r.omega[m], r.H[m], ex[m], (pr.H[:, m] if pr is not None else None)

    def sigma_at(self, name: str) -> np.ndarray:
        """σ_k of ``name`` at every frequency of its response; NaN where no σ_k is
        defined (fewer than 2 runs, or an extrapolated point left out of the spread)."""
        out = np.full(len(self.response(name)), np.nan)
        if name in self.sigma:
            out[self.spread_mask(name)] = self.sigma[name]
        return out

    def spread_mask(self, name: str) -> np.ndarray:
        """The frequencies of ``name`` that enter its spread (bool, one per frequency)."""
        n = len(self.response(name))
        if name in ("H_ot", "H_ox") and self.extrapolated.size:
            return ~self.extrapolated
        return np.ones(n, bool)


def describing_functions(fd: FrequencyData, *, interpolation: Interpolation = "linear",
                         normalise: bool = True) -> DescribingFunctions:
    """Closed/open-loop DFs of averaged data with their per-run spreads (Eqs. 10–11)."""
    avg = _dfs(fd, interpolation, normalise)
    extrap = avg.pop("extrapolated", np.zeros(0, bool))
    w_ol = np.sort(np.concatenate([fd.omega_t, fd.omega_d]))
    omega = {"H_cl_t": fd.omega_t, "H_ol_t": fd.omega_t, "H_cl_d": fd.omega_d, "H_ol_d": fd.omega_d,
             "H_ot": w_ol, "H_ox": w_ol}
    responses = {n: FrequencyResponse(omega[n], v, n, fd.n_runs) for n, v in avg.items()}
    sets = {"t": fd.omega_t, "d": fd.omega_d}
    out = DescribingFunctions(responses, extrapolated=extrap, spread={n: float("nan") for n in avg},
                              interpolation=interpolation, normalise=normalise, set_omega=sets)
    if fd.per_run is None or fd.n_runs < 2:
        return out
    runs = [_dfs(single_run(fd, i), interpolation, normalise) for i in range(fd.n_runs)]
    per_run = {n: FrequencyResponse(omega[n], np.array([r[n] for r in runs]), n, 1) for n in avg}
    pr = fd.per_run
    rho = {s: snr_weights(pr[s]["u"], fd.k[s], pr["n"]["u"], fd.k["n"]) for s in ("t", "d") if fd.k[s].size}
    if "d" in rho:
        order = np.argsort(np.concatenate([fd.omega_t, fd.omega_d]), kind="stable")
        rho["td"] = np.concatenate([rho["t"], rho["d"]], axis=1)[:, order]
    sigma, spread = {}, {}
    for n in avg:
        keep = out.spread_mask(n)
        weights = rho["td" if n in ("H_ot", "H_ox") else n[-1]]
        sigma[n], spread[n] = df_spread(per_run[n].H[:, keep], weights[:, keep])
    return DescribingFunctions(responses, per_run, extrap, sigma, spread, interpolation, normalise, sets)
