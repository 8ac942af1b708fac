"""What a session runs: a protocol's conditions with their forcing, its timing, session
plan and condition order.

The protocol model is :mod:`hoid.protocol`'s: :class:`SessionSpec` holds its
:class:`~hoid.protocol.RunTiming`, :class:`~hoid.protocol.SessionPlan` and
:class:`~hoid.protocol.ConditionOrder`, and each :class:`ConditionSpec` its
:class:`~hoid.protocol.Condition` with the forcing set and the plant-input disturbance
resolved.  :func:`experiment.protocol_adapter.spec_from_protocol` builds it; the
training rule is the protocol's, as :class:`SteadyRule` (a subclass adding the
session's gates and the decision screen's numbers).  Callers read the protocol types'
fields directly (``spec.timing.fs``, ``spec.plan.training``, ``cond.condition.id``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Literal, Mapping, Sequence

import numpy as np

from hoid.errors import ParameterError, ProtocolError
from hoid.forcing import ForcingSet, Multisine
from hoid.models.plants import ControlledElement
from hoid.protocol import Condition, ConditionOrder, RunTiming, SessionPlan, TrainingRule

__all__ = ["ConditionSpec", "SteadyRule", "SessionSpec", "forcing_meta"]


def forcing_meta(m: Multisine, name: str, realisation: int, source: Mapping[str, Any]) -> dict[str, Any]:
    """Self-contained description of one multisine for run metadata (docs/run-format.md)."""
    return {"name": name, "harmonics": list(map(int, m.harmonics)),
            "omega": m.omega.tolist(), "amplitude": list(map(float, m.amplitudes)),
            "phase": list(map(float, m.phases)), "base_period": float(m.base_period),
            "realisation": int(realisation), "source": dict(source)}


@dataclass(frozen=True)
class ConditionSpec:
    """One condition of a session: the protocol's :class:`hoid.protocol.Condition` with
    its forcing resolved.

    Callers read the condition's own fields from ``condition`` (``condition.id``,
    ``condition.plant``, ``condition.display``, ...); the protocol loader has checked
    them (display mode, preview time), and this type checks only what it adds: the
    target realisations exist in the forcing set, and a disturbance has its forcing.

    Parameters
    ----------
    condition : hoid.protocol.Condition
        The protocol's condition (id, label, plant, preview time, display, disturbance,
        target realisations, operator parameters).
    index : int
        Position of the condition in the protocol.
    forcing : hoid.forcing.ForcingSet
        The condition's forcing set (targets: one multisine per phase realisation).
    disturbance_input : Multisine, optional
        The disturbance that enters the plant input (the protocol's disturbance after
        its scaling, :meth:`hoid.protocol.Protocol.disturbance_for`); None when off.
    """

    condition: Condition
    index: int
    forcing: ForcingSet
    disturbance_input: Multisine | None = None

    def __post_init__(self) -> None:
        c = self.condition
        n = self.forcing.n_realisations
        bad = [r for r in c.target_realisations if not 1 <= r <= n]
        if bad or not c.target_realisations:
            raise ParameterError(f"condition {c.id!r}: realisations {list(c.target_realisations)} "
                                 f"must be in 1..{n}")
        if c.disturbance and self.disturbance_input is None:
            raise ParameterError(f"condition {c.id!r}: disturbance on but no disturbance "
                                 "forcing function given")

    @property
    def base_periods(self) -> tuple[float, ...]:
        """Base periods of the condition's forcing functions, s."""
        out = [float(self.forcing.targets[0].base_period)]
        if self.disturbance_input is not None:
            out.append(float(self.disturbance_input.base_period))
        return tuple(out)

    def target(self, realisation: int = 1) -> Multisine:
        """Target multisine of phase realisation ``realisation`` (1-based; checked by
        :meth:`hoid.forcing.ForcingSet.target`)."""
        return self.forcing.target(realisation)

    def forcing_meta(self, which: Literal["target", "disturbance"], realisation: int = 1) -> dict[str, Any]:
        """Run-metadata record of the target (of ``realisation``) or the disturbance."""
        fs = self.forcing
        if which == "target":
            return forcing_meta(self.target(realisation), f"{fs.name}:target", realisation,
                                {"set": fs.name, "which": "target", "source": fs.source})
        if self.disturbance_input is None:
            raise ParameterError(f"condition {self.condition.id!r} has no disturbance")
        return forcing_meta(self.disturbance_input, f"{fs.name}:disturbance", 1,
                            {"set": fs.name, "which": "disturbance",
                             "scaling": self.condition.disturbance_scaling, "source": fs.source})

    def meta(self) -> dict[str, Any]:
        """The condition's run-metadata record."""
        c = self.condition
        return {"name": c.id, "index": self.index, "label": c.label or c.id,
                "disturbance": bool(c.disturbance), "display": c.display}


@dataclass(frozen=True)
class SteadyRule(TrainingRule):
    """The protocol's training rule with the session's gates and the decision screen's
    numbers (Paper II Sec. IV-C2, App. 6.2).

    The thesis says only that runs were made "until steady performance (in terms of
    error- and control output variance) was reached for 5 consecutive runs" and "at
    least 6 runs".  The protocol's ``[session.training]`` table,
    :class:`hoid.protocol.TrainingRule`, makes that concrete and decides what "steady"
    is (:meth:`~hoid.protocol.TrainingRule.is_steady`, inherited unchanged: over the last
    ``window`` runs, the coefficient of variation of var(e) and of var(u) is at most
    ``tolerance``).  This subclass adds only:

    * :meth:`reached`, the session's gates: at least ``min_runs`` runs, and optionally
      (``trend_tol`` not None; no protocol key, off by default) a relative trend
      ``|b|·(window − 1)/mean`` of at most ``trend_tol``, where ``b`` is the
      least-squares slope per run -- it catches a window that is still improving;
    * :meth:`measures`, the numbers the researcher's decision screen shows.

    The last ``measurement_runs`` of the window are the measurement runs.  After
    ``max_runs`` complete runs without steadiness the researcher decides (accept the
    last runs or continue); unattended sessions accept them, flagged not steady.
    """

    trend_tol: float | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.trend_tol is not None and not self.trend_tol > 0:
            raise ParameterError(f"steady rule trend_tol={self.trend_tol!r} must be > 0 or None")

    @classmethod
    def from_training(cls, tr: TrainingRule) -> "SteadyRule":
        """The protocol's rule."""
        return cls(window=tr.window, tolerance=tr.tolerance, min_runs=tr.min_runs,
                   max_runs=tr.max_runs)

    def trend(self, values: Sequence[float]) -> float:
        """Relative trend ``|b|·(n − 1)/mean`` of the last ``window`` values (``b``: the
        least-squares slope per run, ``n`` values); inf for fewer than two values or a
        mean that is not > 0."""
        w = np.asarray(values[-self.window:], dtype=float)
        mean = w.mean() if w.size else math.nan
        if not mean > 0 or w.size < 2:
            return math.inf
        i = np.arange(w.size) - (w.size - 1) / 2
        slope = float(i @ (w - mean) / (i @ i))
        return float(abs(slope) * (w.size - 1) / mean)

    def measures(self, values: Sequence[float]) -> tuple[float, float]:
        """(coefficient of variation, relative trend) of the last ``window`` values."""
        return self.cv(values), self.trend(values)

    def reached(self, var_e: Sequence[float], var_u: Sequence[float]) -> bool:
        """Whether training of a condition ends as steady after these runs: at least
        ``min_runs`` runs, the protocol's :meth:`is_steady`, and the trend gate."""
        if len(var_e) < self.min_runs or not self.is_steady(var_e, var_u):
            return False
        if self.trend_tol is not None:
            return all(self.trend(v) <= self.trend_tol for v in (var_e, var_u))
        return True

    def to_dict(self) -> dict[str, Any]:
        return {**super().to_dict(), "trend_tol": self.trend_tol}


@dataclass(frozen=True)
class SessionSpec:
    """Everything a session needs from its protocol: the protocol's own timing, session
    plan and condition order (:mod:`hoid.protocol` types) and its conditions with their
    forcing resolved.

    ``order`` None: a Williams design over the conditions in protocol order.  The
    training and measurement runs of a condition cycle through its realisations
    (1-based); familiarisation runs use the first of them.  ``plan.training`` is the
    protocol's training rule as a :class:`SteadyRule`.
    """

    protocol_name: str
    protocol_sha256: str
    protocol_path: str | None
    conditions: tuple[ConditionSpec, ...]
    timing: RunTiming = field(default_factory=RunTiming)
    plan: SessionPlan = field(default_factory=lambda: SessionPlan(training=SteadyRule()))
    order: ConditionOrder | None = None
    countdown_s: float = 3.0
    instructions: Mapping[str, Sequence[str]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.conditions:
            raise ProtocolError(f"protocol {self.protocol_name!r} has no conditions")
        if not isinstance(self.plan.training, SteadyRule):
            object.__setattr__(self, "plan", replace(self.plan, training=SteadyRule.from_training(
                self.plan.training)))
        names = [c.condition.id for c in self.conditions]
        if len(set(names)) != len(names):
            raise ProtocolError(f"protocol {self.protocol_name!r}: condition names {names} "
                                "are not unique")
        if self.order is not None:
            for i, row in enumerate(self.order.table):
                if sorted(row) != sorted(names):
                    raise ProtocolError(
                        f"protocol {self.protocol_name!r}: order table row {i + 1} {list(row)} "
                        f"is not a permutation of the conditions {names}")

    def analysis_problems(self) -> list[str]:
        """Why analysis would refuse runs of this timing (empty when it would accept them).

        The same checks as the run-file reader of the analysis (``analysis.loading``):
        the measurement window is exactly one base period of every forcing function of
        every condition (run-in, measurement and run length are whole numbers of samples
        by :class:`hoid.protocol.RunTiming`).  Each entry is one line naming the value and
        what is allowed.
        """
        out: list[str] = []
        periods: dict[float, list[str]] = {}
        for c in self.conditions:
            for T in c.base_periods:
                periods.setdefault(T, [])
                if c.condition.id not in periods[T]:
                    periods[T].append(c.condition.id)
        for T, conds in periods.items():
            if abs(self.timing.measurement - T) > 1e-9 * T:
                out.append(f"measurement = {self.timing.measurement:g} s is not one base period of the "
                           f"forcing of condition(s) {', '.join(conds)}; allowed: {T:g} s "
                           "(analysis reads exactly one base period)")
        return out

    def condition(self, name: str) -> ConditionSpec:
        for c in self.conditions:
            if c.condition.id == name:
                return c
        raise ProtocolError(f"protocol {self.protocol_name!r} has no condition {name!r}; "
                            f"conditions: {[c.condition.id for c in self.conditions]}")

    def with_timing(self, *, run_in: float | None = None, measurement: float | None = None,
                    **kw: Any) -> "SessionSpec":
        """Copy with other run timing (short runs for demos and tests): the run is then
        run-in + measurement long; ``kw`` are other :class:`hoid.protocol.RunTiming` fields."""
        ri = self.timing.run_in if run_in is None else float(run_in)
        me = self.timing.measurement if measurement is None else float(measurement)
        upd = dict(kw)
        if run_in is not None or measurement is not None:
            upd.setdefault("duration", ri + me)
        return replace(self, timing=replace(self.timing, run_in=ri, measurement=me, **upd))

    def with_plan(self, **kw: Any) -> "SessionSpec":
        """Copy with other :class:`hoid.protocol.SessionPlan` fields (``training`` a rule)."""
        return replace(self, plan=replace(self.plan, **kw))
