"""Crossover and phase margin (the one implementation, hoid.metrics), the forcing
bandwidth ω_i and McRuer's rules: known answers."""

from __future__ import annotations

import control
import numpy as np
import pytest

from analysis.crossover import forcing_bandwidth, forcing_spectrum, mcruer_constants, mcruer_prediction
from hoid.errors import ParameterError
from hoid.forcing import load_forcing, plant_input_disturbance
from hoid.metrics import PHASE_MARGIN_BRANCH, crossover, fitted_crossover, model_open_loops, phase_margin_deg
from hoid.models.operator import PreviewModel
from hoid.models.plants import double_integrator, single_integrator


def test_crossover_model_known_answer():
    # L = ω_c e^{−jωτ}/(jω): |L| = 1 at ω_c exactly; φ_m = 90° − ω_c τ (deg)
    wc, tau = 3.0, 0.2
    m = crossover([0.05, 50.0], lambda w: wc * np.exp(-1j * w * tau) / (1j * w))
    assert m.found
    # brentq in ln ω with xtol = rtol = 1e-13: ω_c to ~2e-13 relative, the phase to
    # ω_c τ·2e-13 rad (measured 1.5e-16 and 7e-15°)
    assert m.omega_c == pytest.approx(wc, rel=1e-12, abs=0)
    assert m.phase_margin == pytest.approx(90 - np.degrees(wc * tau), abs=1e-10)


def test_margins_against_python_control_pade():
    # SI plant with a compensatory operator: K_e·H_nms·e^{−τs}·K/s; the delay as a
    # 10th-order Padé approximant (phase error 6e-17 rad at ω_c τ ≈ 0.63)
    K, Ke, tau, wn, z = 1.5, 1.6, 0.25, 11.0, 0.3
    num_d, den_d = control.pade(tau, 10)
    L_pade = (control.tf([K * Ke * wn**2], [1, 2 * z * wn, wn**2, 0]) * control.tf(num_d, den_d))
    gm, pm, sm, wpc, wcp, wms = control.stability_margins(L_pade)
    model = PreviewModel("SI", "compensatory")
    theta = dict(K_e=Ke, tau_v=tau, omega_nms=wn, zeta_nms=z)
    plant = single_integrator(K)

    def loops(w):
        return model_open_loops(plant.freqresp(w), model.H_ot(w, theta), model.H_ox(w, theta))

    m = crossover([0.05, 50.0], lambda w: loops(w)[1])
    # both root finders converge to rounding (ours: brentq, 1e-13 in ln ω): measured
    # 4.5e-14 relative and 2e-12°
    assert m.omega_c == pytest.approx(wcp, rel=1e-12, abs=0)
    assert m.phase_margin == pytest.approx(pm, abs=1e-10)
    # compensatory display: target open loop X/E equals H_ox·H_ce
    mt = crossover([0.05, 50.0], lambda w: loops(w)[0])
    assert mt.omega_c == pytest.approx(m.omega_c, rel=1e-14, abs=0)   # the same loop (measured 0)


def test_crossover_from_points_interpolates_between_the_bracketing_points():
    wc, tau = 2.0, 0.3

    def L(w):
        return wc * np.exp(-1j * w * tau) / (1j * w)

    w = np.array([0.5, 1.0, 1.8, 2.3, 4.0])
    m = crossover(w, L(w))
    # |L| ∝ 1/ω is a straight line in log-log: ω_c exact
    assert m.omega_c == pytest.approx(wc, rel=1e-12)
    # phase −90° − ωτ is linear in ω, interpolated linearly in log ω: the error is
    # bounded by the phase change over the bracket, τ·(2.3 − 1.8) rad ≈ 8.6°
    exact = 90 - np.degrees(wc * tau)
    assert 0 < abs(m.phase_margin - exact) < np.degrees(tau * 0.5)
    # and is known: the phase at ω_a + f (ω_b − ω_a), f = ln(ω_c/ω_a)/ln(ω_b/ω_a)
    # (0.256° here; rounding only, measured 1.4e-14°)
    f = np.log(wc / 1.8) / np.log(2.3 / 1.8)
    assert m.phase_margin == pytest.approx(90 - np.degrees(tau * (1.8 + f * 0.5)), abs=1e-12)
    none = crossover(w, 0.1 * L(w))  # never above 1
    assert not none.found and np.isnan(none.omega_c)


@pytest.mark.parametrize("phase_deg, pm", [(-90.0, 90.0), (-180.0, 0.0), (0.0, 180.0), (10.0, 190.0),
                                           (-350.0, 190.0), (-270.0, 270.0), (+90.0, 270.0),
                                           (-285.0, -105.0 + 360.0), (-200.0, -20.0)])
def test_phase_margin_branch(phase_deg, pm):
    # φ_m = 180° + ∠H in (−90°, 270°]: the same loop phase in any turn gives one margin
    lo, hi = PHASE_MARGIN_BRANCH
    got = phase_margin_deg(np.radians(phase_deg))
    # degrees ↔ radians and one shift by turns: rounding only (measured 0)
    assert got == pytest.approx(pm, abs=1e-12)
    assert lo < got <= hi
    assert phase_margin_deg(np.radians(phase_deg + 720.0)) == pytest.approx(got, abs=1e-12)


def test_di_preview_target_loop_measured_and_fitted_agree():
    # The DI preview target loop X/E has its phase near 0° at crossover, i.e. φ_m near
    # 180°: a (−180°, 180°] convention splits such loops into +179° and −170°.  Measured
    # points (exact frequency-domain simulation, vanderel2016's 20 target sines) and the
    # model on a fine grid must give the same branch; they differ only by the linear
    # interpolation between the two bracketing points.
    from analysis.synth import PAPER2_THETA
    from hoid.simulate import simulate_frequency

    plant, model = double_integrator(5.0), PreviewModel("DI", "preview")
    fset = load_forcing("vanderel2016")
    results = []
    for f_tau in (0.9, 1.0, 1.1, 1.2, 1.3):   # a small cohort: τ_f varied, φ_m from ≈ 70° past 180°
        theta = dict(PAPER2_THETA["DI"], tau_f=PAPER2_THETA["DI"]["tau_f"] * f_tau)
        fd = simulate_frequency(plant, model, theta, fset.target(1), None)
        w, H_ol = fd.omega_t, fd.coefs["t"]["x"] / fd.coefs["t"]["e"]
        meas = crossover(w, H_ol)
        fit = fitted_crossover(plant, model, model.vector(theta), loop="target", omega_range=(0.05, 50.0))
        assert meas.found and fit.found
        i = int(np.flatnonzero(w < meas.omega_c)[-1])
        # ω_c from points lies in the bracket; the phase differs by the interpolation
        # error, bounded by the phase change over the bracket (20–100° with these sparse
        # sines), never by a turn
        assert w[i] < fit.omega_c < w[i + 1]
        dphi = abs(np.degrees(np.angle(H_ol[i + 1] / H_ol[i])))
        assert abs(meas.phase_margin - fit.phase_margin) <= dphi + 1.0
        results.append((meas.phase_margin, fit.phase_margin))
    pm = np.array(results)
    lo, hi = PHASE_MARGIN_BRANCH
    assert np.all((pm > lo) & (pm <= hi))
    assert pm[:, 1].max() > 180.0          # the cohort straddles 180°: the old wrap would split it
    assert np.all(np.diff(pm[:, 1]) > 0)   # fitted margin grows with τ_f continuously


def test_forcing_bandwidth_on_every_shipped_set_and_scaling():
    # bentinck2020: full power up to k = 29 (1.518 rad/s), −20 dB above (Paper II Sec. IV-B1)
    b = load_forcing("bentinck2020")
    t = b.target(1)
    assert forcing_bandwidth(t.omega, t.amplitudes) == pytest.approx(2 * np.pi * 29 / 120, rel=1e-14, abs=0)
    d = b.disturbance
    w_d = forcing_bandwidth(d.omega, d.amplitudes)
    # vanderel2016 (Prelim. Table 7.1): target 0.240 → 0.057 after 1.414 rad/s,
    # disturbance 0.093 → 0.029 after 1.676 rad/s (printed to 3 decimals: ±5e-4;
    # measured 2.8e-4 and 4.8e-4)
    v = load_forcing("vanderel2016")
    assert forcing_bandwidth(v.target(1).omega, v.target(1).amplitudes) == pytest.approx(1.414, abs=5e-4)
    assert forcing_bandwidth(v.disturbance.omega, v.disturbance.amplitudes) == pytest.approx(1.676, abs=5e-4)
    # output-equivalent scaling: the injected signal is shaped by 1/|H_ce| (ω² for a
    # DI), whose rise hides the drop; the signal's own spectrum gives the designed ω_i
    for fs in (b, v):
        dd = fs.disturbance
        own = forcing_bandwidth(dd.omega, dd.amplitudes)
        for plant in (single_integrator(1.5), double_integrator(5.0)):
            inj = plant_input_disturbance(dd, plant)
            spec = forcing_spectrum(inj.omega, inj.amplitudes, scaling="output_equivalent", plant=plant)
            # scaled by |H_ce| and back: rounding only (measured 1.5e-16); the bandwidth
            # is one of the forcing frequencies, the same one (measured 0)
            np.testing.assert_allclose(spec, dd.amplitudes, rtol=1e-14)
            assert forcing_bandwidth(inj.omega, spec) == pytest.approx(own, rel=1e-15, abs=0)
            # plant_input scaling: the injected amplitudes are the signal's own
            np.testing.assert_array_equal(forcing_spectrum(dd.omega, dd.amplitudes), dd.amplitudes)
    assert w_d == pytest.approx(forcing_bandwidth(d.omega, d.amplitudes), rel=1e-15, abs=0)
    with pytest.raises(ParameterError, match="needs the plant"):
        forcing_spectrum(d.omega, d.amplitudes, scaling="output_equivalent")


def test_forcing_bandwidth_of_a_1_over_f_spectrum_is_its_highest_sine():
    # 11 sines, amplitudes ∝ 1/f, no attenuated shelf: the signal carries power up to its
    # last sine (the old "within 1 % of the maximum" rule returned the lowest one)
    # (one of the given frequencies: measured 0)
    w = np.geomspace(0.3, 9.0, 11)
    assert forcing_bandwidth(w, 1.0 / w) == pytest.approx(9.0, rel=1e-15, abs=0)
    # flat: the highest
    assert forcing_bandwidth(w[:4], np.ones(4)) == pytest.approx(w[3], rel=1e-15, abs=0)


SOURCED = {"omega_c0": 4.0, "tau_0": 0.3, "delta_tau": 0.05}  # caller constants (not shipped values)


def test_mcruer_rules_every_output_by_hand_with_caller_constants():
    w_i = 1.5
    p = mcruer_prediction("SI", w_i, constants={"SI": SOURCED})
    wc = 4.0 + 0.18 * w_i                 # App. Eq. 7.1
    tau_e = 0.3 - 0.05 * w_i              # App. Eq. 7.2
    # the same closed forms: rounding only (measured 0)
    assert p["omega_c"] == pytest.approx(wc, rel=1e-14, abs=0)
    assert p["tau_e"] == pytest.approx(tau_e, rel=1e-14, abs=0)
    assert p["phase_margin"] == pytest.approx(np.degrees(np.pi / 2 - tau_e * wc), rel=1e-14, abs=0)  # Eq. 7.3
    # caller constants have no recorded source: never "verified" or "sourced"
    assert p["verified"] is False and p["sourced"] is False and p["note"] == ""
    # a negative effective delay gives no prediction instead of a phase margin above 90°
    bad = mcruer_prediction("SI", 16.07, constants={"SI": SOURCED})
    assert bad["tau_e"] < 0 and np.isnan(bad["phase_margin"]) and np.isnan(bad["omega_c"])
    assert "tau_e" in bad["note"]


@pytest.mark.parametrize("kind", ["gain", "SI", "DI", "tf"])
def test_no_mcruer_number_without_a_source(kind):
    # the shipped file holds no constants: the thesis does not print them and the primary
    # sources at hand lack the tables, so every prediction is NaN with the reason
    assert mcruer_constants()["constants"] == {}
    p = mcruer_prediction(kind, 1.5)
    assert np.isnan(p["omega_c"]) and np.isnan(p["phase_margin"]) and np.isnan(p["tau_e"])
    assert p["sourced"] is False and p["verified"] is False and "qualitatively" in p["note"]


def test_mcruer_file_rejects_numbers_without_source_table_and_page(tmp_path):
    from hoid.errors import DataError

    base = 'kind = "crossover_adjustment"\nsource = "x"\nverified = true\n'
    f = tmp_path / "c.toml"
    f.write_text(base + "[constants.SI]\nomega_c0 = 4.8\ntau_0 = 0.36\ndelta_tau = 0.09\n"
                 'reference = "McRuer et al. (1965), AFFDL-TR-65-15"\ntable = "T1"\n')
    with pytest.raises(DataError, match="constants.SI has numbers without page"):
        mcruer_constants(str(f))
    f2 = tmp_path / "c2.toml"
    f2.write_text(base + "[constants.SI]\nomega_c0 = 4.8\ntau_0 = 0.36\ndelta_tau = 0.09\n"
                  'reference = "R"\ntable = "T1"\npage = "12"\n')
    assert mcruer_constants(str(f2))["constants"]["SI"]["page"] == "12"


def test_mcruer_checks_compare_the_measured_ordering_with_the_rule():
    import pandas as pd
    from analysis.crossover import MCRUER_RULES, mcruer_checks

    assert {r[0] for r in MCRUER_RULES} == {"bandwidth", "delay", "margin", "plant", "preview"}
    s = pd.DataFrame({"plant_kind": ["SI", "SI", "DI", "DI"],
                      "meas_t_omega_c": [2.0, 2.2, 1.5, 1.7], "meas_t_phase_margin": [40, 44, 50, 52],
                      "meas_d_omega_c": [np.nan, 2.0, np.nan, 2.5]})
    rows = {(r["loop"], r["expected"][:3]): r for r in mcruer_checks(s)}
    assert rows[("target", "ω_c")]["holds"] is True and rows[("target", "ω_c")]["measured"] == "2.1 vs 1.6 rad/s"
    assert rows[("target", "φ_m")]["holds"] is False           # 42 < 51 deg: against the rule
    assert rows[("disturbance", "ω_c")]["holds"] is False       # 2.0 < 2.5
    assert mcruer_checks(s[s["plant_kind"] == "SI"]) == []      # one plant: nothing to compare


def test_mcruer_constants_file_records_what_was_searched():
    d = mcruer_constants()
    text = d["source"] + " ".join(d["searched"])
    assert "App. 7.2" in d["source"]
    assert "AFFDL-TR-65-15" in text and "AGARD-AG-188" in text and "HFE-8" in text