"""The whole planned session of one subject as text (``python -m experiment plan``).

What the researcher checks before the subject arrives: the condition order and where
it comes from, each condition's display, plant and forcing, the runs the training rule
allows, breaks, and how long the session can take.
"""

from __future__ import annotations

from experiment.plan import SessionSpec
from experiment.scheduler import condition_order

__all__ = ["format_plan"]

#: s between two runs (score screen, countdown): for the time estimate only
_BETWEEN_RUNS_S = 10.0


def format_plan(spec: SessionSpec, subject: str, order_row: int | None = None) -> str:
    """The planned session of ``subject`` (order row from the id, or ``order_row``)."""
    order, where = condition_order(spec, subject, order_row)
    rule = spec.plan.training
    run_s = spec.timing.duration + spec.countdown_s + _BETWEEN_RUNS_S
    out = [f"protocol {spec.protocol_name} (sha256 {spec.protocol_sha256[:12]}…), subject {subject}",
           f"order: row {where['row'] + 1} of {where['n_rows']} ({where['source']}, row from "
           f"{where['row_from']}): {' -> '.join(order)}",
           f"runs: {spec.timing.duration:g} s = run-in {spec.timing.run_in:g} s + measurement "
           f"{spec.timing.measurement:g} s" + (f" + {rest:g} s" if (rest := round(
               spec.timing.duration - spec.timing.run_in - spec.timing.measurement, 9)) > 0 else "")
           + f" at {spec.timing.fs:g} Hz, countdown {spec.countdown_s:g} s",
           f"training rule: steady when the last {rule.window} complete runs have CV <= "
           f"{rule.tolerance:g} for var(e) and var(u), after at least {rule.min_runs} runs; at "
           f"{rule.max_runs} runs the researcher decides; the last {spec.plan.measurement_runs} "
           "steady runs are the measurement runs"]
    problems = spec.analysis_problems()
    out += [f"NOT ANALYSABLE: {p}" for p in problems]
    lo = hi = 0.0
    for i, name in enumerate(order, 1):
        c = spec.condition(name)
        disp = f"{c.condition.display} display" + (f", preview time {c.condition.preview_time:g} s"
                                          if c.condition.display == "preview" else "")
        dist = "f_t and f_d" if c.condition.disturbance else "f_t only"
        plant = c.condition.plant.to_dict()
        n_lo = spec.plan.familiarisation_runs + rule.min_runs
        n_hi = spec.plan.familiarisation_runs + rule.max_runs
        lo, hi = lo + n_lo * run_s, hi + n_hi * run_s
        out.append(f"condition {i} of {len(order)}: {name} ({c.condition.label or name}): {disp}; plant "
                   f"{plant.get('kind', '')} K = {plant.get('K', '?')}; {dist}; target realisations "
                   f"{list(c.condition.target_realisations)}")
        out.append(f"    {spec.plan.familiarisation_runs} familiarisation run(s), then {rule.min_runs}"
                   f"..{rule.max_runs} training runs ({n_lo}..{n_hi} runs)")
        if spec.plan.break_every > 0 and i % spec.plan.break_every == 0 and i < len(order):
            out.append(f"    break {spec.plan.break_s:g} s")
            lo, hi = lo + spec.plan.break_s, hi + spec.plan.break_s
    out.append(f"time: about {lo / 60:.0f} to {hi / 60:.0f} min (runs, countdowns, "
               f"~{_BETWEEN_RUNS_S:g} s between runs, breaks)")
    return "\n".join(out)
