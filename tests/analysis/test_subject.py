"""Subject analysis: tables, identification isolation, outputs and the report."""

from __future__ import annotations

import base64
import os
import re
import stat
from html.parser import HTMLParser

import numpy as np
import pandas as pd
import pytest

from analysis.subject import analyse_condition, analyse_subject
from analysis.output import write_outputs
from analysis.tables import subject_tables
from hoid.identify import registry
from hoid.models.remnant import RemnantSpec
from hoid.simulate import simulate_runs


@pytest.fixture(scope="module")
def result(sim_subject):
    return analyse_subject(sim_subject, methods=["U2_td", "CLDF_t"])


def test_tables(result):
    t = subject_tables(result)
    s = t["summary"].set_index("condition")
    assert list(s.index) == ["SI-ftfd", "DI-ft"]
    assert s.loc["SI-ftfd", "disturbance"] and not s.loc["DI-ft", "disturbance"]
    # requested noise ratios 0.3 and 0.6: simulate_time tunes each run's spectral
    # estimate to them to rounding; the analysis re-estimates from the stored run and
    # lands within a few 1e-9: regression tripwire (measured <= 6.9e-9 relative per run)
    assert s.loc["SI-ftfd", "noise_ratio"] == pytest.approx(0.3, rel=2e-8)
    assert s.loc["DI-ft", "noise_ratio"] == pytest.approx(0.6, rel=2e-8)
    parts = s[["var_u_target", "var_u_disturbance", "var_u_remnant"]].sum(axis=1)
    np.testing.assert_allclose(parts, s["var_u_total"], rtol=1e-14)   # a sum of parts (measured 0)
    assert np.isfinite(s.loc["SI-ftfd", "meas_d_omega_c"]) and np.isnan(s.loc["DI-ft", "meas_d_omega_c"])
    f = t["fits"].set_index(["condition", "method"])
    assert f.loc[("DI-ft", "U2_td"), "status"] == "not applicable"
    assert "disturbance" in f.loc[("DI-ft", "U2_td"), "message"]
    ok = f[f["status"] == "ok"]
    assert len(ok) == 3
    # the true model structure fits 3-run averages well: SI VAF > 90 %, DI (noise ratio
    # 0.6) > 70 % (Paper II reports 60–80 % on real DI data, ~95 % on SI); regression
    # tripwires at twice the measured unexplained variance (SI 94.9–99.5 %, DI 84.5 %)
    assert (ok.loc["SI-ftfd", "vaf"] > 90).all() and (ok.loc["DI-ft", "vaf"] > 70).all()
    assert ok["fit_t_omega_c"].notna().all() and ok["fit_t_phase_margin"].notna().all()
    dfs = t["dfs"]
    assert set(dfs["df"]) >= {"H_cl_t", "H_cl_d", "H_ot", "H_ox", "H_ol_t"}
    assert len(t["runs"]) == 6 and t["issues"].empty


def test_a_failing_method_does_not_stop_the_others(sim_subject, monkeypatch):
    def broken(data, **options):
        raise RuntimeError("boom")

    monkeypatch.setitem(registry._REGISTRY, "TEST_broken",
                        registry.Method("TEST_broken", "nelder-mead", broken, needs_disturbance=False,
                                        data_used="H_cl,t", options=()))
    res = analyse_subject(sim_subject, methods=["TEST_broken", "CLDF_t"])
    f = subject_tables(res)["fits"]
    assert set(f.loc[f["method"] == "TEST_broken", "status"]) == {"failed"}
    assert f.loc[f["method"] == "TEST_broken", "message"].str.contains("RuntimeError: boom").all()
    assert set(f.loc[f["method"] == "CLDF_t", "status"]) == {"ok"}


def test_unknown_method_is_refused(sim_subject):
    with pytest.raises(ValueError, match="unknown identification method 'nope'; valid methods"):
        analyse_subject(sim_subject, methods=["nope"])


def test_frequency_data_straight_from_the_simulator(case, forcing):
    plant, model, theta = case
    fd = simulate_runs(plant, model, theta, [forcing.target(r) for r in (1, 2)], forcing.disturbance,
                       remnant=RemnantSpec(0.3), seed=3, preview_time=2.0,
                       meta={"condition": f"{plant.kind}-sim"})
    c = analyse_condition(fd, methods=["U2_td"])
    assert c.condition == f"{plant.kind}-sim"
    assert c.noise_ratio.shape == (2,)
    # tuned per run, re-estimated by the analysis: regression tripwire (measured 2.0e-9)
    assert c.noise_ratio == pytest.approx(0.3, rel=2e-8)
    assert c.fits[0].status == "ok" and c.margins_t.found and c.margins_d.found


@pytest.mark.slow
def test_outputs_and_report(result, tmp_path):
    folder = write_outputs(result, tmp_path)
    for name in ("summary", "fits", "dfs", "runs", "issues"):
        pd.testing.assert_frame_equal(pd.read_parquet(folder / f"{name}.parquet"),
                                      subject_tables(result)[name], check_dtype=False)
        assert (folder / f"{name}.csv").is_file()
    assert (folder / "freqdata_SI-ftfd.parquet").is_file()
    html = (folder / "report.html").read_text()
    imgs = re.findall(r'src="data:image/png;base64,([^"]+)"', html)
    # variance, crossover; per condition traces, one Bode per fitted method, the open
    # loops, spectra: SI-ftfd has U2_td and CLDF_t, DI-ft (no disturbance) only CLDF_t
    assert len(imgs) == 2 + (1 + 2 + 1 + 1) + (1 + 1 + 1 + 1)
    assert all(base64.b64decode(i)[:8] == b"\x89PNG\r\n\x1a\n" for i in imgs)
    assert "http://" not in html and "https://" not in html  # self-contained
    assert "U2_td" in html and "SI-ftfd" in html
    page = _parse(html)
    assert page.hrefs and all(h[1:] in page.ids for h in page.hrefs if h.startswith("#"))  # TOC resolves
    assert {"Run quality", "Training curve", "Summary per condition"} <= set(page.h2)
    assert page.n_tables >= 5
    # McRuer: no shipped constant has a source, so the rules are in words and no number
    assert "shown qualitatively, without predicted numbers" in html and "higher phase margins" in html
    assert "McRuer ω" not in html and "McRuer φ" not in html
    assert "one 120 s base period after a 8 s run-in" in html   # from the data, not a fixed text
    # the virtual operator's true parameters are shown beside the fits
    assert ">true<" in html and "virtual operator" in html
    # readable by other users: modes as the umask says (files 0666 & ~umask, folders 0777 & ~umask)
    um = os.umask(0)
    os.umask(um)
    assert stat.S_IMODE(folder.stat().st_mode) == 0o777 & ~um
    for f in folder.iterdir():
        assert stat.S_IMODE(f.stat().st_mode) == 0o666 & ~um, f
    # a second write replaces the folder atomically (no leftovers, no temporary folders)
    (folder / "stale.txt").write_text("old")
    write_outputs(result, tmp_path, report=False)
    assert not (folder / "stale.txt").exists() and not (folder / "report.html").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["S01"]


class _Page(HTMLParser):
    def __init__(self):
        super().__init__()
        self.hrefs, self.ids, self.h2, self.n_tables, self._in_h2 = [], set(), [], 0, False

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if "id" in a:
            self.ids.add(a["id"])
        if tag == "a" and "href" in a:
            self.hrefs.append(a["href"])
        if tag == "table":
            self.n_tables += 1
        self._in_h2 = tag == "h2"

    def handle_data(self, data):
        if self._in_h2 and data.strip():
            self.h2.append(data.strip())
            self._in_h2 = False


def _parse(text: str) -> _Page:
    p = _Page()
    p.feed(text)
    return p


def test_run_quality_lists_unused_runs_with_their_timing(sim_subject, tmp_path):
    """A measurement run that was not used (status not complete) appears in the quality
    table with its status and timing from the metadata."""
    import json
    import shutil

    from experiment.runfile import read_meta, read_run, write_run

    folder = tmp_path / "S01"
    shutil.copytree(sim_subject, folder)
    src = sorted(folder.glob("*DI-ft*.parquet"))[0]
    run = read_run(src)
    cols, meta = run.columns, run.meta
    meta = dict(meta, status="partial", status_reason="stopped by the operator", run_index=99,
                timing={"missed_steps": 3, "doubled_steps": 1, "lateness_p99_ms": 7.5, "lateness_max_ms": 12.0,
                        "mode": "realtime"})
    name = "S01_DI-ft_meas_r099.parquet"
    write_run(folder / name, {k: cols[k] for k in cols}, meta)
    man = json.loads((folder / "session.json").read_text())
    man["runs"].append({"run_index": 99, "condition": "DI-ft", "phase": "measurement", "file": name,
                        "status": "partial"})
    (folder / "session.json").write_text(json.dumps(man))
    assert read_meta(folder / name)["status"] == "partial"
    res = analyse_subject(folder, methods="none")
    q = subject_tables(res)["quality"].set_index("file")
    assert not q.loc[name, "used"] and q.loc[name, "status"] == "partial"
    assert q.loc[name, "missed_steps"] == 3 and q.loc[name, "lateness_p99_ms"] == 7.5
    assert q["used"].sum() == 6          # the 2 × 3 runs analysed
