"""The default interval of the recommended method covers the truth as often as it claims,
on the studies' own simulated data with remnant (small scale of docs/identification.md,
"Interval coverage")."""

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from hoid.identify.calibrated import TARGET, calibrated, default_estimator
from hoid.identify.calibration import binomial_floor, clopper_pearson, measure_realisation


def test_binomial_floor_is_the_lower_quantile():
    # Known answer: the floor is the 0.1 % quantile of Binomial(n, 0.9)
    for n in (20, 80, 500):
        k = binomial_floor(n)
        assert stats.binom.cdf(k, n, 0.9) >= 0.001 > stats.binom.cdf(k - 1, n, 0.9)
    lo, hi = clopper_pearson(90, 100)
    assert lo < 0.9 < hi and lo == pytest.approx(stats.beta.ppf(0.025, 90, 11))


def test_default_estimators_follow_the_measured_table():
    from hoid.identify.calibrated import MEASURED, coverage

    for m in ("U2_td", "CLDF_td", "OLDF", "U1_n"):
        for plant in ("SI", "DI", None):
            assert calibrated(m, default_estimator(m, plant), plant) is not None
    assert default_estimator("SSID") == "jackknife" and calibrated("SSID", "jackknife") is None
    # the pooled coverage is the two plants' counts together; a plant not measured gets it
    k = sum(MEASURED["U2_td"][p]["jackknife"][0] for p in ("SI", "DI"))
    n = sum(MEASURED["U2_td"][p]["jackknife"][1] for p in ("SI", "DI"))
    assert coverage("U2_td", "jackknife") == coverage("U2_td", "jackknife", "tf") == k / n
    # the per-plant row decides: U1_n's combined intervals cover with SI, not with DI
    assert calibrated("U1_n", "combined", "SI") and not calibrated("U1_n", "combined", "DI")


def test_default_estimator_prefers_free_estimators_in_the_target(monkeypatch):
    import hoid.identify.calibrated as cal

    table = {
        # a free estimator in the target wins over a bootstrap nearer 95 %
        "A": {"SI": {"gauss-newton": (91, 100), "jackknife": (80, 100), "combined": (99, 100), "bootstrap": (95, 100)}},
        # none free in the target: the least conservative free one above it
        "B": {"SI": {"gauss-newton": (85, 100), "jackknife": (80, 100), "combined": (99, 100), "bootstrap": (94, 100)}},
        # nothing free reaches it: the bootstrap, when it does
        "C": {"SI": {"gauss-newton": (85, 100), "jackknife": (80, 100), "combined": (89, 100), "bootstrap": (94, 100)}},
        # everything below: the highest free one, not calibrated
        "D": {"SI": {"gauss-newton": (60, 100), "jackknife": (50, 100), "combined": (80, 100), "bootstrap": (85, 100)}},
    }
    monkeypatch.setattr(cal, "MEASURED", table)
    assert [cal.default_estimator(m, "SI") for m in "ABCD"] == ["gauss-newton", "combined", "bootstrap", "combined"]
    assert cal.calibrated("D", "combined", "SI") is False and cal.calibrated("C", "bootstrap", "SI") is True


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
    df = pd.DataFrame([row for cell in spec.cells for r in range(1, 6)
                       for row in measure_realisation(spec, cell, r, ["U2_td"])])
    use = df[~df["at_bound"].astype(bool)]
    # each fit's shown interval: its plant's default estimator; and the bootstrap
    # (calibrated for U2_td on both plants, docs/identification.md)
    est = [default_estimator("U2_td", p) for p in use["plant"]]
    se = np.array([r[f"se_{e}"] for e, (_, r) in zip(est, use.iterrows())], float)
    has = ~np.isnan(se)                    # an interval was given (an infinite one covers)
    shown = np.array([bool(r[f"covered_{e}"]) for e, (_, r) in zip(est, use.iterrows())])[has]
    for p in ("SI", "DI"):
        assert calibrated("U2_td", default_estimator("U2_td", p), p)
    for what, covered in (("default", shown), ("bootstrap", use["covered_bootstrap"].to_numpy(bool))):
        n, k = len(covered), int(covered.sum())
        assert n >= 50, (what, n)          # 10 fits × 7 parameters, a few at a bound
        assert k >= binomial_floor(n, TARGET[0]), (what, k, n, binomial_floor(n, TARGET[0]))
    assert np.isfinite(df["validation_vaf"]).all()


def test_one_bootstrap_replicate_is_refused():
    from hoid.errors import ParameterError
    from hoid.studies.spec import build_study

    spec = build_study("paper2", plants=["SI"], noise_ratios=[0.5], methods=["U2_td"], realisations=1)
    with pytest.raises(ParameterError, match=r"replicates=1: 0 \(no bootstrap\) or an integer >= 2"):
        measure_realisation(spec, spec.cells[0], 1, ["U2_td"], replicates=1)


@pytest.mark.slow
def test_u1t_sml_intervals_cover_the_truth_with_di():
    # U1_t with DI is the cell least-squares U1_t cannot calibrate (combined 86 %: the
    # remnant in X biases it).  With weights="sml" its default interval must cover: a
    # fresh sample (study seed 7), 8 realisations at NR 0.5, the same binomial floor as
    # above.  Least squares on the same data is shown to fall short, so the test tells
    # the two apart.
    from hoid.studies.spec import build_study

    counts = {}
    for w in ("sml", "uniform"):
        spec = build_study("paper2", plants=["DI"], noise_ratios=[0.5], methods=["U1_t"],
                           nm_options={"starts": 20}, realisations=8, protocol="bentinck2020",
                           seed=7, u_weights=w)
        df = pd.DataFrame([row for r in range(1, 9)
                           for row in measure_realisation(spec, spec.cells[0], r, ["U1_t"], replicates=0)])
        use = df[~df["at_bound"].astype(bool)]
        key = "U1_t+sml" if w == "sml" else "U1_t"
        est = default_estimator(key, "DI")
        covered = use[f"covered_{est}"].to_numpy(bool)
        counts[w] = (int(covered.sum()), len(covered))
    k, n = counts["sml"]
    assert calibrated("U1_t+sml", default_estimator("U1_t+sml", "DI"), "DI")
    assert n >= 50, counts                 # 8 fits × 8 parameters, few at a bound
    assert k >= binomial_floor(n, TARGET[0]), (counts, binomial_floor(n, TARGET[0]))
    k_ls, n_ls = counts["uniform"]
    assert k_ls / n_ls < k / n, counts
