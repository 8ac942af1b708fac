"""Self-contained HTML reports (figures embedded as PNG data URIs)."""

from __future__ import annotations

import base64
import html
import io
from typing import TYPE_CHECKING, Any, Mapping, Sequence

import numpy as np
import pandas as pd

from hoid.models.parameters import PARAMETER_UNITS
from hoid.provenance import software, utc_now

if TYPE_CHECKING:  # pragma: no cover
    from analysis.subject import SubjectResult

__all__ = ["subject_report", "figure_png", "provenance", "fmt", "html_table", "page_head", "mcruer_note",
           "mcruer_section", "verdict_cell"]

_CSS = """
body{font-family:-apple-system,'Segoe UI',Helvetica,Arial,sans-serif;margin:2em auto;max-width:1180px;
color:#222;line-height:1.4;padding:0 1em}
h1{font-size:1.6em;border-bottom:2px solid #2471a3;padding-bottom:.2em}
h2{font-size:1.25em;margin-top:1.8em;color:#1b4f72}
h3{font-size:1.05em;margin-top:1.2em}
table{border-collapse:collapse;font-size:.82em;margin:.6em 0}
th,td{border:1px solid #ccd;padding:.25em .55em;text-align:right}
th{background:#eef3f8} td.l,th.l{text-align:left}
tr:nth-child(even) td{background:#fafbfd}
img{max-width:100%;border:1px solid #eee;margin:.4em 0}
td.bound{background:#fdebd0 !important;font-weight:bold} td.unid{background:#f5d0d0 !important;font-style:italic}
tr.doubtful td{background:#fff6e5} tr.failed td{background:#fbe3e3} td.verdict{text-align:left;white-space:normal;max-width:16em}
.v-good{color:#1e8449;font-weight:bold} .v-doubtful{color:#b9770e;font-weight:bold} .v-failed{color:#b03a2e;font-weight:bold}
.best{background:#e8f6ef;border-left:3px solid #1e8449;padding:.3em .8em} .toc{font-size:.9em;columns:2}
.tabs label{display:inline-block;padding:.2em .7em;margin:0 .2em .2em 0;border:1px solid #ccd;border-radius:3px;
cursor:pointer;font-size:.85em;background:#f4f6f8} .tabs input{display:none} .tabs .tab{display:none}
details{margin:.5em 0} summary{cursor:pointer;font-weight:bold}
.meta{color:#555;font-size:.85em} .warn{color:#a04000} .bad{color:#b03a2e}
.note{font-size:.82em;color:#444;background:#f7f7f2;border-left:3px solid #c9c38a;padding:.4em .8em}
"""


def figure_png(fig, dpi: int = 110) -> bytes:  # 110 dpi: see analysis.figures.DPI
    """PNG bytes of a matplotlib figure (closes it)."""
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    plt.close(fig)
    return buf.getvalue()


def _img(png: bytes, alt: str) -> str:
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{base64.b64encode(png).decode()}">'


def provenance() -> dict[str, str]:
    """Software version, git revision (short) and time of the report
    (:mod:`hoid.provenance`)."""
    sw = software()
    rev = sw["git_revision"]
    return {"version": sw["version"], "git_revision": rev[:7] if rev else "none",
            "created_utc": utc_now("seconds")}


def fmt(v: Any, digits: int = 3) -> str:
    """A table cell: numbers to ``digits`` significant digits, "–" for missing values."""
    if v is None or v is pd.NA or (isinstance(v, str) and v == ""):
        return "–"
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        if not np.isfinite(v):
            return "–"
        a = abs(v)
        if a != 0 and (a < 1e-3 or a >= 1e5):
            return f"{v:.{digits}e}"
        return f"{v:.{digits}g}" if a < 1 else f"{v:.{max(digits - 1, 1)}f}".rstrip("0").rstrip(".")
    return html.escape(str(v))


def html_table(df: pd.DataFrame, columns: Mapping[str, str], left: Sequence[str] = (),
               raw: Sequence[str] = ()) -> str:
    """An HTML table of ``columns`` (name -> header HTML) of ``df``; cells formatted by
    :func:`fmt` and escaped, except the ``raw`` columns (HTML the caller built)."""
    cols = [c for c in columns if c in df.columns]
    head = "".join(f'<th class="{"l" if c in left else ""}">{columns[c]}</th>' for c in cols)
    body = []
    for _, row in df.iterrows():
        body.append("<tr>" + "".join(
            f'<td class="{"l" if c in left else ""}">{row[c] if c in raw else fmt(row[c])}</td>'
            for c in cols) + "</tr>")
    return f"<table><tr>{head}</tr>{''.join(body)}</table>"


def _anchor(text: str) -> str:
    return "".join(ch if ch.isalnum() else "-" for ch in text).strip("-").lower()


def page_head(title: str) -> str:
    """Start of a self-contained page (inline CSS, no external resources)."""
    return (f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
            f"<style>{_CSS}</style></head><body>")


def mcruer_note() -> str:
    """How McRuer's rules are shown: numbers only from constants with a named source."""
    from analysis.crossover import mcruer_constants

    d = mcruer_constants()
    if d["constants"]:
        kinds = ", ".join(sorted(d["constants"]))
        return (f"McRuer: App. Eqs. 7.1–7.3 with the sourced constants for {html.escape(kinds)} "
                "(data/reference/crossover/mcruer_jex1967.toml names reference, table and page)")
    return ("McRuer: the rules of App. 7.2 are shown qualitatively, without predicted numbers: the "
            "thesis does not print the per-plant constants and no primary source of them is at hand "
            "(data/reference/crossover/mcruer_jex1967.toml)")


def mcruer_section(summary: pd.DataFrame) -> list[str]:
    """HTML of McRuer's rules: the sourced predictions (if any), the rules in words and
    the measured crossovers against their directions (:func:`analysis.crossover.mcruer_checks`)."""
    from analysis.crossover import MCRUER_RULES, mcruer_checks

    out = ["<h3>McRuer's verbal adjustment rules (compensatory tracking; App. 7.2)</h3>",
           f"<p class='meta'>{mcruer_note()}.</p>"]
    if "mcruer_t_omega_c" in summary and np.isfinite(pd.to_numeric(summary["mcruer_t_omega_c"],
                                                                   errors="coerce")).any():
        out.append(html_table(summary, _MCRUER_COLS, left=("condition", "plant_kind")))
    out.append("<ul>" + "".join(f"<li>{html.escape(text)} ({html.escape(src)})</li>"
                                for _, text, src in MCRUER_RULES) + "</ul>")
    checks = mcruer_checks(summary)
    if checks:
        out.append("<table><tr><th>rule</th><th>loop</th><th>expected</th><th>measured (mean)</th>"
                   "<th>as expected</th></tr>" + "".join(
                       f"<tr><td>{html.escape(c['rule'])}</td><td>{html.escape(c['loop'])}</td>"
                       f"<td>{html.escape(c['expected'])}</td><td>{html.escape(c['measured'])}</td>"
                       f"<td>{'–' if c['holds'] is None else ('yes' if c['holds'] else '<b>no</b>')}</td></tr>"
                       for c in checks) + "</table>")
    return out

    d = mcruer_constants()
    label = "verified constants" if d["verified"] else "<b>unverified constants</b>"
    return (f"McRuer: App. Eqs. 7.1–7.3 with {label} (data/reference/crossover/mcruer_jex1967.toml: "
            f"{html.escape(d['source'])})")


def _notes(res: "SubjectResult") -> str:
    """Definitions, with the numbers taken from the data analysed."""
    per = sorted({(float(c.data.base_period), float(c.traces.get("run_in", np.nan)) if c.traces else np.nan)
                  for c in res.conditions})
    win = "; ".join(f"one {T:g} s base period after a {ri:g} s run-in" if np.isfinite(ri)
                    else f"one {T:g} s base period" for T, ri in per) or "–"
    return f"""<div class="note"><b>Definitions.</b> Fourier coefficients over exactly {win}
(measurement window of each run, from the run files); runs averaged in the frequency domain after rotating
each run's target-frequency coefficients by minus its target phase (Paper II IV-B5); runs are averaged only
when they share their forcing (harmonics, amplitudes, disturbance phases and signs). DFs: H<sub>cl,t</sub>=X/F<sub>t</sub>,
H<sub>cl,d</sub>=X/F<sub>d</sub>; H<sub>ot</sub>, H<sub>ox</sub> by the multi-loop Fourier-coefficient
method (Prelim. Eqs. 2.1–2.4; hollow markers: end points that needed extrapolation).
Remnant at the forcing frequencies interpolated from the neighbouring remnant bins (App. 7.1);
noise ratio per run, then averaged. Open loops: target X/E at ω<sub>t</sub>, disturbance
−U/(U+F<sub>d</sub>) at ω<sub>d</sub>; φ<sub>m</sub> = 180° + ∠H<sub>ol</sub>(ω<sub>c</sub>) in the branch
(−90°, 270°] for measured and fitted loops alike (hoid.metrics.crossover). Forcing bandwidth ω<sub>i</sub> from
the forcing function's own spectrum (an output-equivalent disturbance without its inverse-plant shaping).
VAF: Paper II Eq. 15 on the run-averaged U at ω<sub>t</sub>∪ω<sub>d</sub> (VAF<sub>all</sub>
adds the remnant frequencies up to the highest forcing frequency). {mcruer_note()}. Spread: Paper II Eqs. 10–11.
Parameter cells: estimate and its 95 % interval [low, high] (column "uncertainty": the estimator — jackknife
over the runs (each run left out once, Student's t quantile), Gauss–Newton curvature, both combined, or the bootstrap
(refits on runs simulated from the fit with the measured remnant) — and how
often its 95 % intervals covered the truth for this method on simulated data; – where none); orange cells: on or within 1 % of a
bound; red italic cells: unidentified (interval wider than the estimate). VAF<sub>val</sub>: mean VAF of each
leave-one-run-out fit on the run it did not see, beside VAF<sub>ref</sub>, the all-runs fit on the same single
runs. {_verdict_note(res)}</div>"""


def _verdict_note(res: "SubjectResult") -> str:
    """What the verdict means, with the thresholds the analysis used."""
    from hoid.identify.verdict import DEFAULT_THRESHOLDS

    t = {**DEFAULT_THRESHOLDS.to_dict(), **(res.meta.get("fit_check") or {})}
    return ("<b>Verdict</b> (hoid.identify.verdict): <i>good</i> only without any reason; <i>doubtful</i> with "
            "at_bound:&lt;p&gt; (on a bound), unidentified:&lt;p&gt; (interval half-width above "
            f"{fmt(t['max_halfwidth_ratio'])}× |estimate|), no_interval, low_vaf (VAF below {fmt(t['min_vaf'])} %), "
            f"validation_drop (VAF<sub>val</sub> more than {fmt(t['max_validation_drop'])} points below "
            "VAF<sub>ref</sub>), optimiser (no convergence), uncalibrated_interval (the method's intervals "
            "covered the truth in under 90 % of simulated fits; the U methods reach it with --u-weights sml, OLDF "
            "with --interpolation polar --raw-interpolation); <i>failed</i>: error, non_finite, negative_vaf. "
            "Doubtful and failed fits are shown, marked, and left out of cohort statistics.")


def verdict_cell(verdict: Any, reasons: Any) -> str:
    """HTML of a verdict and its reasons (reasons on their own lines)."""
    v = str(verdict) if isinstance(verdict, str) and verdict else "–"
    rs = [x for x in str(reasons or "").split(",") if x and x != "nan"]
    mark = {"good": "✓ ", "doubtful": "⚠ ", "failed": "✗ "}.get(v, "")
    return (f"<span class='v-{html.escape(v)}'>{mark}{html.escape(v)}</span>" +
            "".join(f"<br><small>{html.escape(x)}</small>" for x in rs))


def _issues(issues: pd.DataFrame) -> str:
    if issues.empty:
        return "<p>No files were skipped or refused.</p>"
    return html_table(issues, {"subject": "subject", "item": "file / condition", "kind": "kind",
                               "message": "message"}, left=("subject", "item", "kind", "message"))


_SUMMARY_COLS = {
    "condition": "condition", "plant": "H<sub>ce</sub>", "disturbance": "f<sub>d</sub>", "n_runs": "runs",
    "var_e_total": "σ²<sub>e</sub> [in²]", "var_u_total": "σ²<sub>u</sub> [in²]",
    "noise_ratio": "σ²<sub>un</sub>/σ²<sub>u</sub> [-]", "noise_ratio_std": "± (runs) [-]",
    "meas_t_omega_c": "ω<sub>c,t</sub> [rad/s]", "meas_t_phase_margin": "φ<sub>m,t</sub> [deg]",
    "meas_d_omega_c": "ω<sub>c,d</sub> [rad/s]", "meas_d_phase_margin": "φ<sub>m,d</sub> [deg]",
}
_MCRUER_COLS = {
    "condition": "condition", "plant_kind": "plant", "omega_i_t": "ω<sub>i,t</sub> [rad/s]",
    "mcruer_t_omega_c": "ω<sub>c,t</sub> [rad/s]", "mcruer_t_phase_margin": "φ<sub>m,t</sub> [deg]",
    "omega_i_d": "ω<sub>i,d</sub> [rad/s]",
    "mcruer_d_omega_c": "ω<sub>c,d</sub> [rad/s]", "mcruer_d_phase_margin": "φ<sub>m,d</sub> [deg]",
}
_SPREAD_COLS = {"condition": "condition", "spread_H_cl_t": "H<sub>cl,t</sub> [-]", "spread_H_cl_d": "H<sub>cl,d</sub> [-]",
                "spread_H_ot": "H<sub>ot</sub> [-]", "spread_H_ox": "H<sub>ox</sub> [in/in]"}
SYMBOL = {"K_e": "K<sub>e*</sub>", "T_Le": "T<sub>L,e*</sub>", "T_le": "T<sub>l,e*</sub>", "tau_v": "τ<sub>v</sub>",
          "omega_nms": "ω<sub>nms</sub>", "zeta_nms": "ζ<sub>nms</sub>", "K_f": "K<sub>f</sub>",
          "tau_f": "τ<sub>f</sub>", "T_lf": "T<sub>l,f</sub>"}
UNITS = PARAMETER_UNITS
_QUALITY_COLS = {"condition": "condition", "file": "run file", "used": "used", "status": "status",
                 "status_reason": "reason", "missed_steps": "missed steps", "doubled_steps": "doubled steps",
                 "lateness_p99_ms": "lateness p99 [ms]", "lateness_max_ms": "lateness max [ms]",
                 "frames_per_s": "frames/s", "frame_interval_ms_p99": "frame interval p99 [ms]",
                 "frames_skipped": "frames skipped",
                 "input_age_ms_p50": "input → step p50 [ms]", "input_age_ms_p99": "input → step p99 [ms]",
                 "display_delay_ms_p50": "step → frame p50 [ms]",
                 "display_delay_ms_p99": "step → frame p99 [ms]",
                 "timing_mode": "clock", "timing_ok": "timing ok", "timing_reasons": "timing verdict"}
#: run-quality columns that mean nothing without a real-time loop ("n/a" in fast mode)
_REALTIME_COLS = ("missed_steps", "doubled_steps", "lateness_p99_ms", "lateness_max_ms",
                  "frames_per_s", "frame_interval_ms_p99", "frames_skipped", "input_age_ms_p50",
                  "input_age_ms_p99", "display_delay_ms_p50", "display_delay_ms_p99", "timing_ok",
                  "timing_reasons")


def _quality_view(q: pd.DataFrame) -> pd.DataFrame:
    """The run-quality table as shown: "n/a" in the real-time columns of fast-mode runs."""
    v = q.copy()
    fast = v.get("timing_mode", pd.Series("", index=v.index)) == "fast"
    for c in _REALTIME_COLS:
        if c in v.columns:
            v[c] = v[c].astype(object)
            v.loc[fast, c] = "n/a"
    return v


def delay_statement(q: pd.DataFrame, fits: pd.DataFrame) -> str:
    """How much of the identified τ_v the set-up's own measured delay accounts for.

    The set-up's delay: input event → control step (p50) plus control step → end of the
    frame that shows it (p50), medians over the real-time runs used; τ_v: the median of
    the successful fits' τ_v.  The display's scan-out and the monitor's own processing are
    not in it (a photodiode measures them, docs/experiment.md).
    """
    rt = q[q.get("timing_mode", pd.Series("", index=q.index)) == "realtime"] if len(q) else q
    if "used" in rt.columns:
        rt = rt[rt["used"].fillna(False).astype(bool)]
    disp = pd.to_numeric(rt.get("display_delay_ms_p50", pd.Series(dtype=float)), errors="coerce").dropna()
    if disp.empty:
        return ("<p class='meta'>The set-up's own delay: n/a (no real-time run with frames among the runs "
                "used).</p>")
    inp = pd.to_numeric(rt.get("input_age_ms_p50", pd.Series(dtype=float)), errors="coerce").dropna()
    d_in = float(inp.median()) if len(inp) else 0.0
    d = float(disp.median()) + d_in
    tau = pd.to_numeric(fits.loc[fits["status"] == "ok", "p_tau_v"], errors="coerce").dropna() \
        if len(fits) and "p_tau_v" in fits.columns else pd.Series(dtype=float)
    parts = (f"input event → control step p50 {fmt(d_in)} ms" if len(inp) else
             "input read by the control step itself") + f", control step → frame p50 {fmt(float(disp.median()))} ms"
    share = (f", {100.0 * d / 1e3 / float(tau.median()):.0f} % of the identified τ<sub>v</sub> "
             f"(median of the fits: {fmt(float(tau.median()))} s)") if len(tau) and tau.median() > 0 else ""
    return (f"<p class='meta'>The set-up's own delay measured in the runs used: {d:.1f} ms ({parts}){share}. "
            "The display's scan-out and the monitor's own processing come on top; a photodiode on the "
            "screen measures them (docs/experiment.md).</p>")


def _params(fits: pd.DataFrame) -> list[str]:
    canon = list(SYMBOL)
    return sorted((c[2:] for c in fits.columns if c.startswith("p_") and fits[c].notna().any()),
                  key=lambda n: canon.index(n) if n in canon else len(canon))


def _fit_table(sub: pd.DataFrame, true: Mapping[str, float]) -> str:
    """Verdict, parameters with their 95 % interval (orange: at a bound; red: unidentified),
    VAF beside the held-out VAF, fitted margins, time; doubtful and failed rows tinted."""
    params = _params(sub)
    head = ["method", "verdict"] + [f"{SYMBOL.get(n, html.escape(n))} [{UNITS.get(n, '')}]" for n in params] + \
        ["uncertainty", "VAF [%]", "VAF<sub>val</sub> [%]", "VAF<sub>ref</sub> [%]", "VAF<sub>all</sub> [%]",
         "ω<sub>c,t</sub> [rad/s]", "φ<sub>m,t</sub> [deg]", "ω<sub>c,d</sub> [rad/s]", "φ<sub>m,d</sub> [deg]",
         "time [s]"]
    rows = []
    for _, r in sub.iterrows():
        bound = set(str(r.get("at_bound") or "").split(",")) - {""}
        reasons = [x for x in str(r.get("reasons") or "").split(",") if x and x != "nan"]
        unid = {x.split(":", 1)[1] for x in reasons if x.startswith("unidentified:")}
        verdict = str(r.get("verdict") or "")
        best = " <b title='best supported by the held-out runs'>★</b>" if bool(r.get("best_on_held_out", False)) else ""
        cells = [f"<td class='l'>{html.escape(str(r['method']))}{best}{_form_note(r)}</td>",
                 f"<td class='verdict'>{verdict_cell(verdict or r['status'], r.get('reasons'))}</td>"]
        for n in params:
            v, lo, hi = r.get(f"p_{n}", np.nan), r.get(f"ci_low_{n}", np.nan), r.get(f"ci_high_{n}", np.nan)
            txt = fmt(v) if pd.notna(v) else "–"
            if pd.notna(v) and pd.notna(lo) and pd.notna(hi):
                txt += f" <small>[{fmt(lo)}, {fmt(hi)}]</small>"
            elif pd.notna(v) and r["status"] == "ok":
                txt += " <small>(on bound)</small>" if n in bound else " <small>(no interval)</small>"
            cls = (" class='bound' title='on or within 1 % of a bound'" if n in bound else
                   " class='unid' title='unidentified: interval wider than the estimate'" if n in unid else "")
            cells.append(f"<td{cls}>{txt}</td>")
        cells.append(f"<td class='l'>{_uncertainty_cell(r)}</td>")
        for c in ("vaf", "validation_vaf", "validation_ref_vaf", "vaf_all", "fit_t_omega_c", "fit_t_phase_margin",
                  "fit_d_omega_c", "fit_d_phase_margin", "wall_time"):
            cells.append(f"<td>{fmt(r.get(c, np.nan)) if r['status'] == 'ok' else '–'}</td>")
        tr = f" class='{verdict}'" if verdict in ("doubtful", "failed") else ""
        rows.append(f"<tr{tr}>" + "".join(cells) + "</tr>")
    if true:
        cells = ["<td class='l'><b>true</b></td>", "<td class='l'>virtual operator</td>"]
        cells += [f"<td><b>{fmt(true[n])}</b></td>" if n in true else "<td>–</td>" for n in params]
        cells += ["<td>–</td>"] * 10
        rows.append("<tr>" + "".join(cells) + "</tr>")
    return ("<table><tr>" + "".join(f"<th>{h}</th>" for h in head) + "</tr>" + "".join(rows) + "</table>")


#: How a calibration key's suffixes read in the fits table (hoid.identify.calibrated.variant).
_FORMS = {"sml": "sample ML", "polar": "polar interpolation", "raw": "raw coefficients"}


def _form_note(r: Mapping[str, Any]) -> str:
    """The form a method was fitted in when it is not the default one (the suffixes of
    its ``calibration_key``, e.g. ``U1_t+sml``: sample-ML weighting), as a small line."""
    key, method = r.get("calibration_key"), str(r.get("method"))
    if not isinstance(key, str) or not key.startswith(method + "+"):
        return ""
    form = ", ".join(_FORMS.get(p, p) for p in key[len(method) + 1:].split("+"))
    return f"<br><small>{html.escape(form)}</small>"


def _uncertainty_cell(r: Mapping[str, Any]) -> str:
    """The estimator of a fits-table row and its measured coverage for this method (and
    OLDF reading and plant: ``interval_coverage``, hoid.identify.calibrated)."""
    estimator = r.get("uncertainty_method")
    if not isinstance(estimator, str) or not estimator:
        return "–"
    c = r.get("interval_coverage")
    c = None if c is None or not np.isfinite(float(c)) else float(c)
    note = f"{100 * c:.0f} % measured" if c is not None else "coverage not measured"
    warn = " class='bad'" if c is not None and c < 0.90 else ""
    return f"{html.escape(estimator)}<br><small{warn}>{note}</small>"


def _best_line(sub: pd.DataFrame, best: str) -> str:
    """Which method the held-out runs support best, and how the verdicts fell."""
    counts = sub["verdict"].value_counts() if "verdict" in sub else pd.Series(dtype=int)
    tally = ", ".join(f"{int(counts[v])} {v}" for v in ("good", "doubtful", "failed") if v in counts) or "no fits"
    if best:
        row = sub[sub["method"] == best].iloc[0]
        return (f"<p class='best'>Held-out runs support <b>{html.escape(best)}</b> best (VAF<sub>val</sub> "
                f"{fmt(row['validation_vaf'])} %, highest among the good fits) · verdicts: {tally}</p>")
    return f"<p class='best warn'>No good fit: no method is supported by the held-out runs · verdicts: {tally}</p>"


def _bode_selector(c, methods_ok: list[str]) -> str:
    """One Bode figure per fitted method behind a CSS-only selector (no script)."""
    from analysis.figures import bode_pngs

    key = _anchor(f"bode-{c.condition}")
    choices = methods_ok or [None]
    pngs = bode_pngs(c, choices)
    radios, labels, tabs, rules = [], [], [], []
    for i, (m, png) in enumerate(zip(choices, pngs)):
        rid = f"{key}-{i}"
        radios.append(f"<input type='radio' name='{key}' id='{rid}'{' checked' if i == 0 else ''}>")
        labels.append(f"<label for='{rid}'>{html.escape(m or 'data only')}</label>")
        alt = f"Bode {c.condition} {m or 'data only'}"
        tabs.append(f"<div class='tab {rid}'>{_img(png, alt)}</div>")
        rules.append(f"#{rid}:checked ~ .panes .{rid}{{display:block}} #{rid}:checked ~ label[for='{rid}']"
                     "{background:#2471a3;color:#fff}")
    return (f"<style>{''.join(rules)}</style><div class='tabs'>" + "".join(radios) +
            "<span class='meta'>fit shown: </span>" + "".join(labels) + "<div class='panes'>" + "".join(tabs) +
            "</div></div>")


def subject_report(res: "SubjectResult", tables: Mapping[str, pd.DataFrame] | None = None, *,
                   cohort_link: str | None = None) -> str:
    """HTML report of one subject (self-contained: figures are embedded PNGs)."""
    from analysis.figures import (crossover_figure, open_loop_figure, spectra_figure, traces_figure,
                                  training_figure, variance_figure)
    from analysis.tables import subject_tables

    tables = tables or subject_tables(res)
    prov = provenance()
    summary, fits = tables["summary"], tables["fits"]
    toc = [("quality", "Run quality"), ("training", "Training curve"), ("summary", "Summary per condition"),
           ("variance", "Variance decomposition"), ("crossover", "Crossover and phase margin")]
    toc += [(_anchor(f"cond-{c.condition}"), f"Condition {c.condition}") for c in res.conditions]
    toc.append(("issues", "Skipped and refused input"))
    out = [page_head(f"Subject {res.subject}"), f"<h1>Subject {html.escape(res.subject)}: tracking analysis</h1>",
           f"<p class='meta'>{len(res.conditions)} conditions · methods: "
           f"{html.escape(', '.join(res.methods) or 'none registered')} · manctl {prov['version']} "
           f"(git {prov['git_revision']}) · {prov['created_utc']} · analysis {res.wall_time:.1f} s · "
           f"runs selected from the {html.escape(str(res.meta.get('source', '?')))}</p>"]
    if cohort_link:
        out.append(f"<p><a href='{html.escape(cohort_link)}'>← cohort report</a></p>")
    out.append("<ul class='toc'>" + "".join(f"<li><a href='#{a}'>{html.escape(t)}</a></li>" for a, t in toc) + "</ul>")
    out.append(_notes(res))
    q = tables.get("quality", pd.DataFrame())
    out.append("<h2 id='quality'>Run quality</h2>")
    if len(q):
        out += ["<p class='meta'>Every measurement run of the subject, used or not; status and timing from the "
                "run metadata (– where the run file does not record it).</p>",
                html_table(_quality_view(q), _QUALITY_COLS,
                           left=("condition", "file", "status", "status_reason", "timing_mode",
                                 "timing_reasons")),
                delay_statement(q, fits)]
    else:
        out.append("<p>No runs.</p>")
    out.append("<h2 id='training'>Training curve</h2>")
    rows = [r for r in res.meta.get("training") or [] if r.get("var_e") is not None]
    if rows:
        rule = res.meta.get("training_rule") or {}
        out += [f"<p class='meta'>Every run of the session (session manifest); training rule: "
                f"{html.escape(', '.join(f'{k} = {v}' for k, v in rule.items()) or '–')}.</p>",
                _img(figure_png(training_figure(rows, rule, res.meta.get("session_order") or
                                                [c.condition for c in res.conditions])), "training curve")]
    else:
        out.append("<p>No session manifest with per-run variances: no training curve.</p>")
    if res.conditions:
        out += ["<h2 id='summary'>Summary per condition</h2>",
                html_table(summary, _SUMMARY_COLS, left=("condition", "plant")),
                *mcruer_section(summary),
                "<h3>Weighted spread of the describing functions over the runs (μ<sub>σ</sub>, Eq. 11)</h3>",
                html_table(summary, _SPREAD_COLS, left=("condition",)),
                "<h2 id='variance'>Variance decomposition and remnant</h2>",
                _img(figure_png(variance_figure(res.conditions)), "variance"),
                "<h2 id='crossover'>Crossover frequency and phase margin</h2>",
                _img(figure_png(crossover_figure(summary, fits)), "crossover")]
    for c in res.conditions:
        out.append(f"<h2 id='{_anchor('cond-' + c.condition)}'>Condition {html.escape(c.condition)} · "
                   f"{c.data.plant.describe()} · "
                   f"{'f<sub>t</sub> + f<sub>d</sub>' if c.data.has_disturbance else 'f<sub>t</sub> only'} · "
                   f"{c.data.n_runs} runs</h2>")
        if c.traces:
            out.append(_img(figure_png(traces_figure(c)), f"traces {c.condition}"))
        sub = fits[fits["condition"] == c.condition] if len(fits) else fits
        ok_methods: list[str] = []
        if len(sub):
            out += ["<h3>Identification</h3>", _best_line(sub, getattr(c, "best_on_held_out", "")),
                    _fit_table(sub, c.true_params)]
            for _, r in sub[sub["status"] != "ok"].iterrows():
                out.append(f"<p class='warn'>{html.escape(r['method'])}: {html.escape(r['status'])} — "
                           f"{html.escape(str(r['message'])[:300])}</p>")
            ok_methods = [m for m in sub.loc[sub["status"] == "ok", "method"]]
        out += ["<h3>Describing functions</h3>", _bode_selector(c, ok_methods),
                "<h3>Open loops: crossover and phase margin</h3>",
                _img(figure_png(open_loop_figure(c)), f"open loops {c.condition}"),
                _img(figure_png(spectra_figure(c)), f"spectra {c.condition}")]
        if c.files:
            out.append(f"<p class='meta'>Runs: {html.escape(', '.join(c.files))}</p>")
    out += ["<h2 id='issues'>Skipped and refused input</h2>", _issues(tables["issues"]), "</body></html>"]
    return "\n".join(out)
