"""Simulated subjects written as real run files (for tests, benchmarks and demos).

Runs are simulated by :func:`hoid.simulate.simulate_time` (the virtual operator with
remnant at a requested noise ratio) and written with :func:`experiment.runfile.write_run`,
so the analysis reads them exactly like recorded runs.  The conditions follow Paper II
Sec. IV-C: SI or DI plant, target only or target + disturbance; the operator parameters
are Paper II Table II (SI: 1.5/s; DI: 5/s², see data/README.md, "Known inconsistencies", on the DI gain).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from experiment.runfile import run_filename, write_run
from hoid.forcing import ForcingSet, load_forcing
from hoid.models.operator import PreviewModel
from hoid.models.plants import PLANT_GAIN, ControlledElement, double_integrator, single_integrator
from hoid.models.remnant import RemnantSpec
from hoid.simulate import simulate_time

__all__ = ["SimCondition", "PAPER2_CONDITIONS", "write_simulated_subject", "PAPER2_THETA"]

def _paper2_theta() -> dict[str, dict[str, float]]:
    # Paper II Table II operator parameters (preview, τ_p = 2 s), data/reference/paper2_table2.toml
    from hoid.reference import parameter_set

    return {kind: dict(parameter_set("paper2_table2", kind)) for kind in ("SI", "DI")}


def _paper2_conditions() -> tuple["SimCondition", ...]:
    theta = _paper2_theta()
    si, di = single_integrator(PLANT_GAIN["SI"]), double_integrator(PLANT_GAIN["DI"])
    return (SimCondition("SI-ft", si, False, 0.3, theta["SI"]),
            SimCondition("SI-ftfd", si, True, 0.3, theta["SI"]),
            SimCondition("DI-ft", di, False, 0.6, theta["DI"]),
            SimCondition("DI-ftfd", di, True, 0.6, theta["DI"]))


def __getattr__(name: str):
    # PAPER2_THETA (Paper II Table II) and PAPER2_CONDITIONS are read from data/reference
    # on first use, never at import (PEP 562)
    if name == "PAPER2_THETA":
        return _paper2_theta()
    if name == "PAPER2_CONDITIONS":
        return _paper2_conditions()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


@dataclass(frozen=True)
class SimCondition:
    """One simulated condition: name, plant, disturbance on/off, noise ratio."""

    name: str
    plant: ControlledElement
    disturbance: bool
    noise_ratio: float
    theta: Mapping[str, float]

    @property
    def model(self) -> PreviewModel:
        return PreviewModel(self.plant.kind, "preview")


def _forcing_meta(ms, name: str, realisation: int | None, run_in: float = 0.0) -> dict[str, Any]:
    h = np.asarray(ms.harmonics)
    omega = 2 * np.pi * h / ms.base_period
    # the simulation starts the forcing's base period at the end of the run-in; the
    # run file declares the phases at the run's t = 0 (docs/run-format.md), as the
    # experiment records them, so that f_t is the declared sum of sines
    phase = np.angle(np.exp(1j * (np.asarray(ms.phases, float) - omega * run_in)))
    return {"name": name, "harmonics": h.tolist(),
            "omega": omega.tolist(),
            "amplitude": np.asarray(ms.amplitudes).tolist(), "phase": phase.tolist(),
            "base_period": float(ms.base_period), "realisation": realisation, "source": ms.to_dict()}


def write_simulated_subject(folder: str | Path, subject: str, *,
                            conditions: Sequence[SimCondition] | None = None,
                            forcing: ForcingSet | str = "bentinck2020", n_runs: int = 5,
                            seed: int = 0, fs: float = 100.0, run_in: float = 8.0,
                            preview_time: float = 2.0, manifest: bool = True,
                            theta_scale: Mapping[str, float] | None = None) -> list[Path]:
    """Simulate ``n_runs`` measurement runs per condition and write them as run files.

    Parameters
    ----------
    folder : path
        Subject folder to create (``DATA_DIR/<subject>``); existing run files are never
        overwritten (``write_run`` refuses).
    subject : str
    conditions : sequence of SimCondition
    forcing : ForcingSet or name
        Target realisation r (1..n_runs) is used for run r of each condition.
    n_runs : int
    seed : int
        Seed of the remnant noise (each run gets its own child stream).
    theta_scale : mapping, optional
        Multiplicative factors on parameters (to make subjects differ).
    manifest : bool
        Also write a minimal ``session.json`` listing the measurement runs.

    Returns
    -------
    list of Path
        The run files written.
    """
    if conditions is None:
        conditions = _paper2_conditions()
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    fset = load_forcing(forcing) if isinstance(forcing, str) else forcing
    if n_runs > fset.n_realisations:
        raise ValueError(f"n_runs={n_runs} exceeds the {fset.n_realisations} target realisations "
                         f"of forcing set {fset.name!r}")
    seeds = np.random.SeedSequence(seed).spawn(len(conditions) * n_runs)
    paths: list[Path] = []
    manifest_conditions: dict[str, Any] = {}
    runs_meta: list[dict[str, Any]] = []
    index = 0
    for ci, cond in enumerate(conditions):
        theta = dict(cond.theta)
        for k, f in (theta_scale or {}).items():
            if k in theta:
                theta[k] *= f
        dist = fset.disturbance if cond.disturbance else None
        files = []
        for r in range(1, n_runs + 1):
            index += 1
            run = simulate_time(cond.plant, cond.model, theta, fset.target(r), dist, fs=fs,
                                run_in=run_in, remnant=RemnantSpec(cond.noise_ratio),
                                seed=np.random.default_rng(seeds[index - 1]),
                                preview_time=preview_time)
            n = len(run.t)
            cols = {"k": np.arange(n), "t": np.arange(n) / fs, "f_t": run.f_t, "f_d": run.f_d,
                    "u": run.u, "x": run.x, "e": run.e, "raw": run.u,
                    "t_wall": np.arange(n) / fs, "lateness": np.zeros(n)}
            meta = {
                "subject": subject, "session": f"{subject}-sim", "run_index": index,
                "condition_run_index": r, "phase": "measurement", "status": "complete",
                "protocol": {"name": "simulated", "sha256": None, "path": None},
                "condition": {"name": cond.name, "index": ci, "label": cond.name,
                              "disturbance": cond.disturbance, "display": "preview"},
                "plant": cond.plant.to_dict(), "preview_time": preview_time,
                "display_mode": "preview",
                "forcing": {"target": _forcing_meta(fset.target(r), fset.name, r, run_in),
                            "disturbance": _forcing_meta(dist, fset.name, None, run_in)
                            if dist else None},
                "fs": fs, "run_in": run_in, "measurement": fset.base_period,
                "duration": run_in + fset.base_period,
                "input": {"kind": "virtual", "virtual": {"model": repr(cond.model), "parameters": theta,
                                                         "noise_ratio": cond.noise_ratio,
                                                         "noise_ratio_exact": run.noise_ratio_exact}},
                "extra": {"simulated": True, "noise_ratio_exact": run.noise_ratio_exact},
            }
            name = run_filename(subject, cond.name, "measurement", index)
            paths.append(write_run(folder / name, cols, meta))
            files.append(name)
            runs_meta.append({"run_index": index, "condition": cond.name, "phase": "measurement",
                              "file": name, "status": "complete"})
        manifest_conditions[cond.name] = {"done": True, "measurement_runs": files}
    if manifest:
        data = {"format": "manctl-session", "version": 1, "subject": subject,
                "session": f"{subject}-sim", "plan": {"order": [c.name for c in conditions]},
                "conditions": manifest_conditions, "runs": runs_meta}
        (folder / "session.json").write_text(json.dumps(data, indent=1))
    return paths
