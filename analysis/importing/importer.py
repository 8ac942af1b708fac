"""An import: every trial of a mapping checked, then written; imports add, never replace.

:func:`plan_import` reads every file, aligns and checks the signals, resolves the
forcing and checks it against the recording
(:func:`hoid.frequency.presence.check_forcing`), and returns one :class:`PlannedRun` per trial without writing anything (``--dry-run`` prints
them).  :func:`import_recordings` then writes the run files and merges them into the
subject's session manifest: runs already there stay, new runs get the next run indices,
and a trial imported before — the same source-file checksum and trial, or the same
``run_id`` — is skipped with one line (``on_duplicate = "skip"``, the default) or refused
(``"refuse"``, nothing written).

The subject folder's lock (:class:`experiment.runfile.lock.SubjectLock`, the one a
session, ``--resume`` and ``recover`` take) is held from before the folder's manifest is
read until the last file is written, so an import never races a session or a recovery
of the same subject: one running there refuses it (exit status 6, naming the holder).
A dry run takes no lock; it reports a folder in use (:attr:`ImportResult.in_use`).
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np

from analysis.importing.forcing import run_forcing
from analysis.importing.mapping import SIGNALS, ImportMapping, RunSpec, read_mapping
from analysis.importing.readers import Recording, read_recording
from analysis.importing.signals import trial_signals
from hoid.errors import DataError

__all__ = ["PlannedRun", "ImportResult", "plan_import", "import_recordings"]

_MANIFEST = "session.json"


@dataclass
class PlannedRun:
    """One trial as it would be written."""

    spec: RunSpec
    source: Path
    sha256: str
    signals: dict[str, np.ndarray]
    fs: float
    forcing: dict[str, Any]
    forcing_from: str
    check: str                      # the forcing check, one line
    info: dict[str, Any] = field(default_factory=dict)
    name: str = ""                  # run file name (set when numbered)
    duplicate_of: str = ""          # an earlier import of the same trial
    run_in: float = 0.0             # s

    @property
    def label(self) -> str:
        t = f" trial {self.spec.trial}" if self.spec.trial is not None else ""
        return f"{self.spec.file}{t}"

    @property
    def duration(self) -> float:
        return self.signals["u"].size / self.fs


@dataclass
class ImportResult:
    """What an import wrote (or, dry, would write) and what it skipped."""

    folder: Path
    written: list[PlannedRun] = field(default_factory=list)
    skipped: list[tuple[PlannedRun, str]] = field(default_factory=list)
    refused: list[tuple[str, str]] = field(default_factory=list)   # (label, one line), dry runs only
    #: dry runs: the record of the process holding the folder's lock (a session, resume,
    #: recover or import running there), ``None`` when the folder is free
    in_use: dict[str, Any] | None = None


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _expand(m: ImportMapping, recs: dict[Path, Recording]) -> list[tuple[RunSpec, Path]]:
    out = []
    for r in m.runs:
        src = (m.folder / r.file).resolve()
        if r.trials is None:
            out.append((r, src))
            continue
        rec = recs[src]
        if r.trials == "all":
            c = m.columns["f_t"]
            n = rec.trial_count(c.name or "", "columns.f_t") if c.name else 1
            trials = list(range(1, n + 1))
        else:
            trials = list(r.trials)
        out.extend((replace(r, trial=t, trials=None,
                            run_id=f"{r.run_id}-{t}" if r.run_id else None), src) for t in trials)
    return out


def _plan_one(m: ImportMapping, spec: RunSpec, src: Path, rec: Recording, sha: str) -> PlannedRun:
    from hoid.frequency.presence import check_forcing

    label = f"{spec.file}" + (f" trial {spec.trial}" if spec.trial is not None else "")
    where = f"{src} ({m.path.name} runs[{spec.position}]" + (f", trial {spec.trial})" if spec.trial else ")")
    sig, fs, info = trial_signals(m, spec, rec, where)
    T, run_in = m.measurement, m.run_in
    n = sig["u"].size
    need = int(round(run_in * fs)) + int(round(T * fs))
    if n < need:
        raise DataError(f"{where}: {n} samples ({n / fs:.2f} s at {fs:g} Hz) but run_in = {run_in:g} s + "
                        f"measurement = {T:g} s need {need}")
    if abs(T * fs - round(T * fs)) > 1e-6:
        raise DataError(f"{where}: measurement = {T:g} s is not a whole number of samples at {fs:g} Hz")
    forcing, source = run_forcing(m, spec, rec, sig, fs, where)
    k_d = forcing["disturbance"]["harmonics"] if forcing["disturbance"] else []
    checks = check_forcing(sig, fs=fs, run_in=run_in, measurement=T,
                           k_t=forcing["target"]["harmonics"], k_d=k_d, where=where)
    del label
    return PlannedRun(spec, src, sha, sig, fs, forcing, source, "; ".join(c.text() for c in checks), info,
                      run_in=run_in)


def plan_import(mapping: str | Path, *, collect: bool = False,
                warn: Callable[[str], None] | None = None) -> tuple[ImportMapping, list[PlannedRun], list[tuple[str, str]]]:
    """Read and check every trial of a mapping; write nothing.

    Parameters
    ----------
    collect : bool
        Record faulty trials as ``(label, line)`` and go on (``--dry-run``); otherwise the
        first fault raises.

    Returns
    -------
    (mapping, planned runs, refused trials)
    """
    m = read_mapping(mapping)
    recs: dict[Path, Recording] = {}
    shas: dict[Path, str] = {}
    refused: list[tuple[str, str]] = []

    def load(src: Path) -> Recording:
        if src not in recs:
            recs[src] = read_recording(src, m.fmt, warn=warn)
            shas[src] = _sha256(src)
        return recs[src]

    planned: list[PlannedRun] = []
    specs: list[tuple[RunSpec, Path]] = []
    for r in m.runs:                                # read each file once, in mapping order
        src = (m.folder / r.file).resolve()
        try:
            load(src)
        except DataError as exc:
            if not collect:
                raise
            refused.append((r.file, str(exc)))
    good = [r for r in m.runs if (m.folder / r.file).resolve() in recs]
    try:
        specs = _expand(replace(m, runs=good), recs)
    except DataError as exc:
        if not collect:
            raise
        refused.append(("trials", str(exc)))
    for spec, src in specs:
        try:
            planned.append(_plan_one(m, spec, src, recs[src], shas[src]))
        except DataError as exc:
            if not collect:
                raise
            refused.append((f"{spec.file}" + (f" trial {spec.trial}" if spec.trial else ""), str(exc)))
    return m, planned, refused


def _existing(folder: Path) -> tuple[dict[str, Any] | None, dict[tuple, str], dict[str, str], int]:
    """The manifest, imported sources (sha, trial) -> file, run ids -> file, highest run index."""
    from experiment.runfile import read_manifest, read_meta

    man = read_manifest(folder / _MANIFEST) if (folder / _MANIFEST).is_file() else None
    sources: dict[tuple, str] = {}
    ids: dict[str, str] = {}
    top = 0
    for r in (man or {}).get("runs", []) or []:
        top = max(top, int(r.get("run_index") or 0))
        src = r.get("source") or {}
        if src.get("sha256"):
            sources[(src["sha256"], src.get("trial"))] = str(r.get("file"))
        if src.get("run_id"):
            ids[str(src["run_id"])] = str(r.get("file"))
    for p in sorted(folder.glob("*.parquet")) if folder.is_dir() else []:
        try:
            meta = read_meta(p)
        except DataError:
            continue
        top = max(top, int(meta.get("run_index") or 0))
        imp = (meta.get("extra") or {}).get("import") or {}
        if imp.get("sha256"):
            sources.setdefault((imp["sha256"], imp.get("trial")), p.name)
        if imp.get("run_id"):
            ids.setdefault(str(imp["run_id"]), p.name)
    return man, sources, ids, top


def _meta(m: ImportMapping, pr: PlannedRun, index: int, cond_index: int, cond_run: int) -> dict[str, Any]:
    n = pr.signals["u"].size
    tau_p = m.preview_time
    cond = pr.spec.condition
    imp = {"mapping": m.path.name, "source_file": pr.spec.file, "sha256": pr.sha256, "trial": pr.spec.trial,
           "run_id": pr.spec.run_id, "forcing_from": pr.forcing_from, "forcing_check": pr.check,
           "target_sign": pr.spec.target_sign, "disturbance_sign": pr.spec.disturbance_sign, **pr.info}
    return {"subject": m.subject, "session": f"{m.subject}-imported", "run_index": index,
            "condition_run_index": cond_run, "phase": "measurement", "status": "complete",
            "protocol": {"name": "imported", "sha256": None, "path": None},
            "condition": {"name": cond, "index": cond_index, "label": cond,
                          "disturbance": pr.forcing["disturbance"] is not None,
                          "display": "preview" if tau_p > 0 else "pursuit"},
            "plant": m.plant.to_dict(), "preview_time": tau_p,
            "display_mode": "preview" if tau_p > 0 else "pursuit", "forcing": pr.forcing,
            "fs": pr.fs, "run_in": m.run_in, "measurement": m.measurement, "duration": n / pr.fs,
            "input": {"kind": "imported", "source_file": pr.spec.file},
            "extra": {"imported_from": pr.spec.file, "operator_model": m.operator_model, "import": imp}}


def import_recordings(mapping: str | Path, out: str | Path, *, dry_run: bool = False,
                      on_duplicate: str | None = None, report: Callable[[str], None] | None = None,
                      warn: Callable[[str], None] | None = None) -> ImportResult:
    """Write the trials a mapping describes as run files of ``out/<subject>/``.

    Parameters
    ----------
    mapping : path
        The TOML mapping.
    out : path
        Data folder; ``out/<subject>/`` is created or added to.
    dry_run : bool
        Check and number everything, write nothing; faulty trials are collected in
        ``refused`` instead of raising.
    on_duplicate : {"skip", "refuse"}, optional
        Overrides the mapping's ``on_duplicate``.
    report : callable, optional
        Receives one line per skipped duplicate (default: stderr).

    Raises
    ------
    DataError
        The first fault (one line naming the file, key and value); a duplicate under
        ``"refuse"``.  Nothing is written then.
    experiment.runfile.lock.SubjectBusyError
        The subject folder is in use by a session, resume, recover or import (one line
        naming the holder; exit status 6).  Nothing is written then.
    """
    from experiment.runfile.lock import SubjectLock, lock_holder

    report = report or (lambda line: print(line, file=sys.stderr))
    m, planned, refused = plan_import(mapping, collect=dry_run, warn=warn)
    policy = on_duplicate or m.on_duplicate
    if policy not in ("skip", "refuse"):
        raise DataError(f"--on-duplicate {policy!r}; allowed: skip, refuse")
    folder = Path(out) / m.subject
    if dry_run:
        res = _merge(m, planned, folder, policy, report, dry_run=True)
        res.refused = refused
        res.in_use = lock_holder(folder)
        return res
    fresh = [p for p in (folder, Path(out)) if not os.path.lexists(p)]
    # held from before the manifest is read: what is numbered is what is on disk
    lock = SubjectLock(folder, command="analysis import").acquire()
    try:
        if lock.stale_line():
            report(lock.stale_line())
        return _merge(m, planned, folder, policy, report, dry_run=False)
    finally:
        # folders the import created and left empty (it was refused) go again
        lock.release(remove_folder=folder in fresh)
        if Path(out) in fresh:
            try:
                os.rmdir(out)
            except OSError:
                pass  # not empty: something was written


def _merge(m: ImportMapping, planned: list[PlannedRun], folder: Path, policy: str,
           report: Callable[[str], None], *, dry_run: bool) -> ImportResult:
    """Number the planned runs after what ``folder`` holds, skip or refuse duplicates,
    and (unless ``dry_run``) write the run files and the manifest."""
    from experiment.runfile import run_filename, write_run
    from hoid.atomic import atomic_write_text

    man, sources, ids, top = _existing(folder)
    res = ImportResult(folder)
    order = list(((man or {}).get("plan") or {}).get("order") or ((man or {}).get("conditions") or {}))
    per_cond: dict[str, int] = {}
    for c, v in ((man or {}).get("conditions") or {}).items():
        per_cond[c] = len(v.get("measurement_runs") or [])
    seen_src: dict[tuple, str] = {}
    seen_ids: dict[str, str] = {}
    for pr in planned:
        key = (pr.sha256, pr.spec.trial)
        dup = sources.get(key) or seen_src.get(key)
        why = "same source file checksum" + (" and trial" if pr.spec.trial is not None else "")
        if not dup and pr.spec.run_id:
            dup = ids.get(pr.spec.run_id) or seen_ids.get(pr.spec.run_id)
            why = f"same run_id {pr.spec.run_id!r}"
        if dup:
            trial = f" trial {pr.spec.trial}" if pr.spec.trial is not None else ""
            line = f"{pr.source}{trial}: already imported as {dup} ({why})"
            if policy == "refuse" and not dry_run:
                raise DataError(f"{line}; on_duplicate = \"refuse\": nothing written")
            pr.duplicate_of = dup
            res.skipped.append((pr, line))
            continue
        top += 1
        cond = pr.spec.condition
        if cond not in order:
            order.append(cond)
        per_cond[cond] = per_cond.get(cond, 0) + 1
        pr.name = run_filename(m.subject, cond, "measurement", top)
        pr.info["run_index"] = top
        pr.info["condition_run_index"] = per_cond[cond]
        seen_src[key] = pr.name
        if pr.spec.run_id:
            seen_ids[pr.spec.run_id] = pr.name
        res.written.append(pr)
    for _, line in res.skipped:
        report(f"skipped: {line}")
    if dry_run:
        return res
    manifest = dict(man or {"format": "manctl-session", "version": 1, "subject": m.subject,
                            "session": f"{m.subject}-imported"})
    manifest["plan"] = {**(manifest.get("plan") or {}), "order": order}
    conds = {c: dict(v) for c, v in (manifest.get("conditions") or {}).items()}
    runs = list(manifest.get("runs") or [])
    for pr in res.written:
        idx, crun = pr.info.pop("run_index"), pr.info.pop("condition_run_index")
        cond = pr.spec.condition
        meta = _meta(m, pr, idx, order.index(cond), crun)
        n = pr.signals["u"].size
        t = np.arange(n) / pr.fs
        columns = {"k": np.arange(n), "t": t, "raw": pr.signals["u"], "t_wall": t, "lateness": np.zeros(n),
                   **{s: pr.signals[s] for s in SIGNALS}}
        target = folder / pr.name
        if target.exists():            # a file not in the manifest: never overwritten
            raise DataError(f"{target}: exists and is not in {_MANIFEST}; refusing to overwrite it")
        write_run(target, columns, meta)
        runs.append({"run_index": idx, "condition": cond, "phase": "measurement", "file": pr.name,
                     "status": "complete", "source": {"file": pr.spec.file, "sha256": pr.sha256,
                                                      "trial": pr.spec.trial, "run_id": pr.spec.run_id,
                                                      "mapping": m.path.name}})
        c = conds.setdefault(cond, {"done": True, "measurement_runs": []})
        c["measurement_runs"] = list(c.get("measurement_runs") or []) + [pr.name]
        # the manifest after every run file: an interrupted import loses nothing written
        manifest.update(conditions=conds, runs=runs)
        atomic_write_text(folder / _MANIFEST, json.dumps(manifest, indent=1))
    if not res.written and not (folder / _MANIFEST).exists():
        atomic_write_text(folder / _MANIFEST, json.dumps({**manifest, "conditions": conds, "runs": runs},
                                                         indent=1))
    return res
