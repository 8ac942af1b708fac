"""Session scheduler: condition order from Latin squares / tables, training rule, actions."""

import itertools

import math

import numpy as np
import pytest
from dataclasses import replace

from hoid.errors import ParameterError
from hoid.latin import carryover_counts, is_latin

from experiment.plan import SteadyRule
from experiment.scheduler import condition_order, next_action, realisation_for, steady_after


def test_bentinck_order_is_app_table_6_1_as_printed(bentinck_spec):
    # App. Table 6.1: subject 1 = (2, DI) (1, SI) (1, DI) (2, SI); "n, CE" -> CE-t / CE-td
    order, where = condition_order(bentinck_spec, "S01")
    assert order == ["DI-td", "SI-t", "DI-t", "SI-td"]
    assert where == {"source": "table", "row": 0, "n_rows": 4, "row_from": "subject id"}
    assert condition_order(bentinck_spec, "S04")[0] == ["DI-t", "SI-td", "DI-td", "SI-t"]
    assert condition_order(bentinck_spec, "S05")[0] == order  # subject 5 wraps to row 1


@pytest.mark.parametrize("n", [3, 4, 5])
def test_williams_orders_for_subjects_are_balanced(smoke_spec, n):
    c0 = smoke_spec.conditions[0]
    conds = tuple(replace(c0, condition=replace(c0.condition, id=f"c{i}"), index=i) for i in range(n))
    spec = replace(smoke_spec, conditions=conds, order=None)
    n_rows = 2 * n if n % 2 else n
    rows = [condition_order(spec, f"S{k:02d}")[0] for k in range(1, n_rows + 1)]
    assert condition_order(spec, "S01")[1]["source"] == "williams"
    assert len({tuple(r) for r in rows}) == n_rows  # subjects 1..n_rows get distinct rows
    assert is_latin(rows)  # each condition once per row and per column
    counts = carryover_counts(rows)
    off = counts[~np.eye(n, dtype=bool)]
    assert off.min() == off.max() == (2 if n % 2 else 1)


def test_steady_rule_known_answers():
    rule = SteadyRule(window=5, tolerance=0.15, min_runs=6, max_runs=20)
    flat = [1.0, 1.1, 0.9, 1.0, 1.05, 0.95]
    # last 5 = [1.1, 0.9, 1.0, 1.05, 0.95]: mean 1.0, squared deviations sum 0.025,
    # s = sqrt(0.025 / 4) = 0.0790569 (by hand); least-squares slope over runs -2..2:
    # sum(i * dev) / sum(i²) = -0.15 / 10 = -0.015 per run, so the trend is 0.015 * 4 = 0.06
    cv, trend = rule.measures(flat)
    assert cv == pytest.approx(0.0790569415, rel=1e-9)
    assert trend == pytest.approx(0.06, rel=1e-9)
    assert rule.reached(flat, flat)
    assert rule.is_steady(flat[:5], flat[:5]) and not rule.reached(flat[:5], flat[:5])  # min_runs
    noisy_u = flat[:-1] + [1.6]  # last-5 CV = 0.2446 > 0.15
    assert not rule.reached(flat, noisy_u)
    # learning: a steady 4 % decrease per run has a CV of ~0.063 but a trend of 0.16
    learning = [1.2 * 0.96 ** i for i in range(6)]
    assert rule.reached(learning, learning)
    strict = SteadyRule(trend_tol=0.1)
    assert strict.is_steady(learning, learning) and not strict.reached(learning, learning)
    with pytest.raises(ParameterError, match="min_runs"):
        SteadyRule(window=5, min_runs=4)


def _run(idx, cond, phase, status="complete", v=1.0):
    return {"run_index": idx, "condition": cond, "phase": phase, "status": status,
            "var_e": v, "var_u": v}


def test_next_action_walks_through_a_session(smoke_spec):
    spec = smoke_spec  # familiarisation 1; window 2, tol 0.5, min 2, max 3; break_every 2
    order = ["SI-td", "DI-t"]
    state = {c: {"done": False} for c in order}
    runs = []
    a = next_action(spec, order, runs, state, [])
    assert (a.kind, a.condition, a.phase) == ("run", "SI-td", "familiarisation")
    runs.append(_run(1, "SI-td", "familiarisation", status="aborted"))
    assert next_action(spec, order, runs, state, []).phase == "familiarisation"  # repeated
    runs.append(_run(2, "SI-td", "familiarisation"))
    a = next_action(spec, order, runs, state, [])
    assert (a.phase, a.realisation, a.condition_run_index) == ("training", 1, 1)
    runs.append(_run(3, "SI-td", "training", v=1.0))
    a = next_action(spec, order, runs, state, [])
    assert a.realisation == 2  # cycles through target_realisations [1, 2]
    runs.append(_run(4, "SI-td", "training", v=1.1))
    assert steady_after(spec, runs, "SI-td") == [3, 4]  # CV 0.067 <= 0.5, 2 runs
    state["SI-td"] = {"done": True}
    a = next_action(spec, order, runs, state, [])
    assert (a.condition, a.phase) == ("DI-t", "familiarisation")
    # not steady after max_runs = 3 complete runs -> researcher decides
    runs += [_run(5, "DI-t", "familiarisation"), _run(6, "DI-t", "training", v=1.0),
             _run(7, "DI-t", "training", v=3.0), _run(8, "DI-t", "training", status="invalid"),
             _run(9, "DI-t", "training", v=1.0)]
    assert steady_after(spec, runs, "DI-t") is None  # last two: 3.0, 1.0 -> CV 0.71
    assert next_action(spec, order, runs, state, []).kind == "decide"
    state["DI-t"] = {"done": True}
    assert next_action(spec, order, runs, state, []).kind == "done"  # no break after the last


def test_break_after_every_two_conditions(bentinck_spec):
    order = condition_order(bentinck_spec, 1)[0]
    state = {c: {"done": i < 2} for i, c in enumerate(order)}
    a = next_action(bentinck_spec, order, [], state, [])
    assert (a.kind, a.condition) == ("break", order[1])
    a = next_action(bentinck_spec, order, [], state, [order[1]])
    assert (a.kind, a.condition, a.phase) == ("run", order[2], "familiarisation")


def test_five_consecutive_complete_runs_see_every_realisation(bentinck_spec):
    cond = bentinck_spec.condition("SI-t")
    seq = [realisation_for(cond, n) for n in range(12)]
    for i in range(len(seq) - 4):
        assert sorted(seq[i:i + 5]) == [1, 2, 3, 4, 5]


def test_timing_runs_do_not_count_and_are_repeated(smoke_spec):
    from experiment.scheduler import next_action, steady_after

    order = [c.condition.id for c in smoke_spec.conditions]
    name = order[0]
    runs = [{"condition": name, "phase": "familiarisation", "status": "complete", "run_index": 1},
            {"condition": name, "phase": "training", "status": "complete", "var_e": 1.0,
             "var_u": 1.0, "run_index": 2},
            {"condition": name, "phase": "training", "status": "timing", "var_e": 1.0,
             "var_u": 1.0, "run_index": 3}]
    act = next_action(smoke_spec, order, runs, {n: {"done": False} for n in order}, [])
    # the timing run is not the 2nd complete run: the rule (min_runs 2) is not met, and the
    # next run repeats its realisation (the 2nd of the cycle)
    assert steady_after(smoke_spec, runs, name) is None
    assert (act.kind, act.phase, act.realisation) == ("run", "training", 2)
