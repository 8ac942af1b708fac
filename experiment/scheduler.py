"""Session scheduler: condition order per subject and the next thing to do.

The scheduler is a pure function of the session plan and the runs recorded so far (as
the manifest holds them), so a resumed session continues exactly where it stopped.

Order of conditions
-------------------
* the protocol's explicit table (``SessionSpec.order``, e.g. App. Table 6.1 as
  printed for bentinck2020), or
* a Williams balanced Latin square over the conditions in protocol order
  (:func:`hoid.latin.williams_square`; 2n rows for an odd number n of conditions).

Subject ids map to rows with :func:`hoid.latin.subject_row`: the digits of the id give
the subject number k (``"S03"`` → 3), and subject k takes row ``(k − 1) mod n_rows``.

Per condition: ``familiarisation_runs`` familiarisation runs, then training runs until
the :class:`~experiment.plan.SteadyRule` holds; the last ``measurement_runs`` of
its window are the measurement runs.  A break follows every ``break_every`` finished
conditions (not after the last).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal, Mapping, Sequence

from hoid import latin
from hoid.errors import ParameterError

from experiment.plan import ConditionSpec, SessionSpec

__all__ = ["condition_order", "Action", "next_action", "condition_runs", "realisation_for"]


def condition_order(spec: SessionSpec, subject: str | int, row: int | None = None
                    ) -> tuple[list[str], dict[str, Any]]:
    """Condition names in presentation order for ``subject`` and where they came from.

    Parameters
    ----------
    spec : SessionSpec
    subject : str or int
        Subject id; its digits pick the row (see the module docstring).
    row : int, optional
        Row to use instead, 1-based as ``python -m experiment latin-square`` prints it
        (the command line's ``--order-row``).

    Returns
    -------
    (list of str, dict)
        The order and ``{"source": "table"|"williams", "row": r (0-based), "n_rows": n,
        "row_from": "subject id"|"--order-row"}``.
    """
    if spec.order is not None:
        rows = [list(r) for r in spec.order.table]
        source = spec.order.kind
    else:
        names = [c.condition.id for c in spec.conditions]
        rows = [[names[i] for i in row] for row in latin.williams_square(len(names))]
        source = "williams"
    if row is None:
        r, row_from = latin.subject_row(subject, len(rows)), "subject id"
    else:
        if isinstance(row, bool) or not isinstance(row, int) or not 1 <= row <= len(rows):
            raise ParameterError(f"--order-row {row!r} is invalid; allowed: 1..{len(rows)} (the "
                                 f"rows of the {source} order of protocol {spec.protocol_name!r})")
        r, row_from = row - 1, "--order-row"
    return rows[r], {"source": source, "row": int(r), "n_rows": len(rows), "row_from": row_from}


Kind = Literal["run", "break", "decide", "done"]


@dataclass(frozen=True)
class Action:
    """What the session does next.

    ``kind``: ``"run"`` (``condition``, ``phase``, ``realisation``,
    ``condition_run_index``), ``"break"`` (after ``condition``), ``"decide"`` (the
    researcher decides about ``condition`` after ``max_runs``), ``"done"``.
    """

    kind: Kind
    condition: str | None = None
    phase: str | None = None
    realisation: int | None = None
    condition_run_index: int | None = None


def condition_runs(runs: Sequence[Mapping[str, Any]], condition: str) -> list[Mapping[str, Any]]:
    """Runs of ``condition`` in session order."""
    return [r for r in runs if r.get("condition") == condition]


def realisation_for(cond: ConditionSpec, n_complete: int) -> int:
    """Target realisation (1-based) of the next training/measurement run of a condition.

    Cycling over the complete runs means any ``len(cond.condition.target_realisations)`` consecutive
    complete runs cover every realisation once (5 for bentinck2020), so the measurement
    runs, picked afterwards as the last steady runs, see each realisation once.
    """
    return int(cond.condition.target_realisations[n_complete % len(cond.condition.target_realisations)])


def next_action(spec: SessionSpec, order: Sequence[str], runs: Sequence[Mapping[str, Any]],
                conditions_state: Mapping[str, Mapping[str, Any]],
                breaks_done: Sequence[str]) -> Action:
    """The next step of a session.

    Parameters
    ----------
    spec : SessionSpec
    order : sequence of str
        Condition names in presentation order.
    runs : sequence of mapping
        Every run so far: ``condition``, ``phase``, ``status``, ``var_e``, ``var_u``.
    conditions_state : mapping
        Per condition, ``{"done": bool, ...}`` as the manifest records it.
    breaks_done : sequence of str
        Conditions after which the break was taken (or skipped).
    """
    for pos, name in enumerate(order):
        state = conditions_state.get(name, {})
        if state.get("done"):
            n_done = pos + 1
            if (spec.plan.break_every > 0 and n_done % spec.plan.break_every == 0
                    and n_done < len(order) and name not in breaks_done):
                return Action("break", condition=name)
            continue
        mine = condition_runs(runs, name)
        fam_ok = sum(1 for r in mine
                     if r["phase"] == "familiarisation" and r["status"] == "complete")
        n_attempts = sum(1 for r in mine if r["phase"] != "familiarisation")
        if fam_ok < spec.plan.familiarisation_runs:
            return Action("run", name, "familiarisation", spec.condition(name).condition.target_realisations[0],
                          None)
        done = [r for r in mine if r["phase"] != "familiarisation" and r["status"] == "complete"]
        if len(done) >= spec.plan.training.max_runs and not state.get("continue_until"):
            return Action("decide", condition=name)
        limit = state.get("continue_until")
        if limit is not None and len(done) >= int(limit):
            return Action("decide", condition=name)
        return Action("run", name, "training", realisation_for(spec.condition(name), len(done)),
                      n_attempts + 1)
    return Action("done")


def steady_after(spec: SessionSpec, runs: Sequence[Mapping[str, Any]], condition: str
                 ) -> list[int] | None:
    """Run indices of the measurement runs if ``condition`` is now steady, else None."""
    done = [r for r in condition_runs(runs, condition)
            if r["phase"] != "familiarisation" and r["status"] == "complete"]
    if spec.plan.training.reached([r["var_e"] for r in done], [r["var_u"] for r in done]):
        return [int(r["run_index"]) for r in done[-spec.plan.measurement_runs:]]
    return None


def last_window(spec: SessionSpec, runs: Sequence[Mapping[str, Any]], condition: str
                ) -> list[int]:
    """Run indices of the last ``window`` complete training runs (the researcher's pick)."""
    done = [r for r in condition_runs(runs, condition)
            if r["phase"] != "familiarisation" and r["status"] == "complete"]
    if len(done) < spec.plan.measurement_runs:
        raise ParameterError(f"condition {condition!r} has {len(done)} complete runs; "
                             f"{spec.plan.measurement_runs} are needed as measurement runs")
    return [int(r["run_index"]) for r in done[-spec.plan.measurement_runs:]]
