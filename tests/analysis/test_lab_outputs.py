"""What a lab reads off the analysis: honest durations and progress of the subject and
batch commands, cohort spread bands in log magnitude and wrapped phase, the crossover
and phase margin marked on the open-loop Bode plots."""

from __future__ import annotations

import re
import shutil
import time

import numpy as np
import pandas as pd
import pytest

from analysis.__main__ import main
from analysis.batch import run_batch
from analysis.cohort import cohort_bands, cohort_dfs, wrap_phase_deg


def test_wrapped_phase_stays_in_one_turn():
    ph = wrap_phase_deg(np.array([700.0, -200.0, 90.0, 90.5, -270.0, -630.0]))
    np.testing.assert_allclose(ph, [-20.0, -200.0, 90.0, -269.5, 90.0, 90.0], rtol=0, atol=1e-12)
    assert np.all((ph > -270.0) & (ph <= 90.0))


def test_cohort_band_is_a_log_magnitude_band_about_the_mean():
    # three subjects at one frequency: |H| = 0.01 · 10^(−0.7, 0, +0.7), phases −170°, −180°,
    # +170° (= −190°): the band must stay positive and symmetric on a log axis, and the
    # phase SD is taken about the mean, not across the ±180° cut
    mags = 0.01 * 10.0 ** np.array([-0.7, 0.0, 0.7])
    phs = np.radians([-170.0, 180.0, 170.0])
    H = mags * np.exp(1j * phs)
    dfs = pd.DataFrame({"subject": ["A", "B", "C"], "condition": "DI", "df": "H_cl_t", "omega": 1.0,
                        "re": H.real, "im": H.imag})
    cd = cohort_dfs(dfs)
    assert cd.loc[0, "sd_log10_magnitude"] == pytest.approx(0.7, rel=1e-12)
    (lo, hi), (plo, phi) = cohort_bands(cd)
    mu = abs(H.mean())
    np.testing.assert_allclose([lo[0], hi[0]], [mu / 10 ** 0.7, mu * 10 ** 0.7], rtol=1e-12)
    assert lo[0] > 0  # the linear band (mean − SD of |H|) would go below zero here
    assert np.mean(np.abs(H)) - np.std(np.abs(H), ddof=1) < 0
    ph_mu = float(np.degrees(np.angle(H.mean()))) - 360.0  # 172.2° wrapped: −187.8°
    assert float(wrap_phase_deg(cd["phase_deg"].to_numpy())[0]) == pytest.approx(ph_mu, abs=1e-9)
    sd = np.degrees(np.std(np.angle(H * np.conj(H.mean())), ddof=1))
    np.testing.assert_allclose([plo[0], phi[0]], [ph_mu - sd, ph_mu + sd], rtol=0, atol=1e-9)
    # about the mean the phases differ by ~10°; taken across the ±180° cut they would
    # spread over ~200°
    assert sd < 20.0 < np.std(np.degrees(phs), ddof=1)


@pytest.mark.slow
def test_open_loop_bode_marks_crossover_and_phase_margin(sim_subject, tmp_path):
    from analysis.figures import open_loop_figure
    from analysis.subject import analyse_subject

    res = analyse_subject(sim_subject, methods="none")
    assert res.conditions
    for c in res.conditions:
        fig = open_loop_figure(c)
        axes = fig.axes
        n_loops = 2 if "H_ol_d" in c.dfs.responses else 1
        assert len(axes) == 2 * n_loops
        for m, am in zip([c.margins_t, c.margins_d][:n_loops], axes[:n_loops]):
            assert m.found
            # ω_c: a vertical line at it and the value in the annotation, as computed
            xs = [ln.get_xdata() for ln in am.get_lines() if len(ln.get_xdata()) == 2]
            assert any(np.allclose(x, m.omega_c) for x in xs), xs
            texts = [t.get_text() for t in am.texts]
            assert f"{m.omega_c:.3g} rad/s" in " ".join(texts)
        for m, ap in zip([c.margins_t, c.margins_d][:n_loops], axes[n_loops:]):
            texts = " ".join(t.get_text() for t in ap.texts)
            assert f"= {m.phase_margin:.1f}°" in texts
            # the arrow spans exactly φ_m: from the −180° line to the phase at ω_c
            arrows = [t for t in ap.texts if t.arrow_patch is not None]
            (x0, y0), (x1, y1) = arrows[0].xyann, arrows[0].xy
            assert x0 == x1 == pytest.approx(m.omega_c)
            assert y1 - y0 == pytest.approx(m.phase_margin, abs=1e-9)
        import matplotlib.pyplot as plt

        plt.close(fig)


@pytest.mark.slow
def test_subject_command_states_each_steps_duration(sim_subject, tmp_path, capsys):
    t0 = time.perf_counter()
    assert main(["subject", str(sim_subject), "--out", str(tmp_path / "o"), "--methods", "CLDF_t"]) == 0
    wall = time.perf_counter() - t0
    cap = capsys.readouterr()
    assert "  tables and report -> " in cap.err  # the report step says it started
    m = re.search(r"analysed in ([\d.]+) s, tables and report written in ([\d.]+) s "
                  r"\(total ([\d.]+) s\)", cap.out)
    assert m, cap.out
    a, w, total = map(float, m.groups())
    assert total == pytest.approx(a + w, abs=0.11)  # each printed to 0.1 s
    assert total <= wall + 0.05  # measured around the command in this test
    assert w > 0  # the report is not free and is not hidden in the total


@pytest.mark.slow
def test_batch_shows_steps_inside_a_subject_and_counts_honestly(sim_subject, tmp_path, capsys):
    root = tmp_path / "root"
    root.mkdir()
    shutil.copytree(sim_subject, root / "S01")
    out = tmp_path / "out"
    s = run_batch(root, out, n_workers=1, processes=False, progress=True, report=False,
                  methods=["CLDF_t"])
    err = capsys.readouterr().err
    assert s.ok and s.text().splitlines()[-2] == "1 analysed"
    # the worker's own steps reach the progress bar (conditions, methods, the tables)
    assert "S01: " in err and "CLDF_t" in err and "tables" in err
    assert re.search(r"S01: ok in [\d.]+ s", err)
    assert "cohort tables -> " in err and re.search(r"cohort written in [\d.]+ s", err)
    # nothing changed: nothing analysed, and the summary says so
    s2 = run_batch(root, out, n_workers=1, processes=False, progress=False, report=False,
                   methods=["CLDF_t"])
    assert [r["status"] for r in s2.records] == ["unchanged"]
    assert "0 analysed, 1 unchanged (earlier results kept)" in s2.text()
    assert "all subjects analysed" not in s2.text()


def _meta(mode, **timing):
    return {"condition": {"name": "DI"}, "phase": "measurement", "status": "complete",
            "duration": 2.0, "display": {"refresh_hz": 60.0},
            "timing": {"mode": mode, "missed_steps": 0, "doubled_steps": 0,
                       "lateness_p99_ms": 0.1, "lateness_max_ms": 0.3, **timing},
            "timing_verdict": {"ok": True, "reasons": [], "limits": {}},
            # frames at 0, 1/60, 3/60 s: one refresh period without a new frame
            "frames": {"t": [0.0, 1 / 60, 3 / 60], "k": [0, 1, 4], "ms": [2.0, 2.0, 2.0]}}


def test_run_quality_has_frame_statistics_a_verdict_and_na_in_fast_mode():
    from analysis.grouping import run_quality
    from analysis.report import _quality_view

    rt = run_quality(_meta("realtime", frames=3, frames_per_s=1.5, frame_interval_ms_p99=33.0,
                           display_delay_ms_p50=12.5, display_delay_ms_p99=20.0), "a.parquet")
    assert rt["timing_reasons"] == "ok" and rt["timing_ok"] is True
    assert rt["frames_per_s"] == 1.5 and rt["display_delay_ms_p50"] == 12.5
    assert rt["frames_skipped"] == 1  # recomputed from the frame times (not in this meta)
    fast = run_quality(_meta("fast"), "b.parquet")
    assert fast["timing_reasons"] == "n/a" and fast["timing_ok"] is None
    assert fast["frames_per_s"] is None and fast["frames_skipped"] is None
    view = _quality_view(pd.DataFrame([rt, fast]))
    assert view.loc[1, "timing_ok"] == "n/a" and view.loc[1, "frames_per_s"] == "n/a"
    assert view.loc[0, "timing_ok"] is True and view.loc[0, "frames_per_s"] == 1.5


def test_the_report_states_the_share_of_tau_v_the_setup_accounts_for():
    from analysis.report import delay_statement

    q = pd.DataFrame([{"timing_mode": "realtime", "used": True, "display_delay_ms_p50": d,
                       "input_age_ms_p50": a} for d, a in ((20.0, 5.0), (30.0, 7.0), (25.0, 6.0))]
                     + [{"timing_mode": "fast", "used": True, "display_delay_ms_p50": None,
                         "input_age_ms_p50": None}])
    fits = pd.DataFrame({"status": ["ok", "ok", "failed"], "p_tau_v": [0.30, 0.32, 9.0]})
    text = delay_statement(q, fits)
    # 25 ms + 6 ms = 31 ms of the median τ_v 0.31 s: 10 %
    assert "31.0 ms" in text and "10 % of the identified τ<sub>v</sub>" in text
    assert "photodiode" in text
    assert "n/a" in delay_statement(q[q["timing_mode"] == "fast"], fits)
