"""Opening a session's manifest: a new plan, or a checked resume after any interruption.

On ``--resume`` the protocol file (sha256) and the run timing must be the ones the
session started with; leftover crash journals become ``partial`` runs, runs still
``running`` get their outcome from their run file, interrupted re-filing is finished,
and a steady check that a crash interrupted is made again.  Measurement runs are
re-filed (``…_train_…`` → ``…_meas_…``) only here and by :func:`finish_condition`.
"""

from __future__ import annotations

import time
import zlib
from pathlib import Path
from typing import Any, Callable

from hoid.errors import DataError
from hoid.provenance import utc_now

from experiment import runfile as rf
from experiment.manifest_writer import Manifest
from experiment.plan import SessionSpec
from experiment.scheduler import condition_order, steady_after

__all__ = ["new_manifest", "resume_manifest", "finish_condition", "refile_measurement",
           "recovered_into", "settle_run"]


def new_manifest(spec: SessionSpec, path: Path, *, subject: str, input_kind: str,
                 seed: int | None, fast: bool, order_row: int | None = None,
                 extra_plan: dict[str, Any] | None = None) -> Manifest:
    """Create the manifest of a new session: the plan (order, rule, timing, seed)."""
    order, where = condition_order(spec, subject, order_row)
    seed = seed if seed is not None else zlib.crc32(f"{subject}/{spec.protocol_name}".encode())
    plan = {"order": order, "order_source": where["source"], "row": where["row"],
            "n_rows": where["n_rows"], "row_from": where["row_from"],
            "familiarisation_runs": spec.plan.familiarisation_runs, "rule": spec.plan.training.to_dict(),
            "break_every": spec.plan.break_every, "break_s": spec.plan.break_s, "fs": spec.timing.fs,
            "run_in": spec.timing.run_in, "measurement": spec.timing.measurement, "seed": int(seed),
            "fast": fast, **(extra_plan or {})}
    proto = {"name": spec.protocol_name, "sha256": spec.protocol_sha256,
             "path": spec.protocol_path}
    session_id = f"{subject}-{spec.protocol_name}-{time.strftime('%Y%m%dT%H%M%S')}"
    return Manifest.create(path, subject=subject, session=session_id, protocol=proto, plan=plan,
                           input_kind=input_kind)


def resume_manifest(spec: SessionSpec, path: Path, *, input_kind: str,
                    log: Callable[[str], None]) -> Manifest:
    """Load the manifest of an interrupted session, check it, and settle every run."""
    m = Manifest.load(path)
    old = m.data["protocol"]
    if old.get("sha256") != spec.protocol_sha256:
        raise DataError(
            f"{path}: the session was started with protocol {old.get('name')!r} (sha256 "
            f"{str(old.get('sha256'))[:12]}…), not {spec.protocol_name!r} (sha256 "
            f"{spec.protocol_sha256[:12]}…); resume with the same protocol file")
    plan = m.data["plan"]
    for key in ("fs", "run_in", "measurement"):
        if abs(float(plan[key]) - float(getattr(spec.timing, key))) > 1e-9:
            raise DataError(f"{path}: the session runs with {key}={plan[key]}, not "
                            f"{getattr(spec.timing, key)}; resume with the same timing options")
    recover(spec, m, path.parent, log)
    m.event("resumed", input=input_kind)
    m.save()
    return m


def settle_run(m: Manifest, rec: dict[str, Any], path: Path) -> None:
    """A run's record takes its outcome from its run file (after a crash or a recovery)."""
    meta = rf.read_meta(path)
    extra = meta.get("extra") or {}
    rec.update(status=meta["status"], n_samples=meta["n_samples"],
               reason=meta.get("status_reason"), var_e=extra.get("var_e"),
               var_u=extra.get("var_u"), rms_e=extra.get("rms_e"),
               ended_utc=meta.get("ended_utc") or utc_now())
    if meta.get("timing_verdict") is not None:
        rec["timing_verdict"] = meta["timing_verdict"]


def recovered_into(m: Manifest, recovered: list[Path]) -> list[str]:
    """Bring the records of runs whose journals were just recovered in step with their run
    files: a run recorded ``running``, or ``partial`` because its final write failed
    (disk full), takes the run file's outcome (``complete`` when every sample had been
    saved), so it is neither lost nor repeated.  Returns the files settled."""
    names = {p.name: p for p in recovered}
    out = []
    for rec in m.runs:
        p = names.get(rec.get("file"))
        if p is not None and p.is_file() and rec["status"] in ("running", "partial"):
            settle_run(m, rec, p)
            m.event("recovered", file=p.name)
            out.append(p.name)
    return out


def recover(spec: SessionSpec, m: Manifest, subject_dir: Path, log: Callable[[str], None]) -> None:
    """After a crash: journals → partial runs; runs still 'running' get their outcome."""
    recovered = []
    for j in rf.find_journals(subject_dir) if subject_dir.is_dir() else []:
        if j.parent != subject_dir:
            continue
        p, what = rf.recover_journal(j)
        log(f"recovered {p.name} ({what})")
        if what != "empty":
            recovered.append(p)
    recovered_into(m, recovered)
    for rec in m.runs:
        if rec["status"] != "running":
            continue
        p = subject_dir / rec["file"]
        if p.exists():
            settle_run(m, rec, p)
        else:
            rec.update(status="partial", n_samples=0, ended_utc=utc_now(),
                       reason="session stopped before the run recorded any samples")
    for name, st in m.conditions.items():
        if st["done"]:  # finish re-filing interrupted by a crash
            refile_measurement(m, subject_dir, st["measurement_runs"])
        else:  # the crash may have come between a run's end and the steady check
            sel = steady_after(spec, m.runs, name)
            if sel is not None:
                finish_condition(m, subject_dir, name, sel, steady=True, decision="rule")


def finish_condition(m: Manifest, subject_dir: Path, name: str, run_indices: list[int], *,
                     steady: bool, decision: str) -> None:
    """Mark a condition done with its measurement runs, then re-file those runs."""
    st = m.conditions[name]
    st.update(done=True, steady=steady, measurement_runs=run_indices, decision=decision)
    m.event("condition done", condition=name, steady=steady, measurement_runs=run_indices,
            decision=decision)
    m.save()
    refile_measurement(m, subject_dir, run_indices)


def refile_measurement(m: Manifest, subject_dir: Path, run_indices: list[int]) -> None:
    """Re-file the given runs as measurement runs (idempotent: done ones are skipped)."""
    changed = False
    for i in run_indices:
        rec = m.run(i)
        if rec["phase"] == "measurement":
            continue
        new = rf.rephase_run(subject_dir / rec["file"], "measurement")
        rec.update(phase="measurement", recorded_phase=rec["phase"], file=new.name)
        changed = True
    if changed:
        m.save()
