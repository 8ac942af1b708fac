"""Cohort report: subject status with links, per-subject tables, cohort-average DFs,
repeated-measures statistics across conditions, and the method comparison of Paper II
Figs. 9–10 (estimates and VAF per method across subjects).

Statistics over fitted parameters (method comparison, box plots, the repeated-measures
tests of the estimates) use the fits whose verdict is ``good`` only
(:mod:`hoid.identify.verdict`); the report says how many fits each left out and for which
reasons.  The per-subject tables show every fit with its verdict."""

from __future__ import annotations

import html
from typing import Mapping

import numpy as np
import pandas as pd

from analysis.report import (SYMBOL, UNITS, _img, figure_png, fmt, html_table, mcruer_note, page_head,
                             provenance, verdict_cell)
from analysis.stats import compare_conditions

__all__ = ["cohort_report", "cohort_dfs", "method_comparison", "good_fits", "left_out", "STAT_QUANTITIES"]

#: Summary quantities compared across conditions (measured, model-free).
STAT_QUANTITIES = {"meas_t_omega_c": "ω<sub>c,t</sub> [rad/s]", "meas_t_phase_margin": "φ<sub>m,t</sub> [deg]",
                   "meas_d_omega_c": "ω<sub>c,d</sub> [rad/s]", "meas_d_phase_margin": "φ<sub>m,d</sub> [deg]",
                   "var_e_total": "σ²<sub>e</sub> [in²]", "noise_ratio": "σ²<sub>un</sub>/σ²<sub>u</sub> [-]"}


def cohort_dfs(dfs: pd.DataFrame) -> pd.DataFrame:
    """Cohort-average DFs: per (condition, DF, ω) the mean over subjects of the complex
    DF, and the between-subject SD of its magnitude (inch/inch or -), of its log10
    magnitude (decades: the spread as a log axis shows it) and of its phase about the
    mean (deg)."""
    if dfs.empty:
        return pd.DataFrame()
    d = dfs.copy()
    d["H"] = d["re"] + 1j * d["im"]
    rows = []
    for (cond, name, w), g in d.groupby(["condition", "df", "omega"], sort=False):
        H = g["H"].to_numpy()
        mu = H.mean()
        ph = np.degrees(np.angle(H * np.conj(mu)))  # phase about the mean, no wrap issue
        rows.append({"condition": cond, "df": name, "omega": w, "n": H.size, "magnitude": abs(mu),
                     "phase_deg": float(np.degrees(np.angle(mu))),
                     "sd_magnitude": float(np.std(np.abs(H), ddof=1)) if H.size > 1 else np.nan,
                     "sd_log10_magnitude": (float(np.std(np.log10(np.abs(H[H != 0])), ddof=1))
                                            if np.count_nonzero(H) > 1 else np.nan),
                     "sd_phase_deg": float(np.std(ph, ddof=1)) if H.size > 1 else np.nan})
    return pd.DataFrame(rows)


def good_fits(fits: pd.DataFrame) -> pd.DataFrame:
    """The fits whose verdict is ``good`` (tables without a verdict column: none)."""
    if not len(fits) or "verdict" not in fits:
        return fits.iloc[0:0]
    return fits[(fits["status"] == "ok") & (fits["verdict"] == "good")]


def left_out(fits: pd.DataFrame) -> pd.DataFrame:
    """Per condition and method: fits with an estimate, how many are good, how many were
    left out of the statistics and the tally of their reasons (e.g. ``at_bound:tau_f ×3``)."""
    ok = fits[fits["status"] == "ok"] if len(fits) else fits
    rows = []
    if ok.empty:
        return pd.DataFrame(rows)
    verdict = ok["verdict"] if "verdict" in ok else pd.Series("", index=ok.index)
    for (cond, m), g in ok.assign(verdict=verdict).groupby(["condition", "method"], sort=False):
        bad = g[g["verdict"] != "good"]
        tally: dict[str, int] = {}
        for rs in bad.get("reasons", pd.Series(dtype=str)).fillna(""):
            for x in str(rs).split(","):
                if x:
                    tally[x] = tally.get(x, 0) + 1
        rows.append({"condition": cond, "method": m, "fits": len(g), "good": len(g) - len(bad),
                     "left_out": len(bad),
                     "why": ", ".join(f"{k} ×{v}" for k, v in sorted(tally.items(), key=lambda kv: -kv[1]))
                     or ("no verdict recorded" if "verdict" not in ok else "–")})
    return pd.DataFrame(rows)


def method_comparison(fits: pd.DataFrame) -> pd.DataFrame:
    """Per condition and method (Paper II Figs. 9–10) over the *good* fits: subjects,
    median VAF and validation VAF, and per parameter the median and interquartile range
    across subjects."""
    ok = good_fits(fits)
    if ok.empty:
        return pd.DataFrame()
    params = [c[2:] for c in ok.columns if c.startswith("p_")]
    rows = []
    for (cond, m), g in ok.groupby(["condition", "method"], sort=False):
        r = {"condition": cond, "method": m, "n": g["subject"].nunique(), "vaf": g["vaf"].median(),
             "validation_vaf": g["validation_vaf"].median() if "validation_vaf" in g else np.nan}
        for p in params:
            v = g[f"p_{p}"].dropna()
            r[p] = (f"{fmt(v.median())} [{fmt(v.quantile(0.25))}–{fmt(v.quantile(0.75))}]" if len(v) else "–")
        rows.append(r)
    return pd.DataFrame(rows)


def _cohort_df_figure(cd: pd.DataFrame, condition: str, dfs: pd.DataFrame):
    from analysis.figures import PAGE_WIDTH_IN, _style
    import matplotlib.pyplot as plt

    sub = cd[cd["condition"] == condition]
    names = [n for n in ("H_cl_t", "H_cl_d", "H_ot", "H_ox") if (sub["df"].str.startswith(n)).any()]
    fig, axes = plt.subplots(2, len(names), figsize=(PAGE_WIDTH_IN, 5.2), squeeze=False, sharex=True)
    for j, n in enumerate(names):
        g = sub[sub["df"].str.startswith(n)].sort_values("omega")
        raw = dfs[(dfs["condition"] == condition) & dfs["df"].str.startswith(n)]
        am, ap = axes[0, j], axes[1, j]
        am.loglog(raw["omega"], raw["magnitude"], ".", color="0.6", ms=3, label="subjects")
        band_mag, band_ph = cohort_bands(g)
        am.fill_between(g["omega"], *band_mag, color="#aed6f1", alpha=0.7,
                        label="± SD between subjects (log magnitude, phase about the mean)")
        am.loglog(g["omega"], g["magnitude"], "o-", color="#1b4f72", ms=4, label="cohort mean")
        ph = wrap_phase_deg(g["phase_deg"].to_numpy())
        ap.fill_between(g["omega"], *band_ph, color="#aed6f1", alpha=0.7)
        ap.semilogx(g["omega"], ph, "o-", color="#1b4f72", ms=4)
        mags = np.concatenate([raw["magnitude"].to_numpy(), g["magnitude"].to_numpy()])
        mags = mags[np.isfinite(mags) & (mags > 0)]
        if mags.size:  # the axis spans the data, never a clipped band edge
            am.set_ylim(mags.min() / 2.0, mags.max() * 2.0)
        ap.set_ylim(-285.0, 105.0)
        ap.set_yticks(np.arange(-270, 91, 90))
        am.set_title(n.replace("H_", "H ").replace("_", ","))
        ap.set_xlabel(r"$\omega$ [rad/s]")
        _style(am)
        _style(ap)
    axes[0, 0].set_ylabel("magnitude [-]")
    axes[1, 0].set_ylabel("phase [deg]")
    h, lab = axes[0, 0].get_legend_handles_labels()
    fig.legend(h, lab, loc="lower center", ncol=3, frameon=False)
    fig.suptitle(f"{condition}: cohort-average describing functions")
    fig.tight_layout(rect=(0, 0.07, 1, 0.96))
    return fig


def wrap_phase_deg(phase_deg: np.ndarray) -> np.ndarray:
    """Phases wrapped into (−270°, 90°] (deg), the window of the subject Bode plots' first
    point: a mean curve that crosses −180° a few times stays on the axis, never drifts by
    turns as an unwrap over noisy high frequencies does."""
    ph = np.asarray(phase_deg, dtype=float)
    return ph - 360.0 * np.ceil((ph - 90.0) / 360.0)


def cohort_bands(g: pd.DataFrame) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """The ±1 SD bands of one cohort DF (rows of :func:`cohort_dfs` sorted by ω).

    Magnitude: ``|mean| · 10^(±SD of log10|H|)`` -- symmetric on a log axis and always
    positive; phase: the wrapped mean phase ± the SD of the phases about the mean (deg).
    """
    mag = g["magnitude"].to_numpy(dtype=float)
    s = g["sd_log10_magnitude"].to_numpy(dtype=float) if "sd_log10_magnitude" in g else np.full(mag.size, np.nan)
    f = 10.0 ** np.nan_to_num(s, nan=0.0)
    ph = wrap_phase_deg(g["phase_deg"].to_numpy())
    sp = np.nan_to_num(g["sd_phase_deg"].to_numpy(dtype=float), nan=0.0)
    return (mag / f, mag * f), (ph - sp, ph + sp)


def _parameter_stats(summary: pd.DataFrame, fits: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Every parameter of every method compared between the conditions that share a plant
    kind (a K_e of a 1/s and of a 1/s² plant are different quantities); good fits only."""
    ok = good_fits(fits)
    omni, post = [], []
    if ok.empty or "plant_kind" not in ok:
        return pd.DataFrame(), pd.DataFrame()
    for (kind, m), g in ok.groupby(["plant_kind", "method"], sort=False):
        cols = [c for c in g.columns if c.startswith("p_") and g[c].notna().any()]
        o, p = compare_conditions(g, cols)
        for df in (o, p):
            if len(df):
                df["quantity"] = [f"{html.escape(str(m))} {SYMBOL.get(q[2:], html.escape(q[2:]))} "
                                  f"[{UNITS.get(q[2:], '')}] ({html.escape(str(kind))})" for q in df["quantity"]]
        omni.append(o)
        post.append(p)
    omni = [o for o in omni if len(o)]
    post = [p for p in post if len(p)]
    return (pd.concat(omni, ignore_index=True) if omni else pd.DataFrame(),
            pd.concat(post, ignore_index=True) if post else pd.DataFrame())


def _subject_link(s: str) -> str:
    e = html.escape(s)
    return f"<a href='../{e}/report.html'>{e}</a>"


def cohort_report(tables: Mapping[str, pd.DataFrame], status: pd.DataFrame) -> str:
    """HTML report of a cohort (``tables``: the concatenated subject tables)."""
    from analysis.cohort_figures import cohort_box_figure

    summary, fits, dfs = (tables.get(k, pd.DataFrame()) for k in ("summary", "fits", "dfs"))
    prov = provenance()
    st = status.copy()
    st["report"] = [_subject_link(s) if r != "failed" else "–" for s, r in zip(st["subject"], st["status"])]
    out = [page_head("Cohort report"), "<h1>Cohort analysis</h1>",
           f"<p class='meta'>{len(status)} subjects · manctl {prov['version']} (git {prov['git_revision']}) · "
           f"{prov['created_utc']}</p>",
           "<ul class='toc'><li><a href='#subjects'>Subjects</a></li><li><a href='#conditions'>Per condition</a></li>"
           "<li><a href='#stats'>Statistics across conditions</a></li><li><a href='#methods'>Method comparison</a></li>"
           "<li><a href='#dfs'>Cohort-average describing functions</a></li>"
           "<li><a href='#persubject'>Per-subject tables</a></li></ul>",
           f"<div class='note'>Per-subject definitions: see each subject report. {mcruer_note()}.</div>",
           "<h2 id='subjects'>Subjects</h2>"]
    rows = "".join(f"<tr><td class='l'>{r['report']}</td><td class='l'>{html.escape(str(r['status']))}</td>"
                   f"<td>{fmt(r['wall_time'])}</td><td class='l'>{html.escape(str(r['message'] or ''))}</td></tr>"
                   for _, r in st.iterrows())
    out.append("<table><tr><th class='l'>subject (report)</th><th class='l'>status</th><th>time [s]</th>"
               f"<th class='l'>message</th></tr>{rows}</table>")
    if len(summary):
        num = [c for c in ("n_runs", "var_e_total", "var_u_total", "noise_ratio", "meas_t_omega_c",
                           "meas_t_phase_margin", "meas_d_omega_c", "meas_d_phase_margin") if c in summary]
        g = summary.groupby("condition", sort=False)[num]
        mean, sd, n = g.mean(), g.std(), g.count()
        cells = []
        for cond in mean.index:
            tds = [f"<td class='l'>{html.escape(cond)}</td><td>{int(summary['condition'].eq(cond).sum())}</td>"]
            for c in num[1:]:
                k = int(n.loc[cond, c])
                tds.append("<td>–</td>" if k == 0 else
                           f"<td>{fmt(mean.loc[cond, c])}" + (f" ± {fmt(sd.loc[cond, c])}" if k > 1 else "") + "</td>")
            cells.append("<tr>" + "".join(tds) + "</tr>")
        heads = {"var_e_total": "σ²<sub>e</sub> [in²]", "var_u_total": "σ²<sub>u</sub> [in²]",
                 "noise_ratio": "σ²<sub>un</sub>/σ²<sub>u</sub> [-]", **STAT_QUANTITIES}
        out += ["<h2 id='conditions'>Per condition (mean ± SD across subjects)</h2>",
                "<table><tr><th class='l'>condition</th><th>subjects</th>" +
                "".join(f"<th>{heads.get(c, c)}</th>" for c in num[1:]) + "</tr>" + "".join(cells) + "</table>"]
        out.append("<h2 id='stats'>Statistics across conditions</h2>")
        out.append("<p class='meta'>One-way repeated-measures ANOVA (statsmodels AnovaRM; no sphericity "
                   "correction; effect size partial η²) over the conditions where a quantity is defined; "
                   "post-hoc paired t-tests between conditions with Holm's correction per quantity, effect "
                   "size Cohen's d<sub>z</sub>. Subjects missing a condition are left out (n = subjects used).</p>")
        omni, post = compare_conditions(summary, list(STAT_QUANTITIES))
        omni_p, post_p = _parameter_stats(summary, fits)
        ocols = {"quantity": "quantity", "conditions": "conditions", "n": "n", "F": "F",
                 "df1": "df<sub>1</sub>", "df2": "df<sub>2</sub>", "p": "p", "eta2_partial": "η²<sub>p</sub>"}
        pcols = {"quantity": "quantity", "a": "a", "b": "b", "n": "n", "mean_diff": "mean a − b", "t": "t",
                 "p": "p", "p_holm": "p (Holm)", "d_z": "d<sub>z</sub>"}
        if len(omni):
            omni = omni.assign(quantity=[STAT_QUANTITIES.get(v, html.escape(v)) for v in omni["quantity"]])
            post = post.assign(quantity=[STAT_QUANTITIES.get(v, html.escape(v)) for v in post["quantity"]])
            out += ["<h3>Measured quantities</h3>",
                    html_table(omni, ocols, left=("quantity", "conditions"), raw=("quantity",)),
                    "<details><summary>Post-hoc pairs (paired t, Holm)</summary>" +
                    html_table(post, pcols, left=("quantity", "a", "b"), raw=("quantity",)) + "</details>"]
        else:
            out.append("<p>Fewer than two subjects share two conditions: no statistics.</p>")
        if len(omni_p):
            out += ["<h3>Estimated parameters (per method, between conditions of the same plant)</h3>",
                    "<details><summary>Repeated-measures ANOVA per method and parameter</summary>" +
                    html_table(omni_p, ocols, left=("quantity", "conditions"), raw=("quantity",)) + "</details>",
                    "<details><summary>Post-hoc pairs (paired t, Holm)</summary>" +
                    html_table(post_p, pcols, left=("quantity", "a", "b"), raw=("quantity",)) + "</details>"]
    if len(fits) and (fits["status"] == "ok").any():
        mc = method_comparison(fits)
        lo = left_out(fits)
        params = [c for c in mc.columns if c not in ("condition", "method", "n", "vaf", "validation_vaf")]
        cols = {"condition": "condition", "method": "method", "n": "subjects (good fits)", "vaf": "VAF median [%]",
                "validation_vaf": "VAF<sub>val</sub> median [%]"}
        cols.update({p: f"{SYMBOL.get(p, html.escape(p))} [{UNITS.get(p, '')}] median [IQR]" for p in params})
        n_out = int(lo["left_out"].sum()) if len(lo) else 0
        out += ["<h2 id='methods'>Method comparison (Paper II Figs. 9–10)</h2>",
                f"<p class='meta'>Good fits only (verdict, see the subject reports): {n_out} of "
                f"{int(lo['fits'].sum()) if len(lo) else 0} fits with an estimate were left out of this table, "
                "the box plots and the parameter statistics; which and why:</p>",
                html_table(lo, {"condition": "condition", "method": "method", "fits": "fits", "good": "good",
                                "left_out": "left out", "why": "reasons (count)"},
                           left=("condition", "method", "why")),
                html_table(mc, cols, left=("condition", "method") + tuple(params)) if len(mc) else
                "<p class='warn'>No good fits: no method comparison.</p>"]
        canon = list(SYMBOL)
        pnames = sorted((c[2:] for c in fits.columns if c.startswith("p_")),
                        key=lambda n: canon.index(n) if n in canon else len(canon))
        good = good_fits(fits)
        for cond in dict.fromkeys(good["condition"]):
            out.append(_img(figure_png(cohort_box_figure(good, cond, pnames)), f"estimates {cond} (good fits)"))
    if len(dfs):
        cd = cohort_dfs(dfs)
        out.append("<h2 id='dfs'>Cohort-average describing functions</h2>")
        for cond in dict.fromkeys(cd["condition"]):
            out.append(_img(figure_png(_cohort_df_figure(cd, cond, dfs)), f"cohort DFs {cond}"))
    out.append("<h2 id='persubject'>Per-subject tables</h2>")
    if len(fits):
        ok = fits[fits["status"] == "ok"]
        pn = [c for c in fits.columns if c.startswith("p_")]
        for cond in dict.fromkeys(fits["condition"]):
            sub = ok[ok["condition"] == cond].sort_values(["method", "subject"])
            pcols = [c for c in pn if sub[c].notna().any()]
            if "verdict" in sub:
                sub = sub.assign(verdict_html=[verdict_cell(v, r) for v, r in zip(sub["verdict"], sub["reasons"])])
            cols = {"subject": "subject", "method": "method", "verdict_html": "verdict", "vaf": "VAF [%]",
                    "validation_vaf": "VAF<sub>val</sub> [%]"}
            cols.update({c: f"{SYMBOL.get(c[2:], html.escape(c[2:]))} [{UNITS.get(c[2:], '')}]" for c in pcols})
            cols["at_bound"] = "at bound"
            out.append(f"<details{' open' if cond == next(iter(dict.fromkeys(fits['condition']))) else ''}>"
                       f"<summary>{html.escape(cond)}: parameters and VAF per subject, with each fit's verdict (all fits)</summary>" +
                       html_table(sub, cols, left=("subject", "method", "verdict_html", "at_bound"),
                                  raw=("verdict_html",)) + "</details>")
    out.append("</body></html>")
    return "\n".join(out)
