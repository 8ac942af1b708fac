"""The default interval of the recommended method covers the truth as often as it claims,
on the studies' own simulated data with remnant (small scale of docs/identification.md,
"Interval coverage")."""

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from hoid.identify.calibrated import TARGET, calibrated, default_estimator
from hoid.identify.calibration import binomial_floor, clopper_pearson, measure_realisation, summarise


def test_binomial_floor_is_the_lower_quantile():
    # Known answer: the floor is the 0.1 % quantile of Binomial(n, 0.9)
    for n in (20, 80, 500):
        k = binomial_floor(n)
        assert stats.binom.cdf(k, n, 0.9) >= 0.001 > stats.binom.cdf(k - 1, n, 0.9)
    lo, hi = clopper_pearson(90, 100)
    assert lo < 0.9 < hi and lo == pytest.approx(stats.beta.ppf(0.025, 90, 11))


def test_default_estimators_follow_the_measured_table():
    for m in ("U2_td", "CLDF_td", "OLDF", "U1_n"):
        e = default_estimator(m)
        ok = calibrated(m, e)
        assert ok is not None
    assert default_estimator("SSID") == "jackknife" and calibrated("SSID", "jackknife") is None


@pytest.mark.slow
def test_u2td_default_intervals_cover_the_truth():
    # A fresh sample (study seed 7, not the seed of the documented table): U2_td on 5
    # realisations of each plant at NR 0.5 (5 runs each, 20 starts, default fold fits),
    # every parameter not at a bound.  If the coverage were 90 % (the target's lower end),
    # the count of covering intervals would be Binomial(n, 0.9) for independent
    # intervals; the test fails below its 0.1 % quantile (hoid.identify.calibration), so
    # a failure means coverage below 90 % beyond reasonable doubt.
    from hoid.studies.spec import build_study

    spec = build_study("paper2", plants=["SI", "DI"], noise_ratios=[0.5], methods=["U2_td"],
                       nm_options={"starts": 20}, realisations=5, protocol="bentinck2020", seed=7)
    rows = [row for cell in spec.cells for r in range(1, 6)
            for row in measure_realisation(spec, cell, r, ["U2_td"])]
    table = summarise(pd.DataFrame(rows))
    est = default_estimator("U2_td")
    assert calibrated("U2_td", est)
    row = table[(table["method"] == "U2_td") & (table["estimator"] == est)].iloc[0]
    n, k = int(row["intervals"]), int(row["covering"])
    assert n >= 50, n          # 10 fits × 7 parameters, a few at a bound
    assert k >= binomial_floor(n, TARGET[0]), (k, n, binomial_floor(n, TARGET[0]))
    assert np.isfinite(pd.DataFrame(rows)["validation_vaf"]).all()
