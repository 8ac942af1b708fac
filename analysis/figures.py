"""Report figures (matplotlib, Agg backend).  Each function returns a Figure."""

from __future__ import annotations

from typing import TYPE_CHECKING, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402


if TYPE_CHECKING:  # pragma: no cover
    from analysis.subject import ConditionResult

__all__ = ["bode_figure", "bode_pngs", "bode_panels", "traces_figure", "training_figure", "spectra_figure",
           "variance_figure", "crossover_figure", "open_loop_figure", "METHOD_COLORS",
           "PAGE_WIDTH_IN", "DPI"]

_C_T, _C_D, _C_N = "#c0392b", "#2471a3", "#7f8c8d"
_MEAS = {"t": ("o", "black"), "d": ("D", "#555555")}
METHOD_COLORS = dict(zip(("CLDF_t", "CLDF_td", "OLDF", "U1_t", "U2_td", "U1_n", "U2_n", "SSID"),
                         plt.get_cmap("tab10").colors))


#: Figures are drawn at this width (inch) and :data:`DPI`, the report's column width in
#: pixels, so that the browser shows them unscaled and 10 pt text stays 10 pt.
PAGE_WIDTH_IN = 10.4
DPI = 110
plt.rcParams.update({"font.size": 10, "axes.titlesize": 11, "axes.labelsize": 10, "xtick.labelsize": 10,
                     "ytick.labelsize": 10, "legend.fontsize": 10, "figure.titlesize": 12})


def _style(ax) -> None:
    ax.grid(True, which="both", alpha=0.3, lw=0.5)


def _responses(plant, model, th: np.ndarray, w: np.ndarray) -> dict[str, np.ndarray]:
    """The panel responses of the fitted loop at ``w`` (rad/s)."""
    H_ce = plant.freqresp(w)
    H_ot, H_ox = model.H_ot(w, th), model.H_ox(w, th)
    L = 1 + H_ce * H_ox
    return {"H_ot": H_ot, "H_ox": H_ox, "H_cl_t": H_ce * H_ot / L, "H_cl_d": H_ce / L}


def _model_curves(c: "ConditionResult", w: np.ndarray) -> dict[str, dict[str, object]]:
    """Per fitted method: its responses at ``w``, the function giving them at any ω, and
    the jackknife band of each response when the fit has fold fits (None otherwise)."""
    from hoid.identify.resampling import quantile, response_band

    fd = c.data
    model = getattr(c, "operator", None)
    if model is None:  # no operator model for this plant: data only
        return {}
    out = {}
    for f in c.fits:
        if f.status != "ok" or f.result is None:
            continue
        try:
            th = model.vector({k: float(v) for k, v in f.result.params.items()})
        except (ValueError, KeyError):
            continue
        at = (lambda om, th=th: _responses(fd.plant, model, th, om))
        curves = at(w)
        bands = {}
        # the band is the jackknife over the runs (the fold fits) whichever estimator the
        # table reports: only the folds give a whole curve's spread
        q = quantile("jackknife", f.folds.n - 1) if f.folds is not None and f.folds.n >= 3 else np.nan
        if np.isfinite(q):
            for name in curves:
                fn = (lambda p, name=name: _responses(fd.plant, model, model.vector(
                    {k: float(v) for k, v in p.items()}), w)[name])
                bands[name] = response_band(f.folds, fn, curves[name], q)
        out[f.method] = {"curves": curves, "at": at, "bands": bands}
    return out


def _data_phase(om: np.ndarray, H: np.ndarray) -> np.ndarray:
    """Phase of measured points in degrees, unwrapped along frequency from the data, the
    lowest point in (−270°, 90°]."""
    ph = np.degrees(np.unwrap(np.angle(H)))
    if ph.size:
        ph = ph - 360.0 * np.ceil((ph[0] - 90.0) / 360.0)
    return ph


def bode_panels(c: "ConditionResult") -> list[tuple[str, str, list[tuple[str, str]]]]:
    """(name, title, [(DF key, frequency set)]) of the Bode panels of a condition."""
    d = c.dfs
    panels = [("H_cl_t", r"$H_{cl,t}=X/F_t$", [("H_cl_t", "t")])]
    if "H_cl_d" in d.responses:
        panels.append(("H_cl_d", r"$H_{cl,d}=X/F_d$", [("H_cl_d", "d")]))
    if "H_ot" in d.responses:
        panels += [("H_ot", r"$H_{o_t}$ (multi-loop FC)", [("H_ot", "t"), ("H_ot", "d")]),
                   ("H_ox", r"$H_{o_x}$ (multi-loop FC)", [("H_ox", "t"), ("H_ox", "d")])]
    return panels


def bode_figure(c: "ConditionResult", method: str | None = None):
    """One Bode figure (see :func:`bode_pngs`)."""
    return _bode(c, [method], None)


def bode_pngs(c: "ConditionResult", methods: Sequence[str | None], dpi: int = DPI) -> list[bytes]:
    """PNGs of the Bode figure for each of ``methods`` (the data drawn once, each model
    added and removed in turn: a fraction of the time of one figure per method)."""
    return _bode(c, list(methods), dpi)


def _bode(c: "ConditionResult", methods: list, dpi: int | None):
    """Bode plots of the measured DFs and one fit (or none), and the residual.

    Measured: run-averaged DF (filled markers; hollow = extrapolated end points of the
    multi-loop FC method) and each run's DF (small grey dots, the spread over runs).
    The model curve of ``method`` is drawn over the measured band only (0.8× lowest to
    1.25× highest frequency), its phase shifted by whole turns onto the data, with its
    95 % confidence band (shaded: the jackknife band over the leave-one-run-out fits,
    :func:`hoid.identify.resampling.response_band`).  Bottom row: the residual
    |measured − model| per measured frequency relative to |measured|, beside twice the
    standard error of the run mean (grey: the measurement's own scatter, so a residual
    far above it is where the model fails).
    """
    d = c.dfs
    panels = bode_panels(c)
    fig, axes = plt.subplots(3, len(panels), figsize=(PAGE_WIDTH_IN, 7.6), sharex=True, squeeze=False,
                             gridspec_kw={"height_ratios": [1.0, 1.0, 0.7]})
    w_all = np.concatenate([c.data.omega_t, c.data.omega_d])
    w = np.geomspace(w_all.min() * 0.8, w_all.max() * 1.25, 300)
    curves = _model_curves(c, w) if any(methods) else {}
    phase_data = []
    for j, (name, title, sets) in enumerate(panels):
        am, ap = axes[0, j], axes[1, j]
        om_all, ph_all = [], []
        for key, where in sets:
            om, H, ex, pr = d.at_set(key, where)
            om_all.append(om)
            ph_all.append((H, om))
            mk, col = _MEAS[where]
            if pr is not None and len(pr):
                am.loglog(np.broadcast_to(om, pr.shape).ravel(), np.abs(pr).ravel(), ".", ms=3, color="0.6",
                          zorder=2, label="per run" if j == 0 and where == sets[0][1] else None)
            lab = f"mean at $\\omega_{where}$"
            for mask, fc in ((~ex, col), (ex, "white")):
                if mask.any():
                    am.loglog(om[mask], np.abs(H[mask]), mk, ms=6, mec=col, mfc=fc,
                              label=lab if fc != "white" else None, zorder=3)
        # phase of all points of the panel unwrapped together along frequency
        om_c = np.concatenate([o for _, o in ph_all])
        H_c = np.concatenate([h for h, _ in ph_all])
        order = np.argsort(om_c)
        ph_c = np.empty_like(om_c)
        ph_c[order] = _data_phase(om_c[order], H_c[order])
        start = 0
        for (key, where), (H, om) in zip(sets, ph_all):
            ph = ph_c[start:start + om.size]
            start += om.size
            _, _, ex, pr = d.at_set(key, where)
            mk, col = _MEAS[where]
            if pr is not None and len(pr):
                ppr = np.degrees(np.angle(pr))
                ppr = ppr + 360.0 * np.round((ph[None, :] - ppr) / 360.0)  # nearest turn to the mean
                ap.semilogx(np.broadcast_to(om, pr.shape).ravel(), ppr.ravel(), ".", ms=3, color="0.6", zorder=2)
            for mask, fc in ((~ex, col), (ex, "white")):
                if mask.any():
                    ap.semilogx(om[mask], ph[mask], mk, ms=6, mec=col, mfc=fc, zorder=3)
        phase_data.append((om_c, ph_c))
        ar = axes[2, j]
        for key, where in sets:
            om, H, _, pr = d.at_set(key, where)
            if pr is not None and len(pr) > 1:
                # standard error of the run mean of the complex DF
                se = np.sqrt(np.sum(np.abs(pr - pr.mean(axis=0)) ** 2, axis=0) / (len(pr) - 1) / len(pr))
                ar.semilogx(om, 100 * 2 * se / np.abs(H), "_", ms=9, mew=1.5, color="0.55", zorder=2,
                            label="2 SE of the run mean" if j == 0 and where == sets[0][1] else None)
        ar.set_yscale("log")
        ar.set_xlabel(r"$\omega$ [rad/s]")
        _style(ar)
        am.set_title(title)
        lo, hi = np.nanmin(ph_c), np.nanmax(ph_c)
        ap.set_ylim(lo - 0.15 * (hi - lo) - 20, hi + 0.15 * (hi - lo) + 20)
        mags = np.abs(np.concatenate([h for h, _ in ph_all]))
        mags = mags[np.isfinite(mags) & (mags > 0)]
        if mags.size:   # limits from the data: a fit far off the data is clipped, not rescaling it
            am.set_ylim(mags.min() / 4.0, mags.max() * 4.0)
        _style(am)
        _style(ap)
    axes[0, 0].set_ylabel("magnitude [-]")
    axes[1, 0].set_ylabel("phase [deg]")
    axes[2, 0].set_ylabel("|meas − model|/|meas| [%]")
    pngs = []
    for method in methods:
        cv_m = curves.get(method) if method else None
        added = []
        if cv_m is not None:
            col = METHOD_COLORS.get(method, "k")
            for j, (name, _, sets) in enumerate(panels):
                am, ap, ar = axes[0, j], axes[1, j], axes[2, j]
                om_c, ph_c = phase_data[j]
                cv = cv_m["curves"][name]
                added += am.loglog(w, np.abs(cv), "-", lw=1.6, color=col, label=f"{method} fit", zorder=4)
                mph = np.degrees(np.unwrap(np.angle(cv)))
                # whole-turn shift onto the data (median over the measured points)
                shift = 360.0 * np.round(np.median(np.interp(om_c, w, mph) - ph_c) / 360.0)
                added += ap.semilogx(w, mph - shift, "-", lw=1.6, color=col, zorder=4)
                band = cv_m["bands"].get(name)
                if band is not None:
                    m_lo, m_hi, p_lo, p_hi = band
                    added.append(am.fill_between(w, m_lo, m_hi, color=col, alpha=0.22, lw=0, zorder=3.5,
                                                 label="95 % band (jackknife over the runs)"))
                    added.append(ap.fill_between(w, mph - shift + p_lo, mph - shift + p_hi, color=col,
                                                 alpha=0.22, lw=0, zorder=3.5))
                for key, where in sets:
                    om, H, _, _ = d.at_set(key, where)
                    res = np.abs(H - cv_m["at"](om)[name]) / np.abs(H)
                    added += ar.semilogx(om, 100 * res, _MEAS[where][0], ms=5, color=col, zorder=4,
                                         label=f"{method} residual" if j == 0 and where == sets[0][1] else None)
        handles, labels = [], []
        for ax in list(axes[0]) + [axes[2, 0]]:
            for h, lab in zip(*ax.get_legend_handles_labels()):
                if lab not in labels:
                    handles.append(h)
                    labels.append(lab)
        leg = fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 5), frameon=False)
        fm = next((f for f in c.fits if f.method == method), None)
        vd = getattr(fm, "verdict", None)
        title = fig.suptitle(f"{c.condition}: measured describing functions" +
                             (f" and the {method} fit" if method else "") +
                             (f" — {vd.text}" if vd is not None and vd.verdict != "good" else ""))
        if not pngs:  # the layout once: the fits change neither labels nor limits
            fig.tight_layout(rect=(0, 0.07, 1, 0.97))
        if dpi is None:
            return fig
        import io

        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=dpi)
        pngs.append(buf.getvalue())
        leg.remove()
        title.set_text("")
        for a in added:
            a.remove()
    plt.close(fig)
    return pngs


def traces_figure(c: "ConditionResult"):
    """Time traces f_t and x, e, u (and f_d on its own axis) of the first measurement
    run (decimated)."""
    tr = c.traces
    has_d = bool(np.any(tr["f_d"] != 0))
    n = 4 if has_d else 3
    fig, axes = plt.subplots(n, 1, figsize=(PAGE_WIDTH_IN, 1.9 * n + 0.5), sharex=True)
    t = tr["t"]
    axes[0].plot(t, tr["f_t"], color=_C_T, lw=0.9, label="$f_t$ (target)")
    axes[0].plot(t, tr["x"], color="k", lw=0.9, label="$x$ (output)")
    axes[1].plot(t, tr["e"], color="#8e44ad", lw=0.9)
    axes[2].plot(t, tr["u"], color="#16a085", lw=0.9)
    axes[0].set_ylabel("[inch]")
    axes[1].set_ylabel("$e$ [inch]")
    axes[2].set_ylabel("$u$ [inch]")
    if has_d:   # its own axis: an inverse-plant-shaped disturbance would hide f_t and x
        axes[3].plot(t, tr["f_d"], color=_C_D, lw=0.6)
        axes[3].set_ylabel("$f_d$ [inch]")
        axes[3].set_title("disturbance as added at the plant input", fontsize=10)
    axes[-1].set_xlabel("t [s]")
    axes[0].legend(loc="upper right", ncol=2, frameon=False)
    run_in = float(tr.get("run_in", 0.0))
    for ax in axes:
        if run_in:
            ax.axvspan(t[0], run_in, color="0.9", zorder=0)
        _style(ax)
    file = c.files[0] if c.files else ""
    fig.suptitle(f"{c.condition}: time traces of {file} (grey: run-in)")
    fig.tight_layout()
    return fig


def training_figure(rows: Sequence[dict], rule: dict | None, order: Sequence[str]):
    """var e of every run of the session per condition, in run order; the training rule's
    window (last ``window`` runs before the first measurement run) shaded and the
    measurement runs filled."""
    conds = [c for c in order if any(r["condition"] == c for r in rows)] or \
        list(dict.fromkeys(r["condition"] for r in rows))
    n = len(conds)
    ncol = min(n, 2)
    nrow = int(np.ceil(n / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(PAGE_WIDTH_IN, 2.9 * nrow), squeeze=False)
    window = int((rule or {}).get("window") or 0)
    for ax, cond in zip(axes.flat, conds):
        rs = [r for r in rows if r["condition"] == cond and r.get("var_e") is not None]
        idx = np.array([r["run_index"] for r in rs], float)
        ve = np.array([r["var_e"] for r in rs], float)
        vu = np.array([r.get("var_u") or np.nan for r in rs], float)
        meas = np.array([r["phase"] == "measurement" for r in rs], bool)
        ax.plot(idx, ve, "-", color="0.5", lw=0.8)
        ax.plot(idx[~meas], ve[~meas], "o", mfc="white", mec=_C_T, ms=6, label=r"$\sigma^2_e$ training/famil.")
        ax.plot(idx[meas], ve[meas], "o", color=_C_T, ms=6, label=r"$\sigma^2_e$ measurement")
        ax.plot(idx, vu, "s", mfc="none", mec=_C_D, ms=5, label=r"$\sigma^2_u$")
        if window and meas.any():
            pre = idx[~meas & (idx < idx[meas].min())]
            if pre.size:
                win = pre[-window:]
                ax.axvspan(win.min() - 0.4, win.max() + 0.4, color="#f9e79f", alpha=0.6, zorder=0,
                           label=f"rule window ({window} runs)")
        ax.set_title(cond)
        ax.set_xlabel("run index")
        ax.set_ylabel("[inch²]")
        _style(ax)
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    h, lab = axes.flat[0].get_legend_handles_labels()
    fig.legend(h, lab, loc="lower center", ncol=4, frameon=False)
    fig.tight_layout(rect=(0, 0.08 if nrow == 1 else 0.05, 1, 1))
    return fig


def spectra_figure(c: "ConditionResult"):
    """Run-averaged power spectra of u and e; forcing frequencies marked."""
    from analysis.remnant import psd

    fig, axes = plt.subplots(1, 2, figsize=(PAGE_WIDTH_IN, 3.6), sharex=True)
    for ax, sig in zip(axes, ("u", "e")):
        S = psd(c.data, sig)
        w_n, s_n = S["n"]
        ax.loglog(w_n, s_n, "-", color=_C_N, lw=0.6, label="remnant frequencies")
        ax.loglog(*S["t"], "v", color=_C_T, ms=6, label=r"$\omega_t$")
        if c.data.k["d"].size:
            ax.loglog(*S["d"], "^", color=_C_D, ms=6, label=r"$\omega_d$")
        ax.set_title(f"{sig}: power spectral density", fontsize=10)
        ax.set_xlabel(r"$\omega$ [rad/s]", fontsize=10)
        ax.set_ylabel(r"$S_{" + sig + sig + r"}$ [inch$^2$/(rad/s)]", fontsize=10)
        ax.set_xlim(w_n.min() if w_n.size else 0.05, 60)
        _style(ax)
    axes[0].legend(fontsize=10, loc="lower left")
    fig.suptitle(f"{c.condition}: spectra (mean of {c.data.n_runs} runs' powers)", fontsize=11)
    fig.tight_layout()
    return fig


def variance_figure(conds: Sequence["ConditionResult"]):
    """Stacked variance decomposition of e and u, and the noise ratio, per condition."""
    fig, axes = plt.subplots(1, 3, figsize=(PAGE_WIDTH_IN, 3.6))
    names = [c.condition for c in conds]
    x = np.arange(len(conds))
    for ax, sig in zip(axes[:2], ("e", "u")):
        parts = [getattr(c, f"var_{sig}").mean() for c in conds]
        if sig == "e":  # App. Fig. 7.1: error variance over the forcing variance
            parts = [{k: v / c.var_forcing for k, v in p.items()} for p, c in zip(parts, conds)]
        bottom = np.zeros(len(conds))
        for part, col in (("target", _C_T), ("disturbance", _C_D), ("remnant", _C_N)):
            v = np.array([p[part] for p in parts])
            ax.bar(x, v, 0.6, bottom=bottom, color=col, label=part)
            bottom += v
        ax.set_title(r"$\sigma^2_e/(\sigma^2_{f_t}+\sigma^2_{f_d})$ [-]" if sig == "e"
                     else r"$\sigma^2_u$ [inch$^2$]", fontsize=10)
        ax.set_xticks(x, names, rotation=20, fontsize=10)
        _style(ax)
    axes[0].legend(fontsize=10)
    nr = [c.noise_ratio for c in conds]
    axes[2].bar(x, [np.mean(v) for v in nr], 0.6, color=_C_N,
                yerr=[np.std(v, ddof=1) if v.size > 1 else 0 for v in nr], capsize=3)
    for i, v in enumerate(nr):
        axes[2].plot(np.full(v.size, i), v, "k.", ms=3)
    axes[2].set_title(r"noise ratio $\sigma^2_{u_n}/\sigma^2_u$ [-]", fontsize=10)
    axes[2].set_xticks(x, names, rotation=20, fontsize=10)
    axes[2].set_ylim(0, 1)
    _style(axes[2])
    fig.tight_layout()
    return fig


def crossover_figure(summary: pd.DataFrame, fits: pd.DataFrame):
    """Crossover frequency and phase margin per condition: measured, fits, McRuer."""
    fig, axes = plt.subplots(2, 2, figsize=(PAGE_WIDTH_IN, 5.8), sharex=True)
    conds = list(summary["condition"])
    x = np.arange(len(conds))
    for j, loop in enumerate(("t", "d")):
        for i, (q, unit) in enumerate((("omega_c", "rad/s"), ("phase_margin", "deg"))):
            ax = axes[i, j]
            ax.plot(x, summary[f"meas_{loop}_{q}"], "ks", ms=7, label="measured DF", zorder=4)
            col = f"mcruer_{loop}_{q}"
            mc = pd.to_numeric(summary[col], errors="coerce") if col in summary else pd.Series(dtype=float)
            if np.isfinite(mc).any():  # only predictions from sourced constants
                ax.plot(x, mc, "x", color="#8e44ad", ms=8, mew=2, label="McRuer rules", zorder=4)
            ok = fits[fits["status"] == "ok"] if len(fits) else fits
            methods = list(dict.fromkeys(ok["method"])) if len(ok) else []
            for k, m in enumerate(methods):
                sub = ok[ok["method"] == m].set_index("condition").reindex(conds)
                off = (k - (len(methods) - 1) / 2) * 0.06
                ax.plot(x + off, sub[f"fit_{loop}_{q}"], "o", ms=4.5, color=METHOD_COLORS.get(m, "k"),
                        label=m)
            sym = r"$\omega_c$" if q == "omega_c" else r"$\phi_m$"
            ax.set_ylabel(f"{sym} [{unit}]", fontsize=10)
            ax.set_title(("target" if loop == "t" else "disturbance") + " open loop", fontsize=10)
            ax.set_xticks(x, conds, rotation=20, fontsize=10)
            _style(ax)
    h, lab = axes[0, 0].get_legend_handles_labels()
    fig.legend(h, lab, loc="lower center", ncol=min(len(lab), 9), fontsize=10, frameon=False)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    return fig


def open_loop_figure(c: "ConditionResult"):
    """Bode plots of the measured open loops ``H_ol,t = X/E`` (and ``H_ol,d``) with the
    crossover marked: ω_c where |H_ol| falls through 1 (dotted vertical line, a marker
    on the unity line) and the phase margin φ_m as an arrow from −180° to the phase at
    ω_c, with their values (:class:`hoid.metrics.Crossover` of the analysis)."""
    d = c.dfs
    loops = [("H_ol_t", r"target open loop $H_{ol,t}=X/E$", c.margins_t, _MEAS["t"])]
    if "H_ol_d" in d.responses:
        loops.append(("H_ol_d", r"disturbance open loop $H_{ol,d}$", c.margins_d, _MEAS["d"]))
    fig, axes = plt.subplots(2, len(loops), figsize=(PAGE_WIDTH_IN, 5.2), sharex="col", squeeze=False)
    for j, (key, title, m, (mk, col)) in enumerate(loops):
        am, ap = axes[0, j], axes[1, j]
        H, om = np.asarray(d.responses[key].H), np.asarray(d.responses[key].omega)
        ph = _data_phase(om, H)
        am.loglog(om, np.abs(H), mk + "-", ms=5, color=col, lw=1.0, label="measured DF")
        ap.semilogx(om, ph, mk + "-", ms=5, color=col, lw=1.0)
        am.axhline(1.0, color="0.4", lw=0.8)
        # the −180° line in the turn of the data around ω_c
        ref = -180.0
        if m.found and np.isfinite(m.omega_c):
            ph_c = float(np.interp(np.log(m.omega_c), np.log(om), ph))
            ref = ph_c - m.phase_margin
            for ax in (am, ap):
                ax.axvline(m.omega_c, color="#8e44ad", ls=":", lw=1.2)
            am.plot([m.omega_c], [1.0], "o", ms=8, mfc="none", mec="#8e44ad", mew=1.6,
                    label=r"crossover $\omega_c$")
            am.annotate(rf"$\omega_c$ = {m.omega_c:.3g} rad/s", (m.omega_c, 1.0), xytext=(6, 8),
                        textcoords="offset points", color="#8e44ad", fontsize=10)
            ap.annotate("", xy=(m.omega_c, ph_c), xytext=(m.omega_c, ref),
                        arrowprops={"arrowstyle": "->", "color": "#8e44ad", "lw": 1.6})
            ap.annotate(rf"$\phi_m$ = {m.phase_margin:.1f}°", (m.omega_c, (ph_c + ref) / 2),
                        xytext=(6, 0), textcoords="offset points", color="#8e44ad", fontsize=10,
                        va="center")
        else:
            am.set_title(title + " (no crossover)")
        ap.axhline(ref, color="0.4", lw=0.8, ls="--")
        if m.found:
            am.set_title(title)
        lo, hi = min(np.nanmin(ph), ref), max(np.nanmax(ph), ref)
        ap.set_ylim(lo - 0.1 * (hi - lo) - 15, hi + 0.1 * (hi - lo) + 15)
        ap.set_xlabel(r"$\omega$ [rad/s]")
        _style(am)
        _style(ap)
    axes[0, 0].set_ylabel("magnitude [-]")
    axes[1, 0].set_ylabel("phase [deg]")
    h, lab = axes[0, 0].get_legend_handles_labels()
    fig.legend(h, lab, loc="lower center", ncol=len(lab), frameon=False)
    fig.suptitle(f"{c.condition}: measured open loops, crossover and phase margin")
    fig.tight_layout(rect=(0, 0.06, 1, 0.96))
    return fig
