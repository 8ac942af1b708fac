"""Where a study's cells come from: the reference tables of the thesis or an experiment
protocol (its plants, forcing set, disturbance scaling, sampling and run-in)."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Mapping, Sequence

from hoid.errors import ParameterError
from hoid.models.remnant import DEFAULT_T_LR

__all__ = ["Cell", "reference_cells", "protocol_cells"]


@dataclass(frozen=True)
class Cell:
    """One condition of a study: plant, reference parameters and remnant level."""

    plant: str                 # "SI" or "DI"
    plant_gain: float
    noise_ratio: float         # sigma^2_un / sigma^2_u, in [0, 1)
    T_lr: float                # remnant lag, s
    params: Mapping[str, float]
    table: str                 # reference table the parameters came from
    preview_time: float = 2.0  # s

    @property
    def id(self) -> str:
        return f"{self.plant}_nr{self.noise_ratio:.2f}"

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["params"] = dict(self.params)
        return d


def _check_ratio(nr: float) -> None:
    if not 0.0 <= float(nr) < 1.0:
        raise ParameterError(f"noise ratio {nr!r} must be in [0, 1)")


def reference_cells(table: str, plants: Sequence[str], ratios: Sequence[float],
                    plant_gain: Mapping[str, float]) -> tuple[Cell, ...]:
    """One cell per plant × noise ratio with the parameters of a reference table
    (:func:`hoid.reference.condition`) and the plants' gains ``plant_gain``."""
    from hoid.reference import condition

    cells = []
    for p in plants:
        cond = condition(table, p)
        for nr in ratios:
            _check_ratio(nr)
            cells.append(Cell(p, float(plant_gain[p]), float(nr), DEFAULT_T_LR[p], dict(cond.params), table,
                              float(cond.preview_time or 2.0)))
    return tuple(cells)


def protocol_cells(protocol: str, plants: Sequence[str], ratios: Sequence[float],
                   di_gain: float | None, params_table: str | None = None
                   ) -> tuple[tuple[Cell, ...], dict[str, Any]]:
    """Cells and study set-up from an experiment protocol (see :func:`hoid.studies.spec.build_study`);
    ``params_table``: take the operator parameters from this reference table instead."""
    from hoid.protocol import load_protocol
    from hoid.reference import condition as ref_condition

    prot = load_protocol(protocol)
    cells = []
    forcing = scaling = None
    for p in plants:
        cands = [c for c in prot.conditions if c.plant.kind == p]
        if not cands:
            raise ParameterError(f"protocol {prot.name!r} has no condition with a {p} plant; "
                                 f"conditions: {', '.join(prot.condition_ids)}")
        cond = next((c for c in cands if c.disturbance), cands[0])
        forcing = forcing or cond.forcing
        scaling = scaling or cond.disturbance_scaling
        gain = float(cond.plant.num[-1])
        if p == "DI" and di_gain is not None:
            gain = float(di_gain)
        for nr in ratios:
            _check_ratio(nr)
            params, source = dict(cond.model_params), f"protocol:{prot.name}:{cond.id}"
            if params_table:
                params, source = dict(ref_condition(params_table, p).params), f"{source}+{params_table}"
            cells.append(Cell(p, gain, float(nr), float(cond.T_lr), params, source, float(cond.preview_time)))
    # forcing sets the study can load by name: shipped ones (inline sets are not)
    from hoid.forcing import available_forcing

    if forcing not in available_forcing():
        raise ParameterError(f"protocol {prot.name!r} uses forcing set {forcing!r}, which is not a "
                             f"shipped set; studies load shipped sets ({', '.join(available_forcing())})")
    setup = {"forcing": forcing, "disturbance_scaling": scaling, "fs": float(prot.timing.fs),
             "run_in": float(prot.timing.run_in), "protocol": prot.name,
             "protocol_hash": prot.content_hash}
    return tuple(cells), setup
