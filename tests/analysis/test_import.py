"""Bring your own data: a simulated recording of another lab's kind (1/s plant written as
num/den, 60 Hz, 0.5 s preview, 11 sines with 1/f amplitudes, runs whose disturbances
have opposite signs) as CSV and as .mat, through import → subject → report."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy.io import savemat

from analysis.__main__ import main
from analysis.importing import canonical_plant
from hoid.forcing import Multisine
from hoid.models.operator import PreviewModel
from hoid.models.plants import double_integrator, single_integrator, transfer_function
from hoid.models.remnant import RemnantSpec
from hoid.simulate import simulate_time

FS, T, RUN_IN, TAU_P = 60.0, 60.0, 5.0, 0.5
K_T = np.array([3, 5, 7, 11, 17, 25, 37, 55, 83, 123, 151])   # 11 sines, 0.31–15.8 rad/s
K_D = K_T + 1
THETA = dict(K_e=1.25, tau_v=0.23, omega_nms=13.0, zeta_nms=0.13, K_f=1.0, tau_f=0.45, T_lf=0.15)


def test_canonical_plant():
    assert canonical_plant(transfer_function([1.0], [1.0, 0.0])) == single_integrator(1.0)
    assert canonical_plant(transfer_function([10.0], [2.0, 0.0, 0.0])) == double_integrator(5.0)
    assert canonical_plant(transfer_function([3.0], [1.0])).kind == "gain"
    other = transfer_function([1.0], [1.0, 2.0])
    assert canonical_plant(other) is other        # 1/(s+2): no standard kind


def _record(tmp_path, fmt: str):
    rng = np.random.default_rng(5)
    w_t = 2 * np.pi * K_T / T
    ft = [Multisine(K_T, 0.12 / w_t, rng.uniform(0, 2 * np.pi, K_T.size), T) for _ in range(3)]
    w_d = 2 * np.pi * K_D / T
    fd = Multisine(K_D, 0.1 / w_d, rng.uniform(0, 2 * np.pi, K_D.size), T)
    fd_neg = Multisine(K_D, 0.1 / w_d, np.asarray(fd.phases) + np.pi, T)   # −f_d
    plant, model = single_integrator(1.0), PreviewModel("SI", "preview")
    runs = []
    for i, d_sig in enumerate((fd, fd, fd_neg)):   # one target realisation, as the mapping declares
        t_sig = ft[0]
        r = simulate_time(plant, model, THETA, t_sig, d_sig, fs=FS, run_in=RUN_IN, remnant=RemnantSpec(0.2),
                          seed=i, preview_time=TAU_P)
        cols = {"time": r.t, "target": r.f_t, "pos_m": r.x / 39.37, "stick": r.u, "dist": r.f_d}
        name = f"run{i + 1}.{fmt}"
        if fmt == "csv":
            pd.DataFrame(cols).to_csv(tmp_path / name, index=False)
        else:
            savemat(tmp_path / name, cols)
        runs.append(name)

    def table(ms):
        return (f"harmonics = {list(map(int, ms.harmonics))}\namplitudes = {list(map(float, ms.amplitudes))}\n"
                f"phases = {list(map(float, ms.phases))}\n")

    mapping = tmp_path / "lab.toml"
    mapping.write_text(
        f'subject = "P07"\nfs = {FS}\nrun_in = {RUN_IN}\nmeasurement = {T}\npreview_time = {TAU_P}\n'
        'plant = { num = [1.0], den = [1.0, 0.0] }\n'
        '[columns]\nf_t = { name = "target" }\nx = { name = "pos_m", scale = 39.37 }\n'
        'u = { name = "stick" }\nf_d = { name = "dist" }\n'
        '[forcing.target]\n' + table(ft[0]) + '[forcing.disturbance]\n' + table(fd) + 'scaling = "plant_input"\n'
        + "".join(f'[[runs]]\nfile = "{n}"\ncondition = "SI-td"\n' +
                  ('disturbance_sign = -1\n' if i == 2 else '') for i, n in enumerate(runs)))
    return mapping, ft


@pytest.mark.slow
@pytest.mark.parametrize("fmt", ["csv", "mat"])
def test_import_subject_report(tmp_path, fmt, capsys):
    mapping, ft = _record(tmp_path, fmt)
    assert main(["import", str(mapping), "--out", str(tmp_path / "data")]) == 0
    folder = tmp_path / "data" / "P07"
    assert len(list(folder.glob("*.parquet"))) == 3
    rc = main(["subject", str(folder), "--out", str(tmp_path / "out"), "--methods", "CLDF_t,U2_td"])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert "SI-td: CLDF_t" in err                       # progress lines
    summ = pd.read_parquet(tmp_path / "out" / "P07" / "summary.parquet")
    # 1/s as num/den is an SI plant; the opposite-sign run is not averaged with the others
    assert set(summ["plant_kind"]) == {"SI"}
    assert list(summ["condition"]) == ["SI-td", "SI-td+f2"]
    assert list(summ["n_runs"]) == [2, 1] and summ["disturbance"].all()
    issues = pd.read_parquet(tmp_path / "out" / "P07" / "issues.parquet")
    assert (issues["kind"] == "not averaged").sum() == 1
    assert "opposite sign" in issues.loc[issues["kind"] == "not averaged", "message"].iloc[0]
    # ω_i of the 1/f spectrum: its highest sine, not its lowest
    assert summ["omega_i_t"].iloc[0] == pytest.approx(2 * np.pi * 151 / T)
    fits = pd.read_parquet(tmp_path / "out" / "P07" / "fits.parquet")
    assert (fits["status"] == "ok").all()
    html = (tmp_path / "out" / "P07" / "report.html").read_text()
    assert "opposite sign" in html and "SI-td+f2" in html


def test_other_plant_needs_a_named_operator_model(tmp_path, capsys):
    from analysis.subject import analyse_condition
    from hoid.forcing import load_forcing

    f = load_forcing("bentinck2020")
    lag = transfer_function([1.5], [1.0, 0.2])       # 1.5/(s + 0.2): not a standard kind
    fd = simulate_time(lag, PreviewModel("SI", "preview"), THETA, f.target(1), f.disturbance,
                       remnant=RemnantSpec(0.2), seed=1, preview_time=2.0).to_frequency_data()
    c = analyse_condition(fd, methods=["CLDF_t"])
    assert c.fits[0].status == "not applicable" and "name the operator model" in c.fits[0].message
    assert c.margins_t.found                           # the model-free analysis still ran
    c2 = analyse_condition(fd, methods=["CLDF_t"], operator_model="SI")
    assert c2.fits[0].status == "ok"


@pytest.mark.slow
def test_report_of_a_plant_without_an_operator_model_and_bound_flags(tmp_path):
    """A report never dies on a plant it cannot fit; estimates on a bound are flagged and
    standard errors shown where the result has them ("–" elsewhere)."""
    from dataclasses import replace

    from analysis.report import fmt, subject_report
    from analysis.subject import FitResult, SubjectResult, analyse_condition
    from hoid.forcing import load_forcing
    from hoid.identify import IdentificationResult

    f = load_forcing("bentinck2020")
    lag = transfer_function([1.5], [1.0, 0.2])
    fd = simulate_time(lag, PreviewModel("SI", "preview"), THETA, f.target(1), f.disturbance,
                       remnant=RemnantSpec(0.2), seed=2, preview_time=2.0).to_frequency_data()
    c = analyse_condition(fd, condition="lag", methods=["CLDF_t"])
    html = subject_report(SubjectResult("P1", [c], methods=("CLDF_t",)))
    assert "not applicable" in html and "name the operator model" in html
    # a fitted SI condition with a result that carries flags and standard errors
    c2 = analyse_condition(replace(fd, plant=single_integrator(1.5)), condition="si", methods=["CLDF_t"])
    r = c2.fits[0].result
    lo, hi = r.params["K_e"] - 0.0241, r.params["K_e"] + 0.0241
    c2.fits[0] = FitResult("CLDF_t", "ok", IdentificationResult(
        r.method, r.params, r.units, r.cost, at_bound=("tau_v",), stderr={"K_e": 0.0123},
        uncertainty_method="jackknife", extra={"interval": {"K_e": (lo, hi)}}), vaf_forcing=99.0)
    html2 = subject_report(SubjectResult("P1", [c2], methods=("CLDF_t",)))
    # the estimate on a bound is marked and has no interval; K_e shows its 95 % interval
    assert "class='bound'" in html2 and "(on bound)" in html2 and "jackknife" in html2
    assert f"[{fmt(lo)}, {fmt(hi)}]" in html2
