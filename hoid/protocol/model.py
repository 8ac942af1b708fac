"""The protocol model: immutable value types of run timing, training rule, session
plan, condition order, conditions and the protocol itself (see :mod:`hoid.protocol`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from types import MappingProxyType
from typing import Any, Literal, Mapping, Sequence

import numpy as np

from hoid.errors import ParameterError, ProtocolError
from hoid.forcing import ForcingSet, Multisine, plant_input_disturbance
from hoid.latin import is_carryover_balanced, subject_row
from hoid.models.plants import ControlledElement
from hoid.models.remnant import DEFAULT_T_LR  # noqa: F401 (part of hoid.protocol's interface)
from hoid.reference import PARAMETER_NAMES

#: longest run a protocol may ask for, s (one hour; the thesis' runs are 128 s)
MAX_RUN_S = 3600.0


DISPLAYS: tuple[str, ...] = ("preview", "pursuit", "compensatory")
#: operator keys of a condition: model parameters + remnant noise ratio σ²_un/σ²_u and lag T_lr (s)
OPERATOR_KEYS: tuple[str, ...] = PARAMETER_NAMES + ("noise_ratio", "T_lr")
_REMNANT_KEYS = ("noise_ratio", "T_lr")


# ---------------------------------------------------------------------------- value types
@dataclass(frozen=True)
class RunTiming:
    """Timing of one run.

    Attributes
    ----------
    duration : float
        Run length in s (default 128).
    run_in : float
        Leading part not analysed, s (default 8).
    measurement : float
        Analysed part after the run-in, s (default 120); an integer number of base
        periods of every forcing function used (checked by the loader).
    fs : float
        Sample rate in Hz (default 100).
    max_missed_steps : int
        Timing limit of a real-time run: control-step slots allowed without their step,
        and steps allowed to share a slot (default 0: every step ran inside its own
        sample period ``[k/fs, (k+1)/fs)``).
    max_lateness_p99_ms : float
        Timing limit: 99th percentile of the steps' lateness against their absolute
        schedule, ms (default 5).  A run outside either limit is stored with status
        ``"timing"`` and is not analysed by default.
    """

    duration: float = 128.0
    run_in: float = 8.0
    measurement: float = 120.0
    fs: float = 100.0
    max_missed_steps: int = 0
    max_lateness_p99_ms: float = 5.0

    def __post_init__(self) -> None:
        for k in ("duration", "run_in", "measurement", "fs"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ParameterError(f"timing {k}={v!r} must be a finite number")
            object.__setattr__(self, k, float(v))
        if self.fs <= 0:
            raise ParameterError(f"timing fs={self.fs!r} Hz must be > 0")
        m = self.max_missed_steps
        if isinstance(m, bool) or not isinstance(m, int) or m < 0:
            raise ParameterError(f"timing max_missed_steps={m!r} must be an integer >= 0")
        p99 = self.max_lateness_p99_ms
        if isinstance(p99, bool) or not isinstance(p99, (int, float)) or not math.isfinite(p99) \
                or p99 <= 0:
            raise ParameterError(f"timing max_lateness_p99_ms={p99!r} must be a number > 0 (ms)")
        object.__setattr__(self, "max_lateness_p99_ms", float(p99))
        if self.run_in < 0:
            raise ParameterError(f"timing run_in={self.run_in!r} s must be >= 0")
        if self.measurement <= 0 or self.duration <= 0:
            raise ParameterError(f"timing duration={self.duration!r} s and measurement={self.measurement!r} s "
                                 "must be > 0")
        if self.duration > MAX_RUN_S:  # the run's arrays are allocated up front
            raise ParameterError(f"timing duration={self.duration:g} s exceeds the longest run "
                                 f"allowed, {MAX_RUN_S:g} s")
        if self.run_in + self.measurement > self.duration + 1e-9:
            raise ParameterError(
                f"timing run_in + measurement = {self.run_in + self.measurement:g} s exceeds "
                f"duration={self.duration:g} s; need run_in + measurement <= duration")
        for k in ("duration", "run_in", "measurement"):
            n = getattr(self, k) * self.fs
            if abs(n - round(n)) > 1e-6:
                raise ParameterError(f"timing {k}={getattr(self, k):g} s at fs={self.fs:g} Hz is {n:g} samples; "
                                     "it must be a whole number of samples")

    @property
    def n_samples(self) -> int:
        """Samples per run."""
        return round(self.duration * self.fs)

    @property
    def n_run_in(self) -> int:
        return round(self.run_in * self.fs)

    @property
    def n_measurement(self) -> int:
        return round(self.measurement * self.fs)

    @property
    def measurement_slice(self) -> slice:
        """Index range of the measurement part in a run's samples."""
        return slice(self.n_run_in, self.n_run_in + self.n_measurement)

    def to_dict(self) -> dict[str, float]:
        return {"duration": self.duration, "run_in": self.run_in, "measurement": self.measurement, "fs": self.fs,
                **self.limits()}

    def limits(self) -> dict[str, float]:
        """The timing limits of a real-time run (``max_missed_steps``, ``max_lateness_p99_ms``)."""
        return {"max_missed_steps": self.max_missed_steps, "max_lateness_p99_ms": self.max_lateness_p99_ms}


@dataclass(frozen=True)
class TrainingRule:
    """When training runs of a condition end (App. 6.2; Paper II Sec. IV-C2).

    Runs continue until at least ``min_runs`` runs are done and the last ``window``
    runs are steady: for each of var(e) and var(u) the coefficient of variation (sample
    standard deviation / mean) over the window is at most ``tolerance``; or until
    ``max_runs``.  The thesis gives no number for "steady": 0.15 is this project's
    default.
    """

    window: int = 5
    tolerance: float = 0.15
    min_runs: int = 6
    max_runs: int = 20

    def __post_init__(self) -> None:
        for k in ("window", "min_runs", "max_runs"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ParameterError(f"training {k}={v!r} must be an integer >= 1")
        if not (isinstance(self.tolerance, (int, float)) and not isinstance(self.tolerance, bool)
                and math.isfinite(self.tolerance) and self.tolerance > 0):
            raise ParameterError(f"training tolerance={self.tolerance!r} must be a number > 0 "
                                 "(coefficient of variation)")
        if self.window < 2:
            raise ParameterError(f"training window={self.window} must be >= 2 (a coefficient of "
                                 "variation needs two runs)")
        if not self.window <= self.min_runs <= self.max_runs:
            raise ParameterError(f"training needs window <= min_runs <= max_runs, got window={self.window}, "
                                 f"min_runs={self.min_runs}, max_runs={self.max_runs}")

    def cv(self, values: Sequence[float]) -> float:
        """Coefficient of variation (sample standard deviation / mean) of the last
        ``window`` values; inf when fewer than two are given or their mean is not > 0."""
        w = np.asarray(values[-self.window:], dtype=float)
        if w.size < 2:
            return math.inf
        m = float(np.mean(w))
        if not m > 0:
            return math.inf
        return float(np.std(w, ddof=1)) / m

    def is_steady(self, var_e: Sequence[float], var_u: Sequence[float]) -> bool:
        """Whether the last ``window`` runs (histories of var(e), var(u), inch²) are steady."""
        if len(var_e) != len(var_u):
            raise ParameterError(f"var_e and var_u histories differ in length ({len(var_e)} vs {len(var_u)})")
        if len(var_e) < self.window:
            return False
        return all(not self.cv(h) > self.tolerance for h in (var_e, var_u))

    def finished(self, var_e: Sequence[float], var_u: Sequence[float]) -> bool:
        """Whether a condition is done after ``len(var_e)`` runs (steady or ``max_runs``)."""
        n = len(var_e)
        return n >= self.max_runs or (n >= self.min_runs and self.is_steady(var_e, var_u))

    def to_dict(self) -> dict[str, float]:
        return {"window": self.window, "tolerance": self.tolerance, "min_runs": self.min_runs,
                "max_runs": self.max_runs}


@dataclass(frozen=True)
class SessionPlan:
    """Session structure: familiarisation runs per condition, training rule, the number of
    measurement runs (the last steady runs of a condition), breaks."""

    familiarisation_runs: int = 1
    training: TrainingRule = field(default_factory=TrainingRule)
    measurement_runs: int = 5
    break_every: int = 2
    break_s: float = 600.0

    def __post_init__(self) -> None:
        for k in ("familiarisation_runs", "measurement_runs", "break_every"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < (0 if k != "measurement_runs" else 1):
                raise ParameterError(f"session {k}={v!r} must be an integer >= {0 if k != 'measurement_runs' else 1}")
        if isinstance(self.break_s, bool) or not isinstance(self.break_s, (int, float)) or not self.break_s >= 0:
            raise ParameterError(f"session break_s={self.break_s!r} must be a number >= 0 (s)")
        if self.measurement_runs > self.training.window:
            raise ParameterError(f"session measurement_runs={self.measurement_runs} exceeds the training window "
                                 f"{self.training.window}; the measurement runs are the last steady runs")

    def to_dict(self) -> dict[str, Any]:
        return {"familiarisation_runs": self.familiarisation_runs, "training": self.training.to_dict(),
                "measurement_runs": self.measurement_runs, "break_every": self.break_every, "break_s": self.break_s}


@dataclass(frozen=True)
class ConditionOrder:
    """Condition order per subject: rows of condition ids.

    ``kind="williams"``: generated by :func:`hoid.latin.williams_square` over the
    protocol's conditions in file order; ``kind="table"``: an explicit table.  Subject
    ``k`` (``"S03"`` → 3) gets row ``(k − 1) mod n_rows`` (:func:`hoid.latin.subject_row`).
    """

    kind: Literal["williams", "table"]
    table: tuple[tuple[str, ...], ...]
    note: str = ""

    @property
    def n_rows(self) -> int:
        return len(self.table)

    @property
    def carryover_balanced(self) -> bool:
        return is_carryover_balanced(self.table)

    def order_for(self, subject_id: int | str) -> tuple[str, ...]:
        """Condition ids in presentation order for a subject."""
        return self.table[subject_row(subject_id, self.n_rows)]

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "table": [list(r) for r in self.table], "note": self.note}


@dataclass(frozen=True)
class Condition:
    """One experimental condition.

    Attributes
    ----------
    id, label : str
    plant : ControlledElement
    preview_time : float
        s (0 for pursuit and compensatory displays).
    display : {"preview", "pursuit", "compensatory"}
    forcing : str
        Name of the forcing set (key of ``Protocol.forcing``).
    target_realisations : tuple of int
        1-based target realisations used in this condition.
    disturbance : bool
        Whether the disturbance f_d is switched on.
    operator : mapping
        Reference operator parameters (names of :mod:`hoid.models.operator`) plus
        ``noise_ratio`` (σ²_un/σ²_u) and ``T_lr`` (remnant lag, s).
    disturbance_scaling : {"plant_input", "output_equivalent"}
        Meaning of the forcing set's disturbance (see the module docstring).
    """

    id: str
    label: str
    plant: ControlledElement
    preview_time: float
    display: str
    forcing: str
    target_realisations: tuple[int, ...]
    disturbance: bool
    operator: Mapping[str, float]
    notes: str = ""
    disturbance_scaling: str = "plant_input"

    # the operator table is a read-only mapping view, which pickle cannot store: sessions
    # send conditions to their control process
    def __getstate__(self) -> dict[str, Any]:
        return {f.name: (dict(getattr(self, f.name)) if f.name == "operator" else getattr(self, f.name))
                for f in fields(self)}

    def __setstate__(self, state: Mapping[str, Any]) -> None:
        for k, v in state.items():
            object.__setattr__(self, k, MappingProxyType(dict(v)) if k == "operator" else v)

    @property
    def noise_ratio(self) -> float:
        return self.operator["noise_ratio"]

    @property
    def T_lr(self) -> float:
        """Remnant lag-time constant (s)."""
        return self.operator["T_lr"]

    @property
    def model_params(self) -> dict[str, float]:
        """Operator model parameters without the remnant keys."""
        return {k: v for k, v in self.operator.items() if k not in _REMNANT_KEYS}

    def to_dict(self) -> dict[str, Any]:
        return {"id": self.id, "label": self.label, "plant": self.plant.to_dict(), "preview_time": self.preview_time,
                "display": self.display, "forcing": self.forcing,
                "target_realisations": list(self.target_realisations), "disturbance": self.disturbance,
                "disturbance_scaling": self.disturbance_scaling,
                "operator": dict(self.operator), "notes": self.notes}


@dataclass(frozen=True)
class Protocol:
    """A validated experiment protocol (immutable)."""

    name: str
    path: Path
    content_hash: str
    description: str
    source: str
    notes: tuple[str, ...]
    conditions: tuple[Condition, ...]
    timing: RunTiming
    session: SessionPlan
    order: ConditionOrder
    forcing: Mapping[str, ForcingSet]
    instructions: Mapping[str, tuple[str, ...]] = field(default_factory=lambda: MappingProxyType({}))

    @property
    def condition_ids(self) -> tuple[str, ...]:
        return tuple(c.id for c in self.conditions)

    def condition(self, cid: str) -> Condition:
        """The condition with id ``cid``."""
        for c in self.conditions:
            if c.id == cid:
                return c
        raise ProtocolError(f"{self.path}: no condition {cid!r}; conditions: {', '.join(self.condition_ids)}")

    def order_for(self, subject_id: int | str) -> tuple[Condition, ...]:
        """Conditions in presentation order for a subject."""
        return tuple(self.condition(c) for c in self.order.order_for(subject_id))

    def forcing_for(self, cond: Condition | str) -> ForcingSet:
        """The forcing set of a condition."""
        c = self.condition(cond) if isinstance(cond, str) else cond
        return self.forcing[c.forcing]

    def disturbance_for(self, cond: Condition | str) -> Multisine | None:
        """The disturbance that enters the plant input in this condition (None if off)."""
        c = self.condition(cond) if isinstance(cond, str) else cond
        if not c.disturbance:
            return None
        fd = self.forcing[c.forcing].disturbance
        if c.disturbance_scaling == "output_equivalent":
            return plant_input_disturbance(fd, c.plant)
        return fd

    def to_dict(self) -> dict[str, Any]:
        """JSON-able description (session manifest / run-file metadata)."""
        return {"name": self.name, "path": str(self.path), "content_hash": self.content_hash,
                "description": self.description, "source": self.source, "notes": list(self.notes),
                "timing": self.timing.to_dict(), "session": self.session.to_dict(), "order": self.order.to_dict(),
                "conditions": [c.to_dict() for c in self.conditions],
                "forcing": {k: v.to_dict() for k, v in self.forcing.items()}}
