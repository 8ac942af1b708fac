"""The tables of docs/reproduction.md, generated from a study's result rows.

``python -m hoid study NAME`` writes them to ``OUT/reproduction.md`` beside
``findings.md`` (:mod:`hoid.studies.report`); the page's tables are copied from there,
with the command and the number of realisations they came from.

Per method and cell: the MAE (Paper II Eq. 12) as median (mean) over the realisations,
the share of fits with a parameter on a bound, the share of ``good`` fits (the fit
verdict, where the result rows carry one: column ``verdict``) and the measured coverage
of the nominal 95 % intervals, ``|θ̂ − θ| ≤ 1.96·se``, over the parameters of the fits
that report a standard error and are not on a bound (``se_<name>`` columns; the
``uncertainty_method`` column says which estimator made them).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import pandas as pd

__all__ = ["mae_table", "bound_table", "trust_table", "coverage", "good_share", "density_table",
           "window_check", "reproduction_markdown", "Z95"]

#: two-sided 95 % normal quantile of the nominal intervals
Z95 = 1.959963984540054


def _fits(results: pd.DataFrame) -> pd.DataFrame:
    from hoid.studies.tables import fit_rows

    return fit_rows(results)


def _fmt(v: float) -> str:
    return "–" if not np.isfinite(v) else f"{v:.3g}"


def _methods(fits: pd.DataFrame, order: Sequence[str] | None) -> list[str]:
    have = list(dict.fromkeys(fits["method"]))
    return [m for m in order if m in have] + sorted(set(have) - set(order)) if order else sorted(have)


def mae_table(results: pd.DataFrame, methods: Sequence[str] | None = None) -> str:
    """Markdown: plant × NR rows, one column per method, MAE median (mean) in %."""
    f = _fits(results)
    if f.empty:
        return "(no finished fits)"
    ms = _methods(f, methods)
    lines = ["| plant | NR | " + " | ".join(ms) + " |", "|---|---|" + "---|" * len(ms)]
    for (plant, nr), g in f.groupby(["plant", "noise_ratio"], sort=False):
        cells = []
        for m in ms:
            v = g.loc[g["method"] == m, "mae"].to_numpy(float)
            v = v[np.isfinite(v)]
            if not v.size:
                cells.append("–")
            elif v.size == 1:
                cells.append(_fmt(v[0]))
            else:
                cells.append(f"{_fmt(np.median(v))} ({_fmt(np.mean(v))})")
        lines.append(f"| {plant} | {nr:g} | " + " | ".join(cells) + " |")
    return "\n".join(_sorted_rows(lines))


def _sorted_rows(lines: list[str]) -> list[str]:
    head, body = lines[:2], lines[2:]
    key = lambda r: (r.split("|")[1].strip() != "SI", float(r.split("|")[2]))  # noqa: E731
    return head + sorted(body, key=key)


def bound_table(results: pd.DataFrame, methods: Sequence[str] | None = None) -> str:
    """Markdown: share (%) of the noisy fits with a parameter on (or within 1 % of) a bound."""
    f = _fits(results)
    f = f[f["noise_ratio"] > 0] if not f.empty else f
    if f.empty or "at_bound" not in f:
        return "(no noisy fits)"
    ms = _methods(f, methods)
    lines = ["| plant | NR | " + " | ".join(ms) + " |", "|---|---|" + "---|" * len(ms)]
    for (plant, nr), g in f.groupby(["plant", "noise_ratio"], sort=False):
        cells = []
        for m in ms:
            b = g.loc[g["method"] == m, "at_bound"].fillna("")
            cells.append("–" if b.empty else f"{100 * float((b != '').mean()):.0f} %")
        lines.append(f"| {plant} | {nr:g} | " + " | ".join(cells) + " |")
    return "\n".join(_sorted_rows(lines))


def coverage(fits: pd.DataFrame) -> tuple[float, int]:
    """Share of (fit, parameter) pairs whose nominal 95 % interval covers the truth, and
    their number; pairs without a finite standard error or on a bound are left out."""
    hits = n = 0
    for _, r in fits.iterrows():
        bound = set(filter(None, str(r.get("at_bound") or "").split(",")))
        for c in r.index:
            if not c.startswith("se_"):
                continue
            p = c[3:]
            se, est, true = r.get(c), r.get(f"p_{p}"), r.get(f"true_{p}")
            if p in bound or not all(isinstance(x, (int, float)) and np.isfinite(x) for x in (se, est, true)):
                continue
            n += 1
            hits += abs(est - true) <= Z95 * se
    return (hits / n if n else float("nan"), n)


def good_share(fits: pd.DataFrame) -> float:
    """Share of fits with verdict ``good``; NaN where the rows carry no verdict."""
    if "verdict" not in fits or fits["verdict"].isna().all():
        return float("nan")
    return float((fits["verdict"] == "good").mean())


def trust_table(results: pd.DataFrame, methods: Sequence[str] | None = None) -> str:
    """Markdown: per plant and method over the noisy cells, the share of good fits and the
    measured coverage of the nominal 95 % intervals (with the number of intervals)."""
    f = _fits(results)
    f = f[f["noise_ratio"] > 0] if not f.empty else f
    if f.empty:
        return "(no noisy fits)"
    lines = ["| plant | method | fits | good fits | intervals | coverage of nominal 95 % | estimator |",
             "|---|---|---|---|---|---|---|"]
    for plant in ("SI", "DI"):
        g = f[f["plant"] == plant]
        for m in _methods(g, methods) if len(g) else []:
            h = g[g["method"] == m]
            est_set = set(h.get("uncertainty_method", pd.Series(dtype=str)).fillna("")) - {""}
            if _is_ssid(m) and est_set <= {"gauss-newton"}:
                # a curvature at a grid point of the pool is no statistical interval
                lines.append(f"| {plant} | {m} | {len(h)} | {_share(good_share(h))} | 0 | no interval "
                             "(grid-point curvature) | none |")
                continue
            cov, n = coverage(h)
            gs = good_share(h)
            est = ", ".join(sorted(set(h.get("uncertainty_method", pd.Series(dtype=str)).fillna("")) - {""})) or "none"
            lines.append(f"| {plant} | {m} | {len(h)} | {_share(gs)} "
                         f"| {n} | {'no interval' if not n else f'{100 * cov:.0f} %'} | {est} |")
    return "\n".join(lines)


def _share(v: float) -> str:
    return "no verdict" if not np.isfinite(v) else f"{100 * v:.0f} %"


def _is_ssid(method: str) -> bool:
    from hoid.identify.registry import get_method

    try:
        return get_method(method).family == "ssid"
    except Exception:  # a method of an older study that is no longer registered
        return method.startswith("SSID")


def density_table(results: pd.DataFrame) -> str:
    """Markdown (paper1): plant × NR rows, median MAE (%) per density column."""
    f = _fits(results)
    if f.empty:
        return "(no finished fits)"
    ms = sorted(set(f["method"]))
    lines = ["| plant | NR | " + " | ".join(f"d={int(m[-2:])}" for m in ms) + " |", "|---|---|" + "---|" * len(ms)]
    for (plant, nr), g in f.groupby(["plant", "noise_ratio"], sort=False):
        cells = [_fmt(float(np.nanmedian(g.loc[g["method"] == m, "mae"]))) if (g["method"] == m).any() else "–"
                 for m in ms]
        lines.append(f"| {plant} | {nr:g} | " + " | ".join(cells) + " |")
    return "\n".join(_sorted_rows(lines))


def window_check(results: pd.DataFrame) -> str:
    """paper1: how many DI optima at d_CP ≤ 5 lie inside the narrowed window (Paper I
    Sec. V-B: the limits were narrowed because lower-density optima did not lie outside)."""
    from hoid.studies.spec import PAPER1_NARROW_AFTER, paper1_di_window

    f = _fits(results)
    if f.empty or "density" not in f:
        return "(no paper1 fits)"
    g = f[(f["plant"] == "DI") & (f["density"] <= PAPER1_NARROW_AFTER)]
    if g.empty:
        return "(no DI fits at d_CP <= 5)"
    parts = []
    for p, (lo, hi) in paper1_di_window().items():
        v = g[f"p_{p}"].to_numpy(float)
        parts.append(f"{p} in [{lo:g}, {hi:g}]: {int(((v >= lo) & (v <= hi)).sum())} of {v.size}")
    return f"DI optima at d_CP <= {PAPER1_NARROW_AFTER} inside the narrowed window: " + "; ".join(parts)


def reproduction_markdown(study: str, results: pd.DataFrame, command: str = "") -> str:
    """The page's tables for ``study`` ("paper2", "paper1", "umethods") as Markdown."""
    f = _fits(results)
    n_real = int(f.loc[f["noise_ratio"] > 0, "realisation"].max()) if len(f) and (f["noise_ratio"] > 0).any() else 0
    out = [f"# Tables of study {study} for docs/reproduction.md", ""]
    if command:
        out += [f"Command: `{command}`", ""]
    if len(f):
        setup = {c: ", ".join(map(str, sorted(set(f[c].dropna())))) for c in
                 ("forcing", "disturbance_scaling", "protocol") if c in f}
        out += [f"Realisations per noisy cell: {n_real}. " +
                "; ".join(f"{k}: {v or '–'}" for k, v in setup.items()), ""]
    if study == "paper1":
        out += ["## Median MAE (%) against d_CP", "", density_table(results), "", window_check(results), ""]
        return "\n".join(out) + "\n"
    order = None
    if study == "paper2":
        from hoid.studies.spec import PAPER2_METHODS as order
    elif study == "umethods":
        from hoid.studies.spec import UMETHODS as order
    out += ["## MAE (%), median (mean) over the realisations", "", mae_table(results, order), "",
            "## Noisy fits with a parameter on a bound", "", bound_table(results, order), "",
            "## Good fits and measured coverage of the nominal 95 % intervals (noisy cells)", "",
            trust_table(results, order), ""]
    return "\n".join(out) + "\n"
