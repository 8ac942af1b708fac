"""Cohort statistics (checked by hand on a tiny table) and the cohort report of a
3-subject batch: links both ways, per-subject tables, statistics, points below n = 8."""

from __future__ import annotations

import re

import numpy as np
import pandas as pd
import pytest

from analysis.stats import compare_conditions, holm, paired_posthoc, rm_anova


def _tiny():
    # 3 subjects × 3 conditions
    x = np.array([[1.0, 2.0, 4.0],
                  [2.0, 2.5, 5.0],
                  [1.5, 3.5, 5.5]])
    rows = [{"subject": f"S{i}", "condition": c, "v": x[i, j]}
            for i in range(3) for j, c in enumerate(("A", "B", "C"))]
    return x, pd.DataFrame(rows)


def test_rm_anova_by_hand():
    x, df = _tiny()
    n, k = x.shape
    g = x.mean()
    ss_c = n * np.sum((x.mean(0) - g) ** 2)          # conditions
    ss_s = k * np.sum((x.mean(1) - g) ** 2)          # subjects
    ss_e = np.sum((x - g) ** 2) - ss_c - ss_s         # residual
    F = (ss_c / (k - 1)) / (ss_e / ((n - 1) * (k - 1)))
    r = rm_anova(df, "v")
    assert (r["n"], r["k"], r["df1"], r["df2"]) == (3, 3, 2, 4)
    assert r["F"] == pytest.approx(F, rel=1e-10)
    from scipy.stats import f as fdist

    assert r["p"] == pytest.approx(fdist.sf(F, 2, 4), rel=1e-8)
    assert r["eta2_partial"] == pytest.approx(ss_c / (ss_c + ss_e), rel=1e-12)


def test_paired_posthoc_by_hand():
    x, df = _tiny()
    ph = paired_posthoc(df, "v").set_index(["a", "b"])
    d = x[:, 0] - x[:, 2]                               # A − C
    t = d.mean() / (d.std(ddof=1) / np.sqrt(3))
    assert ph.loc[("A", "C"), "t"] == pytest.approx(t, rel=1e-10)
    assert ph.loc[("A", "C"), "d_z"] == pytest.approx(d.mean() / d.std(ddof=1), rel=1e-12)
    # Holm: the smallest of m = 3 p-values × 3, the next × 2 (monotone), the largest × 1
    p = ph["p"].to_numpy()
    np.testing.assert_allclose(ph["p_holm"].to_numpy(), holm(p))
    o = np.argsort(p)
    assert holm(p)[o[0]] == pytest.approx(min(1, 3 * p[o[0]]))
    assert holm(p)[o[1]] == pytest.approx(min(1, max(3 * p[o[0]], 2 * p[o[1]])))
    assert holm([0.01, 0.04, 0.03]).tolist() == pytest.approx([0.03, 0.06, 0.06])


def test_compare_conditions_drops_incomplete_subjects():
    x, df = _tiny()
    df = pd.concat([df, pd.DataFrame([{"subject": "S9", "condition": "A", "v": 9.0}])])
    omni, post = compare_conditions(df, ["v", "missing"])
    assert list(omni["quantity"]) == ["v"] and int(omni["n"].iloc[0]) == 3   # S9 lacks B and C
    assert len(post) == 3


@pytest.mark.slow
def test_cohort_report_of_three_subjects(tmp_path):
    from analysis.batch import COHORT_DIR, run_batch
    from analysis.synth import write_simulated_subject
    from tests.analysis.conftest import SMALL_CONDITIONS

    root = tmp_path / "root"
    for i, f in enumerate((0.9, 1.0, 1.1), start=1):
        write_simulated_subject(root / f"S0{i}", f"S0{i}", conditions=SMALL_CONDITIONS, n_runs=2, seed=i,
                                theta_scale={"K_e": f, "tau_v": 2 - f})
    s = run_batch(root, tmp_path / "out", n_workers=1, processes=False, progress=False,
                  methods=["CLDF_t"])
    assert s.ok
    html = (tmp_path / "out" / COHORT_DIR / "report.html").read_text()
    # links both ways
    for subj in ("S01", "S02", "S03"):
        assert f"href='../{subj}/report.html'" in html
        sub = (tmp_path / "out" / subj / "report.html").read_text()
        assert f"href='../{COHORT_DIR}/report.html'" in sub
    assert "Statistics across conditions" in html and "AnovaRM" in html and "Holm" in html
    assert "Method comparison (Paper II Figs. 9–10)" in html
    assert "Cohort-average describing functions" in html
    assert "parameters and VAF per subject" in html
    assert "– ± –" not in html
    # one cohort-DF figure per condition, one estimates figure per condition with a good
    # fit (2 runs per condition: no jackknife interval, so every fit is doubtful here)
    import pandas as pd

    fits = pd.read_parquet(tmp_path / "out" / COHORT_DIR / "fits.parquet")
    n_good = fits.loc[fits["verdict"] == "good", "condition"].nunique()
    assert len(re.findall(r"data:image/png;base64,", html)) == 2 + n_good
    assert "were left out of this table" in html
    assert "http://" not in html and "https://" not in html
