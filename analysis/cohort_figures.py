"""Figures of the cohort report: per-subject estimates and VAF per condition and method
(points below :data:`BOX_MIN_N` subjects, boxes from there)."""

from __future__ import annotations

from typing import Sequence

import numpy as np
import pandas as pd

from analysis.figures import METHOD_COLORS, PAGE_WIDTH_IN, _style, plt

__all__ = ["cohort_box_figure", "BOX_MIN_N"]


_TEX = {"K_e": r"$K_{e^*}$ [-]", "T_Le": r"$T_{L,e^*}$ [s]", "T_le": r"$T_{l,e^*}$ [s]",
        "tau_v": r"$\tau_v$ [s]", "omega_nms": r"$\omega_{nms}$ [rad/s]", "zeta_nms": r"$\zeta_{nms}$ [-]",
        "K_f": r"$K_f$ [-]", "tau_f": r"$\tau_f$ [s]", "T_lf": r"$T_{l,f}$ [s]"}


#: Below this many subjects a condition's estimates are drawn as points, not boxes.
BOX_MIN_N = 8


def cohort_box_figure(fits: pd.DataFrame, condition: str, params: Sequence[str]):
    """Box plots across subjects of each parameter and the VAF per method, for one
    condition (Paper II Figs. 9–10); dashed lines: the parameter limits of the fits."""
    sub = fits[(fits["status"] == "ok") & (fits["condition"] == condition)]
    cols = [p for p in params if f"p_{p}" in sub.columns and sub[f"p_{p}"].notna().any()] + ["vaf"]
    methods = list(dict.fromkeys(sub["method"]))
    limits = {}
    if len(sub):
        from hoid.models.operator import ParameterSpec

        try:
            spec = ParameterSpec.of(tuple(c for c in cols if c != "vaf"))
            limits = {n: (lo, hi) for n, lo, hi in zip(spec.names, spec.lower, spec.upper)}
        except Exception:  # unknown parameter names: no limit lines
            limits = {}
    n = len(cols)
    ncol = min(n, 4)
    nrow = int(np.ceil(n / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(PAGE_WIDTH_IN, 2.9 * nrow), squeeze=False)
    for ax, col in zip(axes.flat, cols):
        key = col if col == "vaf" else f"p_{col}"
        data = [sub.loc[sub["method"] == m, key].dropna().to_numpy() for m in methods]
        if min((v.size for v in data), default=0) >= BOX_MIN_N:
            bp = ax.boxplot(data, patch_artist=True, widths=0.6)
            for patch, m in zip(bp["boxes"], methods):
                patch.set_facecolor(METHOD_COLORS.get(m, "0.7"))
                patch.set_alpha(0.6)
        else:  # too few subjects for a box: every subject a point, the median a bar
            for i, (v, m) in enumerate(zip(data, methods), start=1):
                jit = np.linspace(-0.15, 0.15, v.size) if v.size > 1 else np.zeros(v.size)
                ax.plot(i + jit, v, "o", ms=5, color=METHOD_COLORS.get(m, "0.3"))
                if v.size:
                    ax.plot([i - 0.25, i + 0.25], [np.median(v)] * 2, "-", color="k", lw=1.5)
        for lim in limits.get(col, ()):
            ax.axhline(lim, color="0.4", ls="--", lw=0.8)
        ax.set_xticks(np.arange(1, len(methods) + 1), methods, rotation=60, fontsize=9)
        ax.set_title("VAF [%]" if col == "vaf" else _TEX.get(col, col), fontsize=10)
        _style(ax)
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    fig.suptitle(f"{condition}: estimates across {sub['subject'].nunique()} subjects "
                 "(dashed: parameter limits)", fontsize=11)
    fig.tight_layout()
    return fig
