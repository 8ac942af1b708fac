"""Which runs may be averaged: the forcing they share, and run-quality records.

Runs are averaged in the frequency domain after each run's target coefficients are
rotated by minus its own target phase (:func:`hoid.frequency.data.average_runs`); the
disturbance is not rotated.  That is only valid when the runs share their forcing:
the same target harmonics and amplitudes (phases may differ: the rotation removes them)
and the same disturbance — harmonics, amplitudes, phases and signs.  Runs whose
disturbances differ (e.g. opposite signs) would cancel in the average; they are put in
separate groups, never averaged together.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

__all__ = ["forcing_signature", "forcing_groups", "run_quality", "training_curve"]

_TOL = 1e-6  # relative; the metadata hold the forcing to float precision


def forcing_signature(run) -> tuple:
    """Hashable description of what must agree between averaged runs."""
    def q(x):
        return tuple(np.round(np.asarray(x, float) / _TOL).astype(np.int64).tolist())

    dist = run.meta["forcing"].get("disturbance")
    if dist is None:
        d: tuple = ()
    else:
        z = np.asarray(dist["amplitude"], float) * np.exp(1j * np.asarray(dist["phase"], float))
        d = (tuple(int(k) for k in dist["harmonics"]), q(z.real), q(z.imag))
    return (tuple(int(k) for k in run.k_t), q(np.abs(run.amp_t)), d)


def _describe(a, b) -> str:
    if a[0] != b[0] or a[1] != b[1]:
        return "target harmonics or amplitudes differ"
    if not a[2] or not b[2]:
        return "one has a disturbance, the other none"
    if a[2][0] != b[2][0]:
        return "disturbance harmonics differ"
    za = np.array(a[2][1]) + 1j * np.array(a[2][2])
    zb = np.array(b[2][1]) + 1j * np.array(b[2][2])
    if np.allclose(za, -zb, rtol=1e-6, atol=1):
        return "disturbances of opposite sign"
    return "disturbance amplitudes or phases differ"


def forcing_groups(name: str, runs: Sequence[Any]) -> tuple[list[tuple[str, list[Any]]], list[str]]:
    """Split a condition's runs into groups that share their forcing.

    Returns
    -------
    groups : list of (name, runs)
        The largest group (first in run order on ties) keeps ``name``; the others are
        named ``name+f2``, ``name+f3``, ... in order of their first run.
    messages : list of str
        One line per extra group, naming its files and what differs.
    """
    sigs: dict[tuple, list[Any]] = {}
    for r in runs:
        sigs.setdefault(forcing_signature(r), []).append(r)
    if len(sigs) <= 1:
        return [(name, list(runs))], []
    ordered = sorted(sigs.items(), key=lambda kv: (-len(kv[1]), runs.index(kv[1][0])))
    main_sig = ordered[0][0]
    groups = [(name, ordered[0][1])]
    msgs = []
    for j, (sig, rs) in enumerate(sorted(ordered[1:], key=lambda kv: runs.index(kv[1][0])), start=2):
        gname = f"{name}+f{j}"
        groups.append((gname, rs))
        files = ", ".join(r.path.name for r in rs)
        msgs.append(f"condition {name!r}: {len(rs)} run(s) not averaged with the others "
                    f"({_describe(main_sig, sig)}); analysed as {gname!r}: {files}")
    return groups, msgs


def run_quality(meta: Mapping[str, Any], file: str) -> dict[str, Any]:
    """One row of the run-quality table from a run's metadata (docs/run-format.md).

    Step timing, frame statistics (frames/s, frame-interval p99, frames skipped) and the
    set-up's own delays (:mod:`experiment.runfile.quality`); the timing verdict is
    ``"ok"``, the reasons it failed, or ``"n/a"`` where no real-time loop ran (fast
    mode: ``timing_ok`` None, no frames).  Frames skipped of files written before they
    were recorded are recomputed from the frame times.
    """
    from experiment.runfile.quality import frame_stats, quality_of

    t = meta.get("timing") or {}
    verdict = meta.get("timing_verdict") or {}
    q = quality_of(meta)
    fr = meta.get("frames") or {}
    if q["frames_skipped"] is None and fr.get("t"):
        rate = (meta.get("display") or {}).get("refresh_hz")
        q.update({k: v for k, v in frame_stats(fr["t"], fr.get("ms", []), meta.get("duration") or 0.0,
                                               rate).items() if q.get(k) is None})
    realtime = t.get("mode") == "realtime"
    if not realtime:
        ok, why = None, "n/a" if t.get("mode") else ""
    else:
        ok = verdict.get("ok") if verdict else None
        why = ("ok" if ok else "; ".join(verdict.get("reasons", []))) if verdict else ""
    return {"file": file, "condition": (meta.get("condition") or {}).get("name", ""),
            "phase": meta.get("phase", ""), "status": meta.get("status", ""),
            "status_reason": meta.get("status_reason") or "",
            "missed_steps": t.get("missed_steps"), "doubled_steps": t.get("doubled_steps"),
            "lateness_p99_ms": t.get("lateness_p99_ms"), "lateness_max_ms": t.get("lateness_max_ms"),
            "frames_per_s": q["frames_per_s"] if realtime else None,
            "frame_interval_ms_p99": q["frame_interval_ms_p99"] if realtime else None,
            "frames_skipped": q["frames_skipped"] if realtime else None,
            "input_age_ms_p50": q["input_age_ms_p50"], "input_age_ms_p99": q["input_age_ms_p99"],
            "display_delay_ms_p50": q["display_delay_ms_p50"],
            "display_delay_ms_p99": q["display_delay_ms_p99"],
            "timing_mode": t.get("mode", ""), "timing_ok": ok, "timing_reasons": why}


def training_curve(manifest: Mapping[str, Any] | None) -> list[dict[str, Any]]:
    """Per run of the session: condition, phase, index, var e, var u, RMS e (inch², inch).

    From the session manifest (``session.json``); empty without one.
    """
    if not manifest:
        return []
    rows = []
    for r in manifest.get("runs", []) or []:
        rows.append({"run_index": r.get("run_index"), "condition": r.get("condition"),
                     "phase": r.get("phase"), "status": r.get("status"),
                     "var_e": r.get("var_e"), "var_u": r.get("var_u"), "rms_e": r.get("rms_e"),
                     "missed_steps": r.get("missed_steps"), "lateness_p99_ms": r.get("lateness_p99_ms"),
                     "file": r.get("file")})
    return rows
