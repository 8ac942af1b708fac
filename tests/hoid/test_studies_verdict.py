"""Study rows carry the verdict of the subject analysis, and identical tasks of another
study folder are reused instead of computed."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from hoid.identify.calibrated import default_estimator
from hoid.identify.verdict import VERDICTS
from hoid.studies import build_study, load_results, run_study
from tests.hoid.test_studies import client  # noqa: F401  (a LocalCluster of 2 thread workers)


def _rows(**kw):
    """Every task of a tiny paper2 study (SI, NR 0.5, one realisation of 3 runs: the
    fewest a jackknife takes), run in this process."""
    from hoid.studies.work import run_task, simulate_realisation

    spec = build_study("paper2", quick=True, n_targets=3, plants=["SI"], noise_ratios=[0.5], realisations=1,
                       methods=["SSID", "CLDF_t", "U2_td"], **kw)
    data, rows = {}, {}
    for t in spec.tasks():
        k = t.data_key
        if k not in data:
            data[k] = simulate_realisation(spec, t.cell, t.realisation, k[2], t.data_seed)
        rows[t.variant.label] = run_task(spec, t, data[k])
    return spec, rows


@pytest.fixture(scope="module")
def local_rows():
    return _rows()


def _consistent(row):
    """The verdict follows from its reasons (hoid.identify.verdict.judge)."""
    reasons = [r for r in row["reasons"].split(",") if r]
    assert row["verdict"] in VERDICTS
    assert (row["verdict"] == "good") == (not reasons)
    for p in filter(None, row["at_bound"].split(",")):
        assert f"at_bound:{p}" in reasons  # a parameter on a bound is never good
    assert ("low_vaf" in reasons) == (row["vaf_forcing"] < 60)


def test_every_fit_row_carries_a_verdict_and_its_reasons(local_rows):
    spec, rows = local_rows
    assert set(rows) == {"SSID", "CLDF_t", "U2_td", "DF_spread"}
    assert "verdict" not in rows["DF_spread"]  # not a fit
    for m in ("SSID", "CLDF_t", "U2_td"):
        assert rows[m]["status"] == "ok"
        _consistent(rows[m])
    # the Nelder-Mead fits got one fold fit per run; each reports its method's default
    # estimator for the SI plant with that estimator's quantile (normal; t with n - 1 = 2 dof)
    u2, cl = rows["U2_td"], rows["CLDF_t"]
    assert u2["n_folds"] == 3 and cl["n_folds"] == 3
    assert u2["uncertainty_method"] == default_estimator("U2_td", "SI") == "gauss-newton"
    assert u2["interval_quantile"] == pytest.approx(stats.norm.ppf(0.975), rel=1e-12)
    assert cl["uncertainty_method"] == default_estimator("CLDF_t", "SI") == "jackknife"
    assert cl["interval_quantile"] == pytest.approx(stats.t.ppf(0.975, 2), rel=1e-12)
    assert u2["calibration_key"] == "U2_td" and cl["calibration_key"] == "CLDF_t"
    assert np.isfinite(u2["validation_vaf"]) and np.isfinite(u2["reference_vaf"])
    assert all(np.isfinite(u2[f"se_{p}"]) for p in ("K_e", "tau_v", "omega_nms"))
    # SSID's folds repeat the pool search: not run by default, so it has no interval
    ss = rows["SSID"]
    assert ss["n_folds"] == 0 and ss["uncertainty_method"] == "" and "no_interval" in ss["reasons"]
    assert ss["verdict"] != "good" and not any(k.startswith("se_") for k in ss)


def test_jackknife_of_a_study_row_by_hand(local_rows):
    # CLDF_t's SI row reports the jackknife of the fold estimates:
    # sqrt((n-1)/n sum (x_i - mean)^2)
    from hoid.identify.registry import get_method
    from hoid.identify.resampling import leave_one_out_fits
    from hoid.studies.work import simulate_realisation

    spec, rows = local_rows
    (t,) = [t for t in spec.tasks() if t.variant.label == "CLDF_t"]
    data = simulate_realisation(spec, t.cell, t.realisation, t.data_key[2], t.data_seed)
    opts = dict(t.variant.options, seed=t.seed)
    res = get_method("CLDF_t")(data, **opts)
    folds = leave_one_out_fits("CLDF_t", data, res, opts)
    k = list(folds.names).index("K_e")
    x = folds.estimates[:, k]
    assert rows["CLDF_t"]["uncertainty_method"] == "jackknife"
    assert rows["CLDF_t"]["se_K_e"] == pytest.approx(np.sqrt(2 / 3 * np.sum((x - x.mean()) ** 2)), rel=1e-12)


def test_fold_fit_settings_change_the_intervals():
    _, every = _rows(fold_fits="all")
    assert every["SSID"]["n_folds"] == 3 and every["SSID"]["uncertainty_method"] == "jackknife"
    assert "no_interval" not in every["SSID"]["reasons"]
    _consistent(every["SSID"])
    _, none = _rows(fold_fits="none")
    # CLDF_t's SI default is the jackknife: without folds it has no interval
    assert none["CLDF_t"]["n_folds"] == 0 and "no_interval" in none["CLDF_t"]["reasons"]
    assert np.isnan(none["CLDF_t"]["validation_vaf"])
    # U2_td's SI default is the curvature error, which needs no folds
    assert none["U2_td"]["uncertainty_method"] == "gauss-newton"


# ----------------------------------------------------------------------------- reuse
SETUP = {"key", "study", "disturbance_scaling", "input_id", "reused_from"}
TIMING = {"wall_time", "task_time", "sim_time", "fold_time"}


def _missing(v) -> bool:  # a column another row set is NaN in a table's record
    return v is None or (isinstance(v, float) and np.isnan(v))


def _same(a: dict, b: dict, ignore=SETUP | TIMING) -> bool:
    for k in (set(a) | set(b)) - ignore:
        x, y = a.get(k), b.get(k)
        if _missing(x) and _missing(y):
            continue
        if x != y:
            return False
    return True


def test_identical_tasks_of_another_study_are_reused(client, tmp_path):
    kw = dict(quick=True, plants=["SI"], noise_ratios=[0.5], realisations=1, fold_fits="none")
    um = build_study("umethods", methods=["U1_t", "U2_td"], **kw)
    a = run_study(um, tmp_path / "um", client=client, progress=False, warmup=False)
    assert a.n_run == 2 and a.n_reused == 0
    # paper2 shares U1_t and U2_td with umethods (same seeds and data); CLDF_t and the DF
    # spread are its own
    p2 = build_study("paper2", methods=["U1_t", "U2_td", "CLDF_t"], **kw)
    b = run_study(p2, tmp_path / "p2", client=client, progress=False, warmup=False, reuse=[tmp_path / "um"])
    assert b.n_reused == 2 and b.n_run == 2
    rb = {r["method"]: r for r in b.results.to_dict("records")}
    ra = {r["method"]: r for r in a.results.to_dict("records")}
    for m in ("U1_t", "U2_td"):
        assert rb[m]["study"] == "paper2" and rb[m]["key"].startswith("paper2__")
        assert rb[m]["reused_from"] == str(tmp_path / "um") and _same(ra[m], rb[m])
    # the target-only tasks do not see the disturbance scaling: a plant-input study reuses
    # them, and they equal what it computes itself; the two-forcing tasks are computed
    pi = build_study("paper2", methods=["U1_t", "U2_td", "CLDF_t"], disturbance_scaling="plant_input", **kw)
    c = run_study(pi, tmp_path / "pi", client=client, progress=False, warmup=False, reuse=[tmp_path / "p2"])
    rc = {r["method"]: r for r in c.results.to_dict("records")}
    assert c.n_reused == 2 and {m for m, r in rc.items() if isinstance(r.get("reused_from"), str)} == {"U1_t", "CLDF_t"}
    assert rc["U1_t"]["disturbance_scaling"] == "plant_input"
    own = run_study(pi, tmp_path / "pi_own", client=client, progress=False, warmup=False)
    ro = {r["method"]: r for r in own.results.to_dict("records")}
    assert own.n_reused == 0
    for m in ("U1_t", "CLDF_t"):
        assert _same(rc[m], ro[m]), m
    assert not _same(ro["U2_td"], rb["U2_td"])  # the disturbance reading moves the U2_td fit
    # a resume of a reusing study computes nothing
    again = run_study(pi, tmp_path / "pi", client=client, progress=False, warmup=False, reuse=[tmp_path / "p2"])
    assert again.n_run == again.n_reused == 0
    assert set(load_results(tmp_path / "pi")["input_id"]) == set(own.results["input_id"])


def test_reuse_of_a_folder_that_is_no_study_is_refused(client, tmp_path):
    from hoid.errors import HoidError

    spec = build_study("umethods", quick=True, plants=["SI"], noise_ratios=[0.5], realisations=1,
                       methods=["U2_td"], fold_fits="none")
    with pytest.raises(HoidError, match="no study folder there"):
        run_study(spec, tmp_path / "x", client=client, progress=False, reuse=[tmp_path / "nothing"])


def test_study_result_tables_use_the_verdicts(local_rows):
    from hoid.studies.page import trust_table

    _, rows = local_rows
    df = pd.DataFrame([r for r in rows.values() if "verdict" in r])
    t = trust_table(df, ["SSID", "CLDF_t", "U2_td"])
    ss = next(line for line in t.splitlines() if "| SSID |" in line)
    assert "no interval (no fold fits)" in ss and "no_interval 100 %" in ss and "| 0 % |" in ss
    u2 = next(line for line in t.splitlines() if "| U2_td |" in line)
    share = "100 %" if rows["U2_td"]["verdict"] == "good" else "0 %"
    # the reference coverage is the SI plant's (docs/identification.md: 764/807 Gauss-Newton)
    assert f"| SI | U2_td | 1 | {share} |" in u2 and "| gauss-newton | 95 % |" in u2
