"""One training rule: the session's SteadyRule gives the protocol's verdict, and both
agree with the rule of App. 6.2 written out independently."""

import statistics

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hoid.errors import ParameterError
from hoid.protocol import TrainingRule

from experiment.plan import SteadyRule


def _app6_steady(var_e, var_u, *, window=5, tolerance=0.15, min_runs=6) -> bool:
    """App. 6.2 / Paper II Sec. IV-C2: at least ``min_runs`` runs, and the last ``window``
    consecutive runs steady in error and control-output variance -- each variance's
    sample standard deviation over the window at most ``tolerance`` times its mean
    (the project's reading of "steady"); written with the statistics module only."""
    if len(var_e) < min_runs:
        return False
    for hist in (var_e, var_u):
        last = list(hist[-window:])
        mean = statistics.fmean(last)
        if not mean > 0 or statistics.stdev(last) > tolerance * mean:
            return False
    return True


variance = st.floats(min_value=0.05, max_value=2.0, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(data=st.data(), n=st.integers(min_value=0, max_value=12),
       spread=st.sampled_from([0.0, 0.03, 0.1, 0.5]))
def test_session_and_protocol_rules_give_the_app6_verdict(data, n, spread):
    # series near steady (small spread around a level) and far from it, so both verdicts occur
    level_e, level_u = data.draw(variance), data.draw(variance)
    rel = st.floats(min_value=-spread, max_value=spread, allow_nan=False)
    var_e = [level_e * (1 + data.draw(rel)) for _ in range(n)]
    var_u = [level_u * (1 + data.draw(rel)) for _ in range(n)]
    protocol = TrainingRule(window=5, tolerance=0.15, min_runs=6, max_runs=20)
    session = SteadyRule.from_training(protocol)
    want = _app6_steady(var_e, var_u)
    assert session.is_steady(var_e, var_u) == protocol.is_steady(var_e, var_u)
    assert session.reached(var_e, var_u) == want
    assert (len(var_e) >= protocol.min_runs and protocol.is_steady(var_e, var_u)) == want
    assert protocol.finished(var_e, var_u) == (want or n >= protocol.max_runs)


def test_verdicts_on_hand_series():
    rule = SteadyRule()  # window 5, tolerance 0.15, min_runs 6
    steady = [1.0, 1.1, 0.9, 1.0, 1.05, 0.95]  # last-5 CV 0.079 (by hand)
    # last 5 = [1.1, 0.9, 1.0, 1.05, 1.6]: mean 1.13, s = 0.2764, CV = 0.2446
    jumpy = [1.0, 1.1, 0.9, 1.0, 1.05, 1.6]
    for e, u, want in ((steady, steady, True), (steady, jumpy, False), (jumpy, steady, False),
                       (steady[:5], steady[:5], False)):
        assert rule.reached(e, u) == _app6_steady(e, u) == want


def test_a_one_run_window_is_refused():
    with pytest.raises(ParameterError, match="window=1 must be >= 2"):
        TrainingRule(window=1, min_runs=1, max_runs=2)
