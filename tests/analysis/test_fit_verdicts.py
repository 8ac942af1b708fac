"""Verdicts, reasons, held-out validation and intervals as a researcher meets them:
``analysis batch`` typed on a cohort of noisy simulated runs and of runs whose fits hit a
bound, its fits.csv, the subject reports and the cohort report (rendered in Chromium)."""

from __future__ import annotations

import os
import re
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from analysis.synth import PAPER2_THETA, SimCondition, write_simulated_subject
from hoid.identify.calibrated import default_estimator
from hoid.models.plants import single_integrator

from tests.analysis.test_render import CHROMIUM, external_resources, render

METHODS = "U2_td,CLDF_td"


@pytest.fixture(scope="module")
def cohort(tmp_path_factory):
    """S01: 4 noisy runs (NR 0.15) of the Paper II SI operator with a 2 s preview.
    B01: the same operator (τ_f = 0.6 s) behind a 0.5 s preview, so every method's τ_f
    ends on its upper bound (the preview shown) — the other lab's situation."""
    root = tmp_path_factory.mktemp("verdicts")
    cond = (SimCondition("SI-ftfd", single_integrator(1.5), True, 0.15, PAPER2_THETA["SI"]),)
    write_simulated_subject(root / "data" / "S01", "S01", conditions=cond, n_runs=4, seed=3)
    write_simulated_subject(root / "data" / "B01", "B01", conditions=cond, n_runs=4, seed=4, preview_time=0.5)
    out = root / "out"
    env = dict(os.environ, SDL_VIDEODRIVER="dummy")
    proc = subprocess.run([sys.executable, "-m", "analysis", "batch", str(root / "data"), "--out", str(out),
                           "--workers", "1", "--quiet", "--methods", METHODS, "--min-vaf", "60"],
                          capture_output=True, text=True, timeout=1500, env=env)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    return out


def _fits(cohort, subject):
    return pd.read_csv(cohort / subject / "fits.csv")


@pytest.mark.slow
def test_fits_csv_carries_verdict_reasons_validation_and_intervals(cohort):
    for subject in ("S01", "B01"):
        f = _fits(cohort, subject)
        assert list(f["method"]) == METHODS.split(",")
        for col in ("verdict", "reasons", "validation_vaf", "validation_ref_vaf", "n_folds", "vaf",
                    "ci_low_K_e", "ci_high_K_e", "se_gn_K_e", "uncertainty_method", "best_on_held_out"):
            assert col in f, col
        assert set(f["verdict"]) <= {"good", "doubtful", "failed"}
        assert (f["n_folds"] == 4).all()
        # the estimator shown is the method's default: the one whose intervals reached their
        # coverage on simulated data (hoid.identify.calibrated)
        assert list(f["uncertainty_method"]) == [default_estimator(m, "SI") for m in f["method"]]
        # validation VAF: a percentage, below the all-runs fit's VAF on the same runs on average
        assert f["validation_vaf"].between(0, 100).all()
        assert (f["validation_vaf"] < f["validation_ref_vaf"]).all()
        # every reported interval contains its estimate
        for p in ("K_e", "tau_v", "omega_nms", "K_f"):
            have = f[f[f"ci_low_{p}"].notna()]
            assert (have[f"ci_low_{p}"] <= have[f"p_{p}"]).all() and (have[f"p_{p}"] <= have[f"ci_high_{p}"]).all()


@pytest.mark.slow
def test_a_fit_on_a_bound_is_never_good(cohort):
    f = _fits(cohort, "B01")
    # the look-ahead cannot exceed the 0.5 s preview shown: every fit ends on that bound
    assert np.allclose(f["p_tau_f"], 0.5, atol=0.01 * 0.2)
    assert f["reasons"].str.contains("at_bound:tau_f").all()
    assert (f["verdict"] != "good").all()
    assert f["ci_low_tau_f"].isna().all()          # no interval for a parameter on a bound
    assert not f["best_on_held_out"].any()


@pytest.mark.slow
def test_good_verdicts_obey_their_definition(cohort):
    f = pd.concat([_fits(cohort, s) for s in ("S01", "B01")])
    good = f[f["verdict"] == "good"]
    # regression tripwire (fixed seeds): the U2_td fit of the low-noise subject is good
    assert ((f["method"] == "U2_td") & (f["subject"] == "S01") & (f["verdict"] == "good")).any()
    assert good["reasons"].isna().all() and good["at_bound"].isna().all()
    assert (good["vaf"] >= 60).all()
    for p in ("K_e", "tau_v", "omega_nms", "zeta_nms", "K_f", "tau_f", "T_lf"):
        half = (good[f"ci_high_{p}"] - good[f"ci_low_{p}"]) / 2
        assert (half <= good[f"p_{p}"].abs()).all(), p
    s = pd.read_csv(cohort / "S01" / "summary.csv")
    best = f[(f["subject"] == "S01") & f["best_on_held_out"]]
    assert len(best) == 1 and s["best_on_held_out"].iloc[0] == best["method"].iloc[0]
    assert best["verdict"].iloc[0] == "good"


def _text(html: str) -> str:
    return re.sub(r"\s+", " ", re.sub(r"<[^>]+>", " ", html))


@pytest.mark.slow
def test_reports_show_the_marks_and_leave_doubtful_fits_out(cohort, tmp_path):
    fits = pd.concat([_fits(cohort, s) for s in ("S01", "B01")])
    page = (cohort / "B01" / "report.html").read_text()
    assert page.count("<tr class='doubtful'>") + page.count("<tr class='failed'>") == len(_fits(cohort, "B01"))
    assert "⚠ doubtful" in page and "at_bound:tau_f" in page and "(on bound)" in page
    assert "VAF<sub>val</sub>" in page
    assert "No good fit" in _text(page)
    s01 = (cohort / "S01" / "report.html").read_text()
    best = fits[(fits["subject"] == "S01") & fits["best_on_held_out"]]["method"].iloc[0]
    assert f"Held-out runs support {best} best" in _text(s01)
    coh = (cohort / "_cohort" / "report.html").read_text()
    n_out = int((fits["verdict"] != "good").sum())
    assert f"{n_out} of {len(fits)} fits with an estimate were left out" in _text(coh)
    assert "at_bound:tau_f ×" in coh
    if CHROMIUM is None:
        pytest.skip("chromium is not installed: the render check needs a headless browser")
    for name, html_path in (("subject", cohort / "B01" / "report.html"),
                            ("cohort", cohort / "_cohort" / "report.html")):
        assert external_resources(html_path.read_text()) == []
        png = tmp_path / f"{name}.png"
        log = render(html_path, png, height=3000)
        assert not [ln for ln in log.splitlines() if re.search(r"Uncaught|net::ERR_|Failed to load", ln)]
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 50_000


@pytest.mark.slow
def test_subject_analysis_reports_bootstrap_intervals_when_asked(tmp_path):
    # the researcher asks for the bootstrap on the command line: every fit's interval is
    # then θ̂ ± t(B)·se_b from B refits on runs simulated from that fit
    from scipy import stats

    cond = (SimCondition("SI-ftfd", single_integrator(1.5), True, 0.3, PAPER2_THETA["SI"]),)
    write_simulated_subject(tmp_path / "S02", "S02", conditions=cond, n_runs=3, seed=8)
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "analysis", "subject", str(tmp_path / "S02"), "--out", str(out),
                           "--methods", "U2_td", "--uncertainty", "bootstrap", "--replicates", "5",
                           "--fold-starts", "2"],
                          capture_output=True, text=True, timeout=600, env=dict(os.environ, SDL_VIDEODRIVER="dummy"))
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    f = pd.read_csv(out / "S02" / "fits.csv")
    assert list(f["uncertainty_method"]) == ["bootstrap"]
    q = stats.t.ppf(0.975, 5)
    for p in ("K_e", "tau_v", "K_f"):
        half = (f[f"ci_high_{p}"] - f[f"ci_low_{p}"]) / 2
        assert np.allclose(half, q * f[f"se_{p}"], rtol=1e-9), p
        assert (f[f"se_{p}"] > 0).all()
    bad = subprocess.run([sys.executable, "-m", "analysis", "subject", str(tmp_path / "S02"), "--out", str(out),
                          "--replicates", "1"], capture_output=True, text=True, timeout=120)
    assert bad.returncode != 0 and "replicates=1 must be an integer >= 2" in bad.stderr


@pytest.mark.slow
def test_subject_analysis_fits_the_u_methods_by_sample_ml_when_asked(tmp_path):
    # U1_t by least squares on noisy DI runs cannot be calibrated (its intervals covered
    # 86 % of simulated truths: doubtful, uncalibrated_interval); typed with --u-weights
    # sml, the same runs are fitted with each residual divided by its run-to-run standard
    # deviation, and the fit is judged by that form's own measured coverage
    from hoid.identify.calibrated import coverage
    from hoid.models.plants import PLANT_GAIN, double_integrator

    cond = (SimCondition("DI-ft", double_integrator(PLANT_GAIN["DI"]), False, 0.3, PAPER2_THETA["DI"]),)
    write_simulated_subject(tmp_path / "S03", "S03", conditions=cond, n_runs=4, seed=9)
    env = dict(os.environ, SDL_VIDEODRIVER="dummy")
    fits = {}
    for w in ("uniform", "sml"):
        out = tmp_path / w
        proc = subprocess.run([sys.executable, "-m", "analysis", "subject", str(tmp_path / "S03"), "--out",
                               str(out), "--methods", "U1_t", "--u-weights", w, "--fold-starts", "2"],
                              capture_output=True, text=True, timeout=600, env=env)
        assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
        fits[w] = pd.read_csv(out / "S03" / "fits.csv").iloc[0]
        # the report's fits table names the form a method was fitted in
        assert ("<br><small>sample ML</small>" in (out / "S03" / "report.html").read_text()) == (w == "sml")
    ls, sml = fits["uniform"], fits["sml"]
    assert ls["calibration_key"] == "U1_t" and "uncalibrated_interval" in str(ls["reasons"])
    assert sml["calibration_key"] == "U1_t+sml" and "uncalibrated_interval" not in str(sml["reasons"])
    est = default_estimator("U1_t+sml", "DI")
    assert sml["uncertainty_method"] == est
    assert sml["interval_coverage"] == pytest.approx(coverage("U1_t+sml", est, "DI"))
    assert sml["interval_coverage"] >= 0.9
    bad = subprocess.run([sys.executable, "-m", "analysis", "subject", str(tmp_path / "S03"), "--out",
                          str(tmp_path / "x"), "--u-weights", "ml"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "--u-weights" in bad.stderr and "'sml'" in bad.stderr
