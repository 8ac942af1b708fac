"""Machine-readable tables of a subject analysis (written by :mod:`analysis.output`).

Tables (one row per ...):

* ``summary`` — condition: variance decomposition of e and u (inch²; e also normalised by
  σ²_ft + σ²_fd as in App. Fig. 7.1, ``var_e_*_norm``), noise ratio
  (mean and per-run std), measured crossover frequency (rad/s) and phase margin (deg)
  of the target and disturbance open loops, McRuer predictions, DF spreads μ_σ.
* ``fits`` — (condition, method): status, verdict and its reasons, cost, VAF (forcing
  frequencies and all), validation VAF on held-out runs, crossover/phase margin of the
  fitted loops, run time, parameters (``p_<name>``) with their intervals.
* ``dfs`` — (condition, DF, frequency): value (re, im, magnitude, phase in deg), σ_k.
* ``runs`` — (condition, run): file, noise ratio, variances of u and e.
* ``quality`` — (condition, run file): status, missed/doubled steps, lateness (ms) and
  the timing verdict from the run metadata, for used and skipped runs alike.
* ``issues`` — files skipped or refused, conditions that failed, runs not averaged
  together because their forcing differs.

Fits carry the identification result's uncertainty and verdict
(:mod:`analysis.fitcheck`): ``verdict`` (good | doubtful | failed | not applicable) and
``reasons`` (comma-separated, e.g. ``at_bound:tau_f,unidentified:K_e``); ``se_<name>``
(standard error of the reported estimator, same unit as the parameter) with the 95 %
interval ``ci_low_<name>``, ``ci_high_<name>`` (empty where there is none) and
``uncertainty_method`` (``jackknife`` over the runs, ``gauss-newton``, ``combined`` or
``bootstrap``); ``interval_coverage`` (how often that estimator's 95 % intervals covered
the truth on simulated data, for this method and, for OLDF, its reading
``calibration_key`` such as ``OLDF+polar+raw``: :mod:`hoid.identify.calibrated`);
``se_gn_<name>``
(the Gauss–Newton curvature error, kept beside it); ``at_bound``; ``validation_vaf`` (mean
VAF of each leave-one-run-out fit on the run it did not see, %), ``validation_ref_vaf``
(the all-runs fit on the same single runs, %), ``n_folds`` and ``best_on_held_out``
(true for the method whose good fit the held-out runs support best in its condition;
the summary names it in ``best_on_held_out``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd


if TYPE_CHECKING:  # pragma: no cover
    from analysis.subject import SubjectResult

__all__ = ["subject_tables", "TABLES", "FREQDATA_OMEGA_MAX"]

TABLES: tuple[str, ...] = ("summary", "fits", "dfs", "runs", "quality", "issues")
#: Highest remnant frequency stored in ``freqdata_<condition>.parquet``, rad/s.
FREQDATA_OMEGA_MAX = 50.0


def subject_tables(res: "SubjectResult") -> dict[str, pd.DataFrame]:
    """The tables of one subject's result (see module docstring)."""
    summary, fits, dfs, runs, quality = [], [], [], [], []
    for c in res.conditions:
        fd = c.data
        row: dict[str, Any] = {"subject": res.subject, "condition": c.condition,
                               "plant": fd.plant.describe(), "plant_kind": fd.plant.kind,
                               "disturbance": bool(fd.has_disturbance), "n_runs": fd.n_runs,
                               "preview_time": fd.preview_time}
        for sig, vp in (("e", c.var_e), ("u", c.var_u)):
            for part, v in vp.mean().items():
                row[f"var_{sig}_{part}"] = v
        row["var_forcing"] = c.var_forcing
        for part in ("total", "target", "disturbance", "remnant"):
            row[f"var_e_{part}_norm"] = row[f"var_e_{part}"] / c.var_forcing
        nr = c.noise_ratio
        row["noise_ratio"] = float(np.mean(nr))
        row["noise_ratio_std"] = float(np.std(nr, ddof=1)) if nr.size > 1 else float("nan")
        row.update(c.margins_t.as_dict("meas_t_"))
        row.update(c.margins_d.as_dict("meas_d_"))
        row["omega_i_t"], row["omega_i_d"] = c.omega_i_t, c.omega_i_d
        for tag, mc in (("t", c.mcruer_t), ("d", c.mcruer_d)):
            row[f"mcruer_{tag}_omega_c"] = mc.get("omega_c", float("nan"))
            row[f"mcruer_{tag}_phase_margin"] = mc.get("phase_margin", float("nan"))
        row["mcruer_verified"] = bool(c.mcruer_t.get("verified", False))
        row["operator_model"] = c.model
        row["best_on_held_out"] = getattr(c, "best_on_held_out", "")
        for n, s in c.dfs.spread.items():
            row[f"spread_{n}"] = s
        summary.append(row)
        for f in c.fits:
            v = f.verdict
            r: dict[str, Any] = {"subject": res.subject, "condition": c.condition,
                                 "plant_kind": fd.plant.kind, "method": f.method,
                                 "status": f.status, "verdict": v.verdict if v else "",
                                 "reasons": v.reason_text if v else "", "message": f.message,
                                 "cost": np.nan, "vaf": f.vaf_forcing, "vaf_all": f.vaf_all,
                                 "validation_vaf": f.validation_vaf, "validation_ref_vaf": f.reference_vaf,
                                 "n_folds": f.folds.n if f.folds is not None else 0,
                                 "best_on_held_out": bool(f.method == getattr(c, "best_on_held_out", None)),
                                 "wall_time": f.wall_time, "fold_wall_time": f.fold_time}
            if f.result is not None:
                r["cost"] = float(f.result.cost)
                r["nfev"] = int(f.result.nfev)
                r["converged"] = bool(f.result.converged)
                for k, v in f.result.params.items():
                    r[f"p_{k}"] = float(v)
                ci = (f.result.extra or {}).get("interval", {})
                gn = ((f.result.extra or {}).get("stderr_by") or {}).get("gauss-newton", {})
                for k in f.result.params:
                    r[f"se_{k}"] = float(f.result.stderr.get(k, np.nan))
                    r[f"ci_low_{k}"], r[f"ci_high_{k}"] = (float(x) for x in ci.get(k, (np.nan, np.nan)))
                    r[f"se_gn_{k}"] = float(gn.get(k, np.nan))
                r["at_bound"] = ",".join(f.result.at_bound)
                r["uncertainty_method"] = f.result.uncertainty_method
                cal = (f.result.extra or {}).get("calibration") or {}
                r["calibration_key"] = cal.get("key", "")
                r["interval_coverage"] = float(cal["coverage"]) if cal.get("coverage") is not None else np.nan
            for tag, m in (("t", f.margins_t), ("d", f.margins_d)):
                r[f"fit_{tag}_omega_c"] = m.omega_c if m else np.nan
                r[f"fit_{tag}_phase_margin"] = m.phase_margin if m else np.nan
            fits.append(r)
        for n, resp in c.dfs.responses.items():
            sig = c.dfs.sigma_at(n)
            ex = c.dfs.extrapolated if n in ("H_ot", "H_ox") else np.zeros(len(resp), bool)
            for w, h, s, e in zip(resp.omega, resp.H, sig, ex):
                dfs.append({"subject": res.subject, "condition": c.condition, "df": n,
                            "omega": float(w), "re": float(h.real), "im": float(h.imag),
                            "magnitude": float(abs(h)), "phase_deg": float(np.degrees(np.angle(h))),
                            "sigma": float(s), "extrapolated": bool(e)})
        for i in range(fd.n_runs):
            runs.append({"subject": res.subject, "condition": c.condition, "run": i,
                         "file": c.files[i] if i < len(c.files) else "",
                         "noise_ratio": float(nr[i]), "var_u": float(c.var_u.total[i]),
                         "var_e": float(c.var_e.total[i])})
        for q in c.quality:
            quality.append({"subject": res.subject, **q, "condition": c.condition if q["status"] == "complete"
                            or q["file"] in c.files else q["condition"], "used": q["file"] in c.files})
    for q in res.meta.get("unassigned_quality", []):
        quality.append({"subject": res.subject, **q, "used": False})
    issues = [{"subject": res.subject, "item": a, "kind": "skipped", "message": b} for a, b in res.skipped]
    issues += [{"subject": res.subject, "item": m.split("'")[1] if "'" in m else "", "kind": "not averaged",
                "message": m} for m in res.meta.get("notes", [])]
    issues += [{"subject": res.subject, "item": a, "kind": "error", "message": b} for a, b in res.errors]
    issues += [{"subject": res.subject, "item": a, "kind": "unverifiable", "message": b}
               for a, b in res.meta.get("unverifiable", [])]
    cols = {"issues": ["subject", "item", "kind", "message"]}
    out = {}
    for name, rows in (("summary", summary), ("fits", fits), ("dfs", dfs), ("runs", runs),
                       ("quality", quality), ("issues", issues)):
        out[name] = pd.DataFrame(rows, columns=cols.get(name)) if not rows else pd.DataFrame(rows)
    if "converged" in out["fits"]:  # missing for methods without a result: nullable types
        out["fits"]["converged"] = out["fits"]["converged"].astype("boolean")
        out["fits"]["nfev"] = out["fits"]["nfev"].astype("Int64")
    return out
