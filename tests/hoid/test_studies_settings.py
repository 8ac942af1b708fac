"""The studies at the experiment's settings: protocol default, disturbance reading,
OLDF interpolation options, Paper I's narrowed DI pool, and the reproduction-page tables."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from hoid.errors import ParameterError
from hoid.studies import build_study
from hoid.studies.spec import DEFAULT_PROTOCOL, PAPER1_NARROW_AFTER, paper1_di_window


def test_studies_default_to_the_experiment_protocol_and_plant_input_is_an_option():
    from hoid.protocol import load_protocol
    from hoid.reference import condition

    prot = load_protocol("bentinck2020")
    for name in ("paper2", "paper1", "umethods"):
        s = build_study(name, quick=True)
        assert (s.protocol, s.protocol_hash) == (DEFAULT_PROTOCOL, prot.content_hash)
        assert (s.forcing, s.disturbance_scaling) == ("bentinck2020", "output_equivalent")
        assert (s.fs, s.run_in) == (prot.timing.fs, prot.timing.run_in)
        for c in s.cells:
            cond = prot.condition(f"{c.plant}-td")
            assert (c.plant_gain, c.T_lr, c.preview_time) == (float(cond.plant.num[-1]), cond.T_lr, 2.0)
            # paper2 and umethods: the protocol's operator; paper1: Paper I Table III
            want = condition("paper1_table3", c.plant).params if name == "paper1" else cond.model_params
            assert dict(c.params) == dict(want)
    assert [c for c in build_study("paper1").cells if c.plant == "DI"][0].params["tau_f"] == 0.95
    # the sensitivity case: the disturbance added at the plant input, everything else kept
    pi = build_study("paper2", quick=True, disturbance_scaling="plant_input")
    assert (pi.disturbance_scaling, pi.protocol) == ("plant_input", "bentinck2020")
    assert pi.fingerprint() != build_study("paper2", quick=True).fingerprint()
    # no protocol: the reference tables and the disturbance at the plant input
    for none in ("none", "", None):
        r = build_study("paper2", quick=True, protocol=none)
        assert (r.protocol, r.disturbance_scaling) == ("", "plant_input")
        assert r.cells[0].table == "paper2_table2"


def test_help_shows_the_protocol_default_and_the_interpolation_options():
    env = dict(os.environ)
    out = subprocess.run([sys.executable, "-m", "hoid", "study", "paper2", "--help"], capture_output=True,
                         text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    text = " ".join(out.stdout.split())
    assert "--protocol NAME|PATH|none" in text and "(default bentinck2020:" in text
    assert "output-equivalent disturbance" in text
    assert "--interpolation {linear,polar}" in text and "(default linear)" in text
    assert "--raw-interpolation" in text and "Prelim. Eqs. 2.1-2.4" in text
    assert "--di-limits {narrowed,full}" in text and "Paper I Sec. V-B" in text
    assert "--u-weights {uniform,sml}" in text and "Paper II Eq. 8 as printed (default)" in text


def test_u_weights_reach_the_u_methods_only_and_keep_old_folders_resumable():
    s = build_study("umethods", quick=True, u_weights="sml")
    assert all(dict(v.options).get("weights") == "sml" for v in s.variants)
    p2 = build_study("paper2", quick=True, u_weights="sml")
    for v in p2.variants:
        assert ("weights" in v.options) == v.method.startswith("U"), v
    assert p2.to_dict()["u_weights"] == "sml"
    # the default leaves the fingerprint of folders made before the option unchanged
    assert "u_weights" not in build_study("paper2", quick=True).to_dict()
    with pytest.raises(ParameterError, match="u_weights='ml'"):
        build_study("umethods", u_weights="ml")


@pytest.mark.slow
def test_a_study_with_sample_ml_u_methods_as_typed(tmp_path):
    out = tmp_path / "st"
    proc = subprocess.run([sys.executable, "-m", "hoid", "study", "umethods", "--quick", "--u-weights", "sml",
                           "--n-targets", "3", "--methods", "U1_t,U2_td", "--out", str(out), "--quiet"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    r = pd.read_parquet(out / "results.parquet")
    assert (r["status"] == "ok").all()
    # noisy cells in the sample-ML form, judged by its coverage; noiseless cells (no
    # scatter to weight by) as Eq. 8 prints them
    noisy = r[r["noise_ratio"] > 0]
    assert set(noisy["calibration_key"]) == {"U1_t+sml", "U2_td+sml"}
    assert set(r[r["noise_ratio"] == 0]["calibration_key"]) == {"U1_t", "U2_td"}
    # two target realisations are two runs: too few for a scatter, one clear line per task
    bad = subprocess.run([sys.executable, "-m", "hoid", "study", "umethods", "--quick", "--u-weights", "sml",
                          "--methods", "U1_t", "--out", str(tmp_path / "two"), "--quiet"],
                         capture_output=True, text=True, timeout=600)
    assert bad.returncode != 0
    assert "needs the per-run coefficients of >= 3 runs; these data hold 2 run(s)" in bad.stderr


def test_interpolation_options_reach_the_oldf_variant_and_are_checked():
    s = build_study("paper2", quick=True, interpolation="polar", normalise=False)
    oldf = [v for v in s.variants if v.method == "OLDF"][0]
    assert dict(oldf.options) == {"starts": 20, "interpolation": "polar", "normalise": False}
    # every method that accepts the options gets them (the Nelder-Mead family shares one
    # signature; only OLDF fits the multi-loop FC describing functions); SSID does not
    for v in s.variants:
        assert ("interpolation" in v.options) == (v.method != "SSID")
    assert (s.interpolation, s.normalise) == ("polar", False)
    d = s.to_dict()
    assert (d["interpolation"], d["normalise"]) == ("polar", False)
    assert s.fingerprint() != build_study("paper2", quick=True).fingerprint()
    with pytest.raises(ParameterError, match="interpolation='cubic'"):
        build_study("paper2", interpolation="cubic")
    with pytest.raises(ParameterError, match="di_limits='half'"):
        build_study("paper1", di_limits="half")


def test_paper1_narrows_the_di_pool_above_d_cp_5_only():
    win = paper1_di_window()
    # App. Table 1.1, combined DI column (data/reference/app_table1_3.toml)
    assert win == {"K_e": (0.12, 0.51), "tau_f": (0.37, 1.93)}
    s = build_study("paper1", densities=[4, 5, 7, 12])
    opts = {v.label: dict(v.options) for v in s.variants}
    assert "pool_window" not in opts["SSID_d04"] and "pool_window" not in opts["SSID_d05"]
    for lab in ("SSID_d07", "SSID_d12"):
        assert opts[lab]["pool_window"] == {"DI": {"K_e": [0.12, 0.51], "tau_f": [0.37, 1.93]}}
    assert PAPER1_NARROW_AFTER == 5
    full = build_study("paper1", densities=[7], di_limits="full")
    assert "pool_window" not in full.variants[0].options




def test_pool_window_keeps_the_grid_points_and_only_the_plant_kind_named():
    from hoid.ssid.pool import CandidatePool

    pool = CandidatePool.from_density("DI", 7)
    sub = pool.within(paper1_di_window())
    g, s = pool.grids, sub.grids
    # the same Eq. 21 grid points (step of the full-limit grid), only those inside the window
    keep = (g["K_e"] >= 0.12) & (g["K_e"] <= 0.51)
    np.testing.assert_array_equal(s["K_e"], g["K_e"][keep])
    assert s["K_e"].size == 8 and g["K_e"].size == 42          # 0.146 .. 0.488 of 0.1 .. 2
    assert set(s["tau_f"]) <= set(g["tau_f"]) and s["tau_f"].min() >= 0.37 and s["tau_f"].max() <= 1.93
    for n in ("T_Le", "tau_v", "omega_nms", "zeta_nms", "T_lf"):
        np.testing.assert_array_equal(s[n], g[n])
    assert sub.n_entries * 42 == pool.n_entries * 8
    with pytest.raises(ParameterError, match="holds no value"):
        pool.within({"K_e": (0.101, 0.11)})
    with pytest.raises(ParameterError, match="'K_f' is not a pool parameter"):
        pool.within({"K_f": (0.1, 1.0)})


@pytest.mark.parametrize("kind", ["DI", "SI"])
def test_ssid_pool_window_is_the_argmin_of_the_windowed_pool(kind):
    """SSID with ``pool_window`` returns exactly what a search of the sub-pool returns;
    a window keyed by another plant kind leaves the search alone."""
    from hoid.identify.registry import get_method
    from hoid.models.operator import model_for_plant
    from hoid.models.plants import double_integrator, single_integrator
    from hoid.ssid.method import identify_arrays
    from hoid.ssid.pool import CandidatePool
    from hoid.forcing import load_forcing

    plant = double_integrator(5.0) if kind == "DI" else single_integrator(1.5)
    model = model_for_plant(kind, 2.0)
    true = {"DI": dict(K_e=0.33, T_Le=1.27, tau_v=0.33, omega_nms=7.4, zeta_nms=0.13, K_f=0.95,
                       tau_f=1.05, T_lf=1.15),
            "SI": dict(K_e=1.25, tau_v=0.23, omega_nms=13.0, zeta_nms=0.13, K_f=1.0, tau_f=0.6,
                       T_lf=0.15)}[kind]
    w = load_forcing("bentinck2020").targets[0].omega
    theta = model.vector(true)
    H = (model.H_ot(w, theta) * plant.freqresp(w)) / (1 + model.H_ox(w, theta) * plant.freqresp(w))
    pool = CandidatePool.from_density(kind, 2)
    window = {"K_e": (0.12, 0.51) if kind == "DI" else (0.9, 1.6), "tau_f": (0.37, 1.93)}
    a = identify_arrays(w, H, plant, pool=pool, pool_window={kind: window}, parallel=False, progress=False)
    b = identify_arrays(w, H, plant, pool=pool.within(window), parallel=False, progress=False)
    assert a.params == b.params and a.cost == b.cost
    assert window["K_e"][0] <= a.params["K_e"] <= window["K_e"][1]
    other = "SI" if kind == "DI" else "DI"
    c = identify_arrays(w, H, plant, pool=pool, pool_window={other: window}, parallel=False, progress=False)
    d = identify_arrays(w, H, plant, pool=pool, parallel=False, progress=False)
    assert c.params == d.params and c.extra["pool"]["entries"] == pool.n_entries
    assert a.extra["pool"]["entries"] == pool.within(window).n_entries < pool.n_entries
    assert get_method("SSID").accepts("pool_window")


# ----------------------------------------------------------------------------- page tables
def _rows():
    # two U2_td fits with known intervals p ± q·se.  r1 (Gauss-Newton, q = 1.96): K_e
    # covered (|1.3-1.25| = 0.05 <= 0.0588), tau_v not (0.07 > 0.0392), zeta_nms on a bound
    # (left out).  r2 (jackknife of 3 runs, q = t_0.975,2 = 4.3027): K_e not covered
    # (0.05 > 0.0430), tau_v covered (0.001), zeta_nms an infinite interval (covers)
    base = {"status": "ok", "method_name": "U2_td", "method": "U2_td", "plant": "SI", "noise_ratio": 0.5,
            "true_K_e": 1.25, "true_tau_v": 0.23, "true_zeta_nms": 0.13}
    r1 = dict(base, realisation=1, mae=10.0, p_K_e=1.3, se_K_e=0.03, p_tau_v=0.30, se_tau_v=0.02,
              p_zeta_nms=0.05, se_zeta_nms=0.001, at_bound="zeta_nms", uncertainty_method="gauss-newton",
              interval_quantile=1.959963984540054, verdict="doubtful", reasons="at_bound:zeta_nms,low_vaf",
              n_folds=3)
    r2 = dict(base, realisation=2, mae=20.0, p_K_e=1.2, se_K_e=0.01, p_tau_v=0.231, se_tau_v=0.01,
              p_zeta_nms=0.2, se_zeta_nms=np.inf, at_bound="", uncertainty_method="jackknife",
              interval_quantile=4.302652729911275, verdict="good", reasons="", n_folds=3)
    ss = dict(base, method_name="SSID", method="SSID", realisation=1, mae=40.0, p_K_e=1.0, at_bound="K_e",
              uncertainty_method="", interval_quantile=np.nan, verdict="doubtful",
              reasons="at_bound:K_e,no_interval", n_folds=0)
    return pd.DataFrame([r1, r2, ss])


def test_measured_coverage_and_good_share_by_hand():
    from hoid.studies.page import coverage, good_share, reason_shares, trust_table

    df = _rows()
    u = df[df["method"] == "U2_td"]
    assert coverage(u) == (0.6, 5)
    # rows made before the quantile was recorded held Gauss-Newton errors (normal quantile)
    assert coverage(u.iloc[:1].drop(columns="interval_quantile")) == (0.5, 2)
    assert good_share(u) == 0.5
    assert np.isnan(good_share(u.drop(columns="verdict")))  # no verdict column: no share
    assert reason_shares(u) == "at_bound 50 %, low_vaf 50 %"
    t = trust_table(df)
    assert "| SI | U2_td | 2 | 50 % | at_bound 50 %, low_vaf 50 % | 5 | 60 % | gauss-newton, jackknife " \
           "| 95 %, 94 % |" in t  # docs/identification.md, SI: U2_td 764/807 Gauss-Newton, 760/807 jackknife
    # a fit without an interval is never given one
    assert "| SI | SSID | 1 | 0 % | at_bound 100 %, no_interval 100 % | 0 | no interval (no fold fits) " \
           "| none | not measured |" in t


def test_reproduction_tables_of_a_study(tmp_path):
    from hoid.studies.page import mae_table, reproduction_markdown

    df = _rows()
    t = mae_table(df, ["SSID", "U2_td"])
    assert t.splitlines()[0] == "| plant | NR | SSID | U2_td |"
    assert "| SI | 0.5 | 40 | 15 (15) |" in t                 # one value; median (mean) of 10, 20
    df = df.assign(forcing="bentinck2020", disturbance_scaling="output_equivalent", protocol="bentinck2020",
                   cost=1.0, vaf=90.0, eps_ol=1.0, eps_cl=1.0, wall_time=0.1)
    md = reproduction_markdown("paper2", df, command="python -m hoid study paper2")
    assert md.startswith("# Tables of study paper2 for docs/reproduction.md\n\nCommand: `python -m hoid study paper2`")
    assert "Realisations per noisy cell: 2." in md and "output_equivalent" in md
    assert "**Noisy fits with a parameter on (or within 1 % of) a bound**" in md and "| SI | 0.5 | 100 % | 50 % |" in md
    assert "| finding (thesis) | thesis | statistic the thesis names | ours | agrees? |" in md


@pytest.mark.slow
def test_interpolation_and_raw_coefficients_reach_oldf_and_the_df_spread():
    """Known answer: a study task of OLDF gives exactly the fit of ``identify("OLDF", ...)``
    with the study's interpolation options on the same data and seed, and the options
    change the fit (noiseless data: only the interpolation error differs)."""
    from hoid.frequency.describing import describing_functions
    from hoid.nm.methods import identify
    from hoid.studies.work import df_spread_row, run_task, simulate_realisation

    rows = {}
    for interp, norm in (("linear", True), ("polar", True), ("linear", False)):
        s = build_study("paper2", quick=True, plants=["SI"], noise_ratios=[0.0], n_targets=2,
                        methods=["OLDF"], interpolation=interp, normalise=norm)
        task = [t for t in s.tasks() if t.variant.method == "OLDF"][0]
        data = simulate_realisation(s, task.cell, 1, "td", task.data_seed)
        row = run_task(s, task, data)
        assert row["status"] == "ok", row.get("message")
        ref = identify("OLDF", data, starts=20, seed=task.seed, interpolation=interp, normalise=norm)
        assert row["p_K_e"] == ref.params["K_e"] and ref.extra["normalise"] is norm
        assert ref.extra["interpolation"] == interp
        sp = df_spread_row(data, interp, norm)
        assert sp["sigma_ot"] == describing_functions(data, interpolation=interp, normalise=norm).spread["H_ot"]
        rows[(interp, norm)] = (row["p_K_e"], row["mae"], sp["sigma_ot"])
    assert len({v[0] for v in rows.values()}) == 3       # each option moves the OLDF fit
    assert len({v[2] for v in rows.values()}) == 3       # and the open-loop DF spread
