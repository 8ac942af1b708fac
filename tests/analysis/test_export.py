"""``analysis export``: a subject imported from another lab's CSV files, analysed and written
to MATLAB v5 and tidy tables; the fitted open loops as python-control systems whose
margins equal the suite's ω_c and φ_m."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.io import loadmat

from analysis.__main__ import main
from hoid.exitcodes import ExitCode

sys.path.insert(0, str(Path(__file__).parent))
import labfiles as L  # noqa: E402

control = pytest.importorskip("control", reason="python-control is part of the dev extra")


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    d = tmp_path_factory.mktemp("exp")
    ft, fd = L.forcing()
    trials = L.simulate(2, seed=10)
    for i, tr in enumerate(trials):
        L.write_csv(d / f"run{i + 1}.csv", tr)
    (d / "m.toml").write_text(L.mapping_head() + (
        '[format]\ncomment = "#"\n[columns]\nf_t = "target"\nx = { name = "pos_m", scale = 39.37 }\n'
        'u = "stick"\nf_d = "dist"\n[forcing.target]\n') + L.sine_table(ft) + "[forcing.disturbance]\n"
        + L.sine_table(fd) + "".join(f'[[runs]]\nfile = "run{i + 1}.csv"\ncondition = "SI-td"\n' for i in range(2)))
    assert main(["import", str(d / "m.toml"), "--out", str(d / "data")]) == 0
    assert main(["export", str(d / "data" / "P07"), "--out", str(d / "out"), "--methods", "CLDF_t"]) == 0
    return d, d / "out" / "P07" / "export"


@pytest.mark.slow
def test_mat_file_loads_in_scipy_and_matches_the_tables(exported):
    d, ex = exported
    S = loadmat(ex / "P07.mat", simplify_cells=True)["S"]
    assert S["subject"] == "P07" and S["software"].startswith("manctl ")
    assert len(S["runs"]) == 2                                  # cell {1×2}
    r0 = S["runs"][0]
    runs = pd.read_parquet(ex / "runs.parquet")
    first = runs[runs["file"] == r0["file"]]
    np.testing.assert_array_equal(r0["u"], first["u"].to_numpy())
    c = S["conditions"]                                         # one condition: a 1×1 cell
    assert c["name"] == "SI-td" and c["n_runs"] == 2
    np.testing.assert_array_equal(c["plant_den"], [1.0, 0.0])
    dfs = pd.read_parquet(ex / "dfs.parquet")
    for name in ("H_cl_t", "H_ol_d", "H_ox"):
        rows = dfs[dfs["df"] == name]
        np.testing.assert_array_equal(c["dfs"][name]["H"], rows["re"] + 1j * rows["im"])
        np.testing.assert_array_equal(c["dfs"][name]["omega"], rows["omega"])
    fits = pd.read_parquet(ex / "fits.parquet")
    fit = c["fits"]
    assert fit["method"] == "CLDF_t" and fit["status"] == "ok"
    for k, v in fit["params"].items():
        assert v == fits[f"p_{k}"].iloc[0]
    assert fit["omega_c_d"] == fits["fit_d_omega_c"].iloc[0]
    assert set(fit["params"]) == set(L.THETA)                 # the SI preview model
    # tidy tables: CSV and Parquet hold the same rows
    for name in ("dfs", "fits", "frequency", "models", "summary"):
        a, b = pd.read_csv(ex / f"{name}.csv"), pd.read_parquet(ex / f"{name}.parquet")
        assert len(a) == len(b) and list(a.columns) == list(b.columns)
    freq = pd.read_parquet(ex / "frequency.parquet")
    assert set(freq["run"]) == {-1, 0, 1} and set(freq["set"]) == {"t", "d", "n"}


@pytest.mark.slow
def test_python_control_margins_equal_the_suites(exported):
    """From the exported files alone: an FRD of the fitted open loop (models table) in
    python-control gives the fits table's ω_c and φ_m.

    Tolerance: the suite solves |H| = 1 by Brent's method on the exact model; python-control
    interpolates the 2000-point log grid (Δ ln ω = 4.6e-3) of the export.  A linear
    interpolation error there is ≤ Δ²/8·|d²ln|H|/d(ln ω)²| ≈ 3e-6 relative; 1e-5 on ω_c
    and 1e-3° on φ_m leave a factor 3."""
    d, ex = exported
    fits = pd.read_parquet(ex / "fits.parquet").iloc[0]
    models = pd.read_parquet(ex / "models.parquet")
    w = models["omega"].to_numpy()
    for loop in ("d", "t"):
        H = models[f"H_ol_{loop}_re"].to_numpy() + 1j * models[f"H_ol_{loop}_im"].to_numpy()
        gm, pm, wcg, wcp = control.margin(control.FrequencyResponseData(H, w))
        assert wcp == pytest.approx(fits[f"fit_{loop}_omega_c"], rel=1e-5), loop
        assert pm == pytest.approx(fits[f"fit_{loop}_phase_margin"], abs=1e-3), loop


@pytest.mark.slow
def test_python_control_objects_of_a_fit(exported):
    """The API: exact FRD and Padé transfer functions of the fitted model."""
    from analysis.export_control import measured_frd, open_loop_frd, operator_tf
    from analysis.subject import analyse_subject

    d, _ = exported
    res = analyse_subject(d / "data" / "P07", methods=["CLDF_t"])
    c = res.conditions[0]
    fit = c.fits[0]
    # exact FRD (4000 points): python-control's margins equal the suite's to 1e-7 (the
    # grid is twice as dense as the export's: error ≤ 1e-6 relative, see above)
    gm, pm, wcg, wcp = control.margin(open_loop_frd(c, "CLDF_t", "disturbance"))
    assert wcp == pytest.approx(fit.margins_d.omega_c, rel=2e-6)
    assert pm == pytest.approx(fit.margins_d.phase_margin, abs=1e-3)
    # transfer functions, delays by Padé of order 10: phase error < 1e-6 rad at ω τ_v ≈ 0.3
    tf = operator_tf(c, "CLDF_t")
    assert isinstance(tf["H_ox"], control.TransferFunction) and tf["pade_order"] == 10
    gm, pm, wcg, wcp = control.margin(tf["H_ol_d"])
    assert wcp == pytest.approx(fit.margins_d.omega_c, rel=1e-6)
    assert pm == pytest.approx(fit.margins_d.phase_margin, abs=1e-4)
    # the measured DF as FRD at its 11 frequencies
    m = measured_frd(c, "H_ol_d")
    np.testing.assert_array_equal(m.omega, c.dfs.response("H_ol_d").omega)


def test_export_refuses_a_bad_format(tmp_path, capsys):
    (tmp_path / "P1").mkdir()
    assert main(["export", str(tmp_path / "P1"), "--out", str(tmp_path / "o"), "--format", "xlsx"]) == ExitCode.DATA
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--format 'xlsx'" in err[0] and "mat, csv, parquet" in err[0]
