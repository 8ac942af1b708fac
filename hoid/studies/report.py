"""The thesis' quantitative findings beside ours, computed from a study's tables.

Each finding is a row ``{"finding", "thesis", "ours", "holds"}``; ``holds`` is whether
our number satisfies the thesis' statement as written (None where the statement is not
a test, e.g. "about 20 %").  The CLI writes them to ``OUT/findings.md``;
docs/reproduction.md collects them with the commands that produced them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

__all__ = ["findings", "write_findings"]


def _mae(ms: pd.DataFrame, plant: str, nr: float, method: str, stat: str = "median") -> float:
    g = ms[(ms["plant"] == plant) & (ms["noise_ratio"] == nr) & (ms["method"] == method)]
    return float(g[f"mae_{stat}"].iloc[0]) if len(g) else float("nan")


def _f(v: float) -> str:
    return "n/a" if not np.isfinite(v) else f"{v:.3g}"


def findings(study: str, tabs: dict[str, pd.DataFrame]) -> list[dict]:
    """Findings of ``study`` ("paper2", "paper1", "umethods") from :func:`write_tables` output."""
    ms = tabs["methods"]
    out: list[dict] = []
    if ms.empty:
        return out
    ratios = sorted(set(ms["noise_ratio"]))
    methods = sorted(set(ms["method"]))
    top = max(ratios)
    if study == "paper2":
        for plant in ("SI", "DI"):
            if "U2_td" in methods:
                # Paper II Sec. V-B1: "U2_td ... shows the lowest mean error of around 10% for
                # an NR = 0.75 for both SI and DI dynamics ... (all MAEs lie within 20%)":
                # the thesis' statistic here is the mean; "around" read as 5-15 %
                v = _mae(ms, plant, top, "U2_td", "mean")
                others = {m: _mae(ms, plant, top, m, "mean") for m in methods if m != "U2_td"}
                best = min(others, key=lambda m: others[m]) if others else None
                out.append({"finding": f"{plant}: U2_td mean MAE at NR = {top:g} around 10 %",
                            "thesis": "'lowest mean error of around 10%' (Paper II Sec. V-B1)",
                            "ours": f"mean {_f(v)} %, median {_f(_mae(ms, plant, top, 'U2_td'))} %",
                            "holds": bool(5 <= v <= 15)})
                out.append({"finding": f"{plant}: U2_td lowest mean MAE of all methods at NR = {top:g}",
                            "thesis": "lowest mean error (Sec. V-B1)",
                            "ours": f"U2_td {_f(v)} %; next best {best} {_f(others.get(best, np.nan))} %",
                            "holds": bool(best is None or v <= others[best])})
                g = ms[(ms["plant"] == plant) & (ms["noise_ratio"] == top) & (ms["method"] == "U2_td")]
                if len(g) and "mae_max" in g:
                    mx = float(g["mae_max"].iloc[0])
                    out.append({"finding": f"{plant}: every U2_td MAE at NR = {top:g} within 20 %",
                                "thesis": "'all MAEs lie within 20%' (Sec. V-B1)",
                                "ours": f"largest {_f(mx)} %", "holds": bool(mx <= 20)})
        for m, noiseless in (("SSID", 20), ("CLDF_t", 30)):
            if m not in methods:
                continue
            noisy_r = [r for r in ratios if r > 0]
            for stat in ("median", "mean"):
                # Sec. V-B1 and the caption of Fig. 6 name no statistic: both are reported
                noisy = [_mae(ms, "DI", r, m, stat) for r in noisy_r]
                out.append({"finding": f"DI: {m} {stat} MAE above 50 % at every nonzero NR",
                            "thesis": "'MAEs of over 50% are obtained for all nonzero noise ratios' (Sec. V-B1; "
                                      "no statistic named)",
                            "ours": ", ".join(f"NR {r:g}: {_f(v)} %" for r, v in zip(noisy_r, noisy)),
                            "holds": bool(noisy and min(noisy) > 50)})
            out.append({"finding": f"DI: {m} MAE for noiseless data", "thesis": f"about {noiseless} %",
                        "ours": f"{_f(_mae(ms, 'DI', 0.0, m))} %", "holds": None})
        for m in methods:
            if 0.25 in ratios:
                v = _mae(ms, "SI", 0.25, m)
                out.append({"finding": f"SI, NR = 0.25: {m} median MAE below 40 %",
                            "thesis": "< 40 % for all methods (Sec. V-B1); ~15 % max (Sec. VI)",
                            "ours": f"{_f(v)} %", "holds": bool(v < 40)})
        for m in ("U2_td", "OLDF"):
            # Sec. V-B4, Fig. 11 (errorbars: mean and 95 % interval): "the mean error does not exceed 20"
            g = ms[(ms["method"] == m) & (ms["noise_ratio"] > 0)] if "eps_ol_mean" in ms else ms.iloc[0:0]
            if len(g):
                v = g["eps_ol_mean"].to_numpy(float)
                out.append({"finding": f"{m}: mean eps_OL at most 20 in every noisy cell",
                            "thesis": "'the mean error does not exceed 20 (for both dynamics)' (Sec. V-B4; mean)",
                            "ours": f"{_f(np.nanmin(v))}-{_f(np.nanmax(v))}", "holds": bool(np.nanmax(v) <= 20)})
        ds = tabs.get("df_spread", pd.DataFrame())
        if not ds.empty:
            for plant in ("SI", "DI"):
                g = ds[ds["plant"] == plant]
                for r in g.itertuples():
                    cl = (r.sigma_cl_t_mean + r.sigma_cl_d_mean) / 2
                    ol = (r.sigma_ot_mean + r.sigma_ox_mean) / 2
                    out.append({"finding": f"{plant}, NR = {r.noise_ratio:g}: spread of open-loop DFs / closed-loop DFs",
                                "thesis": "2-5x for SI (Sec. V-A); smaller for DI",
                                "ours": (f"mean(H_ot,H_ox)/mean(H_cl,t,H_cl,d) = {_f(ol / cl)}; range "
                                         f"{_f(r.ratio_ol_cl_min)}-{_f(r.ratio_ol_cl_max)}"),
                                # noiseless: the closed-loop spread is ~0 (identical runs), no test
                                "holds": bool(2 <= ol / cl <= 5) if plant == "SI" and r.noise_ratio > 0 else None})
        tm = tabs.get("time", pd.DataFrame())
        if not tm.empty:
            for plant in ("SI", "DI"):
                g = tm[tm["plant"] == plant].sort_values("median")
                if g.empty:
                    continue
                order = " < ".join(f"{r.method} ({r.median:.3g} s)" for r in g.itertuples())
                nm = g[g["method"] != "SSID"]["median"]
                ss = g[g["method"] == "SSID"]["median"]
                out.append({"finding": f"{plant}: computation-time ordering (median per fit; SSID slower than every NM method)",
                            "thesis": "NM methods 10-100 s; SSID (full pool, d_CP = 12) ~1,000 s (SI) to 20,000 s (DI), 100-1,000x slower",
                            "ours": order,
                            "holds": bool(len(ss) and len(nm) and float(ss.iloc[0]) > float(nm.max()))})
    elif study == "umethods":
        for plant in ("SI", "DI"):
            for r in ratios:
                pairs = [("U1_n", "U1_t"), ("U2_n", "U2_td")]
                txt, ok = [], []
                for a, b in pairs:
                    if a in methods and b in methods:
                        va, vb = _mae(ms, plant, r, a), _mae(ms, plant, r, b)
                        txt.append(f"{a}/{b} = {_f(va / vb)}")
                        ok.append(va > vb)
                if txt:
                    out.append({"finding": f"{plant}, NR = {r:g}: MAE of all-frequency fits / forcing-frequency fits",
                                "thesis": "about 2 (App. 8.1)", "ours": "; ".join(txt),
                                "holds": bool(all(ok)) if r > 0 else None})
    elif study == "paper1":
        for plant in ("SI", "DI"):
            for r in ratios:
                g = ms[(ms["plant"] == plant) & (ms["noise_ratio"] == r)]
                if g.empty:
                    continue
                txt = ", ".join(f"{m[-3:]}: {_f(v)} %" for m, v in zip(g["method"], g["mae_median"]))
                holds = None
                if plant == "SI" and r in (0.25, 0.5):
                    # Paper I Sec. VI: "MAE of less than 20 % for realistic noise ratios (i.e.,
                    # between 0.25 and 0.5)"; no statistic named (Fig. 6 markers: median)
                    d5 = g[g["method"] == "SSID_d05"]["mae_median"]
                    holds = bool(len(d5) and float(d5.iloc[0]) < 20)
                out.append({"finding": f"{plant}, NR = {r:g}: SSID median MAE against d_CP",
                            "thesis": ("SI: median < 50 % always (Sec. V-B); < 20 % for NR 0.25-0.5 (Sec. VI)"
                                       if plant == "SI"
                                       else "DI: > 100 % at some densities; ~30 % at NR 0.75 after d_CP = 5"),
                            "ours": txt, "holds": holds})
            # Paper I Sec. V-B: "Only at d_CP = 12, the noiseless estimates become better
            # than the medians of the noisy fits" (DI)
            if plant == "DI":
                g12 = ms[(ms["plant"] == "DI") & (ms["method"] == "SSID_d12")]
                if len(g12) and (g12["noise_ratio"] == 0).any() and (g12["noise_ratio"] > 0).any():
                    q0 = float(g12.loc[g12["noise_ratio"] == 0, "mae_median"].iloc[0])
                    qn = g12.loc[g12["noise_ratio"] > 0, "mae_median"].to_numpy(float)
                    out.append({"finding": "DI, d_CP = 12: noiseless MAE below the medians of every noisy cell",
                                "thesis": "'Only at d_CP = 12, the noiseless estimates become better than the "
                                          "medians of the noisy fits' (Sec. V-B; median)",
                                "ours": f"noiseless {_f(q0)} %; noisy medians {', '.join(_f(v) for v in qn)} %",
                                "holds": bool(q0 < np.nanmin(qn))})
            tm = tabs.get("time", pd.DataFrame())
            g = tm[tm["plant"] == plant] if not tm.empty else tm
            if len(g):
                out.append({"finding": f"{plant}: SSID median time per fit against d_CP",
                            "thesis": "exponential growth; DI 5-20x SI (Fig. 11)",
                            "ours": ", ".join(f"{r.method[-3:]}: {r.median:.3g} s" for r in g.itertuples()),
                            "holds": None})
    return out


def write_findings(study: str, tabs: dict[str, pd.DataFrame], out: str | Path, command: str = "",
                   results: pd.DataFrame | None = None) -> Path:
    """Write ``OUT/findings.md`` (a Markdown table) and return its path; with
    ``results`` also ``OUT/reproduction.md``, the tables of docs/reproduction.md."""
    rows = findings(study, tabs)
    lines = [f"# Findings of study {study}", ""]
    if command:
        lines += [f"Command: `{command}`", ""]
    lines += ["| finding | thesis | ours | holds |", "|---|---|---|---|"]
    for r in rows:
        h = "-" if r["holds"] is None else ("yes" if r["holds"] else "**no**")
        lines.append(f"| {r['finding']} | {r['thesis']} | {r['ours']} | {h} |")
    p = Path(out) / "findings.md"
    p.write_text("\n".join(lines) + "\n", encoding="utf-8")
    if results is not None:  # the tables of docs/reproduction.md (hoid.studies.page)
        from hoid.studies.page import reproduction_markdown

        (Path(out) / "reproduction.md").write_text(reproduction_markdown(study, results, command),
                                                   encoding="utf-8")
    return p
