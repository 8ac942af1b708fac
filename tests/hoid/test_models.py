"""Known-answer tests of the plant and operator models (values derived by hand below)."""

import numpy as np
import pytest

from hoid.errors import ParameterError
from hoid.models import double_integrator, from_spec, gain, single_integrator, transfer_function
from hoid.models.loop import (closed_loop_disturbance, closed_loop_target, control_remnant,
                              control_target, open_loop_disturbance, open_loop_target, responses)
from hoid.models.operator import PreviewModel, VanDerElModel, model_for_plant, nms_response

SI_P2 = dict(K_e=1.25, tau_v=0.23, omega_nms=13.0, zeta_nms=0.13, K_f=1.0, tau_f=0.6, T_lf=0.15)
DI_P2 = dict(K_e=0.33, T_Le=1.27, tau_v=0.33, omega_nms=7.4, zeta_nms=0.13, K_f=0.95, tau_f=1.05, T_lf=1.15)


def test_plant_frequency_responses():
    # closed forms evaluated in a few flops: rounding only (measured <= 2e-16 relative)
    # SI 1.5/s at 2 rad/s: |H| = 0.75, phase -90 deg
    h = single_integrator(1.5).freqresp(2.0)
    assert abs(h) == pytest.approx(0.75, rel=1e-14, abs=0)
    assert np.degrees(np.angle(h)) == pytest.approx(-90.0, abs=1e-12)
    # DI 5/s^2 at 2 rad/s: 5/(j2)^2 = -1.25 -> |H| = 1.25, phase 180 deg
    h = double_integrator(5.0).freqresp(2.0)
    assert h.real == pytest.approx(-1.25, rel=1e-15, abs=0) and abs(h.imag) < 1e-14
    assert gain(2.0).freqresp(7.0) == pytest.approx(2.0, rel=1e-15, abs=0)
    # (s+1)/(s^2+2s+5) at 1 rad/s: (1+j)/(4+2j) = (1+j)(4-2j)/20 = (6+2j)/20
    h = transfer_function([1, 1], [1, 2, 5]).freqresp(1.0)
    assert h == pytest.approx(0.3 + 0.1j, rel=1e-14, abs=0)


def test_zoh_is_exact_for_held_input():
    # DI 5/s^2, input held at u=1 from rest: x(t) = 5 t^2/2 exactly at every sample
    dt = 0.01
    d = double_integrator(5.0).zoh(dt)
    s = np.zeros(d.n_states)
    for k in range(1, 301):
        s = d.A @ s + d.B[:, 0] * 1.0
    x = float(d.C[0] @ s)
    # ZOH is exact for a held input: 300 steps of rounding only (measured 3e-15)
    assert x == pytest.approx(5.0 * (300 * dt) ** 2 / 2, rel=1e-13, abs=0)
    # SI 1.5/s: ramp 1.5 t
    d = single_integrator(1.5).zoh(dt)
    s = np.zeros(1)
    for _ in range(100):
        s = d.A @ s + d.B[:, 0]
    assert float(d.C[0] @ s) == pytest.approx(1.5, rel=5e-14, abs=0)   # measured 6e-16


def test_plant_spec_errors():
    with pytest.raises(ParameterError, match="unknown plant 'TI'"):
        from_spec("TI")
    with pytest.raises(ParameterError, match="improper"):
        transfer_function([1, 0, 0], [1, 1])
    with pytest.raises(ParameterError, match="gain K=0.0"):
        single_integrator(0.0)
    assert from_spec({"type": "DI", "gain": 1.5}).num == (1.5,)
    p = from_spec("SI", 1.5)
    assert type(p).from_dict(p.to_dict()) == p


def test_nms_known_values():
    # at omega = omega_nms: w^2/((jw)^2 + 2 z w (jw) + w^2) = 1/(2 z j) -> |H| = 1/(2 z), -90 deg
    # rounding only (measured 1e-16 relative, 0 deg)
    h = nms_response(np.array([13.0]), 13.0, 0.13)[0]
    assert abs(h) == pytest.approx(1 / 0.26, rel=1e-14, abs=0)
    assert np.degrees(np.angle(h)) == pytest.approx(-90.0, abs=1e-12)


def test_preview_model_si_known_answer():
    m = PreviewModel("SI")
    w = 1.0
    # closed forms against the model's evaluation: rounding only (measured <= 2e-16)
    # H_op = K_f/(1 + 0.15 j) e^{j 0.6}: |.| = 1/sqrt(1.0225), angle = 0.6 - atan(0.15)
    hop = m.H_op(np.array([w]), SI_P2)[0]
    assert abs(hop) == pytest.approx(1 / np.sqrt(1.0225), rel=1e-14, abs=0)
    assert np.angle(hop) == pytest.approx(0.6 - np.arctan(0.15), abs=5e-15)
    # H_oe = 1.25 * 169/(169 - 1 + j 2*0.13*13) e^{-j 0.23}
    den = 168.0 + 1j * 3.38
    hoe = m.H_oe(np.array([w]), SI_P2)[0]
    assert abs(hoe) == pytest.approx(1.25 * 169 / abs(den), rel=1e-14, abs=0)
    assert np.angle(hoe) == pytest.approx(-np.arctan2(3.38, 168.0) - 0.23, abs=1e-14)
    assert m.H_ot([w], SI_P2)[0] == pytest.approx(hop * hoe, rel=1e-14, abs=0)
    assert m.H_ox([w], SI_P2)[0] == pytest.approx(hoe, rel=1e-14, abs=0)


def test_preview_model_di_and_gain_equalisation():
    w = np.array([2.0])
    m = PreviewModel("DI")
    heq = m.H_eq(w, DI_P2)[0]
    # rounding only (measured 0)
    assert heq == pytest.approx(0.33 * (1 + 2.54j), rel=1e-14, abs=0)   # K_e (1 + T_Le j w)
    mg = PreviewModel("gain")
    pg = dict(DI_P2, T_le=0.5)
    del pg["T_Le"]
    assert mg.H_eq(w, pg)[0] == pytest.approx(0.33 / (1 + 1.0j), rel=1e-14, abs=0)  # K_e/(1 + T_le j w)


def test_pursuit_and_compensatory_special_cases():
    w = np.linspace(0.1, 20, 50)
    pre = PreviewModel("SI", "preview")
    pur = PreviewModel("SI", "pursuit")
    com = PreviewModel("SI", "compensatory")
    p_pur = {k: SI_P2[k] for k in pur.names}
    p_com = {k: SI_P2[k] for k in com.names}
    # pursuit = preview with tau_f = 0 and T_lf -> 0; T_lf = 1e-12 leaves the factor
    # 1/(1 + j w T_lf), off by w T_lf <= 2e-11 at 20 rad/s (measured 2.0e-11)
    p0 = dict(SI_P2, tau_f=0.0, T_lf=1e-12)
    np.testing.assert_allclose(pur.H_ot(w, p_pur), pre.H_ot(w, p0), rtol=5e-11)
    # compensatory: H_ot = H_ox (crossover model, the operator responds to e only)
    np.testing.assert_allclose(com.H_ot(w, p_com), com.H_ox(w, p_com), rtol=0)
    assert com.names == ("K_e", "tau_v", "omega_nms", "zeta_nms")
    assert model_for_plant("DI", 0.0).display == "pursuit"


def test_full_model_reduces_to_prefilter_model():
    w = np.linspace(0.05, 30, 80)
    full = VanDerElModel()
    p = dict(DI_P2, T_le=0.0, K_n=0.0, tau_n=0.0, T_ln=0.0)
    red = PreviewModel("DI")
    # the same terms with zero extras: rounding only (measured 4e-16)
    np.testing.assert_allclose(full.H_ot(w, p), red.H_ot(w, DI_P2), rtol=1e-14)
    np.testing.assert_allclose(full.H_ox(w, p), red.H_ox(w, DI_P2), rtol=1e-14)
    # near viewpoint adds K_n jw/(1 + T_ln jw) e^{jw tau_n} H_nms e^{-jw tau_v}
    p2 = dict(p, K_n=0.5, tau_n=0.2, T_ln=0.3)
    extra = 0.5 * 1j * w / (1 + 0.3j * w) * np.exp(0.2j * w) * nms_response(w, 7.4, 0.13) * np.exp(-0.33j * w)
    # a difference of two model evaluations: cancellation rounding only (measured 1.2e-15)
    np.testing.assert_allclose(full.H_ot(w, p2) - full.H_ot(w, p), extra, rtol=1e-13, atol=1e-14)


def test_batched_evaluation_matches_loop():
    m = PreviewModel("DI")
    rng = np.random.default_rng(0)
    lo, up = np.array(m.spec.lower), np.array(m.spec.upper)
    th = lo + (up - lo) * rng.random((4, 3, len(m.names)))
    w = np.array([0.3, 1.0, 5.0])
    H = m.H_ot(w, th)
    assert H.shape == (4, 3, 3)
    for i in range(4):
        for j in range(3):
            np.testing.assert_allclose(H[i, j], m.H_ot(w, th[i, j]), rtol=1e-14)


def test_parameter_errors():
    m = PreviewModel("SI")
    with pytest.raises(ParameterError, match="lacks tau_f"):
        m.H_ot([1.0], {k: v for k, v in SI_P2.items() if k != "tau_f"})
    with pytest.raises(ParameterError, match="last axis must have length 7"):
        m.H_ot([1.0], np.ones(6))
    with pytest.raises(ParameterError, match="equalisation='TI'"):
        PreviewModel("TI")


def test_loop_identities():
    # App. Eqs. 4.1-4.3: U_CL = U_OL = H_ot F_t - H_ox (X + N) for arbitrary complex data
    rng = np.random.default_rng(1)
    Hce, Hot, Hox, Ft, N = (rng.normal(size=5) + 1j * rng.normal(size=5) for _ in range(5))
    # algebraic identities: rounding only (measured <= 3e-16)
    X = closed_loop_target(Hce, Hot, Hox) * Ft + (-Hce * Hox / (1 + Hce * Hox)) * N
    U = control_target(Hce, Hot, Hox) * Ft + control_remnant(Hce, Hox) * N
    np.testing.assert_allclose(U, Hot * Ft - Hox * (X + N), rtol=1e-14)
    np.testing.assert_allclose(X, Hce * U, rtol=1e-14)
    # target open loop X/E and disturbance open loop -U/(U + F_d)
    E = Ft - closed_loop_target(Hce, Hot, Hox) * Ft
    np.testing.assert_allclose(open_loop_target(Hce, Hot, Hox), closed_loop_target(Hce, Hot, Hox) * Ft / E, rtol=1e-14)
    Ud = -Hox * Hce / (1 + Hce * Hox)  # U per unit F_d
    np.testing.assert_allclose(open_loop_disturbance(Hce, Hox), -Ud / (Ud + 1), rtol=1e-14)
    np.testing.assert_allclose(closed_loop_disturbance(Hce, Hox), Hce * (Ud + 1), rtol=1e-14)


def test_di_crossover_depends_on_plant_gain():
    # The compensatory (disturbance) open loop H_ox H_ce of the Paper II Table II DI
    # operator (K_e = 0.33, T_Le = 1.27 s, NMS 7.4 rad/s, 0.13) on K/s^2.  Oracle:
    # python-control's gain crossings of the rational loop K K_e (1 + T_Le s) w_n^2 /
    # (s^2 (s^2 + 2 zeta w_n s + w_n^2)); the delay e^{-s tau_v} leaves |H_ol| unchanged.
    import control  # a dev dependency (pyproject.toml)

    m = PreviewModel("DI")
    p = DI_P2
    w = np.logspace(-1, 1.3, 4000)
    first = {}
    for K in (5.0, 1.5):
        wn2 = p["omega_nms"] ** 2
        L = control.tf([K * p["K_e"] * p["T_Le"] * wn2, K * p["K_e"] * wn2],
                       [1.0, 2 * p["zeta_nms"] * p["omega_nms"], wn2, 0.0, 0.0])
        wgc = np.sort(np.atleast_1d(control.stability_margins(L, returnall=True)[4]))
        first[K] = wgc[0]
        # the model's loop has magnitude 1 at every crossing (rounding only)
        at = np.abs(responses(double_integrator(K), m, p, wgc).H_ol_d)
        np.testing.assert_allclose(at, 1.0, rtol=1e-9)
        # and none below the first one
        assert np.all(np.abs(responses(double_integrator(K), m, p, w[w < 0.999 * wgc[0]]).H_ol_d) > 1.0)
    # the gain decides the crossover: about 2.46 rad/s with 5/s^2, 0.86 rad/s with 1.5/s^2
    # (data/README.md, "Known inconsistencies"); values of the oracle to 1e-3 rad/s
    assert first[5.0] == pytest.approx(2.4623, abs=1e-3) and first[1.5] == pytest.approx(0.8625, abs=1e-3)
