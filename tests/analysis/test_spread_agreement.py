"""One DF spread: a subject report and a study give the same μ_σ on the same data, and
the frequency responses' margins agree with python-control's ``margin``."""

from __future__ import annotations

import control
import numpy as np
import pytest

from analysis.subject import SubjectResult, analyse_condition
from analysis.tables import subject_tables
from hoid.frequency.describing import describing_functions
from hoid.frequency.response import FrequencyResponse
from hoid.studies import build_study
from hoid.studies.work import df_spread_row, simulate_realisation


@pytest.fixture(scope="module")
def study_data():
    spec = build_study("paper2", quick=True, methods=["U2_td"])
    cell = next(c for c in spec.cells if c.plant == "SI" and c.noise_ratio > 0)
    return simulate_realisation(spec, cell, 0, "td", 7)


def test_subject_report_and_study_give_the_same_df_spread(study_data):
    study = df_spread_row(study_data)
    c = analyse_condition(study_data, condition="SI-ftfd", methods="none")
    summary = subject_tables(SubjectResult("S01", [c]))["summary"].iloc[0]
    for col, name in (("sigma_cl_t", "H_cl_t"), ("sigma_cl_d", "H_cl_d"), ("sigma_ot", "H_ot"),
                      ("sigma_ox", "H_ox")):
        assert np.isfinite(study[col]) and study[col] > 0  # noisy runs spread
        # the same computation on the same numbers: equal to the last bit
        assert summary[f"spread_{name}"] == study[col], name


def test_subsystem_spread_pools_both_sets_without_the_extrapolated_points(study_data):
    D = describing_functions(study_data)
    n_t, n_d = study_data.omega_t.size, study_data.omega_d.size
    assert len(D.response("H_ot")) == n_t + n_d
    inside = ~D.extrapolated
    assert 0 < inside.sum() < n_t + n_d  # each set has outer points beyond the other set
    assert D.sigma["H_ot"].shape == (int(inside.sum()),)
    assert D.spread["H_ot"] == pytest.approx(float(np.mean(D.sigma["H_ot"])), rel=1e-15)
    # σ_k written out from Eq. 10 at one interpolated point, with the weights of the runs
    k = int(np.flatnonzero(inside)[0])
    H = D.per_run["H_ot"].H[:, k]
    sig = D.sigma_at("H_ot")
    assert np.isnan(sig[~inside]).all()
    # ρ in [0, 1] can only lower the unweighted spread of Eq. 10
    assert 0 < sig[k] <= np.sqrt(np.mean(np.abs(H - H.mean()) ** 2)) * (1 + 1e-12)


def test_margins_agree_with_python_control():
    # K/(s(s+1)²) with K = 4 (unstable: negative phase margin) and K = 0.5 (stable);
    # python-control computes the margins from the transfer function, we from 4000
    # log-spaced points (interpolation in log ω): agreement to 1e-6 relative
    w = np.geomspace(0.01, 100.0, 4000)
    for K in (4.0, 0.5):
        G = control.tf([K], [1.0, 2.0, 1.0, 0.0])
        gm, pm, wpc, wgc = control.margin(G)
        m = FrequencyResponse(w, G(1j * w), "L", n_runs=3).margins()
        assert m.found
        assert m.omega_c == pytest.approx(wgc, rel=1e-6)
        assert m.phase_margin == pytest.approx(pm, rel=1e-6)
        assert m.omega_pc == pytest.approx(wpc, rel=1e-6)
        assert m.gain_margin == pytest.approx(gm, rel=1e-6)
    # no phase crossover (first order): infinite gain margin, as python-control says
    m = FrequencyResponse(w, 2.0 / (1j * w + 1.0)).margins()
    assert np.isnan(m.omega_pc) and m.gain_margin == np.inf
    with pytest.raises(Exception, match="n_runs"):
        FrequencyResponse(w, 1.0 / (1j * w), n_runs=0)
