"""Reference scenarios for tests and the benchmark: the Paper II forcing and parameters.

Forcing: the shipped ``bentinck2020`` set (data/forcing/bentinck2020.toml; Paper II
Sec. IV-B1: N_f = 10 sines per multisine on a 120 s base period, 5 target phase
realisations), the same set the experiment protocol and the studies use.  Parameters:
Paper II Table II as shipped in data/reference/paper2_table2.toml.  The DI plant gain is
5/s² (App. Table 5.1, the preliminary report, van der El et al.); Paper II Table II
prints 1.5, see data/README.md, "Known inconsistencies".  With 5 the target crossover is near 2.5 rad/s.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from hoid.models.operator import PreviewModel
from hoid.models.plants import double_integrator, single_integrator
from hoid.models.plants import PLANT_GAIN

__all__ = ["BASE_PERIOD", "paper2_forcing", "reference_case", "REFERENCE_PARAMETERS"]


@lru_cache(maxsize=1)
def _forcing():
    from hoid.forcing import load_forcing

    return load_forcing("bentinck2020")


@lru_cache(maxsize=1)
def _table_parameters() -> dict[str, dict[str, float]]:
    from hoid.reference import condition

    return {k: dict(condition("paper2_table2", k).params) for k in ("SI", "DI")}


def __getattr__(name: str):
    # read on first use, not at import: BASE_PERIOD (s) of the forcing set and
    # REFERENCE_PARAMETERS, Paper II Table II (data/reference/paper2_table2.toml)
    if name == "BASE_PERIOD":
        return float(_forcing().targets[0].base_period)
    if name == "REFERENCE_PARAMETERS":
        return _table_parameters()
    raise AttributeError(f"module 'hoid.nm.scenarios' has no attribute {name!r}")


def paper2_forcing(n_targets: int = 1):
    """``(targets, disturbance)``: the first ``n_targets`` target realisations of the
    ``bentinck2020`` set (σ 0.5 inch) and its disturbance (σ 0.2 inch)."""
    fs = _forcing()
    if not 1 <= n_targets <= fs.n_realisations:
        from hoid.errors import ParameterError

        raise ParameterError(f"n_targets={n_targets!r}; the bentinck2020 set has "
                             f"{fs.n_realisations} target realisations")
    return list(fs.targets[:n_targets]), fs.disturbance


def reference_case(plant_kind: str = "DI"):
    """``(plant, model, theta)`` of Paper II Table II for "SI" or "DI" (2 s preview)."""
    plant = single_integrator(PLANT_GAIN["SI"]) if plant_kind == "SI" else double_integrator(PLANT_GAIN["DI"])
    model = PreviewModel(plant_kind, "preview")
    return plant, model, model.vector(_table_parameters()[plant_kind])


def noiseless_data(plant_kind: str = "DI", *, disturbance: bool = True, theta=None):
    """Exact frequency data (``simulate_frequency``) of the reference case, 2 s preview."""
    from hoid.simulate import simulate_frequency

    plant, model, theta0 = reference_case(plant_kind)
    theta = theta0 if theta is None else np.asarray(theta, dtype=float)
    (ft,), fd = paper2_forcing(1)
    return simulate_frequency(plant, model, theta, ft, fd if disturbance else None, preview_time=2.0)


def noisy_data(plant_kind: str = "DI", noise_ratio: float = 0.5, *, seed: int = 0, n_runs: int = 5,
               disturbance: bool = True, omega_max: float = 20.0):
    """Time-domain simulated, phase-corrected average of ``n_runs`` runs with remnant."""
    from hoid.models.remnant import RemnantSpec
    from hoid.simulate import simulate_runs

    plant, model, theta = reference_case(plant_kind)
    targets, fd = paper2_forcing(n_runs)
    return simulate_runs(plant, model, theta, targets, fd if disturbance else None,
                         remnant=RemnantSpec(noise_ratio), seed=seed, preview_time=2.0,
                         omega_max=omega_max)
