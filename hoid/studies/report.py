"""The thesis' quantitative findings beside ours, computed from a study's tables.

Each finding is a row ``{"finding", "thesis", "statistic", "ours", "holds"}``:
``statistic`` is the statistic the thesis names for its number (its words or the
caption of the figure it reads from), or "none named"; where it names none, ours are
given as median and mean.  ``holds`` says whether our numbers satisfy the statement as
written: True, False, None (the statement is no test) or a text where the answer
differs between plants, methods or statistics (e.g. ``"SI yes; DI no"``).  "About X"
is read as within ±50 % of X (``around 10 %``: 5–15 %).  The Paper II
"realistic noise levels" are the experiment's, NR ≈ 0.25 (SI) and 0.75 (DI) (Paper II
Sec. V-A); Paper I's are "between 0.25 and 0.5" (Paper I Sec. VI).

The CLI writes them to ``OUT/findings.md``; :mod:`hoid.studies.page` puts them into the
generated blocks of docs/reproduction.md (``OUT/reproduction.md``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import numpy as np
import pandas as pd

__all__ = ["findings", "findings_table", "write_findings", "holds_text", "about", "window_inside"]

#: the experiment's noise ratios (Paper II Sec. V-A), the "realistic noise levels" of Paper II
REALISTIC = {"SI": 0.25, "DI": 0.75}


def _v(ms: pd.DataFrame, plant: str, nr: float, method: str, col: str = "mae_median") -> float:
    g = ms[(ms["plant"] == plant) & (ms["noise_ratio"] == nr) & (ms["method"] == method)]
    return float(g[col].iloc[0]) if len(g) and col in g else float("nan")


def _f(v: float) -> str:
    return "n/a" if not np.isfinite(v) else f"{v:.3g}"


def about(v: float, x: float) -> bool:
    """``v`` is "about" ``x``: within ±50 % of it (module docstring)."""
    return bool(np.isfinite(v) and 0.5 * x <= v <= 1.5 * x) if x > 0 else False


def holds_text(parts: Mapping[str, bool | None]) -> bool | str | None:
    """One ``holds`` of several parts: True/False when all agree, else e.g. ``"SI yes; DI no"``."""
    known = {k: v for k, v in parts.items() if v is not None}
    if not known:
        return None
    if all(known.values()):
        return True if len(known) == len(parts) else "; ".join(
            f"{k} {'yes' if v else 'no'}" for k, v in known.items())
    if not any(known.values()) and len(known) == len(parts):
        return False
    return "; ".join(f"{k} {'–' if v is None else ('yes' if v else 'no')}" for k, v in parts.items())


def _row(finding: str, thesis: str, statistic: str, ours: str, holds) -> dict[str, Any]:
    return {"finding": finding, "thesis": thesis, "statistic": statistic, "ours": ours, "holds": holds}


def _med_mean(ms, plant, nr, m) -> str:
    return f"median {_f(_v(ms, plant, nr, m))} %, mean {_f(_v(ms, plant, nr, m, 'mae_mean'))} %"


def _both_stats(ms, plant, nr, m, test) -> bool | str | None:
    """``test`` on the median and on the mean (a statement that names no statistic)."""
    a, b = _v(ms, plant, nr, m), _v(ms, plant, nr, m, "mae_mean")
    if not (np.isfinite(a) and np.isfinite(b)):
        return None
    return holds_text({"median": test(a), "mean": test(b)})


def findings(study: str, tabs: dict[str, pd.DataFrame], results: pd.DataFrame | None = None) -> list[dict]:
    """Findings of ``study`` ("paper2", "paper1", "umethods") from
    :func:`hoid.studies.tables.write_tables` output (``results``: the rows, for paper1's
    window check)."""
    ms = tabs["methods"]
    if ms.empty:
        return []
    if study == "paper2":
        return _paper2(ms, tabs)
    if study == "umethods":
        return _umethods(ms)
    if study == "paper1":
        return _paper1(ms, tabs, results)
    return []


# ---------------------------------------------------------------------------- Paper II
def _paper2(ms: pd.DataFrame, tabs) -> list[dict]:
    out: list[dict] = []
    methods = sorted(set(ms["method"]))
    plants = [p for p in ("SI", "DI") if (ms["plant"] == p).any()]
    noisy = sorted(r for r in set(ms["noise_ratio"]) if r > 0)
    top = max(noisy) if noisy else 0.0
    has = lambda m: m in methods  # noqa: E731
    if has("U2_td") and noisy:
        best, txt = {}, []
        for p in plants:
            v = _v(ms, p, top, "U2_td", "mae_mean")
            others = {m: _v(ms, p, top, m, "mae_mean") for m in methods if m != "U2_td"}
            others = {m: x for m, x in others.items() if np.isfinite(x)}
            nxt = min(others, key=others.get) if others else None
            best[p] = bool(nxt is None or v <= others[nxt])
            txt.append(f"{p} {_f(v)} %" + (f" (next {nxt} {_f(others[nxt])} %)" if nxt else ""))
        out.append(_row(f"U2_td has the lowest mean MAE of all methods at NR = {top:g} (Paper II Sec. V-B1)",
                        "lowest, SI and DI", "mean ('the lowest mean error')", "mean " + ", ".join(txt),
                        holds_text(best)))
        out.append(_row(f"U2_td 'shows the lowest mean error of around 10% for an NR = 0.75' (Sec. V-B1; "
                        f"ours at NR = {top:g})", "≈ 10 %", "mean",
                        "; ".join(f"{p} {_f(_v(ms, p, top, 'U2_td', 'mae_mean'))} %" for p in plants),
                        holds_text({p: about(_v(ms, p, top, "U2_td", "mae_mean"), 10) for p in plants})))
        out.append(_row(f"U2_td: 'all MAEs lie within 20%' at NR = {top:g} (Sec. V-B1)", "≤ 20 %",
                        "every realisation",
                        "largest " + ", ".join(f"{_f(_v(ms, p, top, 'U2_td', 'mae_max'))} % {p}" for p in plants),
                        holds_text({p: _v(ms, p, top, "U2_td", "mae_max") <= 20 for p in plants})))
        lim = {"SI": 5, "DI": 10}
        parts = {p: _both_stats(ms, p, REALISTIC[p], "U2_td", lambda v, p=p: v < lim[p]) for p in plants}
        out.append(_row("U2_td: 'MAE of less than 10% for DI, less than 5% for SI for realistic noise levels' "
                        "(Sec. VI; the experiment's NR 0.25 SI, 0.75 DI, Sec. V-A)", "< 5 % SI, < 10 % DI",
                        "none named",
                        "; ".join(f"{p} NR {REALISTIC[p]:g}: {_med_mean(ms, p, REALISTIC[p], 'U2_td')}" for p in plants),
                        _join(parts)))
        if has("OLDF"):
            d = {p: _v(ms, p, REALISTIC[p], "OLDF") - _v(ms, p, REALISTIC[p], "U2_td") for p in plants}
            out.append(_row("OLDF's MAE '5 to 10%' above U2_td's for SI and DI (Sec. VI; realistic NR)",
                            "+5 points SI, +10 DI", "none named",
                            "; ".join(f"{p} NR {REALISTIC[p]:g}: medians {d[p]:+.3g} points" for p in plants),
                            None))
    for m in ("OLDF", "U1_t"):
        if has(m):
            tests = {"SI": lambda v: v < 10, "DI": lambda v: v < 40}
            parts = {p: _both_stats(ms, p, REALISTIC[p], m, tests[p]) for p in plants}
            out.append(_row(f"{m}: 'less than 10% for SI dynamics at NR = 0.25 and less than 40% for DI at "
                            "NR = 0.75' (Sec. V-B1)", "< 10 % SI, < 40 % DI", "none named (Fig. 6 caption names none)",
                            "; ".join(f"{p} NR {REALISTIC[p]:g}: {_med_mean(ms, p, REALISTIC[p], m)}" for p in plants),
                            _join(parts)))
    for m in ("SSID", "CLDF_t"):
        if has(m) and "DI" in plants and noisy:
            med = [_v(ms, "DI", r, m) for r in noisy]
            mean = [_v(ms, "DI", r, m, "mae_mean") for r in noisy]
            out.append(_row(f"{m}, DI: 'MAEs of over 50% are obtained for all nonzero noise ratios' (Sec. V-B1)",
                            "> 50 %", "none named (Fig. 6 caption names none)",
                            f"medians {' / '.join(map(_f, med))} %, means {' / '.join(map(_f, mean))} % "
                            f"(NR {' / '.join(f'{r:g}' for r in noisy)})",
                            _by_nr(noisy, med, mean, lambda v: v > 50)))
    for m, x in (("SSID", 20), ("CLDF_t", 30)):
        if has(m) and "DI" in plants and (ms["noise_ratio"] == 0).any():
            v = _v(ms, "DI", 0.0, m)
            out.append(_row(f"{m}, noiseless DI: MAE of {x}% (Sec. V-B1)", f"≈ {x} %", "one realisation (noiseless)",
                            f"{_f(v)} %", about(v, x)))
    if "SI" in plants and 0.25 in set(ms["noise_ratio"]):
        g = ms[(ms["plant"] == "SI") & (ms["noise_ratio"] == 0.25)]
        worst = g.sort_values("mae_median").iloc[-1]
        over = [f"{r.method} {_f(r.mae_median)} % (mean {_f(r.mae_mean)} %)" for r in g.itertuples()
                if r.mae_median >= 40 or r.mae_mean >= 40]
        out.append(_row("SI at NR = 0.25: 'all methods have an MAE of below 40%' (Sec. V-B1)", "< 40 %",
                        "none named", f"medians {_f(g['mae_median'].min())}–{_f(g['mae_median'].max())} %"
                        + (f"; at or above 40 %: {', '.join(over)}" if over else ""),
                        _join({"median": bool((g["mae_median"] < 40).all()), "mean": bool((g["mae_mean"] < 40).all())})))
        out.append(_row("SI at NR = 0.25: 'maximum MAE of approximately 15%' of all methods (Sec. VI)", "≈ 15 %",
                        "the maximum over methods; over realisations none named",
                        f"largest median {_f(worst.mae_median)} % ({worst.method}), largest mean "
                        f"{_f(g['mae_mean'].max())} %", _join({"median": about(float(worst.mae_median), 15),
                                                                "mean": about(float(g['mae_mean'].max()), 15)})))
    if has("CLDF_td") and "SI" in plants and top > 0:
        out.append(_row(f"CLDF_td: 'MAEs up to 200% for SI parameters at a noise ratio of 0.75' (Sec. VI; ours "
                        f"at NR = {top:g})", "up to 200 %", "the largest realisation",
                        f"largest {_f(_v(ms, 'SI', top, 'CLDF_td', 'mae_max'))} %", None))
    if has("U1_t") and has("U2_td") and "DI" in plants and top > 0:
        r_mean = _v(ms, "DI", top, "U1_t", "mae_mean") / _v(ms, "DI", top, "U2_td", "mae_mean")
        r_med = _v(ms, "DI", top, "U1_t") / _v(ms, "DI", top, "U2_td")
        out.append(_row(f"One forcing function: 'MAEs being up to 400% larger' (U1_t against U2_td, DI, NR = "
                        f"{top:g}; Sec. VI)", "up to +400 %", "none named",
                        f"U1_t/U2_td − 1: medians {_f(100 * (r_med - 1))} %, means {_f(100 * (r_mean - 1))} %", None))
    out += _paper2_frequency(ms, tabs, plants, noisy, methods)
    return out


def _join(parts: Mapping[str, Any]) -> bool | str | None:
    """Combine parts that may themselves be texts (``"SI median yes, mean no; DI yes"``)."""
    if all(isinstance(v, (bool, type(None))) for v in parts.values()):
        return holds_text(parts)
    return "; ".join(f"{k} {_word(v)}" for k, v in parts.items())


def _word(v) -> str:
    return "–" if v is None else ("yes" if v is True else "no" if v is False else f"({v})")


def _by_nr(ratios, med, mean, test) -> bool | str | None:
    a = [test(v) for v in med if np.isfinite(v)]
    b = [test(v) for v in mean if np.isfinite(v)]
    if not a or not b:
        return None
    if all(a) and all(b):
        return True
    if not any(a) and not any(b):
        return False
    nr = lambda ok: ", ".join(f"{r:g}" for r, o in zip(ratios, ok) if o) or "none"  # noqa: E731
    if a == b:
        return f"only at NR {nr(a)}"
    return f"with medians at NR {nr(a)}; with means at NR {nr(b)}"


def _paper2_frequency(ms, tabs, plants, noisy, methods) -> list[dict]:
    out = []
    noisy_ms = ms[ms["noise_ratio"] > 0]
    parts, txt = {}, []
    for m in ("U2_td", "OLDF"):
        g = noisy_ms[noisy_ms["method"] == m]
        if len(g):
            v = g["eps_ol_mean"].to_numpy(float)
            parts[m] = bool(np.nanmax(v) <= 20)
            txt.append(f"{m} " + ", ".join(f"{_f(g.loc[g['plant'] == p, 'eps_ol_mean'].min())}–"
                                           f"{_f(g.loc[g['plant'] == p, 'eps_ol_mean'].max())} ({p})"
                                           for p in plants))
    if parts:
        out.append(_row("ε_OL (Eq. 13), OLDF and U2_td: 'the mean error does not exceed 20 (for both dynamics)' "
                        "(Sec. V-B4)", "≤ 20 in every noisy cell", "mean (Fig. 11: mean and 95 % interval)",
                        "; ".join(txt), holds_text(parts)))
    lim = {"SI": 50, "DI": 300}
    for m in ("SSID", "CLDF_t"):
        g = noisy_ms[noisy_ms["method"] == m]
        if len(g):
            per = {p: g.loc[g["plant"] == p, "eps_ol_mean"].to_numpy(float) for p in plants}
            out.append(_row(f"ε_OL of {m} (closed-loop DFs, f_t only): 'an average ε_OL of over 50 for SI- and "
                            "over 300 for DI dynamics' (Sec. V-B4)", "> 50 SI, > 300 DI", "mean ('an average')",
                            "; ".join(f"{p} {' / '.join(map(_f, v))}" for p, v in per.items()) +
                            f" (NR {' / '.join(f'{r:g}' for r in noisy)})",
                            holds_text({p: bool(np.all(v > lim[p])) if len(v) else None for p, v in per.items()})))
    if "OLDF" in methods:
        parts, txt = {}, []
        for p in plants:
            g = noisy_ms[noisy_ms["plant"] == p]
            worst = g.groupby("method")["eps_cl_mean"].mean()
            if len(worst):
                parts[p] = bool(worst.idxmax() == "OLDF")
                txt.append(f"{p}: highest {worst.idxmax()} ({_f(worst.max())}), OLDF {_f(worst.get('OLDF', np.nan))}")
        out.append(_row("ε_CL (Eq. 14): 'the OLDF method has the highest closed-loop error' (Sec. V-B4)",
                        "highest", "mean (Fig. 11), here over the noisy cells", "; ".join(txt), holds_text(parts)))
        if "U2_td" in methods:
            ratio = {p: _v(ms, p, REALISTIC[p], "OLDF", "eps_cl_mean") / _v(ms, p, REALISTIC[p], "U2_td", "eps_cl_mean")
                     for p in plants}
            out.append(_row("ε_CL of OLDF 'at least a factor 5' above U2_td's (Sec. VI; realistic NR)", "≥ 5×",
                            "mean (Fig. 11)", "; ".join(f"{p} {_f(v)}×" for p, v in ratio.items()),
                            holds_text({p: bool(v >= 5) for p, v in ratio.items()})))
    g = noisy_ms[noisy_ms["method"].isin(["SSID", "CLDF_t"])]
    if len(g):
        vaf = g.groupby("plant")["vaf_mean"].agg(["min", "max"])
        out.append(_row("VAF 'about 95% for SI and 75% for DI' of SSID and CLDF_t (Sec. VI)", "—",
                        "the experiment's VAFs (Sec. V-B3, Fig. 10 box plots), not the simulations'",
                        "not comparable: our simulation VAFs of SSID and CLDF_t, means " + ", ".join(
                            f"{_f(vaf.loc[p, 'min'])}–{_f(vaf.loc[p, 'max'])} % {p}" for p in plants if p in vaf.index),
                        None))
    ds = tabs.get("df_spread", pd.DataFrame())
    if not ds.empty:
        g = ds[(ds["plant"] == "SI") & (ds["noise_ratio"] > 0)]
        if len(g):
            rat = [(r.sigma_ot_mean + r.sigma_ox_mean) / (r.sigma_cl_t_mean + r.sigma_cl_d_mean) for r in g.itertuples()]
            out.append(_row("DF spread (Eqs. 10–11), SI: open-loop DFs 'by a factor of between 2 and 5' above the "
                            "closed-loop DFs (Sec. V-A)", "2–5×",
                            "none named (Fig. 5: 'frequency-averaged, weighted standard deviation')",
                            "mean(σ H_ot, σ H_ox) / mean(σ H_cl,t, σ H_cl,d): " + ", ".join(
                                f"{_f(v)} (NR {r:g})" for v, r in zip(rat, g["noise_ratio"])),
                            bool(all(2 <= v <= 5 for v in rat))))
        g = ds[(ds["plant"] == "DI") & (ds["noise_ratio"] > 0)]
        if len(g):
            nr = " / ".join(f"{r:g}" for r in g["noise_ratio"])
            out.append(_row("DF spread, DI: 'especially the spread in H_cl,d is larger than that found for H_ot' "
                            "(Sec. V-A)", "σ(H_cl,d) > σ(H_ot)", "none named",
                            f"σ(H_cl,d) {' / '.join(map(_f, g['sigma_cl_d_mean']))} against σ(H_ot) "
                            f"{' / '.join(map(_f, g['sigma_ot_mean']))} (NR {nr})",
                            bool((g["sigma_cl_d_mean"] > g["sigma_ot_mean"]).all())))
            half = (g["sigma_ot_mean"] / g["sigma_ox_mean"]).to_numpy(float)
            out.append(_row("DF spread, DI: 'the spread in H_ot is about half that of H_ox' (Sec. V-A)", "≈ 0.5",
                            "none named", f"σ(H_ot)/σ(H_ox) {' / '.join(map(_f, half))} (NR {nr})",
                            bool(all(about(v, 0.5) for v in half))))
    tm = tabs.get("time", pd.DataFrame())
    if not tm.empty:
        txt, ok = [], {}
        for p in plants:
            g = tm[tm["plant"] == p].sort_values("median")
            nm, ss = g[g["method"] != "SSID"]["median"], g[g["method"] == "SSID"]["median"]
            txt.append(f"{p}: " + " < ".join(f"{r.method} ({r.median:.3g} s)" for r in g.itertuples()))
            ok[p] = bool(len(ss) and len(nm) and float(ss.iloc[0]) > float(nm.max())) if len(ss) else None
        out.append(_row("Computation time: NM methods 10–100 s per fit, SSID 100–1,000× longer (Sec. V-C, VI)",
                        "SSID ≫ NM", "box plots (Fig. 13); median per fit here, one core each",
                        "; ".join(txt), holds_text(ok)))
    return out


# ---------------------------------------------------------------------------- App. 8
def _umethods(ms: pd.DataFrame) -> list[dict]:
    out = []
    plants = [p for p in ("SI", "DI") if (ms["plant"] == p).any()]
    noisy = sorted(r for r in set(ms["noise_ratio"]) if r > 0)
    ratios, txt = [], []
    for a, b in (("U2_n", "U2_td"), ("U1_n", "U1_t")):
        for p in plants:
            rs = [_v(ms, p, r, a) / _v(ms, p, r, b) for r in noisy]
            ratios += [v for v in rs if np.isfinite(v)]
            txt.append(f"{a}/{b} {p} {', '.join(map(_f, rs))}")
    if ratios:
        up = sum(v > 1 for v in ratios)
        out.append(_row("'The methods that fit on all frequencies have an MAE of approximately twice the size of "
                        "the U1_t and U2_td methods, for all conditions' (App. 8.1)", "≈ 2×",
                        "none named (Fig. 8.1)", f"medians (NR {' / '.join(f'{r:g}' for r in noisy)}): " + "; ".join(txt),
                        f"direction in {up} of {len(ratios)}; size {_f(min(ratios))}–{_f(max(ratios))}×"
                        if 0 < up < len(ratios) or not all(about(v, 2) for v in ratios)
                        else bool(up == len(ratios))))
    cmp_, exc = 0, []
    for a, b in (("U2_n", "U2_td"), ("U1_n", "U1_t")):
        for p in plants:
            for r in noisy:
                x, y = _v(ms, p, r, a, "eps_ol_mean"), _v(ms, p, r, b, "eps_ol_mean")
                if np.isfinite(x) and np.isfinite(y):
                    cmp_ += 1
                    if not x > y:
                        exc.append(f"{p} {a} at NR {r:g} ({_f(x)} against {_f(y)})")
    if cmp_:
        out.append(_row("ε_OL higher for the all-frequency fits (App. 8.4)", "higher",
                        "mean (Fig. 8.6: 'errorbars indicating the mean')",
                        f"higher in {cmp_ - len(exc)} of {cmp_} noisy comparisons" +
                        (f"; not: {', '.join(exc)}" if exc else ""), True if not exc else
                        (False if len(exc) == cmp_ else f"in {cmp_ - len(exc)} of {cmp_}")))
    z = ms[ms["noise_ratio"] == 0]
    if len(z):
        out.append(_row("Noiseless data: the four methods agree", "(implied)", "—",
                        f"largest MAE {_f(z['mae_median'].max())} % (the remnant bins carry no power)",
                        bool(z["mae_median"].max() < 0.1)))
    return out


# ---------------------------------------------------------------------------- Paper I
def _density(label: str) -> int:
    return int(label[-2:])


def _paper1(ms: pd.DataFrame, tabs, results) -> list[dict]:
    out = []
    ms = ms.assign(d=ms["method"].map(_density))
    dmax = int(ms["d"].max())
    si, di = ms[ms["plant"] == "SI"], ms[ms["plant"] == "DI"]
    if len(si):
        out.append(_row("SI: 'the median MAE is always below 50 %' (Sec. V-B)", "< 50 %", "median",
                        f"{_f(si['mae_median'].min())}–{_f(si['mae_median'].max())} %",
                        bool(si["mae_median"].max() < 50)))
        parts, txt = {}, []
        for r in (0.25, 0.5):
            g = si[si["noise_ratio"] == r].sort_values("d")
            if len(g):
                below = [int(d) for d, v in zip(g["d"], g["mae_median"]) if v < 20]
                txt.append(f"NR {r:g}: < 20 % at d = {', '.join(map(str, below)) or 'none'} "
                           f"(d = {dmax}: {_f(_v(ms, 'SI', r, f'SSID_d{dmax:02d}'))} %)")
                parts[f"NR {r:g} at d = {dmax}"] = bool(_v(ms, "SI", r, f"SSID_d{dmax:02d}") < 20)
        if parts:
            out.append(_row("SI: 'a predicted MAE of less than 20 % for realistic noise ratios (i.e., between "
                            "σ²_un/σ²_u of 0.25 and 0.5)' (Sec. VI)", "< 20 % at NR 0.25 and 0.5",
                            "none named (Fig. 6 markers: median)", "; ".join(txt), holds_text(parts)))
        g = si[si["noise_ratio"] == 0].sort_values("d")
        if len(g) > 1:
            v = g["mae_median"].to_numpy(float)
            out.append(_row(f"SI noiseless: 'the values decrease steadily until d_CP = 12' (Sec. V-B; ours up to "
                            f"d = {dmax})",
                            "decreasing", "one noiseless realisation",
                            " → ".join(f"{_f(x)} (d = {int(d)})" for x, d in zip(v, g["d"])),
                            True if np.all(np.diff(v) <= 0) else ("trend yes, not monotone" if v[-1] < v[0] else False)))
    if len(di):
        big = di[di["mae_median"] > 100]
        out.append(_row("DI: 'values of over 100 % are found' (Sec. V-B)", "> 100 % at some densities", "median",
                        ", ".join(f"{_f(r.mae_median)} % (d = {int(r.d)}, NR {r.noise_ratio:g})" for r in big.itertuples())
                        or f"largest {_f(di['mae_median'].max())} %", bool(len(big))))
        z = di[di["noise_ratio"] == 0].set_index("d")["mae_median"]
        n = di[di["noise_ratio"] > 0]
        if len(z) and len(n):
            better = [int(d) for d in z.index if (n["d"] == d).any()
                      and z[d] < n.loc[n["d"] == d, "mae_median"].min()]
            q = n[n["d"] == dmax]["mae_median"]
            out.append(_row(f"DI: 'Only at d_CP = 12, the noiseless estimates become better than the medians of the "
                            "noisy fits' (Sec. V-B)", "noiseless < noisy medians at d = 12 only",
                            "median (of the noisy fits)",
                            f"d = {dmax}: noiseless {_f(z.get(dmax, np.nan))} % against noisy medians "
                            f"{' / '.join(map(_f, q))} %; noiseless below every noisy median at d = "
                            f"{', '.join(map(str, better)) or 'none'}", bool(better == [12])))
        g = di[(di["noise_ratio"] == 0.75) & (di["d"] >= 5)].sort_values("d")
        if len(g):
            out.append(_row("DI, NR 0.75: 'the MAE is fairly constant (around 30%) after d_CP = 5' (Sec. V-B)",
                            "≈ 30 %", "none named (Fig. 6: median)",
                            ", ".join(f"{_f(r.mae_median)} % (d = {int(r.d)})" for r in g.itertuples()),
                            bool(all(about(v, 30) for v in g["mae_median"]))))
    parts, txt = {}, []
    for p, g in (("SI", si), ("DI", di)):
        for r in sorted(x for x in set(g["noise_ratio"]) if x > 0):
            c5, cm = _v(ms, p, r, "SSID_d05", "cost_median"), _v(ms, p, r, f"SSID_d{dmax:02d}", "cost_median")
            if np.isfinite(c5) and np.isfinite(cm) and dmax > 5:
                parts[f"{p} NR {r:g}"] = bool(cm >= 0.5 * c5)
                txt.append(f"{p} NR {r:g}: {_f(cm / c5)}")
    if parts:
        out.append(_row("Noisy data: the cost 'remains at approximately the same level after d_CP = 5' (Sec. V-A)",
                        "levels off", "median (Fig. 5 markers)",
                        f"median cost at d = {dmax} over that at d = 5: " + "; ".join(txt),
                        bool(all(parts.values())) if all(parts.values()) or not any(parts.values())
                        else f"in {sum(parts.values())} of {len(parts)} cells (at least half the d = 5 cost)"))
    parts, txt = {}, []
    for p, x in (("SI", 15), ("DI", 35)):
        for r in (0.25, 0.5):
            v = _v(ms, p, r, f"SSID_d{dmax:02d}")
            if np.isfinite(v):
                txt.append(f"{p} NR {r:g}: {_med_mean(ms, p, r, f'SSID_d{dmax:02d}')}")
                parts[f"{p} NR {r:g}"] = about(v, x)
    if parts:
        out.append(_row(f"'For realistic noise levels, mean absolute errors of 15 % and 35 % were predicted for "
                        f"single- and double integrator dynamics' (Sec. VI; ours at d = {dmax})", "≈ 15 % SI, ≈ 35 % DI",
                        "none named (Fig. 6 markers: median)", "; ".join(txt), holds_text(parts)))
    tm = tabs.get("time", pd.DataFrame())
    if not tm.empty:
        t = tm.assign(d=tm["method"].map(_density)).pivot_table(index="d", columns="plant", values="median")
        if "SI" in t and "DI" in t:
            r = (t["DI"] / t["SI"]).dropna()
            inside = [int(d) for d, v in r.items() if 5 <= v <= 20]
            out.append(_row("Computation time grows exponentially with d_CP; DI 5–20× SI (Sec. V-D, Fig. 11)",
                            "exponential; DI 5–20× SI", "none named",
                            f"median per fit, one core: SI {_f(t['SI'].iloc[0])} → {_f(t['SI'].iloc[-1])} s, DI "
                            f"{_f(t['DI'].iloc[0])} → {_f(t['DI'].iloc[-1])} s (d = {int(t.index[0])} → "
                            f"{int(t.index[-1])}); DI/SI {_f(r.min())}–{_f(r.max())}",
                            f"ratio in 5–20× at d = {', '.join(map(str, inside)) or 'none'}"))
    if results is not None:
        w = window_inside(results)
        if w is not None:
            k, n, text = w
            out.append(_row("DI limits narrowed after d_CP = 5: 'optimal fits from lower density CPs did not occur "
                            "in those ranges, even with added noise' (Sec. V-B)", "no d ≤ 5 optimum outside",
                            "every realisation", text, bool(k == n)))
    return out


def window_inside(results: pd.DataFrame) -> tuple[int, int, str] | None:
    """paper1: how many DI optima at d_CP ≤ 5 lie inside the narrowed window (Paper I
    Sec. V-B: the limits were narrowed because lower-density optima did not lie outside):
    ``(inside both limits, fits, text)``, None without such fits."""
    from hoid.studies.spec import PAPER1_NARROW_AFTER, paper1_di_window

    from hoid.studies.tables import fit_rows

    f = fit_rows(results)
    if f.empty or "density" not in f:
        return None
    g = f[(f["plant"] == "DI") & (f["density"] <= PAPER1_NARROW_AFTER)]
    if g.empty:
        return None
    parts, inside = [], np.ones(len(g), bool)
    for p, (lo, hi) in paper1_di_window().items():
        v = g[f"p_{p}"].to_numpy(float)
        ok = (v >= lo) & (v <= hi)
        inside &= ok
        parts.append(f"{p} in [{lo:g}, {hi:g}]: {int(ok.sum())} of {v.size}")
    text = f"DI optima at d_CP ≤ {PAPER1_NARROW_AFTER} inside the narrowed window: " + "; ".join(parts)
    return int(inside.sum()), len(g), text


# ---------------------------------------------------------------------------- output
def findings_table(rows: list[dict]) -> str:
    """The findings as the Markdown table of docs/reproduction.md."""
    lines = ["| finding (thesis) | thesis | statistic the thesis names | ours | agrees? |", "|---|---|---|---|---|"]
    for r in rows:
        h = r["holds"]
        h = "–" if h is None else ("yes" if h is True else "**no**" if h is False else str(h))
        lines.append(f"| {r['finding']} | {r['thesis']} | {r['statistic']} | {r['ours']} | {h} |")
    return "\n".join(lines)


def write_findings(study: str, tabs: dict[str, pd.DataFrame], out: str | Path, command: str = "",
                   results: pd.DataFrame | None = None) -> Path:
    """Write ``OUT/findings.md`` (a Markdown table) and return its path (``results``: the
    rows, for paper1's window check)."""
    rows = findings(study, tabs, results)
    lines = [f"# Findings of study {study}", ""]
    if command:
        lines += [f"Command: `{command}`", ""]
    lines.append(findings_table(rows))
    p = Path(out) / "findings.md"
    p.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return p
